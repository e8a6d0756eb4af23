//! The quality-diversity sections: `qd:` (the MAP-Elites archive an
//! archive-shaped method keeps over the spec's BDs: a grid or a CVT, its
//! bounds, the QD score's offset) and `edo_cs:` (`method: edo-cs`'s
//! evolution strategy and selection), with the checks that keep them with
//! their methods and their shapes consistent.

use super::{KeyProblem, Loaded, Method};
use crate::train::population::methods::qd_archive::{MAX_CELLS, MAX_CVT_CELLS};
use crate::yaml;
use serde::{Deserialize, Serialize};

/// `qd:` as written.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct QdConfig {
    /// Cells per BD entry of a grid archive (one number per entry).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grid: Option<Vec<usize>>,
    /// Cells of a CVT archive (k-means centroids in the bounds).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cvt: Option<usize>,
    /// `[lo, hi]` per BD entry; absent: the spec's BD ranges.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bounds: Option<Vec<[f64; 2]>>,
    /// Subtracted from every elite's quality in the QD score.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub offset: Option<f64>,
    /// `total_steps` also counts each agent's share of the archive points'
    /// evaluation env steps (`eval_env_steps / population`): the episodes an
    /// archive method learns from, so its budget matches a learner's in env
    /// steps (the Table-1 comparison, `scripts/compare-table1.sh`).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub count_evaluation: bool,
}

/// Cells per BD entry when `qd:` names neither shape.
pub const DEFAULT_GRID_CELLS: usize = 10;

/// `edo_cs:` as written; every key has the default of the paper it comes
/// from (docs/training.md, "EDO-CS").
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EdoCsConfig {
    /// K: clusters in BD space, one parent kept from each; the population
    /// splits into K groups of `population / K` workers (the parent and its
    /// perturbations).
    pub clusters: usize,
    /// σ of the Gaussian parameter perturbations.
    pub sigma: f64,
    /// α, the ES step on the parent.
    pub step_size: f64,
    /// Neighbours in the novelty (mean BD distance to the k nearest).
    pub novelty_neighbours: usize,
    /// The quality weight w's start, and its change when quality improves
    /// (up) or stalls for `patience` generations (down), as NSRA-ES.
    pub initial_weight: f64,
    pub weight_delta: f64,
    pub patience: usize,
}

impl Default for EdoCsConfig {
    fn default() -> Self {
        EdoCsConfig {
            clusters: 2,
            sigma: 0.02,
            step_size: 0.01,
            novelty_neighbours: 10,
            initial_weight: 1.0,
            weight_delta: 0.05,
            patience: 10,
        }
    }
}

/// Whether `method` keeps a QD archive (reads `qd:`).
pub fn has_archive(method: Method) -> bool {
    matches!(method, Method::EdoCs | Method::QdPg)
}

/// The sections belong to their methods, and their numbers fit.
pub(super) fn problems(l: &Loaded) -> Vec<KeyProblem> {
    let c = &l.config;
    let mut out = misplaced(
        l,
        "qd",
        has_archive(c.method),
        "an archive method (`edo-cs`, `qd-pg`)",
    );
    out.extend(misplaced(
        l,
        "edo_cs",
        c.method == Method::EdoCs,
        "`method: edo-cs`",
    ));
    out.extend(misplaced(
        l,
        "qd_pg",
        c.method == Method::QdPg,
        "`method: qd-pg`",
    ));
    if let Some(q) = &c.qd {
        out.extend(archive_problems(q));
    }
    if c.method == Method::EdoCs {
        out.extend(edo_cs_problems(l));
    }
    if c.method == Method::QdPg {
        out.extend(super::qd_pg::problems(l));
    }
    if has_archive(c.method) {
        out.extend(every_round_is_scored(l));
    }
    out
}

/// An archive method scores each generation at an archive point (its
/// exact evaluation decides what enters the archive), so every round must
/// be one.
fn every_round_is_scored(l: &Loaded) -> Vec<KeyProblem> {
    let c = &l.config;
    let round = crate::train::budget::steps_per_round(c);
    let (key, fix) = match c.archive.points {
        Some(_) => (
            "points",
            format!("leave `archive.points` out and set `archive.every` to at most {round}"),
        ),
        None => ("every", format!("set `archive.every` to at most {round}")),
    };
    match c.archive.every_steps(c.total_steps) > round {
        true => vec![(
            vec!["archive", key],
            format!(
                "`method: {}` scores each generation at an archive point, so every round \
                 must be one: {fix} (env.num_envs × the backbone's round steps)",
                c.method.name()
            ),
        )],
        false => Vec::new(),
    }
}

