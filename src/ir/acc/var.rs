//! `var(e)`: the population variance over the selected steps (divides by
//! the count), by Welford's running moments. `std` is derived from it
//! (`sqrt(var(e))`, in the checker).

use super::{slog, Accumulator, ArgRule, ValueElem};
use crate::ir::Interval;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Var;

impl Var {
    /// State: the selected-step count, `w` means, `w` sums of squared
    /// deviations (M2).
    pub const COUNT: usize = 0;
    #[inline(always)]
    pub const fn mean(k: usize) -> usize {
        1 + k
    }
    #[inline(always)]
    pub const fn m2(w: usize, k: usize) -> usize {
        1 + w + k
    }
}

impl Accumulator for Var {
    const NAME: &'static str = "var";
    const SIGNATURE: &'static str = "var(e [where p]): aggregate, population variance";
    const ARG: ArgRule = ArgRule::Number;
    const VALUE: ValueElem = ValueElem::Number;
    const NEEDS_A_STEP: bool = true;

    fn new(_: &[f64]) -> Self {
        Var
    }
    /// At most the square of half the argument's range (Popoviciu).
    fn range(&self, r: Interval, _: bool) -> Interval {
        let r = Interval::new(0.0, ((r.hi - r.lo) / 2.0).powi(2));
        if r.hi.is_nan() {
            Interval::NON_NEG
        } else {
            r
        }
    }
    fn words(w: usize) -> usize {
        1 + 2 * w
    }
    #[inline(always)]
    fn fold(&self, st: &mut [f64], w: usize, selected: bool, _: usize, x: impl Fn(usize) -> f64) {
        if selected {
            st[Self::COUNT] += 1.0;
            let count = st[Self::COUNT];
            for k in 0..w {
                let v = x(k);
                let delta = v - st[Self::mean(k)];
                st[Self::mean(k)] += delta / count;
                st[Self::m2(w, k)] += delta * (v - st[Self::mean(k)]);
            }
        }
    }
    fn selected_none(st: &[f64], _: usize) -> bool {
        st[Self::COUNT] == 0.0
    }
    fn value(&self, st: &[f64], w: usize, k: usize) -> f64 {
        st[Self::m2(w, k)] / st[Self::COUNT]
    }
    /// The variance squashed, 0 before the first selected step.
    fn feature(&self, st: &[f64], w: usize, k: usize, _: f64) -> f64 {
        if st[Self::COUNT] > 0.0 {
            slog(self.value(st, w, k))
        } else {
            0.0
        }
    }
}
