//! Byte offsets ↔ LSP positions (0-based line, UTF-16 code units: the
//! protocol's default encoding, which every client supports).

use crate::diag::Span;
use lsp_types::{Position, Range};

/// Where each line of a text starts. Lines end at `\n`, `\r\n` or a lone
/// `\r`, as the protocol says.
#[derive(Debug, Clone)]
pub struct LineIndex {
    /// The start of each line and the end of its content (before its break).
    lines: Vec<(usize, usize)>,
    len: usize,
    /// Lines of the whole text, when only a prefix was indexed.
    total_lines: usize,
}

/// A position on a line the document does not have.
#[derive(Debug, Clone, PartialEq)]
pub struct PastTheEnd {
    pub line: u32,
    pub lines: usize,
}

impl std::fmt::Display for PastTheEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "line {} is past the end of the document ({} lines; lines count from 0)",
            self.line, self.lines
        )
    }
}

/// The line breaks of `text`: (content end, next line start).
fn breaks(text: &str) -> impl Iterator<Item = (usize, usize)> + '_ {
    let bytes = text.as_bytes();
    bytes.iter().enumerate().filter_map(move |(i, &b)| match b {
        b'\n' if i > 0 && bytes[i - 1] == b'\r' => Some((i - 1, i + 1)),
        b'\n' => Some((i, i + 1)),
        b'\r' if bytes.get(i + 1) != Some(&b'\n') => Some((i, i + 1)),
        _ => None,
    })
}

/// The number of lines of `text`.
pub fn line_count(text: &str) -> usize {
    1 + breaks(text).count()
}

impl LineIndex {
    pub fn new(text: &str) -> Self {
        Self::of_prefix(text, line_count(text))
    }

    /// The index of `prefix`, the part of a text of `total_lines` lines that
    /// is kept: positions on the lines after it mean the prefix's end.
    pub fn of_prefix(prefix: &str, total_lines: usize) -> Self {
        let mut lines = Vec::new();
        let mut start = 0;
        for (end, next) in breaks(prefix) {
            lines.push((start, end));
            start = next;
        }
        lines.push((start, prefix.len()));
        LineIndex {
            total_lines: total_lines.max(lines.len()),
            lines,
            len: prefix.len(),
        }
    }

    /// The byte offset of a position. A character past the end of its line
    /// means the line's end (as the protocol says); a line past the last
    /// one is an error.
    pub fn offset(&self, text: &str, p: Position) -> Result<usize, PastTheEnd> {
        let line = p.line as usize;
        let Some(&(start, end)) = self.lines.get(line) else {
            if line < self.total_lines {
                return Ok(self.len);
            }
            return Err(PastTheEnd {
                line: p.line,
                lines: self.total_lines,
            });
        };
        let mut units = 0u32;
        for (i, ch) in text[start..end].char_indices() {
            if units >= p.character {
                return Ok(start + i);
            }
            units += ch.len_utf16() as u32;
        }
        Ok(end)
    }

    pub fn position(&self, text: &str, offset: usize) -> Position {
        let mut offset = offset.min(self.len);
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let line = self.lines.partition_point(|&(s, _)| s <= offset) - 1;
        let (start, end) = self.lines[line];
        // Inside a `\r\n` break: the end of the line's content.
        let character = text[start..offset.min(end)]
            .chars()
            .map(char::len_utf16)
            .sum::<usize>();
        Position::new(line as u32, character as u32)
    }

    pub fn range(&self, text: &str, span: Span) -> Range {
        Range::new(
            self.position(text, span.start),
            self.position(text, span.end.max(span.start)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utf16_columns_round_trip() {
        let text = "ab\n\u{e9}\u{1f600}x\n";
        let ix = LineIndex::new(text);
        let x = text.find('x').expect("x");
        assert_eq!(ix.position(text, x), Position::new(1, 3));
        assert_eq!(ix.offset(text, Position::new(1, 3)), Ok(x));
        // Past the end of a line: the line's end; past the last line: an error.
        assert_eq!(ix.offset(text, Position::new(0, 99)), Ok(2));
        assert_eq!(ix.offset(text, Position::new(2, 0)), Ok(text.len()));
        assert!(ix.offset(text, Position::new(3, 0)).is_err());
    }

    #[test]
    fn cr_and_crlf_end_lines() {
        for text in ["a\rb\r\u{e9}x", "a\r\nb\r\n\u{e9}x", "a\nb\r\u{e9}x"] {
            let ix = LineIndex::new(text);
            let x = text.find('x').expect("x");
            assert_eq!(ix.position(text, x), Position::new(2, 1), "{text:?}");
            assert_eq!(ix.offset(text, Position::new(2, 1)), Ok(x), "{text:?}");
            let b = text.find('b').expect("b");
            assert_eq!(ix.offset(text, Position::new(1, 0)), Ok(b), "{text:?}");
            // A character past the end of line 0 is the line's end, before its break.
            assert_eq!(ix.offset(text, Position::new(0, 9)), Ok(1), "{text:?}");
        }
    }

    #[test]
    fn a_prefix_index_answers_for_the_whole_text() {
        let text = "ab\ncd\nef\n";
        let ix = LineIndex::of_prefix(&text[..4], 4);
        assert_eq!(ix.offset(&text[..4], Position::new(1, 1)), Ok(4));
        assert_eq!(ix.offset(&text[..4], Position::new(3, 0)), Ok(4));
        assert!(ix.offset(&text[..4], Position::new(4, 0)).is_err());
    }
}
