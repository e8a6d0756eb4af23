//! `qsd.Encoder`: the library's streaming encoder, one per environment,
//! updated for all environments by one call per vector step.

use super::arrays::{self, Held};
use super::caught;
use super::errors::{eval_error, traj_error, with_attrs, Attr, TrajError as PyTrajError};
use crate::compile;
use crate::ir::Program;
use crate::traj::{self, TrajError, Values};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Streaming encoder over `num_envs` environments (made by `Spec.encoder`).
///
/// `update(step_streams)` folds one step of every environment: each stream
/// the spec reads maps to an array of shape (num_envs,) or (num_envs, width).
/// `features()` is num_envs × num_features float32 (the BD estimators'
/// input), `bd_so_far()` / `finalize()` the BD vectors if the episodes ended
/// now; `reset(mask)` starts new episodes where `mask` is true.
#[pyclass(module = "qsd")]
pub struct Encoder {
    envs: Vec<compile::Encoder>,
    file: String,
    source: String,
    /// Schema indices of the streams the spec reads.
    used: Vec<usize>,
    /// Offset of every schema stream in an encoder row.
    offsets: Vec<usize>,
    /// One row per environment.
    rows: Vec<f64>,
}

impl Encoder {
    pub fn new(
        program: Program,
        file: String,
        source: String,
        num_envs: usize,
        horizon: usize,
    ) -> PyResult<Encoder> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let used = compile::Evaluator::new(program.clone()).streams().to_vec();
        let mut offsets = Vec::new();
        let mut at = 0;
        for s in &program.schema.streams {
            offsets.push(at);
            at += s.ty.width();
        }
        let one = compile::Encoder::new(program, horizon);
        let rows = vec![0.0; num_envs * one.row_width()];
        Ok(Encoder {
            envs: vec![one; num_envs],
            file,
            source,
            used,
            offsets,
            rows,
        })
    }

    fn program(&self) -> &Program {
        self.envs[0].program()
    }

    /// The environments `env` selects (one, or all).
    fn selected(&self, env: Option<usize>) -> PyResult<std::ops::Range<usize>> {
        match env {
            None => Ok(0..self.envs.len()),
            Some(e) if e < self.envs.len() => Ok(e..e + 1),
            Some(e) => Err(PyValueError::new_err(format!(
                "env {e} is out of range (num_envs = {})",
                self.envs.len()
            ))),
        }
    }

    /// BD vectors of the selected environments; the error names the env.
    fn bds<'py>(&mut self, py: Python<'py>, env: Option<usize>) -> PyResult<Bound<'py, PyAny>> {
        let range = self.selected(env)?;
        let width = self.envs[0].program().entry_names().len();
        let mut flat = Vec::with_capacity(range.len() * width);
        for e in range.clone() {
            let r = caught(|| self.envs[e].bd_so_far().map(|b| b.to_vec()))?;
            match r {
                Ok(b) => flat.extend(b),
                Err(mut err) => {
                    err.message = format!("env {e}: {}", err.message);
                    return Err(eval_error(py, &err, &self.file, &self.source));
                }
            }
        }
        let array = PyArray1::from_vec(py, flat);
        Ok(match env {
            Some(_) => array.into_any(),
            None => array.reshape([range.len(), width])?.into_any(),
        })
    }
}

#[pymethods]
impl Encoder {
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Width of a `features()` row.
    #[getter]
    fn num_features(&self) -> usize {
        self.envs[0].num_features()
    }

    /// Steps folded since each environment's last reset.
    #[getter]
    fn steps(&self) -> Vec<usize> {
        self.envs.iter().map(|e| e.steps()).collect()
    }

    /// Start new episodes: every environment, or those where `mask` is true.
    #[pyo3(signature = (mask = None))]
    fn reset(&mut self, mask: Option<Vec<bool>>) -> PyResult<()> {
        let n = self.envs.len();
        match mask {
            None => self.envs.iter_mut().for_each(|e| e.reset()),
            Some(m) if m.len() == n => self
                .envs
                .iter_mut()
                .zip(m)
                .filter(|(_, r)| *r)
                .for_each(|(e, _)| e.reset()),
            Some(m) => {
                return Err(PyValueError::new_err(format!(
                    "reset mask has {} entries, expected num_envs = {n}",
                    m.len()
                )))
            }
        }
        Ok(())
    }

