//! `qsd.Measure` (diversity of a population's BDs, with ∂Div/∂B) and
//! `qsd.score` (the QSD score of archives, as `qsd score --format json`).

use super::guarded;
use crate::cli::score::{Format, GroupBy, ScoreArgs};
use crate::diversity::{self, Matrix};
use crate::score::Reduce;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyString;
use std::path::PathBuf;

/// A diversity measure over N × L BD matrices (the `diversity:` YAML section).
#[pyclass(module = "qsd", frozen)]
pub struct Measure {
    inner: diversity::Measure,
}

/// `Some(path)` when `obj` is a path-like, or a one-line `str` naming an existing file.
fn as_path(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<Option<PathBuf>> {
    if let Ok(s) = obj.cast::<PyString>() {
        let text: String = s.extract()?;
        let is_file = !text.contains('\n') && std::path::Path::new(&text).is_file();
        return Ok(is_file.then(|| PathBuf::from(text)));
    }
    let os = py.import("os")?;
    Ok(Some(os.call_method1("fspath", (obj,))?.extract()?))
}

fn kind_name(k: diversity::MeasureKind) -> &'static str {
    match k {
        diversity::MeasureKind::MeanPairwise { .. } => "mean_pairwise",
        diversity::MeasureKind::Dpp { .. } => "dpp",
    }
}

fn config_error(e: diversity::ConfigError) -> PyErr {
    match e.exit_code() {
        2 => PyOSError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// The array as a C-contiguous float64 N × L matrix, every entry finite.
fn matrix(py: Python<'_>, b: &Bound<'_, PyAny>) -> PyResult<Matrix> {
    let np = py.import("numpy")?;
    let a = np.call_method1("ascontiguousarray", (b, "float64"))?;
    let a: PyReadonlyArray2<f64> = a
        .extract()
        .map_err(|_| PyValueError::new_err("B must be a 2-D array (N policies × L BD entries)"))?;
    let (n, l) = (a.shape()[0], a.shape()[1]);
    let data = a
        .as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some(i) = data.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "B[{}, {}] is {}; BD values must be finite",
            i / l.max(1),
            i % l.max(1),
            data[i]
        )));
    }
    Matrix::from_vec(n, l, data.to_vec()).map_err(|e| PyValueError::new_err(e.to_string()))
}

#[pymethods]
impl Measure {
    /// Build the measure from a `diversity:` mapping (YAML text or a file,
    /// bare or inside a training config) for the BD columns `bd_names`
    /// (e.g. `spec.columns`).
    #[staticmethod]
    fn from_yaml(
        py: Python<'_>,
        text_or_path: &Bound<'_, PyAny>,
        bd_names: Vec<String>,
    ) -> PyResult<Measure> {
        let loaded = match as_path(py, text_or_path)? {
            Some(path) => diversity::load_file(&path),
            None => diversity::parse_str(&text_or_path.extract::<String>()?, "<string>"),
        }
        .map_err(config_error)?;
        let inner = loaded.build(&bd_names).map_err(config_error)?;
        Ok(Measure { inner })
    }

    /// The BD columns the measure was built for.
    #[getter]
    fn bd_names(&self) -> Vec<String> {
        self.inner.bd_names().to_vec()
    }

    /// The measure's name: "dpp" or "mean_pairwise".
    #[getter]
    fn kind(&self) -> &'static str {
        kind_name(self.inner.kind())
    }

    /// Div(B) for an N × L array.
    fn value(&self, py: Python<'_>, b: &Bound<'_, PyAny>) -> PyResult<f64> {
        let m = matrix(py, b)?;
        guarded(py, || self.inner.try_value_and_grad(&m))?
            .map(|(v, _)| v)
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// (Div(B), ∂Div/∂B as an N × L array).
    fn value_and_grad<'py>(
        &self,
        py: Python<'py>,
        b: &Bound<'py, PyAny>,
    ) -> PyResult<(f64, Bound<'py, PyArray2<f64>>)> {
        let m = matrix(py, b)?;
        let (v, g) = guarded(py, || self.inner.try_value_and_grad(&m))?
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let (rows, cols) = (g.rows(), g.cols());
        Ok((
            v,
            PyArray1::from_vec(py, g.into_vec()).reshape([rows, cols])?,
        ))
    }

    fn __repr__(&self) -> String {
        format!(
            "<qsd.Measure {} over {:?}>",
            kind_name(self.inner.kind()),
            self.inner.bd_names()
        )
    }
}

/// The QSD score of one archive (or a list of archives, scored over the
/// same intervals): the dict (or list of dicts) `qsd score --format json`
/// prints. `diversity` is the file with the `diversity:` mapping.
#[pyfunction]
#[pyo3(signature = (archive_path, diversity, *, intervals = 10, rmin = None, rmax = None,
    population = None, samples = 100, reduce = "mean", seed = 0, plot = None))]
#[allow(clippy::too_many_arguments)]
pub fn score<'py>(
    py: Python<'py>,
    archive_path: &Bound<'py, PyAny>,
    diversity: PathBuf,
    intervals: usize,
    rmin: Option<f64>,
    rmax: Option<f64>,
    population: Option<usize>,
    samples: usize,
    reduce: &str,
    seed: u64,
    plot: Option<PathBuf>,
) -> PyResult<Bound<'py, PyAny>> {
    let archives: Vec<PathBuf> = match archive_path.extract::<Vec<PathBuf>>() {
        Ok(list) if !archive_path.is_instance_of::<PyString>() => list,
        _ => vec![archive_path.extract()?],
    };
    let reduce = <Reduce as clap::ValueEnum>::from_str(reduce, true).map_err(|_| {
        PyValueError::new_err(format!(
            "reduce must be \"mean\" or \"max\", not {reduce:?}"
        ))
    })?;
    let args = ScoreArgs {
        archives,
        diversity: Some(diversity),
        tasks: false,
        task_rmax: Vec::new(),
        bd: None,
        per_bd: false,
        group_by: GroupBy::Method,
        intervals,
        rmax,
        rmin,
        population,
        samples,
        reduce,
        seed,
        plot,
        map: None,
        format: Format::Json,
    };
    let text =
        guarded(py, || crate::cli::score::execute(&args))?.map_err(|e| match e.exit_code() {
            2 => PyOSError::new_err(e.to_string()),
            _ => PyValueError::new_err(e.to_string()),
        })?;
    py.import("json")?.call_method1("loads", (text,))
}
