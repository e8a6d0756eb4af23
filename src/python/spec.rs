//! `qsd.check` and `qsd.Spec`: a checked spec, its metadata, and the exact
//! evaluator over NumPy arrays or a trajectory file.

use super::arrays::{self, Held};
use super::encoder::Encoder;
use super::errors::{diagnostics_json, eval_error, json_to_py, spec_error, traj_error};
use super::guarded;
use crate::compile::{Batch, CheckedError, Column, ColumnRef, Evaluator};
use crate::ir::Program;
use crate::schema::{self, Schema, StreamType};
use crate::traj::{self, TrajError, Values};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use std::path::Path;

/// A checked `.bd` spec (made by `qsd.check`).
#[pyclass(module = "qsd", frozen)]
pub struct Spec {
    file: String,
    source: String,
    evaluator: Evaluator,
    /// The warnings, as `qsd check --format json` lists them.
    warnings: serde_json::Value,
}

/// Check a `.bd` spec: a path (str or os.PathLike) to a file, or the
/// source text itself. Raises `SpecError` when it has errors.
///
/// `schema`, when given, names the built-in schema the spec must be for
/// (e.g. "cartpole"): a spec with `env NAME` must name it, and every stream
/// of a `streams { }` block must be one of its streams with the same type.
#[pyfunction]
#[pyo3(signature = (path_or_source, *, schema = None))]
pub fn check(
    py: Python<'_>,
    path_or_source: &Bound<'_, PyAny>,
    schema: Option<&str>,
) -> PyResult<Spec> {
    let (file, bytes) = read_spec(py, path_or_source)?;
    let checked = guarded(py, || crate::lang::check_bytes(&bytes))?;
    let Some(program) = checked.program.as_ref() else {
        return Err(spec_error(py, &file, &checked));
    };
    if let Some(name) = schema {
        require_schema(&program.schema, name, &file)?;
    }
    let warnings = diagnostics_json(&checked, |d| !d.is_error());
    let program = program.clone();
    Ok(Spec {
        file,
        source: checked.source,
        evaluator: Evaluator::new(program),
        warnings,
    })
}

