//! `qsd fmt`: a spec in the canonical layout, comments kept.
//!
//! One item per line (a `streams` block one declaration per line, indented
//! four spaces), operators spaced, only the parentheses the grammar needs,
//! runs of blank lines between items collapsed to one, one final newline.
//! Lines are not wrapped. The grammar drops comments, so they are found in
//! the source by position: a comment on the line where an item ends stays
//! after it, any other before the item that follows it. An item with a
//! comment inside it (between two of its tokens) is kept as written, since
//! no position in the canonical layout would hold the comment; in a
//! `streams` block that holds per declaration.
//!
//! The result is checked before it is returned: it must parse to the same
//! syntax tree as the input, else formatting fails and nothing is written.

mod expr;

pub use expr::{expr as format_expr, number, stream_type};

use crate::diag::codes::Code;
use crate::diag::{Diagnostic, Span};
use crate::lang::ast::{Item, Spec, StreamDecl};
use crate::lang::parse;

const INDENT: &str = "    ";

/// Formats a spec's source. Fails with the parse error when it does not
/// parse (a spec with type errors formats fine: only the syntax matters).
pub fn format(source: &str) -> Result<String, Diagnostic> {
    let limit = crate::lang::limits::MAX_SPEC_BYTES;
    if source.len() > limit {
        return Err(Diagnostic::new(
            Code::Limit,
            Span::new(0, 0),
            format!("the spec is larger than the limit of {limit} bytes"),
        )
        .label("not formatted")
        .help("a spec this large is machine-written: split it, or use index families"));
    }
    let spec = parse::parse(source)?;
    let comments = comments(source);
    let mut out = Layout::default();
    let mut pos = 0;
    for (item, span) in spec.items.iter().zip(&spec.item_spans) {
        out.gap(source, pos, span.start, &comments, "");
        out.item(source, item, *span, &comments);
        pos = span.end;
    }
    out.gap(source, pos, source.len(), &comments, "");
    let text = out.finish();
    verify(&spec, &text)?;
    Ok(text)
}

/// Refuses output that does not parse back to the input's syntax tree
/// (a printer bug must not reach a user's file).
fn verify(spec: &Spec, text: &str) -> Result<(), Diagnostic> {
    let same = parse::parse(text).is_ok_and(|again| shape(&again) == shape(spec));
    if same {
        return Ok(());
    }
    Err(Diagnostic::new(
        Code::Syntax,
        Span::new(0, 0),
        "internal error: the formatted text would change the spec's meaning",
    )
    .label("left unchanged")
    .help("please report this spec; the file was not modified"))
}

/// The syntax tree with its positions blanked out: two sources with equal
/// shapes are the same spec.
fn shape(spec: &Spec) -> String {
    let items = format!("{:?}", spec.items);
    let mut out = String::with_capacity(items.len());
    let mut rest = items.as_str();
    while let Some(at) = rest.find("Span {") {
        out.push_str(&rest[..at]);
        let close = rest[at..].find('}').map_or(rest.len(), |c| at + c + 1);
        rest = &rest[close..];
    }
    out.push_str(rest);
    out
}

/// Every comment's span, `#` to the end of its line (the language has no
/// string literals, so every `#` starts one).
fn comments(source: &str) -> Vec<Span> {
    let bytes = source.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'#' {
            let end = source[i..]
                .find(['\n', '\r'])
                .map_or(source.len(), |n| i + n);
            out.push(Span::new(i, end));
            i = end;
        } else {
            i += 1;
        }
    }
    out
}

fn inside(comments: &[Span], from: usize, to: usize) -> impl Iterator<Item = &Span> {
    let first = comments.partition_point(|c| c.start < from);
    comments[first..].iter().take_while(move |c| c.start < to)
}

/// The output under construction, as lines.
#[derive(Default)]
struct Layout {
    lines: Vec<String>,
    /// Where the innermost open block's lines start: no blank line opens
    /// or closes a block.
    block_start: usize,
}

