//! TD3 (Fujimoto et al. 2018) with the state-action BD estimator Q_B and
//! the diversity gradient of eq. 8 (paper section 3.2, Table 9), one agent
//! behind the backbone seam. CleanRL's `td3_continuous_action.py` in four
//! files: the networks by name ([`nets`]), the update ([`update`]), the
//! `td3:` section ([`config`]), and here the agent: acting with
//! exploration noise, storing each vector step in its replay buffer
//! ([`crate::train::replay`]), taking the gradient steps the env steps pay
//! for, and its parameters, optimizer state and counters by name.
//!
//! Every random draw comes from a stream named by the agent's seed and a
//! counter (env steps for actions, updates for mini-batches and smoothing
//! noise), so a run is reproducible and a resume needs only the counters,
//! not an RNG state.

pub mod config;
pub mod nets;
pub mod update;

pub use config::Td3Config;

use crate::env::Action;
use crate::train::backbone::{Actor, Backbone, Dims, Losses, OptimizerState, Round};
use crate::train::experience::Step;
use crate::train::nn::{normal, rng_for, unit_f32, Result};
use crate::train::replay::{self, ReplayBuffer, Widths};
use crate::train::sensitivity::{self, ActionGradient, RunningSensitivity};
use candle_core::{DType, Device, Tensor};
use nets::{Shape, Td3Nets};
use rand::rngs::ChaCha8Rng;
use rand::Rng;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use update::{Diversity, Dvd, Hyper, Optimizers, Terms};

/// Stream labels for [`rng_for`] (from the registry, `seeded::stream`):
/// the initial weights, the exploration noise of each env step, the
/// mini-batch and smoothing noise of each update.
use crate::seeded::stream::{
    TD3_ACT as ACT_STREAM, TD3_INIT as INIT_STREAM, TD3_UPDATE as UPDATE_STREAM,
};
/// The second label of every stream, a slot for an agent index. Each agent
/// draws its own seed ([`Td3::new`]), so it is always 0; it stays so that
/// every stream, and so every run, is what it was.
const AGENT_SLOT: u64 = 0;

/// The optimizers' names in [`OptimizerState`].
const ACTOR_OPT: &str = "actor";
const CRITIC_OPT: &str = "critic";
/// The counters' names in [`OptimizerState::counters`].
const ENV_STEPS: &str = "env_steps";
const OWED_UPDATES: &str = "owed_updates";
/// The last actor loss, which a round whose last update makes no actor
/// step reports: kept so a resumed run reports what the uninterrupted one
/// does (optional on load: an earlier resume state lacks it).
const LAST_ACTOR: &str = "last_actor";

pub struct Td3 {
    cfg: Td3Config,
    hyper: Hyper,
    nets: Td3Nets,
    opt: Optimizers,
    buffer: ReplayBuffer,
    /// σ of the exploration noise (PBT perturbs it, with the learning rate).
    exploration_noise: f64,
    /// Env steps this agent has taken (each env of a vector step counts).
    env_steps: u64,
    /// Gradient steps owed by `gradient_steps` × env steps, not yet taken.
    owed_updates: f64,
    seed: u64,
    /// The last actor loss (the actor learns every `policy_delay` updates).
    last_actor: f64,
    /// The running mean of its episodes' action sensitivity `S`
    /// (`td3.action_gradient: exact | both`; empty otherwise).
    sensitivity: RunningSensitivity,
}

impl Td3 {
    /// `train_q_bd`: whether the run's method pushes with Q_B (only then
    /// does Q_B train; [`Hyper::train_q_bd`]).
    pub fn new(cfg: &Td3Config, dims: Dims, train_q_bd: bool, rng: &mut ChaCha8Rng) -> Result<Td3> {
        let shape = Shape::of(&dims, &cfg.hidden)?;
        // The agent's streams are named by a seed drawn from the loop's
        // stream for it (so agents differ and the run stays seeded).
        Td3::seeded(cfg, shape, train_q_bd, rng.next_u64())
    }