    /// Fold one step of every environment, or of those where `mask` is true
    /// (see the class docs).
    #[pyo3(signature = (step_streams, mask = None))]
    fn update(
        &mut self,
        py: Python<'_>,
        step_streams: &Bound<'_, PyAny>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<()> {
        let n = self.envs.len();
        let mask = match mask {
            None => vec![true; n],
            Some(m) if m.len() == n => m,
            Some(m) => {
                return Err(PyValueError::new_err(format!(
                    "update mask has {} entries, expected num_envs = {n}",
                    m.len()
                )))
            }
        };
        let schema = self.program().schema.clone();
        let row_width = self.envs[0].row_width();
        let mut held: Vec<(usize, Held)> = Vec::with_capacity(self.used.len());
        let step_streams = arrays::mapping(step_streams)?;
        for &s in &self.used {
            let stream = &schema.streams[s];
            let Some(obj) = arrays::get(&step_streams, &stream.name)? else {
                let e = TrajError::MissingStream {
                    path: arrays::label(),
                    stream: stream.name.clone(),
                    line: None,
                };
                return Err(traj_error(py, &e));
            };
            let (h, rows) = arrays::hold(py, stream, &obj, "num_envs")?;
            if rows != n {
                return Err(env_count(py, &stream.name, rows, n));
            }
            held.push((s, h));
        }
        let ones = vec![1; n];
        for (s, h) in &held {
            let stream = &schema.streams[*s];
            let (v, w) = (h.values()?, stream.ty.width());
            // Each env is an "episode" of one step here: the error's episode is the env.
            if let Err(e) = traj::validate_stream(
                &arrays::label(),
                &stream.name,
                &stream.ty,
                v,
                w,
                &ones,
                &|_| None,
            ) {
                return Err(env_value_error(py, &e));
            }
            let off = self.offsets[*s];
            for env in 0..n {
                let dst = &mut self.rows[env * row_width + off..][..w];
                let src = env * w..(env + 1) * w;
                match v {
                    Values::F64(x) => dst.copy_from_slice(&x[src]),
                    Values::I64(x) => dst
                        .iter_mut()
                        .zip(&x[src])
                        .for_each(|(d, x)| *d = *x as f64),
                    Values::Bool(x) => dst
                        .iter_mut()
                        .zip(&x[src])
                        .for_each(|(d, x)| *d = f64::from(u8::from(*x))),
                }
            }
        }
        let rows = &self.rows;
        let envs = &mut self.envs;
        caught(move || {
            for ((e, row), on) in envs.iter_mut().zip(rows.chunks_exact(row_width)).zip(mask) {
                if on {
                    e.update(row);
                }
            }
        })
    }

    /// The accumulator features, num_envs × num_features float32.
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let f = self.envs[0].num_features();
        let mut out = vec![0f32; self.envs.len() * f];
        for (e, chunk) in self.envs.iter().zip(out.chunks_exact_mut(f)) {
            e.features(chunk);
        }
        PyArray1::from_vec(py, out).reshape([self.envs.len(), f])
    }

    /// The BD vectors if the episodes ended now: num_envs × L, or the vector
    /// of one environment when `env` is given.
    #[pyo3(signature = (env = None))]
    fn bd_so_far<'py>(
        &mut self,
        py: Python<'py>,
        env: Option<usize>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.bds(py, env)
    }

    /// The episodes' BD vectors (equal to `Spec.evaluate` on the folded
    /// steps, bit for bit): num_envs × L, or one environment's vector.
    #[pyo3(signature = (env = None))]
    fn finalize<'py>(
        &mut self,
        py: Python<'py>,
        env: Option<usize>,
    ) -> PyResult<Bound<'py, PyAny>> {
        self.bds(py, env)
    }
}

/// A step array whose leading axis is not `num_envs`.
fn env_count(py: Python<'_>, stream: &str, rows: usize, n: usize) -> PyErr {
    let e = PyTrajError::new_err(format!(
        "{}: stream `{stream}` has {rows} rows, expected one per env (num_envs = {n})",
        arrays::LABEL
    ));
    with_attrs(
        py,
        e,
        vec![
            ("stream", Attr::Text(Some(stream.into()))),
            ("episode", Attr::Index(None)),
            ("step", Attr::Index(None)),
        ],
    )
}

/// A bad step value: the library's check, reported per env.
fn env_value_error(py: Python<'_>, e: &TrajError) -> PyErr {
    let (stream, env, what) = match e {
        TrajError::NonFinite {
            stream,
            episode,
            index,
            value,
            ..
        } => {
            let at = index.map(|i| format!("[{i}]")).unwrap_or_default();
            (
                stream,
                *episode,
                format!("`{stream}`{at} is {value}, a number is required to be finite"),
            )
        }
        TrajError::IdOutOfRange {
            stream,
            episode,
            id,
            n,
            ..
        } => (
            stream,
            *episode,
            format!("`{stream}` id {id} is outside the schema's {n} ids (0..{n})"),
        ),
        TrajError::InvalidBool {
            stream,
            episode,
            value,
            ..
        } => (
            stream,
            *episode,
            format!("bool stream `{stream}` has value {value} (expected 0 or 1)"),
        ),
        other => return traj_error(py, other),
    };
    with_attrs(
        py,
        PyTrajError::new_err(format!("{}: env {env}: {what}", arrays::LABEL)),
        vec![
            ("stream", Attr::Text(Some(stream.clone()))),
            ("episode", Attr::Index(None)),
            ("step", Attr::Index(None)),
            ("env", Attr::Index(Some(env))),
        ],
    )
}
