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
    let (frames, played) = frames(env, &mut source, how)?;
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
            let report = e.render(&file, &src, style);
            (1, format!("{report}while evaluating the rendered episodes"))
        })?;
    Ok(Rendered {
        frames,
        bd_names: evaluator.program().entry_names(),
        bds,
        returns: played.returns,
        steps: played.steps,
    })
}

/// Plays `source` in `env` (the loop of `cli::play`) and takes every
/// `how.every`-th frame, counting from the first reset.
pub(crate) fn frames(
    env: &mut dyn Env,
    source: &mut Source,
    how: &Play,
) -> Result<(Vec<Frame>, play::Played), Fail> {
    let mut frames = Vec::new();
    let mut seen = 0usize;
    let every = how.every.max(1);
    let mut take = |e: &mut dyn Env| -> Result<(), Fail> {
        let id = e.id().to_string();
        let frame = e
            .frame()
            .ok_or_else(|| (1, format!("env `{id}` cannot draw pictures")))?
            .map_err(|x| (1, x.to_string()))?;
        if seen.is_multiple_of(every) {
            frames.push(frame);
        }
        seen += 1;
        Ok(())
    };
    let ends = (how.max_steps, how.episodes);
    let played = play::play_observed(env, source, how.seed, ends, how.greedy, &mut take)?;
    Ok((frames, played))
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

/// The game screen of a real ALE episode (feature `atari`, ROMs from
/// scripts/setup.sh): size, motion, two action sources, determinism, and
/// a lossless GIF round trip.
#[cfg(all(test, feature = "atari"))]
mod atari_tests {
    use super::*;
    use crate::env::{EnvOptions, EnvRng};

    fn play(seed: u64, steps: usize) -> Vec<Frame> {
        let mut env =
            crate::env::make("atari/ms_pacman", &EnvOptions::default()).expect("ms_pacman");
        let how = Play {
            seed: 0,
            episodes: 1,
            max_steps: steps,
            greedy: false,
            every: 1,
        };
        let mut random = Source::Random(Box::new(EnvRng::new(seed)));
        let started = std::time::Instant::now();
        let (frames, _) = frames(env.as_mut(), &mut random, &how).expect("plays");
        let ms = started.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
        eprintln!(
            "ms_pacman: {} frames, {ms:.3} ms per frame (play + screen)",
            frames.len()
        );
        frames
    }

    #[test]
    fn an_atari_episode_renders_the_game_screen() {
        let a = play(1, 150);
        assert_eq!(a.len(), 151);
        assert_eq!((a[0].width, a[0].height), (160, 210));
        assert_ne!(a[0], a[150], "the picture moves");
        let colours: std::collections::HashSet<&[u8]> = a[0].rgb.chunks_exact(3).collect();
        assert!(
            colours.len() > 3,
            "a colour screen, not gray: {}",
            colours.len()
        );
        let b = play(2, 150);
        assert_ne!(a[150], b[150], "other actions, another picture");
        assert_eq!(a, play(1, 150), "same seed, same frames");
        let mut gif = Vec::new();
        encode::gif(&mut gif, &a, 4).expect("encodes");
        assert_eq!(
            encode::tests::decode(&gif),
            a,
            "ALE's palette fits one exact GIF palette"
        );
    }
}
