//! QD-PG's shared learner: ONE replay buffer filled by every archive
//! policy's play, and two TD3 critics trained on it — the quality critic
//! on the env's reward, the diversity critic on the novelty of each
//! state's descriptor against the archive of state descriptors — each with
//! its greedy actor, whose target gives the TD targets (PGA-ME's and
//! QDax's structure). Both are TD3's own pieces: [`Td3Nets`], its
//! [`Optimizers`] and its [`update`], one call per critic step; an
//! offspring is its parent's actor moved along one critic by TD3's actor
//! loss ([`actor_loss`] on a [`Td3Nets::with_actor`] view).

use super::descriptors::Descriptors;
use crate::seeded::{rng_for, stream};
use crate::train::backbone::td3::nets::{Shape, Td3Nets};
use crate::train::backbone::td3::update::{actor_loss, update, Hyper, Optimizers, Terms};
use crate::train::backbone::td3::Td3Config;
use crate::train::backbone::{Dims, Losses};
use crate::train::config::QdPgConfig;
use crate::train::experience::Step;
use crate::train::nn::{Adam, Result};
use crate::train::replay::{Batch, ReplayBuffer, Widths};
use candle_core::{DType, Device, Tensor};
use rand::rngs::ChaCha8Rng;
use std::collections::HashMap;

/// A policy's actor, its tensors by name (`actor.*`).
pub type Params = HashMap<String, Tensor>;

/// Which critic an offspring is moved along.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Along {
    Quality,
    Diversity,
}

/// A critic pair, its targets and its greedy actor, with their optimizers.
pub struct Critic {
    pub nets: Td3Nets,
    pub opt: Optimizers,
}

pub struct Learner {
    pub quality: Critic,
    pub diversity: Critic,
    pub buffer: ReplayBuffer,
    pub descriptors: Descriptors,
    hyper: Hyper,
    batch: usize,
    adam_eps: f64,
    neighbours: usize,
    cut_is_terminal: bool,
    seed: u64,
    /// Critic steps taken (each critic's), naming each step's stream.
    pub steps: u64,
}

impl Learner {
    pub fn new(td3: &Td3Config, s: &QdPgConfig, dims: &Dims, seed: u64) -> Result<Learner> {
        let shape = Shape::of(dims, &td3.hidden)?;
        let mut rng = rng_for(seed, &[stream::QD_PG_INIT]);
        let mut critic = || -> Result<Critic> {
            let nets = Td3Nets::new(&shape, DType::F32, &mut rng)?;
            let opt = Optimizers::new(&nets, td3.learning_rate, td3.adam_eps)?;
            Ok(Critic { nets, opt })
        };
        let (quality, diversity) = (critic()?, critic()?);
        let widths = Widths {
            obs: shape.obs,
            feats: shape.feats,
            act: shape.act(),
            bd: shape.bd,
        };
        // QD-PG's policy gradient is TD3's as written (no term scaling).
        let hyper = Hyper {
            normalize: false,
            ..td3.hyper(false)
        };
        Ok(Learner {
            quality,
            diversity,
            buffer: ReplayBuffer::new(widths, td3.buffer_size),
            descriptors: Descriptors::new(
                shape.act(),
                s.descriptor_capacity,
                s.descriptor_threshold,
            ),
            hyper,
            batch: td3.batch_size,
            adam_eps: td3.adam_eps,
            neighbours: s.novelty_neighbours,
            cut_is_terminal: !td3.bootstrap_truncated,
            seed,
            steps: 0,
        })
    }

    /// Stores one vector step of an archive policy's play: its transitions
    /// in the replay buffer, its states' descriptors (the actions taken,
    /// the paper's choice for MuJoCo) in the descriptor archive.
    pub fn observe(&mut self, step: &Step) -> std::result::Result<(), String> {
        self.buffer.push_step(step, self.cut_is_terminal)?;
        for a in &step.actions {
            if let crate::env::Action::Continuous(a) = a {
                let d: Vec<f32> = a.iter().map(|&x| x as f32).collect();
                self.descriptors.insert(&d);
            }
        }
        Ok(())
    }

