//! The aggregates, one file per accumulator kind (`min`, `max`, `first`
//! and `last` share theirs, `kept.rs`: one layout, one type).
//!
//! Each kind is a type implementing [`Accumulator`]: what its argument must
//! be, the type and range of its value (the checker's part), the layout of
//! its state words as named offsets, and its init, fold, value and encoder
//! feature (the backends' part). [`AccKind`] is the closed set of kinds,
//! made by `kinds!` from the one list at the bottom of this file; its
//! methods match on the kind and call the kind's `#[inline]` functions, so
//! the evaluator's hot loops are monomorphized per kind, with no dynamic
//! call per step. The language's table of functions (`lang::functions`)
//! lists every kind from here, so a new aggregate is its file plus its line
//! in that list.
//!
//! The kinds live in the IR, beside the operators' arithmetic
//! ([`super::ops`]), because the checker and both backends read them and
//! both stages already depend on the IR.

mod changes;
mod count;
mod discounted;
mod kept;
mod sum;
mod var;

pub use changes::Changes;
pub use count::Count;
pub use discounted::Discounted;
pub use kept::{First, Kept, Last, Max, Min};
pub use sum::Sum;
pub use var::Var;

use super::Interval;

/// What an aggregate's argument must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArgRule {
    Number,
    Bool,
    /// Numbers, bools, discrete values, vectors of them.
    Any,
}

/// The element type of an aggregate's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueElem {
    Number,
    /// The argument's (`first(action)` is an action).
    OfArg,
}

/// Which steps of a chunk an accumulator folds.
#[derive(Debug, Clone, Copy)]
pub enum Selection<'a> {
    All,
    Nothing,
    /// The `where` filter's value per step, 0 or 1.
    Column(&'a [f64]),
}

impl Selection<'_> {
    #[inline(always)]
    pub fn at(&self, i: usize) -> bool {
        match self {
            Selection::All => true,
            Selection::Nothing => false,
            Selection::Column(c) => c[i] != 0.0,
        }
    }
}

/// `n` steps of an accumulator's argument: entry `k` of step `i` is
/// `data[i * step + k * entry]` (`step` 0 for a value the same at every
/// step, `entry` 0 for a scalar).
#[derive(Debug, Clone, Copy)]
pub struct Rows<'a> {
    pub data: &'a [f64],
    pub step: usize,
    pub entry: usize,
    pub n: usize,
}

impl<'a> Rows<'a> {
    #[inline(always)]
    pub fn at(&self, i: usize, k: usize) -> f64 {
        self.data[i * self.step + k * self.entry]
    }
    /// The steps as one slice, when the argument is a scalar column.
    #[inline(always)]
    pub fn column(&self, w: usize) -> Option<&'a [f64]> {
        (w == 1 && self.step == 1).then(|| &self.data[..self.n])
    }
}

