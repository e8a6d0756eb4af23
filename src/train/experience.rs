//! Backbone-neutral experience: an agent's envs with one streaming BD
//! encoder each ([`Envs`]), stepped one vector step at a time into a
//! [`Step`] that any backbone can learn from.

use super::rows::RowLayout;
use super::sensitivity::{ActionSensitivity, StepEffects};
use crate::compile::{Encoder, EncoderState, EvalError};
use crate::env::{Action, EnvBatch, EnvError, StateReader, StateWriter};
use std::time::Instant;

/// One vector step of an agent's envs (`envs` of them, rows in env order).
#[derive(Debug, Clone, Default)]
pub struct Step {
    pub envs: usize,
    /// The observations the actions were chosen in, `envs × obs`.
    pub obs: Vec<f32>,
    /// Their encoder features (the sufficient statistics of the episode so
    /// far, before this step), `envs × feats`.
    pub feats: Vec<f32>,
    /// The actions as the envs received them.
    pub actions: Vec<Action>,
    /// The env's rewards, as reported.
    pub rewards: Vec<f64>,
    /// The episode reached a terminal state: nothing follows it.
    pub terminated: Vec<bool>,
    /// The episode was cut (time limit) in a non-terminal state.
    pub truncated: Vec<bool>,
    /// The successor state and its features; where the episode ended, its
    /// last observation and the features after its last step (the envs
    /// themselves have been reset for the next step).
    pub next_obs: Vec<f32>,
    pub next_feats: Vec<f32>,
    /// The episode's final BD where it ended at this step.
    pub final_bd: Vec<Option<Vec<f64>>>,
    /// With dense BD credit ([`Envs::with_dense_bd`]), per env the change of
    /// the BD value so far over this step (`L` values; they sum to the final
    /// BD over an episode); empty otherwise.
    pub bd_reward: Vec<Vec<f64>>,
    /// With the BDs' action sensitivity ([`Envs::with_action_sensitivity`]),
    /// per env the episode's `S` (`L × A`, [`crate::train::sensitivity`])
    /// where it ended at this step; empty otherwise.
    pub sensitivity: Vec<Option<Vec<f64>>>,
    /// With per-step action effects ([`Envs::with_step_effects`]), per env
    /// this step's effect `x` (`L × A`, [`crate::train::sensitivity::step`]);
    /// empty otherwise.
    pub action_effect: Vec<Vec<f64>>,
}

impl Step {
    /// The episode ended here (terminated or truncated).
    pub fn done(&self, k: usize) -> bool {
        self.terminated[k] || self.truncated[k]
    }
}

/// A finished training episode.
#[derive(Debug, Clone)]
pub struct Episode {
    pub ret: f64,
    pub bd: Vec<f64>,
}

/// Seconds spent per phase (summed over agents), for `metrics.jsonl` and the benchmark.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Timing {
    pub env: f64,
    pub inference: f64,
    pub encoder: f64,
    pub learn: f64,
}

impl Timing {
    pub fn add(&mut self, o: &Timing) {
        self.env += o.env;
        self.inference += o.inference;
        self.encoder += o.encoder;
        self.learn += o.learn;
    }
}

/// Why stepping stopped.
#[derive(Debug)]
pub enum ActorError {
    Env(String),
    /// A BD was not finite (or selected no step) on a training episode.
    Bd(EvalError),
}

/// The owner and layout of [`Envs::save_state`]'s blob.
const STATE_OWNER: &str = "qsd/experience";
const STATE_VERSION: u32 = 1;

