//! One-argument `min(e)` and `max(e)`: the smallest / largest value over
//! the selected steps, per entry. (Two-argument `min`/`max` are pointwise
//! operators, `ir::Op2`.)

use super::{slog, Accumulator, ArgRule, ValueElem};
use crate::ir::Interval;

/// `min` (`MAX` false) or `max`: one type, the comparison picked at compile time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Extreme<const MAX: bool>;

pub type Min = Extreme<false>;
pub type Max = Extreme<true>;

impl<const MAX: bool> Extreme<MAX> {
    /// State: `w` values, then the number of selected steps.
    #[inline(always)]
    pub const fn kept(k: usize) -> usize {
        k
    }
    #[inline(always)]
    pub const fn steps(w: usize) -> usize {
        w
    }
}

impl<const MAX: bool> Accumulator for Extreme<MAX> {
    const NAME: &'static str = if MAX { "max" } else { "min" };
    const SIGNATURE: &'static str = if MAX {
        "max(e [where p]): aggregate; max(a, b): pointwise"
    } else {
        "min(e [where p]): aggregate; min(a, b): pointwise"
    };
    const ARG: ArgRule = ArgRule::Number;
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
        let start = if MAX {
            f64::NEG_INFINITY
        } else {
            f64::INFINITY
        };
        st[Self::kept(0)..Self::kept(w)].fill(start);
    }
    #[inline(always)]
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, _: usize, x: impl Fn(usize) -> f64) {
        if selected {
            for k in 0..w {
                let s = &mut st[Self::kept(k)];
                *s = if MAX { s.max(x(k)) } else { s.min(x(k)) };
            }
            st[Self::steps(w)] += 1.0;
        }
    }
    fn selected_none(st: &[f64], w: usize) -> bool {
        st[Self::steps(w)] == 0.0
    }
    fn value(&self, st: &[f64], _: usize, k: usize) -> f64 {
        st[Self::kept(k)]
    }
    /// The value squashed, 0 before the first selected step.
    fn feature(&self, st: &[f64], w: usize, k: usize, _: f64) -> f64 {
        if st[Self::steps(w)] > 0.0 {
            slog(st[Self::kept(k)])
        } else {
            0.0
        }
    }
}
