//! Rename of a `let`, `const` or BD: its definition and every use, from the
//! checker's side table. A rename the server cannot make exactly is refused
//! with the reason (a name that is not an identifier, a keyword, a name in
//! use, or a use in a statement that does not parse and is therefore not in
//! the table).

use super::document::Document;
use crate::diag::Span;
use crate::lang::check::DefKind;
use lsp_types::{PrepareRenameResponse, TextEdit, WorkspaceEdit};
use std::collections::HashMap;

/// The words the grammar reserves (`grammar/bd.pest`'s `keyword`).
pub const KEYWORDS: &[&str] = &[
    "env",
    "streams",
    "const",
    "let",
    "bd",
    "scale",
    "normalize",
    "in",
    "where",
    "if",
    "then",
    "else",
    "and",
    "or",
    "not",
    "has",
    "true",
    "false",
    "number",
    "bool",
    "vector",
    "discrete",
];

/// The definition a rename at `offset` would change.
fn renamable(doc: &Document, offset: usize) -> Option<usize> {
    let ix = &doc.checked.index;
    let def = ix.def_at(offset)?;
    matches!(
        ix.defs[def].kind,
        DefKind::Let | DefKind::Const | DefKind::Bd
    )
    .then_some(def)
}

/// The span of the name at `offset`, when it can be renamed.
pub fn prepare(doc: &Document, offset: usize) -> Option<PrepareRenameResponse> {
    let ix = &doc.checked.index;
    let def = renamable(doc, offset)?;
    let span = ix
        .uses(def)
        .chain(ix.defs[def].span)
        .find(|s| s.start <= offset && offset <= s.end)?;
    Some(PrepareRenameResponse::Range(
        doc.lines.range(doc.text(), span),
    ))
}

pub fn rename(doc: &Document, offset: usize, new: &str) -> Result<Option<WorkspaceEdit>, String> {
    let ix = &doc.checked.index;
    let Some(def) = renamable(doc, offset) else {
        return Ok(None);
    };
    let old = &ix.defs[def].name;
    let is_ident = new.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
        && new.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !is_ident {
        return Err(format!(
            "`{new}` is not a name (letters, digits and `_`, not starting with a digit)"
        ));
    }
    if KEYWORDS.contains(&new) {
        return Err(format!("`{new}` is a keyword"));
    }
    let taken = ix.defs.iter().any(|d| d.name == new)
        || crate::lang::check::RESERVED.contains(&new)
        || crate::lang::functions::lookup(new, 1).is_some();
    if taken && new != old {
        return Err(format!("`{new}` is already a name in this spec"));
    }
    if let Some(line) = broken_use(doc, old) {
        return Err(format!(
            "line {line} does not parse and may use `{old}`: fix it first, so every use is renamed"
        ));
    }
    let text = doc.text();
    let edits = ix.defs[def]
        .span
        .into_iter()
        .chain(ix.uses(def))
        .map(|s| TextEdit::new(doc.lines.range(text, s), new.to_string()))
        .collect();
    Ok(Some(WorkspaceEdit::new(HashMap::from([(
        doc.uri.clone(),
        edits,
    )]))))
}

/// The first line (from 1) of a broken statement where `name` is written.
fn broken_use(doc: &Document, name: &str) -> Option<usize> {
    let text = doc.text();
    let broken = crate::lang::recover::parse_recovering(text).broken;
    broken.into_iter().find_map(|s: Span| {
        let chunk = text.get(s.start..s.end)?;
        chunk
            .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .any(|w| w == name)
            .then(|| doc.lines.position(text, s.start).line as usize + 1)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::lsp::document::test_doc as doc;

    fn renamed(text: &str, at: &str, new: &str) -> Result<String, String> {
        let d = doc(text);
        let edit = rename(&d, text.find(at).expect("at"), new)?.ok_or("nothing to rename")?;
        let mut edits: Vec<_> = edit
            .changes
            .expect("changes")
            .into_values()
            .flatten()
            .collect();
        edits.sort_by_key(|e| std::cmp::Reverse((e.range.start.line, e.range.start.character)));
        let mut out = text.to_string();
        for e in edits {
            let a = d.lines.offset(text, e.range.start).expect("start");
            let b = d.lines.offset(text, e.range.end).expect("end");
            out.replace_range(a..b, &e.new_text);
        }
        Ok(out)
    }

    #[test]
    fn a_let_is_renamed_at_its_definition_and_every_use() {
        let text =
            "env atari\nlet f = count(action has FIRE)\nbd a = f / len\nbd b = f * f / len\n";
        assert_eq!(
            renamed(text, "f /", "fires"),
            Ok("env atari\nlet fires = count(action has FIRE)\nbd a = fires / len\nbd b = fires * fires / len\n".into())
        );
        assert_eq!(
            renamed(text, "a =", "rate"),
            Ok(text.replace("bd a", "bd rate"))
        );
    }

    #[test]
    fn renames_that_cannot_be_exact_are_refused() {
        let text = "env atari\nlet f = count(action has FIRE)\nbd a = f / len\n";
        for bad in ["1x", "bd", "len", "mean", "a", "action", "x-y"] {
            assert!(renamed(text, "f /", bad).is_err(), "{bad}");
        }
        let broken = format!("{text}bd c = (f / len\n");
        let err = renamed(&broken, "f /", "g").expect_err("a broken use");
        assert!(err.contains("line 4"), "{err}");
        // A stream is not renamed.
        assert_eq!(
            renamed(text, "action", "act"),
            Err("nothing to rename".into())
        );
    }
}
