//! Aggregates: an accumulator kind's call lowered to its IR node (generic
//! over the kinds of [`crate::ir::acc`]), the derived `mean` and `std`, and
//! the streamability rule.

use super::Checker;
use crate::diag::codes::Code;
use crate::diag::Diagnostic;
use crate::ir::acc::{AccSyntax, ArgRule, Count, ValueElem};
use crate::ir::{AccKind, Elem, Id, Interval, Level, Op1, Op2, Term, Ty};
use crate::lang::ast::{Arg, Expr, Ident, Span};
use crate::lang::functions::Derived;

impl Checker {
    /// `kind(e [where p], params...)`: one accumulator node.
    pub(super) fn aggregate(
        &mut self,
        a: AccSyntax,
        name: &Ident,
        args: &[Arg],
        span: Span,
    ) -> Option<Id> {
        let (arg, filter) = self.aggregate_operands(a.name, name, &args[0])?;
        let want = match a.arg {
            ArgRule::Number => Some(Elem::Number),
            ArgRule::Bool => Some(Elem::Bool),
            ArgRule::Any => None,
        };
        if let Some(elem) = want {
            self.expect_elem(arg, elem, args[0].value.span, &format!("`{}`", a.name))?;
        }
        let mut params = Vec::with_capacity(a.params.len());
        for (what, p) in a.params.iter().zip(&args[1..]) {
            let id = self.constant(&p.value, what)?;
            params.push(self.b.const_value(id).expect("constant")[0]);
        }
        let kind = (a.make)(&params);
        // `count(true)` is `len`, which is known to be at least 1.
        let is_len = matches!(kind, AccKind::Count(_))
            && filter.is_none()
            && self.b.const_value(arg) == Some(vec![1.0]);
        if is_len {
            return Some(self.len(span));
        }
        self.accumulator(kind, a.value, arg, filter, span)
    }

    /// The node of `kind` over `arg`: its type and per-entry range from the kind.
    fn accumulator(
        &mut self,
        kind: AccKind,
        value: ValueElem,
        arg: Id,
        filter: Option<Id>,
        span: Span,
    ) -> Option<Id> {
        let a_ty = self.b.node(arg).ty;
        let ty = match value {
            ValueElem::Number => Ty {
                elem: Elem::Number,
                vector: a_ty.vector,
            },
            ValueElem::OfArg => a_ty,
        };
        let range = (0..a_ty.width())
            .map(|i| kind.range(self.entry_range(arg, i), filter.is_some()))
            .collect();
        let term = Term::Acc { kind, arg, filter };
        self.mk(term, ty, Level::Episode, span, range)
    }

    /// `mean(e where p)` = `sum(e where p) / count(p)`; `std(e)` = `sqrt(var(e))`.
    pub(super) fn derived(
        &mut self,
        d: Derived,
        name: &Ident,
        args: &[Arg],
        span: Span,
    ) -> Option<Id> {
        let f = match d {
            Derived::Mean => "mean",
            Derived::Std => "std",
        };
        let (arg, filter) = self.aggregate_operands(f, name, &args[0])?;
        self.expect_elem(arg, Elem::Number, args[0].value.span, &format!("`{f}`"))?;
        let number = ValueElem::Number;
        match d {
            Derived::Std => {
                let var =
                    self.accumulator(AccKind::Var(crate::ir::acc::Var), number, arg, filter, span)?;
                self.unary(Op1::Sqrt, var, span)
            }
            Derived::Mean => {
                let sum_kind = AccKind::Sum(crate::ir::acc::Sum);
                let sum = self.accumulator(sum_kind, number, arg, filter, span)?;
                let count = match filter {
                    None => self.len(span),
                    Some(p) => self.accumulator(AccKind::Count(Count), number, p, None, span)?,
                };
                let ty = self.b.node(sum).ty;
                let a_ty = self.b.node(arg).ty;
                let range = (0..a_ty.width())
                    .map(|i| self.entry_range(arg, i))
                    .collect();
                self.mk(Term::Mean { sum, count }, ty, Level::Episode, span, range)
            }
        }
    }

    /// An aggregate's argument and its `where` filter (a scalar bool), both
    /// step-level with no aggregate inside.
    fn aggregate_operands(
        &mut self,
        f: &str,
        name: &Ident,
        first: &Arg,
    ) -> Option<(Id, Option<Id>)> {
        let arg = self.step_operand(f, &first.value, name.span);
        let filter = match &first.filter {
            Some(p) => Some(self.filter(f, p, name.span)?),
            None => None,
        };
        Some((arg?, filter))
    }

    fn filter(&mut self, f: &str, p: &Expr, outer: Span) -> Option<Id> {
        let id = self.step_operand(f, p, outer)?;
        self.expect_elem(id, Elem::Bool, p.span, "a `where` filter")?;
        if self.b.node(id).ty.vector.is_some() {
            self.error(
                Diagnostic::new(
                    Code::TypeMismatch,
                    p.span,
                    "a `where` filter must be a single boolean per step",
                )
                .label("a vector of booleans")
                .help("select steps with a scalar condition; index the vector, e.g. `obs[0] > 0`"),
            );
            return None;
        }
        Some(id)
    }

    /// An aggregate's argument or filter: step-level, with no aggregate inside.
    /// `outer` is the aggregate's name, where the report points second.
    fn step_operand(&mut self, f: &str, e: &Expr, outer: Span) -> Option<Id> {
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
                kind: AccKind::Count(_),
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
}

/// The relational rule for rates: `agg / len` where the aggregate folds at
/// most `len` steps, in the range its kind gives (`Accumulator::rate_range`:
/// `count(p) / len` in [0, 1], `sum(e) / len` in e's range), and a constant
/// factor on the numerator scales the result. Plain interval division would
/// lose the correlation between numerator and `len` and give [0, ∞).
pub(super) fn rate_range(c: &Checker, num: Id, den: Id) -> Option<Vec<Interval>> {
    let is_len = |id: Id| {
        matches!(&c.b.node(id).term, Term::Acc { kind: AccKind::Count(_), arg, filter: None }
            if c.b.const_value(*arg) == Some(vec![1.0]))
    };
    if !is_len(den) {
        return None;
    }
    fn per_step(c: &Checker, id: Id) -> Option<Vec<Interval>> {
        match &c.b.node(id).term {
            Term::Acc { kind, arg, filter } => (0..c.b.node(id).ty.width())
                .map(|i| kind.rate_range(c.entry_range(*arg, i), filter.is_some()))
                .collect(),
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
