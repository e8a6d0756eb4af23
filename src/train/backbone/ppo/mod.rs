//! The PPO backbone: one agent's policy, value and BD estimator V_B
//! ([`agent::Agent`]), its rollout, and the update when the rollout is full.

pub mod agent;
pub mod config;
pub mod diagnostics;
pub mod exact;
pub mod nets;
pub mod returns;
pub mod rollout;

use super::{Actor, Backbone, Dims, Losses, OptimizerState, Round};
use crate::env::Action;
use crate::train::config::{BdCredit, RewardShaping, TrainConfig};
use crate::train::experience::Step;
use crate::train::nn::Result;
use crate::train::sensitivity::{self, RunningSensitivity};
use agent::{ActValues, Agent, GuideTargets, PpoParams, Rollout};
use candle_core::Tensor;
use rand::rngs::ChaCha8Rng;
use returns::shape_log;
use std::collections::HashMap;

/// One agent's PPO: networks, optimizer, and the rollout being collected.
pub struct Ppo {
    pub agent: Agent,
    pub params: PpoParams,
    rollout: Rollout,
    envs: usize,
    /// The running mean of its episodes' action sensitivity `S`
    /// (`ppo.action_gradient: exact | both`; empty otherwise).
    sensitivity: RunningSensitivity,
}

impl Ppo {
    pub fn new(cfg: &TrainConfig, dims: Dims, envs: usize, rng: &mut ChaCha8Rng) -> Result<Ppo> {
        Ok(Ppo {
            agent: Agent::new(nets::AgentShape::new(dims, cfg), &cfg.ppo, rng)?,
            params: PpoParams {
                ppo: cfg.ppo.clone(),
                bd: cfg.bd_estimator.clone(),
                normalize_diversity: cfg.lambda.normalize_diversity,
            },
            rollout: Rollout::new(envs),
            envs,
            sensitivity: RunningSensitivity::new(sensitivity::WINDOW),
        })
    }

    /// Adds one vector step to the rollout (its actions were recorded by
    /// `act`). The reward is shaped (`ppo.reward_shaping`), and with
    /// `ppo.bootstrap_truncated` a time-limit cut (`truncated` without
    /// `terminated`) is not a terminal state: its reward gets `γ · V(s_T)`
    /// of the state it was cut in, so the value does not learn a fake end
    /// (Gymnasium's distinction; the rollout still marks the step as an
    /// episode end for GAE). The BD needs no such term: it is defined on
    /// the episode as played.
    pub fn record(&mut self, step: &Step) -> Result<()> {
        let ro = &mut self.rollout;
        ro.obs.extend_from_slice(&step.obs);
        ro.feats.extend_from_slice(&step.feats);
        let width = step.next_obs.len() / step.envs.max(1);
        for k in 0..step.envs {
            let mut r = match self.params.ppo.reward_shaping {
                RewardShaping::Log => shape_log(step.rewards[k]),
                RewardShaping::None => step.rewards[k],
            };
            if self.params.ppo.bootstrap_truncated && step.truncated[k] && !step.terminated[k] {
                let cut = &step.next_obs[k * width..(k + 1) * width];
                r += self.params.ppo.gamma.0 * self.agent.values(cut, 1)?[0];
            }
            ro.rewards.push(r);
            ro.ends.push(step.done(k));
            ro.final_bd
                .push(step.final_bd[k].clone().unwrap_or_default());
            if self.params.bd.credit == BdCredit::Dense {
                let reward = step.bd_reward.get(k).filter(|r| !r.is_empty());
                let Some(reward) = reward else {
                    return Err(candle_core::Error::Msg(
                        "bd_estimator.credit: dense needs the envs' BD rewards \
                         (Envs::with_dense_bd), and this step has none"
                            .into(),
                    ));
                };
                ro.bd_reward.push(reward.clone());
            }
        }
        for s in step.sensitivity.iter().flatten() {
            self.sensitivity.push(s);
        }
        for x in &step.action_effect {
            ro.step_effect.extend_from_slice(x);
        }
        ro.steps += 1;
        Ok(())
    }

