//! Actors: an agent's envs, one streaming BD encoder per env, the step rows
//! the encoder and the exact evaluator read, and rollout collection.

use super::agent::{Agent, Rollout};
use super::schedule::shape_log;
use crate::compile::Encoder;
use crate::compile::{Batch, Column, ColumnRef, EvalError, Evaluator};
use crate::env::{Action, Env, StreamValue};
use crate::schema::{Schema, StreamType};
use rand::rngs::ChaCha8Rng;

/// Where each schema stream of a step row comes from.
#[derive(Debug, Clone)]
enum Source {
    Action,
    Reward,
    Obs,
    Info(String),
}

#[derive(Debug, Clone)]
pub struct RowLayout {
    fields: Vec<(Source, usize, usize)>,
    pub width: usize,
    schema: Schema,
}

impl RowLayout {
    pub fn new(schema: &Schema) -> RowLayout {
        let mut off = 0;
        let fields = schema
            .streams
            .iter()
            .map(|s| {
                let src = match s.name.as_str() {
                    "action" => Source::Action,
                    "reward" => Source::Reward,
                    "obs" => Source::Obs,
                    other => Source::Info(other.to_string()),
                };
                let w = s.ty.width();
                let f = (src, off, w);
                off += w;
                f
            })
            .collect();
        RowLayout {
            fields,
            width: off,
            schema: schema.clone(),
        }
    }

    /// Fills `row` for one step: `obs` is the observation the action was chosen in.
    pub fn fill(
        &self,
        row: &mut [f64],
        action: &Action,
        obs: &[f64],
        step: &crate::env::Step,
    ) -> Result<(), String> {
        for (src, off, w) in &self.fields {
            let dst = &mut row[*off..*off + *w];
            let put = |dst: &mut [f64], v: &[f64]| -> Result<(), String> {
                if v.len() != dst.len() {
                    return Err(format!(
                        "a stream has width {}, expected {}",
                        v.len(),
                        dst.len()
                    ));
                }
                dst.copy_from_slice(v);
                Ok(())
            };
            match src {
                // The env's own report wins: Atari maps a minimal-set index to its
                // ALE id, and the `.bd` schema speaks ALE ids (`action has LEFT`).
                Source::Action => match (step.info.iter().find(|(n, _)| *n == "action"), action) {
                    (Some((_, StreamValue::Id(id))), _) => put(dst, &[*id as f64])?,
                    (_, Action::Discrete(a)) => put(dst, &[*a as f64])?,
                    (_, Action::Continuous(v)) => put(dst, v)?,
                },
                Source::Reward => put(dst, &[step.reward])?,
                Source::Obs => put(dst, obs)?,
                Source::Info(name) => match step.info.iter().find(|(n, _)| n == name) {
                    Some((_, StreamValue::Number(x))) => put(dst, &[*x])?,
                    Some((_, StreamValue::Bool(b))) => put(dst, &[f64::from(u8::from(*b))])?,
                    Some((_, StreamValue::Id(i))) => put(dst, &[*i as f64])?,
                    Some((_, StreamValue::Vector(v))) => put(dst, v)?,
                    None => {
                        return Err(format!(
                            "env `{}` did not report stream `{name}`",
                            self.schema.name
                        ))
                    }
                },
            }
        }
        Ok(())
    }

    /// Evaluates whole episodes (rows laid end to end) with the exact evaluator.
    pub fn evaluate(
        &self,
        ev: &Evaluator,
        rows: &[f64],
        lengths: &[usize],
    ) -> Result<Vec<Vec<f64>>, EvalError> {
        let steps = rows.len() / self.width.max(1);
        let mut f64s: Vec<Vec<f64>> = Vec::new();
        let mut i64s: Vec<Vec<i64>> = Vec::new();
        let mut bools: Vec<Vec<bool>> = Vec::new();
        let mut kinds = Vec::new();
        for (s, (_, off, w)) in self.schema.streams.iter().zip(&self.fields) {
            let col = |k: usize| (0..steps).map(move |t| rows[t * self.width + off + k]);
            match s.ty {
                StreamType::Discrete(_) => {
                    i64s.push(col(0).map(|x| x as i64).collect());
                    kinds.push((1, i64s.len() - 1, *w));
                }
                StreamType::Bool => {
                    bools.push(col(0).map(|x| x != 0.0).collect());
                    kinds.push((2, bools.len() - 1, *w));
                }
                _ => {
                    let v: Vec<f64> = (0..steps)
                        .flat_map(|t| {
                            rows[t * self.width + off..t * self.width + off + w]
                                .iter()
                                .copied()
                        })
                        .collect();
                    f64s.push(v);
                    kinds.push((0, f64s.len() - 1, *w));
                }
            }
        }
        let columns = kinds
            .iter()
            .map(|&(k, i, w)| {
                let data = match k {
                    0 => ColumnRef::F64(&f64s[i]),
                    1 => ColumnRef::I64(&i64s[i]),
                    _ => ColumnRef::Bool(&bools[i]),
                };
                Some(Column { data, width: w })
            })
            .collect();
        ev.evaluate(&Batch {
            episode_lengths: lengths,
            columns,
        })
    }
}

