//! The training loop (Algorithm 1 with a PPO backbone): synchronous rounds in
//! which every agent collects a rollout and updates (agents in parallel on a
//! rayon pool; each agent owns its envs and seeded RNG streams, so results
//! do not depend on scheduling), then the monitor, PBT, the archive and the
//! resume state are handled in agent order.

use super::actor::{evaluate_agent, Actor, ActorError, Episode, EvalPlan, RowLayout, Timing};
use super::agent::{Agent, Dims, DiversityPush, Guide, Losses};
use super::config::{Loaded, Method};
use super::nets::rng_for;
use super::rundir::{self, AgentState, State};
use super::schedule::lambdas;
use super::TrainError;
use crate::compile::{Encoder, Evaluator};
use crate::diag::{self, Style};
use crate::diversity::Matrix;
use crate::env;
use crate::score::{ArchiveWriter, Record};
use rayon::prelude::*;
use std::collections::VecDeque;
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
    /// Validate the config, the spec, the env and the measure, then return
    /// without touching the run directory or training (`qsd train --check`).
    pub check_only: bool,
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
            finished: false,
        }
    }
}

/// The monitor: running averages of each agent's return and final BDs.
struct Monitor {
    windows: Vec<VecDeque<(f64, Vec<f64>)>>,
    cap: usize,
}

impl Monitor {
    fn push(&mut self, j: usize, eps: &[Episode]) {
        for e in eps {
            let w = &mut self.windows[j];
            w.push_back((e.ret, e.bd.clone()));
            while w.len() > self.cap {
                w.pop_front();
            }
        }
    }
    fn ready(&self) -> bool {
        self.windows.iter().all(|w| !w.is_empty())
    }
    fn returns(&self) -> Vec<f64> {
        self.windows
            .iter()
            .map(|w| w.iter().map(|x| x.0).sum::<f64>() / w.len().max(1) as f64)
            .collect()
    }
    fn bds(&self, l: usize) -> Vec<Vec<f64>> {
        self.windows
            .iter()
            .map(|w| {
                let mut m = vec![0.0; l];
                for (_, b) in w {
                    for (x, y) in m.iter_mut().zip(b) {
                        *x += y / w.len() as f64;
                    }
                }
                m
            })
            .collect()
    }
}

fn internal(e: impl std::fmt::Display) -> TrainError {
    TrainError::Internal(e.to_string())
}

