//! The small part of Markdown a consent text uses — headings, paragraphs,
//! bullet and numbered lists, emphasis and strong emphasis — parsed into
//! blocks of styled spans, so that the lab window and the browser render
//! the same structure and neither shows a literal `#` or `*`.
//!
//! Anything else is text: a link `[words](url)` keeps its words and shows
//! the address in brackets (nothing is made clickable), code spans lose
//! their backticks, HTML is shown as written. The parser is one pass over
//! the lines and one over each block's characters, so its work is linear
//! in the text's length (a consent text is at most
//! [`MAX_CONSENT_BYTES`](super::definition::MAX_CONSENT_BYTES)).
//!
//! ```
//! use texsearch::experiment::markdown::{parse, Block};
//! let blocks = parse("# Consent\n\nYou may stop *at any time*.\n\n- one\n- two");
//! assert!(matches!(&blocks[0], Block::Heading { level: 1, .. }));
//! assert_eq!(blocks.len(), 4);
//! assert_eq!(blocks[0].plain_text(), "Consent");
//! ```

use serde::{Deserialize, Serialize};

/// A run of text in one style.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Span {
    /// The words.
    pub text: String,
    /// Emphasis (`*words*` or `_words_`): italic where the font has it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub emphasis: bool,
    /// Strong emphasis (`**words**` or `__words__`): bold.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub strong: bool,
}

/// A block of a Markdown text.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Block {
    /// `#` to `######` and a space: a heading of that level (1–6).
    Heading {
        /// 1 (largest) to 6.
        level: u8,
        /// Its text.
        spans: Vec<Span>,
    },
    /// Lines of text; single line breaks are spaces.
    Paragraph {
        /// Its text.
        spans: Vec<Span>,
    },
    /// A list item (`- `, `* `, `+ `, or `1. `); its continuation lines
    /// are indented.
    Item {
        /// What is shown before it: `•`, or the item's number and a dot.
        marker: String,
        /// Its text.
        spans: Vec<Span>,
    },
}

impl Block {
    /// The block's spans.
    #[must_use]
    pub fn spans(&self) -> &[Span] {
        match self {
            Block::Heading { spans, .. }
            | Block::Paragraph { spans }
            | Block::Item { spans, .. } => spans,
        }
    }

    /// Its words with no styling (a list item with its marker).
    #[must_use]
    pub fn plain_text(&self) -> String {
        let words: String = self.spans().iter().map(|s| s.text.as_str()).collect();
        match self {
            Block::Item { marker, .. } => format!("{marker} {words}"),
            _ => words,
        }
    }
}

/// A heading's level and text, if `line` is one.
fn heading(line: &str) -> Option<(u8, &str)> {
    let t = line.trim_start();
    if line.len() - t.len() > 3 {
        return None;
    }
    let hashes = t.bytes().take_while(|&b| b == b'#').count();
    let rest = &t[hashes..];
    if !(1..=6).contains(&hashes) || !(rest.is_empty() || rest.starts_with([' ', '\t'])) {
        return None;
    }
    Some((hashes as u8, rest.trim().trim_end_matches('#').trim_end()))
}

/// A list item's marker and text, if `line` starts one.
fn item(line: &str) -> Option<(String, &str)> {
    let t = line.trim_start();
    if line.len() - t.len() > 3 {
        return None;
    }
    for bullet in ["- ", "* ", "+ "] {
        if let Some(rest) = t.strip_prefix(bullet) {
            return Some(("•".into(), rest.trim()));
        }
    }
    let digits = t.bytes().take_while(u8::is_ascii_digit).count();
    if (1..=9).contains(&digits) {
        let rest = &t[digits..];
        for end in [". ", ") "] {
            if let Some(rest) = rest.strip_prefix(end) {
                return Some((format!("{}.", &t[..digits]), rest.trim()));
            }
        }
    }
    None
}

/// Parses `text` into blocks. Never fails: what is not Markdown is text.
#[must_use]
pub fn parse(text: &str) -> Vec<Block> {
    enum Open {
        None,
        Paragraph(String),
        Item(String, String),
    }
    fn close(open: &mut Open, blocks: &mut Vec<Block>) {
        match std::mem::replace(open, Open::None) {
            Open::None => {}
            Open::Paragraph(words) => blocks.push(Block::Paragraph {
                spans: inline(&words),
            }),
            Open::Item(marker, words) => blocks.push(Block::Item {
                marker,
                spans: inline(&words),
            }),
        }
    }
    let mut blocks = Vec::new();
    let mut open = Open::None;
    for line in text.lines() {
        if line.trim().is_empty() {
            close(&mut open, &mut blocks);
        } else if let Some((level, words)) = heading(line) {
            close(&mut open, &mut blocks);
            blocks.push(Block::Heading {
                level,
                spans: inline(words),
            });
        } else if let Some((marker, words)) = item(line) {
            close(&mut open, &mut blocks);
            open = Open::Item(marker, words.to_string());
        } else {
            match &mut open {
                Open::None => open = Open::Paragraph(line.trim().to_string()),
                Open::Paragraph(words) | Open::Item(_, words) => {
                    words.push(' ');
                    words.push_str(line.trim());
                }
            }
        }
    }
    close(&mut open, &mut blocks);
    blocks
}

