//! Text helpers shared by the ASCII readers: header lines, tokens, numbers, and parsing a
//! block of lines in parallel chunks while keeping exact line numbers for errors.

use rayon::prelude::*;

use super::{At, Fault};

/// Below this many bytes a text block is parsed on one thread.
const PAR_MIN_BYTES: usize = 1 << 20;

/// A line of a header: `(text without the line end, offset of the next line)`.
pub fn next_line(data: &[u8], pos: usize) -> Option<(&[u8], usize)> {
    let rest = data.get(pos..)?;
    if rest.is_empty() {
        return None;
    }
    let (line, next) = match rest.iter().position(|&b| b == b'\n') {
        Some(i) => (&rest[..i], pos + i + 1),
        None => (rest, data.len()),
    };
    Some((strip_cr(line), next))
}

fn strip_cr(line: &[u8]) -> &[u8] {
    line.strip_suffix(b"\r").unwrap_or(line)
}

/// Whitespace-separated tokens (also `,` and `;` when `commas`).
pub fn tokens(line: &[u8], commas: bool) -> impl Iterator<Item = &[u8]> {
    line.split(move |&b| b.is_ascii_whitespace() || (commas && (b == b',' || b == b';')))
        .filter(|t| !t.is_empty())
}

/// A number token (`nan`, `inf` included, as C's `printf` and PCL write them).
#[inline]
pub fn number(tok: &[u8]) -> Option<f64> {
    std::str::from_utf8(tok).ok()?.parse::<f64>().ok()
}

/// A token for messages: lossy UTF-8, at most 40 characters, in backticks.
pub fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(tok);
    let mut t: String = s.chars().take(40).collect();
    if s.chars().count() > 40 {
        t.push('…');
    }
    format!("`{t}`")
}

/// Whether a line holds only whitespace.
pub fn is_blank(line: &[u8]) -> bool {
    line.iter().all(u8::is_ascii_whitespace)
}

/// The end of the `n`-th non-blank line starting at `pos` (line number `line`), and the line
/// number after it; `Err(found)` with the number of non-blank lines found if the data ends
/// first.
pub fn skip_records(
    data: &[u8],
    mut pos: usize,
    mut line: usize,
    n: u64,
) -> Result<(usize, usize), u64> {
    let mut found = 0u64;
    while found < n {
        let Some((l, next)) = next_line(data, pos) else {
            return Err(found);
        };
        if !is_blank(l) {
            found += 1;
        }
        pos = next;
        line += 1;
    }
    Ok((pos, line))
}

/// Parse the lines of `data[start..end]` (the first of them is line `first_line`) with
/// `parse_chunk`, in parallel for big blocks. `parse_chunk(lines, first_line)` gets a block of
/// whole lines and returns its result; results come back in file order. Chunks cut at line
/// ends, so line numbers in errors stay exact.
pub fn par_lines<T: Send>(
    data: &[u8],
    start: usize,
    end: usize,
    first_line: usize,
    parse_chunk: impl Fn(&[u8], usize) -> Result<T, Fault> + Sync,
) -> Vec<Result<T, Fault>> {
    let block = data.get(start..end).unwrap_or(&[]);
    let threads = rayon::current_num_threads().max(1);
    if block.len() < PAR_MIN_BYTES || threads == 1 {
        return vec![parse_chunk(block, first_line)];
    }
    let target = (block.len() / (threads * 4)).max(PAR_MIN_BYTES / 4);
    let mut cuts = vec![0usize];
    let mut pos = 0;
    while pos + target < block.len() {
        match block[pos + target..].iter().position(|&b| b == b'\n') {
            Some(i) => {
                pos += target + i + 1;
                cuts.push(pos);
            }
            None => break,
        }
    }
    if *cuts.last().unwrap_or(&0) != block.len() {
        cuts.push(block.len());
    }
    let spans: Vec<(usize, usize)> = cuts.windows(2).map(|w| (w[0], w[1])).collect();
    // Line numbers: count line ends per chunk (in parallel), then a prefix sum.
    let counts: Vec<usize> = spans
        .par_iter()
        .map(|&(a, b)| block[a..b].iter().filter(|&&c| c == b'\n').count())
        .collect();
    let mut line = first_line;
    let firsts: Vec<usize> = counts
        .iter()
        .map(|c| {
            let l = line;
            line += c;
            l
        })
        .collect();
    spans
        .par_iter()
        .zip(firsts.par_iter())
        .map(|(&(a, b), &l)| parse_chunk(&block[a..b], l))
        .collect()
}

/// Iterate the lines of a block with their numbers: `(line number, text)`.
pub fn lines(block: &[u8], first_line: usize) -> impl Iterator<Item = (usize, &[u8])> {
    let body = block.strip_suffix(b"\n").unwrap_or(block);
    body.split(|&b| b == b'\n')
        .enumerate()
        .filter(|_| !block.is_empty())
        .map(move |(i, l)| (first_line + i, strip_cr(l)))
}

/// A fault at line `line`.
pub fn fault(line: usize, expected: impl Into<String>, found: impl Into<String>) -> Fault {
    Fault::new(At::Line(line), expected, found)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_tokens() {
        let v: Vec<_> = lines(b"a b\r\n\nc,d\n", 5).collect();
        assert_eq!(v, vec![(5, &b"a b"[..]), (6, &b""[..]), (7, &b"c,d"[..])]);
        assert_eq!(tokens(b" 1,2;3\t4 ", true).count(), 4);
        assert_eq!(tokens(b"1,2", false).count(), 1);
        assert_eq!(lines(b"", 1).count(), 0);
        assert_eq!(lines(b"x", 1).count(), 1);
    }

    #[test]
    fn numbers_accept_c_spellings() {
        assert_eq!(number(b"1e3"), Some(1000.0));
        assert!(number(b"nan").unwrap().is_nan());
        assert!(number(b"-inf").unwrap().is_infinite());
        assert_eq!(number(b"1.2.3"), None);
        assert_eq!(number(b"\xff"), None);
    }

    #[test]
    fn skip_records_counts_non_blank_lines() {
        let d = b"1\n\n2\n3\n";
        assert_eq!(skip_records(d, 0, 1, 2), Ok((5, 4)));
        assert_eq!(skip_records(d, 0, 1, 4), Err(3));
    }

    #[test]
    fn parallel_chunks_keep_line_numbers() {
        // 3 MB of lines "i\n": every chunk must see the right first line number.
        let mut d = Vec::new();
        for i in 0..400_000 {
            d.extend_from_slice(format!("{i}\n").as_bytes());
        }
        let parts = par_lines(&d, 0, d.len(), 1, |b, first| {
            for (line, l) in lines(b, first) {
                let v = number(l).ok_or_else(|| fault(line, "a number", show(l)))?;
                if v as usize + 1 != line {
                    return Err(fault(line, format!("{}", line - 1), format!("{v}")));
                }
            }
            Ok(lines(b, first).count())
        });
        assert!(parts.len() > 1 || rayon::current_num_threads() == 1);
        let total: usize = parts.into_iter().map(|r| r.unwrap()).sum();
        assert_eq!(total, 400_000);
    }
}