/// One aggregate kind. `w` is the width of the argument (1 for a scalar);
/// `st` is the kind's state words, `words(w)` of them, at the offsets its
/// file names.
pub trait Accumulator: Copy {
    /// The name it is written with.
    const NAME: &'static str;
    /// Its completion and hover text, starting `NAME(`.
    const SIGNATURE: &'static str;
    const ARG: ArgRule;
    const VALUE: ValueElem;
    /// The compile-time constants written after the argument, described
    /// for errors (`discounted(e, gamma)`: "the discount `gamma`").
    const PARAMS: &'static [&'static str] = &[];
    /// `true` when it has no value until a step is selected (its value over
    /// zero steps is `bd::no-steps`).
    const NEEDS_A_STEP: bool;

    /// The kind with its constant parameters (`PARAMS.len()` values, finite).
    fn new(params: &[f64]) -> Self;
    /// Its constant parameters, for printing.
    fn params(&self) -> Vec<f64> {
        Vec::new()
    }
    /// The range of one entry of the value, from the argument entry's
    /// range; `filtered` when a `where` may select fewer than all steps.
    fn range(&self, arg: Interval, filtered: bool) -> Interval;
    /// The range of `value / len`, where the relational rule knows better
    /// than interval division (an aggregate growing at most a bounded
    /// amount per step); `None` where it does not.
    fn rate_range(&self, _arg: Interval, _filtered: bool) -> Option<Interval> {
        None
    }

    /// State words for a width-`w` argument.
    fn words(w: usize) -> usize;
    /// The state at episode start; `st` comes zeroed.
    #[inline(always)]
    fn init(&self, _st: &mut [f64], _w: usize) {}
    /// Folds step `t`: `x(k)` is entry `k` of the argument there, and
    /// `selected` the filter's value. The one arithmetic both backends run.
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, t: usize, x: impl Fn(usize) -> f64);
    /// Folds `x.n` steps from step `t0` on, in order. A kind may override it
    /// with a loop the compiler vectorizes, doing the same arithmetic.
    #[inline(always)]
    fn fold_rows(&self, st: &mut [f64], w: usize, sel: Selection, t0: usize, x: Rows) {
        fold_each(self, st, w, sel, t0, x);
    }
    /// `true` when `NEEDS_A_STEP` and no step was selected yet.
    fn selected_none(_st: &[f64], _w: usize) -> bool {
        false
    }
    /// Entry `k` of the value (when not [`Accumulator::selected_none`]).
    fn value(&self, st: &[f64], w: usize, k: usize) -> f64;
    /// Entry `k` of the encoder feature after `t` steps: a value whose scale
    /// does not grow with the episode (docs/compiler.md, "Encoder features").
    fn feature(&self, st: &[f64], w: usize, k: usize, t: f64) -> f64;
}

/// Folds `x.n` steps one by one: [`Accumulator::fold_rows`]'s default, and
/// the fallback of the kinds that override it for some argument shapes.
#[inline(always)]
pub fn fold_each<A: Accumulator>(
    a: &A,
    st: &mut [f64],
    w: usize,
    sel: Selection,
    t0: usize,
    x: Rows,
) {
    for i in 0..x.n {
        a.fold(st, w, sel.at(i), t0 + i, |k| x.at(i, k));
    }
}

/// `sign(x) · ln(1 + |x|)`: the encoder features' squashing.
#[inline]
pub fn slog(x: f64) -> f64 {
    x.signum() * x.abs().ln_1p()
}

