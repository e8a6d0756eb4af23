//! The module's exceptions, and the library's errors converted to them.
//! Every message is the library's own rendering; the attributes carry the
//! same facts as data.

use crate::diag::{self, Diagnostic, Style};
use crate::lang::Checked;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyList;

pyo3::create_exception!(
    qsd,
    SpecError,
    PyValueError,
    "A `.bd` spec failed to check. `str()` is the report `qsd check` prints; \
     `.diagnostics` is the list `qsd check --format json` prints (dicts with \
     code, severity, message, line, column, span, help); `.file` names the spec."
);
pyo3::create_exception!(
    qsd,
    TrajError,
    PyValueError,
    "Trajectory input is malformed (missing stream, wrong dtype or shape, \
     mismatched episode lengths, non-finite value, id out of range). \
     `.stream`, `.episode` and `.step` say where, when known."
);
pyo3::create_exception!(
    qsd,
    EvalError,
    PyValueError,
    "A BD could not be computed on an episode (no step selected, or a \
     NaN/infinite value). `str()` points into the spec; `.code`, `.episode` \
     and `.bd` say which."
);
pyo3::create_exception!(
    qsd,
    TrainError,
    PyRuntimeError,
    "A training run (`qsd.train`) stopped on an error: a bad config, spec or \
     env, or a failure while training. `str()` is what `qsd train` prints."
);
pyo3::create_exception!(
    qsd,
    EnvError,
    TrainError,
    "An env made by `qsd.train`'s `env_fn` raised while it was reset or \
     stepped. `str()` names the agent, the env and its step; `__cause__` is \
     the exception the env raised."
);
pyo3::create_exception!(
    qsd,
    InternalError,
    PyRuntimeError,
    "A bug in qsd: a panic in the Rust library, caught before it reached Python."
);

/// Plain text, as `qsd` prints when stderr is not a terminal.
pub const PLAIN: Style = Style {
    color: false,
    width: 100,
};

/// A serde_json value as the Python object `json.loads` makes of it.
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

/// The diagnostics of a check that `keep` selects, as `qsd check --format json` lists them.
pub fn diagnostics_json(
    checked: &Checked,
    keep: impl Fn(&Diagnostic) -> bool,
) -> serde_json::Value {
    let list: Vec<_> = checked
        .diagnostics
        .iter()
        .filter(|d| keep(d))
        .map(|d| d.to_json(&checked.source))
        .collect();
    serde_json::Value::Array(list)
}

/// `SpecError` for a spec with errors: every diagnostic, rendered as `qsd check` does.
pub fn spec_error(py: Python<'_>, file: &str, checked: &Checked) -> PyErr {
    let mut text: String = checked
        .diagnostics
        .iter()
        .map(|d| diag::render(d, file, &checked.source, PLAIN))
        .collect();
    let errors = checked.diagnostics.iter().filter(|d| d.is_error()).count();
    let warnings = checked.diagnostics.len() - errors;
    text.push_str(&format!(
        "{file}: invalid ({errors} error{}, {warnings} warning{})",
        if errors == 1 { "" } else { "s" },
        if warnings == 1 { "" } else { "s" }
    ));
    let err = SpecError::new_err(text);
    let value = err.value(py);
    let list = json_to_py(py, &diagnostics_json(checked, |_| true))
        .unwrap_or_else(|_| PyList::empty(py).into_any());
    let _ = value.setattr("diagnostics", list);
    let _ = value.setattr("file", file);
    err
}

/// `TrajError` for a library trajectory error, with where it happened as attributes.
pub fn traj_error(py: Python<'_>, e: &crate::traj::TrajError) -> PyErr {
    use crate::traj::TrajError as T;
    let (stream, episode, step): (Option<&str>, Option<usize>, Option<usize>) = match e {
        T::MissingStream { stream, .. }
        | T::NotInSchema { stream, .. }
        | T::LengthMismatch { stream, .. }
        | T::WrongShape { stream, .. }
        | T::WrongDtype { stream, .. } => (Some(stream), None, None),
        T::EmptyEpisode { episode, .. } => (None, Some(*episode), None),
        T::IdOutOfRange {
            stream,
            episode,
            step,
            ..
        }
        | T::UnknownName {
            stream,
            episode,
            step,
            ..
        }
        | T::NonFinite {
            stream,
            episode,
            step,
            ..
        }
        | T::InvalidBool {
            stream,
            episode,
            step,
            ..
        } => (Some(stream), Some(*episode), Some(*step)),
        _ => (None, None, None),
    };
    with_attrs(
        py,
        TrajError::new_err(e.to_string()),
        vec![
            ("stream", Attr::Text(stream.map(str::to_string))),
            ("episode", Attr::Index(episode)),
            ("step", Attr::Index(step)),
        ],
    )
}

/// A library evaluation error: `TrajError` when the input was at fault
/// (no spec location), `EvalError` rendered into the spec otherwise.
pub fn eval_error(
    py: Python<'_>,
    e: &crate::compile::EvalError,
    file: &str,
    source: &str,
) -> PyErr {
    if e.span.is_none() {
        return with_attrs(
            py,
            TrajError::new_err(e.message.clone()),
            vec![
                ("stream", Attr::Text(None)),
                ("episode", Attr::Index(e.episode)),
                ("step", Attr::Index(None)),
            ],
        );
    }
    let text = e.render(file, source, PLAIN);
    with_attrs(
        py,
        EvalError::new_err(text.trim_end().to_string()),
        vec![
            ("code", Attr::Text(Some(e.code.id().to_string()))),
            ("episode", Attr::Index(e.episode)),
            ("bd", Attr::Text(e.bd.clone())),
        ],
    )
}

/// An exception attribute: an index or a name, `None` when unknown.
pub enum Attr {
    Index(Option<usize>),
    Text(Option<String>),
}

/// Sets the attributes on the exception value.
pub fn with_attrs(py: Python<'_>, err: PyErr, attrs: Vec<(&str, Attr)>) -> PyErr {
    let value = err.value(py);
    for (name, a) in attrs {
        // Setting a plain attribute on a fresh exception cannot fail.
        let _ = match a {
            Attr::Index(v) => value.setattr(name, v),
            Attr::Text(v) => value.setattr(name, v),
        };
    }
    err
}
