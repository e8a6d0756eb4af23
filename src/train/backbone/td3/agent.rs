//! One TD3 agent of the population: its learner (networks, optimizers),
//! its replay buffer, exploration, and the schedule of gradient steps.
//!
//! Every random draw comes from a stream named by the run seed, the agent
//! and a counter (env steps for actions, updates for mini-batches and
//! smoothing noise), so a run is reproducible and a resume needs only the
//! counters, not an RNG state.

use super::config::Td3Config;
use super::nets::{Shape, Td3Nets};
use super::replay::{ReplayBuffer, Transition, Widths};
use super::update::{Guide, Learner, Losses, Signal};
use crate::train::nn::{normal, rng_for, unit_f32, Result};
use candle_core::{DType, Device, Tensor};

/// Stream labels for [`rng_for`].
const ACT_STREAM: u64 = 0x7d3_0001;
const UPDATE_STREAM: u64 = 0x7d3_0002;

/// A teacher's actions for `n` states (row-major observations → `n × A`).
pub type TeacherFn<'a> = dyn Fn(&[f32], usize) -> Result<Vec<f32>> + 'a;

/// Guidance for a round: the teacher's actions for `n` states (row-major
/// observations → `n × A`), and the weight of the pull toward them.
pub struct Teacher<'a> {
    pub coef: f64,
    pub actions: &'a TeacherFn<'a>,
}

pub struct Td3Agent {
    pub learner: Learner,
    pub buffer: ReplayBuffer,
    pub cfg: Td3Config,
    /// σ of the exploration noise (PBT perturbs it, with the learning rate).
    pub exploration_noise: f64,
    /// Env steps this agent has taken (each env of a vector step counts).
    pub steps: u64,
    /// Gradient steps owed by `gradient_steps` × env steps, not yet taken.
    owed: f64,
    seed: u64,
    index: u64,
}

impl Td3Agent {
    pub fn new(shape: &Shape, cfg: &Td3Config, seed: u64, index: u64) -> Result<Td3Agent> {
        let mut rng = rng_for(seed, &[0x7d3_0000, index]);
        let nets = Td3Nets::new(shape, DType::F32, &mut rng)?;
        let learner = Learner::new(nets, cfg.hyper(), cfg.learning_rate, cfg.adam_eps)?;
        let widths = Widths {
            obs: shape.obs,
            feats: shape.feats,
            act: shape.act(),
            bd: shape.bd,
        };
        Ok(Td3Agent {
            learner,
            buffer: ReplayBuffer::new(widths, cfg.buffer_size),
            cfg: cfg.clone(),
            exploration_noise: cfg.exploration_noise,
            steps: 0,
            owed: 0.0,
            seed,
            index,
        })
    }

    pub fn shape(&self) -> &Shape {
        &self.learner.nets.shape
    }

    /// Actions for `n` states (`obs` row-major), row-major `n × A`: uniform
    /// in the bounds during `learning_starts`, then π(s) plus Gaussian noise
    /// (σ · half range) clamped to the bounds; `greedy`: π(s) alone.
    pub fn act(&self, obs: &[f32], n: usize, greedy: bool) -> Result<Vec<f64>> {
        let shape = self.shape();
        let mut rng = rng_for(self.seed, &[ACT_STREAM, self.index, self.steps]);
        if !greedy && self.steps < self.cfg.learning_starts as u64 {
            let (lo, hi) = (&shape.low, &shape.high);
            return Ok((0..n * lo.len())
                .map(|k| {
                    let i = k % lo.len();
                    lo[i] + (hi[i] - lo[i]) * unit_f32(&mut rng) as f64
                })
                .collect());
        }
        let x = Tensor::from_vec(obs.to_vec(), (n, shape.obs), &Device::Cpu)?;
        let mean = self.learner.nets.act(&x)?.flatten_all()?.to_vec1::<f32>()?;
        Ok(mean
            .iter()
            .enumerate()
            .map(|(k, &m)| {
                let i = k % shape.low.len();
                let half = (shape.high[i] - shape.low[i]) / 2.0;
                let z = if greedy { 0.0 } else { normal(&mut rng) };
                (m as f64 + self.exploration_noise * half * z).clamp(shape.low[i], shape.high[i])
            })
            .collect())
    }

