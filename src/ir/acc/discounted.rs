//! `discounted(e, γ)`: Σ γ^t e_t over the selected steps, t the step's
//! index in the episode (a filter skips terms, not powers of γ).

use super::sum::sum_range;
use super::{slog, Accumulator, ArgRule, ValueElem};
use crate::ir::{Interval, F64};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Discounted {
    pub gamma: F64,
}

impl Discounted {
    /// State: `w` totals, then γ^t for the next step.
    #[inline(always)]
    pub const fn total(k: usize) -> usize {
        k
    }
    #[inline(always)]
    pub const fn weight(w: usize) -> usize {
        w
    }
}

impl Accumulator for Discounted {
    const NAME: &'static str = "discounted";
    const SIGNATURE: &'static str = "discounted(e, gamma): aggregate, sum of gamma^t e_t";
    const ARG: ArgRule = ArgRule::Number;
    const VALUE: ValueElem = ValueElem::Number;
    const PARAMS: &'static [&'static str] = &["the discount `gamma`"];
    const NEEDS_A_STEP: bool = false;

    fn new(params: &[f64]) -> Self {
        Discounted {
            gamma: F64(params[0]),
        }
    }
    fn params(&self) -> Vec<f64> {
        vec![self.gamma.0]
    }
    /// For |γ| < 1 the geometric series bounds it; otherwise a sum's range.
    fn range(&self, r: Interval, filtered: bool) -> Interval {
        let g = self.gamma.0;
        if g.abs() < 1.0 {
            let m = r.lo.abs().max(r.hi.abs()) / (1.0 - g.abs());
            if g >= 0.0 {
                let lo = if r.lo >= 0.0 { 0.0 } else { r.lo / (1.0 - g) };
                let hi = if r.hi <= 0.0 { 0.0 } else { r.hi / (1.0 - g) };
                return Interval::new(lo, hi);
            }
            return Interval::new(-m, m);
        }
        sum_range(r, filtered)
    }
    fn words(w: usize) -> usize {
        w + 1
    }
    fn init(&self, st: &mut [f64], w: usize) {
        st[Self::weight(w)] = 1.0;
    }
    #[inline(always)]
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, _: usize, x: impl Fn(usize) -> f64) {
        if selected {
            for k in 0..w {
                st[Self::total(k)] += st[Self::weight(w)] * x(k);
            }
        }
        st[Self::weight(w)] *= self.gamma.0;
    }
    fn value(&self, st: &[f64], _: usize, k: usize) -> f64 {
        st[Self::total(k)]
    }
    /// The total squashed (already bounded by the discount).
    fn feature(&self, st: &[f64], _: usize, k: usize, _: f64) -> f64 {
        slog(st[Self::total(k)])
    }
}