/// The line breaks in `s`: `\n`, `\r\n` or a lone `\r`.
fn line_breaks(s: &str) -> usize {
    s.matches('\n').count() + s.matches('\r').count() - s.matches("\r\n").count()
}

impl Layout {
    /// Places the comments of the source between two items (or tokens of a
    /// block) and the blank lines that separate them.
    fn gap(&mut self, src: &str, from: usize, to: usize, comments: &[Span], indent: &str) {
        let mut pos = from;
        for c in inside(comments, from, to) {
            let newlines = line_breaks(&src[pos..c.start]);
            let text = src[c.start..c.end].trim_end();
            // On the line of the item (or `{`) before it: a trailing comment.
            if newlines == 0 && !self.lines.is_empty() {
                let last = self.lines.last_mut().expect("non-empty");
                last.push(' ');
                last.push_str(text);
            } else {
                self.blank_if(newlines >= 2);
                self.lines.push(format!("{indent}{text}"));
            }
            pos = c.end;
        }
        let newlines = line_breaks(&src[pos..to]);
        self.blank_if(newlines >= 2 && to < src.len());
    }

    /// A blank line, when asked for and something of this block precedes it.
    fn blank_if(&mut self, wanted: bool) {
        if wanted && self.lines.len() > self.block_start {
            self.lines.push(String::new());
        }
    }

    fn item(&mut self, src: &str, item: &Item, span: Span, comments: &[Span]) {
        if let Item::Streams { decls, .. } = item {
            if self.streams(src, decls, span, comments) {
                return;
            }
        } else if inside(comments, span.start, span.end).next().is_none() {
            self.lines.push(expr::item_line(item));
            return;
        }
        // A comment between the item's tokens: keep the item as written.
        self.lines.extend(
            src[span.start..span.end]
                .lines()
                .map(|l| l.trim_end().to_string()),
        );
    }

    /// A `streams` block, one declaration per line. Returns false (and
    /// writes nothing) when a declaration has a comment inside it.
    fn streams(&mut self, src: &str, decls: &[StreamDecl], span: Span, comments: &[Span]) -> bool {
        let interior = |d: &StreamDecl| {
            let span = parse::trim_trivia(src, d.span);
            inside(comments, span.start, span.end).next().is_some()
        };
        if decls.iter().any(interior) {
            return false;
        }
        if decls.is_empty() && inside(comments, span.start, span.end).next().is_none() {
            self.lines.push("streams {}".to_string());
            return true;
        }
        self.lines.push("streams {".to_string());
        let outer = std::mem::replace(&mut self.block_start, self.lines.len());
        // The block's text after `{`: its first token is the brace.
        let open = src[span.start..span.end]
            .find('{')
            .map_or(span.start, |i| span.start + i + 1);
        let close = span.end - 1;
        let mut pos = open;
        for d in decls {
            self.gap(src, pos, d.span.start, comments, INDENT);
            self.lines.push(format!("{INDENT}{}", expr::stream_decl(d)));
            pos = parse::trim_trivia(src, d.span).end;
        }
        self.gap_before_close(src, pos, close, comments);
        self.block_start = outer;
        self.lines.push("}".to_string());
        true
    }

    /// The comments between a block's last declaration and its `}`.
    fn gap_before_close(&mut self, src: &str, from: usize, to: usize, comments: &[Span]) {
        self.gap(src, from, to, comments, INDENT);
        while self.lines.len() > self.block_start && self.lines.last().is_some_and(String::is_empty)
        {
            self.lines.pop();
        }
    }

    fn finish(mut self) -> String {
        while self.lines.last().is_some_and(String::is_empty) {
            self.lines.pop();
        }
        if self.lines.is_empty() {
            return String::new();
        }
        let mut text = self.lines.join("\n");
        text.push('\n');
        text
    }
}

#[cfg(test)]
mod tests;