    /// The agent whose streams are named by `seed`.
    fn seeded(cfg: &Td3Config, shape: Shape, train_q_bd: bool, seed: u64) -> Result<Td3> {
        let nets = Td3Nets::new(
            &shape,
            DType::F32,
            &mut rng_for(seed, &[INIT_STREAM, AGENT_SLOT]),
        )?;
        let widths = Widths {
            obs: shape.obs,
            feats: shape.feats,
            act: shape.act(),
            bd: shape.bd,
        };
        Ok(Td3 {
            opt: Optimizers::new(&nets, cfg.learning_rate, cfg.adam_eps)?,
            hyper: cfg.hyper(train_q_bd),
            nets,
            buffer: ReplayBuffer::new(widths, cfg.buffer_size),
            cfg: cfg.clone(),
            exploration_noise: cfg.exploration_noise,
            env_steps: 0,
            owed_updates: 0.0,
            seed,
            last_actor: f64::NAN,
            sensitivity: RunningSensitivity::new(sensitivity::WINDOW),
        })
    }

    /// The round's inputs in TD3's own terms: the one place TD3 reads the
    /// population's [`Round`].
    fn terms<'r>(&self, round: &'r Round<'_>) -> Result<Terms<'r>> {
        let diversity = round.bd_gradient().map(|s| Diversity {
            weights: &s.grad,
            lambda: s.lambda,
            exact: match self.cfg.action_gradient.uses_exact() {
                true => self.sensitivity.push_on_action(&s.grad),
                false => None,
            },
            q_bd_weights: match self.cfg.action_gradient {
                ActionGradient::Split => Some(ActionGradient::Split.estimator_weights(
                    &s.grad,
                    &self.sensitivity.mean,
                    false,
                )),
                _ => None,
            },
        });
        let dvd = match round.embedding() {
            Some(push) => Some(Dvd::new(
                push.clone(),
                self.nets.shape.obs,
                self.nets.dtype,
            )?),
            None => None,
        };
        Ok(Terms {
            diversity,
            guide: round.imitation(),
            dvd,
        })
    }

    /// Stores one vector step and takes the gradient steps it pays for once
    /// `learning_starts` env steps are stored; the last update's losses
    /// when it learned (`actor`: the last actor step's).
    fn learn_from(&mut self, step: &Step, terms: &Terms) -> Result<Option<Losses>> {
        let cut_is_terminal = !self.cfg.bootstrap_truncated;
        self.buffer
            .push_step(step, cut_is_terminal)
            .map_err(candle_core::Error::Msg)?;
        for s in step.sensitivity.iter().flatten() {
            self.sensitivity.push(s);
        }
        self.env_steps += step.envs as u64;
        if self.env_steps < self.cfg.learning_starts as u64 {
            return Ok(None);
        }
        self.owed_updates += step.envs as f64 * self.cfg.gradient_steps;
        let mut last = None;
        while self.owed_updates >= 1.0 {
            self.owed_updates -= 1.0;
            last = Some(self.update(terms)?);
        }
        let Some(mut losses) = last else {
            return Ok(None);
        };
        match losses.get("actor") {
            Some(actor) => self.last_actor = actor,
            // Before the first (delayed) actor step there is no actor loss
            // to report; a NaN here would read as divergence.
            None if !self.last_actor.is_nan() => losses.0.push(("actor", self.last_actor)),
            None => {}
        }
        Ok(Some(losses))
    }

    /// One update on a mini-batch drawn for this update's index.
    fn update(&mut self, terms: &Terms) -> Result<Losses> {
        let index = self.opt.critic.t;
        let mut rng = rng_for(self.seed, &[UPDATE_STREAM, AGENT_SLOT, index]);
        let batch = self.buffer.sample(self.cfg.batch_size, &mut rng)?;
        update::update(
            &self.nets,
            &mut self.opt,
            &self.hyper,
            &batch,
            &mut rng,
            terms,
        )
    }

