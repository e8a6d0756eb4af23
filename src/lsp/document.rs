//! One open document: its text, the front end's result on it, and the
//! diagnostics in the protocol's terms.

use super::position::LineIndex;
use crate::diag::codes::Severity;
use crate::diag::Diagnostic;
use crate::lang::{self, Checked};
use crate::schema::Schema;
use lsp_types::{
    self as lsp, DiagnosticRelatedInformation, DiagnosticSeverity, Location, NumberOrString, Url,
};

/// The most diagnostics sent for one document: a machine-written spec can
/// have one per line, and tens of thousands help nobody while they cost the
/// editor (and the server) seconds and hundreds of MB of JSON.
pub const MAX_PUBLISHED: usize = 1000;

pub struct Document {
    pub uri: Url,
    pub version: i32,
    /// The text the front end reads: all of it, or the first
    /// [`lang::limits::MAX_SPEC_BYTES`] of a larger one (which it refuses),
    /// so memory is bounded by what is checked.
    text: String,
    /// Whether `text` is a prefix of what the editor sent.
    pub truncated: bool,
    pub lines: LineIndex,
    /// What `qsd check` reports on the text, with the statements that parse
    /// checked even when others do not ([`lang::check_recovering`]).
    pub checked: Checked,
    /// The schema of this text's `env` / `streams`.
    pub schema: Option<Schema>,
}

impl Document {
    pub fn new(uri: Url, version: i32, mut text: String) -> Self {
        let checked = lang::check_recovering(&text);
        let schema = checked.index.schema.clone();
        let total_lines = super::position::line_count(&text);
        let truncated = text.len() > lang::limits::MAX_SPEC_BYTES;
        if truncated {
            let mut end = lang::limits::MAX_SPEC_BYTES;
            while !text.is_char_boundary(end) {
                end -= 1;
            }
            text.truncate(end);
            text.shrink_to_fit();
        }
        Document {
            uri,
            version,
            lines: LineIndex::of_prefix(&text, total_lines),
            text,
            truncated,
            checked,
            schema,
        }
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    /// The front end's diagnostics, as `qsd check` reports them.
    /// The first [`MAX_PUBLISHED`] of them.
    pub fn diagnostics(&self) -> Vec<lsp::Diagnostic> {
        self.checked
            .diagnostics
            .iter()
            .take(MAX_PUBLISHED)
            .map(|d| self.diagnostic(d))
            .collect()
    }

    /// What the editor is sent: [`Self::diagnostics`], and a note after the
    /// last one when there were more.
    pub fn published(&self) -> Vec<lsp::Diagnostic> {
        let mut out = self.diagnostics();
        let more = self.checked.diagnostics.len().saturating_sub(MAX_PUBLISHED);
        if let Some(last) = out.last().filter(|_| more > 0) {
            out.push(lsp::Diagnostic {
                range: last.range,
                severity: Some(DiagnosticSeverity::INFORMATION),
                source: Some("qsd".into()),
                message: format!(
                    "{more} more diagnostics after this one are not shown (`qsd check` lists them all)"
                ),
                ..lsp::Diagnostic::default()
            });
        }
        out
    }

    fn diagnostic(&self, d: &Diagnostic) -> lsp::Diagnostic {
        let text = self.text();
        let location = |span| Location::new(self.uri.clone(), self.lines.range(text, span));
        let mut related: Vec<_> = d
            .related
            .iter()
            .map(|(span, label)| DiagnosticRelatedInformation {
                location: location(*span),
                message: label.clone(),
            })
            .collect();
        if let Some(help) = &d.help {
            related.push(DiagnosticRelatedInformation {
                location: location(d.span),
                message: format!("help: {help}"),
            });
        }
        lsp::Diagnostic {
            range: self.lines.range(text, d.span),
            severity: Some(match d.severity() {
                Severity::Error => DiagnosticSeverity::ERROR,
                Severity::Warning => DiagnosticSeverity::WARNING,
            }),
            code: Some(NumberOrString::String(d.code.id().to_string())),
            code_description: None,
            source: Some("qsd".into()),
            message: d.message.clone(),
            related_information: (!related.is_empty()).then_some(related),
            tags: None,
            data: Some(serde_json::json!({
                "explain": d.code.explanation(),
                "fix": suggestion(d),
            })),
        }
    }
}

/// The replacement a diagnostic's help proposes for exactly its span: "did
/// you mean `X`?", and "write `action has X`" for a bare discrete name.
pub fn suggestion(d: &Diagnostic) -> Option<String> {
    let help = d.help.as_deref()?;
    let offers = ["did you mean `", ": write `"];
    let at = offers
        .iter()
        .find_map(|o| help.find(o).map(|i| i + o.len()))?;
    let end = help[at..].find('`')?;
    Some(help[at..at + end].to_string())
}

/// A document of `text` at `file:///a.bd`, for tests.
#[cfg(test)]
pub fn test_doc(text: &str) -> Document {
    Document::new(Url::parse("file:///a.bd").expect("a URI"), 1, text.into())
}
