//! `qsd.train(config, env_fn=…)`: the Rust trainer on envs made in Python.
//!
//! The trainer's env seam ([`EnvSource`]) is backed by a Python factory
//! (`qsd/_train.py`): each agent's `num_envs` Gymnasium envs sit behind one
//! Python object stepped in ONE call per vector step. The run itself runs
//! with the GIL released; a step takes the GIL only for that call, so with
//! `threads > 1` the agents learn in parallel and take turns at the envs.
//! The first Python exception an env raises is kept and re-raised by
//! `qsd.train` once the run has stopped (the trainer itself sees an
//! [`EnvError`] and ends the run as it does for a failing built-in env).

use super::errors::{EnvError as PyEnvError, TrainError as PyTrainError};
use crate::env::{
    Action, CustomEnvs, Env, EnvBatch, EnvError, EnvSource, Space, Step, StreamValue, VecStep,
};
use crate::schema::{Schema, StreamType};
use crate::train::{self, Options};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// The first Python exception of a run, to re-raise when it stops.
pub(super) type Raised = Arc<Mutex<Option<PyErr>>>;

/// The first Python exception a run's envs raised, if any.
pub(super) fn take_raised(raised: &Raised) -> Option<PyErr> {
    raised.lock().unwrap_or_else(|p| p.into_inner()).take()
}

/// The streams an env reports besides `action`, `reward` and `obs` (which
/// the trainer takes from the step itself), with their types.
fn info_streams(schema: &Schema) -> Vec<(&'static str, StreamType)> {
    schema
        .streams
        .iter()
        .filter(|s| !matches!(s.name.as_str(), "action" | "reward" | "obs"))
        // `Step::info` names streams with `&'static str` (the built-in envs'
        // names are literals); a run leaks its few custom names once per batch.
        .map(|s| (&*Box::leak(s.name.clone().into_boxed_str()), s.ty.clone()))
        .collect()
}

pub(super) struct PySource {
    /// `factory(num_envs, role, stream_names, schema_name, max_episode_steps,
    /// single)`; `single` for the probe and evaluation envs (one env, no
    /// autoreset), else an agent's batch.
    factory: Py<PyAny>,
    max_steps: Option<usize>,
    raised: Raised,
    /// Batches made so far: the next one is this agent's.
    batches: AtomicUsize,
    evals: AtomicUsize,
}

impl PySource {
    /// Envs made by the Python `factory` (see the field), episodes truncated
    /// at `max_steps`, the first Python exception kept in `raised`.
    pub(super) fn new(factory: Py<PyAny>, max_steps: Option<usize>, raised: &Raised) -> PySource {
        PySource {
            factory,
            max_steps,
            raised: raised.clone(),
            batches: AtomicUsize::new(0),
            evals: AtomicUsize::new(0),
        }
    }

    fn batch(
        &self,
        n: usize,
        role: String,
        schema: &Schema,
        single: bool,
    ) -> Result<PyBatch, EnvError> {
        let streams = info_streams(schema);
        let names: Vec<&str> = streams.iter().map(|(n, _)| *n).collect();
        let made = Python::attach(|py| -> PyResult<_> {
            let args = (n, &role, names, &schema.name, self.max_steps, single);
            let adapter = self.factory.bind(py).call1(args)?;
            let obs = space(&adapter.getattr("observation_space")?, schema, false)?;
            let act = space(&adapter.getattr("action_space")?, schema, true)?;
            Ok((adapter.unbind(), obs, act))
        });
        let (adapter, obs_space, action_space) = made.map_err(|e| self.keep(e, &role))?;
        Ok(PyBatch {
            adapter,
            n,
            role,
            schema: schema.clone(),
            streams,
            obs_space,
            action_space,
            raised: self.raised.clone(),
            vector_steps: 0,
        })
    }

    fn keep(&self, e: PyErr, role: &str) -> EnvError {
        keep(&self.raised, e, role)
    }
}

/// Stores `e` (when it is the run's first) and says what happened.
fn keep(raised: &Raised, e: PyErr, role: &str) -> EnvError {
    let message = format!("{role}: {e}");
    let mut slot = raised.lock().unwrap_or_else(|p| p.into_inner());
    slot.get_or_insert(e);
    EnvError::Backend {
        id: "env_fn".into(),
        message,
    }
}

