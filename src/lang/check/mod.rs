//! Stages 2–4: name resolution, type and level checking, and range
//! inference, in one walk that lowers the AST into the checked IR
//! ([`crate::ir`]).
//!
//! The walk never stops at the first problem: a bad sub-expression is
//! reported and poisons only the expression containing it (`None`), so one
//! run reports every independent error.

mod aggregate;
mod calls;
mod expr;
mod index;
mod schema;

pub use index::{BdInfo, Def, DefKind, Facts, Index, Ref};
pub use schema::RESERVED;

use super::ast::{self, Item, Normalization, Span, Spec};
use super::limits;
use crate::diag::codes::Code;
use crate::diag::{did_you_mean, Diagnostic};
use crate::ir::{Bd, Builder, Elem, Id, Interval, Level, Program, Term, Ty, F64};
use std::collections::{HashMap, HashSet};

/// What a name in scope stands for.
#[derive(Debug, Clone, Copy)]
enum Binding {
    Stream(usize),
    Const(Id),
    Let(Id),
    /// A family index `j` while one instance is checked.
    Index(i64),
    /// `x` inside `normalize`.
    Value(Id),
    /// A `const` or `let` whose definition has an error, reported there:
    /// its uses are poisoned without a second, misleading "unknown name".
    Invalid,
}

#[derive(Debug)]
struct Entry {
    binding: Binding,
    span: Span,
    used: bool,
}

pub(crate) struct Checker {
    b: Builder,
    schema: crate::schema::Schema,
    scope: HashMap<String, Entry>,
    diags: Vec<Diagnostic>,
    seen: HashSet<(Code, Span, String)>,
    /// The aggregates whose argument is being lowered (innermost last).
    aggregate_ctx: Vec<(String, Span)>,
    /// Sum of the widths of the non-constant nodes so far (`limits::MAX_CELLS`).
    cells: usize,
    /// Definitions, uses and facts by position, for editors.
    index: index::Recorder,
}

/// Checks a parsed spec. Returns the program when there is no error, and
/// every diagnostic (warnings included) either way.
pub fn check(spec: &Spec) -> (Option<Program>, Vec<Diagnostic>) {
    let (program, diags, _) = check_indexed(spec);
    (program, diags)
}

/// [`check`], with the side table of what was resolved and inferred where.
pub fn check_indexed(spec: &Spec) -> (Option<Program>, Vec<Diagnostic>, Index) {
    let mut diags = Vec::new();
    let Some(schema) = schema::resolve(spec, &mut diags) else {
        return (None, diags, Index::default());
    };
    let mut c = Checker::new(spec, schema, diags);
    let mut bds = Vec::new();
    let mut bd_names: HashMap<String, Span> = HashMap::new();
    for item in &spec.items {
        match item {
            Item::Env(_) | Item::Streams { .. } => {}
            Item::Const { name, value } => c.const_item(name, value),
            Item::Let { name, value } => {
                let id = c.expr(value);
                c.define(name, id.map_or(Binding::Invalid, Binding::Let));
            }
            Item::Bd(decl) => c.bd_item(decl, &mut bd_names, &mut bds),
        }
    }
    if bd_names.is_empty() {
        let end = spec_end(spec);
        c.error(
            Diagnostic::new(Code::NoBd, Span::new(end, end), "the spec defines no BD")
                .label("the spec ends here without a `bd`")
                .help("add a behavior descriptor, e.g. `bd speed = mean(reward)`"),
        );
    }
    c.report_unused();
    let index = c.finish_index();
    let Checker {
        b,
        schema,
        mut diags,
        ..
    } = c;
    diags.sort_by_key(|d| (d.span.start, d.code));
    let ok = !diags.iter().any(|d| d.is_error());
    (ok.then(|| b.finish(schema, bds)), diags, index)
}

