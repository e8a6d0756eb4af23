//! The population loop (Algorithm 1) on any backbone: synchronous rounds in
//! which every agent plays `round_steps` vector steps on its envs and its
//! backbone learns from them (agents in parallel on a rayon pool; each
//! agent owns its envs and seeded RNG streams, so results do not depend on
//! scheduling), then the population steps — monitor, λ and the diversity
//! signal for the next round, PBT, metrics, the archive and the resume
//! state — run in agent order.

mod evaluate;
mod monitor;
mod pbt;

pub use evaluate::{evaluate_agent, EvalPlan};
pub use monitor::Monitor;

use super::backbone::{self, Actor, Backbone, DiversitySignal, Guide, Losses, Round};
use super::config::{Loaded, Method, TrainConfig};
use super::experience::{ActorError, Envs, Episode, Timing};
use super::rundir::Prepared;
use super::rundir::{self, AgentState, State};
use super::schedule::lambdas;
use super::setup::{open_run_dir, Setup};
use super::TrainError;
use crate::diversity::Matrix;
use crate::score::{ArchiveWriter, Record};
use crate::seeded::{rng_for, splitmix};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to run.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Continue the run in this directory from its last checkpoint.
    pub resume: Option<PathBuf>,
    /// A fresh run into a directory holding a run moves that run aside
    /// (`NAME.old-N`) instead of refusing.
    pub overwrite: bool,
    /// Stop (as if killed) after this many updates of this process; for tests.
    pub stop_after: Option<u64>,
    /// Draw the progress bar (on a terminal).
    pub progress: bool,
}

/// What a finished (or stopped) run reports.
#[derive(Debug, Clone)]
pub struct Summary {
    pub run_dir: PathBuf,
    pub method: Method,
    pub steps: u64,
    pub updates: u64,
    pub seconds: f64,
    pub env_steps_per_s: f64,
    pub returns: Vec<f64>,
    pub div: Option<f64>,
    pub archive_records: usize,
    pub finished: bool,
}

fn internal(e: impl std::fmt::Display) -> TrainError {
    TrainError::Internal(e.to_string())
}

/// Runs (or resumes) a training run; see the module docs.
pub fn train(loaded: &Loaded, opts: &Options) -> Result<Summary, TrainError> {
    let setup = Setup::prepare(loaded)?;
    // Held (with its lock) until the run ends.
    let dir = open_run_dir(loaded, &setup.spec, opts.resume.as_deref(), opts.overwrite)?;
    let mut pop = Population::new(loaded, &setup, &dir)?;
    pop.run(opts)
}

/// Everything one run's rounds read and write.
struct Population<'a> {
    cfg: &'a TrainConfig,
    setup: &'a Setup<'a>,
    run_dir: PathBuf,
    agents: Vec<Box<dyn Backbone>>,
    envs: Vec<Envs>,
    eval_envs: Vec<Box<dyn crate::env::Env>>,
    monitor: Monitor,
    state: State,
    archive: ArchiveWriter,
    metrics: std::fs::File,
    metrics_path: PathBuf,
    pool: rayon::ThreadPool,
    /// Env steps per agent per round.
    per_round: u64,
}

/// One round's inputs, fixed before the agents play it.
struct RoundPlan {
    lambdas: Vec<f64>,
    div: Option<f64>,
    signals: Vec<Option<DiversitySignal>>,
    /// Per agent, its guidance coefficient (0: not guided).
    coefs: Vec<f64>,
    /// The best agent and its frozen policy, when someone is guided.
    guide: Option<(usize, Box<dyn Actor>)>,
}

/// What one agent's round gave.
type Played = (Losses, Vec<Episode>, Timing);