    /// Training actions for `n` states (`obs` row-major): uniform in the
    /// bounds during `learning_starts`, then π(s) plus Gaussian noise
    /// (σ · half range) clamped to the bounds.
    fn explore(&self, obs: &[f32], n: usize) -> Result<Vec<Action>> {
        let (lo, hi) = (&self.nets.shape.low, &self.nets.shape.high);
        let width = lo.len();
        let mut rng = rng_for(self.seed, &[ACT_STREAM, AGENT_SLOT, self.env_steps]);
        let flat: Vec<f64> = if self.env_steps < self.cfg.learning_starts as u64 {
            (0..n * width)
                .map(|k| {
                    let i = k % width;
                    lo[i] + (hi[i] - lo[i]) * unit_f32(&mut rng) as f64
                })
                .collect()
        } else {
            let mean = policy_actions(&self.nets, obs, n)?;
            mean.iter()
                .enumerate()
                .map(|(k, &m)| {
                    let i = k % width;
                    let half = (hi[i] - lo[i]) / 2.0;
                    let z = normal(&mut rng);
                    (m as f64 + self.exploration_noise * half * z).clamp(lo[i], hi[i])
                })
                .collect()
        };
        Ok(flat
            .chunks(width)
            .map(|a| Action::Continuous(a.to_vec()))
            .collect())
    }
}

/// π(s) on `n` observations (row-major), `n × A` row-major.
fn policy_actions(nets: &Td3Nets, obs: &[f32], n: usize) -> Result<Vec<f32>> {
    let x = Tensor::from_vec(obs.to_vec(), (n, nets.shape.obs), &Device::Cpu)?;
    nets.act(&x.to_dtype(nets.dtype)?)?
        .to_dtype(DType::F32)?
        .flatten_all()?
        .to_vec1()
}

/// The deterministic actor's actions on `n` observations; TD3 has no
/// stochastic policy, so greedy or not they are the same.
fn deterministic_actions(nets: &Td3Nets, obs: &[f32], n: usize) -> Result<Vec<Action>> {
    let flat = policy_actions(nets, obs, n)?;
    Ok(flat
        .chunks(nets.shape.act())
        .map(|a| Action::Continuous(a.iter().map(|&x| x as f64).collect()))
        .collect())
}

/// A frozen deterministic actor (guidance, `qsd rollout --policy`).
pub struct Td3Policy {
    pub nets: Td3Nets,
}

impl Td3Policy {
    /// A copy of `nets`' current values.
    pub fn copy_of(nets: &Td3Nets) -> Result<Td3Policy> {
        // The weights drawn here are all overwritten by the copy.
        let copy = Td3Nets::new(&nets.shape, nets.dtype, &mut rng_for(0, &[]))?;
        copy.load(&nets.named_tensors().into_iter().collect())?;
        Ok(Td3Policy { nets: copy })
    }
}

impl Actor for Td3Policy {
    fn act(&self, obs: &[f32], n: usize, _: &mut ChaCha8Rng, _: bool) -> Result<Vec<Action>> {
        deterministic_actions(&self.nets, obs, n)
    }

    fn guide_targets(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        policy_actions(&self.nets, obs, n)
    }
}

impl Actor for Td3 {
    fn act(&self, obs: &[f32], n: usize, _: &mut ChaCha8Rng, _: bool) -> Result<Vec<Action>> {
        deterministic_actions(&self.nets, obs, n)
    }

    fn guide_targets(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        policy_actions(&self.nets, obs, n)
    }
}

impl Backbone for Td3 {
    fn round_steps(&self) -> usize {
        self.cfg.round_steps
    }

    fn act(&mut self, obs: &[f32], _: &[f32], n: usize, _: &mut ChaCha8Rng) -> Result<Vec<Action>> {
        self.explore(obs, n)
    }

    fn observe(
        &mut self,
        step: &Step,
        round: &Round<'_>,
        _: &mut ChaCha8Rng,
    ) -> Result<Option<Losses>> {
        let terms = self.terms(round)?;
        self.learn_from(step, &terms)
    }

    fn actor(&self) -> &dyn Actor {
        self
    }