/// `("box", low, high)` or `("discrete", n)` as the factory reports a space.
fn space(obj: &Bound<'_, PyAny>, schema: &Schema, action: bool) -> PyResult<Space> {
    let kind: String = obj.get_item(0)?.extract()?;
    match kind.as_str() {
        "box" => Ok(Space::Box {
            low: obj.get_item(1)?.extract()?,
            high: obj.get_item(2)?.extract()?,
        }),
        "discrete" if action => {
            let n: usize = obj.get_item(1)?.extract()?;
            let names = match schema.stream("action").map(|s| &s.ty) {
                Some(StreamType::Discrete(set)) if set.names.len() == n => set.names.clone(),
                Some(StreamType::Discrete(set)) => {
                    return Err(pyo3::exceptions::PyValueError::new_err(format!(
                        "the env's action space is Discrete({n}) but the spec's `action` \
                         stream has {} ids ({})",
                        set.names.len(),
                        set.names.join(", ")
                    )))
                }
                _ => (0..n).map(|i| i.to_string()).collect(),
            };
            Ok(Space::Discrete { names })
        }
        other => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "unsupported space kind `{other}`"
        ))),
    }
}

impl EnvSource for PySource {
    fn label(&self) -> String {
        "env_fn".into()
    }

    fn make(&self, schema: &Schema) -> Result<Box<dyn Env>, EnvError> {
        let k = self.evals.fetch_add(1, Ordering::Relaxed);
        let role = match k {
            0 => "the probe env".to_string(),
            k => format!("evaluation env {}", k - 1),
        };
        Ok(Box::new(self.batch(1, role, schema, true)?))
    }

    fn make_batch(&self, n: usize, schema: &Schema) -> Result<Box<dyn EnvBatch>, EnvError> {
        let j = self.batches.fetch_add(1, Ordering::Relaxed);
        Ok(Box::new(self.batch(
            n,
            format!("agent {j}'s envs"),
            schema,
            false,
        )?))
    }
}

/// One agent's envs behind one Python object.
struct PyBatch {
    adapter: Py<PyAny>,
    n: usize,
    role: String,
    schema: Schema,
    streams: Vec<(&'static str, StreamType)>,
    obs_space: Space,
    action_space: Space,
    raised: Raised,
    vector_steps: u64,
}

/// What one vector step returned, in Rust's hands.
struct Stepped {
    next_obs: Vec<f64>,
    reward: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    streams: Vec<Vec<f64>>,
    reset_obs: Option<Vec<f64>>,
}

fn f64s(obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let a = obj.cast::<PyArrayDyn<f64>>()?;
    Ok(a.try_readonly()
        .map_err(|e| PyEnvError::new_err(e.to_string()))?
        .as_slice()
        .map_err(|e| PyEnvError::new_err(e.to_string()))?
        .to_vec())
}

fn bools(obj: &Bound<'_, PyAny>) -> PyResult<Vec<bool>> {
    let a = obj.cast::<PyArrayDyn<bool>>()?;
    Ok(a.try_readonly()
        .map_err(|e| PyEnvError::new_err(e.to_string()))?
        .as_slice()
        .map_err(|e| PyEnvError::new_err(e.to_string()))?
        .to_vec())
}

impl PyBatch {
    fn err(&self, e: PyErr) -> EnvError {
        keep(&self.raised, e, &self.role)
    }

    fn bad(&self, message: String) -> EnvError {
        EnvError::Backend {
            id: "env_fn".into(),
            message: format!("{}: {message}", self.role),
        }
    }

