//! Upper limits of the training config's numbers that size allocations,
//! threads or loops: what a real run uses times a generous factor
//! (docs/training.md, "Reading and limits"), so a typo (`population:
//! 1000000`) is an error at its line, not an abort or a hang.

use super::config::{Count, KeyProblem, Loaded};

/// Agents (the paper's populations are 5 to 10).
pub const POPULATION: usize = 256;
/// Envs per agent (CleanRL's Atari PPO uses 8).
pub const NUM_ENVS: usize = 1024;
/// Env instances in all, population × env.num_envs.
pub const ENVS: usize = 4096;
/// Steps per env per update (128 to 2048 in practice).
pub const ROLLOUT_STEPS: usize = 1 << 16;
/// Samples per agent per update, env.num_envs × ppo.rollout_steps.
pub const SAMPLES: usize = 1 << 20;
/// Values one agent's rollout holds, samples × observation width
/// (2^28 f32 values are 1 GiB; Atari's default is 2^24.8).
pub const ROLLOUT_VALUES: usize = 1 << 28;
/// PPO epochs per update (4 to 10 in practice).
pub const UPDATE_EPOCHS: usize = 1000;
/// Worker threads (0: one per core).
pub const THREADS: usize = 256;
/// Env steps per agent for the whole run (the paper's longest is 10^8).
pub const TOTAL_STEPS: usize = 1_000_000_000_000;
/// The episode step limit (Atari's 108,000 frames are 27,000 steps).
pub const EPISODE_STEPS: usize = 10_000_000;
/// Episodes in the monitor's window, and evaluation episodes per checkpoint.
pub const EPISODES: usize = 100_000;
/// Width of a hidden layer, and entries of a CNN frame's shape.
pub const WIDTH: usize = 4096;
/// Hidden layers per MLP.
pub const LAYERS: usize = 16;

/// Each value past its limit, at its key.
pub(super) fn problems(l: &Loaded) -> Vec<KeyProblem> {
    let c = &l.config;
    let p = &c.ppo;
    let (n, e, t) = (c.population.0, c.env.num_envs.0, p.rollout_steps.0);
    let max_steps = c.env.max_episode_steps.map_or(0, |m| m.0);
    let widest = |v: &[Count]| v.iter().map(|c| c.0).max().unwrap_or(0);
    let checks: [(&[&'static str], &str, usize, usize); 15] = [
        (&["population"], "population", n, POPULATION),
        (&["env", "num_envs"], "env.num_envs", e, NUM_ENVS),
        (
            &["env", "num_envs"],
            "population × env.num_envs",
            n.saturating_mul(e),
            ENVS,
        ),
        (
            &["ppo", "rollout_steps"],
            "ppo.rollout_steps",
            t,
            ROLLOUT_STEPS,
        ),
        (
            &["ppo", "rollout_steps"],
            "env.num_envs × ppo.rollout_steps",
            e.saturating_mul(t),
            SAMPLES,
        ),
        (
            &["ppo", "update_epochs"],
            "ppo.update_epochs",
            p.update_epochs.0,
            UPDATE_EPOCHS,
        ),
        (
            &["ppo", "minibatch_size"],
            "ppo.minibatch_size",
            p.minibatch_size.0,
            SAMPLES,
        ),
        (&["threads"], "threads", c.threads, THREADS),
        (
            &["total_steps"],
            "total_steps",
            c.total_steps.0,
            TOTAL_STEPS,
        ),
        (
            &["env", "max_episode_steps"],
            "env.max_episode_steps",
            max_steps,
            EPISODE_STEPS,
        ),
        (
            &["monitor", "window"],
            "monitor.window",
            c.monitor.window.0,
            EPISODES,
        ),
        (
            &["archive", "eval_episodes"],
            "archive.eval_episodes",
            c.archive.eval_episodes.0,
            EPISODES,
        ),
        (
            &["network", "hidden"],
            "a hidden layer's width",
            widest(&c.network.hidden),
            WIDTH,
        ),
        (
            &["network", "hidden"],
            "the number of hidden layers",
            c.network.hidden.len(),
            LAYERS,
        ),
        (
            &["network", "frame"],
            "a frame dimension",
            widest(&c.network.frame),
            WIDTH,
        ),
    ];
    checks
        .into_iter()
        .filter(|&(_, _, value, limit)| value > limit)
        .map(|(key, what, value, limit)| {
            let msg = format!(
                "{what} is {value}, past the limit of {limit} (docs/training.md, \"Limits\")"
            );
            (key.to_vec(), msg)
        })
        .collect()
}
