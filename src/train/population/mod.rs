//! The population loop (Algorithm 1) on any backbone: synchronous rounds in
//! which every agent plays `round_steps` vector steps on its envs and its
//! backbone learns from them (agents in parallel on a rayon pool; each
//! agent owns its envs and seeded RNG streams, so results do not depend on
//! scheduling), then the population steps — monitor, λ and the diversity
//! signal for the next round, PBT, metrics, the archive and the resume
//! state — run in agent order. Across MPI ranks (`train_on`, `ranks`) each
//! rank plays its block of agents and the population steps run on every
//! rank from the same all-gathered numbers; rank 0 writes the run directory.

mod archive_point;
mod carried;
mod evaluate;
pub mod methods;
mod monitor;
mod play;
mod ranks;

pub use evaluate::{evaluate_agent, EvalPlan, Evaluation};
pub use monitor::Monitor;

use super::backbone::{self, Actor, Backbone, Guide, Losses, PolicyTerm, Round};
use super::config::{BdCredit, Loaded, Method, TrainConfig};
use super::experience::{ActorError, Envs, Episode, Step, Timing};
use super::rundir::{self, AgentState, State};
use super::sensitivity::ActionEffect;
use super::setup::{open_run_dir, Setup};
use super::TrainError;
use crate::comm::Comm;
use crate::diversity::Matrix;
use crate::score::{ArchiveWriter, Record};
use crate::seeded::{env_seed, rng_for, stream};
use methods::{After, Begin, PopulationMethod};
use ranks::{Ranks, RoundRow};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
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
    /// Validate the config, the spec, the env and the measure, then return
    /// without touching the run directory or training (`qsd train --check`).
    pub check_only: bool,
    /// Envs from this source instead of the registry (the Python binding's
    /// `qsd.train(config, env_fn=…)`); `None` for `qsd train`.
    pub envs: Option<crate::env::CustomEnvs>,
    /// Set (by the Python binding's Ctrl-C) to stop the run: each agent
    /// stops at its next vector step, the round in progress is dropped and
    /// the run ends as if killed there, its last resume point intact (one
    /// process; with several MPI ranks a stop must reach every rank).
    pub interrupt: Option<Arc<AtomicBool>>,
}

/// Whether `opts.interrupt` has been set.
fn interrupted(stop: Option<&AtomicBool>) -> bool {
    stop.is_some_and(|s| s.load(Ordering::Relaxed))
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
    /// An archive method's evaluation env steps in this process's run (all
    /// agents); they are in `env_steps_per_s`. 0 for the other methods.
    pub eval_env_steps: u64,
    pub finished: bool,
    /// Stopped by [`Options::interrupt`].
    pub interrupted: bool,
    /// The step (per agent) of the run's last resume point, where `--resume`
    /// continues; `None` before the first.
    pub resume_point: Option<u64>,
}

impl Summary {
    /// What `check_only` returns: nothing ran.
    fn checked(method: Method, agents: usize) -> Summary {
        Summary {
            run_dir: PathBuf::new(),
            method,
            steps: 0,
            updates: 0,
            seconds: 0.0,
            env_steps_per_s: 0.0,
            returns: vec![0.0; agents],
            div: None,
            archive_records: 0,
            eval_env_steps: 0,
            finished: false,
            interrupted: false,
            resume_point: None,
        }
    }
}

fn internal(e: impl std::fmt::Display) -> TrainError {
    TrainError::Internal(e.to_string())
}

/// Runs (or resumes) a training run in this process; see the module docs.
pub fn train(loaded: &Loaded, opts: &Options) -> Result<Summary, TrainError> {
    train_on(loaded, opts, &Comm::single())
}

