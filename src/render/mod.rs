//! Episodes as pictures: an archived policy played by the same loop as
//! `qsd rollout --policy` (`cli::play`), a frame taken from the env
//! (`Env::frame`) after every reset and step, the episode's BDs from the
//! run's exact evaluator, and the frames written as an animated GIF
//! (`encode`). `qsd render` and `qsd report`'s gallery call [`episode`].

pub mod encode;
mod frame;
pub mod testbeds;

pub use frame::{Frame, Rgb};

use crate::cli::play::{self, Fail, Source};
use crate::compile::{Batch, Evaluator};
use crate::env::Env;
use crate::train::nn::rng_for;
use crate::train::policy::Policy;

/// What to play.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Play {
    /// Seed of the first reset and of the action sampling, as `qsd rollout --seed`.
    pub seed: u64,
    pub episodes: usize,
    /// Stop after this many steps in all (`usize::MAX`: when the episodes end).
    pub max_steps: usize,
    pub greedy: bool,
    /// Keep every `every`-th frame (1: all).
    pub every: usize,
}

/// A played and pictured episode (or several, one after the other).
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    pub frames: Vec<Frame>,
    /// The run's BD names and each episode's BD values (the evaluator's).
    pub bd_names: Vec<String>,
    pub bds: Vec<Vec<f64>>,
    pub returns: Vec<f64>,
    pub steps: usize,
}

/// Plays `policy` in `env` as `qsd rollout --policy` would with `how`'s
/// seed, taking a frame after every reset and step, and evaluates the
/// episodes under the run's spec.
pub fn episode(policy: Policy, env: &mut dyn Env, how: &Play) -> Result<Rendered, Fail> {
    let program = policy.program.clone();
    let spec_path = policy.run_dir.join("spec.bd");
    let rng = rng_for(how.seed, &[crate::seeded::stream::PLAY]);
    let mut source = Source::Policy(Box::new((policy, rng)));
    let mut frames = Vec::new();
    let mut seen = 0usize;
    let every = how.every.max(1);
    let mut take = |e: &mut dyn Env| -> Result<(), Fail> {
        let id = e.id().to_string();
        let frame = e
            .frame()
            .ok_or_else(|| (1, format!("env `{id}` cannot draw pictures")))?
            .map_err(|x| (1, x.to_string()))?;
        if seen % every == 0 {
            frames.push(frame);
        }
        seen += 1;
        Ok(())
    };
    let ends = (how.max_steps, how.episodes);
    let played = play::play_observed(env, &mut source, how.seed, ends, how.greedy, &mut take)?;
    let evaluator = Evaluator::new(program);
    let schema = &evaluator.program().schema;
    let bds = evaluator
        .evaluate(&Batch::from_traj(&played.set, schema))
        .map_err(|e| {
            let file = spec_path.display().to_string();
            let src = std::fs::read_to_string(&spec_path).unwrap_or_default();
            let style = crate::diag::Style {
                color: false,
                width: 100,
            };
            (
                1,
                format!(
                    "{}while evaluating the rendered episodes",
                    e.render(&file, &src, style)
                ),
            )
        })?;
    Ok(Rendered {
        frames,
        bd_names: evaluator.program().entry_names(),
        bds,
        returns: played.returns,
        steps: played.steps,
    })
}

/// `names` and `values` as `name=value, …` with 4 decimals: the caption.
pub fn caption(names: &[String], values: &[f64]) -> String {
    names
        .iter()
        .zip(values)
        .map(|(n, v)| format!("{n}={v:.4}"))
        .collect::<Vec<_>>()
        .join(", ")
}