impl Checker {
    /// A checker with the schema's streams in scope (and in the index).
    fn new(spec: &Spec, schema: crate::schema::Schema, diags: Vec<Diagnostic>) -> Checker {
        let mut c = Checker {
            b: Builder::default(),
            schema,
            scope: HashMap::new(),
            diags,
            seen: HashSet::new(),
            aggregate_ctx: Vec::new(),
            cells: 0,
            index: index::Recorder::default(),
        };
        for s in &c.schema.streams {
            let span = declared_stream(spec, &s.name);
            c.index.define(&s.name, DefKind::Stream, span, None);
        }
        for (i, s) in c.schema.streams.iter().enumerate() {
            c.scope.insert(
                s.name.clone(),
                Entry {
                    binding: Binding::Stream(i),
                    span: Span::default(),
                    used: true,
                },
            );
        }
        c
    }

    /// `const NAME = value`: defined when the value is known at compile time.
    fn const_item(&mut self, name: &ast::Ident, value: &ast::Expr) {
        let id = self.expr(value);
        if id.is_some_and(|id| self.b.node(id).level != Level::Const) {
            self.error(
                Diagnostic::new(
                    Code::NotConstant,
                    value.span,
                    format!("`const {}` is not a compile-time constant", name.name),
                )
                .label("depends on the trajectory")
                .help(format!(
                    "use `let {} = ...` for values computed from streams",
                    name.name
                )),
            );
            self.define(name, Binding::Invalid);
        } else {
            self.define(name, id.map_or(Binding::Invalid, Binding::Const));
        }
    }

    /// `bd NAME = ...`: its BDs appended to `bds` unless the name is taken.
    fn bd_item(
        &mut self,
        decl: &ast::BdDecl,
        bd_names: &mut HashMap<String, Span>,
        bds: &mut Vec<Bd>,
    ) {
        if let Some(first) = bd_names.get(&decl.name.name) {
            self.error(
                Diagnostic::new(
                    Code::DuplicateName,
                    decl.name.span,
                    format!("BD `{}` is defined twice", decl.name.name),
                )
                .label("second definition")
                .related(*first, "first defined here")
                .help("BD names name output columns and must be unique: rename one"),
            );
            return;
        }
        bd_names.insert(decl.name.name.clone(), decl.name.span);
        let def = self
            .index
            .define(&decl.name.name, DefKind::Bd, Some(decl.name.span), None);
        let before = bds.len();
        self.bd(decl, bds);
        if let Some(first) = bds.get(before) {
            let width = self.b.node(first.value).ty.width();
            let dim = (bds.len() - before) * width;
            self.index
                .bd(def, first.value, dim, first.normalized, first.raw);
        }
    }

    /// `bd::unused` for every `const` and `let` no BD reads, in source order.
    fn report_unused(&mut self) {
        let mut unused: Vec<_> = self
            .scope
            .iter()
            .filter(|(_, e)| !e.used && matches!(e.binding, Binding::Const(_) | Binding::Let(_)))
            .map(|(n, e)| (e.span, n.clone(), matches!(e.binding, Binding::Const(_))))
            .collect();
        unused.sort_by_key(|(s, ..)| s.start);
        for (span, name, is_const) in unused {
            let what = if is_const { "const" } else { "let" };
            self.error(
                Diagnostic::new(Code::Unused, span, format!("`{what} {name}` is never used"))
                    .label("defined here")
                    .help("remove it, or use it in a BD"),
            );
        }
    }
}

/// Where a `streams { }` block declares `name`.
fn declared_stream(spec: &Spec, name: &str) -> Option<Span> {
    spec.items.iter().find_map(|i| match i {
        Item::Streams { decls, .. } => decls
            .iter()
            .find(|d| d.name.name == name)
            .map(|d| d.name.span),
        _ => None,
    })
}

fn spec_end(spec: &Spec) -> usize {
    spec.items
        .iter()
        .map(|i| match i {
            Item::Env(id) => id.span.end,
            Item::Streams { span, .. } => span.end,
            Item::Const { value, .. } | Item::Let { value, .. } => value.span.end,
            Item::Bd(d) => d.span.end,
        })
        .max()
        .unwrap_or(0)
}

