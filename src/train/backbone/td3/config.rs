//! The `td3:` config section, with the paper's Table 9 values as defaults
//! (per agent: mini-batch 1024, buffer 10⁶).

use super::update::Hyper;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    pub learning_rate: f64,
    pub gamma: f64,
    /// Polyak rate of the target networks, in (0, 1].
    pub tau: f64,
    /// σ of the Gaussian exploration noise, in units of the half action range.
    pub exploration_noise: f64,
    /// σ of the target policy smoothing noise (same units).
    pub policy_noise: f64,
    pub noise_clip: f64,
    /// Critic steps per actor (and target) step.
    pub policy_delay: usize,
    /// Hidden layer widths of every network (ReLU).
    pub hidden: Vec<usize>,
    /// Mini-batch size per agent.
    pub batch_size: usize,
    /// Replay buffer capacity per agent, in transitions.
    pub buffer_size: usize,
    /// Env steps (per agent) of uniform random actions before learning.
    pub learning_starts: usize,
    /// Gradient steps per env step (per agent; 1 in the paper).
    pub gradient_steps: f64,
    /// Divide each term of the actor's loss by the RMS of its action
    /// gradient (docs/training.md, "TD3"); off: eq. 8 as written.
    pub normalize_terms: bool,
    /// Vector steps per agent between population steps (monitor, λ, PBT,
    /// archive checks).
    pub round_steps: usize,
    pub adam_eps: f64,
}

impl Default for Td3Config {
    fn default() -> Self {
        Td3Config {
            learning_rate: 3e-4,
            gamma: 0.99,
            tau: 0.005,
            exploration_noise: 0.1,
            policy_noise: 0.1,
            noise_clip: 0.5,
            policy_delay: 2,
            hidden: vec![256, 256],
            batch_size: 1024,
            buffer_size: 1_000_000,
            learning_starts: 10_000,
            gradient_steps: 1.0,
            normalize_terms: true,
            round_steps: 1000,
            adam_eps: 1e-8,
        }
    }
}

impl Td3Config {
    pub fn hyper(&self) -> Hyper {
        Hyper {
            gamma: self.gamma,
            tau: self.tau,
            policy_noise: self.policy_noise,
            noise_clip: self.noise_clip,
            policy_delay: self.policy_delay,
            normalize: self.normalize_terms,
        }
    }
}