impl<'a> Population<'a> {
    fn new(
        loaded: &'a Loaded,
        setup: &'a Setup<'a>,
        dir: &Prepared,
    ) -> Result<Population<'a>, TrainError> {
        let cfg = &loaded.config;
        let n = cfg.population.0;
        let e = cfg.env.num_envs.0;
        let mut agents = (0..n)
            .map(|j| {
                backbone::build(
                    cfg,
                    setup.dims.clone(),
                    e,
                    &mut rng_for(cfg.seed, &[1, j as u64]),
                )
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(internal)?;
        let mut monitor = Monitor::new(n, cfg.monitor.window.0);
        let archive_path = dir.dir.join("archive.jsonl");
        let metrics_path = dir.dir.join("metrics.jsonl");
        let pop_state = if dir.resume_point {
            Self::resume(&dir.dir, &mut agents, &mut monitor)?
        } else {
            State {
                iteration: 0,
                steps: 0,
                next_archive: cfg.archive.every.0 as u64,
                next_exploit: cfg.pbt.interval.0 as u64,
                tensors: String::new(),
                agents: vec![],
                experience: vec![],
            }
        };
        let archive = ArchiveWriter::open(&archive_path, &setup.bd_names)
            .map_err(|x| TrainError::Io(x.to_string()))?;
        let metrics = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&metrics_path)
            .map_err(|x| TrainError::Io(format!("{}: {x}", metrics_path.display())))?;
        let (envs, eval_envs) = Self::make_envs(cfg, setup, pop_state.iteration)?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(cfg.threads)
            .build()
            .map_err(internal)?;
        let per_round = (e * agents[0].round_steps()) as u64;
        Ok(Population {
            cfg,
            setup,
            run_dir: dir.dir.clone(),
            agents,
            envs,
            eval_envs,
            monitor,
            state: pop_state,
            archive,
            metrics,
            metrics_path,
            pool,
            per_round,
        })
    }

    /// Restores the agents and the monitor from the resume point and drops
    /// the archive and metrics lines written after it.
    fn resume(
        run_dir: &Path,
        agents: &mut [Box<dyn Backbone>],
        monitor: &mut Monitor,
    ) -> Result<State, TrainError> {
        let state = rundir::load_state(run_dir, agents).map_err(TrainError::Io)?;
        for (w, s) in monitor.windows.iter_mut().zip(&state.agents) {
            *w = s.window.clone();
        }
        for f in ["archive.jsonl", "metrics.jsonl"] {
            rundir::truncate_jsonl(&run_dir.join(f), state.steps).map_err(TrainError::Io)?;
        }
        Ok(state)
    }

    /// Every agent's training envs and its evaluation env. Envs start fresh
    /// episodes at every (re)start, seeded by the start point `epoch`.
    #[allow(clippy::type_complexity)]
    fn make_envs(
        cfg: &TrainConfig,
        setup: &Setup,
        epoch: u64,
    ) -> Result<(Vec<Envs>, Vec<Box<dyn crate::env::Env>>), TrainError> {
        let e = cfg.env.num_envs.0;
        let mut envs = Vec::new();
        let mut eval_envs = Vec::new();
        for j in 0..cfg.population.0 {
            let group = (0..e)
                .map(|_| setup.make_env())
                .collect::<Result<Vec<_>, _>>()?;
            let seeds: Vec<u64> = (0..e)
                .map(|k| splitmix(cfg.seed ^ ((j as u64) << 40 ^ (k as u64) << 20 ^ epoch)))
                .collect();
            envs.push(Envs::new(group, &setup.encoder, &seeds).map_err(|x| setup.actor_error(x))?);
            eval_envs.push(setup.make_env()?);
        }
        Ok((envs, eval_envs))
    }