impl Checker {
    /// Lowers an expression, noting the name it uses and the facts of the
    /// term for the side table.
    fn expr(&mut self, e: &ast::Expr) -> Option<Id> {
        if let ast::ExprKind::Name(id) = &e.kind {
            if let Some(binding) = self.scope.get(&id.name).map(|e| e.binding) {
                self.note_use(&id.name, id.span, binding);
            }
        }
        let out = self.lower_expr(e);
        if let Some(id) = out {
            self.index.term(e.span, id);
        }
        out
    }

    /// Records a diagnostic once (family instances re-check the same source).
    fn error(&mut self, d: Diagnostic) {
        if self.seen.insert((d.code, d.span, d.message.clone())) {
            self.diags.push(d);
        }
    }

    fn define(&mut self, name: &ast::Ident, binding: Binding) {
        if let Some(prev) = self.scope.get(&name.name) {
            let d = Diagnostic::new(
                Code::DuplicateName,
                name.span,
                format!("`{}` is already defined", name.name),
            )
            .label("defined again here");
            let d = if let Binding::Stream(_) = prev.binding {
                d.help(format!(
                    "`{}` is a stream of the schema; pick another name",
                    name.name
                ))
            } else {
                d.related(prev.span, "first defined here")
                    .help("rename one of them")
            };
            self.error(d);
            return;
        }
        let (kind, value) = match binding {
            Binding::Const(id) => (DefKind::Const, Some(id)),
            Binding::Let(id) => (DefKind::Let, Some(id)),
            _ => (DefKind::FamilyIndex, None),
        };
        self.index.define(&name.name, kind, Some(name.span), value);
        let used = name.name.starts_with('_');
        self.scope.insert(
            name.name.clone(),
            Entry {
                binding,
                span: name.span,
                used,
            },
        );
    }

    /// Counts a new non-constant node of `width` values; false (and one
    /// `bd::limit` error) once the program holds more than `MAX_CELLS`.
    fn count_cells(&mut self, width: usize, span: Span) -> bool {
        self.cells += width;
        if self.cells <= limits::MAX_CELLS {
            return true;
        }
        if self.cells - width <= limits::MAX_CELLS {
            self.error(limits::exceeded(
                span,
                "the number of values per step across the spec's expressions",
                self.cells,
                limits::MAX_CELLS,
                "slice or index wide vectors before computing with them, \
                 or split the spec",
            ));
        }
        false
    }

    /// Whether `n` more BDs fit in `MAX_BDS` after the `have` so far; reports
    /// the limit at `span` when they do not.
    fn bds_fit(&mut self, have: usize, n: usize, span: Span) -> bool {
        if have.saturating_add(n) <= limits::MAX_BDS {
            return true;
        }
        self.error(limits::exceeded(
            span,
            "the number of BDs (index families expanded)",
            have.saturating_add(n),
            limits::MAX_BDS,
            "a diversity measure over this many BDs is dominated by noise: \
             aggregate related entries (e.g. `norm(v[a..b])`)",
        ));
        false
    }

