//! `RUN/spec.ir`: what the run's spec means, for `--resume` to compare.
//!
//! The spec's source may change in ways that change nothing (comments, a
//! `let` renamed) or in ways that change everything under the same BD
//! names (a formula edited). So a run keeps the spec's *checked* form: the
//! schema and every BD's canonical expression, printed from the flat IR
//! (`Program::display`: hash-consed terms, constants folded, `let`s
//! inlined), with a CRC-32 of that text on the first line. A resume compares
//! the texts BD by BD and names what changed.

use crate::ir::Program;
use std::collections::BTreeMap;

/// The canonical text of `program`: a header line with its CRC-32, then
/// `schema`, `stream` and `bd` lines.
pub fn canonical(program: &Program) -> String {
    let mut body = format!("schema {}\n", program.schema.name);
    for s in &program.schema.streams {
        body.push_str(&format!("stream {}: {}\n", s.name, s.ty.describe()));
    }
    for bd in &program.bds {
        body.push_str(&format!("bd {} = {}\n", bd.name, program.display(bd.value)));
    }
    format!(
        "# qsd spec identity (canonical IR), crc32 {:08x}\n{body}",
        crc32fast::hash(body.as_bytes())
    )
}

/// The differences between a run's canonical spec and a new one, one line
/// each (empty when they mean the same).
pub fn differences(old: &str, new: &str) -> Vec<String> {
    if old == new {
        return vec![];
    }
    let (old_schema, old_bds) = split(old);
    let (new_schema, new_bds) = split(new);
    let mut out = Vec::new();
    if old_schema != new_schema {
        out.push(format!(
            "the streams changed: was `{}`, now `{}`",
            old_schema.join("; "),
            new_schema.join("; ")
        ));
    }
    for (name, was) in &old_bds {
        match new_bds.get(name) {
            None => out.push(format!("BD `{name}` was removed (it was `{was}`)")),
            Some(now) if now != was => {
                out.push(format!("BD `{name}` changed: was `{was}`, now `{now}`"))
            }
            Some(_) => {}
        }
    }
    for (name, now) in &new_bds {
        if !old_bds.contains_key(name) {
            out.push(format!("BD `{name}` is new (`{now}`)"));
        }
    }
    let order = |t: &str| -> Vec<String> {
        t.lines()
            .filter_map(|l| l.strip_prefix("bd "))
            .filter_map(|l| l.split_once(" = ").map(|(n, _)| n.to_string()))
            .collect()
    };
    if out.is_empty() && order(old) != order(new) {
        out.push(format!(
            "the BDs are in another order: was {:?}, now {:?}",
            order(old),
            order(new)
        ));
    }
    if out.is_empty() {
        out.push("the spec's canonical form differs".into());
    }
    out
}

type Bds<'a> = BTreeMap<&'a str, &'a str>;

fn split(text: &str) -> (Vec<&str>, Bds<'_>) {
    let mut schema = Vec::new();
    let mut bds = BTreeMap::new();
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        match line.strip_prefix("bd ").and_then(|l| l.split_once(" = ")) {
            Some((name, expr)) => {
                bds.insert(name, expr);
            }
            None => schema.push(line),
        }
    }
    (schema, bds)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(src: &str) -> String {
        canonical(&crate::lang::check_source(src).program.expect("valid spec"))
    }

    #[test]
    fn same_meaning_same_text_and_edits_are_named() {
        let a = text(
            "env testbed/tunnel\nbd row = mean(y) / 4\nbd d = count(action has RIGHT) / len\n",
        );
        // A comment and a `let` change nothing.
        let b = text("env testbed/tunnel\n# rows\nlet m = mean(y)\nbd row = m / 4\nbd d = count(action has RIGHT) / len\n");
        assert_eq!(a, b);
        assert!(a.starts_with("# qsd spec identity"), "{a}");
        let c = text("env testbed/tunnel\nbd row = mean(y) / 5\nbd e = len\n");
        let diff = differences(&a, &c);
        assert!(
            diff.iter()
                .any(|d| d.contains("BD `row` changed") && d.contains("/ 5")),
            "{diff:?}"
        );
        assert!(
            diff.iter().any(|d| d.contains("BD `d` was removed")),
            "{diff:?}"
        );
        assert!(diff.iter().any(|d| d.contains("BD `e` is new")), "{diff:?}");
        assert!(differences(&a, &b).is_empty());
    }
}
