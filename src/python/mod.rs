//! The Python extension module `qsd._qsd` (feature `python`; docs/python.md).
//!
//! A thin layer: every function converts Python values to the library's
//! types, calls the library, and converts the result or the error back.
//! Work on NumPy data runs with the GIL released and inside
//! [`guarded`], so a panic in Rust becomes a `qsd.InternalError` instead of
//! crossing into the interpreter.

mod arrays;
mod encoder;
mod errors;
mod measure;
mod play;
mod spec;
mod train;

use pyo3::prelude::*;

pub use errors::{EnvError, EvalError, InternalError, SpecError, TrainError, TrajError};

/// Runs `f` with the GIL released, catching any panic.
pub(crate) fn guarded<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: FnOnce() -> T + Send,
    T: Send,
{
    py.detach(|| caught(f))
}

/// Runs `f`, turning a panic into `qsd.InternalError` (for short work that
/// is not worth releasing the GIL for).
pub(crate) fn caught<T>(f: impl FnOnce() -> T) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|panic| {
        let what = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".into());
        InternalError::new_err(format!("internal error in qsd (please report it): {what}"))
    })
}

/// Triggers a panic inside [`guarded`]: the tests use it to show that a
/// panic in Rust arrives as `qsd.InternalError`, not as a crash.
#[pyfunction]
fn _panic_inside_guard(py: Python<'_>) -> PyResult<()> {
    guarded(py, || panic!("deliberate panic for the test"))
}

#[pymodule]
fn _qsd(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("SpecError", py.get_type::<SpecError>())?;
    m.add("TrajError", py.get_type::<TrajError>())?;
    m.add("EvalError", py.get_type::<EvalError>())?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    m.add("TrainError", py.get_type::<TrainError>())?;
    m.add("EnvError", py.get_type::<EnvError>())?;
    m.add_class::<spec::Spec>()?;
    m.add_class::<encoder::Encoder>()?;
    m.add_class::<measure::Measure>()?;
    m.add_function(wrap_pyfunction!(spec::check, m)?)?;
    m.add_function(wrap_pyfunction!(measure::score, m)?)?;
    m.add_function(wrap_pyfunction!(train::_train, m)?)?;
    m.add_function(wrap_pyfunction!(play::_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(play::_cross_eval, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_inside_guard, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
