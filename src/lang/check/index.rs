//! The checker's side table: what it resolved and inferred, by source
//! position — definitions, the uses of each name, and the facts (type,
//! level, inferred range, accumulators) of every expression it lowered.
//! Editors read it (`qsd lsp`: hover, go to definition, references,
//! completion) instead of re-deriving scopes and types.

use super::{Binding, Checker};
use crate::diag::Span;
use crate::ir::{Builder, Id, Interval, Level, Term};
use crate::schema::Schema;
use std::collections::HashMap;

/// What kind of name a definition introduces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DefKind {
    /// A stream of the schema (`env NAME` or `streams { }`).
    Stream,
    Const,
    Let,
    Bd,
    /// The index variable of a BD family, `j` in `bd f[j in 0..3]`.
    FamilyIndex,
}

impl DefKind {
    pub fn keyword(self) -> &'static str {
        match self {
            DefKind::Stream => "stream",
            DefKind::Const => "const",
            DefKind::Let => "let",
            DefKind::Bd => "bd",
            DefKind::FamilyIndex => "index",
        }
    }
}

/// What the checker inferred about one value.
#[derive(Debug, Clone, PartialEq)]
pub struct Facts {
    /// As messages write it: "a number", "a vector(3)", "a discrete `action` value".
    pub ty: String,
    pub width: usize,
    pub level: Level,
    /// The hull of the entries' inferred ranges.
    pub range: Interval,
    /// The accumulators this value reads directly, numbered as `qsd check`
    /// lists them (`a0`, `a1`, ...), with their kind: one for an aggregate,
    /// two for `mean` (its sum and its count).
    pub accumulators: Vec<(usize, &'static str)>,
}

/// A BD's shape: what `qsd check` lists.
#[derive(Debug, Clone, PartialEq)]
pub struct BdInfo {
    /// Entries: the vector width, or the number of family instances.
    pub dim: usize,
    pub normalized: bool,
    /// The range before normalization.
    pub raw_range: Interval,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Def {
    pub name: String,
    pub kind: DefKind,
    /// Where the name is written; `None` for a stream of a built-in schema.
    pub span: Option<Span>,
    /// The facts of its value (of the first instance, for a family).
    pub value: Option<Facts>,
    pub bd: Option<BdInfo>,
}

/// One use of a defined name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ref {
    pub span: Span,
    /// Index into [`Index::defs`].
    pub def: usize,
}

/// The side table of one checked spec.
#[derive(Debug, Clone, Default)]
pub struct Index {
    /// The spec's schema, when `env` / `streams` resolved.
    pub schema: Option<Schema>,
    /// Definitions in the order the checker met them (streams first).
    pub defs: Vec<Def>,
    /// Name uses, sorted by position.
    pub refs: Vec<Ref>,
    /// Every lowered expression, sorted by start (outer before inner at the
    /// same start); a family's source is lowered once per instance, the
    /// first instance's facts are kept.
    pub terms: Vec<(Span, Facts)>,
}

impl Index {
    /// The innermost expression whose span holds `offset`.
    pub fn term_at(&self, offset: usize) -> Option<&(Span, Facts)> {
        self.terms
            .iter()
            .filter(|(s, _)| s.start <= offset && offset < s.end.max(s.start + 1))
            .min_by_key(|(s, _)| s.len())
    }
    /// The definition whose name is written at `offset`, or that the name used there refers to.
    pub fn def_at(&self, offset: usize) -> Option<usize> {
        let hit = |s: Span| s.start <= offset && offset <= s.end;
        self.refs
            .iter()
            .find(|r| hit(r.span))
            .map(|r| r.def)
            .or_else(|| self.defs.iter().position(|d| d.span.is_some_and(hit)))
    }
    /// Every use of a definition.
    pub fn uses(&self, def: usize) -> impl Iterator<Item = Span> + '_ {
        self.refs
            .iter()
            .filter(move |r| r.def == def)
            .map(|r| r.span)
    }
}

/// What the checker records while it walks; turned into an [`Index`] at the end.
#[derive(Debug, Default)]
pub(super) struct Recorder {
    defs: Vec<(String, DefKind, Option<Span>, Option<Id>)>,
    bd_info: HashMap<usize, (usize, bool, Id)>,
    /// The definition each name in scope refers to now.
    current: HashMap<String, usize>,
    refs: Vec<Ref>,
    terms: Vec<(Span, Id)>,
}

impl Recorder {
    pub(super) fn define(
        &mut self,
        name: &str,
        kind: DefKind,
        span: Option<Span>,
        value: Option<Id>,
    ) -> usize {
        self.defs.push((name.to_string(), kind, span, value));
        let at = self.defs.len() - 1;
        if kind != DefKind::Bd {
            self.current.insert(name.to_string(), at);
        }
        at
    }
    pub(super) fn forget(&mut self, name: &str) {
        self.current.remove(name);
    }
    /// A BD's value and shape, once its instances are checked.
    pub(super) fn bd(&mut self, def: usize, value: Id, dim: usize, normalized: bool, raw: Id) {
        self.defs[def].3 = Some(value);
        self.bd_info.insert(def, (dim, normalized, raw));
    }
    pub(super) fn term(&mut self, span: Span, id: Id) {
        self.terms.push((span, id));
    }
}

impl Checker {
    /// Notes that the name at `span` resolved to `binding` (a `normalize`
    /// block's `x` is no definition of the spec's and is not recorded).
    pub(super) fn note_use(&mut self, name: &str, span: Span, binding: Binding) {
        if matches!(binding, Binding::Value(_)) {
            return;
        }
        if let Some(&def) = self.index.current.get(name) {
            self.index.refs.push(Ref { span, def });
        }
    }

