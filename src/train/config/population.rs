//! The population methods' own settings: QSD-PBT's λ schedule and
//! diversity target (`lambda:`), PBT's exploitation (`pbt:`), guidance
//! toward the best agent (`guidance:`) and the monitor's window
//! (`monitor:`).

use super::{Count, NonNeg, PosF, Unit};
use serde::{Deserialize, Serialize};

/// λ_j = λ0 · exp(−(t/t0) · max_k R_k / R_j) (eq. 9), or λ0 · exp(−t/t0).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LambdaConfig {
    pub lambda0: NonNeg,
    /// Decay steps (agent env steps).
    pub t0: PosF,
    /// Eq. 9's reward-ratio factor; `false` is the plain decay (ablation).
    pub adaptive: bool,
    /// Divide the diversity term Σ_i ∂f/∂B_i Â_{B_i} by its std over the rollout.
    pub normalize_diversity: bool,
    /// t0 as a fraction of `total_steps` (replaces `t0` when given), so the
    /// schedule keeps its shape when the budget is scaled.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t0_budget: Option<PosF>,
    /// What agent j's push is measured against (docs/training.md, "Choosing λ
    /// and the diversity target").
    #[serde(skip_serializing_if = "DiversityTarget::is_population")]
    pub target: DiversityTarget,
    /// `target: archive`: the archived BDs whose quality is within ± this
    /// fraction of the quality range of R_j.
    pub quality_window: Unit,
    /// Beyond the paper: the push is on in full for an agent whose running
    /// return is at least this fraction of the best agent's, off at or
    /// below `2·gate − 1` of it, linear between ([`quality_gate`]), so
    /// agents trade return for diversity only near the top quality and
    /// the others climb to it first.
    ///
    /// [`quality_gate`]: crate::train::population::methods::qsd_pbt::quality_gate
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quality_gate: Option<Unit>,
    /// Beyond the paper (Algorithm 1 has no exploitation): QSD-PBT also
    /// runs PBT's exploit and explore on `pbt:`'s schedule, so agents that
    /// fell behind restart from a better one's parameters and the push
    /// spreads the copies at that quality level.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub exploit: bool,
}

/// The BDs QSD-PBT's push on agent j is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DiversityTarget {
    /// The current population's running BDs B̂ (the paper).
    #[default]
    Population,
    /// The population's B̂ and the archived BDs of the other agents at agent
    /// j's quality level (within `quality_window`): what the QSD score
    /// compares agent j's checkpoints with.
    Archive,
}

impl DiversityTarget {
    pub fn is_population(&self) -> bool {
        *self == DiversityTarget::Population
    }
}

impl LambdaConfig {
    /// The decay steps of a run of `total_steps` (`t0_budget` or `t0`).
    pub fn t0_for(&self, total_steps: u64) -> f64 {
        match self.t0_budget {
            Some(f) => f.0 * total_steps as f64,
            None => self.t0.0,
        }
    }
}

impl Default for LambdaConfig {
    fn default() -> Self {
        LambdaConfig {
            lambda0: NonNeg(0.1),
            t0: PosF(5e5),
            adaptive: true,
            normalize_diversity: true,
            t0_budget: None,
            target: DiversityTarget::Population,
            quality_window: Unit(0.1),
            quality_gate: None,
            exploit: false,
        }
    }
}

/// PBT's exploit/explore (method `pbt`, and `qsd-pbt` with
/// `lambda.exploit`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PbtConfig {
    /// Exploitation interval in agent env steps.
    pub interval: Count,
    /// The interval as a fraction of `total_steps` (replaces `interval`
    /// when given, as `lambda.t0_budget` replaces `t0`), so the number of
    /// exploitations stays the same when the budget is scaled.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interval_budget: Option<PosF>,
    /// Fraction replaced (bottom) and copied from (top).
    pub truncation: Unit,
    /// Perturbation factors: each perturbed hyperparameter is multiplied by one, at random.
    pub perturb: Vec<PosF>,
}

impl PbtConfig {
    /// The exploitation interval of a run of `total_steps` in agent env
    /// steps (`interval_budget` × total_steps rounded up, or `interval`).
    pub fn interval_for(&self, total_steps: u64) -> u64 {
        match self.interval_budget {
            Some(f) => ((f.0 * total_steps as f64).ceil() as u64).max(1),
            None => self.interval.0 as u64,
        }
    }
}

impl Default for PbtConfig {
    fn default() -> Self {
        PbtConfig {
            interval: Count(20_000),
            interval_budget: None,
            truncation: Unit(0.2),
            perturb: vec![PosF(0.8), PosF(1.2)],
        }
    }
}

/// Guidance toward the best agent (the paper's public code, Humanoid; not in
/// the paper): an agent whose running return `R_j` is below `below · R_best`
/// adds `weight · exp(−R_j / R_best)` times an imitation loss of the best
/// agent's policy on its own states (PPO: its rollout; TD3: its
/// mini-batch) to its policy loss, under any method. Off by default
/// (`weight: 0`), as in the paper.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuidanceConfig {
    pub weight: NonNeg,
    /// The return fraction of the best agent under which an agent is guided.
    pub below: Unit,
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        GuidanceConfig {
            weight: NonNeg(0.0),
            below: Unit(0.8),
        }
    }
}

impl GuidanceConfig {
    /// Per agent, the guidance coefficient for running returns `returns`
    /// (0: not guided; the best agent and a population whose best return is
    /// not positive are never guided, since the ratio has no meaning there).
    pub fn coefficients(&self, returns: &[f64]) -> Vec<f64> {
        let best = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        returns
            .iter()
            .map(|&r| {
                if self.weight.0 > 0.0 && best > 0.0 && r < self.below.0 * best {
                    self.weight.0 * (-r / best).exp()
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// The monitor's running averages of each agent's return and final BDs.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonitorConfig {
    /// Episodes in each agent's running window.
    pub window: Count,
}

impl Default for MonitorConfig {
    fn default() -> Self {
        MonitorConfig { window: Count(20) }
    }
}