    fn run(&mut self, opts: &Options) -> Result<Summary, TrainError> {
        let total = self.cfg.total_steps.0 as u64;
        let bar = progress_bar(opts.progress, total);
        bar.set_position(self.state.steps.min(total));
        let started = Instant::now();
        let mut updates = 0u64;
        let mut last_div = None;
        let mut records = archive_len(&self.run_dir.join("archive.jsonl"));
        let n = self.agents.len() as u64;
        while self.state.steps < total {
            if opts.stop_after.is_some_and(|k| updates >= k) {
                break;
            }
            let round = Instant::now();
            let plan = self.plan_round()?;
            last_div = plan.div.or(last_div);
            let played = self.play_round(&plan)?;
            let (losses, timing) = self.take_results(played)?;
            self.state.steps += self.per_round;
            self.state.iteration += 1;
            updates += 1;
            let exploits = self.pbt_step()?;
            let secs = round.elapsed().as_secs_f64();
            self.write_metrics(&plan, &losses, &exploits, &timing, secs)?;
            if self.state.steps >= self.state.next_archive || self.state.steps >= total {
                records += self.archive_point()?;
            }
            let rate =
                (updates * self.per_round * n) as f64 / started.elapsed().as_secs_f64().max(1e-9);
            bar.set_position(self.state.steps.min(total));
            bar.set_message(self.progress_message(rate, &plan));
        }
        bar.finish_and_clear();
        let seconds = started.elapsed().as_secs_f64();
        Ok(Summary {
            run_dir: self.run_dir.clone(),
            method: self.cfg.method,
            steps: self.state.steps,
            updates,
            seconds,
            env_steps_per_s: (updates * self.per_round * n) as f64 / seconds.max(1e-9),
            returns: self.monitor.returns(),
            div: last_div,
            archive_records: records,
            finished: self.state.steps >= total,
        })
    }

    /// λ (eq. 9), the diversity gradient ∂f/∂B̂ at the monitor's running
    /// BDs, and guidance's frozen copy of the best agent as it is before
    /// this round's updates (taken only when someone is guided).
    fn plan_round(&self) -> Result<RoundPlan, TrainError> {
        let cfg = self.cfg;
        let n = self.agents.len();
        let returns = self.monitor.returns();
        let lam = match cfg.method {
            Method::QsdPbt => lambdas(
                cfg.lambda.lambda0.0,
                cfg.lambda.t0.0,
                self.state.steps as f64,
                &returns,
                cfg.lambda.adaptive,
            ),
            _ => vec![0.0; n],
        };
        let bds = self.monitor.bds(self.setup.bd_names.len());
        let (div, grad) = if self.monitor.ready() && n >= 2 {
            let b = Matrix::from_rows(&bds).map_err(internal)?;
            let (d, g) = self
                .setup
                .measure
                .try_value_and_grad(&b)
                .map_err(internal)?;
            (Some(d), Some(g))
        } else {
            (None, None)
        };
        let signals = (0..n)
            .map(|j| match (&grad, cfg.method) {
                (Some(g), Method::QsdPbt) if lam[j] > 0.0 => Some(DiversitySignal {
                    lambda: lam[j],
                    grad: g.row(j).to_vec(),
                }),
                _ => None,
            })
            .collect();
        let coefs = cfg.guidance.coefficients(&returns);
        let best = (0..n).max_by(|&a, &b| returns[a].total_cmp(&returns[b]).then(b.cmp(&a)));
        let guide = match best {
            Some(b) if coefs.iter().any(|&c| c > 0.0) => Some((
                b,
                self.agents[b]
                    .snapshot()
                    .map_err(|x| internal(format!("guidance: {x}")))?,
            )),
            _ => None,
        };
        Ok(RoundPlan {
            lambdas: lam,
            div,
            signals,
            coefs,
            guide,
        })
    }

    /// Every agent plays its round (in parallel).
    fn play_round(
        &mut self,
        plan: &RoundPlan,
    ) -> Result<Vec<Result<Played, ActorError>>, TrainError> {
        let (seed, iter) = (self.cfg.seed, self.state.iteration);
        let layout = &self.setup.layout;
        let agents = &mut self.agents;
        let envs = &mut self.envs;
        Ok(self.pool.install(|| {
            agents
                .par_iter_mut()
                .zip(envs.par_iter_mut())
                .enumerate()
                .map(|(j, (agent, envs))| {
                    let guide = match &plan.guide {
                        Some((b, src)) if *b != j && plan.coefs[j] > 0.0 => Some(Guide {
                            coef: plan.coefs[j],
                            actor: src.as_ref(),
                        }),
                        _ => None,
                    };
                    let round = Round {
                        signal: plan.signals[j].as_ref(),
                        guide,
                    };
                    let mut rng = rng_for(seed, &[2, j as u64, iter]);
                    play(agent.as_mut(), envs, layout, &round, &mut rng)
                })
                .collect()
        }))
    }

