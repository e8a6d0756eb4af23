//! An error-tolerant parse for editors: a spec with syntax errors still
//! yields the statements that are well formed, with their real byte spans.
//!
//! Item keywords (`env`, `streams`, `const`, `let`, `bd`) are reserved and
//! only ever start an item, so a line whose first word is one starts a new
//! statement in any spec that parses. When the whole text does not parse,
//! it is split at those lines, each statement is parsed alone, and the text
//! is parsed once more with the broken statements blanked out (every byte
//! but newlines turned into a space: offsets, lines and columns are kept).
//! Each broken statement reports its own syntax error.

use super::ast::{Span, Spec};
use super::parse::parse;
use crate::diag::codes::Code;
use crate::diag::Diagnostic;
use std::collections::HashSet;

const ITEM_KEYWORDS: [&str; 5] = ["env", "streams", "const", "let", "bd"];

/// What a recovering parse kept and what it could not read.
#[derive(Debug)]
pub struct Recovered {
    /// The well-formed statements (all of them when the text parses).
    pub spec: Option<Spec>,
    /// One syntax error per broken statement, in source order.
    pub errors: Vec<Diagnostic>,
    /// The spans of the broken statements.
    pub broken: Vec<Span>,
}

/// Parses `source`, keeping the statements that are well formed.
pub fn parse_recovering(source: &str) -> Recovered {
    let whole = match parse(source) {
        Ok(spec) => {
            return Recovered {
                spec: Some(spec),
                errors: Vec::new(),
                broken: Vec::new(),
            }
        }
        Err(d) => d,
    };
    let mut errors = Vec::new();
    let mut broken = Vec::new();
    for chunk in statements(source) {
        if let Err(d) = parse(&source[chunk.start..chunk.end]) {
            errors.push(shifted(d, chunk.start));
            broken.push(chunk);
        }
    }
    if broken.is_empty() {
        // Not expected (well-formed statements concatenate into a spec), but
        // never claim a broken text is whole.
        return Recovered {
            spec: None,
            errors: vec![whole],
            broken: vec![Span::new(0, source.len())],
        };
    }
    let spec = parse(&blanked(source, &broken)).ok();
    Recovered {
        spec,
        errors,
        broken,
    }
}

/// The statements of `source`: spans from one item-keyword line start to
/// the next (the first one also holds whatever precedes the first keyword).
pub fn statements(source: &str) -> Vec<Span> {
    let mut starts = vec![0];
    let mut at = 0;
    for line in source.split_inclusive(['\n', '\r']) {
        let word = line.trim_start();
        let starts_item = ITEM_KEYWORDS.iter().any(|k| {
            word.strip_prefix(k).is_some_and(|rest| {
                !rest.starts_with(|c: char| c.is_ascii_alphanumeric() || c == '_')
            })
        });
        if starts_item && at > 0 {
            starts.push(at + (line.len() - word.len()));
        }
        at += line.len();
    }
    starts
        .iter()
        .zip(starts.iter().skip(1).chain([&source.len()]))
        .map(|(&a, &b)| Span::new(a, b))
        .collect()
}

/// `source` with the bytes of `spans` turned into spaces, newlines kept.
fn blanked(source: &str, spans: &[Span]) -> String {
    let mut bytes = source.as_bytes().to_vec();
    for s in spans {
        for b in &mut bytes[s.start..s.end] {
            if *b != b'\n' && *b != b'\r' {
                *b = b' ';
            }
        }
    }
    // Only whole UTF-8 sequences were replaced (a span starts and ends on a
    // line or keyword boundary), and by ASCII.
    String::from_utf8(bytes).unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned())
}

fn shifted(mut d: Diagnostic, by: usize) -> Diagnostic {
    let shift = |s: Span| Span::new(s.start + by, s.end + by);
    d.span = shift(d.span);
    for (s, _) in &mut d.related {
        *s = shift(*s);
    }
    d
}

/// What the broken statements would have defined and used, for telling
/// which checker diagnostics on the recovered spec only reflect them.
#[derive(Debug, Default)]
pub struct BrokenNames<'a> {
    /// The names broken `const`, `let` and `bd` statements define.
    defined: HashSet<&'a str>,
    /// Every word written in a broken statement.
    written: HashSet<&'a str>,
    /// Whether a broken statement is a BD.
    bd: bool,
}