/// The spec's file label and bytes: a path-like is read; a `str` is a path
/// when it is one line naming an existing file, the source otherwise.
fn read_spec(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<(String, Vec<u8>)> {
    if let Ok(s) = obj.cast::<PyString>() {
        let text: String = s.extract()?;
        if text.contains('\n') || !Path::new(&text).is_file() {
            return Ok(("<string>".into(), text.into_bytes()));
        }
    }
    let os = py.import("os")?;
    let path: std::path::PathBuf = os.call_method1("fspath", (obj,))?.extract()?;
    let bytes = std::fs::read(&path).map_err(|e| {
        pyo3::exceptions::PyOSError::new_err(format!("cannot read `{}`: {e}", path.display()))
    })?;
    Ok((path.display().to_string(), bytes))
}

fn require_schema(have: &Schema, name: &str, file: &str) -> PyResult<()> {
    let Some(want) = schema::builtin(name) else {
        return Err(PyValueError::new_err(format!(
            "unknown schema `{name}`; the built-in schemas are {}",
            schema::builtin_names().join(", ")
        )));
    };
    if have.name == want.name {
        return Ok(());
    }
    if have.name != "<inline>" {
        return Err(PyValueError::new_err(format!(
            "{file}: the spec is for schema `{}`, not `{name}`",
            have.name
        )));
    }
    for s in &have.streams {
        match want.stream(&s.name) {
            Some(w) if w.ty == s.ty => {}
            Some(w) => {
                return Err(PyValueError::new_err(format!(
                    "{file}: stream `{}` is declared `{}`, but `{name}` has `{}`",
                    s.name,
                    s.ty.describe(),
                    w.ty.describe()
                )))
            }
            None => {
                return Err(PyValueError::new_err(format!(
                    "{file}: stream `{}` is not in schema `{name}`",
                    s.name
                )))
            }
        }
    }
    Ok(())
}

#[pymethods]
impl Spec {
    /// The BDs: dicts with name, dim, range (lo, hi; ±inf when unbounded), normalized.
    #[getter]
    fn bds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let p = self.program();
        let list = PyList::empty(py);
        for bd in &p.bds {
            let r = crate::cli::check::hull(p, bd.value);
            let d = PyDict::new(py);
            d.set_item("name", &bd.name)?;
            d.set_item("dim", p.node(bd.value).ty.width())?;
            d.set_item("range", (r.lo, r.hi))?;
            d.set_item("normalized", bd.normalized)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// The column names of `evaluate`'s result (vector BDs expanded as `name[i]`).
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.program().entry_names()
    }

    /// The accumulators: dicts with id, kind, expr (as `qsd check` lists them).
    #[getter]
    fn accumulators<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for (id, kind, expr) in crate::cli::check::accumulator_rows(self.program()) {
            let d = PyDict::new(py);
            d.set_item("id", id)?;
            d.set_item("kind", kind)?;
            d.set_item("expr", expr)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// The schema: stream name -> dict with type, width, doc, bounds, names (discrete).
    #[getter]
    fn streams<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let out = PyDict::new(py);
        for s in &self.program().schema.streams {
            let d = PyDict::new(py);
            d.set_item("type", s.ty.describe())?;
            d.set_item("width", s.ty.width())?;
            d.set_item("doc", &s.doc)?;
            let bounds = match &s.ty {
                StreamType::Number(b) | StreamType::Vector { bounds: b, .. } => {
                    b.map(|b| (b.lo, b.hi))
                }
                _ => None,
            };
            d.set_item("bounds", bounds)?;
            if let StreamType::Discrete(set) = &s.ty {
                d.set_item("names", &set.names)?;
            }
            out.set_item(&s.name, d)?;
        }
        Ok(out)
    }

    /// The streams the spec reads (the keys `evaluate` needs), in schema order.
    #[getter]
    fn used_streams(&self) -> Vec<String> {
        let schema = &self.program().schema;
        self.evaluator
            .streams()
            .iter()
            .map(|&s| schema.streams[s].name.clone())
            .collect()
    }

    /// The schema's name (`env NAME`), or "<inline>" for a `streams { }` block.
    #[getter]
    fn schema(&self) -> String {
        self.program().schema.name.clone()
    }

    /// The warnings, as `qsd check --format json` lists them.
    #[getter]
    fn warnings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.warnings)
    }

    /// The file the spec was read from, or "<string>".
    #[getter]
    fn file(&self) -> String {
        self.file.clone()
    }

    /// The spec's source text.
    #[getter]
    fn source(&self) -> String {
        self.source.clone()
    }

    /// BD values of every episode: `streams` maps each stream the spec reads
    /// to an array of shape (steps,) or (steps, width), episodes laid end to
    /// end; `episode_lengths` their lengths. Returns episodes × len(columns)
    /// float64, exactly as `qsd eval`. Raises `TrajError` for bad input and
    /// `EvalError` when a BD cannot be computed on an episode.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        streams: &Bound<'py, PyAny>,
        episode_lengths: Vec<i64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let lengths = lengths(py, &episode_lengths)?;
        let total: usize = lengths.iter().sum();
        let schema = &self.program().schema;
        let mut held: Vec<(usize, Held<'py>)> = Vec::new();
        let streams = arrays::mapping(streams)?;
        for &s in self.evaluator.streams() {
            let stream = &schema.streams[s];
            let Some(obj) = arrays::get(&streams, &stream.name)? else {
                let e = TrajError::MissingStream {
                    path: arrays::label(),
                    stream: stream.name.clone(),
                    line: None,
                };
                return Err(traj_error(py, &e));
            };
            let (h, rows) = arrays::hold(py, stream, &obj, "steps")?;
            if rows != total {
                let e = TrajError::LengthMismatch {
                    path: arrays::label(),
                    stream: stream.name.clone(),
                    expected: total,
                    found: rows,
                };
                return Err(traj_error(py, &e));
            }
            held.push((s, h));
        }
        let mut values: Vec<(usize, Values)> = Vec::with_capacity(held.len());
        for (s, h) in &held {
            values.push((*s, h.values()?));
        }
        let result = guarded(py, || self.evaluate_values(&values, &lengths))?;
        self.rows_to_array(py, result)
    }

    /// BD values of every episode of a `.npz` / `.jsonl` trajectory file,
    /// exactly as `qsd eval SPEC FILE`.
    fn evaluate_file<'py>(
        &self,
        py: Python<'py>,
        path: std::path::PathBuf,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let result = guarded(py, || -> Result<_, Failure> {
            let schema = &self.program().schema;
            let names: Vec<&str> = self
                .evaluator
                .streams()
                .iter()
                .map(|&s| schema.streams[s].name.as_str())
                .collect();
            let set = traj::read(&path, schema, &names).map_err(Failure::Traj)?;
            self.evaluator
                .evaluate(&Batch::from_traj(&set, schema))
                .map_err(Failure::Eval)
        })?;
        self.rows_to_array(py, result)
    }

    /// A streaming encoder for `num_envs` environments (see `Encoder`);
    /// `horizon` is the typical episode length (it scales the progress feature).
    #[pyo3(signature = (num_envs, horizon = 1000))]
    fn encoder(&self, num_envs: usize, horizon: usize) -> PyResult<Encoder> {
        Encoder::new(
            self.program().clone(),
            self.file.clone(),
            self.source.clone(),
            num_envs,
            horizon,
        )
    }

    fn __repr__(&self) -> String {
        let p = self.program();
        format!(
            "<qsd.Spec {} (schema {}): {} BDs {:?}>",
            self.file,
            p.schema.name,
            p.bds.len(),
            p.bds.iter().map(|b| b.name.as_str()).collect::<Vec<_>>()
        )
    }
}

