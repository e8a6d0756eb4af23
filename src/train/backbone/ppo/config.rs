//! PPO's sections of the training config: `ppo:` (the algorithm's
//! hyperparameters) and `network:` (the policy, value and V_B networks).
//! Read and checked with the rest of the config (`train::config`).

use crate::train::backbone::ppo::nets::NetKind;
use crate::train::config::{Activation, Count, NonNeg, PosF, Unit};
use crate::train::sensitivity::{ActionEffect, ActionGradient};
use serde::{Deserialize, Serialize};

/// PPO hyperparameters (Table 10 defaults where the paper gives them).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Env steps per env per update (rollout length).
    pub rollout_steps: Count,
    pub learning_rate: PosF,
    pub gamma: Unit,
    pub gae_lambda: Unit,
    pub clip: PosF,
    /// c1, the value loss coefficient.
    pub value_coef: NonNeg,
    pub entropy_coef: NonNeg,
    pub update_epochs: Count,
    /// Mini-batch size in samples (per agent).
    pub minibatch_size: Count,
    /// Global gradient-norm clip (0: none).
    pub max_grad_norm: NonNeg,
    /// Normalize A_R per mini-batch (mean 0, std 1).
    pub normalize_advantages: bool,
    /// Table 10's `log(|r| + 1) · (2·1[r ≥ 0] − 1[r < 0])`.
    pub reward_shaping: RewardShaping,
    /// Add γ·V(s_T) to the reward of a step cut by the time limit
    /// (`truncated` without `terminated`), as Gymnasium's API intends and
    /// SB3 does; `false` treats the cut as a terminal state.
    pub bootstrap_truncated: bool,
    /// Initial log σ of the Gaussian policy (continuous actions).
    pub init_log_std: f64,
    pub adam_eps: PosF,
    /// Where the diversity push on the policy comes from (docs/training.md,
    /// "The push on the action"): V_B's diversity advantage (eq. 6, the
    /// paper), the spec's exact action sensitivity, or both.
    #[serde(skip_serializing_if = "ActionGradient::is_learned")]
    pub action_gradient: ActionGradient,
    /// What the exact push reads as the action's effect: the episodes' mean
    /// `S` (`episode`), or each step's own (`step`;
    /// `train::sensitivity::step`).
    #[serde(skip_serializing_if = "ActionEffect::is_episode")]
    pub action_effect: ActionEffect,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            rollout_steps: Count(128),
            learning_rate: PosF(1e-4),
            gamma: Unit(0.99),
            gae_lambda: Unit(0.95),
            clip: PosF(0.2),
            value_coef: NonNeg(0.5),
            entropy_coef: NonNeg(0.01),
            update_epochs: Count(4),
            minibatch_size: Count(256),
            max_grad_norm: NonNeg(0.5),
            normalize_advantages: true,
            reward_shaping: RewardShaping::None,
            bootstrap_truncated: true,
            init_log_std: 0.0,
            adam_eps: PosF(1e-5),
            action_gradient: ActionGradient::Learned,
            action_effect: ActionEffect::Episode,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardShaping {
    #[default]
    None,
    Log,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    pub kind: NetworkKind,
    /// `nature_cnn` only: the observation as `[channels, height, width]`.
    pub frame: [Count; 3],
    /// Hidden layer widths of every MLP (policy, value, BD estimator); on
    /// `nature_cnn`, of the BD estimator's head only.
    pub hidden: Vec<Count>,
    pub activation: Activation,
    /// `nature_cnn` only (default true): one CNN under the policy, value and
    /// BD-estimator heads, as CleanRL's PPO, instead of one CNN each; the
    /// CNN is most of the compute, so this is ~3x less of it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shared_trunk: Option<bool>,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            kind: NetworkKind::Mlp,
            frame: [Count(4), Count(84), Count(84)],
            hidden: vec![Count(64), Count(64)],
            activation: Activation::Tanh,
            shared_trunk: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NetworkKind {
    /// MLPs on the observation vector.
    #[default]
    Mlp,
    /// The Nature-DQN CNN (Mnih et al. 2015) on stacked frames, MLP heads.
    NatureCnn,
}

impl NetworkConfig {
    /// The networks' kind for the trainer.
    pub fn net_kind(&self) -> NetKind {
        match self.kind {
            NetworkKind::Mlp => NetKind::Mlp,
            NetworkKind::NatureCnn => NetKind::NatureCnn {
                frame: self.frame.map(|c| c.0),
                shared: self.shared_trunk.unwrap_or(true),
            },
        }
    }
}
