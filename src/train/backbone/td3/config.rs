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
    /// Bootstrap Q_R from the state a time limit cut the episode in
    /// (Gymnasium's `truncated`, the and CleanRL's rule); `false`
    /// treats the cut as terminal, for tasks that observe time (as
    /// `ppo.bootstrap_truncated`). Q_B's target is the final BD either way.
    pub bootstrap_truncated: bool,
    /// Divide each term of the actor's loss by the RMS of its action
    /// gradient (docs/training.md, "TD3"); off: eq. 8 as written.
    pub normalize_terms: bool,
    /// Vector steps per agent between population steps (monitor, λ, PBT,
    /// archive checks).
    pub round_steps: usize,
    pub adam_eps: f64,
    /// Where the diversity push on the action comes from (docs/training.md,
    /// "The push on the action"): Q_B's action gradient (eq. 8, the
    /// paper), the spec's exact action sensitivity, or both.
    #[serde(skip_serializing_if = "ActionGradient::is_learned")]
    pub action_gradient: ActionGradient,
}

pub use crate::train::sensitivity::ActionGradient;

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
            bootstrap_truncated: true,
            normalize_terms: true,
            round_steps: 1000,
            adam_eps: 1e-8,
            action_gradient: ActionGradient::Learned,
        }
    }
}

impl Td3Config {
    /// The update's hyperparameters; `train_q_bd`: whether the method
    /// pushes with the BD estimator (Q_B then trains unless the push is
    /// the exact sensitivity alone).
    pub fn hyper(&self, train_q_bd: bool) -> Hyper {
        Hyper {
            gamma: self.gamma,
            tau: self.tau,
            policy_noise: self.policy_noise,
            noise_clip: self.noise_clip,
            policy_delay: self.policy_delay,
            normalize: self.normalize_terms,
            train_q_bd: train_q_bd && self.action_gradient.uses_estimator(),
            action_gradient: self.action_gradient,
        }
    }
}

/// One problem with a `td3:` value: the key under `td3` and the message
/// (what was expected, with a hint), for the config loader to locate.
pub type Problem = (&'static str, String);

impl Td3Config {
    /// Every value and cross-field problem, `total_steps` being the run's
    /// env steps per agent; empty when the section is usable.
    pub fn problems(&self, total_steps: usize) -> Vec<Problem> {
        let mut out = Vec::new();
        let mut need = |ok: bool, key: &'static str, msg: String| {
            if !ok {
                out.push((key, msg));
            }
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let non_neg = |v: f64| v.is_finite() && v >= 0.0;
        need(
            pos(self.learning_rate),
            "learning_rate",
            format!("expected a finite number > 0, got {}", self.learning_rate),
        );
        need(
            (0.0..=1.0).contains(&self.gamma),
            "gamma",
            format!("expected a number in [0, 1], got {}", self.gamma),
        );
        need(
            self.tau > 0.0 && self.tau <= 1.0,
            "tau",
            format!("expected a Polyak rate in (0, 1], got {} (1 copies the networks every update; Table 9 uses 0.005)", self.tau),
        );
        for (key, v) in [
            ("exploration_noise", self.exploration_noise),
            ("policy_noise", self.policy_noise),
            ("noise_clip", self.noise_clip),
        ] {
            need(
                non_neg(v),
                key,
                format!("expected a noise scale >= 0 (in half action ranges), got {v}"),
            );
        }
        need(
            self.policy_delay >= 1,
            "policy_delay",
            "expected an integer >= 1 (critic steps per actor step; Table 9 uses 2)".into(),
        );
        need(
            !self.hidden.is_empty() && self.hidden.iter().all(|&h| h >= 1),
            "hidden",
            format!(
                "expected one or more layer widths >= 1, got {:?}",
                self.hidden
            ),
        );
        need(
            self.batch_size >= 1,
            "batch_size",
            "expected an integer >= 1".into(),
        );
        need(
            self.buffer_size >= 1,
            "buffer_size",
            "expected an integer >= 1".into(),
        );
        need(
            self.batch_size <= self.buffer_size,
            "batch_size",
            format!("a mini-batch of {} is larger than the replay buffer ({}): lower `batch_size` or raise `buffer_size`", self.batch_size, self.buffer_size),
        );
        need(
            self.learning_starts < total_steps,
            "learning_starts",
            format!("{} random steps before learning, but the run has {total_steps} steps per agent: it would never learn; lower `learning_starts` or raise `total_steps`", self.learning_starts),
        );
        need(
            non_neg(self.gradient_steps),
            "gradient_steps",
            format!(
                "expected gradient steps per env step >= 0, got {}",
                self.gradient_steps
            ),
        );
        need(
            self.round_steps >= 1,
            "round_steps",
            "expected an integer >= 1".into(),
        );
        need(
            pos(self.adam_eps),
            "adam_eps",
            format!("expected a finite number > 0, got {}", self.adam_eps),
        );
        out
    }
}

/// TD3 acts in boxes only: the error for an env whose actions are discrete.
pub fn check_action_space(space: &crate::env::Space, env_id: &str) -> Result<(), String> {
    match space {
        crate::env::Space::Box { low, high } if low.iter().chain(high).all(|v| v.is_finite()) => Ok(()),
        crate::env::Space::Box { .. } => Err(format!(
            "TD3 scales its actor to the action bounds, but `{env_id}` has unbounded actions"
        )),
        crate::env::Space::Discrete { names } => Err(format!(
            "TD3 needs continuous actions, but `{env_id}` has {} discrete actions: use `backbone: ppo` for it",
            names.len()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(c: &Td3Config, total: usize) -> Vec<&'static str> {
        c.problems(total).into_iter().map(|(k, _)| k).collect()
    }

    #[test]
    fn defaults_are_usable_and_bad_values_are_named() {
        assert!(Td3Config::default().problems(1_000_000).is_empty());
        let bad = Td3Config {
            tau: 0.0,
            exploration_noise: -0.1,
            ..Td3Config::default()
        };
        assert_eq!(keys(&bad, 1_000_000), ["tau", "exploration_noise"]);
        let tau = Td3Config {
            tau: 1.5,
            ..Td3Config::default()
        };
        assert!(tau.problems(1_000_000)[0].1.contains("(0, 1]"));
        let c = Td3Config {
            batch_size: 512,
            buffer_size: 100,
            ..Td3Config::default()
        };
        let p = c.problems(1_000_000);
        assert_eq!(p.len(), 1);
        assert!(
            p[0].0 == "batch_size" && p[0].1.contains("larger than the replay buffer"),
            "{p:?}"
        );
        let p = Td3Config::default().problems(10_000);
        assert_eq!(p[0].0, "learning_starts");
        assert!(p[0].1.contains("never learn"));
        assert_eq!(
            keys(
                &Td3Config {
                    policy_noise: f64::NAN,
                    ..Td3Config::default()
                },
                1 << 20
            ),
            ["policy_noise"]
        );
    }

    #[test]
    fn discrete_or_unbounded_actions_are_refused() {
        use crate::env::Space;
        let d = Space::Discrete {
            names: vec!["L".into(), "R".into()],
        };
        assert!(check_action_space(&d, "cartpole")
            .unwrap_err()
            .contains("backbone: ppo"));
        let inf = Space::Box {
            low: vec![f64::NEG_INFINITY],
            high: vec![1.0],
        };
        assert!(check_action_space(&inf, "x")
            .unwrap_err()
            .contains("unbounded"));
        let ok = Space::Box {
            low: vec![-1.0],
            high: vec![1.0],
        };
        assert!(check_action_space(&ok, "testbed/torque").is_ok());
    }
}
