//! The checked IR: a flat, hash-consed table of typed terms.
//!
//! The checker lowers the AST straight into this table. Every term is
//! interned, so structurally equal sub-expressions — across BDs, `let`s and
//! family instances — share one [`Id`]: the accumulator set the encoder keeps
//! is just the list of distinct [`Term::Acc`] nodes. Constants are folded on
//! insertion, and every node carries its type, level and inferred range.
//! Both backends (evaluator and encoder, in [`crate::compile`]) read this table.

pub mod acc;
pub mod interval;
pub mod ops;
mod print;

pub use acc::AccKind;
pub use interval::Interval;
pub use ops::{Op1, Op2};

use crate::diag::Span;
use crate::schema::Schema;
use std::collections::HashMap;

/// Index of a node in [`Program::nodes`]. Children always have smaller ids
/// than their parents, so a forward scan is a topological order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub struct Id(pub u32);

impl Id {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// The element type of a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Elem {
    Number,
    Bool,
    /// A discrete choice of the stream with this index in the schema.
    Discrete(usize),
}

/// A value's type: an element type, scalar or a fixed-length vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Ty {
    pub elem: Elem,
    /// `None` for a scalar, `Some(n)` for a vector of n entries.
    pub vector: Option<usize>,
}

impl Ty {
    pub const NUMBER: Ty = Ty {
        elem: Elem::Number,
        vector: None,
    };
    pub const BOOL: Ty = Ty {
        elem: Elem::Bool,
        vector: None,
    };
    pub fn width(&self) -> usize {
        self.vector.unwrap_or(1)
    }
    pub fn with_elem(self, elem: Elem) -> Ty {
        Ty { elem, ..self }
    }
}

/// When a value is known: at compile time, once per step, or once per episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Level {
    Const,
    Step,
    Episode,
}

/// A folded constant entry, compared and hashed by its bits.
#[derive(Debug, Clone, Copy)]
pub struct F64(pub f64);

impl PartialEq for F64 {
    fn eq(&self, o: &Self) -> bool {
        self.0.to_bits() == o.0.to_bits()
    }
}
impl Eq for F64 {}
impl std::hash::Hash for F64 {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.0.to_bits().hash(h)
    }
}

/// One term of the IR. Each variant names the syntax it comes from.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Term {
    /// Literals, `const` names and every folded sub-expression. Booleans are
    /// 0/1, discrete values their ids.
    Const(Vec<F64>),
    /// A stream of the schema, by index: its value at the step.
    Stream(usize),
    /// `t`: the 0-based step index.
    StepIndex,
    /// `-e`, `not e`, `log(e)`, `norm(v)`, `softmax(v)`, ...
    Unary(Op1, Id),
    /// `a + b`, `a < b`, `min(a, b)`, `dot(u, v)`, ...
    Binary(Op2, Id, Id),
    /// `if c then a else b`, element-wise.
    Select(Id, Id, Id),
    /// `e has X` and `e in { A, B }`: the discrete id is one of these. The
    /// label keeps the source form for printing.
    InSet(Id, Vec<u32>, String),
    /// `e[i]`
    Index(Id, usize),
    /// `e[a..b]`, half-open.
    Slice(Id, usize, usize),
    /// `[a, b, ...]` with step- or episode-level entries (scalars).
    Pack(Vec<Id>),
    /// `prev(e, default)`: e at the previous step, `default` at t = 0.
    Prev(Id, Vec<F64>),
    /// An aggregate: an accumulator over the episode's selected steps
    /// (`where` filter; `None` selects every step).
    Acc {
        kind: AccKind,
        arg: Id,
        filter: Option<Id>,
    },
    /// `mean(e where p)` = `sum(e where p) / count(p)`; an error when no step is selected.
    Mean { sum: Id, count: Id },
}

