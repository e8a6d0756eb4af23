//! `qd_pg:`, `method: qd-pg`'s section (Pierrot et al. 2022, "Diversity
//! Policy Gradient for Sample Efficient Quality-Diversity Optimization"):
//! how long the shared critics train and how far each offspring is moved
//! along them, and the archive of state descriptors its diversity reward
//! is scored against. The TD3 pieces it shares (critic widths, learning
//! rate, γ, τ, smoothing noise, policy delay, batch, replay capacity) come
//! from `td3:`. docs/training.md ("QD-PG") lists the paper's values and
//! what the examples scale for this machine.

use super::{Backbone, KeyProblem, Loaded};
use serde::{Deserialize, Serialize};

/// `qd_pg:` as written; the defaults are QDax's QD-PG settings
/// (`QualityPGConfig`, `DiversityPGConfig`, `score_euclidean_novelty`'s
/// neighbours in its example).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct QdPgConfig {
    /// Critic steps (each critic, with its greedy actor every
    /// `td3.policy_delay`) per iteration, on the shared replay buffer.
    pub critic_steps: usize,
    /// Policy-gradient steps that move each selected parent into its
    /// offspring.
    pub pg_steps: usize,
    /// Adam's learning rate for those steps (fresh moments per offspring).
    pub policy_learning_rate: f64,
    /// k of the diversity reward: the mean distance of a state's descriptor
    /// to its k nearest in the archive of state descriptors.
    pub novelty_neighbours: usize,
    /// A state descriptor enters that archive only when it is farther than
    /// this from every one stored.
    pub descriptor_threshold: f64,
    /// The most state descriptors kept (then the oldest is replaced).
    pub descriptor_capacity: usize,
}

impl Default for QdPgConfig {
    fn default() -> Self {
        QdPgConfig {
            critic_steps: 300,
            pg_steps: 100,
            policy_learning_rate: 1e-3,
            novelty_neighbours: 5,
            descriptor_threshold: 0.1,
            descriptor_capacity: 10_000,
        }
    }
}

/// `method: qd-pg`'s checks (the section itself is kept to its method by
/// `qd::problems`).
pub(super) fn problems(l: &Loaded) -> Vec<KeyProblem> {
    let c = &l.config;
    let s = c.qd_pg.clone().unwrap_or_default();
    let mut out: Vec<KeyProblem> = Vec::new();
    if c.backbone != Backbone::Td3 {
        out.push((
            vec!["backbone"],
            "`method: qd-pg` moves policies along TD3 critics shared by the archive: it needs \
             `backbone: td3`"
                .into(),
        ));
    }
    let mut bad = |key: &'static str, m: String| out.push((vec!["qd_pg", key], m));
    for (key, v) in [
        ("critic_steps", s.critic_steps),
        ("novelty_neighbours", s.novelty_neighbours),
        ("descriptor_capacity", s.descriptor_capacity),
    ] {
        if v == 0 {
            bad(key, "expected an integer >= 1, got 0".into());
        }
    }
    if !(s.policy_learning_rate.is_finite() && s.policy_learning_rate > 0.0) {
        bad(
            "policy_learning_rate",
            format!(
                "expected a finite number > 0, got {}",
                s.policy_learning_rate
            ),
        );
    }
    if !(s.descriptor_threshold.is_finite() && s.descriptor_threshold >= 0.0) {
        bad(
            "descriptor_threshold",
            format!(
                "expected a finite number >= 0, got {}",
                s.descriptor_threshold
            ),
        );
    }
    if c.guidance.weight.0 > 0.0 {
        out.push((
            vec!["guidance", "weight"],
            "`method: qd-pg`'s agents only play the archive's offspring (they do not learn), \
             so guidance's imitation term would never apply; remove `guidance.weight`"
                .into(),
        ));
    }
    out
}