/// The styled spans of one block's text: `**`/`__` toggle strong, `*`/`_`
/// emphasis (an `_` inside a word is a letter), `\` escapes the next
/// character, backticks are dropped, `[words](url)` becomes
/// `words (url)`. An emphasis left open at the end is closed there.
fn inline(text: &str) -> Vec<Span> {
    let chars: Vec<char> = text.chars().collect();
    let mut spans: Vec<Span> = Vec::new();
    let (mut emphasis, mut strong) = (false, false);
    let mut words = String::new();
    let flush = |words: &mut String, spans: &mut Vec<Span>, emphasis: bool, strong: bool| {
        if words.is_empty() {
            return;
        }
        match spans.last_mut() {
            Some(last) if last.emphasis == emphasis && last.strong == strong => {
                last.text.push_str(words);
            }
            _ => spans.push(Span {
                text: words.clone(),
                emphasis,
                strong,
            }),
        }
        words.clear();
    };
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        let prev_alnum = i > 0 && chars[i - 1].is_alphanumeric();
        match c {
            '\\' if next.is_some_and(|n| n.is_ascii_punctuation()) => {
                words.push(next.unwrap_or_default());
                i += 2;
                continue;
            }
            '`' => {}
            '*' | '_' if next == Some(c) => {
                flush(&mut words, &mut spans, emphasis, strong);
                strong = !strong;
                i += 2;
                continue;
            }
            '_' if prev_alnum && next.is_some_and(char::is_alphanumeric) => words.push(c),
            '*' | '_' => {
                let opens = next.is_some_and(|n| !n.is_whitespace());
                if emphasis || opens {
                    flush(&mut words, &mut spans, emphasis, strong);
                    emphasis = !emphasis;
                } else {
                    words.push(c);
                }
            }
            '[' => {
                if let Some((label, url, end)) = link(&chars, i) {
                    words.push_str(&label);
                    words.push_str(" (");
                    words.push_str(&url);
                    words.push(')');
                    i = end;
                    continue;
                }
                words.push(c);
            }
            _ => words.push(c),
        }
        i += 1;
    }
    flush(&mut words, &mut spans, emphasis, strong);
    spans
}

/// A link `[label](url)` starting at `chars[start]`: its label, address and
/// the index after it.
fn link(chars: &[char], start: usize) -> Option<(String, String, usize)> {
    let close = start + chars[start..].iter().position(|&c| c == ']')?;
    if chars.get(close + 1) != Some(&'(') {
        return None;
    }
    let end = close + 2 + chars[close + 2..].iter().position(|&c| c == ')')?;
    let label: String = chars[start + 1..close].iter().collect();
    let url: String = chars[close + 2..end].iter().collect();
    Some((label, url, end + 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn span(text: &str, emphasis: bool, strong: bool) -> Span {
        Span {
            text: text.into(),
            emphasis,
            strong,
        }
    }

    #[test]
    fn headings_paragraphs_and_lists_are_blocks() {
        let blocks = parse(
            "## What you do\n\nYou click on\nthe target.\n- first\n  goes on\n2. second\n#no heading",
        );
        assert_eq!(
            blocks,
            vec![
                Block::Heading {
                    level: 2,
                    spans: vec![span("What you do", false, false)]
                },
                Block::Paragraph {
                    spans: vec![span("You click on the target.", false, false)]
                },
                Block::Item {
                    marker: "•".into(),
                    spans: vec![span("first goes on", false, false)]
                },
                Block::Item {
                    marker: "2.".into(),
                    spans: vec![span("second #no heading", false, false)]
                },
            ]
        );
    }

    #[test]
    fn emphasis_strong_escapes_and_links() {
        assert_eq!(
            inline("a *b* **c** _d_ snake_case \\*e\\* 2 * 3 [site](https://x.org)"),
            vec![
                span("a ", false, false),
                span("b", true, false),
                span(" ", false, false),
                span("c", false, true),
                span(" ", false, false),
                span("d", true, false),
                span(" snake_case *e* 2 * 3 site (https://x.org)", false, false),
            ]
        );
        // An emphasis never closed ends with the block.
        assert_eq!(inline("**open"), vec![span("open", false, true)]);
    }

    #[test]
    fn plain_text_has_no_markdown_left() {
        let text = "# Title\n\n*Any* **text** with `code`.\n\n1. one";
        let plain: Vec<String> = parse(text).iter().map(Block::plain_text).collect();
        assert_eq!(plain, ["Title", "Any text with code.", "1. one"]);
    }
}
