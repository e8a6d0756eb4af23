//! `sum(e)`: the total over the selected steps. `mean` is derived from it
//! (`sum(e where p) / count(p)`, in the checker).

use super::{fold_each, slog, Accumulator, ArgRule, Rows, Selection, ValueElem};
use crate::ir::Interval;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Sum;

impl Sum {
    /// State: `w` totals.
    #[inline(always)]
    pub const fn total(k: usize) -> usize {
        k
    }
    /// The encoder's unfiltered scalar sum, at state offset `at` of `acc`.
    #[inline(always)]
    pub fn fold_scalar_at(acc: &mut [f64], at: usize, x: f64) {
        acc[at + Self::total(0)] += x;
    }
}

/// The range of a sum of entries in `r`. With no filter at least one step
/// is folded (len ≥ 1), so a sign carries over; with one, possibly none
/// (sum 0).
pub(super) fn sum_range(r: Interval, filtered: bool) -> Interval {
    let lo = if r.lo >= 0.0 {
        if filtered {
            0.0
        } else {
            r.lo
        }
    } else {
        f64::NEG_INFINITY
    };
    let hi = if r.hi <= 0.0 {
        if filtered {
            0.0
        } else {
            r.hi
        }
    } else {
        f64::INFINITY
    };
    Interval::new(lo, hi)
}

impl Accumulator for Sum {
    const NAME: &'static str = "sum";
    const SIGNATURE: &'static str = "sum(e [where p]): aggregate";
    const ARG: ArgRule = ArgRule::Number;
    const VALUE: ValueElem = ValueElem::Number;
    const NEEDS_A_STEP: bool = false;

    fn new(_: &[f64]) -> Self {
        Sum
    }
    fn range(&self, arg: Interval, filtered: bool) -> Interval {
        sum_range(arg, filtered)
    }
    /// `sum(e) / len` is in e's range (joined with 0 when filtered).
    fn rate_range(&self, arg: Interval, filtered: bool) -> Option<Interval> {
        Some(if filtered {
            arg.hull(Interval::point(0.0))
        } else {
            arg
        })
    }
    fn words(w: usize) -> usize {
        w
    }
    #[inline(always)]
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, _: usize, x: impl Fn(usize) -> f64) {
        if selected {
            for k in 0..w {
                st[Self::total(k)] += x(k);
            }
        }
    }
    #[inline(always)]
    fn fold_rows(&self, st: &mut [f64], w: usize, sel: Selection, t0: usize, x: Rows) {
        // A scalar column: slice loops, in step order as the general path.
        if let Some(xs) = x.column(w) {
            let s = &mut st[Self::total(0)];
            match sel {
                Selection::All => xs.iter().for_each(|x| *s += x),
                Selection::Nothing => {}
                Selection::Column(f) => xs
                    .iter()
                    .zip(f)
                    .filter(|(_, &p)| p != 0.0)
                    .for_each(|(x, _)| *s += x),
            }
            return;
        }
        fold_each(self, st, w, sel, t0, x);
    }
    fn value(&self, st: &[f64], _: usize, k: usize) -> f64 {
        st[Self::total(k)]
    }
    /// The running mean, squashed.
    fn feature(&self, st: &[f64], _: usize, k: usize, t: f64) -> f64 {
        slog(st[Self::total(k)] / t.max(1.0))
    }
}