    fn snapshot(&self) -> Result<Box<dyn Actor>> {
        Ok(Box::new(Td3Policy::copy_of(&self.nets)?))
    }

    fn parameters(&self) -> Vec<(String, Tensor)> {
        self.nets.named_tensors()
    }

    fn optimizer_state(&self) -> OptimizerState {
        let mut s = self.opt.actor.state(ACTOR_OPT);
        s.extend(self.opt.critic.state(CRITIC_OPT));
        s.counters.insert(ENV_STEPS.into(), self.env_steps as f64);
        s.counters.insert(OWED_UPDATES.into(), self.owed_updates);
        s.counters.insert(LAST_ACTOR.into(), self.last_actor);
        self.sensitivity.save_counters(&mut s.counters);
        s
    }

    fn load(
        &mut self,
        params: &HashMap<String, Tensor>,
        opt: Option<&OptimizerState>,
    ) -> std::result::Result<(), String> {
        // Counters first: a state without them (a resume state of an
        // earlier qsd, which kept them among the optimizer steps) is
        // refused before anything is loaded.
        let counters = match opt {
            Some(s) => Some((counter(s, ENV_STEPS)?, counter(s, OWED_UPDATES)?)),
            None => None,
        };
        self.nets.load(params).map_err(|e| e.to_string())?;
        let (Some(s), Some((env_steps, owed))) = (opt, counters) else {
            return Ok(());
        };
        self.opt.actor.load_state(ACTOR_OPT, s)?;
        self.opt.critic.load_state(CRITIC_OPT, s)?;
        self.env_steps = env_steps as u64;
        self.owed_updates = owed;
        if let Some(&last) = s.counters.get(LAST_ACTOR) {
            self.last_actor = last;
        }
        self.sensitivity = RunningSensitivity::from_counters(sensitivity::WINDOW, &s.counters);
        Ok(())
    }

    /// PBT: the learning rate (both optimizers) and the exploration noise.
    fn hyper(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("learning_rate", self.opt.actor.lr),
            ("exploration_noise", self.exploration_noise),
        ]
    }

    fn set_hyper(&mut self, name: &str, value: f64) -> std::result::Result<(), String> {
        match name {
            "learning_rate" => {
                self.opt.actor.lr = value;
                self.opt.critic.lr = value;
            }
            "exploration_noise" => self.exploration_noise = value,
            other => return Err(format!("TD3 has no hyperparameter `{other}`")),
        }
        Ok(())
    }

    fn embed(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        policy_actions(&self.nets, obs, n)
    }

    fn divergence_hint(&self) -> &'static str {
        "lower `td3.learning_rate` or `lambda.lambda0`, or scale the rewards"
    }

    fn save_experience(&self, prefix: &Path) -> std::result::Result<Vec<PathBuf>, String> {
        let path = replay_path(prefix);
        replay::io::save(&path, &self.buffer).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(vec![path])
    }

    fn load_experience(&mut self, prefix: &Path) -> std::result::Result<(), String> {
        let b = &self.buffer;
        self.buffer = replay::io::load(&replay_path(prefix), b.widths(), b.capacity())?;
        Ok(())
    }
}

/// The counter `name` of `s`, or why a state without it is refused.
fn counter(s: &OptimizerState, name: &str) -> std::result::Result<f64, String> {
    s.counter(name).map_err(|e| {
        format!(
            "{e} (TD3 keeps its env steps and owed updates there; a resume state written \
             by an earlier qsd lacks them and cannot be resumed: start the run again in \
             another directory, this one's archive and checkpoints stay readable)"
        )
    })
}

/// The replay buffer's file for the resume point `prefix` (`RUN/state/exp-K-aJ`).
fn replay_path(prefix: &Path) -> PathBuf {
    let mut name = prefix.as_os_str().to_owned();
    name.push(".replay.safetensors");
    name.into()
}

#[cfg(test)]
mod agent_tests;
#[cfg(test)]
mod learning_tests;
#[cfg(test)]
mod update_tests;
