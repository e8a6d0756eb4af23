//! NumPy arrays → the library's borrowed stream values.
//!
//! An array whose dtype is already the stream's storage type (float64 for
//! numbers and vectors, int64 for discrete ids, bool for flags) and that is
//! C-contiguous is read in place; any other numeric array is converted once
//! by `numpy.ascontiguousarray`. Dtype and shape problems are reported as
//! the library's [`TrajError`]s, naming the stream.

use super::errors::traj_error;
use crate::schema::{Stream, StreamType};
use crate::traj::{TrajError, Values};
use numpy::{
    Element, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyMapping;
use std::path::PathBuf;

/// One stream's array, borrowed read-only for as long as this lives.
pub enum Held<'py> {
    F64(PyReadonlyArrayDyn<'py, f64>),
    I64(PyReadonlyArrayDyn<'py, i64>),
    Bool(PyReadonlyArrayDyn<'py, bool>),
}

impl Held<'_> {
    /// The values, row-major (the array is C-contiguous by construction).
    pub fn values(&self) -> PyResult<Values<'_>> {
        let err = |e: numpy::AsSliceError| pyo3::exceptions::PyValueError::new_err(e.to_string());
        Ok(match self {
            Held::F64(a) => Values::F64(a.as_slice().map_err(err)?),
            Held::I64(a) => Values::I64(a.as_slice().map_err(err)?),
            Held::Bool(a) => Values::Bool(a.as_slice().map_err(err)?),
        })
    }
}

/// `obj` as a mapping from stream names to arrays: a `dict`, or any
/// `collections.abc.Mapping` (e.g. the `NpzFile` of `numpy.load`).
pub fn mapping<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyMapping>> {
    match obj.cast::<PyMapping>() {
        Ok(m) => Ok(m.clone()),
        Err(_) => Err(pyo3::exceptions::PyTypeError::new_err(format!(
            "streams must be a mapping from stream name to array (a dict, or e.g. \
             numpy.load's NpzFile), got {}",
            obj.get_type()
        ))),
    }
}

/// The value of `name` in `m`, `None` when it has no such key.
pub fn get<'py>(m: &Bound<'py, PyMapping>, name: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
    match m.contains(name)? {
        true => Ok(Some(m.get_item(name)?)),
        false => Ok(None),
    }
}

/// What the arrays are called in error messages (in place of a file name).
pub const LABEL: &str = "streams";

pub fn label() -> PathBuf {
    PathBuf::from(LABEL)
}

/// The expected shape, as the error messages write it: rows first.
fn expected_shape(rows: &str, width: usize, ty: &StreamType) -> String {
    match ty {
        StreamType::Vector { .. } => format!("({rows}, {width})"),
        _ => format!("({rows},)"),
    }
}

/// Reads `obj` as the values of `stream`; returns them with their row count.
/// `rows` names the leading axis in messages ("steps" or "num_envs").
pub fn hold<'py>(
    py: Python<'py>,
    stream: &Stream,
    obj: &Bound<'py, PyAny>,
    rows: &str,
) -> PyResult<(Held<'py>, usize)> {
    // numpy is imported only to convert: a step of `Encoder.update` on
    // arrays that are already right is read without it (a few µs a stream).
    let array = match obj.cast::<PyUntypedArray>() {
        Ok(a) => a.clone(),
        Err(_) => py
            .import("numpy")?
            .call_method1("asarray", (obj,))
            .and_then(|a| Ok(a.cast_into::<PyUntypedArray>()?))
            .map_err(|e| {
                let found = format!("a {} that is not an array ({e})", obj.get_type());
                wrong_dtype(py, stream, found)
            })?,
    };
    let kind = array.dtype().kind() as char;
    let width = stream.ty.width();
    let shape = array.shape().to_vec();
    let n = match shape.as_slice() {
        [n] if width == 1 => *n,
        [n, w] if *w == width => *n,
        _ => {
            let found = format!("{shape:?}").replace('[', "(").replace(']', ")");
            let e = TrajError::WrongShape {
                path: label(),
                stream: stream.name.clone(),
                expected: expected_shape(rows, width, &stream.ty),
                found,
                line: None,
            };
            return Err(traj_error(py, &e));
        }
    };
    let found = || array.dtype().to_string();
    let held = match (&stream.ty, kind) {
        (StreamType::Number(_) | StreamType::Vector { .. }, 'f' | 'i' | 'u') => {
            Held::F64(contiguous::<f64>(&array, "float64")?)
        }
        (StreamType::Discrete(_), 'i' | 'u') => Held::I64(contiguous::<i64>(&array, "int64")?),
        (StreamType::Bool, 'b') => Held::Bool(contiguous::<bool>(&array, "bool")?),
        // 0/1 integers, checked by `traj::validate_stream` as the NPZ reader's are.
        (StreamType::Bool, 'i' | 'u') => Held::I64(contiguous::<i64>(&array, "int64")?),
        _ => return Err(wrong_dtype(py, stream, found())),
    };
    Ok((held, n))
}

fn wrong_dtype(py: Python<'_>, stream: &Stream, found: String) -> PyErr {
    let expected = match stream.ty {
        StreamType::Number(_) | StreamType::Vector { .. } => "a float or integer dtype",
        StreamType::Discrete(_) => "an integer dtype (the schema's ids)",
        StreamType::Bool => "bool or integer 0/1",
    };
    let e = TrajError::WrongDtype {
        path: label(),
        stream: stream.name.clone(),
        expected: expected.into(),
        found,
        line: None,
    };
    traj_error(py, &e)
}

/// The array itself when it is already a C-contiguous array of `T`, else a
/// converted copy.
fn contiguous<'py, T: Element>(
    array: &Bound<'py, PyUntypedArray>,
    dtype: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    let typed = match array.cast::<PyArrayDyn<T>>() {
        Ok(a) if a.is_c_contiguous() => a.clone(),
        _ => array
            .py()
            .import("numpy")?
            .call_method1("ascontiguousarray", (array, dtype))?
            .cast_into::<PyArrayDyn<T>>()?,
    };
    typed
        .try_readonly()
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))
}
