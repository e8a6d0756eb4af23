//! The backbone seam: what the population loop (`train::population`) needs
//! from an RL algorithm, and nothing of how it learns. A backbone owns one
//! agent's networks, optimizers and experience store; the loop hands it
//! backbone-neutral experience ([`Step`]) one vector step at a time, the
//! diversity signal for the round, and an optional guide, and copies or
//! restores it through tensors and scalars *by name* (PBT, checkpoints,
//! `--resume`).
//!
//! `ppo` (on-policy, rollouts) and `td3` (off-policy, a replay buffer) are
//! the two; ARCHITECTURE.md's "Adding a backbone" lists what a third touches.

#[cfg(test)]
mod contract_tests;
pub mod ppo;
pub mod td3;

pub use super::nn::OptimizerState;

use super::config::TrainConfig;
use super::experience::Step;
use super::nn::Result;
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

/// What every backbone's networks are sized by: the env's observation and
/// action spaces, the encoder's features and the spec's BD entries
/// (hidden widths are each backbone's own config: `network:` for PPO,
/// `td3.hidden` for TD3).
#[derive(Debug, Clone)]
pub struct Dims {
    pub obs: usize,
    /// Encoder features.
    pub feats: usize,
    /// BD entries (L).
    pub bds: usize,
    pub space: ActSpace,
}

impl Dims {
    /// The shapes for a run on `env` with `encoder`'s features and `bds` BD
    /// entries.
    pub fn for_run(
        env: &dyn crate::env::Env,
        encoder: &crate::compile::Encoder,
        bds: usize,
    ) -> Dims {
        let space = match env.action_space() {
            crate::env::Space::Discrete { names } => ActSpace::Discrete(names.len()),
            crate::env::Space::Box { low, high } => ActSpace::Continuous { low, high },
        };
        Dims {
            obs: env.observation_space().size(),
            feats: encoder.num_features(),
            bds,
            space,
        }
    }
}

/// The diversity term's inputs for one agent and one round: its weight
/// (QSD-PBT's λ_j, eq. 9) and ∂f/∂B̂_j (L values) at the monitor's running
/// BDs.
#[derive(Debug, Clone)]
pub struct DiversitySignal {
    pub lambda: f64,
    pub grad: Vec<f64>,
}

/// Imitation of a frozen actor for one round (guidance toward the best
/// agent): the actor and the weight of the imitation loss.
pub struct Guide<'a> {
    pub coef: f64,
    pub actor: &'a dyn Actor,
}

/// An objective over the population's behavioural embeddings (the
/// policies on shared probe states, [`Backbone::embed`]) whose gradient
/// one agent follows through its own policy; the other agents' embeddings
/// are fixed for the round. DvD's log det K is one
/// (`population::methods::dvd`).
pub trait EmbeddingObjective: Send + Sync {
    /// ∂J/∂e_agent at the agent's embedding `own` (its current policy).
    fn grad_at(&self, agent: usize, own: &[f64]) -> Result<Vec<f64>>;
}

/// A push on one agent's embedding for one round: the shared probe states,
/// the objective and its weight. At each policy step the backbone takes its
/// current embedding `e_j(θ)` ([`Backbone::embed`], with gradients), asks
/// [`EmbeddingPush::grad_at`] for ∂J/∂e_j there, and adds
/// `−factor · <grad, e_j(θ)>` to its policy loss, so that the policy's
/// gradient gains exactly `factor · ∂J/∂θ_j`.
#[derive(Clone)]
pub struct EmbeddingPush<'a> {
    /// `n` observations, row-major.
    pub probes: &'a [f32],
    pub n: usize,
    /// The agent pushed (its row of the objective's embeddings).
    pub agent: usize,
    pub factor: f64,
    /// Shared by every agent of the round; owned, so a backbone may keep
    /// it across the round's steps.
    pub objective: std::sync::Arc<dyn EmbeddingObjective>,
}

impl EmbeddingPush<'_> {
    /// ∂J/∂e_j at this agent's embedding `own`.
    pub fn grad_at(&self, own: &[f64]) -> Result<Vec<f64>> {
        self.objective.grad_at(self.agent, own)
    }
}