/// Runs (or resumes) a training run as one of `comm`'s ranks (`mpirun -n K
/// qsd train`; docs/scale.md): this rank plays its block of agents and rank
/// 0 writes the run directory. With several ranks, an error on one rank must
/// end the job (`Comm::abort`, as `qsd train` does): the others would wait
/// for it in the next exchange.
pub fn train_on(loaded: &Loaded, opts: &Options, comm: &Comm) -> Result<Summary, TrainError> {
    let ranks = Ranks::new(comm, loaded.config.population.0)?;
    let setup = Setup::prepare_with(loaded, opts.envs.clone())?;
    // The method's checks against the spec (an archive's cells and bounds).
    build_method(loaded, &setup)?;
    if opts.check_only {
        let cfg = &loaded.config;
        return Ok(Summary::checked(cfg.method, cfg.population.0));
    }
    ranks.check_inputs(loaded.src.as_bytes(), &setup.spec.bytes)?;
    // Rank 0 alone opens the run directory, and holds it (with its lock)
    // until the run ends.
    let dir = match ranks.is_root() {
        true => Some(open_run_dir(
            loaded,
            &setup.spec,
            opts.resume.as_deref(),
            opts.overwrite,
        )?),
        false => None,
    };
    let (path, resumed) =
        ranks.share_run_dir(dir.as_ref().map(|d| (d.dir.as_path(), d.resume_point)))?;
    let mut pop = Population::new(loaded, &setup, &path, resumed, &ranks)?;
    pop.run(opts)
}

/// The run's population method; a problem with its settings against the
/// spec is a config error at its key.
fn build_method(loaded: &Loaded, setup: &Setup) -> Result<Box<dyn PopulationMethod>, TrainError> {
    let bounds = methods::qd_archive::spec_bounds(&setup.spec.program);
    methods::build(&loaded.config, &setup.dims, &bounds)
        .map_err(|(key, message)| TrainError::Config(loaded.error_at(&key, message)))
}

/// Everything one run's rounds read and write.
struct Population<'a> {
    cfg: &'a TrainConfig,
    setup: &'a Setup<'a>,
    run_dir: PathBuf,
    /// This rank's agents (`ranks.mine`), their envs and evaluation envs.
    agents: Vec<Box<dyn Backbone>>,
    envs: Vec<Envs>,
    eval_envs: Vec<Box<dyn crate::env::Env>>,
    /// Every agent's, on every rank.
    monitor: Monitor,
    state: State,
    ranks: &'a Ranks<'a>,
    /// Rank 0's writers.
    archive: Option<ArchiveWriter>,
    metrics: Option<std::fs::File>,
    metrics_path: PathBuf,
    pool: rayon::ThreadPool,
    /// Env steps per agent per round.
    per_round: u64,
    /// The population method (`method:`), with what it carries across rounds.
    method: Box<dyn PopulationMethod>,
}

/// The loop's own inputs to a round, fixed before the agents play it (the
/// method's are in the method).
struct RoundPlan {
    div: Option<f64>,
    /// Per agent, its guidance coefficient (0: not guided).
    coefs: Vec<f64>,
    /// The best agent and its frozen policy, when someone is guided.
    guide: Option<(usize, Box<dyn Actor>)>,
}

/// What one agent's round gave: its losses, episodes, time split, the
/// observations at the method's picks, and its vector steps when the
/// method takes them ([`PopulationMethod::takes_steps`]).
pub(crate) struct Played {
    losses: Losses,
    episodes: Vec<Episode>,
    timing: Timing,
    picked: Vec<f32>,
    steps: Vec<Step>,
}

