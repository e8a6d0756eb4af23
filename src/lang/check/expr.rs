//! Lowering expressions: types, levels, broadcasting, folding and ranges.

use super::{Binding, Checker};
use crate::diag::codes::Code;
use crate::diag::{did_you_mean, Diagnostic};
use crate::ir::{ops, Elem, Id, Interval, Level, Op1, Op2, Term, Ty};
use crate::lang::ast::{BinOp, Expr, ExprKind, Ident, Span, UnOp};
use crate::schema::StreamType;

impl Checker {
    pub(super) fn lower_expr(&mut self, e: &Expr) -> Option<Id> {
        let span = e.span;
        match &e.kind {
            ExprKind::Number(v) => Some(self.constant_node(vec![*v], Ty::NUMBER, span)),
            ExprKind::Bool(b) => Some(self.constant_node(vec![*b as u8 as f64], Ty::BOOL, span)),
            ExprKind::Vector(items) => self.vector_literal(items, span),
            ExprKind::Name(id) => self.name(id),
            ExprKind::Unary(op, a) => self.unary_expr(*op, a, span),
            ExprKind::Binary(op, a, b) => self.binary_expr(*op, a, b, span),
            ExprKind::If(c, a, b) => self.if_expr(c, a, b, span),
            ExprKind::Has(a, name) => self.has_expr(a, name, span),
            ExprKind::In(a, names) => self.in_expr(a, names, span),
            ExprKind::Index(a, i) => self.index_expr(a, i, span),
            ExprKind::Slice(a, lo, hi) => self.slice_expr(a, lo, hi, span),
            ExprKind::Call(name, args) => self.call(name, args, span),
        }
    }

    /// `-a`, `not a`
    fn unary_expr(&mut self, op: UnOp, a: &Expr, span: Span) -> Option<Id> {
        let a_id = self.expr(a)?;
        let (want, op1) = match op {
            UnOp::Neg => (Elem::Number, Op1::Neg),
            UnOp::Not => (Elem::Bool, Op1::Not),
        };
        self.expect_elem(
            a_id,
            want,
            a.span,
            if want == Elem::Number { "`-`" } else { "`not`" },
        )?;
        self.unary(op1, a_id, span)
    }

    /// `if c then a else b`, element-wise.
    fn if_expr(&mut self, c: &Expr, a: &Expr, b: &Expr, span: Span) -> Option<Id> {
        let (c_id, a_id, b_id) = (self.expr(c), self.expr(a), self.expr(b));
        let (c_id, a_id, b_id) = (c_id?, a_id?, b_id?);
        self.expect_elem(c_id, Elem::Bool, c.span, "an `if` condition")?;
        if let Some((da, db)) = self.elem_mismatch(a_id, b_id) {
            self.error(
                Diagnostic::new(
                    Code::TypeMismatch,
                    b.span,
                    format!("the branches of `if` differ: {da} and {db}"),
                )
                .label(format!("this is {db}"))
                .related(a.span, format!("this is {da}"))
                .help("both branches must have the same type"),
            );
            return None;
        }
        let parts = [(c_id, c.span), (a_id, a.span), (b_id, b.span)];
        let width = self.widths(&parts)?;
        let level = self.join(&parts)?;
        let ty = Ty {
            elem: self.b.node(a_id).ty.elem,
            vector: width,
        };
        let range = (0..ty.width())
            .map(|i| self.entry_range(a_id, i).hull(self.entry_range(b_id, i)))
            .collect();
        self.mk(Term::Select(c_id, a_id, b_id), ty, level, span, range)
    }