/// An agent's envs mid-episode, each with its encoder. The envs are one
/// [`EnvBatch`], stepped in one call per vector step (one crossing into
/// Python for an env made there, not one per env).
pub struct Envs {
    envs: Box<dyn EnvBatch>,
    encoders: Vec<Encoder>,
    /// The current observations (as the envs gave them, for the step rows).
    obs: Vec<Vec<f64>>,
    returns: Vec<f64>,
    /// The current observations and features as the networks read them.
    obs_f32: Vec<f32>,
    feats: Vec<f32>,
    row: Vec<f64>,
    feat: Vec<f32>,
    /// Dense BD credit: per env the BD value so far after the last step
    /// where it was defined (0 before), `None` when not asked for.
    bd_so_far: Option<Vec<Vec<f64>>>,
    /// The BDs' exact action sensitivity, when asked for.
    sensitivity: Option<ActionSensitivity>,
    /// Each step's action effect, when asked for.
    step_effects: Option<StepEffects>,
}

impl Envs {
    /// Resets env `k` with `seeds[k]` and every encoder.
    pub fn new(
        envs: Box<dyn EnvBatch>,
        encoder: &Encoder,
        seeds: &[u64],
    ) -> Result<Envs, ActorError> {
        let mut envs = envs;
        let obs = envs
            .reset(seeds)
            .map_err(|e| ActorError::Env(e.to_string()))?;
        let n = envs.len();
        let mut encoders = vec![encoder.clone(); n];
        for e in &mut encoders {
            e.reset();
        }
        let mut out = Envs {
            envs,
            encoders,
            obs,
            returns: vec![0.0; n],
            obs_f32: Vec::new(),
            feats: Vec::new(),
            row: vec![0.0; encoder.row_width()],
            feat: vec![0.0; encoder.num_features()],
            bd_so_far: None,
            sensitivity: None,
            step_effects: None,
        };
        let (mut obs, mut feats) = (Vec::new(), Vec::new());
        for k in 0..n {
            out.append_state(k, &mut obs, &mut feats);
        }
        (out.obs_f32, out.feats) = (obs, feats);
        Ok(out)
    }

    /// Reports each step's BD reward (`Step::bd_reward`; `bd_estimator.credit:
    /// dense`), which costs one evaluation of the BDs so far per env step.
    pub fn with_dense_bd(mut self) -> Envs {
        let l = self
            .encoders
            .first()
            .map_or(0, |e| e.program().entry_names().len());
        self.bd_so_far = Some(vec![vec![0.0; l]; self.len()]);
        self
    }

    /// Reports each episode's action sensitivity (`Step::sensitivity`;
    /// `bd_estimator.action_gradient`), which costs one more encoder
    /// update per action component per env step; an error where the env's
    /// action is not continuous.
    pub fn with_action_sensitivity(
        mut self,
        schema: &crate::schema::Schema,
        encoder: &Encoder,
    ) -> Result<Envs, String> {
        self.sensitivity = Some(ActionSensitivity::new(schema, encoder, self.len())?);
        Ok(self)
    }

