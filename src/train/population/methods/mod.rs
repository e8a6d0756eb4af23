//! Population methods, one type each in its own file: what a method adds
//! to its agents' policy losses ([`PolicyTerm`]s the backbones apply), what
//! it does after a round (PBT's exploit, DvD's next probe batch), what it
//! keeps for resume, what it writes to `metrics.jsonl`, and which
//! estimators it needs the backbones to train. The population loop
//! (`super`) calls these hooks in this order each round, on every rank
//! with the same all-gathered numbers:
//!
//! 1. [`PopulationMethod::begin_round`] with the monitor's R_j and
//!    ∂Div/∂B̂ (QSD-PBT's λ and signals, DvD's embeddings and kernel);
//! 2. the agents play in parallel, each with [`PopulationMethod::terms`]
//!    (plus guidance's imitation term, a loop-level option of any method)
//!    and reporting the observations [`PopulationMethod::picks`] asked for;
//! 3. [`PopulationMethod::end_round`] with mutable access to the agents
//!    (PBT copies, DvD takes the picked observations);
//! 4. [`PopulationMethod::report`] into the round's metrics line, and at an
//!    archive point [`PopulationMethod::archived`] with every agent's exact
//!    evaluation, then [`PopulationMethod::save`].
//!
//! ARCHITECTURE.md ("Adding a population method") says how a method whose
//! population is an archive (MAP-Elites style) plugs in here.

pub mod dvd;
pub mod edo_cs;
pub mod independent;
pub mod pbt;
pub mod qd_archive;
pub mod qd_pg;
pub mod qsd_pbt;
pub mod quality_target;

use super::monitor::Monitor;
use super::ranks::Ranks;
use crate::diversity::{Matrix, Measure};
use crate::train::backbone::Dims;
use crate::train::backbone::{Backbone, Needs, PolicyTerm};
use crate::train::config::{Method, TrainConfig};
use crate::train::experience::Step;
use crate::train::nn::Result as NetResult;
use crate::train::TrainError;
use candle_core::Tensor;
use rand::rngs::ChaCha8Rng;
use std::collections::HashMap;

/// What the loop knows as a round begins.
pub struct Begin<'r> {
    /// Env steps per agent done, and rounds done.
    pub steps: u64,
    pub iteration: u64,
    /// The monitor's running return R_j per agent (every agent's).
    pub returns: &'r [f64],
    /// ∂Div/∂B̂ at the monitor's running BDs (N × L), once every agent has
    /// finished an episode and N ≥ 2.
    pub div_grad: Option<&'r Matrix>,
    /// The monitor's running BDs B̂_j (every agent's) and the run's measure.
    pub bds: &'r [Vec<f64>],
    pub measure: &'r Measure,
    /// This rank's agents (`ranks.mine`).
    pub agents: &'r [Box<dyn Backbone>],
    pub ranks: &'r Ranks<'r>,
}

/// What the loop hands a method after every agent has played the round.
pub struct After<'r> {
    /// Env steps per agent and rounds, this round included.
    pub steps: u64,
    pub iteration: u64,
    /// This rank's agents, to copy or reload.
    pub agents: &'r mut [Box<dyn Backbone>],
    pub ranks: &'r Ranks<'r>,
    pub monitor: &'r mut Monitor,
    /// Every agent's observations at its [`PopulationMethod::picks`] (agent
    /// order, all-gathered; f64 as exchanged, exact for f32).
    pub picked: Vec<Vec<f64>>,
    /// This rank's agents' vector steps of the round, in agent order, when
    /// the method takes them ([`PopulationMethod::takes_steps`]); empty
    /// lists otherwise.
    pub played: Vec<Vec<Step>>,
    /// A new agent of the run's backbone, initialized from `rng`: fresh
    /// weights for a method that restarts or seeds policies (its
    /// `parameters` and `optimizer_state` load into an agent by name).
    pub fresh: &'r Fresh<'r>,
}

/// Builds a new agent of the run's backbone from a seeded stream.
pub type Fresh<'r> = dyn Fn(&mut ChaCha8Rng) -> NetResult<Box<dyn Backbone>> + 'r;

/// A method's part of the resume point: scalars as JSON (`state.json`'s
/// `method`) and tensors (in the resume state's tensors file, each name
/// prefixed by the method's name).
#[derive(Debug, Default)]
pub struct Saved {
    pub scalars: serde_json::Map<String, serde_json::Value>,
    pub tensors: Vec<(String, Tensor)>,
}

impl Saved {
    /// A method's resume part from its scalars (a JSON object) and tensors.
    pub fn new(
        scalars: serde_json::Value,
        tensors: Vec<(String, Tensor)>,
    ) -> Result<Saved, TrainError> {
        match scalars {
            serde_json::Value::Object(scalars) => Ok(Saved { scalars, tensors }),
            _ => Err(TrainError::Internal(
                "a method's resume scalars are not a JSON object".into(),
            )),
        }
    }
}

/// A method's resume scalars read back as its typed state `T`; the error
/// names the method.
pub fn read_scalars<T: serde::de::DeserializeOwned>(
    scalars: &serde_json::Map<String, serde_json::Value>,
    method: &str,
) -> Result<T, String> {
    serde_json::from_value(serde_json::Value::Object(scalars.clone()))
        .map_err(|e| format!("`method` does not read back as {method}'s state: {e}"))
}