/// Seconds spent per phase (summed over agents), for `metrics.jsonl` and the benchmark.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Timing {
    pub env: f64,
    pub inference: f64,
    pub encoder: f64,
    pub learn: f64,
}

impl Timing {
    pub fn add(&mut self, o: &Timing) {
        self.env += o.env;
        self.inference += o.inference;
        self.encoder += o.encoder;
        self.learn += o.learn;
    }
}

/// A finished training episode.
#[derive(Debug, Clone)]
pub struct Episode {
    pub ret: f64,
    pub bd: Vec<f64>,
}

/// An agent's envs mid-episode.
pub struct Actor {
    pub envs: Vec<Box<dyn Env>>,
    pub encoders: Vec<Encoder>,
    pub obs: Vec<Vec<f64>>,
    pub returns: Vec<f64>,
    row: Vec<f64>,
    feat: Vec<f32>,
}

/// Why collection stopped.
#[derive(Debug)]
pub enum ActorError {
    Env(String),
    /// A BD was not finite (or selected no step) on a training episode.
    Bd(EvalError),
}

impl Actor {
    pub fn new(
        envs: Vec<Box<dyn Env>>,
        encoder: &Encoder,
        seeds: &[u64],
    ) -> Result<Actor, ActorError> {
        let mut envs = envs;
        let obs = envs
            .iter_mut()
            .zip(seeds)
            .map(|(e, &s)| e.reset(Some(s)).map_err(|e| ActorError::Env(e.to_string())))
            .collect::<Result<Vec<_>, _>>()?;
        let n = envs.len();
        let mut encoders = vec![encoder.clone(); n];
        for e in &mut encoders {
            e.reset();
        }
        Ok(Actor {
            envs,
            encoders,
            obs,
            returns: vec![0.0; n],
            row: vec![0.0; encoder.row_width()],
            feat: vec![0.0; encoder.num_features()],
        })
    }

    fn write_state(&mut self, obs_out: &mut Vec<f32>, feat_out: &mut Vec<f32>) {
        for (o, enc) in self.obs.iter().zip(&self.encoders) {
            obs_out.extend(o.iter().map(|&x| x as f32));
            enc.features(&mut self.feat);
            feat_out.extend_from_slice(&self.feat);
        }
    }

