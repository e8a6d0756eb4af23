//! The backbone seam: what the population loop (`train::population`) needs
//! from an RL algorithm, and nothing of how it learns. A backbone owns one
//! agent's networks, optimizers and experience store; the loop hands it
//! backbone-neutral experience ([`Step`]) one vector step at a time, the
//! diversity signal for the round, and an optional guide, and copies or
//! restores it through tensors and scalars *by name* (PBT, checkpoints,
//! `--resume`).
//!
//! `ppo` is today's PPO; a TD3 backbone (issue 11) goes beside it.

#[cfg(test)]
mod contract_tests;
pub mod ppo;
pub mod td3;

pub use super::nets::OptimizerState;

use super::config::{Activation, TrainConfig};
use super::experience::Step;
use super::nets::{NetKind, Result};
use crate::env::Action;
use candle_core::Tensor;
use rand::rngs::ChaCha8Rng;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The action space as the networks see it.
#[derive(Debug, Clone, PartialEq)]
pub enum ActSpace {
    Discrete(usize),
    /// Box actions; the env receives them clipped to `[low, high]`.
    Continuous {
        low: Vec<f64>,
        high: Vec<f64>,
    },
}

impl ActSpace {
    /// Actions (discrete) or action dimensions (continuous).
    pub fn width(&self) -> usize {
        match self {
            ActSpace::Discrete(n) => *n,
            ActSpace::Continuous { low, .. } => low.len(),
        }
    }
}

/// Network sizes shared by the population.
#[derive(Debug, Clone)]
pub struct Dims {
    pub obs: usize,
    /// Encoder features.
    pub feats: usize,
    /// BD entries (L).
    pub bds: usize,
    pub space: ActSpace,
    /// Hidden widths and activation of the policy and critics.
    pub hidden: Vec<usize>,
    pub act: Activation,
    /// Hidden widths and activation of the BD estimator (`bd_estimator:`).
    pub bd_hidden: Vec<usize>,
    pub bd_act: Activation,
    pub kind: NetKind,
}

impl Dims {
    /// The networks' shapes for a run of `cfg` on `env`: its observation and
    /// action spaces, the encoder's features and `bds` BD entries.
    pub fn for_run(
        cfg: &TrainConfig,
        env: &dyn crate::env::Env,
        encoder: &crate::compile::Encoder,
        bds: usize,
    ) -> Dims {
        let space = match env.action_space() {
            crate::env::Space::Discrete { names } => ActSpace::Discrete(names.len()),
            crate::env::Space::Box { low, high } => ActSpace::Continuous { low, high },
        };
        let hidden: Vec<usize> = cfg.network.hidden.iter().map(|c| c.0).collect();
        let bd = &cfg.bd_estimator;
        Dims {
            obs: env.observation_space().size(),
            feats: encoder.num_features(),
            bds,
            space,
            bd_hidden: bd
                .hidden
                .as_ref()
                .map_or_else(|| hidden.clone(), |h| h.iter().map(|c| c.0).collect()),
            bd_act: bd.activation.unwrap_or(cfg.network.activation),
            hidden,
            act: cfg.network.activation,
            kind: cfg.network.net_kind(),
        }
    }
}

/// The diversity term's inputs for one agent and one round: λ_j (eq. 9) and
/// ∂f/∂B̂_j (L values) at the monitor's running BDs.
#[derive(Debug, Clone)]
pub struct DiversitySignal {
    pub lambda: f64,
    pub grad: Vec<f64>,
}

/// Guidance toward the best agent for one round: its frozen copy and the
/// weight of the imitation loss.
pub struct Guide<'a> {
    pub coef: f64,
    pub actor: &'a dyn Actor,
}

/// DvD's push on one agent for one round (`method: dvd`,
/// `train::population::dvd`): the population's shared probe states, every
/// agent's embedding on them as the round began, and the kernel's
/// bandwidth. At each policy step the backbone takes its current embedding
/// `e_j(θ)` ([`Backbone::embed`], with gradients), asks
/// [`DvdPush::grad_at`] for ∂ log det K / ∂e_j there (the others' as the
/// round began), and adds `−factor · <grad, e_j(θ)>` to its policy loss, so
/// that the policy's gradient gains exactly `factor · ∂ log det K / ∂θ_j`.
#[derive(Debug, Clone, Copy)]
pub struct DvdPush<'a> {
    /// `n` observations, row-major.
    pub probes: &'a [f32],
    pub n: usize,
    /// Every agent's embedding (agent order), [`Backbone::embed`]'s layout.
    pub embeddings: &'a [Vec<f64>],
    /// This agent's row of `embeddings`.
    pub agent: usize,
    /// h in k(x, y) = exp(−‖x − y‖² / h), fixed for the round.
    pub bandwidth: f64,
    pub factor: f64,
}

impl DvdPush<'_> {
    /// ∂ log det K / ∂e_j at this agent's embedding `own`.
    pub fn grad_at(&self, own: &[f64]) -> Result<Vec<f64>> {
        crate::diversity::kernel::grad_of(self.embeddings, self.agent, own, self.bandwidth)
            .ok_or_else(|| {
                candle_core::Error::Msg(
                    "DvD's kernel matrix is not positive definite (a non-finite action?)".into(),
                )
            })
    }
}

