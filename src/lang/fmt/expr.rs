//! Printing AST expressions and items in the canonical layout.
//!
//! The AST keeps no parentheses, so the printer puts back exactly those the
//! grammar needs: each operand is printed at the binding strength its
//! position requires (`grammar/bd.pest`, lowest precedence first) and wrapped
//! when it binds more loosely.

use crate::lang::ast::*;

/// Binding strength of an expression form, loosest first, as the grammar's
/// rules nest: `expr` (if) < `or` < `and` < `not` < comparisons and
/// `has`/`in` < `+ -` < `* /` < unary `-` < `^` < postfix `[i]` < primaries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Prec {
    If,
    Or,
    And,
    Not,
    Cmp,
    Add,
    Mul,
    Neg,
    Pow,
    Postfix,
    Primary,
}

/// An expression in the canonical layout.
pub fn expr(e: &Expr) -> String {
    at(e, Prec::If)
}

/// `e` printed where the grammar accepts only forms binding at least `min`.
fn at(e: &Expr, min: Prec) -> String {
    let (text, prec) = print(e);
    if prec < min {
        format!("({text})")
    } else {
        text
    }
}

fn print(e: &Expr) -> (String, Prec) {
    match &e.kind {
        ExprKind::Number(v) => (number(*v), Prec::Primary),
        ExprKind::Bool(b) => (b.to_string(), Prec::Primary),
        ExprKind::Name(id) => (id.name.clone(), Prec::Primary),
        ExprKind::Vector(items) => (format!("[{}]", list(items)), Prec::Primary),
        ExprKind::Call(f, args) => {
            let args: Vec<String> = args.iter().map(arg).collect();
            (format!("{}({})", f.name, args.join(", ")), Prec::Primary)
        }
        ExprKind::Index(a, i) => (
            format!("{}[{}]", at(a, Prec::Postfix), expr(i)),
            Prec::Postfix,
        ),
        ExprKind::Slice(a, lo, hi) => (
            format!("{}[{}..{}]", at(a, Prec::Postfix), expr(lo), expr(hi)),
            Prec::Postfix,
        ),
        ExprKind::Unary(UnOp::Neg, a) => (format!("-{}", at(a, Prec::Pow)), Prec::Neg),
        ExprKind::Unary(UnOp::Not, a) => (format!("not {}", at(a, Prec::Cmp)), Prec::Not),
        ExprKind::Binary(op, a, b) => binary(*op, a, b),
        ExprKind::Has(a, name) => (format!("{} has {}", at(a, Prec::Add), name.name), Prec::Cmp),
        ExprKind::In(a, names) => (
            format!("{} in {{ {} }}", at(a, Prec::Add), names_list(names)),
            Prec::Cmp,
        ),
        ExprKind::If(c, a, b) => (
            format!("if {} then {} else {}", expr(c), expr(a), expr(b)),
            Prec::If,
        ),
    }
}

/// A binary operation: the operand positions of its grammar rule. Chains
/// (`+ - * / and or`) are left-associative, `^` right-associative, and
/// comparisons do not chain.
fn binary(op: BinOp, a: &Expr, b: &Expr) -> (String, Prec) {
    use BinOp::*;
    let (prec, left, right) = match op {
        Or => (Prec::Or, Prec::Or, Prec::And),
        And => (Prec::And, Prec::And, Prec::Not),
        Eq | Ne | Lt | Le | Gt | Ge => (Prec::Cmp, Prec::Add, Prec::Add),
        Add | Sub => (Prec::Add, Prec::Add, Prec::Mul),
        Mul | Div => (Prec::Mul, Prec::Mul, Prec::Neg),
        Pow => (Prec::Pow, Prec::Postfix, Prec::Neg),
    };
    let text = format!("{} {} {}", at(a, left), op.symbol(), at(b, right));
    (text, prec)
}

fn arg(a: &Arg) -> String {
    match &a.filter {
        None => expr(&a.value),
        Some(p) => format!("{} where {}", expr(&a.value), expr(p)),
    }
}

fn list(items: &[Expr]) -> String {
    items.iter().map(expr).collect::<Vec<_>>().join(", ")
}

fn names_list(names: &[Ident]) -> String {
    names
        .iter()
        .map(|n| n.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// A literal that reads back as the same `f64`: Rust's shortest round-trip
/// digits, in exponent form when the plain form would be long (`1e-30`).
pub fn number(v: f64) -> String {
    let plain = v.to_string();
    if plain.len() > 16 {
        format!("{v:e}")
    } else {
        plain
    }
}

/// One stream declaration: `name: type`.
pub fn stream_decl(d: &StreamDecl) -> String {
    format!("{}: {}", d.name.name, stream_type(&d.ty))
}

/// A declared stream type: `number in [0, 1]`, `discrete { L, R }`.
pub fn stream_type(ty: &StreamTypeAst) -> String {
    let bounds = |b: &Option<crate::schema::Bounds>| match b {
        None => String::new(),
        Some(b) => format!(" in [{}, {}]", number(b.lo), number(b.hi)),
    };
    match ty {
        StreamTypeAst::Number(b) => format!("number{}", bounds(b)),
        StreamTypeAst::Bool => "bool".to_string(),
        StreamTypeAst::Vector { len, bounds: b } => format!("vector({len}){}", bounds(b)),
        StreamTypeAst::Discrete(names) => format!("discrete {{ {} }}", names_list(names)),
    }
}

/// An item other than `streams` (whose layout spans lines) on one line.
pub fn item_line(item: &Item) -> String {
    match item {
        Item::Env(name) => format!("env {}", name.name),
        Item::Const { name, value } => format!("const {} = {}", name.name, expr(value)),
        Item::Let { name, value } => format!("let {} = {}", name.name, expr(value)),
        Item::Bd(d) => bd(d),
        Item::Streams { decls, .. } => {
            let decls: Vec<String> = decls.iter().map(stream_decl).collect();
            format!("streams {{ {} }}", decls.join(" "))
        }
    }
}

fn bd(d: &BdDecl) -> String {
    let family = match &d.family {
        None => String::new(),
        Some(f) => format!("[{} in {}..{}]", f.var.name, f.lo, f.hi),
    };
    let norm = match &d.normalization {
        None => String::new(),
        Some(Normalization::Scale(k)) => format!(" scale {}", expr(k)),
        Some(Normalization::Range(lo, hi)) => format!(" in [{}, {}]", expr(lo), expr(hi)),
        Some(Normalization::Expr(e)) => format!(" normalize {}", expr(e)),
    };
    format!("bd {}{family} = {}{norm}", d.name.name, expr(&d.value))
}