/// One term a population method (or guidance) adds to an agent's policy
/// loss for one round. Each is a mechanism, not a method: any method may
/// hand any of them, and a backbone applies every kind it is given.
pub enum PolicyTerm<'a> {
    /// Push the expected BDs (the backbone's BD estimator, V_B or Q_B)
    /// along ∂f/∂B̂ with weight λ (eq. 8; QSD-PBT). Needs the estimator
    /// ([`Needs::bd_estimator`]).
    BdGradient(&'a DiversitySignal),
    /// Imitate a frozen actor (guidance).
    Imitate(Guide<'a>),
    /// Follow an embedding objective's gradient (DvD).
    Embedding(EmbeddingPush<'a>),
}

/// What stays fixed for one agent during one round: the terms added to its
/// policy loss (none: train for quality only), at most one of each kind.
#[derive(Default)]
pub struct Round<'a> {
    terms: Vec<PolicyTerm<'a>>,
}

impl<'a> Round<'a> {
    /// A round with `terms`; a second term of a kind already given is an
    /// error (a backbone applies one of each).
    pub fn new(terms: Vec<PolicyTerm<'a>>) -> std::result::Result<Round<'a>, String> {
        for (i, t) in terms.iter().enumerate() {
            let kind = std::mem::discriminant(t);
            if terms[..i].iter().any(|u| std::mem::discriminant(u) == kind) {
                return Err("a round has at most one policy term of each kind".into());
            }
        }
        Ok(Round { terms })
    }

    /// The BD-gradient push, if any.
    pub fn bd_gradient(&self) -> Option<&'a DiversitySignal> {
        self.terms.iter().find_map(|t| match t {
            PolicyTerm::BdGradient(s) => Some(*s),
            _ => None,
        })
    }

    /// The imitation term, if any.
    pub fn imitation(&self) -> Option<&Guide<'a>> {
        self.terms.iter().find_map(|t| match t {
            PolicyTerm::Imitate(g) => Some(g),
            _ => None,
        })
    }

    /// The embedding push, if any.
    pub fn embedding(&self) -> Option<&EmbeddingPush<'a>> {
        self.terms.iter().find_map(|t| match t {
            PolicyTerm::Embedding(e) => Some(e),
            _ => None,
        })
    }
}

/// What a population method needs the backbones to learn beside the
/// policy and the return critics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Needs {
    /// The BD estimator (V_B / Q_B), for [`PolicyTerm::BdGradient`]. A
    /// backbone that can skip it saves its cost when no method reads it
    /// (TD3's Q_B); PPO's V_B shares the trunk and the clipped gradient
    /// norm of one loss, so PPO trains it always (leaving it out would
    /// change the policy's updates).
    pub bd_estimator: bool,
}

/// Mean losses of one update, by name (`metrics.jsonl`'s `losses`), in the
/// backbone's order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Losses(pub Vec<(&'static str, f64)>);

impl Losses {
    /// Every name at 0, in this order.
    pub fn zeros(names: &[&'static str]) -> Losses {
        Losses(names.iter().map(|&n| (n, 0.0)).collect())
    }

    /// Adds `value` to `name`'s sum (appended when new).
    pub fn add(&mut self, name: &'static str, value: f64) {
        match self.0.iter_mut().find(|(n, _)| *n == name) {
            Some((_, v)) => *v += value,
            None => self.0.push((name, value)),
        }
    }

    /// Sums over `count` updates → their means (unchanged when none ran).
    pub fn divided(mut self, count: f64) -> Losses {
        if count > 0.0 {
            for (_, v) in &mut self.0 {
                *v /= count;
            }
        }
        self
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }
    pub fn all_finite(&self) -> bool {
        self.0.iter().all(|(_, v)| v.is_finite())
    }
}

/// A loss name as the `'static` str `Losses` holds: the few distinct names
/// made at run time (`bd_r2[i]`, names that arrive from other ranks) are
/// leaked once each.
pub fn loss_name(name: &str) -> &'static str {
    use std::sync::{Mutex, OnceLock};
    static NAMES: OnceLock<Mutex<std::collections::HashSet<&'static str>>> = OnceLock::new();
    let mut set = NAMES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(s) = set.get(name) {
        return s;
    }
    let s: &'static str = Box::leak(name.to_string().into_boxed_str());
    set.insert(s);
    s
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
    /// actions. [`EmbeddingPush`] pushes along a gradient with respect to it.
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

/// The backbone `cfg.backbone` names, for an agent with `dims`, learning
/// what the population method `needs`.
pub fn build(
    cfg: &TrainConfig,
    dims: Dims,
    envs: usize,
    needs: Needs,
    rng: &mut ChaCha8Rng,
) -> Result<Box<dyn Backbone>> {
    Ok(match cfg.backbone {
        crate::train::config::Backbone::Ppo => Box::new(ppo::Ppo::new(cfg, dims, envs, rng)?),
        crate::train::config::Backbone::Td3 => Box::new(td3::Td3::new(
            &cfg.td3.clone().unwrap_or_default(),
            dims,
            needs.bd_estimator,
            rng,
        )?),
    })
}