impl Term {
    /// The operands of the term, in order.
    pub fn children(&self) -> Vec<Id> {
        match self {
            Term::Const(_) | Term::Stream(_) | Term::StepIndex => vec![],
            Term::Unary(_, a)
            | Term::InSet(a, ..)
            | Term::Index(a, _)
            | Term::Slice(a, ..)
            | Term::Prev(a, _) => {
                vec![*a]
            }
            Term::Binary(_, a, b) => vec![*a, *b],
            Term::Mean { sum, count } => vec![*sum, *count],
            Term::Select(c, a, b) => vec![*c, *a, *b],
            Term::Pack(xs) => xs.clone(),
            Term::Acc { arg, filter, .. } => std::iter::once(*arg).chain(*filter).collect(),
        }
    }
}

/// A term with what the checker learned about it.
#[derive(Debug, Clone)]
pub struct Node {
    pub term: Term,
    pub ty: Ty,
    pub level: Level,
    /// Where the term was first written (for run-time errors).
    pub span: Span,
    /// One interval per entry.
    pub range: Vec<Interval>,
}

/// One BD of the spec, after normalization. A vector BD has `width() > 1`
/// entries named `name[0]`, `name[1]`, ...
#[derive(Debug, Clone)]
pub struct Bd {
    pub name: String,
    /// The value before normalization.
    pub raw: Id,
    /// The value the BD reports (normalized when the spec says so).
    pub value: Id,
    pub normalized: bool,
    pub span: Span,
}

/// A checked spec: the schema, the term table and the BDs.
#[derive(Debug, Clone)]
pub struct Program {
    pub schema: Schema,
    pub nodes: Vec<Node>,
    pub bds: Vec<Bd>,
}

impl Program {
    pub fn node(&self, id: Id) -> &Node {
        &self.nodes[id.index()]
    }

    /// The distinct accumulators, in the order they were first written.
    pub fn accumulators(&self) -> Vec<Id> {
        (0..self.nodes.len() as u32)
            .map(Id)
            .filter(|&id| matches!(self.node(id).term, Term::Acc { .. }))
            .collect()
    }

    /// The names of every BD entry, vector BDs expanded as `name[i]`.
    pub fn entry_names(&self) -> Vec<String> {
        let mut out = Vec::new();
        for bd in &self.bds {
            match self.node(bd.value).ty.vector {
                None => out.push(bd.name.clone()),
                Some(n) => out.extend((0..n).map(|i| format!("{}[{i}]", bd.name))),
            }
        }
        out
    }

    /// Source-like text of a node (used to list accumulators).
    pub fn display(&self, id: Id) -> String {
        print::display(self, id)
    }
}

/// The term table under construction: interning, with folding of constants.
#[derive(Debug, Default)]
pub struct Builder {
    nodes: Vec<Node>,
    /// Keyed by type too: `1` and `true` are both the constant 1.0.
    index: HashMap<(Term, Ty), Id>,
}

impl Builder {
    /// Interns a term. Returns the existing id when an equal term exists
    /// (the bool is `false` then: the caller's checks already ran once).
    pub fn intern(
        &mut self,
        term: Term,
        ty: Ty,
        level: Level,
        span: Span,
        range: Vec<Interval>,
    ) -> (Id, bool) {
        let key = (term, ty);
        if let Some(&id) = self.index.get(&key) {
            return (id, false);
        }
        let id = Id(self.nodes.len() as u32);
        let term = key.0.clone();
        self.index.insert(key, id);
        self.nodes.push(Node {
            term,
            ty,
            level,
            span,
            range,
        });
        (id, true)
    }

    pub fn node(&self, id: Id) -> &Node {
        &self.nodes[id.index()]
    }

    /// How many nodes are interned so far.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The folded value of a constant node.
    pub fn const_value(&self, id: Id) -> Option<Vec<f64>> {
        match &self.node(id).term {
            Term::Const(v) => Some(v.iter().map(|x| x.0).collect()),
            _ => None,
        }
    }

    pub fn finish(self, schema: Schema, bds: Vec<Bd>) -> Program {
        Program {
            schema,
            nodes: self.nodes,
            bds,
        }
    }
}