/// Runs (or resumes) a training run; see the module docs.
pub fn train(loaded: &Loaded, opts: &Options) -> Result<Summary, TrainError> {
    let cfg = &loaded.config;
    // --- the spec, the env, the measure -------------------------------------
    let bd_path = loaded.bd_path();
    let bd_file = bd_path.display().to_string();
    let bytes = crate::lang::read_spec(&bd_path).map_err(|e| {
        let at = loaded.place(&["bd"]);
        TrainError::Io(format!("{at}: cannot read the BD spec `{bd_file}`: {e}"))
    })?;
    let checked = crate::lang::check_bytes(&bytes);
    let program = match (&checked.program, checked.has_errors()) {
        (Some(p), false) => p.clone(),
        _ => {
            let errors = checked.diagnostics.iter().filter(|d| d.is_error());
            let text = diag::render_all(errors, &bd_file, &checked.source, Style::PLAIN);
            return Err(TrainError::Spec(text));
        }
    };
    let env_opts = cfg.env.options();
    let make = || {
        env::make(&cfg.env.id, &env_opts)
            .map_err(|e| TrainError::Config(loaded.error_at(&["env", "id"], e.to_string())))
    };
    let probe = make()?;
    let schema = probe.schema();
    if program.schema.name != schema.name && program.schema.name != "<inline>" {
        return Err(TrainError::Config(loaded.error_at(
            &["bd"],
            format!(
                "the spec {bd_file} is for env `{}`, the config trains on `{}` (schema `{}`)",
                program.schema.name, cfg.env.id, schema.name
            ),
        )));
    }
    if program.schema != schema && program.schema.name != "<inline>" {
        return Err(TrainError::Spec(format!(
            "{bd_file}: its `{}` schema differs from the env's",
            schema.name
        )));
    }
    let bd_names = program.entry_names();
    let measure = loaded.measure(&bd_names).map_err(TrainError::Config)?;
    let obs_dim = probe.observation_space().size();
    loaded
        .check_obs_width(obs_dim)
        .map_err(TrainError::Config)?;
    let horizon = cfg.env.max_episode_steps.map_or(1000, |c| c.0);
    let encoder = Encoder::new(program.clone(), horizon);
    let evaluator = Evaluator::new(program.clone());
    let layout = RowLayout::new(&schema);
    if layout.width != encoder.row_width() {
        return Err(internal("the encoder's step row does not match the schema"));
    }
    let dims = Dims::for_run(cfg, probe.as_ref(), &encoder, bd_names.len());
    let n = cfg.population.0;
    let e = cfg.env.num_envs.0;
    let t_roll = cfg.ppo.rollout_steps.0;
    let per_update = (e * t_roll) as u64;
    let total = cfg.total_steps.0 as u64;

    if opts.check_only {
        return Ok(Summary::checked(cfg.method, n));
    }

    // --- the run directory ---------------------------------------------------
    let run = match &opts.resume {
        Some(d) => rundir::prepare_resume(d, loaded, &bytes, &program)?,
        None => {
            let dir = rundir::fresh_path(loaded)?;
            rundir::prepare_fresh(&dir, opts.overwrite, loaded, &bytes, &program)?
        }
    };
    let (run_dir, _lock) = (run.dir, run.lock);
    let io = |p: &Path, e: std::io::Error| TrainError::Io(format!("{}: {e}", p.display()));

    // --- the population -------------------------------------------------------
    let mut agents = (0..n)
        .map(|j| {
            Agent::new(
                dims.clone(),
                &cfg.ppo,
                &mut rng_for(cfg.seed, &[1, j as u64]),
            )
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(internal)?;
    let mut monitor = Monitor {
        windows: vec![VecDeque::new(); n],
        cap: cfg.monitor.window.0,
    };
    let every = cfg.archive.every.0 as u64;
    let mut state = State {
        iteration: 0,
        steps: 0,
        next_archive: every,
        next_exploit: cfg.pbt.interval.0 as u64,
        tensors: String::new(),
        agents: vec![],
    };
    let archive_path = run_dir.join("archive.jsonl");
    let metrics_path = run_dir.join("metrics.jsonl");
    if run.resume_point {
        state = rundir::load_state(&run_dir, &mut agents).map_err(TrainError::Io)?;
        for (w, s) in monitor.windows.iter_mut().zip(&state.agents) {
            *w = s.window.clone();
        }
        rundir::truncate_jsonl(&archive_path, state.steps).map_err(TrainError::Io)?;
        rundir::truncate_jsonl(&metrics_path, state.steps).map_err(TrainError::Io)?;
    }
    let mut archive =
        ArchiveWriter::open(&archive_path, &bd_names).map_err(|x| TrainError::Io(x.to_string()))?;
    let mut metrics = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&metrics_path)
        .map_err(|x| io(&metrics_path, x))?;
    // Envs start fresh episodes at every (re)start, seeded by the start point.
    let epoch = state.iteration;
    let mut actors = Vec::with_capacity(n);
    let mut eval_envs = Vec::with_capacity(n);
    for j in 0..n {
        let envs = (0..e).map(|_| make()).collect::<Result<Vec<_>, _>>()?;
        let seeds: Vec<u64> = (0..e)
            .map(|k| {
                super::nets::splitmix(cfg.seed ^ ((j as u64) << 40 ^ (k as u64) << 20 ^ epoch))
            })
            .collect();
        actors.push(
            Actor::new(envs, &encoder, &seeds)
                .map_err(|x| actor_error(x, &bd_file, &checked.source))?,
        );
        eval_envs.push(make()?);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.threads)
        .build()
        .map_err(internal)?;

    let bar = if opts.progress {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{elapsed_precise} [{bar:30}] {pos}/{len} steps/agent  {msg}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_position(state.steps.min(total));

    let started = Instant::now();
    let mut updates = 0u64;
    let mut env_steps_done = 0u64;
    let mut last_div = None;
    let mut records = archive_len(&archive_path);
    let l = bd_names.len();
    while state.steps < total {
        if opts.stop_after.is_some_and(|k| updates >= k) {
            break;
        }
        let round = Instant::now();
        let t = state.steps as f64;
        let returns = monitor.returns();
        let lam = match cfg.method {
            Method::QsdPbt => lambdas(
                cfg.lambda.lambda0.0,
                cfg.lambda.t0.0,
                t,
                &returns,
                cfg.lambda.adaptive,
            ),
            _ => vec![0.0; n],
        };
        let bds = monitor.bds(l);
        let (div, grad) = if monitor.ready() && n >= 2 {
            let b = Matrix::from_rows(&bds).map_err(internal)?;
            let (d, g) = measure.try_value_and_grad(&b).map_err(internal)?;
            (Some(d), Some(g))
        } else {
            (None, None)
        };
        last_div = div.or(last_div);
        let pushes: Vec<Option<DiversityPush>> = (0..n)
            .map(|j| match (&grad, cfg.method) {
                (Some(g), Method::QsdPbt) if lam[j] > 0.0 => Some(DiversityPush {
                    lambda: lam[j],
                    grad: g.row(j).to_vec(),
                }),
                _ => None,
            })
            .collect();
        let iter = state.iteration;
        // Guidance reads the best agent's policy as it was before this
        // round's updates: a frozen copy, taken only when someone is guided.
        let coefs = cfg.guidance.coefficients(&returns);
        let best = (0..n).max_by(|&a, &b| returns[a].total_cmp(&returns[b]).then(b.cmp(&a)));
        let guide_src = match best {
            Some(b) if coefs.iter().any(|&c| c > 0.0) => Some((
                b,
                agents[b]
                    .snapshot(&cfg.ppo)
                    .map_err(|x| internal(format!("guidance: {x}")))?,
            )),
            _ => None,
        };
        type Out = (Losses, Vec<Episode>, Timing);
        let results: Vec<Result<Out, ActorError>> = pool.install(|| {
            agents
                .par_iter_mut()
                .zip(actors.par_iter_mut())
                .zip(pushes.par_iter())
                .enumerate()
                .map(|(j, ((agent, actor), push))| {
                    let mut rng = rng_for(cfg.seed, &[2, j as u64, iter]);
                    let shaping = cfg.ppo.reward_shaping == super::config::RewardShaping::Log;
                    let bootstrap = cfg.ppo.bootstrap_truncated.then_some(cfg.ppo.gamma.0);
                    let mut timing = Timing::default();
                    let (ro, eps) = actor.collect(
                        agent,
                        &layout,
                        t_roll,
                        shaping,
                        bootstrap,
                        &mut rng,
                        &mut timing,
                    )?;
                    let guide = match &guide_src {
                        Some((b, src)) if *b != j && coefs[j] > 0.0 => Some(Guide {
                            coef: coefs[j],
                            targets: src
                                .policy_outputs(&ro.obs, ro.envs * ro.steps)
                                .map_err(|x| ActorError::Env(format!("guidance: {x}")))?,
                        }),
                        _ => None,
                    };
                    let l0 = Instant::now();
                    let losses = agent
                        .update(
                            &ro,
                            &cfg.ppo,
                            push.as_ref(),
                            cfg.lambda.normalize_diversity,
                            guide.as_ref(),
                            &mut rng,
                        )
                        .map_err(|x| ActorError::Env(format!("update: {x}")))?;
                    timing.learn = l0.elapsed().as_secs_f64();
                    Ok((losses, eps, timing))
                })
                .collect()
        });
        let mut losses = Vec::with_capacity(n);
        let mut timing = Timing::default();
        for (j, r) in results.into_iter().enumerate() {
            let (ls, eps, tm) = r.map_err(|x| actor_error(x, &bd_file, &checked.source))?;
            if ![ls.policy, ls.value, ls.bd, ls.entropy]
                .iter()
                .all(|x| x.is_finite())
            {
                return Err(TrainError::Diverged(format!(
                    "agent {j}'s losses are not finite at update {} (policy {}, value {}, bd {}); \
                     lower `ppo.learning_rate` or `lambda.lambda0`, or scale the rewards \
                     (`ppo.reward_shaping: log`) and start a new run",
                    state.iteration + 1,
                    ls.policy,
                    ls.value,
                    ls.bd
                )));
            }
            monitor.push(j, &eps);
            losses.push(ls);
            timing.add(&tm);
        }
        state.steps += per_update;
        state.iteration += 1;
        updates += 1;
        env_steps_done += per_update * n as u64;

        // PBT: truncation selection and perturbation.
        let mut exploits = Vec::new();
        if cfg.method == Method::Pbt && state.steps >= state.next_exploit && monitor.ready() {
            while state.next_exploit <= state.steps {
                state.next_exploit += cfg.pbt.interval.0 as u64;
            }
            exploits =
                exploit(&mut agents, &mut monitor, cfg, state.iteration).map_err(internal)?;
        }

        let secs = round.elapsed().as_secs_f64();
        let rets = monitor.returns();
        let line = serde_json::json!({
            "step": state.steps,
            "update": state.iteration,
            "R": rets,
            "bd": monitor.bds(l),
            "div": div,
            "lambda": lam,
            "losses": losses,
            "exploit": exploits,
            "seconds": {"round": secs, "env": timing.env, "inference": timing.inference,
                        "encoder": timing.encoder, "learn": timing.learn},
            "env_steps_per_s": (per_update * n as u64) as f64 / secs.max(1e-9),
        });
        writeln!(metrics, "{line}").map_err(|x| io(&metrics_path, x))?;

        // The archive and the resume point.
        let last = state.steps >= total;
        if state.steps >= state.next_archive || last {
            while state.next_archive <= state.steps {
                state.next_archive += every;
            }
            let step = state.steps;
            let evals: Vec<Result<(f64, Vec<f64>), ActorError>> = pool.install(|| {
                agents
                    .par_iter()
                    .zip(eval_envs.par_iter_mut())
                    .enumerate()
                    .map(|(j, (agent, env))| {
                        let mut rng = rng_for(cfg.seed, &[3, j as u64, step]);
                        let seed =
                            super::nets::splitmix(cfg.seed ^ 0xE7A1 ^ (j as u64) << 32 ^ step);
                        evaluate_agent(
                            agent,
                            env.as_mut(),
                            &layout,
                            &evaluator,
                            &EvalPlan {
                                episodes: cfg.archive.eval_episodes.0,
                                seed,
                                greedy: cfg.archive.deterministic,
                            },
                            &mut rng,
                        )
                    })
                    .collect()
            });
            for (j, r) in evals.into_iter().enumerate() {
                let (quality, bd) = r.map_err(|x| actor_error(x, &bd_file, &checked.source))?;
                let ck = format!("ckpt/a{j}_s{step}.safetensors");
                rundir::save_checkpoint(&run_dir.join(&ck), &agents[j]).map_err(TrainError::Io)?;
                archive
                    .append(&Record {
                        agent: j as u64,
                        step,
                        quality,
                        bd,
                        checkpoint: Some(ck),
                    })
                    .map_err(|x| TrainError::Io(x.to_string()))?;
                records += 1;
            }
            archive.sync().map_err(|x| TrainError::Io(x.to_string()))?;
            metrics.sync_data().map_err(|x| io(&metrics_path, x))?;
            state.agents = agents
                .iter()
                .zip(&monitor.windows)
                .map(|(a, w)| AgentState {
                    lr: a.opt.lr,
                    entropy_coef: a.entropy_coef,
                    adam_t: a.opt.t,
                    window: w.clone(),
                })
                .collect();
            rundir::save_state(&run_dir, &agents, state.clone()).map_err(TrainError::Io)?;
        }

        let mean_r = rets.iter().sum::<f64>() / n as f64;
        let best_r = rets.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean_l = lam.iter().sum::<f64>() / n as f64;
        let rate = env_steps_done as f64 / started.elapsed().as_secs_f64().max(1e-9);
        bar.set_position(state.steps.min(total));
        bar.set_message(format!(
            "{rate:.0} env steps/s  R mean {mean_r:.2} best {best_r:.2}  Div {}  λ {mean_l:.3}",
            div.map_or("-".into(), |d| format!("{d:.3}"))
        ));
    }
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    Ok(Summary {
        run_dir,
        method: cfg.method,
        steps: state.steps,
        updates,
        seconds,
        env_steps_per_s: env_steps_done as f64 / seconds.max(1e-9),
        returns: monitor.returns(),
        div: last_div,
        archive_records: records,
        finished: state.steps >= total,
    })
}

fn archive_len(path: &Path) -> usize {
    crate::score::read(path).map_or(0, |a| a.records.len())
}

fn actor_error(e: ActorError, file: &str, source: &str) -> TrainError {
    match e {
        ActorError::Env(m) => TrainError::Env(m),
        ActorError::Bd(err) => TrainError::Bd(format!(
            "a training episode's BD could not be computed; training stops (fix the spec or guard the expression)\n{}",
            err.render(file, source, Style::PLAIN)
        )),
    }
}

/// Truncation selection: the bottom fraction (by the monitor's running
/// return) copies a random top-fraction agent's parameters, optimizer state
/// and hyperparameters, then perturbs its learning rate and entropy
/// coefficient. Returns the (replaced, source) pairs.
fn exploit(
    agents: &mut [Agent],
    monitor: &mut Monitor,
    cfg: &super::config::TrainConfig,
    iteration: u64,
) -> candle_core::Result<Vec<(usize, usize)>> {
    use rand::Rng;
    let n = agents.len();
    let r = monitor.returns();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| r[b].total_cmp(&r[a]).then(a.cmp(&b)));
    let k = ((n as f64 * cfg.pbt.truncation.0).ceil() as usize).clamp(1, n / 2);
    let mut rng = rng_for(cfg.seed, &[4, iteration]);
    let mut pairs = Vec::new();
    for &bottom in &order[n - k..] {
        let top = order[(rng.next_u64() % k as u64) as usize];
        let src: Vec<candle_core::Tensor> = agents[top]
            .named_vars()
            .iter()
            .map(|(_, v)| v.as_tensor().copy())
            .collect::<candle_core::Result<_>>()?;
        let (m, v, t, lr, ent) = {
            let a = &agents[top];
            (
                a.opt.m.clone(),
                a.opt.v.clone(),
                a.opt.t,
                a.opt.lr,
                a.entropy_coef,
            )
        };
        let f = &cfg.pbt.perturb;
        let pick =
            |rng: &mut rand::rngs::ChaCha8Rng| f[(rng.next_u64() % f.len() as u64) as usize].0;
        let b = &mut agents[bottom];
        for ((_, var), s) in b.named_vars().iter().zip(&src) {
            var.set(s)?;
        }
        b.opt.m = m;
        b.opt.v = v;
        b.opt.t = t;
        b.opt.lr = lr * pick(&mut rng);
        b.entropy_coef = ent * pick(&mut rng);
        monitor.windows[bottom] = monitor.windows[top].clone();
        pairs.push((bottom, top));
    }
    Ok(pairs)
}
