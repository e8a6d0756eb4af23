//! The paper's tables from scored runs: per method, the mean ± std over seeds
//! of the QSD score (> 0 % and > 60 %), of "#step", and of each interval's
//! Div (the error bands of Figures 1–2). Pure arithmetic over scores already
//! computed, so it is tested on hand-built numbers.

use super::archive::Archive;
use super::qsd::QsdScore;
use serde::Serialize;
use std::path::PathBuf;

/// Mean and standard deviation over `n` values. The std is the sample
/// standard deviation (n − 1 in the denominator, as `statistics.stdev` and
/// numpy's `ddof=1`); 0 for a single value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    pub mean: f64,
    pub std: f64,
    pub n: usize,
}

impl Stat {
    /// `None` for no values.
    pub fn of(v: &[f64]) -> Option<Stat> {
        let n = v.len();
        if n == 0 {
            return None;
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        Some(Stat { mean, std, n })
    }
}

/// One run's score, as aggregated.
#[derive(Debug, Clone)]
pub struct RunScore {
    pub dir: PathBuf,
    pub method: String,
    pub seed: Option<u64>,
    pub score: QsdScore,
    /// "#step": `Ok(Some(steps))` when the population reached 0.9 R_max,
    /// `Ok(None)` when it never did, `Err` when the run has no readable
    /// `metrics.jsonl` (the message says why).
    pub steps: Result<Option<u64>, String>,
}

/// "#step" over a method's runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepStat {
    /// Over the runs that reached the threshold; `None` when none did ("—").
    pub reached: Option<Stat>,
    /// Runs with a readable `metrics.jsonl`.
    pub runs_with_metrics: usize,
}

/// One interval's Div over a method's runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IntervalStat {
    pub lo: f64,
    pub hi: f64,
    pub div: Stat,
}

/// One row of the table: a method aggregated over its runs (seeds).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodRow {
    pub method: String,
    pub runs: usize,
    pub qsd_score: Stat,
    pub qsd_score_above_60: Stat,
    pub steps: StepStat,
    pub intervals: Vec<IntervalStat>,
}

/// Aggregates `runs` by method, in order of each method's first run. All
/// scores must share their intervals (one rmax per task: the caller's job).
pub fn by_method(runs: &[RunScore]) -> Vec<MethodRow> {
    let mut order: Vec<&str> = Vec::new();
    for r in runs {
        if !order.contains(&r.method.as_str()) {
            order.push(&r.method);
        }
    }
    order
        .into_iter()
        .map(|m| {
            let mine: Vec<&RunScore> = runs.iter().filter(|r| r.method == m).collect();
            method_row(m, &mine)
        })
        .collect()
}

fn method_row(method: &str, runs: &[&RunScore]) -> MethodRow {
    let col =
        |f: &dyn Fn(&QsdScore) -> f64| -> Vec<f64> { runs.iter().map(|r| f(&r.score)).collect() };
    // Every group has at least one run, so the stats exist.
    let one = |v: Vec<f64>| {
        Stat::of(&v).unwrap_or(Stat {
            mean: 0.0,
            std: 0.0,
            n: 0,
        })
    };
    let reached: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.steps.as_ref().ok().copied().flatten())
        .map(|s| s as f64)
        .collect();
    let intervals = runs.first().map_or(Vec::new(), |first| {
        first
            .score
            .intervals
            .iter()
            .enumerate()
            .map(|(k, i)| IntervalStat {
                lo: i.lo,
                hi: i.hi,
                div: one(runs.iter().map(|r| r.score.intervals[k].div).collect()),
            })
            .collect()
    });
    MethodRow {
        method: method.to_string(),
        runs: runs.len(),
        qsd_score: one(col(&|s| s.qsd_score)),
        qsd_score_above_60: one(col(&|s| s.qsd_score_above_60)),
        steps: StepStat {
            reached: Stat::of(&reached),
            runs_with_metrics: runs.iter().filter(|r| r.steps.is_ok()).count(),
        },
        intervals,
    }
}

/// The archive restricted to the BDs `names` (in that order), for the
/// per-BD decomposition (appendix B.3): the score on one BD, or a subset.
pub fn select_bds(archive: &Archive, names: &[String]) -> Result<Archive, String> {
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            archive.bd_names.iter().position(|b| b == n).ok_or_else(|| {
                format!(
                    "no BD named `{n}`; the archive has {}",
                    archive.bd_names.join(", ")
                )
            })
        })
        .collect::<Result<_, _>>()?;
    let records = archive
        .records
        .iter()
        .map(|r| {
            let mut r = r.clone();
            r.bd = idx.iter().map(|&i| r.bd[i]).collect();
            r
        })
        .collect();
    Ok(Archive {
        bd_names: names.to_vec(),
        records,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_std_of_three() {
        let s = Stat::of(&[1.0, 2.0, 4.0]).expect("three values");
        assert!((s.mean - 7.0 / 3.0).abs() < 1e-12);
        // Σ (x - m)² = 14/3 over n - 1 = 2.
        assert!((s.std - (7.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(Stat::of(&[5.0]).map(|s| s.std), Some(0.0));
        assert_eq!(Stat::of(&[]), None);
    }
}
