//! Function calls: pointwise functions, `prev`, and the aggregates with the
//! streamability rule.

use super::Checker;
use crate::diag::codes::Code;
use crate::diag::{did_you_mean, Diagnostic};
use crate::ir::{AccKind, Elem, Id, Interval, Level, Op1, Op2, Term, Ty, F64};
use crate::lang::ast::{Arg, Ident, Span};

pub(crate) const POINTWISE: &[(&str, usize)] = &[
    ("log", 1),
    ("exp", 1),
    ("sqrt", 1),
    ("abs", 1),
    ("log1p", 1),
    ("sign", 1),
    ("norm", 1),
    ("softmax", 1),
    ("clamp", 3),
    ("dot", 2),
    ("prev", 2),
];
pub(crate) const AGGREGATES: &[&str] = &[
    "sum",
    "count",
    "mean",
    "min",
    "max",
    "var",
    "std",
    "first",
    "last",
    "changes",
    "discounted",
];

fn is_aggregate(name: &str, nargs: usize) -> bool {
    AGGREGATES.contains(&name) && !(matches!(name, "min" | "max") && nargs == 2)
}

impl Checker {
    pub(super) fn call(&mut self, name: &Ident, args: &[Arg], span: Span) -> Option<Id> {
        let f = name.name.as_str();
        let aggregate = is_aggregate(f, args.len());
        if !aggregate && !POINTWISE.iter().any(|(n, _)| *n == f) && !matches!(f, "min" | "max") {
            let all = POINTWISE
                .iter()
                .map(|(n, _)| *n)
                .chain(AGGREGATES.iter().copied());
            let mut d = Diagnostic::new(
                Code::UnknownFunction,
                name.span,
                format!("unknown function `{f}`"),
            )
            .label("not a function");
            d = match did_you_mean(f, all) {
                Some(h) => d.help(format!("did you mean `{h}`?")),
                None => d.help(Code::UnknownFunction.explanation()),
            };
            self.error(d);
            return None;
        }
        // `where` belongs to an aggregate's first argument only.
        for (i, a) in args.iter().enumerate() {
            if let Some(filter) = &a.filter {
                if !aggregate || i > 0 {
                    self.error(
                        Diagnostic::new(
                            Code::MisplacedFilter,
                            filter.span,
                            format!(
                                "`where` cannot filter {}",
                                if aggregate {
                                    "this argument"
                                } else {
                                    "a pointwise function"
                                }
                            ),
                        )
                        .label("filter not allowed here")
                        .help("filters select the steps an aggregate folds: `mean(x where p)`"),
                    );
                    return None;
                }
            }
        }
        let expected = match f {
            "min" | "max" if !aggregate => 2,
            "discounted" => 2,
            _ if aggregate => 1,
            _ => POINTWISE
                .iter()
                .find(|(n, _)| *n == f)
                .map_or(1, |(_, k)| *k),
        };
        if args.len() != expected && !(matches!(f, "min" | "max") && args.len() == 1) {
            let forms = match f {
                "min" | "max" => format!("`{f}(e)` (over the episode) or `{f}(a, b)` (pointwise)"),
                _ => format!(
                    "`{f}` with {expected} argument{}",
                    if expected == 1 { "" } else { "s" }
                ),
            };
            self.error(
                Diagnostic::new(
                    Code::Arity,
                    span,
                    format!(
                        "`{f}` takes {expected} argument{}, got {}",
                        if expected == 1 { "" } else { "s" },
                        args.len()
                    ),
                )
                .label("wrong number of arguments")
                .help(format!("write {forms}")),
            );
            return None;
        }
        if aggregate {
            return self.aggregate(f, name, args, span);
        }
        if f == "prev" {
            return self.prev(args, span);
        }
        let ids: Vec<Option<Id>> = args.iter().map(|a| self.expr(&a.value)).collect();
        let ids: Vec<Id> = ids.into_iter().collect::<Option<_>>()?;
        let what = format!("`{f}`");
        for (id, a) in ids.iter().zip(args) {
            self.expect_elem(*id, Elem::Number, a.value.span, &what)?;
        }
        let parts: Vec<(Id, Span)> = ids
            .iter()
            .copied()
            .zip(args.iter().map(|a| a.value.span))
            .collect();
        self.widths(&parts)?;
        self.join(&parts)?;
        let op1 = |op| self_unary(op);
        match f {
            "min" => self.binary(Op2::Min, ids[0], ids[1], span),
            "max" => self.binary(Op2::Max, ids[0], ids[1], span),
            "dot" => self.binary(Op2::Dot, ids[0], ids[1], span),
            "clamp" => {
                let lower = self.binary(Op2::Max, ids[0], ids[1], span)?;
                self.binary(Op2::Min, lower, ids[2], span)
            }
            _ => self.unary(op1(f), ids[0], span),
        }
    }

