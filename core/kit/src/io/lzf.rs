//! LZF (Marc Lehmann's liblzf format), which PCD `binary_compressed` uses.
//!
//! The stream is a sequence of chunks. A control byte below 32 starts a run of `ctrl + 1`
//! literal bytes. Otherwise `ctrl >> 5` is the match length minus 2 (7 means "add the next
//! byte"), and `((ctrl & 31) << 8) + next + 1` is how far back the match starts (at most
//! 8192). The decoder checks every length and offset; the encoder is a greedy single-hash
//! matcher, like liblzf's fast mode.

/// A corrupt or truncated LZF stream.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{msg} (at byte {at} of the compressed data)")]
pub struct LzfError {
    /// Offset in the compressed stream.
    pub at: usize,
    pub msg: String,
}

fn err(at: usize, msg: impl Into<String>) -> LzfError {
    LzfError {
        at,
        msg: msg.into(),
    }
}

/// Decompress `input`, which must expand to exactly `out_len` bytes.
///
/// The output grows as the stream decodes (from a few times the input's size), so a lying
/// `out_len` costs nothing until the data really expands that far.
pub fn decompress(input: &[u8], out_len: usize) -> Result<Vec<u8>, LzfError> {
    let mut out: Vec<u8> = Vec::with_capacity(out_len.min(input.len().saturating_mul(4)));
    let mut i = 0;
    let past_end = |at: usize| {
        err(
            at,
            format!("the data expands past the declared {out_len} bytes"),
        )
    };
    while i < input.len() {
        let at = i;
        let o = out.len();
        let ctrl = input[i] as usize;
        i += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            let lit = input
                .get(i..i + len)
                .ok_or_else(|| err(at, format!("a literal run of {len} bytes is cut short")))?;
            if o + len > out_len {
                return Err(past_end(at));
            }
            out.extend_from_slice(lit);
            i += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input
                    .get(i)
                    .ok_or_else(|| err(at, "a match length is cut short"))?
                    as usize;
                i += 1;
            }
            len += 2;
            let lo = *input
                .get(i)
                .ok_or_else(|| err(at, "a match offset is cut short"))?
                as usize;
            i += 1;
            let dist = ((ctrl & 0x1f) << 8) + lo + 1;
            if dist > o {
                return Err(err(
                    at,
                    format!("a match refers {dist} bytes back but only {o} are decoded"),
                ));
            }
            if o + len > out_len {
                return Err(past_end(at));
            }
            let start = o - dist;
            if dist >= len {
                out.extend_from_within(start..start + len);
            } else {
                // Overlapping copy (a repeated pattern): byte by byte, each source byte
                // already written.
                for k in 0..len {
                    let b = out[start + k];
                    out.push(b);
                }
            }
        }
    }
    if out.len() != out_len {
        return Err(err(
            input.len(),
            format!(
                "the data expands to {} bytes, not the declared {out_len}",
                out.len()
            ),
        ));
    }
    Ok(out)
}

const HLOG: u32 = 15;
const MAX_LIT: usize = 32;
const MAX_OFF: usize = 1 << 13;
const MAX_REF: usize = (1 << 8) + (1 << 3);

fn flush_literals(out: &mut Vec<u8>, lit: &[u8]) {
    for run in lit.chunks(MAX_LIT) {
        out.push((run.len() - 1) as u8);
        out.extend_from_slice(run);
    }
}

#[inline]
fn hash(a: u8, b: u8, c: u8) -> usize {
    let v = (a as u32) << 16 | (b as u32) << 8 | c as u32;
    (v.wrapping_mul(2_654_435_761) >> (32 - HLOG)) as usize
}

/// Compress `input` into an LZF stream that [`decompress`] (and liblzf) can read.
pub fn compress(input: &[u8]) -> Vec<u8> {
    let n = input.len();
    let mut out = Vec::with_capacity(n / 2 + 16);
    let mut table = vec![0usize; 1 << HLOG]; // position + 1; 0 = empty
    let mut lit = 0;
    let mut ip = 0;
    while ip + 2 < n {
        let h = hash(input[ip], input[ip + 1], input[ip + 2]);
        let cand = table[h];
        table[h] = ip + 1;
        if cand > 0 {
            let r = cand - 1;
            let dist = ip - r;
            if dist <= MAX_OFF && input[r..r + 3] == input[ip..ip + 3] {
                let max = MAX_REF.min(n - ip);
                let mut len = 3;
                while len < max && input[r + len] == input[ip + len] {
                    len += 1;
                }
                flush_literals(&mut out, &input[lit..ip]);
                let code = len - 2;
                let off = dist - 1;
                if code < 7 {
                    out.push((code << 5 | off >> 8) as u8);
                } else {
                    out.push((7 << 5 | off >> 8) as u8);
                    out.push((code - 7) as u8);
                }
                out.push(off as u8);
                // Index the positions inside the match so later data can refer to them.
                let end = ip + len;
                let mut k = ip + 1;
                while k < end && k + 2 < n {
                    table[hash(input[k], input[k + 1], input[k + 2])] = k + 1;
                    k += 1;
                }
                ip = end;
                lit = ip;
                continue;
            }
        }
        ip += 1;
    }
    flush_literals(&mut out, &input[lit..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Random;

    fn round_trip(data: &[u8]) -> usize {
        let c = compress(data);
        assert_eq!(decompress(&c, data.len()).unwrap(), data);
        c.len()
    }

    #[test]
    fn round_trips() {
        assert_eq!(round_trip(&[]), 0);
        round_trip(b"a");
        round_trip(b"ab");
        round_trip(b"abc");
        // Long runs use the extended length and overlapping copies.
        assert!(round_trip(&[7u8; 10_000]) < 200);
        let text: Vec<u8> = b"the seam of a saddle, the seam of a tee. "
            .iter()
            .cycle()
            .take(50_000)
            .copied()
            .collect();
        assert!(round_trip(&text) < 2_000);
        // Pseudo-random bytes barely compress but must survive.
        let mut g = crate::rng::SplitMix64(0x1234_5678);
        let noise: Vec<u8> = (0..100_000).map(|_| (g.next_u64() >> 56) as u8).collect();
        let c = round_trip(&noise);
        assert!(c <= noise.len() + noise.len() / 32 + 1);
        // Floats of a smooth curve, as PCD stores them field after field.
        let floats: Vec<u8> = (0..20_000)
            .flat_map(|i| ((i as f32) * 0.01).sin().to_le_bytes())
            .collect();
        round_trip(&floats);
    }

    #[test]
    fn hand_made_stream() {
        // literal "ab", then a match of length 4 at distance 2: "ababab".
        let s = [1, b'a', b'b', (2 << 5), 1];
        assert_eq!(decompress(&s, 6).unwrap(), b"ababab");
    }

    #[test]
    fn corrupt_streams_are_errors() {
        let c = compress(&[3u8; 1000]);
        // Declared size too small or too large.
        assert!(decompress(&c, 999).is_err());
        assert!(decompress(&c, 1001).is_err());
        // Truncated anywhere.
        for cut in 0..c.len() {
            assert!(decompress(&c[..cut], 1000).is_err(), "cut at {cut}");
        }
        // A reference before the start.
        let e = decompress(&[0, b'x', (1 << 5) | 3, 0], 10).unwrap_err();
        assert!(e.msg.contains("refers"), "{e}");
        // Literal run past the end.
        assert!(decompress(&[5, 1, 2], 6).is_err());
    }
}