/// Makes [`AccKind`] from the list of kinds: one variant per kind, holding
/// the kind's value (its constant parameters), and one method per trait
/// function that matches on the variant and calls the kind's own.
macro_rules! kinds {
    ($($(#[$doc:meta])* $variant:ident,)*) => {
        /// What an accumulator folds: one variant per kind (see the module docs).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum AccKind {
            $($(#[$doc])* $variant($variant),)*
        }

        impl AccKind {
            /// The names of every kind, in list order.
            pub const NAMES: &'static [&'static str] = &[$($variant::NAME,)*];

            /// The kind written `name`: what the checker needs before it has
            /// the kind's parameters.
            pub fn lookup(name: &str) -> Option<AccSyntax> {
                $(if name == $variant::NAME {
                    return Some(AccSyntax {
                        name: $variant::NAME,
                        signature: $variant::SIGNATURE,
                        arg: $variant::ARG,
                        value: $variant::VALUE,
                        params: $variant::PARAMS,
                        make: |p| AccKind::$variant($variant::new(p)),
                    });
                })*
                None
            }
            pub fn name(&self) -> &'static str {
                match self { $(AccKind::$variant(_) => $variant::NAME,)* }
            }
            pub fn needs_a_step(&self) -> bool {
                match self { $(AccKind::$variant(_) => $variant::NEEDS_A_STEP,)* }
            }
            pub fn params(&self) -> Vec<f64> {
                match self { $(AccKind::$variant(k) => k.params(),)* }
            }
            pub fn range(&self, arg: Interval, filtered: bool) -> Interval {
                match self { $(AccKind::$variant(k) => k.range(arg, filtered),)* }
            }
            pub fn rate_range(&self, arg: Interval, filtered: bool) -> Option<Interval> {
                match self { $(AccKind::$variant(k) => k.rate_range(arg, filtered),)* }
            }
            pub fn words(&self, w: usize) -> usize {
                match self { $(AccKind::$variant(_) => $variant::words(w),)* }
            }
            /// Resets `st` (`words(w)` words) to the state at episode start.
            pub fn init(&self, st: &mut [f64], w: usize) {
                st.fill(0.0);
                match self { $(AccKind::$variant(k) => k.init(st, w),)* }
            }
            #[inline(always)]
            pub fn fold(&self, st: &mut [f64], w: usize, selected: bool, t: usize, x: impl Fn(usize) -> f64) {
                match self { $(AccKind::$variant(k) => k.fold(st, w, selected, t, x),)* }
            }
            /// One match per chunk, then the kind's own loop.
            #[inline]
            pub fn fold_rows(&self, st: &mut [f64], w: usize, sel: Selection, t0: usize, x: Rows) {
                match self { $(AccKind::$variant(k) => k.fold_rows(st, w, sel, t0, x),)* }
            }
            pub fn selected_none(&self, st: &[f64], w: usize) -> bool {
                match self { $(AccKind::$variant(_) => $variant::selected_none(st, w),)* }
            }
            pub fn value(&self, st: &[f64], w: usize, k: usize) -> f64 {
                match self { $(AccKind::$variant(a) => a.value(st, w, k),)* }
            }
            pub fn feature(&self, st: &[f64], w: usize, k: usize, t: f64) -> f64 {
                match self { $(AccKind::$variant(a) => a.feature(st, w, k, t),)* }
            }
        }
    };
}

/// What the checker needs to know of a kind before it has its parameters.
#[derive(Debug, Clone, Copy)]
pub struct AccSyntax {
    pub name: &'static str,
    pub signature: &'static str,
    pub arg: ArgRule,
    pub value: ValueElem,
    pub params: &'static [&'static str],
    /// The kind, from its constant parameters' values.
    pub make: fn(&[f64]) -> AccKind,
}

// The list of kinds. A new aggregate is a file beside these and its line here.
kinds! {
    /// `count(p)`: Σ [selected ∧ p]; `len` is `count(true)`.
    Count,
    /// `sum(e)`
    Sum,
    /// one-argument `min(e)`
    Min,
    /// one-argument `max(e)`
    Max,
    /// `first(e)`
    First,
    /// `last(e)`
    Last,
    /// `changes(e)`: selected steps t ≥ 1 with e_t ≠ e_{t-1}.
    Changes,
    /// `discounted(e, γ)`: Σ γ^t e_t over selected steps, t the episode index.
    Discounted,
    /// `var(e)` (and `std` = its square root): the population variance.
    Var,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every kind's state fits the words it claims, and a fresh state of a
    /// kind that needs a step says so.
    #[test]
    fn every_kind_folds_within_its_words() {
        for name in AccKind::NAMES {
            let syntax = AccKind::lookup(name).expect("listed");
            assert!(syntax.signature.starts_with(&format!("{name}(")), "{name}");
            let kind = (syntax.make)(&[0.5; 4][..syntax.params.len()]);
            for w in [1, 3] {
                let mut st = vec![f64::NAN; kind.words(w)];
                kind.init(&mut st, w);
                assert_eq!(kind.selected_none(&st, w), kind.needs_a_step(), "{name}");
                for t in 0..4 {
                    kind.fold(&mut st, w, t != 2, t, |k| (t * 3 + k) as f64 - 2.0);
                }
                assert!(!kind.selected_none(&st, w), "{name}");
                for k in 0..w {
                    assert!(kind.value(&st, w, k).is_finite(), "{name}");
                    assert!(kind.feature(&st, w, k, 4.0).is_finite(), "{name}");
                }
            }
        }
    }
}
