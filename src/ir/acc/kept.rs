//! `min(e)`, `max(e)`, `first(e)` and `last(e)`: one value kept per entry
//! over the selected steps — the smallest, the largest, the first or the
//! last. (Two-argument `min`/`max` are pointwise operators, `ir::Op2`.)
//!
//! One type for the four, the rule a constant parameter: they share their
//! state layout, value and feature, and differ only in how a step's value
//! replaces the kept one.

use super::{slog, Accumulator, ArgRule, ValueElem};
use crate::ir::Interval;

/// Which value is kept, as `Kept`'s parameter.
pub mod rule {
    pub const MIN: u8 = 0;
    pub const MAX: u8 = 1;
    pub const FIRST: u8 = 2;
    pub const LAST: u8 = 3;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Kept<const RULE: u8>;

pub type Min = Kept<{ rule::MIN }>;
pub type Max = Kept<{ rule::MAX }>;
pub type First = Kept<{ rule::FIRST }>;
pub type Last = Kept<{ rule::LAST }>;

impl<const RULE: u8> Kept<RULE> {
    /// State: `w` kept values, then the number of selected steps.
    #[inline(always)]
    pub const fn kept(k: usize) -> usize {
        k
    }
    #[inline(always)]
    pub const fn steps(w: usize) -> usize {
        w
    }
}

impl<const RULE: u8> Accumulator for Kept<RULE> {
    const NAME: &'static str = ["min", "max", "first", "last"][RULE as usize];
    const SIGNATURE: &'static str = [
        "min(e [where p]): aggregate; min(a, b): pointwise",
        "max(e [where p]): aggregate; max(a, b): pointwise",
        "first(e [where p]): aggregate",
        "last(e [where p]): aggregate",
    ][RULE as usize];
    /// `min`/`max` compare numbers; `first`/`last` keep any value.
    const ARG: ArgRule = if RULE <= rule::MAX {
        ArgRule::Number
    } else {
        ArgRule::Any
    };
    const VALUE: ValueElem = ValueElem::OfArg;
    const NEEDS_A_STEP: bool = true;

    fn new(_: &[f64]) -> Self {
        Self
    }
    fn range(&self, arg: Interval, _: bool) -> Interval {
        arg
    }
    fn words(w: usize) -> usize {
        w + 1
    }
    fn init(&self, st: &mut [f64], w: usize) {
        let start = match RULE {
            rule::MIN => f64::INFINITY,
            rule::MAX => f64::NEG_INFINITY,
            _ => 0.0,
        };
        st[Self::kept(0)..Self::kept(w)].fill(start);
    }
    #[inline(always)]
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, _: usize, x: impl Fn(usize) -> f64) {
        if !selected {
            return;
        }
        // `first` keeps the value of its first selected step.
        let first_step = Self::selected_none(st, w);
        for k in 0..w {
            let s = &mut st[Self::kept(k)];
            *s = match RULE {
                rule::MIN => s.min(x(k)),
                rule::MAX => s.max(x(k)),
                rule::FIRST if !first_step => *s,
                _ => x(k),
            };
        }
        st[Self::steps(w)] += 1.0;
    }
    fn selected_none(st: &[f64], w: usize) -> bool {
        st[Self::steps(w)] == 0.0
    }
    fn value(&self, st: &[f64], _: usize, k: usize) -> f64 {
        st[Self::kept(k)]
    }
    /// The value squashed, 0 before the first selected step.
    fn feature(&self, st: &[f64], w: usize, k: usize, _: f64) -> f64 {
        if Self::selected_none(st, w) {
            0.0
        } else {
            slog(st[Self::kept(k)])
        }
    }
}