    /// Reports each step's action effect (`Step::action_effect`;
    /// `ppo.action_effect: step`), which costs one encoder copy, update and
    /// BD evaluation per action (component) per env step; an error where
    /// the env has no action stream the BDs can be sensitive to.
    pub fn with_step_effects(
        mut self,
        schema: &crate::schema::Schema,
        encoder: &Encoder,
    ) -> Result<Envs, String> {
        self.step_effects = Some(StepEffects::new(schema, encoder)?);
        Ok(self)
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Env `k`'s BD reward for the step just folded, and its new BD so far:
    /// the change of the encoder's value (unchanged where it is not defined
    /// yet, e.g. a `mean` that selected no step); after the last step the
    /// final BD itself, so the rewards telescope to it.
    fn bd_reward(&mut self, k: usize, last: Option<&[f64]>) -> Vec<f64> {
        let Some(so_far) = self.bd_so_far.as_mut() else {
            return Vec::new();
        };
        let now = match last {
            Some(b) => Some(b.to_vec()),
            None => self.encoders[k].bd_so_far().ok().map(<[f64]>::to_vec),
        };
        let prev = &mut so_far[k];
        let Some(now) = now else {
            return vec![0.0; prev.len()];
        };
        let reward = now.iter().zip(prev.iter()).map(|(a, b)| a - b).collect();
        *prev = match last {
            Some(_) => vec![0.0; now.len()],
            None => now,
        };
        reward
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The current observations, `len() × obs`, row-major.
    pub fn obs(&self) -> &[f32] {
        &self.obs_f32
    }

    /// The current encoder features, `len() × feats`.
    pub fn feats(&self) -> &[f32] {
        &self.feats
    }

    /// Every env's episode so far, for an exact resume: the envs' own
    /// states ([`EnvBatch::save_states`]), and per env its encoder's state,
    /// its current observation, its partial return and (dense BD credit)
    /// its BD so far. `None` when the envs cannot save their state (envs
    /// made in Python).
    pub fn save_state(&self) -> Option<Vec<u8>> {
        let states = self.envs.save_states()?;
        let mut w = StateWriter::new(STATE_OWNER, STATE_VERSION);
        w.usize(states.len());
        for (k, s) in states.iter().enumerate() {
            let enc = self.encoders[k].save_state();
            w.bytes(s).usize(enc.steps).f64s(&enc.acc).f64s(&enc.arena);
            w.f64s(&self.obs[k]).f64(self.returns[k]);
            w.f64s(self.bd_so_far.as_ref().map_or(&[][..], |b| &b[k][..]));
            if let Some(sens) = &self.sensitivity {
                sens.save(k, &mut w);
            }
        }
        Some(w.finish())
    }

    /// Puts back [`Envs::save_state`]: checked whole (the envs', the
    /// encoders' layouts, the observation widths) before anything changes.
    pub fn load_state(&mut self, blob: &[u8]) -> Result<(), EnvError> {
        let mut r = StateReader::open(blob, STATE_OWNER, STATE_VERSION)?;
        let n = self.envs.len();
        r.expect_usize("envs", n)?;
        let (mut states, mut encoders) = (Vec::with_capacity(n), self.encoders.clone());
        let (mut obs, mut returns) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut so_far = self.bd_so_far.clone();
        let mut sensitivity = self.sensitivity.clone();
        for (k, enc) in encoders.iter_mut().enumerate() {
            states.push(r.bytes()?.to_vec());
            let s = EncoderState {
                steps: r.usize()?,
                acc: r.f64s()?,
                arena: r.f64s()?,
            };
            enc.load_state(&s)
                .map_err(|e| r.invalid(format!("for env {k} {e}")))?;
            let o = r.f64s()?;
            r.expect("an observation width", o.len(), self.obs[k].len())?;
            obs.push(o);
            returns.push(r.f64()?);
            let b = r.f64s()?;
            match so_far.as_mut() {
                Some(dense) => {
                    r.expect(
                        "a BD-so-far width (dense BD credit)",
                        b.len(),
                        dense[k].len(),
                    )?;
                    dense[k] = b;
                }
                None => r.expect("a BD-so-far width (no dense BD credit)", b.len(), 0)?,
            }
            if let Some(sens) = sensitivity.as_mut() {
                sens.load(k, &mut r)?;
            }
        }
        r.finish()?;
        self.envs.load_states(&states)?;
        (self.encoders, self.obs, self.returns) = (encoders, obs, returns);
        self.bd_so_far = so_far;
        self.sensitivity = sensitivity;
        let (mut obs, mut feats) = (Vec::new(), Vec::new());
        for k in 0..n {
            self.append_state(k, &mut obs, &mut feats);
        }
        (self.obs_f32, self.feats) = (obs, feats);
        Ok(())
    }

    /// Appends env `k`'s observation and encoder features to `obs`, `feats`.
    fn append_state(&mut self, k: usize, obs: &mut Vec<f32>, feats: &mut Vec<f32>) {
        self.encoders[k].features(&mut self.feat);
        obs.extend(self.obs[k].iter().map(|&x| x as f32));
        feats.extend_from_slice(&self.feat);
    }

    /// Writes env `k`'s state over its row of the current state.
    fn overwrite_state(&mut self, k: usize) {
        self.encoders[k].features(&mut self.feat);
        let (ow, fw) = (self.obs[k].len(), self.feat.len());
        for (d, &x) in self.obs_f32[k * ow..(k + 1) * ow]
            .iter_mut()
            .zip(&self.obs[k])
        {
            *d = x as f32;
        }
        self.feats[k * fw..(k + 1) * fw].copy_from_slice(&self.feat);
    }

    /// Steps every env with its action: fills the step rows, updates the
    /// encoders, finalizes the BD of each episode that ends and resets its
    /// env. Returns the step and the episodes that finished in it.
    pub fn step(
        &mut self,
        actions: Vec<Action>,
        layout: &RowLayout,
        timing: &mut Timing,
    ) -> Result<(Step, Vec<Episode>), ActorError> {
        let n = self.envs.len();
        let mut step = Step {
            envs: n,
            obs: std::mem::take(&mut self.obs_f32),
            feats: std::mem::take(&mut self.feats),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            final_bd: Vec::with_capacity(n),
            sensitivity: Vec::new(),
            ..Step::default()
        };
        let mut episodes = Vec::new();
        let (mut next_obs, mut next_feats) = (Vec::new(), Vec::new());
        let s0 = Instant::now();
        let outs = self
            .envs
            .step(&actions)
            .map_err(|x| ActorError::Env(x.to_string()))?;
        let s1 = Instant::now();
        timing.env += (s1 - s0).as_secs_f64();
        for (k, (action, out)) in actions.iter().zip(outs).enumerate() {
            let (out, reset_obs) = (out.step, out.reset_obs);
            layout
                .fill(&mut self.row, action, &self.obs[k], &out)
                .map_err(ActorError::Env)?;
            match self.step_effects.as_mut() {
                Some(fx) => step
                    .action_effect
                    .push(fx.fold(&mut self.encoders[k], &self.row)),
                None => self.encoders[k].update(&self.row),
            }
            if let Some(sens) = self.sensitivity.as_mut() {
                sens.update(k, &self.row);
            }
            self.returns[k] += out.reward;
            self.obs[k] = out.obs;
            self.append_state(k, &mut next_obs, &mut next_feats);
            step.rewards.push(out.reward);
            step.terminated.push(out.terminated);
            step.truncated.push(out.truncated);
            match (out.terminated || out.truncated, reset_obs) {
                (true, Some(first)) => {
                    let bd = self.encoders[k].finalize().map_err(ActorError::Bd)?;
                    if let Some(sens) = self.sensitivity.as_mut() {
                        let steps = self.encoders[k].steps();
                        step.sensitivity.push(Some(sens.finish(k, &bd, steps)));
                    }
                    episodes.push(Episode {
                        ret: self.returns[k],
                        bd: bd.clone(),
                    });
                    let reward = self.bd_reward(k, Some(&bd));
                    step.bd_reward.push(reward);
                    step.final_bd.push(Some(bd));
                    self.returns[k] = 0.0;
                    self.encoders[k].reset();
                    self.obs[k] = first;
                }
                (false, None) => {
                    if self.sensitivity.is_some() {
                        step.sensitivity.push(None);
                    }
                    let reward = self.bd_reward(k, None);
                    step.bd_reward.push(reward);
                    step.final_bd.push(None);
                }
                (ended, _) => {
                    return Err(ActorError::Env(format!(
                        "env {k} of the batch {} (a bug in the env batch)",
                        match ended {
                            true => "ended its episode but was not reset",
                            false => "was reset without ending its episode",
                        }
                    )))
                }
            }
        }
        timing.encoder += s1.elapsed().as_secs_f64();
        // The next step starts from the successors, except where an episode
        // ended: there from the reset.
        self.obs_f32.clone_from(&next_obs);
        self.feats.clone_from(&next_feats);
        for k in 0..n {
            if step.final_bd[k].is_some() {
                self.overwrite_state(k);
            }
        }
        step.actions = actions;
        step.next_obs = next_obs;
        step.next_feats = next_feats;
        Ok((step, episodes))
    }
}