    fn call_step(&self, actions: &[Action], autoreset: bool) -> Result<Stepped, EnvError> {
        Python::attach(|py| -> PyResult<Stepped> {
            let arg = match &self.action_space {
                Space::Discrete { .. } => {
                    let ids: Vec<i64> = actions
                        .iter()
                        .map(|a| match a {
                            Action::Discrete(i) => *i as i64,
                            Action::Continuous(_) => -1,
                        })
                        .collect();
                    PyArray1::from_vec(py, ids).into_any()
                }
                Space::Box { low, .. } => {
                    let flat: Vec<f64> = actions
                        .iter()
                        .flat_map(|a| match a {
                            Action::Continuous(v) => v.clone(),
                            Action::Discrete(i) => vec![*i as f64],
                        })
                        .collect();
                    PyArray1::from_vec(py, flat)
                        .reshape([actions.len(), low.len()])?
                        .into_any()
                }
            };
            let out = self
                .adapter
                .bind(py)
                .call_method1("step", (arg, autoreset))?;
            let streams = out
                .get_item(4)?
                .try_iter()?
                .map(|s| f64s(&s?))
                .collect::<PyResult<Vec<_>>>()?;
            let reset = out.get_item(5)?;
            Ok(Stepped {
                next_obs: f64s(&out.get_item(0)?)?,
                reward: f64s(&out.get_item(1)?)?,
                terminated: bools(&out.get_item(2)?)?,
                truncated: bools(&out.get_item(3)?)?,
                streams,
                reset_obs: match reset.is_none() {
                    true => None,
                    false => Some(f64s(&reset)?),
                },
            })
        })
        .map_err(|e| self.err(e))
    }

    /// Env `k`'s value of info stream `j`, checked against the schema.
    fn value(&self, s: &Stepped, j: usize, k: usize) -> Result<StreamValue, EnvError> {
        let (name, ty) = &self.streams[j];
        let w = ty.width();
        let v = &s.streams[j][k * w..(k + 1) * w];
        let at = || {
            format!(
                "stream `{name}` of env {k} at vector step {}",
                self.vector_steps
            )
        };
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(self.bad(format!("{} is {x}", at())));
        }
        Ok(match ty {
            StreamType::Vector { .. } => StreamValue::Vector(v.to_vec()),
            StreamType::Number(_) => StreamValue::Number(v[0]),
            StreamType::Bool if v[0] == 0.0 || v[0] == 1.0 => StreamValue::Bool(v[0] == 1.0),
            StreamType::Bool => {
                return Err(self.bad(format!("{} is {}, expected a bool (0/1)", at(), v[0])))
            }
            StreamType::Discrete(set)
                if v[0].fract() == 0.0 && (0.0..set.names.len() as f64).contains(&v[0]) =>
            {
                StreamValue::Id(v[0] as i64)
            }
            StreamType::Discrete(set) => {
                return Err(self.bad(format!(
                    "{} is {}, expected an id in 0..{}",
                    at(),
                    v[0],
                    set.names.len()
                )))
            }
        })
    }

    fn check_len(&self, what: &str, got: usize, want: usize) -> Result<(), EnvError> {
        match got == want {
            true => Ok(()),
            false => Err(self.bad(format!(
                "the env batch returned {got} values of {what}, expected {want}"
            ))),
        }
    }

    fn steps(&mut self, actions: &[Action], autoreset: bool) -> Result<Vec<VecStep>, EnvError> {
        if actions.len() != self.n {
            return Err(EnvError::BatchSize {
                got: actions.len(),
                envs: self.n,
            });
        }
        self.vector_steps += 1;
        let s = self.call_step(actions, autoreset)?;
        let (n, d) = (self.n, self.obs_space.size());
        self.check_len("next_obs", s.next_obs.len(), n * d)?;
        self.check_len("reward", s.reward.len(), n)?;
        self.check_len("terminated", s.terminated.len(), n)?;
        self.check_len("truncated", s.truncated.len(), n)?;
        self.check_len("streams", s.streams.len(), self.streams.len())?;
        for (j, (name, ty)) in self.streams.iter().enumerate() {
            self.check_len(
                &format!("stream `{name}`"),
                s.streams[j].len(),
                n * ty.width(),
            )?;
        }
        if let Some(r) = &s.reset_obs {
            self.check_len("reset_obs", r.len(), n * d)?;
        }
        (0..n)
            .map(|k| {
                let info = (0..self.streams.len())
                    .map(|j| Ok((self.streams[j].0, self.value(&s, j, k)?)))
                    .collect::<Result<Vec<_>, EnvError>>()?;
                let step = Step {
                    obs: s.next_obs[k * d..(k + 1) * d].to_vec(),
                    reward: s.reward[k],
                    terminated: s.terminated[k],
                    truncated: s.truncated[k],
                    info,
                };
                let reset_obs = match (step.done() && autoreset, &s.reset_obs) {
                    (true, Some(r)) => Some(r[k * d..(k + 1) * d].to_vec()),
                    (true, None) => return Err(self.bad("an ended env was not reset".into())),
                    (false, _) => None,
                };
                Ok(VecStep { step, reset_obs })
            })
            .collect()
    }

