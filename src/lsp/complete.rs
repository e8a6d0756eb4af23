//! Completion: what may be written at the cursor, from the text before it.
//!
//! While a line is being typed the spec rarely parses, so the context is
//! read from the text (after `has`, `==`, `in {`, `env`) and the names from
//! the document's last resolved schema and the definitions written above.

use super::document::Document;
use crate::schema::{Schema, StreamType};
use lsp_types::{CompletionItem, CompletionItemKind};

use crate::lang::functions::signature;

/// Keywords that start an item (a statement).
const ITEM_KEYWORDS: &[&str] = &["env", "streams", "const", "let", "bd"];
/// Keywords that start an operand.
const OPERAND_KEYWORDS: &[&str] = &["if", "not", "true", "false"];
/// Keywords written after a complete operand.
const INFIX_KEYWORDS: &[&str] = &[
    "and",
    "or",
    "has",
    "in",
    "where",
    "then",
    "else",
    "scale",
    "normalize",
];

fn is_ident(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// The identifier that ends at `end` (after trailing blanks are skipped).
fn word_before(text: &str, end: usize) -> (&str, usize) {
    let trimmed = text[..end].trim_end();
    let bytes = trimmed.as_bytes();
    let mut start = bytes.len();
    while start > 0 && is_ident(bytes[start - 1]) {
        start -= 1;
    }
    (&trimmed[start..], start)
}

pub fn complete(doc: &Document, offset: usize) -> Vec<CompletionItem> {
    let text = doc.text();
    let (_, typed) = word_before(text, offset);
    let typed = if text[..offset].ends_with(|c: char| c.is_whitespace()) {
        offset
    } else {
        typed
    };
    let before = text[..typed].trim_end();
    let schema = doc.schema.as_ref();
    let has = word_before(before, before.len()).0 == "has";
    if has || before.ends_with("==") || before.ends_with("!=") {
        let op = if has { 3 } else { 2 };
        let (stream, _) = word_before(before, before.len() - op);
        return discrete_names(schema, stream, op == 3);
    }
    if let Some(stream) = inside_set(before) {
        return discrete_names(schema, stream, false);
    }
    let (last, _) = word_before(before, before.len());
    if last == "env" {
        return crate::schema::builtins::builtin_names()
            .into_iter()
            .map(|n| item(n, CompletionItemKind::MODULE, "built-in schema"))
            .collect();
    }
    match context(text, before, typed) {
        Context::Nothing => Vec::new(),
        Context::Item => keywords(ITEM_KEYWORDS),
        Context::AfterOperand => keywords(INFIX_KEYWORDS),
        Context::Operand => operands(doc, schema, typed),
    }
}

/// What may be written at the cursor.
#[derive(Debug, PartialEq)]
enum Context {
    /// Inside a comment, or where a new name is being written (`bd `).
    Nothing,
    /// At the start of a statement.
    Item,
    /// After a complete operand: an infix keyword.
    AfterOperand,
    /// After an operator, `(`, `=` or `,`: a value.
    Operand,
}

fn context(text: &str, before: &str, typed: usize) -> Context {
    let line_start = text[..typed].rfind(['\n', '\r']).map_or(0, |i| i + 1);
    if text[line_start..typed].contains('#') {
        return Context::Nothing;
    }
    let (last, _) = word_before(before, before.len());
    let ends_word = !last.is_empty() && before.ends_with(last);
    if ends_word && ["bd", "let", "const", "streams"].contains(&last) {
        return Context::Nothing;
    }
    let first_on_line = text[line_start..typed].trim().is_empty();
    let operator_before = before.is_empty()
        || before.ends_with([
            '(', '[', '{', ',', '=', '+', '-', '*', '/', '^', '<', '>', '!',
        ])
        || (ends_word && (INFIX_KEYWORDS.contains(&last) || OPERAND_KEYWORDS[..2].contains(&last)));
    if first_on_line && (before.is_empty() || !operator_before) {
        return Context::Item;
    }
    if operator_before {
        Context::Operand
    } else {
        Context::AfterOperand
    }
}

fn keywords(words: &[&str]) -> Vec<CompletionItem> {
    words
        .iter()
        .map(|k| item(k, CompletionItemKind::KEYWORD, "keyword"))
        .collect()
}

/// In `e in { A, ` : the stream before `in`.
fn inside_set(before: &str) -> Option<&str> {
    let open = before.rfind('{')?;
    if before[open..].contains('}') {
        return None;
    }
    let head = before[..open].trim_end();
    let (kw, at) = word_before(head, head.len());
    (kw == "in").then(|| word_before(head, at).0)
}

/// The names a discrete stream's values can be tested against (`has` also
/// takes the components of compound names, e.g. ALE's `UP` in `UPFIRE`).
fn discrete_names(schema: Option<&Schema>, stream: &str, components: bool) -> Vec<CompletionItem> {
    let Some(schema) = schema else {
        return Vec::new();
    };
    let sets = schema.streams.iter().filter_map(|s| match &s.ty {
        StreamType::Discrete(d) if s.name == stream || schema.stream(stream).is_none() => {
            Some((s.name.as_str(), d))
        }
        _ => None,
    });
    let mut names: Vec<(String, String)> = Vec::new();
    for (s, set) in sets {
        let mut all: Vec<&String> = set.names.iter().collect();
        if components {
            all.extend(set.components.iter().flatten());
        }
        for n in all {
            if !names.iter().any(|(m, _)| m == n) {
                names.push((n.clone(), format!("a value of `{s}`")));
            }
        }
    }
    names
        .into_iter()
        .map(|(n, d)| item(&n, CompletionItemKind::ENUM_MEMBER, &d))
        .collect()
}

/// What an operand may be: streams, the `let`s and `const`s above (a BD
/// cannot be used in an expression), functions, `len`, `t`.
fn operands(doc: &Document, schema: Option<&Schema>, offset: usize) -> Vec<CompletionItem> {
    let mut out = Vec::new();
    for s in schema.map(|s| s.streams.as_slice()).unwrap_or_default() {
        out.push(item(
            &s.name,
            CompletionItemKind::FIELD,
            &format!("stream: {}", s.ty.describe()),
        ));
    }
    for (kw, name) in defined_above(doc.text(), offset) {
        let kind = match kw {
            "const" => CompletionItemKind::CONSTANT,
            "let" => CompletionItemKind::VARIABLE,
            _ => continue,
        };
        out.push(item(name, kind, kw));
    }
    for f in crate::lang::functions::names() {
        if !out.iter().any(|i| i.label == f) {
            out.push(item(f, CompletionItemKind::FUNCTION, signature(f)));
        }
    }
    out.push(item(
        "len",
        CompletionItemKind::VARIABLE,
        "the episode's length (count(true))",
    ));
    out.push(item(
        "t",
        CompletionItemKind::VARIABLE,
        "the step index, from 0",
    ));
    out.extend(keywords(OPERAND_KEYWORDS));
    out
}

/// `const`, `let` and `bd` names written before `offset`, in order (the
/// language defines a name before its first use).
fn defined_above(text: &str, offset: usize) -> Vec<(&'static str, &str)> {
    let mut out = Vec::new();
    for line in text[..offset].lines() {
        let line = line.split('#').next().unwrap_or("");
        let mut words = line.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'));
        let mut prev = "";
        for w in words.by_ref().filter(|w| !w.is_empty()) {
            let kw = ["const", "let", "bd"].into_iter().find(|k| *k == prev);
            if let Some(kw) = kw {
                if !out.iter().any(|(_, n)| *n == w) {
                    out.push((kw, w));
                }
            }
            prev = w;
        }
    }
    out
}

fn item(label: &str, kind: CompletionItemKind, detail: &str) -> CompletionItem {
    CompletionItem {
        label: label.to_string(),
        kind: Some(kind),
        detail: (!detail.is_empty()).then(|| detail.to_string()),
        ..CompletionItem::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(text: &str) -> Vec<String> {
        let doc = crate::lsp::document::test_doc(text);
        complete(&doc, text.len())
            .into_iter()
            .map(|i| i.label)
            .collect()
    }

    #[test]
    fn discrete_names_after_eq_and_in_sets_and_envs_after_env() {
        let head = "streams { a: discrete { LEFT, RIGHT }  x: number }\n";
        assert_eq!(
            labels(&format!("{head}bd b = count(a == ")),
            ["LEFT", "RIGHT"]
        );
        assert_eq!(
            labels(&format!("{head}bd b = count(a in {{ LEFT, ")),
            ["LEFT", "RIGHT"]
        );
        assert!(labels("env ").contains(&"atari".to_string()));
        let general = labels(&format!("{head}let speed = 1\nbd c = 1\nbd b = mean(s"));
        for want in ["a", "x", "speed", "mean", "discounted", "len", "if"] {
            assert!(general.contains(&want.to_string()), "{want} in {general:?}");
        }
        for not in ["c", "bd", "where"] {
            assert!(
                !general.contains(&not.to_string()),
                "no {not} in {general:?}"
            );
        }
    }

    #[test]
    fn completion_follows_the_context() {
        let head = "streams { a: discrete { LEFT, RIGHT }  x: number }\nlet k = 1\n";
        let none: [&str; 0] = [];
        assert_eq!(labels(&format!("{head}# a comment ")), none);
        assert_eq!(labels(&format!("{head}bd x = 1 # mean(")), none);
        assert_eq!(labels(&format!("{head}bd ")), none);
        assert_eq!(labels(&format!("{head}let ")), none);
        assert_eq!(labels(head), ITEM_KEYWORDS);
        assert_eq!(labels(&format!("{head}bd b = x\n")), ITEM_KEYWORDS);
        assert_eq!(labels(&format!("{head}bd b = mean(x) ")), INFIX_KEYWORDS);
        for after in [
            "bd b = x / ",
            "bd b = x /",
            "bd b = ",
            "bd b = mean(x where ",
            "bd b = x +\n  ",
        ] {
            let got = labels(&format!("{head}{after}"));
            assert!(
                got.contains(&"k".to_string()) && got.contains(&"x".to_string()),
                "{after:?}: {got:?}"
            );
            assert!(!got.contains(&"bd".to_string()), "{after:?}: {got:?}");
        }
    }

    #[test]
    fn names_are_read_from_the_text_above() {
        let text = "const k = 1 # let no\nlet a = 2\nbd b = a\nlet c = 3";
        let at = text.find("let c").expect("c");
        assert_eq!(
            defined_above(text, at),
            vec![("const", "k"), ("let", "a"), ("bd", "b")]
        );
        assert_eq!(inside_set("count(action in { LEFT, "), Some("action"));
        assert_eq!(inside_set("streams { a: discrete {"), None);
    }
}