    /// The agents' results in agent order: errors and non-finite losses stop
    /// the run; episodes go to the monitor.
    fn take_results(
        &mut self,
        played: Vec<Result<Played, ActorError>>,
    ) -> Result<(Vec<Losses>, Timing), TrainError> {
        let mut losses = Vec::with_capacity(played.len());
        let mut timing = Timing::default();
        for (j, r) in played.into_iter().enumerate() {
            let (ls, eps, tm) = r.map_err(|x| self.setup.actor_error(x))?;
            if !ls.all_finite() {
                let list: Vec<String> = ls.0.iter().map(|(k, v)| format!("{k} {v}")).collect();
                return Err(TrainError::Diverged(format!(
                    "agent {j}'s losses are not finite at update {} ({}); {} and start a new run",
                    self.state.iteration + 1,
                    list.join(", "),
                    self.agents[j].divergence_hint()
                )));
            }
            self.monitor.push(j, &eps);
            losses.push(ls);
            timing.add(&tm);
        }
        Ok((losses, timing))
    }

    /// PBT's truncation selection when it is due (`method: pbt`).
    fn pbt_step(&mut self) -> Result<Vec<(usize, usize)>, TrainError> {
        let s = &mut self.state;
        if self.cfg.method != Method::Pbt || s.steps < s.next_exploit || !self.monitor.ready() {
            return Ok(Vec::new());
        }
        while s.next_exploit <= s.steps {
            s.next_exploit += self.cfg.pbt.interval.0 as u64;
        }
        pbt::exploit(&mut self.agents, &mut self.monitor, self.cfg, s.iteration).map_err(internal)
    }

    fn write_metrics(
        &mut self,
        plan: &RoundPlan,
        losses: &[Losses],
        exploits: &[(usize, usize)],
        timing: &Timing,
        secs: f64,
    ) -> Result<(), TrainError> {
        let n = self.agents.len() as u64;
        let line = serde_json::json!({
            "step": self.state.steps,
            "update": self.state.iteration,
            "R": self.monitor.returns(),
            "bd": self.monitor.bds(self.setup.bd_names.len()),
            "div": plan.div,
            "lambda": plan.lambdas,
            "losses": losses,
            "exploit": exploits,
            "seconds": {"round": secs, "env": timing.env, "inference": timing.inference,
                        "encoder": timing.encoder, "learn": timing.learn},
            "env_steps_per_s": (self.per_round * n) as f64 / secs.max(1e-9),
        });
        writeln!(self.metrics, "{line}")
            .map_err(|x| TrainError::Io(format!("{}: {x}", self.metrics_path.display())))
    }

    /// Evaluates and checkpoints every agent, appends the archive records
    /// and writes the resume point. Returns the records written.
    fn archive_point(&mut self) -> Result<usize, TrainError> {
        let every = self.cfg.archive.every.0 as u64;
        let s = &mut self.state;
        while s.next_archive <= s.steps {
            s.next_archive += every;
        }
        let step = s.steps;
        let evals = self.evaluate_all(step);
        for (j, r) in evals.into_iter().enumerate() {
            let (quality, bd) = r.map_err(|x| self.setup.actor_error(x))?;
            let ck = format!("ckpt/a{j}_s{step}.safetensors");
            rundir::save_checkpoint(&self.run_dir.join(&ck), &self.agents[j].parameters())
                .map_err(TrainError::Io)?;
            self.archive
                .append(&Record {
                    agent: j as u64,
                    step,
                    quality,
                    bd,
                    checkpoint: Some(ck),
                })
                .map_err(|x| TrainError::Io(x.to_string()))?;
        }
        self.archive
            .sync()
            .map_err(|x| TrainError::Io(x.to_string()))?;
        self.metrics
            .sync_data()
            .map_err(|x| TrainError::Io(format!("{}: {x}", self.metrics_path.display())))?;
        self.state.agents = self
            .agents
            .iter()
            .zip(&self.monitor.windows)
            .map(|(a, w)| AgentState::of(a.as_ref(), w.clone()))
            .collect();
        rundir::save_state(&self.run_dir, &self.agents, self.state.clone())
            .map_err(TrainError::Io)?;
        Ok(self.agents.len())
    }