/// The resume tensors named `prefix` + a parameter name, by that name in
/// name order (a saved policy's parameters).
pub fn tensors_under(tensors: &HashMap<String, Tensor>, prefix: &str) -> Vec<(String, Tensor)> {
    let mut out: Vec<(String, Tensor)> = tensors
        .iter()
        .filter_map(|(k, t)| k.strip_prefix(prefix).map(|n| (n.to_string(), t.clone())))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// One population method. See the module docs for when each hook runs.
pub trait PopulationMethod: Send + Sync {
    /// What the backbones must learn for this method's terms.
    fn needs(&self) -> Needs {
        Needs::default()
    }

    /// Whether the agents learn from their rounds. A method that moves the
    /// parameters itself (EDO-CS's evolution strategy) returns `false`: the
    /// agents then act with their current policies' modes
    /// (`Actor::act`, greedy) and observe nothing.
    fn learns(&self) -> bool {
        true
    }

    /// Whether the method learns from the agents' experience itself
    /// (QD-PG's replay buffer and critics, shared by the whole archive):
    /// then this rank's agents' vector steps of the round come in
    /// [`After::played`] (`Ranks::all_gather_steps` gives every agent's).
    fn takes_steps(&self) -> bool {
        false
    }

    /// Fixes the round's inputs before the agents play.
    fn begin_round(&mut self, _round: &Begin) -> Result<(), TrainError> {
        Ok(())
    }

    /// The terms agent `j` adds to its policy loss this round.
    fn terms(&self, _j: usize) -> Vec<PolicyTerm<'_>> {
        Vec::new()
    }

    /// Which of agent `j`'s states this round (index `t · envs + k` over
    /// `steps` vector steps of `envs` envs) it reports back in
    /// [`After::picked`]; sorted.
    fn picks(
        &self,
        _j: usize,
        _n: usize,
        _iteration: u64,
        _steps: usize,
        _envs: usize,
    ) -> Vec<usize> {
        Vec::new()
    }

    /// The population step after the round; returns nothing the loop reads
    /// (what it did goes to [`PopulationMethod::report`]).
    fn end_round(&mut self, _round: &mut After) -> Result<(), TrainError> {
        Ok(())
    }

    /// Writes the method's fields into the round's `metrics.jsonl` line.
    /// The loop has written `lambda` (zeros) and `exploit` (empty) already,
    /// so every line has the same keys whatever the method; a method
    /// overwrites the ones it owns.
    fn report(&self, _line: &mut serde_json::Map<String, serde_json::Value>) {}

    /// Every agent's archive evaluation (quality, exact BD; agent order) at
    /// an archive point, on every rank.
    fn archived(&mut self, _evals: &[(f64, Vec<f64>)]) {}

    /// A few words for the progress bar.
    fn progress(&self) -> String {
        String::new()
    }

    /// What the method carries from round to round, for the resume point.
    fn save(&self) -> Result<Saved, TrainError> {
        Ok(Saved::default())
    }

    /// Restores what [`PopulationMethod::save`] wrote; `scalars` is empty
    /// and `tensors` lack the method's for a resume point written before the
    /// method kept any.
    fn restore(
        &mut self,
        _scalars: &serde_json::Map<String, serde_json::Value>,
        _tensors: &HashMap<String, Tensor>,
    ) -> Result<(), String> {
        Ok(())
    }
}

/// The method `cfg.method` names, for a population of agents shaped
/// `dims` whose spec declares the BD entries' ranges `bd_bounds`
/// (`qd_archive::spec_bounds`).
pub fn build(
    cfg: &TrainConfig,
    dims: &Dims,
    bd_bounds: &[(f64, f64)],
) -> Result<Box<dyn PopulationMethod>, qd_archive::ArchiveProblem> {
    let obs_width = dims.obs;
    Ok(match cfg.method {
        Method::QsdPbt => Box::new(qsd_pbt::QsdPbt::new(
            cfg.lambda.clone(),
            cfg.total_steps.0 as u64,
            cfg.lambda
                .exploit
                .then(|| pbt::Pbt::new(cfg.pbt.clone(), cfg.seed, cfg.total_steps.0 as u64)),
        )),
        Method::Independent => Box::new(independent::Independent),
        Method::Pbt => Box::new(pbt::Pbt::new(
            cfg.pbt.clone(),
            cfg.seed,
            cfg.total_steps.0 as u64,
        )),
        Method::Dvd => Box::new(dvd::Dvd::new(cfg.dvd_resolved(), cfg.seed, obs_width)),
        Method::EdoCs => Box::new(edo_cs::EdoCs::new(
            cfg.edo_cs.clone().unwrap_or_default(),
            cfg.seed,
            cfg.population.0,
            qd_archive::from_config(&cfg.qd.clone().unwrap_or_default(), bd_bounds, cfg.seed)?,
        )),
        Method::QdPg => Box::new(
            qd_pg::QdPg::new(
                cfg.qd_pg.clone().unwrap_or_default(),
                &cfg.td3.clone().unwrap_or_default(),
                dims,
                cfg.seed,
                qd_archive::from_config(&cfg.qd.clone().unwrap_or_default(), bd_bounds, cfg.seed)?,
            )
            .map_err(|e| (vec!["method"], e))?,
        ),
    })
}