/// What stays fixed for one agent during one round.
#[derive(Default)]
pub struct Round<'a> {
    /// `None`: train for quality only (λ = 0, or no gradient yet).
    pub signal: Option<&'a DiversitySignal>,
    pub guide: Option<Guide<'a>>,
    /// `None` for every method but `dvd` (and before the first probes).
    pub dvd: Option<DvdPush<'a>>,
}

/// Mean losses of one update, by name (`metrics.jsonl`'s `losses`), in the
/// backbone's order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Losses(pub Vec<(&'static str, f64)>);

impl Losses {
    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }
    pub fn all_finite(&self) -> bool {
        self.0.iter().all(|(_, v)| v.is_finite())
    }
}

impl serde::Serialize for Losses {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

/// Something that acts: a training agent's current policy, a frozen copy
/// of it (guidance), an archived checkpoint (`qsd rollout --policy`).
pub trait Actor: Send + Sync {
    /// Actions for `n` states (`obs` row-major): sampled, or the policy's
    /// mode (`greedy`).
    fn act(&self, obs: &[f32], n: usize, rng: &mut ChaCha8Rng, greedy: bool)
        -> Result<Vec<Action>>;
    /// What a guided agent imitates, per state (`n` rows): PPO's logits or
    /// Gaussian means, a deterministic actor's actions.
    fn guide_targets(&self, obs: &[f32], n: usize) -> Result<Vec<f32>>;
}

/// One agent's learner. See the module docs.
pub trait Backbone: Send {
    /// Vector steps per round: after this many, the population steps
    /// (monitor, λ, PBT, archive) run. PPO: one rollout.
    fn round_steps(&self) -> usize;

    /// Training actions for the agent's `n` envs in states `obs` (row-major)
    /// with encoder features `feats`; the backbone may remember what it
    /// needs about them (PPO: raw samples and log-probabilities) for the
    /// step's [`Backbone::observe`].
    fn act(
        &mut self,
        obs: &[f32],
        feats: &[f32],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Action>>;

    /// One vector step of experience. The backbone learns here when it is
    /// time (PPO: when its rollout is full) and then returns the losses;
    /// `metrics.jsonl` logs the last losses a round returned (a backbone
    /// that learns every step should return its round's means at the
    /// round's last step).
    fn observe(
        &mut self,
        step: &Step,
        round: &Round<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Option<Losses>>;

    /// The current policy, for evaluation.
    fn actor(&self) -> &dyn Actor;

    /// A copy of the policy frozen against later updates (guidance).
    fn snapshot(&self) -> Result<Box<dyn Actor>>;

    /// Every parameter by name (the checkpoint; target networks included).
    /// The tensors share the variables' storage, which updates in place:
    /// copy them (`Tensor::copy`) to keep a value across an update.
    fn parameters(&self) -> Vec<(String, Tensor)>;

    /// Optimizer state by parameter name.
    fn optimizer_state(&self) -> OptimizerState;

    /// Restores parameters (all of [`Backbone::parameters`] must be in
    /// `params`) and, if given, the optimizer state. Errors name the tensor.
    fn load(
        &mut self,
        params: &HashMap<String, Tensor>,
        opt: Option<&OptimizerState>,
    ) -> std::result::Result<(), String>;

    /// The hyperparameters PBT perturbs, by name (PPO: `learning_rate`,
    /// `entropy_coef`), in the order PBT draws their factors.
    fn hyper(&self) -> Vec<(&'static str, f64)>;

    /// Sets one of [`Backbone::hyper`].
    fn set_hyper(&mut self, name: &str, value: f64) -> std::result::Result<(), String>;

    /// DvD's behavioural embedding of the current policy on `n` probe
    /// states (`obs` row-major), flattened state-major: PPO's action
    /// probabilities (discrete) or Gaussian means, TD3's deterministic
    /// actions. [`DvdPush`] is the gradient with respect to it.
    fn embed(&self, obs: &[f32], n: usize) -> Result<Vec<f32>>;

    /// What to change when a loss is not finite (the config keys).
    fn divergence_hint(&self) -> &'static str;

    /// Writes the experience the backbone keeps across rounds (TD3: its
    /// replay buffer) for the resume point, each file atomically
    /// (`crate::fsio`), at paths that start with `prefix` (under
    /// `RUN/state/`, unique to this agent and resume point); returns the
    /// files written. The resume state lists them and removes the previous
    /// point's after it is written. Default: nothing (PPO's rollout is
    /// empty between rounds).
    fn save_experience(&self, prefix: &Path) -> std::result::Result<Vec<PathBuf>, String> {
        let _ = prefix;
        Ok(Vec::new())
    }

    /// Reads back what [`Backbone::save_experience`] wrote under `prefix`;
    /// a missing or torn file is an error that names it.
    fn load_experience(&mut self, prefix: &Path) -> std::result::Result<(), String> {
        let _ = prefix;
        Ok(())
    }
}

/// The backbone `cfg.backbone` names, for an agent with `dims`.
pub fn build(
    cfg: &TrainConfig,
    dims: Dims,
    envs: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Box<dyn Backbone>> {
    Ok(match cfg.backbone {
        crate::train::config::Backbone::Ppo => Box::new(ppo::Ppo::new(cfg, dims, envs, rng)?),
        crate::train::config::Backbone::Td3 => Box::new(td3::Td3::new(
            &cfg.td3.clone().unwrap_or_default(),
            dims,
            cfg.method == crate::train::config::Method::QsdPbt,
            rng,
        )?),
    })
}