    /// Every agent's archive evaluation at `step` (in parallel).
    fn evaluate_all(&mut self, step: u64) -> Vec<Result<(f64, Vec<f64>), ActorError>> {
        let cfg = self.cfg;
        let setup = self.setup;
        let actors: Vec<&dyn Actor> = self.agents.iter().map(|a| a.actor()).collect();
        let eval_envs = &mut self.eval_envs;
        self.pool.install(|| {
            actors
                .par_iter()
                .zip(eval_envs.par_iter_mut())
                .enumerate()
                .map(|(j, (actor, env))| {
                    let mut rng = rng_for(cfg.seed, &[3, j as u64, step]);
                    let seed = splitmix(cfg.seed ^ 0xE7A1 ^ (j as u64) << 32 ^ step);
                    evaluate_agent(
                        *actor,
                        env.as_mut(),
                        &setup.layout,
                        &setup.evaluator,
                        &EvalPlan {
                            episodes: cfg.archive.eval_episodes.0,
                            seed,
                            greedy: cfg.archive.deterministic,
                        },
                        &mut rng,
                    )
                })
                .collect()
        })
    }

    fn progress_message(&self, rate: f64, plan: &RoundPlan) -> String {
        let rets = self.monitor.returns();
        let n = rets.len() as f64;
        let mean_r = rets.iter().sum::<f64>() / n;
        let best_r = rets.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean_l = plan.lambdas.iter().sum::<f64>() / n;
        format!(
            "{rate:.0} env steps/s  R mean {mean_r:.2} best {best_r:.2}  Div {}  λ {mean_l:.3}",
            plan.div.map_or("-".into(), |d| format!("{d:.3}"))
        )
    }
}

/// One agent's round: `round_steps` vector steps, each acted, stepped and
/// observed. Returns the round's (last) losses, the finished episodes and
/// the time split.
fn play(
    agent: &mut dyn Backbone,
    envs: &mut Envs,
    layout: &super::rows::RowLayout,
    round: &Round<'_>,
    rng: &mut rand::rngs::ChaCha8Rng,
) -> Result<Played, ActorError> {
    let mut timing = Timing::default();
    let mut losses = Losses::default();
    let mut episodes = Vec::new();
    for _ in 0..agent.round_steps() {
        let c0 = Instant::now();
        let actions = agent
            .act(envs.obs(), envs.feats(), envs.len(), rng)
            .map_err(|x| ActorError::Env(format!("policy: {x}")))?;
        timing.inference += c0.elapsed().as_secs_f64();
        let (step, eps) = envs.step(actions, layout, &mut timing)?;
        episodes.extend(eps);
        let l0 = Instant::now();
        if let Some(ls) = agent
            .observe(&step, round, rng)
            .map_err(|x| ActorError::Env(format!("update: {x}")))?
        {
            losses = ls;
        }
        timing.learn += l0.elapsed().as_secs_f64();
    }
    Ok((losses, episodes, timing))
}

fn progress_bar(show: bool, total: u64) -> indicatif::ProgressBar {
    let bar = if show {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:30}] {pos}/{len} steps/agent  {msg}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

fn archive_len(path: &Path) -> usize {
    crate::score::read(path).map_or(0, |a| a.records.len())
}