    fn resets(&mut self, seeds: Vec<Option<u64>>) -> Result<Vec<Vec<f64>>, EnvError> {
        let n = seeds.len();
        let flat = Python::attach(|py| -> PyResult<Vec<f64>> {
            f64s(&self.adapter.bind(py).call_method1("reset", (seeds,))?)
        })
        .map_err(|e| self.err(e))?;
        let d = self.obs_space.size();
        self.check_len("reset observations", flat.len(), n * d)?;
        Ok(flat.chunks(d.max(1)).map(<[f64]>::to_vec).collect())
    }
}

impl EnvBatch for PyBatch {
    fn len(&self) -> usize {
        self.n
    }

    fn reset(&mut self, seeds: &[u64]) -> Result<Vec<Vec<f64>>, EnvError> {
        self.resets(seeds.iter().map(|&s| Some(s)).collect())
    }

    fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, EnvError> {
        self.steps(actions, true)
    }
}

/// A batch of one is the single env of the probe and the evaluations.
impl Env for PyBatch {
    fn id(&self) -> &str {
        "env_fn"
    }
    fn schema(&self) -> Schema {
        self.schema.clone()
    }
    fn action_space(&self) -> Space {
        self.action_space.clone()
    }
    fn observation_space(&self) -> Space {
        self.obs_space.clone()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        Ok(self.resets(vec![seed])?.remove(0))
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let mut out = self.steps(std::slice::from_ref(action), false)?;
        Ok(out.remove(0).step)
    }
}

/// The binding of `qsd.train` (see `qsd/_train.py`): `factory` is `None`
/// for the config's registry env.
#[pyfunction]
#[pyo3(signature = (config, factory=None, resume=None, overwrite=false, progress=false, stop_after=None))]
pub fn _train<'py>(
    py: Python<'py>,
    config: PathBuf,
    factory: Option<Py<PyAny>>,
    resume: Option<PathBuf>,
    overwrite: bool,
    progress: bool,
    stop_after: Option<u64>,
) -> PyResult<Bound<'py, PyDict>> {
    let loaded = train::load(&config).map_err(|e| PyTrainError::new_err(e.to_string()))?;
    start_warnings(py, &loaded)?;
    let raised: Raised = Arc::default();
    let envs = factory.map(|factory| {
        let max_steps = loaded.config.env.max_episode_steps.map(|c| c.0);
        CustomEnvs(Arc::new(PySource::new(factory, max_steps, &raised)))
    });
    let stop = Arc::new(AtomicBool::new(false));
    let opts = Options {
        resume,
        overwrite,
        stop_after,
        progress,
        check_only: false,
        envs,
        interrupt: Some(stop.clone()),
    };
    let (result, signal) = run_watching_signals(py, &stop, || train::train(&loaded, &opts))?;
    let kept = take_raised(&raised);
    if let Some(signal) = signal {
        return Err(interrupted(py, signal, result, &config));
    }
    if let Some(e) = kept {
        return Err(e);
    }
    let s = result.map_err(|e| PyTrainError::new_err(e.to_string()))?;
    let d = summary(py, &s)?;
    // `steps` beside the budget: rounds are whole, so `steps` may pass it.
    d.set_item("total_steps", loaded.config.total_steps.0)?;
    Ok(d)
}