    /// `a has NAME`: a component of the discrete value's name.
    fn has_expr(&mut self, a: &Expr, name: &Ident, span: Span) -> Option<Id> {
        let (s, a_id) = self.discrete_operand(a, "has")?;
        let set = self.discrete_set(s).expect("discrete_operand checked it");
        if !set.is_component(&name.name) {
            let mut comps: Vec<&str> = set
                .components
                .iter()
                .flatten()
                .map(|c| c.as_str())
                .collect();
            comps.sort();
            comps.dedup();
            let help = match did_you_mean(&name.name, comps.iter().copied()) {
                Some(h) => format!("did you mean `{h}`?"),
                None => format!("the components are: {}", comps.join(", ")),
            };
            let stream = self.schema.streams[s].name.clone();
            self.error(
                Diagnostic::new(
                    Code::UnknownAction,
                    name.span,
                    format!("no value of `{stream}` has the component `{}`", name.name),
                )
                .label("unknown action name")
                .help(help),
            );
            return None;
        }
        let ids = set
            .ids_having(&name.name)
            .into_iter()
            .map(|i| i as u32)
            .collect();
        self.in_set(a_id, ids, format!("has {}", name.name), span)
    }

    /// `a in { A, B }`: exact names.
    fn in_expr(&mut self, a: &Expr, names: &[Ident], span: Span) -> Option<Id> {
        let (s, a_id) = self.discrete_operand(a, "in { }")?;
        let mut ids = Vec::new();
        for n in names {
            ids.push(self.discrete_name(s, n)? as u32);
        }
        ids.sort();
        ids.dedup();
        let label = format!(
            "in {{ {} }}",
            names
                .iter()
                .map(|n| n.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        self.in_set(a_id, ids, label, span)
    }

    /// `a[i]`, `i` a constant.
    fn index_expr(&mut self, a: &Expr, i: &Expr, span: Span) -> Option<Id> {
        let a_id = self.expr(a)?;
        let n = self.vector_width(a_id, a.span, "indexed")?;
        let i_val = self.const_index(i)?;
        if i_val < 0 || i_val as usize >= n {
            self.error(
                Diagnostic::new(
                    Code::IndexRange,
                    i.span,
                    format!("index {i_val} is out of range for a vector({n})"),
                )
                .label(format!("valid indices are 0..{}", n - 1))
                .help("indices are 0-based"),
            );
            return None;
        }
        let node = self.b.node(a_id);
        let ty = Ty {
            elem: node.ty.elem,
            vector: None,
        };
        let (level, range) = (node.level, vec![node.range[i_val as usize]]);
        self.mk(Term::Index(a_id, i_val as usize), ty, level, span, range)
    }

    /// `a[lo..hi]`, half-open, constant bounds.
    fn slice_expr(&mut self, a: &Expr, lo: &Expr, hi: &Expr, span: Span) -> Option<Id> {
        let a_id = self.expr(a)?;
        let n = self.vector_width(a_id, a.span, "sliced")?;
        let (lo_v, hi_v) = (self.const_index(lo)?, self.const_index(hi)?);
        if lo_v < 0 || hi_v as usize > n || lo_v >= hi_v {
            self.error(
                Diagnostic::new(
                    Code::IndexRange,
                    lo.span.to(hi.span),
                    format!("slice {lo_v}..{hi_v} does not fit a vector({n})"),
                )
                .label("out of range or empty")
                .help(format!("slices are half-open: 0 <= a < b <= {n}")),
            );
            return None;
        }
        let (lo_u, hi_u) = (lo_v as usize, hi_v as usize);
        let node = self.b.node(a_id);
        let ty = Ty {
            elem: node.ty.elem,
            vector: Some(hi_u - lo_u),
        };
        let (level, range) = (node.level, node.range[lo_u..hi_u].to_vec());
        self.mk(Term::Slice(a_id, lo_u, hi_u), ty, level, span, range)
    }

    fn vector_literal(&mut self, items: &[Expr], span: Span) -> Option<Id> {
        let ids: Vec<Option<Id>> = items.iter().map(|i| self.expr(i)).collect();
        let ids: Vec<Id> = ids.into_iter().collect::<Option<_>>()?;
        let elem = self.b.node(ids[0]).ty.elem;
        for (id, item) in ids.iter().zip(items) {
            let ty = self.b.node(*id).ty;
            if ty.vector.is_some() || ty.elem != elem || matches!(elem, Elem::Discrete(_)) {
                let d = self.describe(ty);
                self.error(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        item.span,
                        format!("vector entries must all be numbers or all bools; this is {d}"),
                    )
                    .label("not allowed here")
                    .help("vectors are flat: `[a, b, c]` of scalars"),
                );
                return None;
            }
        }
        let parts: Vec<(Id, Span)> = ids
            .iter()
            .copied()
            .zip(items.iter().map(|i| i.span))
            .collect();
        let level = self.join(&parts)?;
        let ty = Ty {
            elem,
            vector: Some(ids.len()),
        };
        let range = ids.iter().map(|&i| self.b.node(i).range[0]).collect();
        self.mk(Term::Pack(ids), ty, level, span, range)
    }

    fn name(&mut self, id: &Ident) -> Option<Id> {
        if let Some(entry) = self.scope.get_mut(&id.name) {
            entry.used = true;
            return Some(match entry.binding {
                Binding::Invalid => return None,
                Binding::Const(n) | Binding::Let(n) | Binding::Value(n) => n,
                Binding::Index(j) => self.constant_node(vec![j as f64], Ty::NUMBER, id.span),
                Binding::Stream(s) => self.stream(s, id.span),
            });
        }
        match id.name.as_str() {
            "len" => return Some(self.len(id.span)),
            "t" => {
                let range = vec![Interval::NON_NEG];
                return self.mk(Term::StepIndex, Ty::NUMBER, Level::Step, id.span, range);
            }
            _ => {}
        }
        let mut candidates: Vec<&str> = self.scope.keys().map(|k| k.as_str()).collect();
        candidates.extend(["len", "t"]);
        let mut d = Diagnostic::new(
            Code::UnknownName,
            id.span,
            format!("unknown name `{}`", id.name),
        )
        .label("not defined");
        let action_of = self.schema.streams.iter().find(|s| match &s.ty {
            StreamType::Discrete(set) => set.is_component(&id.name),
            _ => false,
        });
        if let Some(s) = action_of {
            d = d.help(format!(
                "`{}` is a value of `{}`: write `{} has {}`",
                id.name, s.name, s.name, id.name
            ));
        } else if let Some(h) = did_you_mean(&id.name, candidates) {
            d = d.help(format!("did you mean `{h}`?"));
        } else {
            d = d
                .help("define it with `let` or `const` above its first use, or declare the stream");
        }
        self.error(d);
        None
    }

    pub(super) fn stream(&mut self, s: usize, span: Span) -> Id {
        let (ty, range) = match &self.schema.streams[s].ty {
            StreamType::Number(b) => (Ty::NUMBER, vec![bounds(b)]),
            StreamType::Bool => (Ty::BOOL, vec![Interval::UNIT]),
            StreamType::Vector { len, bounds: b } => (
                Ty {
                    elem: Elem::Number,
                    vector: Some(*len),
                },
                vec![bounds(b); *len],
            ),
            StreamType::Discrete(set) => (
                Ty {
                    elem: Elem::Discrete(s),
                    vector: None,
                },
                vec![Interval::new(0.0, (set.names.len() as f64 - 1.0).max(0.0))],
            ),
        };
        let (id, new) = self.b.intern(Term::Stream(s), ty, Level::Step, span, range);
        if new {
            // Over the limit the error is recorded and the spec fails; the node stays valid.
            self.count_cells(ty.width(), span);
        }
        id
    }

    fn discrete_operand(&mut self, a: &Expr, what: &str) -> Option<(usize, Id)> {
        let a_id = self.expr(a)?;
        let ty = self.b.node(a_id).ty;
        match ty.elem {
            Elem::Discrete(s) => Some((s, a_id)),
            _ => {
                let d = self.describe(ty);
                self.error(
                    Diagnostic::new(Code::HasOnContinuous, a.span, format!("`{what}` needs a discrete value, found {d}"))
                        .label(format!("this is {d}"))
                        .help("`has`/`in` test discrete actions by name; compare continuous values instead, e.g. `action[0] > 0`"),
                );
                None
            }
        }
    }

    fn in_set(&mut self, a: Id, ids: Vec<u32>, label: String, span: Span) -> Option<Id> {
        let level = self.b.node(a).level;
        self.mk(
            Term::InSet(a, ids, label),
            Ty::BOOL,
            level,
            span,
            vec![Interval::UNIT],
        )
    }

    fn vector_width(&mut self, a: Id, span: Span, what: &str) -> Option<usize> {
        let ty = self.b.node(a).ty;
        match ty.vector {
            Some(n) => Some(n),
            None => {
                let d = self.describe(ty);
                self.error(
                    Diagnostic::new(
                        Code::TypeMismatch,
                        span,
                        format!("only vectors can be {what}; this is {d}"),
                    )
                    .label(format!("this is {d}"))
                    .help("remove the index: a scalar has one value"),
                );
                None
            }
        }
    }

    /// An index or slice bound: a constant integer (a family index counts).
    fn const_index(&mut self, e: &Expr) -> Option<i64> {
        let id = self.expr(e)?;
        let v = self
            .b
            .const_value(id)
            .filter(|v| v.len() == 1 && self.b.node(id).ty == Ty::NUMBER);
        match v {
            Some(v) if v[0].fract() == 0.0 && v[0].abs() < 1e15 => Some(v[0] as i64),
            _ => {
                self.error(
                    Diagnostic::new(Code::NotConstant, e.span, "an index must be a constant integer")
                        .label("not a constant integer")
                        .help("index with literals, `const` names or a family index: `bd torque[j in 0..3] = mean(action[j])`"),
                );
                None
            }
        }
    }

    /// Reports a type error unless `id`'s element type is `want`.
    pub(super) fn expect_elem(&mut self, id: Id, want: Elem, span: Span, what: &str) -> Option<()> {
        let ty = self.b.node(id).ty;
        if ty.elem == want {
            return Some(());
        }
        let found = self.describe(ty);
        let wanted = self.describe(Ty {
            elem: want,
            vector: None,
        });
        let help = match (want, ty.elem) {
            (Elem::Number, Elem::Bool) => {
                "a number from a boolean is `if p then 1 else 0`; count steps with `count(p)`"
                    .to_string()
            }
            (Elem::Bool, Elem::Number) => {
                "compare the number to get a boolean, e.g. `x > 0`".to_string()
            }
            (_, Elem::Discrete(s)) => {
                let n = &self.schema.streams[s].name;
                format!("test discrete values by name: `{n} has LEFT`, `{n} in {{ A, B }}`")
            }
            _ => format!("{what} takes {wanted}"),
        };
        self.error(
            Diagnostic::new(
                Code::TypeMismatch,
                span,
                format!("{what} needs {wanted}, found {found}"),
            )
            .label(format!("this is {found}"))
            .help(help),
        );
        None
    }

    fn binary_expr(&mut self, op: BinOp, a: &Expr, b: &Expr, span: Span) -> Option<Id> {
        let a_id = self.expr(a);
        // `action == LEFT`: a bare name on the right of a discrete comparison is a value name.
        let b_id = match (a_id, &b.kind, op) {
            (Some(a_id), ExprKind::Name(n), BinOp::Eq | BinOp::Ne)
                if !self.scope.contains_key(&n.name) =>
            {
                match self.b.node(a_id).ty.elem {
                    Elem::Discrete(s) => {
                        let v = self.discrete_name(s, n)?;
                        let ty = Ty {
                            elem: Elem::Discrete(s),
                            vector: None,
                        };
                        Some(self.constant_node(vec![v], ty, b.span))
                    }
                    _ => self.expr(b),
                }
            }
            _ => self.expr(b),
        };
        let (a_id, b_id) = (a_id?, b_id?);
        let op2 = match op {
            BinOp::Add => Op2::Add,
            BinOp::Sub => Op2::Sub,
            BinOp::Mul => Op2::Mul,
            BinOp::Div => Op2::Div,
            BinOp::Pow => Op2::Pow,
            BinOp::Eq => Op2::Eq,
            BinOp::Ne => Op2::Ne,
            BinOp::Lt => Op2::Lt,
            BinOp::Le => Op2::Le,
            BinOp::Gt => Op2::Gt,
            BinOp::Ge => Op2::Ge,
            BinOp::And => Op2::And,
            BinOp::Or => Op2::Or,
        };
        let what = format!("`{}`", op.symbol());
        match op {
            BinOp::Eq | BinOp::Ne => {
                if let Some((da, db)) = self.elem_mismatch(a_id, b_id) {
                    self.error(
                        Diagnostic::new(
                            Code::TypeMismatch,
                            span,
                            format!("{what} compares {da} with {db}"),
                        )
                        .label("different types")
                        .help("compare values of the same type"),
                    );
                    return None;
                }
            }
            BinOp::And | BinOp::Or => {
                let ra = self.expect_elem(a_id, Elem::Bool, a.span, &what);
                let rb = self.expect_elem(b_id, Elem::Bool, b.span, &what);
                ra.and(rb)?;
            }
            _ => {
                let ra = self.expect_elem(a_id, Elem::Number, a.span, &what);
                let rb = self.expect_elem(b_id, Elem::Number, b.span, &what);
                ra.and(rb)?;
            }
        }
        self.widths(&[(a_id, a.span), (b_id, b.span)])?;
        self.join(&[(a_id, a.span), (b_id, b.span)])?;
        self.binary(op2, a_id, b_id, span)
    }

    /// Builds `a op b` for operands already checked to fit together; `None`
    /// when they are constants whose result is not finite (reported by `mk`).
    pub(super) fn binary(&mut self, op: Op2, a: Id, b: Id, span: Span) -> Option<Id> {
        let (na, nb) = (self.b.node(a), self.b.node(b));
        let level = na.level.max(nb.level);
        let width = na.ty.vector.or(nb.ty.vector);
        let elem = match op {
            Op2::Add
            | Op2::Sub
            | Op2::Mul
            | Op2::Div
            | Op2::Pow
            | Op2::Min
            | Op2::Max
            | Op2::Dot => Elem::Number,
            _ => Elem::Bool,
        };
        let ty = Ty {
            elem,
            vector: if op == Op2::Dot { None } else { width },
        };
        let range = if op == Op2::Dot {
            let n = width.unwrap_or(1);
            let total = (0..n).fold(Interval::point(0.0), |acc, i| {
                acc.add(self.entry_range(a, i).mul(self.entry_range(b, i)))
            });
            vec![total]
        } else if op == Op2::Div {
            match super::aggregate::rate_range(self, a, b) {
                Some(r) => r,
                None => (0..ty.width())
                    .map(|i| op.range(self.entry_range(a, i), self.entry_range(b, i)))
                    .collect(),
            }
        } else {
            (0..ty.width())
                .map(|i| op.range(self.entry_range(a, i), self.entry_range(b, i)))
                .collect()
        };
        // No fallback node when folding fails: a constant-level term that is not a
        // `Term::Const` would reach the fold of every larger constant around it.
        self.mk(Term::Binary(op, a, b), ty, level, span, range)
    }

    pub(super) fn unary(&mut self, op: Op1, a: Id, span: Span) -> Option<Id> {
        let na = self.b.node(a);
        let ty = match op {
            Op1::Not => Ty {
                elem: Elem::Bool,
                ..na.ty
            },
            Op1::Norm => Ty::NUMBER,
            _ => Ty {
                elem: Elem::Number,
                ..na.ty
            },
        };
        let (level, range) = (na.level, op.range(&na.range));
        self.mk(Term::Unary(op, a), ty, level, span, range)
    }

    /// The range of entry `i` of a node, broadcasting scalars.
    pub(super) fn entry_range(&self, id: Id, i: usize) -> Interval {
        let r = &self.b.node(id).range;
        r[if r.len() == 1 { 0 } else { i }]
    }

    /// The common width of operands: scalars broadcast, vectors must agree.
    pub(super) fn widths(&mut self, parts: &[(Id, Span)]) -> Option<Option<usize>> {
        let mut width: Option<(usize, Span)> = None;
        for &(id, s) in parts {
            if let Some(n) = self.b.node(id).ty.vector {
                match width {
                    None => width = Some((n, s)),
                    Some((m, ms)) if m != n => {
                        self.error(
                            // Point at the two operands themselves: a label over the
                            // whole expression would overlap them and garble the report.
                            Diagnostic::new(
                                Code::VectorLength,
                                s,
                                format!("vectors of length {m} and {n} cannot be combined"),
                            )
                            .label(format!("vector({n})"))
                            .related(ms, format!("vector({m})"))
                            .help("slice or index one side so the lengths agree, e.g. `obs[0..3]`"),
                        );
                        return None;
                    }
                    _ => {}
                }
            }
        }
        Some(width.map(|(n, _)| n))
    }

    /// The level of a pointwise combination; step and episode values may not mix.
    pub(super) fn join(&mut self, parts: &[(Id, Span)]) -> Option<Level> {
        let step = parts
            .iter()
            .find(|(id, _)| self.b.node(*id).level == Level::Step);
        let episode = parts
            .iter()
            .find(|(id, _)| self.b.node(*id).level == Level::Episode);
        match (step, episode) {
            (Some(&(_, ss)), Some(&(eid, es))) => {
                if let Some((outer, outer_span)) = self.aggregate_ctx.last().cloned() {
                    // Inside an aggregate's argument this is the streamability rule.
                    self.nested_aggregate(&outer, outer_span, eid);
                    return None;
                }
                self.error(
                    Diagnostic::new(Code::Level, es, "a step-level value is combined with an episode-level one")
                        .label("one value per episode")
                        .related(ss, "one value per step")
                        .help("aggregate the step-level side first (e.g. `mean(...)`), or move the episode-level value out of the per-step expression"),
                );
                None
            }
            _ => Some(
                parts
                    .iter()
                    .map(|(id, _)| self.b.node(*id).level)
                    .max()
                    .unwrap_or(Level::Const),
            ),
        }
    }

    /// `len`: `count(true)`.
    pub(super) fn len(&mut self, span: Span) -> Id {
        let t = self.constant_node(vec![1.0], Ty::BOOL, span);
        let term = Term::Acc {
            kind: crate::ir::AccKind::Count(crate::ir::acc::Count),
            arg: t,
            filter: None,
        };
        let range = vec![Interval::new(1.0, f64::INFINITY)];
        self.b
            .intern(term, Ty::NUMBER, Level::Episode, span, range)
            .0
    }

    /// The two nodes' types, described, when their element types differ
    /// (the one check `if` branches and `==`/`!=` operands share).
    fn elem_mismatch(&self, a: Id, b: Id) -> Option<(String, String)> {
        let (ta, tb) = (self.b.node(a).ty, self.b.node(b).ty);
        (ta.elem != tb.elem).then(|| (self.describe(ta), self.describe(tb)))
    }

    /// Interns a node: folds constants and warns about undefined operations.
    pub(super) fn mk(
        &mut self,
        term: Term,
        ty: Ty,
        level: Level,
        span: Span,
        range: Vec<Interval>,
    ) -> Option<Id> {
        if level == Level::Const && !matches!(term, Term::Const(_)) {
            let values = self.fold(&term, ty.width());
            let Some(values) = values.filter(|v| v.iter().all(|x| x.is_finite())) else {
                self.error(
                    Diagnostic::new(
                        Code::ConstEval,
                        span,
                        "this constant evaluates to NaN or infinity",
                    )
                    .label("not finite")
                    .help(
                        "check for a division by zero, a logarithm of a non-positive number \
                         or an overflow (a product or power past 1.8e308)",
                    ),
                );
                return None;
            };
            return Some(self.constant_node(values, ty, span));
        }
        let (id, new) = self.b.intern(term, ty, level, span, range);
        if new {
            if !self.count_cells(ty.width(), span) {
                return None;
            }
            self.warn_undefined(id);
        }
        Some(id)
    }

    fn warn_undefined(&mut self, id: Id) {
        let node = self.b.node(id);
        let span = node.span;
        let (what, arg, bad): (&str, Id, fn(Interval) -> bool) = match node.term {
            Term::Unary(Op1::Log, a) => ("`log`'s argument", a, |r| r.lo <= 0.0),
            Term::Unary(Op1::Sqrt, a) => ("`sqrt`'s argument", a, |r| r.lo < 0.0),
            Term::Unary(Op1::Log1p, a) => ("`log1p`'s argument", a, |r| r.lo <= -1.0),
            Term::Binary(Op2::Div, _, b) => ("the divisor", b, |r| r.contains(0.0)),
            _ => return,
        };
        let r = &self.b.node(arg).range;
        if let Some(hit) = r.iter().find(|x| bad(**x)).copied() {
            let help = match node.term {
                Term::Binary(..) => "guard the divisor, e.g. `max(x, 1)`",
                _ => "guard the argument, e.g. `max(x, 1)` or `log1p(x)` for counts",
            };
            self.error(
                Diagnostic::new(
                    Code::MaybeUndefined,
                    span,
                    format!("{what} may be out of its domain: inferred range {hit}"),
                )
                .label("may be NaN or infinite on some trajectory")
                .help(help),
            );
        }
    }

    /// The value of a term whose operands are all constants (`Term::Const`
    /// nodes, as `mk` leaves every constant-level term); `None` if one is not.
    fn fold(&self, term: &Term, width: usize) -> Option<Vec<f64>> {
        let children = term.children();
        if children.iter().any(|&id| self.b.const_value(id).is_none()) {
            return None;
        }
        let val = |id: Id| self.b.const_value(id).unwrap_or_default();
        let at = |v: &[f64], i: usize| v[if v.len() == 1 { 0 } else { i }];
        let values = match term {
            Term::Unary(op, a) => {
                let a = val(*a);
                let mut out = vec![0.0; width];
                op.apply_vector(&a, &mut out);
                out
            }
            Term::Binary(Op2::Dot, a, b) => vec![ops::apply_dot(&val(*a), &val(*b))],
            Term::Binary(op, a, b) => {
                let (a, b) = (val(*a), val(*b));
                (0..width).map(|i| op.apply(at(&a, i), at(&b, i))).collect()
            }
            Term::Select(c, a, b) => {
                let (c, a, b) = (val(*c), val(*a), val(*b));
                (0..width)
                    .map(|i| {
                        if at(&c, i) != 0.0 {
                            at(&a, i)
                        } else {
                            at(&b, i)
                        }
                    })
                    .collect()
            }
            Term::InSet(a, ids, _) => vec![ids.contains(&(val(*a)[0] as u32)) as u8 as f64],
            Term::Index(a, i) => vec![val(*a)[*i]],
            Term::Slice(a, lo, hi) => val(*a)[*lo..*hi].to_vec(),
            Term::Pack(xs) => xs.iter().map(|x| val(*x)[0]).collect(),
            // Streams, `t`, `prev` and aggregates are never constant-level.
            _ => return None,
        };
        Some(values)
    }
}

fn bounds(b: &Option<crate::schema::Bounds>) -> Interval {
    b.map_or(Interval::ALL, |b| Interval::new(b.lo, b.hi))
}