    /// Checks one `bd` item (every instance of a family) and appends its BDs.
    fn bd(&mut self, decl: &ast::BdDecl, out: &mut Vec<Bd>) {
        let n = decl
            .family
            .as_ref()
            .map_or(1, |f| f.hi.saturating_sub(f.lo));
        let span = decl.family.as_ref().map_or(decl.name.span, |f| f.span);
        if !self.bds_fit(out.len(), n, span) {
            return;
        }
        if let Some(f) = decl.family.as_ref().filter(|f| f.hi > limits::MAX_INDEX) {
            let what = "the family's upper bound";
            let help = "family indices are numbers in expressions: keep them exact";
            self.error(limits::exceeded(
                f.span,
                what,
                f.hi,
                limits::MAX_INDEX,
                help,
            ));
            return;
        }
        let Some(family) = &decl.family else {
            if let Some(bd) = self.bd_instance(decl, decl.name.name.clone()) {
                out.push(bd);
            }
            return;
        };
        if family.lo >= family.hi {
            self.error(
                Diagnostic::new(
                    Code::BadFamily,
                    family.span,
                    format!("the family range {}..{} is empty", family.lo, family.hi),
                )
                .label("no index in this range")
                .help("ranges are half-open: `j in 0..3` is j = 0, 1, 2"),
            );
            return;
        }
        if self.scope.contains_key(&family.var.name) {
            self.define(&family.var, Binding::Index(0));
            return;
        }
        self.index.define(
            &family.var.name,
            DefKind::FamilyIndex,
            Some(family.var.span),
            None,
        );
        for j in family.lo..family.hi {
            self.scope.insert(
                family.var.name.clone(),
                Entry {
                    binding: Binding::Index(j as i64),
                    span: family.var.span,
                    used: true,
                },
            );
            let name = format!("{}[{j}]", decl.name.name);
            let bd = self.bd_instance(decl, name);
            match bd {
                Some(bd) if self.b.node(bd.value).ty.vector.is_some() => {
                    self.error(
                        Diagnostic::new(
                            Code::BadFamily,
                            decl.value.span,
                            "each BD of an index family must be a scalar",
                        )
                        .label(format!(
                            "a vector({}) for {} = {j}",
                            self.b.node(bd.value).ty.width(),
                            family.var.name
                        ))
                        .help(format!(
                            "index the vector with `{}`, e.g. `mean(action[{}])`",
                            family.var.name, family.var.name
                        )),
                    );
                    break;
                }
                Some(bd) => out.push(bd),
                None => break,
            }
        }
        self.scope.remove(&family.var.name);
        self.index.forget(&family.var.name);
    }

    fn bd_instance(&mut self, decl: &ast::BdDecl, name: String) -> Option<Bd> {
        let raw = self.expr(&decl.value)?;
        let node = self.b.node(raw);
        if node.level == Level::Step {
            self.error(
                Diagnostic::new(Code::Level, decl.value.span, format!("BD `{}` is a step-level value", decl.name.name))
                    .label("one value per step, not per episode")
                    .help("a BD is one value per trajectory: aggregate the steps, e.g. `mean(...)`, `sum(...)`, `last(...)`"),
            );
            return None;
        }
        if node.ty.elem != Elem::Number {
            let found = self.describe(node.ty);
            self.error(
                Diagnostic::new(Code::TypeMismatch, decl.value.span, format!("BD `{}` must be a number, found {found}", decl.name.name))
                    .label(format!("this is {found}"))
                    .help("count booleans with `count(p)`; a number from a boolean is `if p then 1 else 0`"),
            );
            return None;
        }
        let (value, normalized) = match &decl.normalization {
            None => (raw, false),
            Some(n) => (self.normalize(n, raw, decl.span)?, true),
        };
        let range = &self.b.node(value).range;
        if normalized && !range.iter().all(|r| r.within(Interval::UNIT)) {
            let hull = range.iter().fold(range[0], |a, r| a.hull(*r));
            let span = match &decl.normalization {
                Some(Normalization::Scale(e) | Normalization::Expr(e)) => e.span,
                Some(Normalization::Range(lo, hi)) => lo.span.to(hi.span),
                None => decl.span,
            };
            self.error(
                Diagnostic::new(Code::RangeOutside, span, format!("normalized BD `{name}` may leave [0, 1]: inferred range {hull}"))
                    .label("normalization")
                    .related(decl.value.span, format!("inferred range before normalization: {}", self.hull(raw)))
                    .help("declare tighter stream bounds, adjust the normalization, or `clamp(...)` explicitly"),
            );
        }
        Some(Bd {
            name,
            raw,
            value,
            normalized,
            span: decl.span,
        })
    }

    fn hull(&self, id: Id) -> Interval {
        let r = &self.b.node(id).range;
        r.iter().fold(r[0], |a, x| a.hull(*x))
    }