impl<'a> Population<'a> {
    fn new(
        loaded: &'a Loaded,
        setup: &'a Setup<'a>,
        path: &Path,
        resumed: bool,
        ranks: &'a Ranks<'a>,
    ) -> Result<Population<'a>, TrainError> {
        let cfg = &loaded.config;
        let n = cfg.population.0;
        let e = cfg.env.num_envs.0;
        let root = ranks.is_root();
        let mut method = build_method(loaded, setup)?;
        let agents = ranks
            .mine
            .clone()
            .map(|j| {
                backbone::build(
                    cfg,
                    setup.dims.clone(),
                    e,
                    method.needs(),
                    &mut rng_for(cfg.seed, &[stream::AGENT_INIT, j as u64]),
                )
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(internal)?;
        let mut pop_state = State {
            iteration: 0,
            steps: 0,
            next_archive: cfg.archive.every_steps(cfg.total_steps),
            tensors: String::new(),
            agents: vec![],
            experience: vec![],
            method: Default::default(),
            legacy_next_exploit: None,
            eval_steps: 0,
        };
        let mut agents = agents;
        let mut monitor = Monitor::new(n, cfg.monitor.window.0);
        let archive_path = path.join("archive.jsonl");
        let metrics_path = path.join("metrics.jsonl");
        let mut saved = None;
        if resumed {
            let (st, tensors) = ranks.resume(path, &mut agents)?;
            pop_state = st;
            method
                .restore(&pop_state.method_scalars(), &tensors)
                .map_err(|e| {
                    TrainError::Io(format!("{}: {e}", rundir::state_path(path).display()))
                })?;
            for (w, s) in monitor.windows.iter_mut().zip(&pop_state.agents) {
                *w = s.window.clone();
            }
            if root {
                rundir::truncate_jsonl(&archive_path, pop_state.steps).map_err(TrainError::Io)?;
                rundir::truncate_jsonl(&metrics_path, pop_state.steps).map_err(TrainError::Io)?;
            }
            saved = Some(tensors);
        }
        let (archive, metrics) = match root {
            true => (
                Some(
                    ArchiveWriter::open(&archive_path, &setup.bd_names)
                        .map_err(|x| TrainError::Io(x.to_string()))?,
                ),
                Some(
                    std::fs::OpenOptions::new()
                        .create(true)
                        .append(true)
                        .open(&metrics_path)
                        .map_err(|x| TrainError::Io(format!("{}: {x}", metrics_path.display())))?,
                ),
            ),
            false => (None, None),
        };
        let (mut envs, eval_envs) = Self::make_envs(
            cfg,
            setup,
            method.as_ref(),
            ranks.mine.clone(),
            pop_state.iteration,
        )?;
        if let Some(tensors) = saved {
            let file = path.join("state").join(&pop_state.tensors);
            let how = carried::restore(&mut envs, &tensors, ranks.mine.start, &file)?;
            if let (carried::Restored::Fresh(why), true) = (how, root) {
                eprintln!(
                    "warning: {}: {why}: the envs start fresh episodes, so the resumed run is \
                     valid but not identical to an uninterrupted one",
                    file.display()
                );
            }
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(cfg.threads)
            .build()
            .map_err(internal)?;
        let per_round = (e * agents[0].round_steps()) as u64;
        Ok(Population {
            cfg,
            setup,
            run_dir: path.to_path_buf(),
            agents,
            envs,
            eval_envs,
            monitor,
            state: pop_state,
            ranks,
            archive,
            metrics,
            metrics_path,
            pool,
            per_round,
            method,
        })
    }

    /// Every agent's training envs and its evaluation env. Envs start fresh
    /// episodes, seeded by the start point `epoch`; a resume then puts back
    /// the episodes they were playing (`carried`).
    #[allow(clippy::type_complexity)]
    fn make_envs(
        cfg: &TrainConfig,
        setup: &Setup,
        method: &dyn PopulationMethod,
        agents: std::ops::Range<usize>,
        epoch: u64,
    ) -> Result<(Vec<Envs>, Vec<Box<dyn crate::env::Env>>), TrainError> {
        let e = cfg.env.num_envs.0;
        let mut envs = Vec::new();
        let mut eval_envs = Vec::new();
        for j in agents {
            let group = setup.make_batch(e)?;
            let seeds: Vec<u64> = (0..e)
                .map(|k| env_seed::training(cfg.seed, j, k, epoch))
                .collect();
            let batch =
                Envs::new(group, &setup.encoder, &seeds).map_err(|x| setup.actor_error(x))?;
            let batch = match cfg.bd_estimator.credit {
                BdCredit::Dense => batch.with_dense_bd(),
                BdCredit::Terminal => batch,
            };
            let schema = &setup.encoder.program().schema;
            envs.push(match exact_action_effect(cfg, method.needs()) {
                Some(ActionEffect::Episode) => batch
                    .with_action_sensitivity(schema, &setup.encoder)
                    .map_err(TrainError::Env)?,
                Some(ActionEffect::Step) => batch
                    .with_step_effects(schema, &setup.encoder)
                    .map_err(TrainError::Env)?,
                None => batch,
            });
            eval_envs.push(setup.make_env()?);
        }
        Ok((envs, eval_envs))
    }

    fn run(&mut self, opts: &Options) -> Result<Summary, TrainError> {
        let total = self.cfg.total_steps.0 as u64;
        let bar = progress_bar(opts.progress && self.ranks.is_root(), total);
        bar.set_position(self.budget_spent().min(total));
        let started = Instant::now();
        let mut updates = 0u64;
        let mut last_div = None;
        let mut records = match self.ranks.is_root() {
            true => archive_len(&self.run_dir.join("archive.jsonl")),
            false => 0,
        };
        let n = self.ranks.n() as u64;
        let stop = opts.interrupt.as_deref();
        let mut resume_point = (self.state.steps > 0).then_some(self.state.steps);
        let eval_at_start = self.state.eval_steps;
        while self.budget_spent() < total {
            if opts.stop_after.is_some_and(|k| updates >= k) || interrupted(stop) {
                break;
            }
            let round = Instant::now();
            let plan = self.plan_round()?;
            last_div = plan.div.or(last_div);
            let played = self.play_round(&plan, stop)?;
            if interrupted(stop) {
                // The round is cut short: dropped, as a kill would.
                break;
            }
            let (losses, timing, picked, played) = self.take_results(played)?;
            self.state.steps += self.per_round;
            self.state.iteration += 1;
            updates += 1;
            let (cfg, dims, needs) = (self.cfg, &self.setup.dims, self.method.needs());
            let fresh = |rng: &mut rand::rngs::ChaCha8Rng| {
                backbone::build(cfg, dims.clone(), cfg.env.num_envs.0, needs, rng)
            };
            self.method.end_round(&mut After {
                steps: self.state.steps,
                iteration: self.state.iteration,
                agents: &mut self.agents,
                ranks: self.ranks,
                monitor: &mut self.monitor,
                picked,
                played,
                fresh: &fresh,
            })?;
            let secs = round.elapsed().as_secs_f64();
            // The metrics line follows the archive point's evaluation, so
            // an archive method's QD metrics and evaluation steps include
            // this round's generation.
            let evals =
                match self.state.steps >= self.state.next_archive || self.budget_spent() >= total {
                    true => Some(self.evaluate_point()?),
                    false => None,
                };
            self.write_metrics(&plan, losses.as_deref(), &timing, secs)?;
            if let Some(evals) = evals {
                records += self.record_point(evals)?;
                resume_point = Some(self.state.steps);
            }
            let rate =
                (updates * self.per_round * n) as f64 / started.elapsed().as_secs_f64().max(1e-9);
            bar.set_position(self.budget_spent().min(total));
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
            env_steps_per_s: (updates * self.per_round * n + self.state.eval_steps - eval_at_start)
                as f64
                / seconds.max(1e-9),
            returns: self.monitor.returns(),
            div: last_div,
            archive_records: records,
            eval_env_steps: self.state.eval_steps - eval_at_start,
            finished: self.budget_spent() >= total,
            interrupted: interrupted(stop),
            resume_point,
        })
    }

    /// The diversity ∂Div/∂B̂ at the monitor's running BDs, the method's
    /// round inputs ([`PopulationMethod::begin_round`]), and guidance's
    /// frozen copy of the best agent as it is before this round's updates
    /// (taken only when someone is guided).
    fn plan_round(&mut self) -> Result<RoundPlan, TrainError> {
        let n = self.ranks.n();
        let returns = self.monitor.returns();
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
        self.method.begin_round(&Begin {
            steps: self.state.steps,
            iteration: self.state.iteration,
            returns: &returns,
            div_grad: grad.as_ref(),
            bds: &bds,
            measure: &self.setup.measure,
            agents: &self.agents,
            ranks: self.ranks,
        })?;
        let (coefs, guide) = self.plan_guide(&returns)?;
        Ok(RoundPlan { div, coefs, guide })
    }

    /// Guidance (`guidance:`, any method): per agent its coefficient, and
    /// the best agent's frozen policy when someone is guided.
    #[allow(clippy::type_complexity)]
    fn plan_guide(
        &self,
        returns: &[f64],
    ) -> Result<(Vec<f64>, Option<(usize, Box<dyn Actor>)>), TrainError> {
        let cfg = self.cfg;
        let n = self.ranks.n();
        let coefs = cfg.guidance.coefficients(returns);
        let best = (0..n).max_by(|&a, &b| returns[a].total_cmp(&returns[b]).then(b.cmp(&a)));
        let guide = match best {
            Some(b) if coefs.iter().any(|&c| c > 0.0) => {
                let shell = || {
                    let rank = self.ranks.comm.rank() as u64;
                    let rng = &mut rng_for(cfg.seed, &[stream::GUIDE_SHELL, rank]);
                    let needs = self.method.needs();
                    backbone::build(cfg, self.setup.dims.clone(), cfg.env.num_envs.0, needs, rng)
                };
                self.ranks
                    .guide(b, &coefs, &self.agents, shell)?
                    .map(|g| (b, g))
            }
            _ => None,
        };
        Ok((coefs, guide))
    }

    /// Every agent plays its round (in parallel).
    fn play_round(
        &mut self,
        plan: &RoundPlan,
        stop: Option<&AtomicBool>,
    ) -> Result<Vec<Result<Played, ActorError>>, TrainError> {
        let (seed, iter) = (self.cfg.seed, self.state.iteration);
        let layout = &self.setup.layout;
        let first = self.ranks.mine.start;
        let (n, steps) = (self.ranks.n(), self.agents[0].round_steps());
        let num_envs = self.cfg.env.num_envs.0;
        let method = self.method.as_ref();
        let agents = &mut self.agents;
        let envs = &mut self.envs;
        Ok(self.pool.install(|| {
            agents
                .par_iter_mut()
                .zip(envs.par_iter_mut())
                .enumerate()
                .map(|(i, (agent, envs))| {
                    let j = first + i;
                    let mut terms = method.terms(j);
                    if let Some((b, src)) = &plan.guide {
                        if *b != j && plan.coefs[j] > 0.0 {
                            terms.push(PolicyTerm::Imitate(Guide {
                                coef: plan.coefs[j],
                                actor: src.as_ref(),
                            }));
                        }
                    }
                    let round = Round::new(terms).map_err(ActorError::Env)?;
                    let picks = method.picks(j, n, iter, steps, num_envs);
                    let mut rng = rng_for(seed, &[stream::AGENT_ROUND, j as u64, iter]);
                    let how = play::How {
                        round: &round,
                        picks: &picks,
                        stop,
                        learns: method.learns(),
                        keep_steps: method.takes_steps(),
                    };
                    play::play(agent.as_mut(), envs, layout, how, &mut rng)
                })
                .collect()
        }))
    }

    /// The agents' results in agent order: errors and non-finite losses stop
    /// the run; every agent's episodes (all-gathered) go to the monitor, the
    /// losses to rank 0 (`None` elsewhere), and every agent's picked
    /// observations are returned (all-gathered, agent order), with this
    /// rank's agents' steps (empty unless the method takes them).
    #[allow(clippy::type_complexity)]
    fn take_results(
        &mut self,
        played: Vec<Result<Played, ActorError>>,
    ) -> Result<(Option<Vec<Losses>>, Timing, Vec<Vec<f64>>, Vec<Vec<Step>>), TrainError> {
        let mut losses = Vec::with_capacity(played.len());
        let mut rows = Vec::with_capacity(played.len());
        let mut steps = Vec::with_capacity(played.len());
        let first = self.ranks.mine.start;
        for (i, r) in played.into_iter().enumerate() {
            let j = first + i;
            let Played {
                losses: ls,
                episodes: eps,
                timing: tm,
                picked: probes,
                steps: st,
            } = r.map_err(|x| self.setup.actor_error(x))?;
            steps.push(st);
            if !ls.all_finite() {
                let list: Vec<String> = ls.0.iter().map(|(k, v)| format!("{k} {v}")).collect();
                return Err(TrainError::Diverged(format!(
                    "agent {j}'s losses are not finite at update {} ({}); {} and start a new run",
                    self.state.iteration + 1,
                    list.join(", "),
                    self.agents[i].divergence_hint()
                )));
            }
            losses.push(ls);
            rows.push(RoundRow {
                episodes: eps,
                timing: tm,
                probes: probes.into_iter().map(f64::from).collect(),
            });
        }
        let mut timing = Timing::default();
        let all = self.ranks.all_gather_round(&rows)?;
        for (j, row) in all.iter().enumerate() {
            self.monitor.push(j, &row.episodes);
            timing.add(&row.timing);
        }
        let picked: Vec<Vec<f64>> = all.into_iter().map(|r| r.probes).collect();
        Ok((self.ranks.gather_losses(&losses)?, timing, picked, steps))
    }

    /// Rank 0's line of `metrics.jsonl` (with several ranks, `comm`: this
    /// rank's bytes and seconds in exchanges since the last line).
    fn write_metrics(
        &mut self,
        plan: &RoundPlan,
        losses: Option<&[Losses]>,
        timing: &Timing,
        secs: f64,
    ) -> Result<(), TrainError> {
        let comm = self.ranks.exchanged_since_last();
        let (Some(out), Some(losses)) = (self.metrics.as_mut(), losses) else {
            return Ok(());
        };
        let n = self.ranks.n() as u64;
        let mut line = serde_json::json!({
            "step": self.state.steps,
            "update": self.state.iteration,
            "R": self.monitor.returns(),
            "bd": self.monitor.bds(self.setup.bd_names.len()),
            "div": plan.div,
            "lambda": vec![0.0; n as usize],
            "losses": losses,
            "exploit": Vec::<(usize, usize)>::new(),
            "seconds": {"round": secs, "env": timing.env, "inference": timing.inference,
                        "encoder": timing.encoder, "learn": timing.learn},
            "env_steps_per_s": (self.per_round * n) as f64 / secs.max(1e-9),
        });
        if crate::train::config::has_archive(self.cfg.method) {
            // Its evaluations so far, this round's archive point's included.
            line["eval_env_steps"] = self.state.eval_steps.into();
        }
        if let Some(fields) = line.as_object_mut() {
            self.method.report(fields);
        }
        if self.ranks.split.ranks() > 1 {
            line["comm"] = serde_json::json!({"bytes": comm.0, "seconds": comm.1});
        }
        writeln!(out, "{line}")
            .map_err(|x| TrainError::Io(format!("{}: {x}", self.metrics_path.display())))
    }

    fn progress_message(&self, rate: f64, plan: &RoundPlan) -> String {
        let rets = self.monitor.returns();
        let n = rets.len() as f64;
        let mean_r = rets.iter().sum::<f64>() / n;
        let best_r = rets.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        format!(
            "{rate:.0} env steps/s  R mean {mean_r:.2} best {best_r:.2}  Div {}  {}",
            plan.div.map_or("-".into(), |d| format!("{d:.3}")),
            self.method.progress()
        )
    }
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

/// How the run's agents' envs measure the action's exact effect, if the
/// agents push with it (`td3.action_gradient` or `ppo.action_gradient`
/// other than `learned`, under a method that pushes with the BD
/// estimator): per episode, or per step (`ppo.action_effect: step`).
fn exact_action_effect(cfg: &TrainConfig, needs: backbone::Needs) -> Option<ActionEffect> {
    let (how, effect) = match cfg.backbone {
        crate::train::config::Backbone::Td3 => (
            cfg.td3.as_ref().map(|t| t.action_gradient),
            ActionEffect::Episode,
        ),
        crate::train::config::Backbone::Ppo => {
            (Some(cfg.ppo.action_gradient), cfg.ppo.action_effect)
        }
    };
    (how.is_some_and(|h| h.uses_exact()) && needs.bd_estimator).then_some(effect)
}
