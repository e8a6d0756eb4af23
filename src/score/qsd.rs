//! The QSD score (paper eq. 1 and appendix C.3); docs/diversity.md has the
//! exact rules.

use super::archive::Record;
use crate::diversity::{Matrix, Measure};
use rand::rngs::ChaCha8Rng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use std::collections::BTreeMap;

/// How the per-sample Div values of an interval are reduced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Reduce {
    /// The sample mean (the paper, C.3).
    Mean,
    /// The maximum (the paper's public code).
    Max,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ScoreParams {
    /// M, the number of intervals (≥ 1).
    pub intervals: usize,
    pub rmin: f64,
    pub rmax: f64,
    /// N, the population size of each sample (≥ 1).
    pub population: usize,
    /// How many populations are sampled per interval (≥ 1).
    pub samples: usize,
    pub reduce: Reduce,
    pub seed: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IntervalScore {
    pub lo: f64,
    pub hi: f64,
    /// Candidates in the interval.
    pub n: usize,
    /// Distinct agents among them.
    pub agents: usize,
    pub div: f64,
    /// The most diverse population the score drew here: record indices (in
    /// archive order) of the sample with the highest Div (the whole
    /// interval when it holds at most N; the one candidate when it holds
    /// one). What `qsd score --map` marks and `qsd report` plays. Not in
    /// the JSON output.
    #[serde(skip)]
    pub picked: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QsdScore {
    pub intervals: Vec<IntervalScore>,
    /// Σ_m Div(Π_m), eq. 1.
    pub qsd_score: f64,
    /// The same sum over the intervals whose lower bound is ≥ 0.6 · rmax.
    pub qsd_score_above_60: f64,
}

/// Invalid parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("--intervals, --population and --samples must be at least 1")]
    Zero,
    #[error("record {index} has {got} BD entries, the measure expects {expected}")]
    Dim {
        index: usize,
        got: usize,
        expected: usize,
    },
    #[error("rmin and rmax must be finite with rmin < rmax, got [{rmin}, {rmax}]")]
    Range { rmin: f64, rmax: f64 },
}

/// The quality `frac` of the way up the range: the paper's "60 % of R_max"
/// (and "#step"'s 0.9 R_max), `frac · rmax`, when `rmax > 0`; when every
/// quality is ≤ 0 (Pendulum's returns) that would lie above `rmax`, so the
/// fraction is measured from `rmin` instead: `rmin + frac · (rmax − rmin)`.
pub fn up_the_range(rmin: f64, rmax: f64, frac: f64) -> f64 {
    match rmax > 0.0 {
        true => frac * rmax,
        false => rmin + frac * (rmax - rmin),
    }
}

/// The M + 1 interval boundaries; the last is exactly `rmax`.
pub fn boundaries(rmin: f64, rmax: f64, m: usize) -> Vec<f64> {
    let w = (rmax - rmin) / m as f64;
    (0..=m)
        .map(|i| if i == m { rmax } else { rmin + i as f64 * w })
        .collect()
}

/// The interval of quality `q`: `lo ≤ q < hi`, the top one closed; `None`
/// outside `[rmin, rmax]`.
pub fn interval_of(bounds: &[f64], q: f64) -> Option<usize> {
    let m = bounds.len() - 1;
    if q < bounds[0] || q > bounds[m] {
        return None;
    }
    // Number of inner boundaries ≤ q, so q on a boundary goes up.
    Some(bounds[1..m].partition_point(|&b| b <= q))
}

/// Scores `records` (already checked to have `measure.dim()` BD entries).
pub fn score(
    records: &[Record],
    measure: &Measure,
    p: &ScoreParams,
) -> Result<QsdScore, ParamError> {
    if p.intervals == 0 || p.population == 0 || p.samples == 0 {
        return Err(ParamError::Zero);
    }
    if !(p.rmin.is_finite() && p.rmax.is_finite() && p.rmin < p.rmax) {
        return Err(ParamError::Range {
            rmin: p.rmin,
            rmax: p.rmax,
        });
    }
    if let Some((index, r)) = records
        .iter()
        .enumerate()
        .find(|(_, r)| r.bd.len() != measure.dim())
    {
        return Err(ParamError::Dim {
            index,
            got: r.bd.len(),
            expected: measure.dim(),
        });
    }
    let bounds = boundaries(p.rmin, p.rmax, p.intervals);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); p.intervals];
    for (i, r) in records.iter().enumerate() {
        if let Some(m) = interval_of(&bounds, r.quality) {
            members[m].push(i);
        }
    }
    // One stream per interval, so an interval's result does not depend on
    // what the other intervals hold.
    let mut intervals = Vec::with_capacity(p.intervals);
    for (m, idx) in members.iter().enumerate() {
        let mut by_agent: BTreeMap<u64, Vec<usize>> = BTreeMap::new();
        for &i in idx {
            by_agent.entry(records[i].agent).or_default().push(i);
        }
        let mut rng =
            ChaCha8Rng::seed_from_u64(p.seed ^ (m as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let (div, picked) = interval_div(records, measure, &by_agent, idx.len(), p, &mut rng);
        intervals.push(IntervalScore {
            lo: bounds[m],
            hi: bounds[m + 1],
            n: idx.len(),
            agents: by_agent.len(),
            div,
            picked,
        });
    }
    // fold from +0.0: f64's `sum` of nothing is -0.0.
    let qsd_score = intervals.iter().fold(0.0, |a, s| a + s.div);
    let threshold = up_the_range(p.rmin, p.rmax, 0.6);
    // Tolerance so that rmin + 6 (rmax - rmin) / 10 counts as ≥ 60 % of the
    // range despite rounding.
    let eps = 1e-9 * (p.rmax - p.rmin);
    let qsd_score_above_60 = intervals
        .iter()
        .filter(|s| s.lo >= threshold - eps)
        .fold(0.0, |a, s| a + s.div);
    Ok(QsdScore {
        intervals,
        qsd_score,
        qsd_score_above_60,
    })
}

/// The interval's Div, and its most diverse sample ([`IntervalScore::picked`]).
fn interval_div(
    records: &[Record],
    measure: &Measure,
    by_agent: &BTreeMap<u64, Vec<usize>>,
    count: usize,
    p: &ScoreParams,
    rng: &mut ChaCha8Rng,
) -> (f64, Vec<usize>) {
    let whole = || {
        let mut all: Vec<usize> = by_agent.values().flatten().copied().collect();
        all.sort_unstable();
        all
    };
    if count < 2 {
        return (0.0, whole());
    }
    let div_of = |chosen: &[usize]| {
        let rows: Vec<&[f64]> = chosen.iter().map(|&i| records[i].bd.as_slice()).collect();
        // Rows all have measure.dim() entries: checked on entry.
        Matrix::from_rows(&rows).map_or(0.0, |b| measure.value(&b))
    };
    if count <= p.population {
        // Every sample would be the whole interval: one evaluation is exact.
        let all = whole();
        return (div_of(&all), all);
    }
    let agents: Vec<&Vec<usize>> = by_agent.values().collect();
    let mut values = Vec::with_capacity(p.samples);
    let mut best: (f64, Vec<usize>) = (f64::NEG_INFINITY, Vec::new());
    for _ in 0..p.samples {
        let mut chosen = sample_population(&agents, p.population, rng);
        // Canonical row order (archive order) makes Div bit-reproducible
        // whatever order the sampler picked in; every measure is
        // permutation-invariant anyway.
        chosen.sort_unstable();
        let v = div_of(&chosen);
        if v > best.0 || best.1.is_empty() {
            best = (v, chosen);
        }
        values.push(v);
    }
    let div = match p.reduce {
        Reduce::Mean => values.iter().fold(0.0, |a, v| a + v) / values.len() as f64,
        Reduce::Max => values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    };
    (div, best.1)
}

/// C.3's sampler: alternate the training index until N policies are chosen.
/// The agents are visited round-robin in a freshly shuffled order (so with
/// more agents than N, which agents take part is uniform), each contributing
/// one candidate drawn uniformly without replacement from its own; an agent
/// with no candidates left is skipped. Requires `n` < total candidates.
fn sample_population(agents: &[&Vec<usize>], n: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut order: Vec<usize> = (0..agents.len()).collect();
    order.shuffle(rng);
    let mut left: Vec<Vec<usize>> = agents.iter().map(|a| a.to_vec()).collect();
    let mut chosen = Vec::with_capacity(n);
    while chosen.len() < n {
        for &a in &order {
            if chosen.len() == n {
                break;
            }
            let pool = &mut left[a];
            if !pool.is_empty() {
                let k = rng.random_range(0..pool.len());
                chosen.push(pool.swap_remove(k));
            }
        }
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exactly_m_intervals_with_a_closed_top() {
        let b = boundaries(0.0, 3500.0, 10);
        assert_eq!(b.len(), 11);
        assert_eq!(interval_of(&b, 0.0), Some(0));
        assert_eq!(interval_of(&b, 349.9), Some(0));
        assert_eq!(interval_of(&b, 350.0), Some(1));
        assert_eq!(interval_of(&b, 3500.0), Some(9));
        assert_eq!(interval_of(&b, 3500.1), None);
        assert_eq!(interval_of(&b, -0.1), None);
    }

    #[test]
    fn the_fraction_is_of_rmax_or_from_rmin_when_rmax_is_not_positive() {
        // The paper's rule wherever rmax > 0, whatever rmin is.
        assert_eq!(up_the_range(0.0, 3500.0, 0.6), 0.6 * 3500.0);
        assert_eq!(up_the_range(100.0, 3500.0, 0.6), 0.6 * 3500.0);
        assert_eq!(up_the_range(-100.0, 300.0, 0.9), 0.9 * 300.0);
        // All-negative qualities: from rmin, so the threshold lies in range.
        assert_eq!(up_the_range(-1500.0, -100.0, 0.6), -1500.0 + 0.6 * 1400.0);
    }

    #[test]
    fn sampler_alternates_agents() {
        let a: Vec<usize> = (0..10).collect();
        let b: Vec<usize> = (10..12).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let s = sample_population(&[&a, &b], 4, &mut rng);
            assert_eq!(s.len(), 4);
            assert_eq!(s.iter().filter(|&&i| i >= 10).count(), 2);
        }
    }
}