    fn normalize(&mut self, n: &Normalization, raw: Id, span: Span) -> Option<Id> {
        use crate::ir::Op2;
        let raw_span = self.b.node(raw).span;
        match n {
            Normalization::Scale(k) => {
                let k = self.constant(k, "a `scale` factor")?;
                self.binary(Op2::Mul, k, raw, span)
            }
            Normalization::Range(lo_e, hi_e) => {
                let lo = self.constant(lo_e, "a normalization bound")?;
                let hi = self.constant(hi_e, "a normalization bound")?;
                if self.b.const_value(lo) == self.b.const_value(hi) {
                    self.error(
                        Diagnostic::new(
                            Code::ConstEval,
                            lo_e.span.to(hi_e.span),
                            "the normalization range is empty: lo == hi",
                        )
                        .label("(x - lo) / (hi - lo) divides by zero")
                        .help("give a range with lo < hi"),
                    );
                    return None;
                }
                let shifted = self.binary(Op2::Sub, raw, lo, raw_span)?;
                let width = self.binary(Op2::Sub, hi, lo, hi_e.span)?;
                self.binary(Op2::Div, shifted, width, span)
            }
            Normalization::Expr(e) => {
                let shadowed = self.scope.insert(
                    "x".into(),
                    Entry {
                        binding: Binding::Value(raw),
                        span: e.span,
                        used: true,
                    },
                );
                let out = self.expr(e);
                match shadowed {
                    Some(prev) => {
                        self.scope.insert("x".into(), prev);
                    }
                    None => {
                        self.scope.remove("x");
                    }
                }
                let out = out?;
                if self.b.node(out).level == Level::Step || self.b.node(out).ty.elem != Elem::Number
                {
                    self.error(
                        Diagnostic::new(Code::TypeMismatch, e.span, "`normalize` must give an episode-level number")
                            .label("not a number of the episode")
                            .help("write the normalization over `x`, the BD's value: `normalize (x + 1) / 2`"),
                    );
                    return None;
                }
                Some(out)
            }
        }
    }

    /// Lowers an expression that must fold to a scalar number constant.
    fn constant(&mut self, e: &ast::Expr, what: &str) -> Option<Id> {
        let id = self.expr(e)?;
        let node = self.b.node(id);
        if node.level != Level::Const || node.ty != Ty::NUMBER {
            self.error(
                Diagnostic::new(
                    Code::NotConstant,
                    e.span,
                    format!("{what} must be a constant number"),
                )
                .label("not known at compile time")
                .help("build it from literals and `const` names only"),
            );
            return None;
        }
        Some(id)
    }

    /// Lowers a name that refers to an exact discrete name (`LEFT`) of stream `s`.
    fn discrete_name(&mut self, s: usize, name: &ast::Ident) -> Option<f64> {
        let set = self.discrete_set(s)?;
        if let Some(id) = set.id(&name.name) {
            return Some(id as f64);
        }
        let stream = self.schema.streams[s].name.clone();
        let hint = did_you_mean(&name.name, set.names.iter().map(|n| n.as_str()));
        let mut d = Diagnostic::new(
            Code::UnknownAction,
            name.span,
            format!("`{stream}` has no value named `{}`", name.name),
        )
        .label("not a name of this stream");
        d = match hint {
            Some(h) => d.help(format!("did you mean `{h}`?")),
            None => d.help(format!("the names are: {}", set.names.join(", "))),
        };
        self.error(d);
        None
    }

    fn discrete_set(&self, s: usize) -> Option<&crate::schema::DiscreteSet> {
        match &self.schema.streams[s].ty {
            crate::schema::StreamType::Discrete(d) => Some(d),
            _ => None,
        }
    }

    /// How a type reads in messages: "a number", "a vector(3)", "a bool", "a discrete `action`".
    fn describe(&self, ty: Ty) -> String {
        let elem = match ty.elem {
            Elem::Number => "number".to_string(),
            Elem::Bool => "bool".to_string(),
            Elem::Discrete(s) => format!("discrete `{}` value", self.schema.streams[s].name),
        };
        match ty.vector {
            None => format!("a {elem}"),
            Some(n) if ty.elem == Elem::Number => format!("a vector({n})"),
            Some(n) => format!("a vector({n}) of {elem}s"),
        }
    }

    /// A folded constant node of the given type.
    fn constant_node(&mut self, values: Vec<f64>, ty: Ty, span: Span) -> Id {
        let range = values.iter().map(|&v| Interval::point(v)).collect();
        let term = Term::Const(values.into_iter().map(F64).collect());
        self.b.intern(term, ty, Level::Const, span, range).0
    }
}
