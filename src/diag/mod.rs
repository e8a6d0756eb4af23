//! Diagnostics as plain data, rendered in one place.
//!
//! Every stage returns [`Diagnostic`] values; nothing formats text on the
//! way. [`render`] turns them into miette reports (human output) and
//! [`Diagnostic::to_json`] into the `--format json` objects.

pub mod codes;
mod plain;
mod span;

pub use plain::{clip, MAX_DRAWN_LINE, MAX_DRAWN_LINES};

pub use span::Span;

use codes::{Code, Severity};
use miette::{GraphicalReportHandler, GraphicalTheme, LabeledSpan, NamedSource};

/// One error or warning, pointing into the spec's source.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    pub code: Code,
    pub message: String,
    /// The primary span, with its label.
    pub span: Span,
    pub label: String,
    /// More places worth pointing at (e.g. the first definition of a duplicate).
    pub related: Vec<(Span, String)>,
    pub help: Option<String>,
}

impl Diagnostic {
    pub fn new(code: Code, span: Span, message: impl Into<String>) -> Self {
        Diagnostic {
            code,
            message: message.into(),
            span,
            label: String::new(),
            related: Vec::new(),
            help: None,
        }
    }
    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = label.into();
        self
    }
    pub fn help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }
    pub fn related(mut self, span: Span, label: impl Into<String>) -> Self {
        self.related.push((span, label.into()));
        self
    }
    pub fn severity(&self) -> Severity {
        self.code.severity()
    }
    pub fn is_error(&self) -> bool {
        self.severity() == Severity::Error
    }

    /// The `--format json` object; `line` and `column` are 1-based
    /// (columns count characters).
    pub fn to_json(&self, source: &str) -> serde_json::Value {
        let (line, column) = line_col(source, self.span.start);
        serde_json::json!({
            "code": self.code.id(),
            "severity": self.severity(),
            "message": self.message,
            "line": line,
            "column": column,
            "span": [self.span.start, self.span.end],
            "help": self.help,
        })
    }
}

/// 1-based line and column (in characters) of a byte offset.
pub fn line_col(source: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(source.len());
    let before = &source.as_bytes()[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let column = String::from_utf8_lossy(&before[line_start..])
        .chars()
        .count()
        + 1;
    (line, column)
}

/// How reports are drawn: tests fix the theme and width so snapshots are stable.
#[derive(Debug, Clone, Copy)]
pub struct Style {
    pub color: bool,
    pub width: usize,
}

impl Style {
    /// Plain unicode, 100 columns: used by snapshot tests and non-terminals.
    pub const PLAIN: Style = Style {
        color: false,
        width: 100,
    };
}

#[derive(Debug)]
struct Report<'a> {
    diag: &'a Diagnostic,
    source: NamedSource<String>,
}

impl std::fmt::Display for Report<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.diag.message)
    }
}

impl std::error::Error for Report<'_> {}

impl miette::Diagnostic for Report<'_> {
    fn code<'b>(&'b self) -> Option<Box<dyn std::fmt::Display + 'b>> {
        Some(Box::new(self.diag.code.id()))
    }
    fn severity(&self) -> Option<miette::Severity> {
        Some(match self.diag.severity() {
            Severity::Error => miette::Severity::Error,
            Severity::Warning => miette::Severity::Warning,
        })
    }
    fn help<'b>(&'b self) -> Option<Box<dyn std::fmt::Display + 'b>> {
        self.diag
            .help
            .as_ref()
            .map(|h| Box::new(h) as Box<dyn std::fmt::Display>)
    }
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        Some(&self.source)
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = LabeledSpan> + '_>> {
        let len = self.source.inner().len();
        let clamp = move |s: Span| {
            let start = s.start.min(len);
            (start, s.end.min(len).saturating_sub(start))
        };
        let d = self.diag;
        let primary = {
            let (start, n) = clamp(d.span);
            let label = (!d.label.is_empty()).then(|| d.label.clone());
            LabeledSpan::new_primary_with_span(label, (start, n))
        };
        let rest = d.related.iter().map(move |(s, l)| {
            let (start, n) = clamp(*s);
            LabeledSpan::new_with_span(Some(l.clone()), (start, n))
        });
        Some(Box::new(std::iter::once(primary).chain(rest)))
    }
}

/// Longest message, label or help text (in bytes) a report prints: they
/// quote names from the source, which may be as long as the file.
pub const MAX_TEXT: usize = 500;

/// Most diagnostics reported per file; the rest are counted in one line.
/// A hand-written spec with more than a few dozen errors has one cause
/// (a missing `env`, a renamed stream) that the first ones show.
pub const MAX_REPORTED: usize = 50;

/// Renders one diagnostic over `source` (named `file`): a miette report, or
/// a plain one with a bounded excerpt where miette cannot draw the snippet
/// (very long lines, huge spans; see `plain`). Never panics and never prints
/// more than a few kilobytes, whatever the input.
pub fn render(diag: &Diagnostic, file: &str, source: &str, style: Style) -> String {
    let clipped = Diagnostic {
        message: plain::clip(&diag.message, MAX_TEXT).into_owned(),
        label: plain::clip(&diag.label, MAX_TEXT).into_owned(),
        related: (diag.related.iter())
            .map(|(s, l)| (*s, plain::clip(l, MAX_TEXT).into_owned()))
            .collect(),
        help: (diag.help.as_deref()).map(|h| plain::clip(h, MAX_TEXT).into_owned()),
        ..diag.clone()
    };
    if !plain::fits_miette(&clipped, source) {
        return plain::render(&clipped, file, source);
    }
    render_miette(&clipped, file, source, style)
}

/// Renders the diagnostics of one file, at most [`MAX_REPORTED`] of them,
/// then one line counting the rest.
pub fn render_all<'a>(
    diags: impl IntoIterator<Item = &'a Diagnostic>,
    file: &str,
    source: &str,
    style: Style,
) -> String {
    let (mut out, mut errors, mut warnings) = (String::new(), 0, 0);
    for (i, d) in diags.into_iter().enumerate() {
        if i < MAX_REPORTED {
            out.push_str(&render(d, file, source, style));
        } else if d.is_error() {
            errors += 1;
        } else {
            warnings += 1;
        }
    }
    if errors + warnings > 0 {
        out.push_str(&format!(
            "… and {} more in {file} ({errors} errors, {warnings} warnings): \
             fix the first ones and check again\n",
            errors + warnings
        ));
    }
    out
}

fn render_miette(diag: &Diagnostic, file: &str, source: &str, style: Style) -> String {
    let theme = if style.color {
        GraphicalTheme::unicode()
    } else {
        GraphicalTheme::unicode_nocolor()
    };
    let handler = GraphicalReportHandler::new_themed(theme).with_width(style.width);
    let report = Report {
        diag,
        source: NamedSource::new(file, source.to_string()),
    };
    let mut out = String::new();
    if handler.render_report(&mut out, &report).is_err() {
        // Rendering into a String cannot fail short of a formatter bug; keep the report anyway.
        out = plain::render(diag, file, source);
    }
    out
}

/// Closest candidate to `name` among `candidates`, for "did you mean".
pub fn did_you_mean<'a>(
    name: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let candidates: Vec<&'a str> = candidates.into_iter().collect();
    let best = crate::suggest::closest(name, candidates.iter().copied())?;
    candidates.into_iter().find(|c| *c == best)
}
