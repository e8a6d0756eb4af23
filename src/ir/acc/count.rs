//! `count(p)`: the number of selected steps where `p` holds, per entry.
//! `len` is `count(true)`; a `count` of a discrete membership test is fused
//! by the plan (it reads the id column through a table, `compile::plan`).

use super::{fold_each, Accumulator, ArgRule, Rows, Selection, ValueElem};
use crate::ir::Interval;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Count;

impl Count {
    /// State: `w` totals.
    #[inline(always)]
    pub const fn total(k: usize) -> usize {
        k
    }
}

impl Accumulator for Count {
    const NAME: &'static str = "count";
    const SIGNATURE: &'static str = "count(p [where q]): aggregate, steps where p holds";
    const ARG: ArgRule = ArgRule::Bool;
    const VALUE: ValueElem = ValueElem::Number;
    const NEEDS_A_STEP: bool = false;

    fn new(_: &[f64]) -> Self {
        Count
    }
    fn range(&self, _: Interval, _: bool) -> Interval {
        Interval::NON_NEG
    }
    /// At most one per step: `count(p) / len` is in [0, 1].
    fn rate_range(&self, _: Interval, _: bool) -> Option<Interval> {
        Some(Interval::UNIT)
    }
    fn words(w: usize) -> usize {
        w
    }
    #[inline(always)]
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, _: usize, x: impl Fn(usize) -> f64) {
        if selected {
            for k in 0..w {
                st[Self::total(k)] += f64::from(x(k) != 0.0);
            }
        }
    }
    #[inline(always)]
    fn fold_rows(&self, st: &mut [f64], w: usize, sel: Selection, t0: usize, x: Rows) {
        if x.step == 0 && matches!(sel, Selection::All) {
            // `len` and other counts of a constant: every step counts the same.
            for k in 0..w {
                st[Self::total(k)] += f64::from(x.at(0, k) != 0.0) * x.n as f64;
            }
            return;
        }
        fold_each(self, st, w, sel, t0, x);
    }
    fn value(&self, st: &[f64], _: usize, k: usize) -> f64 {
        st[Self::total(k)]
    }
    /// A rate in [0, 1].
    fn feature(&self, st: &[f64], _: usize, k: usize, t: f64) -> f64 {
        st[Self::total(k)] / t.max(1.0)
    }
}