    /// Stores one vector step's transitions and takes the gradient steps
    /// they pay for once `learning_starts` env steps are stored; returns the
    /// last update's losses when it learned.
    pub fn observe(
        &mut self,
        step: &[Transition],
        signal: Signal,
        guide: Option<&Teacher>,
    ) -> Result<Option<Losses>> {
        for t in step {
            let mut t = *t;
            // A cut treated as terminal stops Q_R's bootstrap there.
            t.terminated |= t.ended && !self.cfg.bootstrap_truncated;
            self.buffer.push(&t).map_err(candle_core::Error::Msg)?;
        }
        self.steps += step.len() as u64;
        if self.steps < self.cfg.learning_starts as u64 {
            return Ok(None);
        }
        self.owed += step.len() as f64 * self.cfg.gradient_steps;
        let mut last = None;
        while self.owed >= 1.0 {
            self.owed -= 1.0;
            last = Some(self.learn(signal, guide)?);
        }
        Ok(last)
    }

    /// One update on a mini-batch drawn for this update's index.
    fn learn(&mut self, signal: Signal, teacher: Option<&Teacher>) -> Result<Losses> {
        let mut rng = rng_for(
            self.seed,
            &[UPDATE_STREAM, self.index, self.learner.updates],
        );
        let batch = self.buffer.sample(self.cfg.batch_size, &mut rng)?;
        let guide = match teacher {
            Some(t) => {
                let n = batch.obs.dim(0)?;
                let obs = batch.obs.flatten_all()?.to_vec1::<f32>()?;
                let actions = (t.actions)(&obs, n)?;
                let targets = Tensor::from_vec(actions, batch.action.shape(), &Device::Cpu)?;
                Some(Guide {
                    targets,
                    coef: t.coef,
                })
            }
            None => None,
        };
        self.learner
            .update(&batch, &mut rng, signal, guide.as_ref())
    }

    /// The counters a resume restores (with the parameters, the optimizer
    /// state and the buffer).
    pub fn counters(&self) -> (u64, f64) {
        (self.steps, self.owed)
    }

    pub fn set_counters(&mut self, steps: u64, owed: f64) {
        self.steps = steps;
        self.owed = owed;
    }

    /// PBT: the learning rate and the exploration noise.
    pub fn hyper(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("learning_rate", self.learner.actor_opt.adam.lr),
            ("exploration_noise", self.exploration_noise),
        ]
    }

    pub fn set_hyper(&mut self, name: &str, v: f64) -> std::result::Result<(), String> {
        match name {
            "learning_rate" => {
                self.learner.actor_opt.adam.lr = v;
                self.learner.critic_opt.adam.lr = v;
            }
            "exploration_noise" => self.exploration_noise = v,
            other => return Err(format!("TD3 has no hyperparameter `{other}`")),
        }
        Ok(())
    }

    /// PBT's exploit: `src`'s actor, critics, Q_B, their targets and both
    /// optimizers' state, by name, and its perturbable hyperparameters;
    /// the replay buffer and the counters stay this agent's own.
    pub fn copy_from(&mut self, src: &Td3Agent) -> Result<()> {
        let tensors = src.learner.nets.named_tensors().into_iter().collect();
        self.learner.nets.load(&tensors)?;
        self.learner
            .actor_opt
            .load_state(&src.learner.actor_opt.state()?)?;
        self.learner
            .critic_opt
            .load_state(&src.learner.critic_opt.state()?)?;
        self.learner.updates = src.learner.updates;
        for (name, v) in src.hyper() {
            self.set_hyper(name, v).map_err(candle_core::Error::Msg)?;
        }
        Ok(())
    }
}
