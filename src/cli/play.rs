//! Playing an env from a source of actions (a file, random, a trained
//! policy) and recording every schema stream: what `qsd rollout` writes and
//! what `qsd cross-eval` evaluates, one loop so both see the same episodes.

use crate::env::{self, Action, Env, EnvRng, Space, StepValue, StreamSource};
use crate::schema::{Schema, StreamType};
use crate::train::policy::Policy;
use crate::traj::{Column, ColumnData, TrajSet};
use rand::rngs::ChaCha8Rng;

/// An exit code and a message.
pub(crate) type Fail = (u8, String);

/// How `qsd rollout` and `qsd cross-eval` end: the summary on stdout and
/// exit 0, or `error: MESSAGE` on stderr and the failure's exit code.
pub(super) fn exit(result: Result<String, Fail>) -> std::process::ExitCode {
    match result {
        Ok(summary) => {
            println!("{summary}");
            std::process::ExitCode::SUCCESS
        }
        Err((code, msg)) => {
            eprintln!("error: {msg}");
            std::process::ExitCode::from(code)
        }
    }
}

/// Where the next action comes from.
pub(crate) enum Source {
    File(Vec<Action>),
    Random(Box<EnvRng>),
    Policy(Box<(Policy, ChaCha8Rng)>),
}

/// What was played.
pub(crate) struct Played {
    pub set: TrajSet,
    /// The return of each episode (the last one possibly cut short).
    pub returns: Vec<f64>,
    pub steps: usize,
}

/// Most values a recording holds (8 GiB as f64): the bound on what
/// `qsd rollout --steps` and episodes that never end can ask for, since the
/// whole recording is in memory until it is written. The longest built-in
/// episode fits: Atari's 27,000 agent steps of 28,355 values (the 28,224
/// observation recorded beside its 131 stream values: 766 million).
pub(super) const MAX_RECORDED_VALUES: usize = 1 << 30;

/// The most steps of `env` a recording may hold: [`MAX_RECORDED_VALUES`]
/// over the values one step records, and that width.
pub(super) fn step_limit(env: &dyn Env) -> (usize, usize) {
    let width = Recorder::new(&env.schema(), env.observation_space().size()).width();
    (MAX_RECORDED_VALUES / width.max(1), width)
}

/// Plays from `reset(Some(seed))` until `max_steps` steps or `max_episodes`
/// episodes (later episodes continue the env's RNG), or a file runs out.
/// Reaching [`step_limit`] first is an error.
pub(crate) fn play(
    env: &mut dyn Env,
    source: &mut Source,
    seed: u64,
    max_steps: usize,
    max_episodes: usize,
    greedy: bool,
) -> Result<Played, Fail> {
    let ends = (max_steps, max_episodes, MAX_RECORDED_VALUES);
    play_within(env, source, seed, ends, greedy, &mut |_| Ok(()))
}

/// What sees the env after every reset and every step (`qsd render` takes
/// its pictures there), so a rendered episode is the one [`play`] plays.
pub(crate) type Observe<'a> = &'a mut dyn FnMut(&mut dyn Env) -> Result<(), Fail>;

/// [`play`], with `observe` called after every reset and every step.
pub(crate) fn play_observed(
    env: &mut dyn Env,
    source: &mut Source,
    seed: u64,
    (max_steps, max_episodes): (usize, usize),
    greedy: bool,
    observe: Observe<'_>,
) -> Result<Played, Fail> {
    let ends = (max_steps, max_episodes, MAX_RECORDED_VALUES);
    play_within(env, source, seed, ends, greedy, observe)
}