    /// Collects `steps` steps on every env; returns the rollout and the
    /// episodes that finished in it.
    ///
    /// With `bootstrap = Some(γ)`, a time-limit cut (`truncated` without
    /// `terminated`) is not a terminal state: its reward gets `γ · V(s_T)` of
    /// the state it was cut in, so the value does not learn a fake end
    /// (Gymnasium's distinction; the rollout still marks the step as an
    /// episode end for GAE). The BD needs no such term: it is defined on the
    /// episode as played.
    #[allow(clippy::too_many_arguments)]
    pub fn collect(
        &mut self,
        agent: &Agent,
        layout: &RowLayout,
        steps: usize,
        shaping: bool,
        bootstrap: Option<f64>,
        rng: &mut ChaCha8Rng,
        timing: &mut Timing,
    ) -> Result<(Rollout, Vec<Episode>), ActorError> {
        use std::time::Instant;
        let e = self.envs.len();
        let mut ro = Rollout::new(e);
        let mut done_eps = Vec::new();
        for _ in 0..steps {
            let at = ro.obs.len();
            let c0 = Instant::now();
            let mut obs = std::mem::take(&mut ro.obs);
            self.write_state(&mut obs, &mut ro.feats);
            ro.obs = obs;
            let c1 = Instant::now();
            timing.encoder += (c1 - c0).as_secs_f64();
            let (actions, stored, logp) = agent
                .act(&ro.obs[at..], e, rng, false)
                .map_err(|x| ActorError::Env(format!("policy: {x}")))?;
            ro.actions.extend(stored);
            ro.logp.extend(logp);
            timing.inference += c1.elapsed().as_secs_f64();
            for (k, action) in actions.iter().enumerate() {
                let s0 = Instant::now();
                let step = self.envs[k]
                    .step(action)
                    .map_err(|x| ActorError::Env(x.to_string()))?;
                let s1 = Instant::now();
                timing.env += (s1 - s0).as_secs_f64();
                layout
                    .fill(&mut self.row, action, &self.obs[k], &step)
                    .map_err(ActorError::Env)?;
                self.encoders[k].update(&self.row);
                timing.encoder += s1.elapsed().as_secs_f64();
                self.returns[k] += step.reward;
                let mut r = if shaping {
                    shape_log(step.reward)
                } else {
                    step.reward
                };
                if let (Some(gamma), true, false) = (bootstrap, step.truncated, step.terminated) {
                    let cut: Vec<f32> = step.obs.iter().map(|&x| x as f32).collect();
                    let v = agent
                        .values(&cut, 1)
                        .map_err(|x| ActorError::Env(format!("value: {x}")))?;
                    r += gamma * v[0];
                }
                ro.rewards.push(r);
                let done = step.done();
                ro.ends.push(done);
                if done {
                    let bd = self.encoders[k].finalize().map_err(ActorError::Bd)?;
                    done_eps.push(Episode {
                        ret: self.returns[k],
                        bd: bd.clone(),
                    });
                    ro.final_bd.push(bd);
                    self.returns[k] = 0.0;
                    self.encoders[k].reset();
                    self.obs[k] = self.envs[k]
                        .reset(None)
                        .map_err(|x| ActorError::Env(x.to_string()))?;
                } else {
                    ro.final_bd.push(Vec::new());
                    self.obs[k] = step.obs;
                }
            }
            ro.steps += 1;
        }
        let (mut lo, mut lf) = (Vec::new(), Vec::new());
        self.write_state(&mut lo, &mut lf);
        ro.last_obs = lo;
        ro.last_feats = lf;
        Ok((ro, done_eps))
    }
}

/// How an archive evaluation is played.
pub struct EvalPlan {
    pub episodes: usize,
    /// Seed of the first episode's reset (then `seed + 1`, …).
    pub seed: u64,
    /// Greedy actions (argmax / mean) instead of sampling.
    pub greedy: bool,
}

/// Plays `episodes` evaluation episodes and returns (mean return, mean BD by
/// the exact evaluator).
pub fn evaluate_agent(
    agent: &Agent,
    env: &mut dyn Env,
    layout: &RowLayout,
    ev: &Evaluator,
    plan: &EvalPlan,
    rng: &mut ChaCha8Rng,
) -> Result<(f64, Vec<f64>), ActorError> {
    let EvalPlan {
        episodes,
        seed,
        greedy,
    } = *plan;
    let mut rows = Vec::new();
    let mut lengths = Vec::new();
    let mut total = 0.0;
    let mut row = vec![0.0; layout.width];
    for ep in 0..episodes {
        let mut obs = env
            .reset(Some(seed.wrapping_add(ep as u64)))
            .map_err(|x| ActorError::Env(x.to_string()))?;
        let mut len = 0;
        loop {
            let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
            let (actions, _, _) = agent
                .act(&o, 1, rng, greedy)
                .map_err(|x| ActorError::Env(format!("policy: {x}")))?;
            let step = env
                .step(&actions[0])
                .map_err(|x| ActorError::Env(x.to_string()))?;
            layout
                .fill(&mut row, &actions[0], &obs, &step)
                .map_err(ActorError::Env)?;
            rows.extend_from_slice(&row);
            total += step.reward;
            len += 1;
            if step.done() {
                break;
            }
            obs = step.obs;
        }
        lengths.push(len);
    }
    let bds = layout
        .evaluate(ev, &rows, &lengths)
        .map_err(ActorError::Bd)?;
    let l = bds.first().map_or(0, Vec::len);
    let mut mean = vec![0.0; l];
    for b in &bds {
        for (m, x) in mean.iter_mut().zip(b) {
            *m += x / bds.len() as f64;
        }
    }
    Ok((total / episodes as f64, mean))
}

#[cfg(test)]
mod row_tests {
    use super::*;