/// What the run says before it starts, as Python `UserWarning`s at the
/// caller's line, so they reach `sys.stderr` in order with everything
/// Python prints (a traceback of the run included): the CLI's budget
/// warnings (`train::budget`), then the spec's checker warnings rendered as
/// `qsd check` prints them (an unreadable or failing spec is the run's
/// error, said by the run).
fn start_warnings(py: Python<'_>, loaded: &train::Loaded) -> PyResult<()> {
    let mut said: Vec<String> = train::budget::warnings(&loaded.config)
        .into_iter()
        .map(|w| format!("{}: {w}", loaded.file))
        .collect();
    let bd = loaded.bd_path();
    if let Ok(bytes) = crate::lang::read_spec(&bd) {
        let checked = crate::lang::check_bytes(&bytes);
        let warnings: Vec<_> = checked
            .diagnostics
            .iter()
            .filter(|d| !d.is_error())
            .collect();
        if !checked.has_errors() && !warnings.is_empty() {
            let file = bd.display().to_string();
            let style = crate::diag::Style::PLAIN;
            said.push(crate::diag::render_all(
                warnings,
                &file,
                &checked.source,
                style,
            ));
        }
    }
    let category = py.get_type::<pyo3::exceptions::PyUserWarning>();
    for w in said {
        let msg = std::ffi::CString::new(w.replace('\0', " ")).unwrap_or_default();
        PyErr::warn(py, category.as_any(), &msg, 2)?;
    }
    Ok(())
}

/// How often the main thread looks for Ctrl-C while a run trains.
const SIGNAL_POLL: std::time::Duration = std::time::Duration::from_millis(50);

/// Runs `f` (the training) on a thread of its own with the GIL released,
/// while this, the main thread, runs Python's signal handlers every
/// [`SIGNAL_POLL`] (`PyErr_CheckSignals`: only the main thread runs them,
/// and Rust code never would). The first exception a handler raises
/// (`KeyboardInterrupt` from Ctrl-C) sets `stop` and is returned beside the
/// run's result; the run stops at each agent's next vector step.
fn run_watching_signals<T: Send>(
    py: Python<'_>,
    stop: &AtomicBool,
    f: impl FnOnce() -> T + Send,
) -> PyResult<(T, Option<PyErr>)> {
    let (out, signal) = py.detach(|| {
        std::thread::scope(|scope| {
            let run = scope.spawn(|| super::caught(f));
            let mut signal = None;
            while !run.is_finished() {
                std::thread::sleep(SIGNAL_POLL);
                if signal.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        stop.store(true, Ordering::Relaxed);
                        signal = Some(e);
                    }
                }
            }
            let out = run.join().unwrap_or_else(|_| {
                Err(super::InternalError::new_err(
                    "the training thread panicked",
                ))
            });
            (out, signal)
        })
    });
    Ok((out?, signal))
}

/// The exception `qsd.train` raises when a signal handler raised `signal`
/// (Ctrl-C: `KeyboardInterrupt`): the same exception, its message saying
/// where the run stopped and how to resume it, and the run's summary (or
/// its error) as `summary`.
fn interrupted(
    py: Python<'_>,
    signal: PyErr,
    result: Result<train::Summary, train::TrainError>,
    config: &std::path::Path,
) -> PyErr {
    let value = signal.value(py);
    let (text, d) = match &result {
        Ok(s) => {
            let resume = match s.resume_point {
                Some(r) => format!(
                    "qsd.train({:?}, env_fn=..., resume={:?}) continues it from its resume \
                     point at step {r}",
                    config.display().to_string(),
                    s.run_dir.display().to_string()
                ),
                None => "it had no resume point yet, so a new run starts over".into(),
            };
            let text = format!(
                "qsd.train stopped at step {} per agent, the round in progress dropped; {resume}",
                s.steps
            );
            (text, summary(py, s).ok())
        }
        Err(e) => (format!("qsd.train stopped: {e}"), None),
    };
    let _ = value.setattr("args", (text,));
    let _ = value.setattr("summary", d);
    signal
}

/// The summary dict of a run.
fn summary<'py>(py: Python<'py>, s: &train::Summary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("run_dir", s.run_dir.display().to_string())?;
    let method =
        serde_json::to_value(s.method).map_err(|e| PyTrainError::new_err(e.to_string()))?;
    d.set_item("method", method.as_str().unwrap_or_default())?;
    d.set_item("steps", s.steps)?;
    d.set_item("updates", s.updates)?;
    d.set_item("seconds", s.seconds)?;
    d.set_item("env_steps_per_s", s.env_steps_per_s)?;
    d.set_item("returns", &s.returns)?;
    d.set_item("div", s.div)?;
    d.set_item("archive_records", s.archive_records)?;
    d.set_item("finished", s.finished)?;
    d.set_item("interrupted", s.interrupted)?;
    d.set_item("resume_point", s.resume_point)?;
    Ok(d)
}