/// Why an evaluation failed: the input, or a BD on an episode.
enum Failure {
    Traj(TrajError),
    Eval(crate::compile::EvalError),
}

impl Spec {
    fn program(&self) -> &Program {
        self.evaluator.program()
    }

    /// Checks the borrowed values as `qsd eval` checks a file's, and
    /// evaluates them: the evaluator checks each value as it loads it (one
    /// pass), and a failure is located by the file readers' own check on
    /// the failing stream. `values` holds exactly the streams the plan reads.
    fn evaluate_values(
        &self,
        values: &[(usize, Values)],
        lengths: &[usize],
    ) -> Result<Vec<Vec<f64>>, Failure> {
        let schema = &self.program().schema;
        traj::check_lengths(&arrays::label(), lengths, &|_| None).map_err(Failure::Traj)?;
        let mut columns: Vec<Option<Column>> = vec![None; schema.streams.len()];
        for &(s, v) in values {
            // A bool stream may come as 0/1 integers: the check covers them.
            let data = match v {
                Values::F64(x) => ColumnRef::F64(x),
                Values::I64(x) => ColumnRef::I64(x),
                Values::Bool(x) => ColumnRef::Bool(x),
            };
            let width = schema.streams[s].ty.width();
            columns[s] = Some(Column { data, width });
        }
        let batch = Batch {
            episode_lengths: lengths,
            columns,
        };
        match self.evaluator.evaluate_checked(&batch) {
            Ok(rows) => Ok(rows),
            Err(CheckedError::Eval(e)) => Err(Failure::Eval(e)),
            Err(CheckedError::Invalid { stream }) => {
                Err(self.locate_invalid(values, stream, lengths))
            }
        }
    }

    /// The located error for a stream that failed the evaluator's check.
    fn locate_invalid(
        &self,
        values: &[(usize, Values)],
        stream: usize,
        lengths: &[usize],
    ) -> Failure {
        let s = &self.program().schema.streams[stream];
        let located = values.iter().find(|(i, _)| *i == stream).map(|&(_, v)| {
            let width = s.ty.width();
            traj::validate_stream(&arrays::label(), &s.name, &s.ty, v, width, lengths, &|_| {
                None
            })
        });
        match located {
            Some(Err(e)) => Failure::Traj(e),
            // The two checks are one rule; disagreeing is a bug, said as one.
            _ => Failure::Eval(crate::compile::EvalError::input(format!(
                "internal error: stream `{}` failed the evaluator's input check, but \
                 the trajectory check finds no bad value in it; please report this",
                s.name
            ))),
        }
    }

    fn rows_to_array<'py>(
        &self,
        py: Python<'py>,
        result: Result<Vec<Vec<f64>>, Failure>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows = match result {
            Ok(rows) => rows,
            Err(Failure::Traj(e)) => return Err(traj_error(py, &e)),
            Err(Failure::Eval(e)) => return Err(eval_error(py, &e, &self.file, &self.source)),
        };
        let width = self.evaluator.width();
        let flat: Vec<f64> = rows.concat();
        PyArray1::from_vec(py, flat).reshape([rows.len(), width])
    }
}

/// Episode lengths as `usize`, refusing negative ones by index.
fn lengths(py: Python<'_>, raw: &[i64]) -> PyResult<Vec<usize>> {
    raw.iter()
        .enumerate()
        .map(|(e, &l)| {
            usize::try_from(l).map_err(|_| {
                let e = TrajError::BadEpisodeLengths {
                    path: arrays::label(),
                    message: format!("episode_lengths[{e}] is {l}; a length is at least 1"),
                };
                traj_error(py, &e)
            })
        })
        .collect()
}