    #[test]
    fn the_env_reported_action_id_is_recorded() {
        let schema = crate::schema::builtin("atari").expect("atari schema");
        let layout = RowLayout::new(&schema);
        let mut row = vec![0.0; layout.width];
        let mut step = crate::env::Step {
            obs: vec![],
            reward: 1.0,
            terminated: false,
            truncated: false,
            info: vec![
                ("lives", StreamValue::Number(3.0)),
                ("ram", StreamValue::Vector(vec![0.0; 128])),
            ],
        };
        // Without a report, the agent's index is the action.
        layout
            .fill(&mut row, &Action::Discrete(3), &[], &step)
            .unwrap();
        assert_eq!(row[0], 3.0);
        // MsPacMan's minimal-set index 3 is LEFT, ALE id 4.
        step.info.push(("action", StreamValue::Id(4)));
        layout
            .fill(&mut row, &Action::Discrete(3), &[], &step)
            .unwrap();
        assert_eq!(row[0], 4.0);
        assert_eq!(row[1], 1.0);
    }
}

#[cfg(test)]
mod bootstrap_tests {
    use super::*;
    use crate::env::{make, EnvOptions, Space};
    use crate::train::agent::{ActSpace, Dims};
    use crate::train::config::{Activation, PpoConfig};
    use crate::train::nets::{rng_for, NetKind};

    /// An agent, its actor on one env of `id`, and the row layout, for `spec`.
    fn setup(id: &str, spec: &str, max_steps: usize) -> (Agent, Actor, RowLayout) {
        let opts = EnvOptions {
            max_episode_steps: Some(max_steps),
            ..EnvOptions::default()
        };
        let env = make(id, &opts).expect("a built-in env");
        let src = std::fs::read_to_string(spec).expect("a bd_specs file");
        let program = crate::lang::check_source(&src).program.expect("valid");
        let encoder = Encoder::new(program.clone(), max_steps);
        let space = match env.action_space() {
            Space::Discrete { names } => ActSpace::Discrete(names.len()),
            Space::Box { low, high } => ActSpace::Continuous { low, high },
        };
        let dims = Dims {
            obs: env.observation_space().size(),
            feats: encoder.num_features(),
            bds: program.entry_names().len(),
            space,
            hidden: vec![8],
            act: Activation::Tanh,
            kind: NetKind::Mlp,
        };
        let agent = Agent::new(dims, &PpoConfig::default(), &mut rng_for(3, &[])).unwrap();
        let layout = RowLayout::new(&program.schema);
        let actor = Actor::new(vec![env], &encoder, &[11]).unwrap();
        (agent, actor, layout)
    }

    /// The tunnel ends every episode by its time limit: the cut step's
    /// reward is the env's plus γ·V(s_T), the other steps are the env's.
    #[test]
    fn a_time_limit_cut_is_bootstrapped_with_the_value_of_the_cut_state() {
        let (agent, mut actor, layout) = setup("testbed/tunnel", "bd_specs/tunnel.bd", 3);
        let mut rng = rng_for(4, &[]);
        let mut timing = Timing::default();
        let mut plain = make(
            "testbed/tunnel",
            &EnvOptions {
                max_episode_steps: Some(3),
                ..EnvOptions::default()
            },
        )
        .unwrap();
        let (ro, eps) = actor
            .collect(&agent, &layout, 3, false, Some(0.9), &mut rng, &mut timing)
            .unwrap();
        assert_eq!(ro.ends, [false, false, true]);
        assert_eq!(eps.len(), 1);
        // Replay the same actions on a fresh env for the rewards and the cut state.
        plain.reset(Some(11)).unwrap();
        let mut last = None;
        for (s, a) in ro.actions.iter().enumerate() {
            let step = plain.step(&Action::Discrete(*a as usize)).unwrap();
            let extra = if s == 2 {
                let cut: Vec<f32> = step.obs.iter().map(|&x| x as f32).collect();
                0.9 * agent.values(&cut, 1).unwrap()[0]
            } else {
                0.0
            };
            assert!(
                extra.abs() > 0.0 || s < 2,
                "an untrained V is not exactly 0"
            );
            assert_eq!(ro.rewards[s], step.reward + extra, "step {s}");
            last = Some(step);
        }
        let last = last.unwrap();
        assert!(last.truncated && !last.terminated);
    }

    /// CartPole's pole falling is a real end: no bootstrap term there.
    #[test]
    fn a_terminal_step_keeps_its_reward() {
        let (agent, mut actor, layout) = setup("cartpole", "bd_specs/cartpole.bd", 500);
        let mut rng = rng_for(5, &[]);
        let mut timing = Timing::default();
        let (ro, eps) = actor
            .collect(
                &agent,
                &layout,
                200,
                false,
                Some(0.9),
                &mut rng,
                &mut timing,
            )
            .unwrap();
        assert!(
            !eps.is_empty(),
            "a random policy drops the pole within 200 steps"
        );
        // Every CartPole reward is 1, terminal or not.
        assert!(ro.rewards.iter().all(|&r| r == 1.0));
    }
}