/// [`play`] with the ends as (steps, episodes, recorded values).
fn play_within(
    env: &mut dyn Env,
    source: &mut Source,
    seed: u64,
    (max_steps, max_episodes, max_values): (usize, usize, usize),
    greedy: bool,
    observe: Observe<'_>,
) -> Result<Played, Fail> {
    let invalid = |e: &dyn std::fmt::Display| (1u8, e.to_string());
    let schema = env.schema();
    let space = env.action_space();
    let mut rec = Recorder::new(&schema, env.observation_space().size());
    let limit = max_values / rec.width().max(1);
    let mut obs = env.reset(Some(seed)).map_err(|e| invalid(&e))?;
    observe(env)?;
    let mut returns = vec![0.0];
    let mut ep_len = 0usize;
    let mut t = 0usize;
    while t < max_steps && rec.lengths.len() < max_episodes {
        if t == limit {
            return Err(past_limit(
                &schema.name,
                (limit, max_values),
                rec.width(),
                max_steps,
            ));
        }
        let action = match source {
            Source::File(v) => match v.get(t) {
                Some(a) => a.clone(),
                None => break,
            },
            Source::Random(rng) => random_action(rng, &space),
            Source::Policy(p) => {
                p.0.act(&obs, &mut p.1, greedy)
                    .map_err(|m| (1, format!("step {t}: {m}")))?
            }
        };
        let step = env
            .step(&action)
            .map_err(|e| (1, format!("step {t}: {e}")))?;
        rec.push(&schema, &action, &obs, &step)
            .map_err(|m| (1, m))?;
        observe(env)?;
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
                observe(env)?;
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
    Ok(Played {
        set: rec.finish(),
        returns,
        steps: t,
    })
}

/// The error for a recording that reached its [`step_limit`] with steps or
/// episodes still to play.
fn past_limit(env: &str, (limit, values): (usize, usize), width: usize, max_steps: usize) -> Fail {
    let asked = if max_steps == usize::MAX {
        "its episodes had not ended".to_string()
    } else {
        format!("--steps asked for {max_steps}")
    };
    (
        2,
        format!(
            "the recording reached the limit of {limit} steps of `{env}` ({width} values each, \
             {values} values in all) and {asked}; give fewer --steps or \
             --episodes, or a --max-episode-steps"
        ),
    )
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
    /// Each column's name, where its value comes from, and its data.
    cols: Vec<(String, StreamSource, Column)>,
    lengths: Vec<usize>,
}

impl Recorder {
    /// One column per schema stream, plus `obs` (of `obs_width`) when the
    /// schema has none, so every recording carries the observations.
    fn new(schema: &Schema, obs_width: usize) -> Self {
        let mut cols: Vec<(String, StreamSource, Column)> = schema
            .streams
            .iter()
            .map(|s| {
                let data = match s.ty {
                    StreamType::Discrete(_) => ColumnData::I64(Vec::new()),
                    StreamType::Bool => ColumnData::Bool(Vec::new()),
                    _ => ColumnData::F64(Vec::new()),
                };
                let width = s.ty.width();
                (
                    s.name.clone(),
                    StreamSource::of(&s.name),
                    Column { width, data },
                )
            })
            .collect();
        if schema.stream("obs").is_none() {
            let data = ColumnData::F64(Vec::new());
            let width = obs_width;
            cols.push(("obs".into(), StreamSource::Obs, Column { width, data }));
        }
        Recorder {
            cols,
            lengths: Vec::new(),
        }
    }

    /// The values one step records.
    fn width(&self) -> usize {
        self.cols.iter().map(|(_, _, c)| c.width).sum()
    }

    fn push(
        &mut self,
        schema: &Schema,
        action: &Action,
        obs: &[f64],
        step: &env::Step,
    ) -> Result<(), String> {
        for (name, src, col) in &mut self.cols {
            let value = src
                .value(action, obs, step)
                .ok_or_else(|| format!("env `{}` did not report stream `{name}`", schema.name))?;
            match (&mut col.data, value) {
                (ColumnData::F64(d), StepValue::Number(x)) if col.width == 1 => d.push(x),
                (ColumnData::F64(d), StepValue::Vector(v)) if v.len() == col.width => {
                    d.extend_from_slice(v)
                }
                (ColumnData::I64(d), StepValue::Id(x)) => d.push(x),
                (ColumnData::Bool(d), StepValue::Bool(b)) => d.push(b),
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
            columns: self.cols.into_iter().map(|(n, _, c)| (n, c)).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_stops_with_an_error_at_its_value_limit() {
        let opts = env::EnvOptions::default();
        let mut tunnel = env::make("testbed/tunnel", &opts).expect("tunnel");
        let mut source = Source::File(vec![Action::Discrete(0); 500]);
        let (_, width) = step_limit(tunnel.as_ref());
        // Room for 10 steps: the tunnel's episodes last 128.
        let ends = (usize::MAX, 1, 10 * width);
        let err = play_within(
            tunnel.as_mut(),
            &mut source,
            0,
            ends,
            false,
            &mut |_| Ok(()),
        )
        .err()
        .expect("past the limit");
        assert_eq!(err.0, 2);
        let says =
            format!("reached the limit of 10 steps of `testbed/tunnel` ({width} values each");
        assert!(err.1.contains(&says), "{}", err.1);
        assert!(err.1.contains("its episodes had not ended"), "{}", err.1);
        let mut source = Source::File(vec![Action::Discrete(0); 500]);
        let ten = play_within(
            tunnel.as_mut(),
            &mut source,
            0,
            (10, 1, 10 * width),
            false,
            &mut |_| Ok(()),
        );
        assert_eq!(ten.map(|p| p.steps).ok(), Some(10));
    }
}
