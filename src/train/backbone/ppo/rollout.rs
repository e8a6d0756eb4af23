//! One PPO update's data: the rollout an agent collected since its last
//! update, time-major (index `t * envs + e`).

use super::exact::Effect;
use crate::train::nn::Result;

/// One update's rollout, time-major: index `t * envs + e`.
pub struct Rollout {
    pub envs: usize,
    pub steps: usize,
    pub obs: Vec<f32>,
    pub feats: Vec<f32>,
    /// Discrete ids (as f32) or raw Gaussian samples, `width` per step.
    pub actions: Vec<f32>,
    pub logp: Vec<f32>,
    pub rewards: Vec<f64>,
    pub ends: Vec<bool>,
    /// The final BD at the step that ended an episode (`L` values), else empty.
    pub final_bd: Vec<Vec<f64>>,
    /// Each step's BD reward (`Step::bd_reward`; `bd_estimator.credit: dense`).
    pub bd_reward: Vec<Vec<f64>>,
    /// The state after the last step, per env, for bootstrapping.
    pub last_obs: Vec<f32>,
    pub last_feats: Vec<f32>,
    /// The BDs' action sensitivity `S` over the agent's recent episodes
    /// (`ppo.action_gradient: exact | both`; [`super::exact`]).
    pub sensitivity: Option<Vec<f64>>,
    /// Each sample's action effect (`ppo.action_effect: step`), `L × A`
    /// per sample, time-major; empty otherwise.
    pub step_effect: Vec<f64>,
    /// The heads' outputs from when each step was acted on, where the
    /// agent shares a CNN trunk ([`super::agent::Agent::act_in_rollout`]);
    /// the update then reads them instead of running the trunk over the
    /// rollout again. `None` otherwise (the update computes them).
    pub at_act: Option<ActValues>,
}

/// Per step of a rollout, what the agent's heads gave when it acted: the
/// parameters do not change within a rollout, so these are the values the
/// update would compute (up to the float order of a batch of `envs` rows
/// against one of the whole rollout).
#[derive(Debug, Clone, Default)]
pub struct ActValues {
    /// V(s), one per sample.
    pub values: Vec<f64>,
    /// V_B(s, feats), `L` per sample.
    pub bd: Vec<f64>,
    /// The policy's raw outputs (logits or means), `width` per sample.
    pub outputs: Vec<f32>,
}

impl ActValues {
    pub fn extend(&mut self, more: ActValues) {
        self.values.extend(more.values);
        self.bd.extend(more.bd);
        self.outputs.extend(more.outputs);
    }
}

impl Rollout {
    pub fn new(envs: usize) -> Rollout {
        Rollout {
            envs,
            steps: 0,
            obs: vec![],
            feats: vec![],
            actions: vec![],
            logp: vec![],
            rewards: vec![],
            ends: vec![],
            final_bd: vec![],
            bd_reward: vec![],
            last_obs: vec![],
            last_feats: vec![],
            sensitivity: None,
            step_effect: vec![],
            at_act: None,
        }
    }

    /// [`Rollout::at_act`] once checked to cover every sample (`bds` V_B
    /// values and `width` policy outputs each); an error where it does not.
    pub fn act_values(&self, bds: usize, width: usize) -> Result<Option<&ActValues>> {
        let n = self.envs * self.steps;
        match &self.at_act {
            Some(a)
                if a.values.len() == n && a.bd.len() == n * bds && a.outputs.len() == n * width =>
            {
                Ok(Some(a))
            }
            Some(_) => candle_core::bail!(
                "ppo: the rollout's act-time values do not cover its {n} samples"
            ),
            None => Ok(None),
        }
    }

    /// The action's effect the exact push reads: each sample's where the
    /// envs measured it, else the episodes' running `S` (if any yet).
    pub(super) fn effect(&self) -> Option<Effect<'_>> {
        match (self.step_effect.is_empty(), &self.sensitivity) {
            (false, _) => Some(Effect::PerSample(&self.step_effect)),
            (true, Some(s)) => Some(Effect::Episode(s)),
            (true, None) => None,
        }
    }
}