    /// `b` with each transition's reward replaced by its diversity reward,
    /// the novelty of its descriptor (its action) against the archive as it
    /// is now.
    pub fn diversity_batch(&self, b: &Batch) -> Result<Batch> {
        let actions: Vec<Vec<f32>> = b.action.to_vec2()?;
        let r: Vec<f32> = actions
            .iter()
            .map(|a| self.descriptors.novelty(a, self.neighbours) as f32)
            .collect();
        let n = r.len();
        Ok(Batch {
            reward: Tensor::from_vec(r, (n, 1), &Device::Cpu)?,
            ..b.clone()
        })
    }

    /// `steps` critic steps of both critics (and their greedy actors every
    /// `policy_delay`), each on one mini-batch drawn for the step; the last
    /// step's losses, `quality.*` and `diversity.*`.
    pub fn train(&mut self, steps: usize) -> Result<Losses> {
        let mut out = Losses::default();
        if self.buffer.is_empty() {
            return Ok(out);
        }
        let none = Terms::default();
        for _ in 0..steps {
            let mut rng = rng_for(self.seed, &[stream::QD_PG_CRITIC, self.steps]);
            let b = self.buffer.sample(self.batch, &mut rng)?;
            let lq = update(
                &self.quality.nets,
                &mut self.quality.opt,
                &self.hyper,
                &b,
                &mut rng,
                &none,
            )?;
            let bd = self.diversity_batch(&b)?;
            let d = &mut self.diversity;
            let ld = update(&d.nets, &mut d.opt, &self.hyper, &bd, &mut rng, &none)?;
            self.steps += 1;
            out = Losses(Vec::new());
            for (k, v) in lq.0 {
                out.0.push((qualified("quality", k), v));
            }
            for (k, v) in ld.0 {
                out.0.push((qualified("diversity", k), v));
            }
        }
        Ok(out)
    }

    /// The offspring of `parent`: `steps` Adam steps (`lr`, fresh moments)
    /// of TD3's actor loss −Q(s, π(s)) along the critic `along` names, on
    /// mini-batches of the shared buffer drawn from `rng`.
    pub fn vary(
        &self,
        parent: &Params,
        along: Along,
        steps: usize,
        lr: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Params> {
        let critic = match along {
            Along::Quality => &self.quality,
            Along::Diversity => &self.diversity,
        };
        let view = critic.nets.with_actor(parent)?;
        let actor = view.params_of(&["actor"]);
        let mut adam = Adam::new(actor.clone(), lr, self.adam_eps)?;
        let none = Terms::default();
        for _ in 0..steps {
            if self.buffer.is_empty() {
                break;
            }
            let b = self.buffer.sample(self.batch, rng)?;
            let l = actor_loss(&view, &self.hyper, &b.obs, &b.feats, &none)?;
            adam.step(&l.loss, 0.0)?;
        }
        actor
            .into_iter()
            .map(|(n, v)| Ok((n, v.as_detached_tensor().copy()?)))
            .collect()
    }
}

/// A loss name under its critic's, as the metrics line shows it.
fn qualified(critic: &'static str, name: &'static str) -> &'static str {
    match (critic, name) {
        ("quality", "critic") => "quality_critic",
        ("quality", "actor") => "quality_actor",
        ("diversity", "critic") => "diversity_critic",
        ("diversity", "actor") => "diversity_actor",
        _ => name,
    }
}

/// The optimizers' names in a critic's saved state.
const CRITIC_OPT: &str = "critic";
const ACTOR_OPT: &str = "actor";

impl Critic {
    fn save(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) -> serde_json::Value {
        for (n, t) in self.nets.named_tensors() {
            out.push((format!("{prefix}{n}"), t));
        }
        let mut state = self.opt.critic.state(CRITIC_OPT);
        state.extend(self.opt.actor.state(ACTOR_OPT));
        for (n, t) in state.moments {
            out.push((format!("{prefix}opt.{n}"), t));
        }
        serde_json::json!(state.steps)
    }