    /// The finished side table.
    pub(super) fn finish_index(&mut self) -> Index {
        let rec = std::mem::take(&mut self.index);
        let numbers = accumulator_numbers(&self.b);
        let facts = |c: &Checker, id: Id| c.facts(id, &numbers);
        let defs = rec
            .defs
            .iter()
            .enumerate()
            .map(|(i, (name, kind, span, value))| Def {
                name: name.clone(),
                kind: *kind,
                span: *span,
                value: value.map(|id| facts(self, id)),
                bd: rec.bd_info.get(&i).map(|&(dim, normalized, raw)| BdInfo {
                    dim,
                    normalized,
                    raw_range: self.hull(raw),
                }),
            })
            .collect();
        let mut refs = rec.refs;
        refs.sort_by_key(|r| (r.span.start, r.span.end, r.def));
        refs.dedup();
        let mut terms = rec.terms;
        // Stable: the first instance of a span stays first.
        terms.sort_by_key(|(s, _)| (s.start, std::cmp::Reverse(s.end)));
        terms.dedup_by_key(|(s, _)| *s);
        let terms = terms
            .into_iter()
            .map(|(s, id)| (s, facts(self, id)))
            .collect();
        Index {
            schema: Some(self.schema.clone()),
            defs,
            refs,
            terms,
        }
    }

    fn facts(&self, id: Id, numbers: &[Option<usize>]) -> Facts {
        let node = self.b.node(id);
        let acc = |a: Id| match &self.b.node(a).term {
            Term::Acc { kind, .. } => numbers[a.index()].map(|n| (n, kind.name())),
            _ => None,
        };
        let accumulators = match &node.term {
            Term::Acc { .. } => acc(id).into_iter().collect(),
            Term::Mean { sum, count } => [acc(*sum), acc(*count)].into_iter().flatten().collect(),
            _ => Vec::new(),
        };
        Facts {
            ty: self.describe(node.ty),
            width: node.ty.width(),
            level: node.level,
            range: self.hull(id),
            accumulators,
        }
    }
}

/// Each accumulator node's number in [`crate::ir::Program::accumulators`] order.
fn accumulator_numbers(b: &Builder) -> Vec<Option<usize>> {
    let mut next = 0;
    (0..b.len() as u32)
        .map(|i| match b.node(Id(i)).term {
            Term::Acc { .. } => {
                next += 1;
                Some(next - 1)
            }
            _ => None,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = "streams { x: number in [0, 2]  a: discrete { L, R } }\n\
                        const k = 2\nlet m = mean(x)\nbd speed = m * k scale 1 / 4\n\
                        bd left = count(a has L) / len\nbd f[j in 0..3] = m + j\n";

    fn index(src: &str) -> Index {
        let c = crate::lang::check_source(src);
        assert!(!c.has_errors(), "{:?}", c.diagnostics);
        c.index
    }

    fn at(src: &str, needle: &str, nth: usize) -> usize {
        src.match_indices(needle).nth(nth).expect("needle").0
    }

    #[test]
    fn uses_resolve_to_their_definitions() {
        let ix = index(SPEC);
        let m = ix.def_at(at(SPEC, "m *", 0)).expect("m resolves");
        assert_eq!(ix.defs[m].name, "m");
        assert_eq!(ix.defs[m].kind, DefKind::Let);
        assert_eq!(
            ix.defs[m].span.map(|s| s.start),
            Some(at(SPEC, "m = mean", 0))
        );
        let uses: Vec<usize> = ix.uses(m).map(|s| s.start).collect();
        assert_eq!(uses, vec![at(SPEC, "m *", 0), at(SPEC, "m + j", 0)]);
        let x = ix.def_at(at(SPEC, "x)", 0)).expect("x resolves");
        assert_eq!(
            (ix.defs[x].kind, ix.defs[x].span.map(|s| s.start)),
            (DefKind::Stream, Some(at(SPEC, "x:", 0)))
        );
        let j = ix.def_at(at(SPEC, "j\n", 0)).expect("j resolves");
        assert_eq!(ix.defs[j].kind, DefKind::FamilyIndex);
    }

    #[test]
    fn facts_carry_type_level_range_and_accumulators() {
        let ix = index(SPEC);
        let m = &ix.defs[ix.def_at(at(SPEC, "m =", 0)).expect("m")];
        let f = m.value.as_ref().expect("facts");
        assert_eq!((f.ty.as_str(), f.level), ("a number", Level::Episode));
        assert_eq!((f.range.lo, f.range.hi), (0.0, 2.0));
        assert_eq!(f.accumulators, vec![(0, "sum"), (1, "count")]);
        let speed = &ix.defs[ix.def_at(at(SPEC, "speed", 0)).expect("speed")];
        let bd = speed.bd.as_ref().expect("bd info");
        assert_eq!((bd.dim, bd.normalized), (1, true));
        assert_eq!((bd.raw_range.lo, bd.raw_range.hi), (0.0, 4.0));
        let family = ix.defs.iter().find(|d| d.name == "f").expect("f");
        assert_eq!(family.bd.as_ref().map(|b| b.dim), Some(3));
        let (_, count) = ix.term_at(at(SPEC, "count", 0)).expect("term");
        assert_eq!(count.accumulators, vec![(2, "count")]);
        let (_, a) = ix.term_at(at(SPEC, "a has", 0)).expect("term");
        assert_eq!(
            (a.ty.as_str(), a.level),
            ("a discrete `a` value", Level::Step)
        );
    }
}
