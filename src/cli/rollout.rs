//! `qsd rollout`: play fixed or random actions, or a trained policy from a
//! run's archive, in an env and write the trajectory as NPZ (every schema
//! stream; `obs` is the observation each action was chosen in), ready for
//! `qsd eval`.

use crate::env::{self, Action, EnvOptions, EnvRng, Space};
use crate::schema::{Schema, StreamType};
use crate::train::nn::rng_for;
use crate::train::policy::Policy;
use crate::traj::{self, ColumnData, NpyValues};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Environment id (`qsd envs` lists them).
    pub env_id: String,
    /// Seed of the first reset (later episodes continue the env's RNG) and of `--random`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Stop after this many steps in all (the last episode may be cut short).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Stop after this many episodes (default 1 when --steps is not given).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Play the actions of this .npy: indices into the env's action set, shape
    /// (N,), for discrete envs; shape (N, k) for continuous ones. Or replay the
    /// `action` stream of a recorded .npz (a rollout's or a run's: schema ids,
    /// e.g. ALE ids, mapped back to the action set) with all its episodes;
    /// give the --seed it was recorded with. Stops when they run out.
    #[arg(long, conflicts_with = "random")]
    pub actions: Option<PathBuf>,
    /// Play uniformly random actions (the default).
    #[arg(long, conflicts_with = "policy")]
    pub random: bool,
    /// Play a trained policy: a checkpoint of a run (`RUN/ckpt/aJ_sSTEP.safetensors`,
    /// as the archive names them); the run's env options apply unless given here.
    #[arg(long, conflicts_with = "actions")]
    pub policy: Option<PathBuf>,
    /// With `--policy`: play its most likely action (argmax / mean) instead of sampling.
    #[arg(long, requires = "policy")]
    pub greedy: bool,
    /// Override the env's reset-noise scale.
    #[arg(long)]
    pub reset_noise: Option<f64>,
    /// Sticky-action probability (Atari envs).
    #[arg(long)]
    pub sticky: Option<f64>,
    /// All 18 ALE actions instead of the game's minimal set (Atari envs).
    #[arg(long)]
    pub full_action_space: bool,
    /// Override the episode step limit.
    #[arg(long)]
    pub max_episode_steps: Option<usize>,
    /// Output trajectory (.npz).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> ExitCode {
    super::play::exit(rollout(&args))
}

use super::play::{Fail, Source};

fn rollout(args: &Args) -> Result<String, Fail> {
    let invalid = |e: &dyn std::fmt::Display| (1u8, e.to_string());
    if args.out.extension().and_then(|e| e.to_str()) != Some("npz") {
        return Err((
            2,
            format!("--out {} must name a .npz file", args.out.display()),
        ));
    }
    let mut opts = EnvOptions {
        max_episode_steps: args.max_episode_steps,
        reset_noise: args.reset_noise,
        sticky: args.sticky,
        full_action_space: args.full_action_space.then_some(true),
    };
    let policy = match &args.policy {
        Some(p) => {
            let policy = Policy::load(p).map_err(|m| (2, m))?;
            if policy.env_id() != args.env_id {
                return Err((
                    2,
                    format!(
                        "{} was trained on `{}`, not `{}`",
                        p.display(),
                        policy.env_id(),
                        args.env_id
                    ),
                ));
            }
            opts = policy.env_options(&opts);
            Some(policy)
        }
        None => None,
    };
    let mut env = env::make(&args.env_id, &opts).map_err(|e| invalid(&e))?;
    let space = env.action_space();
    let mut recorded_episodes = None;
    let mut source = match (&args.actions, policy) {
        (Some(p), _) if is_npz(p) => {
            let (actions, episodes) = load_recorded(p, &args.env_id, &env.schema(), &space)?;
            recorded_episodes = Some(episodes);
            Source::File(actions)
        }
        (Some(p), _) => Source::File(load_actions(p, &space)?),
        (None, Some(policy)) => Source::Policy(Box::new((
            policy,
            rng_for(args.seed, &[crate::seeded::stream::PLAY]),
        ))),
        (None, None) => Source::Random(Box::new(EnvRng::new(
            args.seed ^ crate::seeded::stream::RANDOM_ACTIONS,
        ))),
    };
    let (max_steps, max_episodes) = match (args.steps, args.episodes) {
        // A recording replays whole: all its episodes.
        (None, None) => (usize::MAX, recorded_episodes.unwrap_or(1)),
        (s, e) => (s.unwrap_or(usize::MAX), e.unwrap_or(usize::MAX)),
    };
    if max_steps == 0 || max_episodes == 0 {
        return Err((2, "--steps and --episodes must be at least 1".into()));
    }
    let (limit, width) = super::play::step_limit(env.as_ref());
    if let Some(steps) = args.steps.filter(|&s| s > limit) {
        return Err((
            2,
            format!(
                "--steps {steps} is past the limit of {limit} steps for `{}`: a recording holds \
                 at most {} values (8 GiB) and each step records {width}",
                args.env_id,
                super::play::MAX_RECORDED_VALUES
            ),
        ));
    }

    let played = super::play::play(
        env.as_mut(),
        &mut source,
        args.seed,
        max_steps,
        max_episodes,
        args.greedy,
    )?;
    let (set, returns, t) = (played.set, played.returns, played.steps);
    traj::write_npz(&args.out, &set).map_err(|e| (2, e.to_string()))?;
    let mean = returns.iter().sum::<f64>() / returns.len() as f64;
    Ok(format!(
        "{}: {} episodes, {} steps, mean return {mean:.3} -> {}",
        args.env_id,
        set.episode_lengths.len(),
        t,
        args.out.display()
    ))
}