    fn restore(
        &mut self,
        prefix: &str,
        tensors: &HashMap<String, Tensor>,
        steps: &serde_json::Value,
    ) -> std::result::Result<(), String> {
        let under = |p: &str| -> HashMap<String, Tensor> {
            tensors
                .iter()
                .filter_map(|(k, t)| k.strip_prefix(p).map(|n| (n.to_string(), t.clone())))
                .collect()
        };
        self.nets.load(&under(prefix)).map_err(|e| e.to_string())?;
        let state = crate::train::nn::OptimizerState {
            steps: serde_json::from_value(steps.clone()).map_err(|e| e.to_string())?,
            moments: under(&format!("{prefix}opt.")).into_iter().collect(),
            counters: Default::default(),
        };
        self.opt.critic.load_state(CRITIC_OPT, &state)?;
        self.opt.actor.load_state(ACTOR_OPT, &state)
    }
}

impl Learner {
    /// The resume point's part: tensors named under `prefix` (both critics
    /// with their targets, greedy actors and Adam moments; the replay
    /// buffer's columns; the state descriptors) and the scalars.
    pub fn save(&self, prefix: &str) -> Result<(Vec<(String, Tensor)>, serde_json::Value)> {
        let mut t = Vec::new();
        let q = self.quality.save(&format!("{prefix}quality."), &mut t);
        let d = self.diversity.save(&format!("{prefix}diversity."), &mut t);
        for (name, width, col) in self.buffer.columns() {
            // A zero-width column (no encoder features) has no values.
            if width > 0 && !col.is_empty() {
                let v = Tensor::from_vec(col.to_vec(), col.len(), &Device::Cpu)?;
                t.push((format!("{prefix}replay.{name}"), v));
            }
        }
        let (rows, next) = self.descriptors.save()?;
        if !self.descriptors.is_empty() {
            t.push((format!("{prefix}descriptors"), rows));
        }
        let scalars = serde_json::json!({
            "steps": self.steps, "quality": q, "diversity": d,
            "replay": {"cursor": self.buffer.cursor(), "pushed": self.buffer.pushed()},
            "descriptors_next": next,
        });
        Ok((t, scalars))
    }

    /// Puts back what [`Learner::save`] wrote.
    pub fn restore(
        &mut self,
        prefix: &str,
        tensors: &HashMap<String, Tensor>,
        scalars: &serde_json::Value,
    ) -> std::result::Result<(), String> {
        #[derive(serde::Deserialize)]
        struct Replay {
            cursor: usize,
            pushed: u64,
        }
        #[derive(serde::Deserialize)]
        struct State {
            steps: u64,
            quality: serde_json::Value,
            diversity: serde_json::Value,
            replay: Replay,
            descriptors_next: usize,
        }
        let st: State = serde_json::from_value(scalars.clone())
            .map_err(|e| format!("qd-pg's learner does not read back: {e}"))?;
        self.quality
            .restore(&format!("{prefix}quality."), tensors, &st.quality)?;
        self.diversity
            .restore(&format!("{prefix}diversity."), tensors, &st.diversity)?;
        let mut cols = Vec::new();
        for (name, _, _) in self.buffer.columns() {
            let v = match tensors.get(&format!("{prefix}replay.{name}")) {
                Some(t) => t.to_vec1::<f32>().map_err(|e| e.to_string())?,
                None => Vec::new(),
            };
            cols.push((name.to_string(), v));
        }
        let (w, cap) = (self.buffer.widths(), self.buffer.capacity());
        self.buffer = ReplayBuffer::from_columns(w, cap, st.replay.cursor, st.replay.pushed, cols)?;
        if let Some(rows) = tensors.get(&format!("{prefix}descriptors")) {
            self.descriptors.restore(rows, st.descriptors_next)?;
        }
        self.steps = st.steps;
        Ok(())
    }
}