    fn prev(&mut self, args: &[Arg], span: Span) -> Option<Id> {
        let e = self.expr(&args[0].value)?;
        let node = self.b.node(e);
        if node.level == Level::Episode {
            self.error(
                Diagnostic::new(
                    Code::Level,
                    args[0].value.span,
                    "`prev` needs a step-level value",
                )
                .label("one value per episode")
                .help(
                    "`prev(e, d)` is e at the previous step; episode values have no previous step",
                ),
            );
            return None;
        }
        let ty = node.ty;
        let d_expr = &args[1].value;
        let d = match (&d_expr.kind, ty.elem) {
            (crate::lang::ast::ExprKind::Name(n), Elem::Discrete(s))
                if !self.scope.contains_key(&n.name) =>
            {
                let v = self.discrete_name(s, n)?;
                self.constant_node(
                    vec![v],
                    ty.with_elem(Elem::Discrete(s)).with_scalar(),
                    d_expr.span,
                )
            }
            _ => self.expr(d_expr)?,
        };
        let dn = self.b.node(d);
        if dn.level != Level::Const {
            self.error(
                Diagnostic::new(Code::NotConstant, d_expr.span, "`prev`'s default must be a constant")
                    .label("not known at compile time")
                    .help("the default is the value at t = 0, before any step: write a literal or a `const`"),
            );
            return None;
        }
        if dn.ty.elem != ty.elem || (dn.ty.vector.is_some() && dn.ty.vector != ty.vector) {
            let (want, found) = (self.describe(ty), self.describe(dn.ty));
            self.error(
                Diagnostic::new(Code::TypeMismatch, d_expr.span, format!("`prev`'s default must match its value: {want}, found {found}"))
                    .label(format!("this is {found}"))
                    .help("give a default of the same type (a scalar default fills every entry of a vector)"),
            );
            return None;
        }
        let dv = self.b.const_value(d).expect("checked constant");
        let dv: Vec<F64> = (0..ty.width())
            .map(|i| F64(dv[if dv.len() == 1 { 0 } else { i }]))
            .collect();
        let range = (0..ty.width())
            .map(|i| self.entry_range(e, i).hull(Interval::point(dv[i].0)))
            .collect();
        self.mk(Term::Prev(e, dv), ty, Level::Step, span, range)
    }