fn is_npz(p: &std::path::Path) -> bool {
    p.extension().and_then(|e| e.to_str()) == Some("npz")
}

/// A recorded trajectory's actions and its number of episodes. Its `action`
/// stream holds schema ids (what a `.bd` spec sees: ALE ids on Atari), which
/// map back to the env's action set by name; an id outside the set (a
/// recording made with the full action space) is an error with a hint.
fn load_recorded(
    path: &std::path::Path,
    env_id: &str,
    schema: &Schema,
    space: &Space,
) -> Result<(Vec<Action>, usize), Fail> {
    let set = traj::read(path, schema, &["action"]).map_err(|e| {
        let io = matches!(e, traj::TrajError::Io { .. });
        (if io { 2 } else { 1 }, e.to_string())
    })?;
    let bad = |m: String| (1u8, format!("{}: {m}", path.display()));
    let col = set
        .columns
        .get("action")
        .ok_or_else(|| bad("has no `action` stream".into()))?;
    let episodes = set.episode_lengths.len();
    let actions = match (space, &col.data, schema.stream("action").map(|s| &s.ty)) {
        (Space::Discrete { names }, ColumnData::I64(ids), Some(StreamType::Discrete(d))) => ids
            .iter()
            .enumerate()
            .map(|(t, &id)| {
                let name = usize::try_from(id)
                    .ok()
                    .and_then(|i| d.names.get(i))
                    .ok_or_else(|| bad(format!("step {t}: action id {id} is not in the schema")))?;
                names.iter().position(|n| n == name).map(Action::Discrete).ok_or_else(|| {
                    bad(format!(
                        "step {t}: the recorded action `{name}` (id {id}) is not in `{env_id}`'s \
                         action set ({}); hint: it was recorded with --full-action-space, replay with it",
                        names.join(", ")
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?,
        (Space::Box { low, .. }, ColumnData::F64(v), _) if col.width == low.len() => v
            .chunks_exact(col.width)
            .map(|c| Action::Continuous(c.to_vec()))
            .collect(),
        _ => {
            return Err(bad(format!(
                "its `action` stream does not fit `{env_id}`'s action space"
            )))
        }
    };
    Ok((actions, episodes))
}

fn load_actions(path: &std::path::Path, space: &Space) -> Result<Vec<Action>, Fail> {
    let (shape, values) = traj::read_npy(path).map_err(|e| (2, e.to_string()))?;
    let bad = |m: String| (1u8, format!("{}: {m}", path.display()));
    match (space, values) {
        (Space::Discrete { names }, NpyValues::I64(v)) => {
            if !(shape.len() == 1 || (shape.len() == 2 && shape[1] == 1)) {
                return Err(bad(format!(
                    "discrete actions need shape (N,), got {shape:?}"
                )));
            }
            v.iter()
                .enumerate()
                .map(|(i, &a)| match usize::try_from(a) {
                    Ok(id) if id < names.len() => Ok(Action::Discrete(id)),
                    _ => Err(bad(format!(
                        "action {i} is {a}, ids are 0..{}",
                        names.len()
                    ))),
                })
                .collect()
        }
        (Space::Discrete { .. }, NpyValues::F64(_)) => {
            Err(bad("discrete actions need an integer dtype".into()))
        }
        (Space::Box { low, .. }, values) => {
            let k = low.len();
            let ok = match shape.as_slice() {
                [_, n] => *n == k,
                [_] => k == 1,
                _ => false,
            };
            if !ok {
                return Err(bad(format!(
                    "continuous actions need shape (N, {k}), got {shape:?}"
                )));
            }
            let v: Vec<f64> = match values {
                NpyValues::F64(v) => v,
                NpyValues::I64(v) => v.into_iter().map(|x| x as f64).collect(),
            };
            Ok(v.chunks_exact(k)
                .map(|c| Action::Continuous(c.to_vec()))
                .collect())
        }
    }
}
