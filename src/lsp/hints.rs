//! Inlay hints (each BD's dimension and inferred range, from the checker)
//! and signature help for calls (from [`crate::lang::functions`]).

use super::document::Document;
use crate::lang::check::DefKind;
use crate::lang::functions;
use lsp_types::{
    InlayHint, InlayHintKind, InlayHintLabel, ParameterInformation, ParameterLabel, Range,
    SignatureHelp, SignatureInformation,
};

/// `: dim 1 · [0, 1]` after each BD's name within `range`.
pub fn inlay_hints(doc: &Document, range: Range) -> Vec<InlayHint> {
    let text = doc.text();
    doc.checked
        .index
        .defs
        .iter()
        .filter(|d| d.kind == DefKind::Bd)
        .filter_map(|d| {
            let (span, bd, value) = (d.span?, d.bd.as_ref()?, d.value.as_ref()?);
            let at = doc.lines.position(text, span.end);
            (range.start <= at && at <= range.end).then(|| InlayHint {
                position: at,
                label: InlayHintLabel::String(format!(": dim {} · {}", bd.dim, value.range)),
                kind: Some(InlayHintKind::TYPE),
                text_edits: None,
                tooltip: None,
                padding_left: None,
                padding_right: Some(true),
                data: None,
            })
        })
        .collect()
}

/// The call whose argument list holds `offset`: its name and the index of
/// the argument the cursor is in.
fn enclosing_call(text: &str, offset: usize) -> Option<(&str, u32)> {
    let bytes = text.as_bytes();
    let (mut depth, mut commas) = (0usize, 0u32);
    let mut i = offset;
    // Back to the `(` open at the cursor (a comment cannot precede code on
    // its line, and the caller refuses a cursor inside one).
    while i > 0 {
        i -= 1;
        match bytes[i] {
            b')' | b']' | b'}' => depth += 1,
            b'[' | b'{' if depth == 0 => return None,
            b'(' | b'[' | b'{' if depth > 0 => depth -= 1,
            b'(' => {
                let head = text[..i].trim_end();
                let start = head
                    .rfind(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                    .map_or(0, |p| p + 1);
                let name = &head[start..];
                return (!name.is_empty()).then_some((name, commas));
            }
            b',' if depth == 0 => commas += 1,
            b'\n' | b'\r' if line_is_item(text, i + 1) => return None,
            _ => {}
        }
    }
    None
}

/// Whether the line starting at `at` starts an item (a call cannot span it).
fn line_is_item(text: &str, at: usize) -> bool {
    let line = text[at..].trim_start();
    ["env", "streams", "const", "let", "bd"].iter().any(|k| {
        line.strip_prefix(k)
            .is_some_and(|r| !r.starts_with(|c: char| c.is_ascii_alphanumeric() || c == '_'))
    })
}

pub fn signature_help(doc: &Document, offset: usize) -> Option<SignatureHelp> {
    let text = doc.text();
    let line_start = text[..offset].rfind(['\n', '\r']).map_or(0, |i| i + 1);
    if text[line_start..offset].contains('#') {
        return None;
    }
    let (name, argument) = enclosing_call(text, offset)?;
    let forms: Vec<functions::Function> = functions::all().filter(|f| f.name == name).collect();
    let active = functions::lookup(name, argument as usize + 1)?;
    let signatures = forms
        .iter()
        .map(|f| {
            let (label, doc) = f
                .signature
                .split_once("): ")
                .map_or((f.signature, ""), |(l, d)| (l, d));
            let label = if label.ends_with(')') {
                label.to_string()
            } else {
                format!("{label})")
            };
            let inner = &label[label.find('(').map_or(0, |i| i + 1)..label.len() - 1];
            let parameters = inner
                .split(", ")
                .filter(|p| !p.is_empty())
                .map(|p| ParameterInformation {
                    label: ParameterLabel::Simple(p.to_string()),
                    documentation: None,
                })
                .collect();
            SignatureInformation {
                label,
                documentation: (!doc.is_empty())
                    .then(|| lsp_types::Documentation::String(doc.to_string())),
                parameters: Some(parameters),
                active_parameter: None,
            }
        })
        .collect();
    Some(SignatureHelp {
        signatures,
        active_signature: forms
            .iter()
            .position(|f| f.arity() == active.arity() && f.is_aggregate() == active.is_aggregate())
            .map(|i| i as u32),
        active_parameter: Some(argument),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::lsp::document::test_doc as doc;

    #[test]
    fn each_bd_gets_its_dimension_and_range() {
        let text =
            "env atari\nlet f = count(action has FIRE)\nbd a = f / len\nbd v = [mean(lives), 1]\n";
        let d = doc(text);
        let whole = Range::new(
            lsp_types::Position::new(0, 0),
            lsp_types::Position::new(9, 0),
        );
        let labels: Vec<String> = inlay_hints(&d, whole)
            .into_iter()
            .map(|h| match h.label {
                InlayHintLabel::String(s) => {
                    format!("{}:{} {s}", h.position.line, h.position.character)
                }
                InlayHintLabel::LabelParts(_) => unreachable!("plain labels"),
            })
            .collect();
        assert_eq!(labels, ["2:4 : dim 1 · [0, 1]", "3:4 : dim 2 · [0, 255]"]);
        let first_line = Range::new(
            lsp_types::Position::new(0, 0),
            lsp_types::Position::new(2, 0),
        );
        assert!(inlay_hints(&d, first_line).is_empty());
    }

    #[test]
    fn signature_help_names_the_call_and_the_argument() {
        let text = "env atari\nbd a = mean(clamp(lives, 0, ";
        let d = doc(text);
        let h = signature_help(&d, text.len()).expect("in clamp");
        assert_eq!(h.signatures[0].label, "clamp(x, lo, hi)");
        assert_eq!(h.active_parameter, Some(2));
        let at = text.find("clamp").expect("clamp");
        let h = signature_help(&d, at).expect("in mean");
        assert_eq!(h.signatures[0].label, "mean(e [where p])");
        assert_eq!(h.active_parameter, Some(0));
        // `max` has two forms: the aggregate for one argument, pointwise for two.
        let text = "env atari\nbd a = max(lives, ";
        let h = signature_help(&doc(text), text.len()).expect("in max");
        assert_eq!(h.signatures.len(), 2);
        let active = &h.signatures[h.active_signature.expect("one") as usize];
        assert_eq!(
            active.parameters.as_ref().map(Vec::len),
            Some(2),
            "{active:?}"
        );
        let comment = "env atari\nbd a = 1 # mean(";
        assert!(signature_help(&doc(comment), comment.len()).is_none());
    }
}