    fn aggregate(&mut self, f: &str, name: &Ident, args: &[Arg], span: Span) -> Option<Id> {
        let arg = self.step_operand(f, &args[0].value, name.span);
        let filter = match &args[0].filter {
            Some(p) => {
                let id = self.step_operand(f, p, name.span);
                match id {
                    Some(id) => {
                        self.expect_elem(id, Elem::Bool, p.span, "a `where` filter")?;
                        if self.b.node(id).ty.vector.is_some() {
                            self.error(
                                Diagnostic::new(Code::TypeMismatch, p.span, "a `where` filter must be a single boolean per step")
                                    .label("a vector of booleans")
                                    .help("select steps with a scalar condition; index the vector, e.g. `obs[0] > 0`"),
                            );
                            return None;
                        }
                        Some(id)
                    }
                    None => return None,
                }
            }
            None => None,
        };
        let arg = arg?;
        let a_span = args[0].value.span;
        let a_ty = self.b.node(arg).ty;
        let numeric = |c: &mut Checker| c.expect_elem(arg, Elem::Number, a_span, &format!("`{f}`"));
        let acc = |c: &mut Checker, kind: AccKind, arg: Id, ty: Ty, range: Vec<Interval>| {
            c.mk(
                Term::Acc { kind, arg, filter },
                ty,
                Level::Episode,
                span,
                range,
            )
        };
        let ranges = |c: &Checker| {
            (0..a_ty.width())
                .map(|i| c.entry_range(arg, i))
                .collect::<Vec<_>>()
        };
        let num_ty = Ty {
            elem: Elem::Number,
            vector: a_ty.vector,
        };
        match f {
            "count" => {
                self.expect_elem(arg, Elem::Bool, a_span, "`count`")?;
                let is_len = filter.is_none() && self.b.const_value(arg) == Some(vec![1.0]);
                if is_len {
                    return Some(self.len(span));
                }
                acc(
                    self,
                    AccKind::Count,
                    arg,
                    num_ty,
                    vec![Interval::NON_NEG; a_ty.width()],
                )
            }
            "sum" | "discounted" => {
                numeric(self)?;
                let kind = if f == "sum" {
                    AccKind::Sum
                } else {
                    AccKind::Discounted(F64(self.gamma(&args[1].value)?))
                };
                let range = ranges(self)
                    .into_iter()
                    .map(|r| sum_range(kind, r, filter.is_some()))
                    .collect();
                acc(self, kind, arg, num_ty, range)
            }
            "mean" => {
                numeric(self)?;
                let range = ranges(self);
                let sum_range: Vec<Interval> = range
                    .iter()
                    .map(|r| sum_range(AccKind::Sum, *r, filter.is_some()))
                    .collect();
                let sum = self.mk(
                    Term::Acc {
                        kind: AccKind::Sum,
                        arg,
                        filter,
                    },
                    num_ty,
                    Level::Episode,
                    span,
                    sum_range,
                )?;
                let count = match filter {
                    None => self.len(span),
                    Some(p) => {
                        let t = Term::Acc {
                            kind: AccKind::Count,
                            arg: p,
                            filter: None,
                        };
                        self.mk(t, Ty::NUMBER, Level::Episode, span, vec![Interval::NON_NEG])?
                    }
                };
                self.mk(
                    Term::Mean { sum, count },
                    num_ty,
                    Level::Episode,
                    span,
                    range,
                )
            }
            "min" | "max" | "first" | "last" => {
                let kind = match f {
                    "min" => AccKind::Min,
                    "max" => AccKind::Max,
                    "first" => AccKind::First,
                    _ => AccKind::Last,
                };
                if matches!(kind, AccKind::Min | AccKind::Max) {
                    numeric(self)?;
                }
                let range = ranges(self);
                acc(self, kind, arg, a_ty, range)
            }
            "changes" => acc(
                self,
                AccKind::Changes,
                arg,
                num_ty,
                vec![Interval::NON_NEG; a_ty.width()],
            ),
            "var" | "std" => {
                numeric(self)?;
                let range = ranges(self)
                    .into_iter()
                    .map(|r| Interval::new(0.0, ((r.hi - r.lo) / 2.0).powi(2)))
                    .map(|r| if r.hi.is_nan() { Interval::NON_NEG } else { r })
                    .collect();
                let var = acc(self, AccKind::Var, arg, num_ty, range)?;
                if f == "var" {
                    Some(var)
                } else {
                    self.unary(Op1::Sqrt, var, span)
                }
            }
            _ => unreachable!("`{}` is listed in AGGREGATES", name.name),
        }
    }

    /// An aggregate's argument or filter: step-level, with no aggregate inside.
    /// `outer` is the aggregate's name, where the report points second.
    fn step_operand(&mut self, f: &str, e: &crate::lang::ast::Expr, outer: Span) -> Option<Id> {
        self.aggregate_ctx.push((f.to_string(), outer));
        let id = self.expr(e);
        self.aggregate_ctx.pop();
        let id = id?;
        if self.b.node(id).level != Level::Episode {
            return Some(id);
        }
        self.nested_aggregate(f, outer, id);
        None
    }

    /// Reports the streamability rule: an aggregate found below `id`, inside `f`.
    pub(super) fn nested_aggregate(&mut self, f: &str, outer: Span, id: Id) {
        let inner = self.find_aggregate(id);
        let inner_node = self.b.node(inner);
        let inner_name = match &inner_node.term {
            Term::Acc {
                kind: AccKind::Count,
                filter: None,
                arg,
            } if self.b.const_value(*arg) == Some(vec![1.0]) => "len",
            Term::Acc { kind, .. } => kind.name(),
            Term::Mean { .. } => "mean",
            _ => "an aggregate",
        };
        let help = match (f, inner_name) {
            ("sum", "mean") => "`sum(a - mean(a))` needs two passes: use `var(a)` (times `len` for the sum of squares)".to_string(),
            ("mean", "mean") => "`mean(a - mean(a))` is 0; for the spread use `var(a)` or `std(a)`".to_string(),
            (_, "len") => format!("`len` is only known at the episode's end: divide outside, e.g. `{f}(...) / len`"),
            _ => format!("an aggregate folds steps one at a time, so its argument cannot depend on the whole episode; compute `{f}` of the step values and combine the results outside"),
        };
        let inner_span = inner_node.span;
        self.error(
            Diagnostic::new(
                Code::NestedAggregate,
                inner_span,
                format!("`{inner_name}` inside `{f}` is not streamable"),
            )
            .label("an episode-level value inside an aggregate")
            .related(outer, format!("the outer `{f}`"))
            .help(help),
        );
    }

