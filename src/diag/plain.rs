//! The plain rendering: what a report falls back to when miette cannot draw
//! its snippet safely.
//!
//! miette's graphical handler pads label lines with `{:width$}` and panics
//! ("Formatting argument out of range") once a column passes 65,535, and it
//! draws every line a label covers. Machine-written specs (one 200 KB line,
//! a span over thousands of lines) reach both. The plain rendering shows the
//! same code, message, location, label and help with a bounded excerpt of the
//! line, so its size does not depend on the input's.

use super::{line_col, Diagnostic, Span};
use std::fmt::Write;

/// Longest source line (in bytes) miette is asked to draw. Hand-written
/// specs keep lines well under 200 characters; 1,000 leaves room for
/// generated ones while keeping every column far below miette's 65,535.
pub const MAX_DRAWN_LINE: usize = 1_000;

/// Most source lines one label may cover before the plain rendering is used.
pub const MAX_DRAWN_LINES: usize = 40;

/// Characters of context shown on each side of the span in an excerpt.
const EXCERPT_SIDE: usize = 40;

/// Whether miette can draw every label of `d` over `source`: each line it
/// would show (the labelled lines and one line of context either side) is
/// short, and no label covers too many lines.
pub fn fits_miette(d: &Diagnostic, source: &str) -> bool {
    std::iter::once(d.span)
        .chain(d.related.iter().map(|(s, _)| *s))
        .all(|s| span_fits(s, source))
}

fn span_fits(span: Span, source: &str) -> bool {
    let start = floor_boundary(source, span.start);
    let end = floor_boundary(source, span.end.max(span.start));
    // One line of context before and after, as miette draws it.
    let first = line_start(source, line_start(source, start).saturating_sub(1));
    let last = line_end(source, (line_end(source, end) + 1).min(source.len()));
    let shown = &source[first..last];
    shown.lines().count() <= MAX_DRAWN_LINES + 2
        && shown.split('\n').all(|l| l.len() <= MAX_DRAWN_LINE)
}

/// The plain report: `error[code]: message`, `--> file:line:column`, an
/// excerpt of the line around the span with a caret, the label and help.
pub fn render(d: &Diagnostic, file: &str, source: &str) -> String {
    let severity = match d.severity() {
        super::codes::Severity::Error => "error",
        super::codes::Severity::Warning => "warning",
    };
    let mut out = String::new();
    let _ = writeln!(out, "{severity}[{}]: {}", d.code.id(), d.message);
    excerpt(&mut out, file, source, d.span, &d.label);
    for (span, label) in &d.related {
        excerpt(&mut out, file, source, *span, label);
    }
    if let Some(help) = &d.help {
        let _ = writeln!(out, "  help: {help}");
    }
    out
}

/// `--> file:line:column` and a bounded excerpt of the span's line.
fn excerpt(out: &mut String, file: &str, source: &str, span: Span, label: &str) {
    let at = floor_boundary(source, span.start);
    let (line, column) = line_col(source, at);
    let _ = writeln!(out, "  --> {file}:{line}:{column}");
    let text = &source[line_start(source, at)..line_end(source, at)];
    let col = column - 1;
    let skip = col.saturating_sub(EXCERPT_SIDE);
    let shown: String = text.chars().skip(skip).take(2 * EXCERPT_SIDE).collect();
    let more_before = if skip > 0 { "…" } else { "" };
    let more_after = if text.chars().count() > skip + 2 * EXCERPT_SIDE {
        "…"
    } else {
        ""
    };
    let _ = writeln!(out, "   | {more_before}{shown}{more_after}");
    let pad = col - skip + more_before.chars().count();
    let _ = writeln!(out, "   | {:pad$}^ {label}", "");
}

fn line_start(source: &str, at: usize) -> usize {
    source[..at].rfind('\n').map_or(0, |p| p + 1)
}

fn line_end(source: &str, at: usize) -> usize {
    source[at..].find('\n').map_or(source.len(), |p| at + p)
}

/// The largest char boundary at or below `at` (spans are clamped to the source).
fn floor_boundary(source: &str, at: usize) -> usize {
    let mut at = at.min(source.len());
    while !source.is_char_boundary(at) {
        at -= 1;
    }
    at
}

/// `text` cut to at most `max` bytes on a char boundary, with `…` when cut:
/// messages quote names, and a name may be as long as the input.
pub fn clip(text: &str, max: usize) -> std::borrow::Cow<'_, str> {
    if text.len() <= max {
        return text.into();
    }
    format!("{}…", &text[..floor_boundary(text, max)]).into()
}