fn misplaced(l: &Loaded, key: &'static str, used: bool, by: &str) -> Vec<KeyProblem> {
    match !used && yaml::locate_key(&l.src, &[key]).is_some() {
        true => vec![(
            vec![key],
            format!(
                "`{key}:` configures {by}, but this config trains with `method: {}`; remove \
                 the section or change the method",
                l.config.method.name()
            ),
        )],
        false => Vec::new(),
    }
}

fn archive_problems(q: &QdConfig) -> Vec<KeyProblem> {
    let mut out: Vec<KeyProblem> = Vec::new();
    if q.grid.is_some() && q.cvt.is_some() {
        out.push((
            vec!["qd", "cvt"],
            "give `grid` (cells per BD entry) or `cvt` (a number of cells), not both".into(),
        ));
    }
    if let Some(g) = &q.grid {
        let cells = g.iter().try_fold(1usize, |a, &n| a.checked_mul(n));
        if g.contains(&0) {
            out.push((
                vec!["qd", "grid"],
                "every BD entry needs at least 1 cell".into(),
            ));
        } else if cells.is_none_or(|n| n > MAX_CELLS) {
            out.push((
                vec!["qd", "grid"],
                format!(
                    "the grid has more than {MAX_CELLS} cells; use fewer per BD entry or `cvt`"
                ),
            ));
        }
    }
    if let Some(n) = q.cvt.filter(|&n| n == 0 || n > MAX_CVT_CELLS) {
        out.push((
            vec!["qd", "cvt"],
            format!(
                "expected 1 to {MAX_CVT_CELLS} cells, got {n}; its centroids are k-means on 10 \
                 samples per cell, at start-up: for more cells use `grid`"
            ),
        ));
    }
    for b in q.bounds.iter().flatten() {
        if !(b[0].is_finite() && b[1].is_finite() && b[0] < b[1]) {
            out.push((
                vec!["qd", "bounds"],
                format!("each bound is `[lo, hi]` with finite lo < hi, got {b:?}"),
            ));
        }
    }
    if q.offset.is_some_and(|o| !o.is_finite()) {
        out.push((vec!["qd", "offset"], "expected a finite number".into()));
    }
    out
}

fn edo_cs_problems(l: &Loaded) -> Vec<KeyProblem> {
    let c = &l.config;
    let e = c.edo_cs.clone().unwrap_or_default();
    let n = c.population.0;
    let mut out: Vec<KeyProblem> = Vec::new();
    let mut bad = |key: &'static str, m: String| out.push((vec!["edo_cs", key], m));
    if e.clusters == 0 || !n.is_multiple_of(e.clusters) || n / e.clusters < 3 {
        bad(
            "clusters",
            format!(
                "{} clusters do not split population {n} into groups of a parent and at least \
                 2 perturbations (the ES population): population must be a multiple of \
                 clusters, at least 3 × clusters",
                e.clusters
            ),
        );
    }
    for (key, v) in [("sigma", e.sigma), ("step_size", e.step_size)] {
        if !(v.is_finite() && v > 0.0) {
            bad(key, format!("expected a finite number > 0, got {v}"));
        }
    }
    if e.novelty_neighbours == 0 {
        bad(
            "novelty_neighbours",
            "expected an integer >= 1, got 0".into(),
        );
    }
    for (key, v) in [
        ("initial_weight", e.initial_weight),
        ("weight_delta", e.weight_delta),
    ] {
        if !(0.0..=1.0).contains(&v) {
            bad(key, format!("expected a number in [0, 1], got {v}"));
        }
    }
    if e.patience == 0 {
        bad("patience", "expected an integer >= 1, got 0".into());
    }
    if c.guidance.weight.0 > 0.0 {
        out.push((
            vec!["guidance", "weight"],
            "`method: edo-cs` trains no policy by gradient, so guidance's imitation term would \
             never apply; remove `guidance.weight`"
                .into(),
        ));
    }
    out
}