    /// The first aggregate (accumulator or mean) below an episode-level node.
    fn find_aggregate(&self, id: Id) -> Id {
        let node = self.b.node(id);
        if matches!(node.term, Term::Acc { .. } | Term::Mean { .. }) {
            return id;
        }
        let children = node.term.children();
        children
            .into_iter()
            .find(|c| self.b.node(*c).level == Level::Episode)
            .map_or(id, |c| self.find_aggregate(c))
    }

    fn gamma(&mut self, e: &crate::lang::ast::Expr) -> Option<f64> {
        let id = self.constant(e, "the discount `gamma`")?;
        Some(self.b.const_value(id).expect("constant")[0])
    }
}

fn self_unary(f: &str) -> Op1 {
    match f {
        "log" => Op1::Log,
        "exp" => Op1::Exp,
        "sqrt" => Op1::Sqrt,
        "abs" => Op1::Abs,
        "log1p" => Op1::Log1p,
        "sign" => Op1::Sign,
        "norm" => Op1::Norm,
        _ => Op1::Softmax,
    }
}

/// The range of `sum` / `discounted` over entries in `r`. With no filter at
/// least one step is folded (len ≥ 1); with one, possibly none (sum 0).
fn sum_range(kind: AccKind, r: Interval, filtered: bool) -> Interval {
    if let AccKind::Discounted(g) = kind {
        let g = g.0;
        if g.abs() < 1.0 {
            let m = r.lo.abs().max(r.hi.abs()) / (1.0 - g.abs());
            if g >= 0.0 {
                let lo = if r.lo >= 0.0 { 0.0 } else { r.lo / (1.0 - g) };
                let hi = if r.hi <= 0.0 { 0.0 } else { r.hi / (1.0 - g) };
                return Interval::new(lo, hi);
            }
            return Interval::new(-m, m);
        }
    }
    let lo = if r.lo >= 0.0 {
        if filtered {
            0.0
        } else {
            r.lo
        }
    } else {
        f64::NEG_INFINITY
    };
    let hi = if r.hi <= 0.0 {
        if filtered {
            0.0
        } else {
            r.hi
        }
    } else {
        f64::INFINITY
    };
    Interval::new(lo, hi)
}

/// The relational rule for rates: `agg / len` where the aggregate folds at
/// most `len` steps. `count(p) / len` and `changes(e) / len` lie in [0, 1],
/// `sum(e) / len` in e's range (joined with 0 when filtered), and a constant
/// factor on the numerator scales the result. Plain interval division would
/// lose the correlation between numerator and `len` and give [0, ∞).
pub(super) fn rate_range(c: &Checker, num: Id, den: Id) -> Option<Vec<Interval>> {
    let is_len = |id: Id| {
        matches!(&c.b.node(id).term, Term::Acc { kind: AccKind::Count, arg, filter: None }
            if c.b.const_value(*arg) == Some(vec![1.0]))
    };
    if !is_len(den) {
        return None;
    }
    fn per_step(c: &Checker, id: Id) -> Option<Vec<Interval>> {
        match &c.b.node(id).term {
            Term::Acc {
                kind: AccKind::Count | AccKind::Changes,
                ..
            } => Some(vec![Interval::UNIT; c.b.node(id).ty.width()]),
            Term::Acc {
                kind: AccKind::Sum,
                arg,
                filter,
            } => {
                let w = c.b.node(id).ty.width();
                Some(
                    (0..w)
                        .map(|i| {
                            let r = c.entry_range(*arg, i);
                            if filter.is_some() {
                                r.hull(Interval::point(0.0))
                            } else {
                                r
                            }
                        })
                        .collect(),
                )
            }
            Term::Pack(xs) => xs.iter().map(|x| per_step(c, *x).map(|r| r[0])).collect(),
            Term::Binary(Op2::Mul, a, b) => {
                let (k, x) = if c.b.node(*a).level == Level::Const {
                    (*a, *b)
                } else {
                    (*b, *a)
                };
                if c.b.node(k).level != Level::Const {
                    return None;
                }
                let inner = per_step(c, x)?;
                let w = inner.len().max(c.b.node(k).ty.width());
                Some(
                    (0..w)
                        .map(|i| {
                            inner[if inner.len() == 1 { 0 } else { i }].mul(c.entry_range(k, i))
                        })
                        .collect(),
                )
            }
            _ => None,
        }
    }
    per_step(c, num)
}

trait Scalar {
    fn with_scalar(self) -> Self;
}
impl Scalar for Ty {
    fn with_scalar(self) -> Ty {
        Ty {
            vector: None,
            ..self
        }
    }
}