impl<'a> BrokenNames<'a> {
    pub fn new(source: &'a str, broken: &[Span]) -> Self {
        let mut names = BrokenNames::default();
        for s in broken {
            let text = source.get(s.start..s.end).unwrap_or("");
            let words: Vec<&str> = text
                .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .filter(|w| !w.is_empty())
                .collect();
            if let [kw @ ("const" | "let" | "bd"), name, ..] = words[..] {
                names.defined.insert(name);
                names.bd |= kw == "bd";
            }
            names.bd |= words.first() == Some(&"bd");
            names.written.extend(words);
        }
        names
    }

    /// Whether a checker diagnostic only reflects a statement it could not
    /// see: a use of a name that a broken statement defines, a `let` used
    /// only there, "no BD" while a BD is being written.
    pub fn explain(&self, d: &Diagnostic, source: &str) -> bool {
        let name = source.get(d.span.start..d.span.end).unwrap_or("");
        match d.code {
            Code::UnknownName => self.defined.contains(name),
            Code::Unused => self.written.contains(name),
            Code::NoBd => self.bd,
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lang::ast::Item;

    const TYPING: &str = "env atari\n\
                          let lefts = count(action has LEFT)\n\
                          bd l = lefts / len\n\
                          bd f = count(action has\n";

    fn names(spec: &Spec) -> Vec<String> {
        spec.items
            .iter()
            .map(|i| match i {
                Item::Env(n) => format!("env {}", n.name),
                Item::Streams { .. } => "streams".into(),
                Item::Const { name, .. } => format!("const {}", name.name),
                Item::Let { name, .. } => format!("let {}", name.name),
                Item::Bd(b) => format!("bd {}", b.name.name),
            })
            .collect()
    }

    #[test]
    fn a_statement_being_typed_leaves_the_others_with_their_spans() {
        let r = parse_recovering(TYPING);
        let spec = r.spec.expect("the valid statements");
        assert_eq!(names(&spec), ["env atari", "let lefts", "bd l"]);
        let Item::Bd(l) = &spec.items[2] else {
            panic!("a BD")
        };
        assert_eq!(&TYPING[l.name.span.start..l.name.span.end], "l");
        assert_eq!(r.errors.len(), 1);
        assert_eq!(r.errors[0].code, Code::Syntax);
        let f = TYPING.find("bd f").expect("f");
        assert_eq!(r.broken, [Span::new(f, TYPING.len())]);
        assert!(r.errors[0].span.start >= f, "{:?}", r.errors[0].span);
    }

    #[test]
    fn each_broken_statement_reports_and_the_rest_is_kept() {
        let src = "env atari\nlet fw\nlet a = count(action has FIRE)\nbd\nbd x = (a / len\nbd y = a / len\n";
        let r = parse_recovering(src);
        assert_eq!(
            names(&r.spec.expect("spec")),
            ["env atari", "let a", "bd y"]
        );
        assert_eq!(r.errors.len(), 3);
        let lines: Vec<usize> = r
            .errors
            .iter()
            .map(|d| src[..d.span.start].matches('\n').count())
            .collect();
        assert_eq!(lines, [1, 3, 4]);
    }

    #[test]
    fn statements_split_at_item_keywords_only() {
        let src = "# c\nenv atari\nlet letter = 1 +\n  bdx\n  bd y = 2";
        let spans: Vec<&str> = statements(src)
            .iter()
            .map(|s| &src[s.start..s.end])
            .collect();
        assert_eq!(
            spans,
            [
                "# c\n",
                "env atari\n",
                "let letter = 1 +\n  bdx\n  ",
                "bd y = 2"
            ]
        );
    }

    #[test]
    fn checker_errors_caused_by_a_broken_statement_are_recognized() {
        let src = "env atari\nlet a = (\nbd y = a\n";
        let r = parse_recovering(src);
        let (_, diags) = crate::lang::check::check(r.spec.as_ref().expect("spec"));
        let unknown = diags
            .iter()
            .find(|d| d.code == Code::UnknownName)
            .expect("`a` is unknown to the checker");
        assert!(BrokenNames::new(src, &r.broken).explain(unknown, src));
    }
}
