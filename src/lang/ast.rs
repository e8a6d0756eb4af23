//! The abstract syntax tree of a `.bd` spec, as parsed, with byte spans.
//!
//! Nothing here is resolved or checked: names are strings, and every node
//! carries the [`Span`] of the source it came from so that later stages can
//! point diagnostics at it.

use crate::schema::Bounds;

pub use crate::diag::Span;

/// A name with where it was written.
#[derive(Debug, Clone, PartialEq)]
pub struct Ident {
    pub name: String,
    pub span: Span,
}

/// A whole spec: its items in source order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Spec {
    pub items: Vec<Item>,
    /// The byte span of each item, keyword to last token (parallel to
    /// `items`): what the formatter and the language server place
    /// comments and outlines by.
    pub item_spans: Vec<Span>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    /// `env atari`
    Env(Ident),
    /// `streams { name: type ... }`
    Streams { decls: Vec<StreamDecl>, span: Span },
    /// `const NAME = expr`
    Const { name: Ident, value: Expr },
    /// `let NAME = expr`
    Let { name: Ident, value: Expr },
    /// `bd NAME[j in a..b] = expr normalization`
    Bd(Box<BdDecl>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct StreamDecl {
    pub name: Ident,
    pub ty: StreamTypeAst,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum StreamTypeAst {
    Number(Option<Bounds>),
    Bool,
    Vector { len: usize, bounds: Option<Bounds> },
    Discrete(Vec<Ident>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct BdDecl {
    pub name: Ident,
    /// `[j in 0..3]`: the index variable and the half-open range.
    pub family: Option<Family>,
    pub value: Expr,
    pub normalization: Option<Normalization>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Family {
    pub var: Ident,
    pub lo: usize,
    pub hi: usize,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Normalization {
    /// `scale k`: k·x
    Scale(Expr),
    /// `in [lo, hi]`: (x − lo) / (hi − lo)
    Range(Expr, Expr),
    /// `normalize EXPR`: EXPR with `x` bound to the BD's value
    Expr(Expr),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
    And,
    Or,
}

impl BinOp {
    pub fn symbol(self) -> &'static str {
        use BinOp::*;
        match self {
            Add => "+",
            Sub => "-",
            Mul => "*",
            Div => "/",
            Pow => "^",
            Eq => "==",
            Ne => "!=",
            Lt => "<",
            Le => "<=",
            Gt => ">",
            Ge => ">=",
            And => "and",
            Or => "or",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum UnOp {
    Neg,
    Not,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    pub kind: ExprKind,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ExprKind {
    /// `3`, `0.5`, `1e-3`
    Number(f64),
    /// `true`, `false`
    Bool(bool),
    /// `[a, b, c]`
    Vector(Vec<Expr>),
    /// a stream, `let`, `const`, family index or built-in (`len`, `t`, `x`)
    Name(Ident),
    Unary(UnOp, Box<Expr>),
    Binary(BinOp, Box<Expr>, Box<Expr>),
    /// `if c then a else b`
    If(Box<Expr>, Box<Expr>, Box<Expr>),
    /// `e has NAME`
    Has(Box<Expr>, Ident),
    /// `e in { A, B }`
    In(Box<Expr>, Vec<Ident>),
    /// `e[i]`
    Index(Box<Expr>, Box<Expr>),
    /// `e[a..b]`
    Slice(Box<Expr>, Box<Expr>, Box<Expr>),
    /// `f(args)`; a `where` filter may follow any argument (only an
    /// aggregate's first argument accepts one).
    Call(Ident, Vec<Arg>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Arg {
    pub value: Expr,
    pub filter: Option<Expr>,
}
