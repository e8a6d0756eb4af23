//! `qsd rollout`: play fixed or random actions, or a trained policy from a
//! run's archive, in an env and write the trajectory as NPZ (every schema
//! stream; `obs` is the observation each action was chosen in), ready for
//! `qsd eval`.

use crate::env::{self, Action, EnvOptions, EnvRng, Space, StreamValue};
use crate::schema::{Schema, StreamType};
use crate::train::nets::rng_for;
use crate::train::policy::Policy;
use crate::traj::{self, Column, ColumnData, NpyValues, TrajSet};
use rand::rngs::ChaCha8Rng;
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
    /// Play the actions of this .npy: ids, shape (N,), for discrete envs;
    /// shape (N, k) for continuous ones. Stops when they run out.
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

/// Where the next action comes from.
enum Source {
    File(Vec<Action>),
    Random(Box<EnvRng>),
    Policy(Box<(Policy, ChaCha8Rng)>),
}

pub fn run(args: Args) -> ExitCode {
    match rollout(&args) {
        Ok(summary) => {
            println!("{summary}");
            ExitCode::SUCCESS
        }
        Err((code, msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(code)
        }
    }
}

type Fail = (u8, String);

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
    let schema = env.schema();
    let space = env.action_space();
    let mut source = match (&args.actions, policy) {
        (Some(p), _) => Source::File(load_actions(p, &space)?),
        (None, Some(policy)) => Source::Policy(Box::new((policy, rng_for(args.seed, &[0x9011C7])))),
        (None, None) => Source::Random(Box::new(EnvRng::new(args.seed ^ 0x5EED_AC71_0000_0000))),
    };
    let (max_steps, max_episodes) = match (args.steps, args.episodes) {
        (None, None) => (usize::MAX, 1),
        (s, e) => (s.unwrap_or(usize::MAX), e.unwrap_or(usize::MAX)),
    };
    if max_steps == 0 || max_episodes == 0 {
        return Err((2, "--steps and --episodes must be at least 1".into()));
    }

    let mut rec = Recorder::new(&schema, env.observation_space().size());
    let mut obs = env.reset(Some(args.seed)).map_err(|e| invalid(&e))?;
    let mut returns = vec![0.0];
    let mut ep_len = 0usize;
    let mut t = 0usize;
    while t < max_steps && rec.lengths.len() < max_episodes {
        let action = match &mut source {
            Source::File(v) => match v.get(t) {
                Some(a) => a.clone(),
                None => break,
            },
            Source::Random(rng) => random_action(rng, &space),
            Source::Policy(p) => {
                p.0.act(&obs, &mut p.1, args.greedy)
                    .map_err(|m| (1, format!("step {t}: {m}")))?
            }
        };
        let step = env
            .step(&action)
            .map_err(|e| (1, format!("step {t}: {e}")))?;
        rec.push(&schema, &action, &obs, &step)
            .map_err(|m| (1, m))?;
        if let Some(r) = returns.last_mut() {
            *r += step.reward;
        }
        t += 1;
        ep_len += 1;
        let done = step.done();
        obs = step.obs;
        if done {
            rec.lengths.push(ep_len);
            ep_len = 0;
            if rec.lengths.len() < max_episodes && t < max_steps {
                obs = env.reset(None).map_err(|e| invalid(&e))?;
                returns.push(0.0);
            }
        }
    }
    if ep_len > 0 {
        rec.lengths.push(ep_len);
    }
    if t == 0 {
        return Err((
            1,
            "no step was played (is the --actions file empty?)".into(),
        ));
    }
    let set = rec.finish();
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

fn random_action(rng: &mut EnvRng, space: &Space) -> Action {
    match space {
        Space::Discrete { names } => {
            Action::Discrete(rng.below(names.len().max(1) as u64) as usize)
        }
        Space::Box { low, high } => Action::Continuous(
            low.iter()
                .zip(high)
                .map(|(&l, &h)| {
                    // Unbounded boxes sample a unit normal-ish range instead of infinity.
                    let (l, h) = (
                        if l.is_finite() { l } else { -1.0 },
                        if h.is_finite() { h } else { 1.0 },
                    );
                    rng.uniform(l, h)
                })
                .collect(),
        ),
    }
}

/// Builds the columns step by step, in schema order.
struct Recorder {
    cols: Vec<(String, Column)>,
    lengths: Vec<usize>,
}

impl Recorder {
    /// One column per schema stream, plus `obs` (of `obs_width`) when the
    /// schema has none, so every recording carries the observations.
    fn new(schema: &Schema, obs_width: usize) -> Self {
        let mut cols: Vec<(String, Column)> = schema
            .streams
            .iter()
            .map(|s| {
                let data = match s.ty {
                    StreamType::Discrete(_) => ColumnData::I64(Vec::new()),
                    StreamType::Bool => ColumnData::Bool(Vec::new()),
                    _ => ColumnData::F64(Vec::new()),
                };
                (
                    s.name.clone(),
                    Column {
                        width: s.ty.width(),
                        data,
                    },
                )
            })
            .collect();
        if schema.stream("obs").is_none() {
            let data = ColumnData::F64(Vec::new());
            cols.push((
                "obs".into(),
                Column {
                    width: obs_width,
                    data,
                },
            ));
        }
        Recorder {
            cols,
            lengths: Vec::new(),
        }
    }

    fn push(
        &mut self,
        schema: &Schema,
        action: &Action,
        obs: &[f64],
        step: &env::Step,
    ) -> Result<(), String> {
        for (name, col) in &mut self.cols {
            let value = match name.as_str() {
                // An env may report the action it played (Atari: the ALE id).
                "action" => match step.info.iter().find(|(n, _)| *n == "action") {
                    Some((_, v)) => v.clone(),
                    None => match action {
                        Action::Discrete(a) => StreamValue::Id(*a as i64),
                        Action::Continuous(v) => StreamValue::Vector(v.clone()),
                    },
                },
                "obs" => StreamValue::Vector(obs.to_vec()),
                "reward" => StreamValue::Number(step.reward),
                other => match step.info.iter().find(|(n, _)| *n == other) {
                    Some((_, v)) => v.clone(),
                    None => {
                        return Err(format!(
                            "env `{}` did not report stream `{other}`",
                            schema.name
                        ))
                    }
                },
            };
            match (&mut col.data, value) {
                (ColumnData::F64(d), StreamValue::Number(x)) if col.width == 1 => d.push(x),
                (ColumnData::F64(d), StreamValue::Vector(v)) if v.len() == col.width => d.extend(v),
                (ColumnData::I64(d), StreamValue::Id(x)) => d.push(x),
                (ColumnData::Bool(d), StreamValue::Bool(b)) => d.push(b),
                (_, v) => {
                    return Err(format!(
                        "stream `{name}`: value {v:?} does not fit its schema type"
                    ))
                }
            }
        }
        Ok(())
    }

    fn finish(self) -> TrajSet {
        TrajSet {
            episode_lengths: self.lengths,
            columns: self.cols.into_iter().collect(),
        }
    }
}
