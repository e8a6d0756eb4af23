//! Byte offsets ↔ LSP positions (0-based line, UTF-16 code units: the
//! protocol's default encoding, which every client supports).

use crate::diag::Span;
use lsp_types::{Position, Range};

/// Where each line of a text starts.
#[derive(Debug, Clone)]
pub struct LineIndex {
    starts: Vec<usize>,
    len: usize,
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

impl LineIndex {
    pub fn new(text: &str) -> Self {
        let starts = std::iter::once(0)
            .chain(text.match_indices('\n').map(|(i, _)| i + 1))
            .collect();
        LineIndex {
            starts,
            len: text.len(),
        }
    }

    /// The byte offset of a position. A character past the end of its line
    /// means the line's end (as the protocol says); a line past the last
    /// one is an error.
    pub fn offset(&self, text: &str, p: Position) -> Result<usize, PastTheEnd> {
        let line = p.line as usize;
        let Some(&start) = self.starts.get(line) else {
            return Err(PastTheEnd {
                line: p.line,
                lines: self.starts.len(),
            });
        };
        let end = self.starts.get(line + 1).map_or(self.len, |&n| n - 1);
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
        let line = self.starts.partition_point(|&s| s <= offset) - 1;
        let start = self.starts[line];
        let character = text[start..offset]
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
}
