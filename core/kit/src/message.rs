//! Messages that quote user input, cut to size.

/// Longest word (run without spaces) of user text kept in a message.
const CLIP_WORD: usize = 80;
/// Longest message kept.
const CLIP_TOTAL: usize = 4000;

/// A name from user input (a node id, a port) in a message: one token however many spaces it
/// holds, so one over [`CLIP_WORD`] characters keeps its ends around `…(N characters)…`.
pub fn clip_name(name: &str) -> std::borrow::Cow<'_, str> {
    let n = name.chars().count();
    if n <= CLIP_WORD {
        return name.into();
    }
    let head: String = name.chars().take(CLIP_WORD / 2).collect();
    let tail: String = name.chars().skip(n - CLIP_WORD / 4).collect();
    format!("{head}…({n} characters)…{tail}").into()
}

/// A message with the user's text cut to size: a word over [`CLIP_WORD`] characters keeps its
/// ends around `…`, a message over [`CLIP_TOTAL`] its start, so a megabyte-long name or
/// string in a graph file is never echoed back whole.
pub fn clip(msg: &str) -> std::borrow::Cow<'_, str> {
    let long_word = msg.split(' ').any(|w| w.len() > CLIP_WORD);
    if !long_word && msg.len() <= CLIP_TOTAL {
        return msg.into();
    }
    let mut out = String::new();
    for (i, w) in msg.split(' ').enumerate() {
        if i > 0 {
            out.push(' ');
        }
        let n = w.chars().count();
        if n > CLIP_WORD {
            let head: String = w.chars().take(CLIP_WORD / 2).collect();
            let tail: String = w.chars().skip(n - CLIP_WORD / 4).collect();
            out.push_str(&format!("{head}…({} characters)…{tail}", n));
        } else {
            out.push_str(w);
        }
        if out.len() > CLIP_TOTAL {
            let mut end = CLIP_TOTAL;
            while !out.is_char_boundary(end) {
                end -= 1;
            }
            out.truncate(end);
            out.push_str(&format!("… ({} bytes in all)", msg.len()));
            break;
        }
    }
    out.into()
}
