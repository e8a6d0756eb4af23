//! `changes(e)`: the number of selected steps t ≥ 1 whose value differs
//! from the previous step's (selected or not), per entry.

use super::{fold_each, Accumulator, ArgRule, Rows, Selection, ValueElem};
use crate::ir::Interval;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Changes;

impl Changes {
    /// State: `w` counts, then `w` previous values.
    #[inline(always)]
    pub const fn count(k: usize) -> usize {
        k
    }
    #[inline(always)]
    pub const fn prev(w: usize, k: usize) -> usize {
        w + k
    }
    /// The encoder's unfiltered scalar `changes`, at state offset `at` of
    /// `acc`: the same arithmetic as [`Accumulator::fold`] for one entry.
    #[inline(always)]
    pub fn fold_scalar_at(acc: &mut [f64], at: usize, x: f64, t: usize) {
        // `&`, not `&&`: on changing ids a branch would mispredict half the time.
        acc[at + Self::count(0)] += f64::from((t > 0) & (x != acc[at + Self::prev(1, 0)]));
        acc[at + Self::prev(1, 0)] = x;
    }
}

impl Accumulator for Changes {
    const NAME: &'static str = "changes";
    const SIGNATURE: &'static str =
        "changes(e [where p]): aggregate, steps where e differs from the step before";
    const ARG: ArgRule = ArgRule::Any;
    const VALUE: ValueElem = ValueElem::Number;
    const NEEDS_A_STEP: bool = false;

    fn new(_: &[f64]) -> Self {
        Changes
    }
    fn range(&self, _: Interval, _: bool) -> Interval {
        Interval::NON_NEG
    }
    /// At most one per step: `changes(e) / len` is in [0, 1].
    fn rate_range(&self, _: Interval, _: bool) -> Option<Interval> {
        Some(Interval::UNIT)
    }
    fn words(w: usize) -> usize {
        2 * w
    }
    #[inline(always)]
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, t: usize, x: impl Fn(usize) -> f64) {
        // The previous value moves on every step; only selected steps count.
        let counted = t > 0 && selected;
        for k in 0..w {
            let v = x(k);
            st[Self::count(k)] += f64::from(counted && v != st[Self::prev(w, k)]);
            st[Self::prev(w, k)] = v;
        }
    }
    #[inline(always)]
    fn fold_rows(&self, st: &mut [f64], w: usize, sel: Selection, t0: usize, x: Rows) {
        if let (Some(xs), Selection::All) = (x.column(w), sel) {
            // An unfiltered scalar column: compare neighbours in the chunk,
            // and its first step with the carried previous value.
            let first = u64::from(t0 > 0 && xs[0] != st[Self::prev(1, 0)]);
            let rest = xs.windows(2).filter(|p| p[0] != p[1]).count() as u64;
            st[Self::count(0)] += (first + rest) as f64;
            st[Self::prev(1, 0)] = xs[xs.len() - 1];
            return;
        }
        fold_each(self, st, w, sel, t0, x);
    }
    fn value(&self, st: &[f64], _: usize, k: usize) -> f64 {
        st[Self::count(k)]
    }
    /// A rate in [0, 1].
    fn feature(&self, st: &[f64], _: usize, k: usize, t: f64) -> f64 {
        st[Self::count(k)] / t.max(1.0)
    }
}
