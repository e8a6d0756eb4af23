//! `first(e)` and `last(e)`: the value at the first / last selected step,
//! of any type.

use super::{slog, Accumulator, ArgRule, ValueElem};
use crate::ir::Interval;

/// `first` (`LAST` false) or `last`: one type, which step wins picked at
/// compile time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Pick<const LAST: bool>;

pub type First = Pick<false>;
pub type Last = Pick<true>;

impl<const LAST: bool> Pick<LAST> {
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

impl<const LAST: bool> Accumulator for Pick<LAST> {
    const NAME: &'static str = if LAST { "last" } else { "first" };
    const SIGNATURE: &'static str = if LAST {
        "last(e [where p]): aggregate"
    } else {
        "first(e [where p]): aggregate"
    };
    const ARG: ArgRule = ArgRule::Any;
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
    #[inline(always)]
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, _: usize, x: impl Fn(usize) -> f64) {
        if selected {
            // `first` keeps the value from its first selected step on.
            if LAST || st[Self::steps(w)] == 0.0 {
                for k in 0..w {
                    st[Self::kept(k)] = x(k);
                }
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