    /// The rollout collected so far (for tests and diagnostics).
    pub fn rollout(&self) -> &Rollout {
        &self.rollout
    }
}

impl Backbone for Ppo {
    fn round_steps(&self) -> usize {
        self.params.ppo.rollout_steps.0
    }

    fn act(
        &mut self,
        obs: &[f32],
        feats: &[f32],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Action>> {
        let ((actions, stored, logp), at_act) = self.agent.act_in_rollout(obs, feats, n, rng)?;
        self.rollout.actions.extend(stored);
        self.rollout.logp.extend(logp);
        if let Some(a) = at_act {
            self.rollout
                .at_act
                .get_or_insert_with(ActValues::default)
                .extend(a);
        }
        Ok(actions)
    }

    fn observe(
        &mut self,
        step: &Step,
        round: &Round<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Option<Losses>> {
        self.record(step)?;
        if self.rollout.steps < self.params.ppo.rollout_steps.0 {
            return Ok(None);
        }
        let mut ro = std::mem::replace(&mut self.rollout, Rollout::new(self.envs));
        // GAE bootstraps the unfinished episodes from the states after the
        // last step (where an episode ended there, its value is not used).
        ro.last_obs.clone_from(&step.next_obs);
        ro.last_feats.clone_from(&step.next_feats);
        if self.params.ppo.action_gradient.uses_exact() && self.sensitivity.episodes > 0 {
            ro.sensitivity = Some(self.sensitivity.mean.clone());
        }
        let guide = match round.imitation() {
            Some(g) => Some(GuideTargets {
                coef: g.coef,
                targets: g.actor.guide_targets(&ro.obs, ro.envs * ro.steps)?,
            }),
            None => None,
        };
        let losses = self.agent.update(
            &ro,
            &self.params,
            round.bd_gradient(),
            guide.as_ref(),
            round.embedding(),
            rng,
        )?;
        Ok(Some(losses))
    }

    fn actor(&self) -> &dyn Actor {
        &self.agent
    }

    fn snapshot(&self) -> Result<Box<dyn Actor>> {
        Ok(Box::new(self.agent.snapshot(&self.params.ppo)?))
    }

    fn parameters(&self) -> Vec<(String, Tensor)> {
        self.agent
            .named_vars()
            .into_iter()
            .map(|(n, v)| (n, v.as_tensor().clone()))
            .collect()
    }

    fn optimizer_state(&self) -> OptimizerState {
        let mut s = self.agent.opt.state("adam");
        self.sensitivity.save_counters(&mut s.counters);
        s
    }

    fn load(
        &mut self,
        params: &HashMap<String, Tensor>,
        opt: Option<&OptimizerState>,
    ) -> std::result::Result<(), String> {
        for (name, var) in self.agent.named_vars() {
            let t = params
                .get(&name)
                .ok_or_else(|| format!("tensor `{name}` is missing"))?;
            var.set(t)
                .map_err(|e| format!("`{name}` does not fit the networks: {e}"))?;
        }
        if let Some(s) = opt {
            self.agent.opt.load_state("adam", s)?;
            self.sensitivity = RunningSensitivity::from_counters(sensitivity::WINDOW, &s.counters);
        }
        Ok(())
    }

    fn hyper(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("learning_rate", self.agent.opt.lr),
            ("entropy_coef", self.agent.entropy_coef),
        ]
    }

    fn set_hyper(&mut self, name: &str, value: f64) -> std::result::Result<(), String> {
        match name {
            "learning_rate" => self.agent.opt.lr = value,
            "entropy_coef" => self.agent.entropy_coef = value,
            _ => return Err(format!("PPO has no hyperparameter `{name}`")),
        }
        Ok(())
    }

    fn embed(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        self.agent.embed(obs, n)
    }

    fn divergence_hint(&self) -> &'static str {
        "lower `ppo.learning_rate` or `lambda.lambda0`, or scale the rewards (`ppo.reward_shaping: log`)"
    }
}

#[cfg(test)]
#[path = "tests.rs"]
mod tests;
