//! Function calls: which function a call names (the language's table,
//! [`crate::lang::functions`]), its filters and arity, and the pointwise
//! functions and `prev`. Aggregates are lowered in `check::aggregate`.

use super::Checker;
use crate::diag::codes::Code;
use crate::diag::{did_you_mean, Diagnostic};
use crate::ir::{Elem, Id, Interval, Level, Op2, Term, Ty, F64};
use crate::lang::ast::{Arg, Ident, Span};
use crate::lang::functions::{self, Form, Function, Pointwise, Refusal};

impl Checker {
    pub(super) fn call(&mut self, name: &Ident, args: &[Arg], span: Span) -> Option<Id> {
        let Some(f) = functions::lookup(&name.name, args.len()) else {
            self.unknown_function(name);
            return None;
        };
        if let Form::Refused(why) = f.form {
            self.refused(f.name, why, name.span);
            return None;
        }
        self.check_filters(&f, args)?;
        self.check_arity(&f, args.len(), span)?;
        match f.form {
            Form::Aggregate(a) => self.aggregate(a, name, args, span),
            Form::Derived(d) => self.derived(d, name, args, span),
            Form::Prev => self.prev(args, span),
            Form::Pointwise { op, .. } => self.pointwise(op, f.name, args, span),
            Form::Refused(_) => unreachable!("reported above"),
        }
    }

    fn unknown_function(&mut self, name: &Ident) {
        let f = name.name.as_str();
        let names = functions::names();
        let d = Diagnostic::new(
            Code::UnknownFunction,
            name.span,
            format!("unknown function `{f}`"),
        )
        .label("not a function");
        let d = match did_you_mean(f, names.iter().copied()) {
            Some(h) => d.help(format!("did you mean `{h}`?")),
            None => d.help(Code::UnknownFunction.explanation()),
        };
        self.error(d);
    }

    fn refused(&mut self, f: &str, r: Refusal, span: Span) {
        self.error(
            Diagnostic::new(
                Code::NotStreamable,
                span,
                format!("`{f}` is not streamable: {}", r.why),
            )
            .label("no fixed-size running state")
            .help(format!(
                "an aggregate folds into a fixed-size state (what the encoder keeps); {}",
                r.instead
            )),
        );
    }

    /// `where` belongs to an aggregate's first argument only.
    fn check_filters(&mut self, f: &Function, args: &[Arg]) -> Option<()> {
        let aggregate = f.is_aggregate();
        let misplaced = args
            .iter()
            .enumerate()
            .find_map(|(i, a)| a.filter.as_ref().filter(|_| !aggregate || i > 0));
        let Some(filter) = misplaced else {
            return Some(());
        };
        let what = if aggregate {
            "this argument"
        } else {
            "a pointwise function"
        };
        self.error(
            Diagnostic::new(
                Code::MisplacedFilter,
                filter.span,
                format!("`where` cannot filter {what}"),
            )
            .label("filter not allowed here")
            .help("filters select the steps an aggregate folds: `mean(x where p)`"),
        );
        None
    }

    fn check_arity(&mut self, f: &Function, nargs: usize, span: Span) -> Option<()> {
        let expected = f.arity();
        if nargs == expected {
            return Some(());
        }
        let plural = |n: usize| if n == 1 { "" } else { "s" };
        let mut forms: Vec<Function> = functions::all().filter(|g| g.name == f.name).collect();
        // The aggregate form first: `min(e)` (over the episode) or `min(a, b)`.
        forms.sort_by_key(|g| !g.is_aggregate());
        let write = if forms.len() > 1 {
            let form = |g: &Function| match g.form {
                Form::Pointwise { arity, .. } => {
                    let args = ["a", "b", "c"][..arity.min(3)].join(", ");
                    format!("`{}({args})` (pointwise)", g.name)
                }
                _ => format!("`{}(e)` (over the episode)", g.name),
            };
            forms.iter().map(form).collect::<Vec<_>>().join(" or ")
        } else {
            format!("`{}` with {expected} argument{}", f.name, plural(expected))
        };
        self.error(
            Diagnostic::new(
                Code::Arity,
                span,
                format!(
                    "`{}` takes {expected} argument{}, got {nargs}",
                    f.name,
                    plural(expected)
                ),
            )
            .label("wrong number of arguments")
            .help(format!("write {write}")),
        );
        None
    }

    /// Numbers in, numbers out, entry by entry (`dot` and `norm` reduce a vector).
    fn pointwise(&mut self, op: Pointwise, f: &str, args: &[Arg], span: Span) -> Option<Id> {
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
        match op {
            Pointwise::Min => self.binary(Op2::Min, ids[0], ids[1], span),
            Pointwise::Max => self.binary(Op2::Max, ids[0], ids[1], span),
            Pointwise::Dot => self.binary(Op2::Dot, ids[0], ids[1], span),
            Pointwise::Clamp => {
                let lower = self.binary(Op2::Max, ids[0], ids[1], span)?;
                self.binary(Op2::Min, lower, ids[2], span)
            }
            Pointwise::Unary(op) => self.unary(op, ids[0], span),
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
