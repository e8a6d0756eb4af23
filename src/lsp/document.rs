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

pub struct Document {
    pub uri: Url,
    pub version: i32,
    pub lines: LineIndex,
    /// What `qsd check` sees: the text is `checked.source`.
    pub checked: Checked,
    /// The schema of the last version whose `env` / `streams` resolved: while
    /// a line is being typed the spec does not parse, and completion still
    /// needs the stream names.
    pub schema: Option<Schema>,
}

impl Document {
    pub fn new(uri: Url, version: i32, text: String, previous: Option<Schema>) -> Self {
        let checked = lang::check_source(&text);
        let schema = checked.index.schema.clone().or(previous);
        Document {
            uri,
            version,
            lines: LineIndex::new(&checked.source),
            checked,
            schema,
        }
    }

    pub fn text(&self) -> &str {
        &self.checked.source
    }

    /// The front end's diagnostics, as `qsd check` reports them.
    pub fn diagnostics(&self) -> Vec<lsp::Diagnostic> {
        self.checked
            .diagnostics
            .iter()
            .map(|d| self.diagnostic(d))
            .collect()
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
