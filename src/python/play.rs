//! `qsd.rollout` and `qsd.cross_eval`: a run's archived policies played
//! again, on the run's registry env or on envs made in Python (`env_fn`, for
//! a run of `qsd.train(env_fn=…)`), with the CLI's play loop (`cli::play`):
//! on a registry env the episodes are those of `qsd rollout --policy` /
//! `qsd cross-eval` with the same seed.

use super::train::{take_raised, PySource, Raised};
use crate::cli::cross_eval;
use crate::cli::play::{self, Fail, Source};
use crate::compile::{Batch, Evaluator};
use crate::env::{self, CustomEnvs, EnvOptions};
use crate::train::nn::rng_for;
use crate::train::policy::{MakeEnv, Policy};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What a rollout played: the episodes' returns, lengths and BDs (under
/// the run's spec), and the NPZ written, if any.
struct Rolled {
    returns: Vec<f64>,
    lengths: Vec<usize>,
    steps: usize,
    bd_names: Vec<String>,
    bds: Vec<Vec<f64>>,
}

/// A failure as Python sees it: the env's own exception when it raised
/// one, else `OSError` for files (exit code 2) and `ValueError` otherwise.
fn failure(raised: &Raised, (code, message): Fail) -> PyErr {
    if let Some(e) = take_raised(raised) {
        return e;
    }
    match code {
        2 => PyOSError::new_err(message),
        _ => PyValueError::new_err(message),
    }
}

/// Loads `checkpoint` and its env: the run's registry env, or the
/// factory's, made for the run's spec.
fn load(
    checkpoint: &Path,
    factory: Option<Py<PyAny>>,
    raised: &Raised,
) -> Result<(Policy, Box<dyn env::Env>), Fail> {
    match factory {
        None => {
            let policy = Policy::load(checkpoint).map_err(|m| (2, m))?;
            let opts = policy.env_options(&EnvOptions::default());
            let e = env::make(policy.env_id(), &opts).map_err(|x| (1, x.to_string()))?;
            Ok((policy, e))
        }
        Some(factory) => {
            let factory = std::sync::Mutex::new(Some(factory));
            let make: MakeEnv = &|run, program| {
                let max_steps = run.config.env.max_episode_steps.map(|c| c.0);
                let f = factory.lock().unwrap_or_else(|p| p.into_inner()).take();
                let f = f.ok_or("the env factory was already used")?;
                let source = PySource::new(f, max_steps, raised);
                env::EnvSource::make(&source, &program.schema).map_err(|x| x.to_string())
            };
            Policy::load_with(checkpoint, make).map_err(|m| (1, m))
        }
    }
}

fn rollout(
    checkpoint: &Path,
    factory: Option<Py<PyAny>>,
    (episodes, seed, greedy): (usize, u64, bool),
    out: Option<&Path>,
    raised: &Raised,
) -> Result<Rolled, Fail> {
    if episodes == 0 {
        return Err((2, "episodes must be at least 1".into()));
    }
    let (policy, mut e) = load(checkpoint, factory, raised)?;
    let program = policy.program.clone();
    let spec_path = policy.run_dir.join("spec.bd");
    let mut source = Source::Policy(Box::new((
        policy,
        rng_for(seed, &[crate::seeded::stream::PLAY]),
    )));
    let played = play::play(e.as_mut(), &mut source, seed, usize::MAX, episodes, greedy)?;
    let evaluator = Evaluator::new(program);
    let schema = &evaluator.program().schema;
    let bds = evaluator
        .evaluate(&Batch::from_traj(&played.set, schema))
        .map_err(|x| {
            let src = std::fs::read_to_string(&spec_path).unwrap_or_default();
            let file = spec_path.display().to_string();
            let report = x.render(&file, &src, crate::diag::Style::PLAIN);
            (
                1,
                format!(
                    "{report}while evaluating the episodes of {}",
                    checkpoint.display()
                ),
            )
        })?;
    if let Some(out) = out {
        crate::traj::write_npz(out, &played.set).map_err(|x| (2, x.to_string()))?;
    }
    Ok(Rolled {
        returns: played.returns,
        lengths: played.set.episode_lengths.clone(),
        steps: played.steps,
        bd_names: evaluator.program().entry_names(),
        bds,
    })
}

/// The binding of `qsd.rollout` (`qsd/_train.py`): plays `checkpoint`
/// `episodes` times, as `qsd rollout --policy CHECKPOINT --episodes K
/// --seed S` does on a registry env (`factory` None).
#[pyfunction]
#[pyo3(signature = (checkpoint, factory=None, episodes=1, seed=0, greedy=false, out=None))]
pub fn _rollout<'py>(
    py: Python<'py>,
    checkpoint: PathBuf,
    factory: Option<Py<PyAny>>,
    episodes: usize,
    seed: u64,
    greedy: bool,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let raised: Raised = Arc::default();
    let how = (episodes, seed, greedy);
    let r = super::guarded(py, || {
        rollout(&checkpoint, factory, how, out.as_deref(), &raised)
    })?
    .map_err(|f| failure(&raised, f))?;
    let d = PyDict::new(py);
    d.set_item("checkpoint", checkpoint.display().to_string())?;
    d.set_item("returns", r.returns)?;
    d.set_item("episode_lengths", r.lengths)?;
    d.set_item("steps", r.steps)?;
    d.set_item("bd_names", r.bd_names)?;
    d.set_item("bd", r.bds)?;
    d.set_item("out", out.map(|p| p.display().to_string()))?;
    Ok(d)
}

/// The binding of `qsd.cross_eval`: `qsd cross-eval RUN --spec SPEC --out
/// OUT`, on the factory's envs when given; returns its summary line.
#[pyfunction]
#[pyo3(signature = (run, spec, out, factory=None, episodes=None, seed=0, greedy=false))]
#[allow(clippy::too_many_arguments)]
pub fn _cross_eval(
    py: Python<'_>,
    run: PathBuf,
    spec: PathBuf,
    out: PathBuf,
    factory: Option<Py<PyAny>>,
    episodes: Option<usize>,
    seed: u64,
    greedy: bool,
) -> PyResult<String> {
    let raised: Raised = Arc::default();
    // The run's episode limit, as its training envs had it.
    let max_steps = crate::train::load(&run.join("config.yaml"))
        .ok()
        .and_then(|l| l.config.env.max_episode_steps.map(|c| c.0));
    let envs = factory.map(|f| CustomEnvs(Arc::new(PySource::new(f, max_steps, &raised))));
    let args = cross_eval::Args {
        run,
        spec,
        out,
        episodes,
        seed,
        greedy,
        envs,
    };
    super::guarded(py, || cross_eval::cross_eval(&args))?.map_err(|f| failure(&raised, f))
}
