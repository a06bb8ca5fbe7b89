//! Python bindings of regcloth: the simulator, the fitting and the exporters as a numpy
//! package (`import regcloth`).
//!
//! The package is a thin layer: every computation is the regcloth library's, called with the
//! same arguments as the command line calls it, so that a run from Python gives the bits of the
//! same run from `regcloth simulate`. This crate only converts:
//!
//! * values: numpy arrays in and out (`(N, 3)` float64 for positions and velocities, copied
//!   both ways; `(S, 2)` int64 for springs), dicts for records (energies, training settings);
//! * errors: [`regcloth::Error`] becomes a Python exception with the library's message (the text
//!   the command line prints): `ValueError` for invalid input, `OSError` for files,
//!   `regcloth.DivergenceError` (with `step`, `particle`, `reason`) for a diverged run, and
//!   `RuntimeError` otherwise. A Rust panic never reaches Python: [`guard`] turns it into a
//!   `RuntimeError`;
//! * time: long calls release the interpreter (`Python::detach`) and check for signals between
//!   frames, so Ctrl-C stops them with `KeyboardInterrupt`.

mod export;
mod learning;
mod scene;
mod simulation;

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use regcloth::{DivergenceReason, Error};
use std::panic::{catch_unwind, AssertUnwindSafe};

pyo3::create_exception!(
    regcloth,
    DivergenceError,
    PyRuntimeError,
    "A simulation left the divergence guard's bounds: `step` (the failing step, counted from 1 as \
     in the message), `particle` (the offending particle) and `reason` (\"non-finite\", \"speed\", \
     \"stretch\" or \"energy\"), with `value`, `limit` and `spring` where the reason has them."
);

/// The Python exception of a library error, with the library's message.
pub(crate) fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let message = e.to_string();
    match e {
        Error::InvalidParameter { .. }
        | Error::Parse { .. }
        | Error::UnknownScene(_)
        | Error::Model(_)
        | Error::Dataset(_)
        | Error::Fit(_) => PyValueError::new_err(message),
        Error::Io { error, .. } if error.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(message)
        }
        Error::Io { .. } => PyOSError::new_err(message),
        Error::Diverged(d) => divergence_error(py, &message, &d),
        Error::Export(_) | Error::NotSettled { .. } => PyRuntimeError::new_err(message),
    }
}

/// A [`DivergenceError`] with its attributes set.
fn divergence_error(py: Python<'_>, message: &str, d: &regcloth::Divergence) -> PyErr {
    let err = DivergenceError::new_err(message.to_owned());
    let (reason, value, limit, spring) = match d.reason {
        DivergenceReason::NonFinite => ("non-finite", None, None, None),
        DivergenceReason::Speed { speed, limit } => ("speed", Some(speed), Some(limit), None),
        DivergenceReason::Stretch { spring, ratio, limit } => ("stretch", Some(ratio), Some(limit), Some(spring)),
        DivergenceReason::Energy { gain, limit } => ("energy", Some(gain), Some(limit), None),
    };
    let value_obj = err.value(py);
    let set = || -> PyResult<()> {
        value_obj.setattr("step", d.step + 1)?;
        value_obj.setattr("particle", d.particle)?;
        value_obj.setattr("reason", reason)?;
        value_obj.setattr("value", value)?;
        value_obj.setattr("limit", limit)?;
        value_obj.setattr("spring", spring)?;
        Ok(())
    };
    match set() {
        Ok(()) => err,
        Err(e) => e,
    }
}

/// A library result as a Python result.
pub(crate) trait IntoPy<T> {
    /// The value, or the library error as a Python exception ([`to_py`]).
    fn py_err(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPy<T> for regcloth::Result<T> {
    fn py_err(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}

/// A `ValueError` in the library's form: `invalid FIELD = VALUE: REASON`.
pub(crate) fn invalid(field: &str, value: impl std::fmt::Display, reason: &str) -> PyErr {
    PyValueError::new_err(Error::invalid(field, value, reason).to_string())
}

/// Raised inside a long call when Python has a pending signal (Ctrl-C): the call unwinds to
/// [`guard`], which returns that signal's exception.
pub(crate) struct Interrupted(pub(crate) PyErr);

/// Runs `f`, turning a Rust panic into a `RuntimeError` (and an [`Interrupted`] unwind into its
/// Python exception) so that no panic crosses into Python.
pub(crate) fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(result) => result,
        Err(payload) => Err(match payload.downcast::<Interrupted>() {
            Ok(interrupted) => interrupted.0,
            Err(payload) => {
                let text = payload
                    .downcast_ref::<&str>()
                    .map(|s| (*s).to_owned())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".to_owned());
                PyRuntimeError::new_err(format!("internal error in regcloth: {text}"))
            }
        }),
    }
}

/// A dict from `(key, value)` pairs.
pub(crate) fn dict<'py, V: IntoPyObject<'py> + Copy>(
    py: Python<'py>,
    items: &[(&str, V)],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in items {
        d.set_item(k, *v)?;
    }
    Ok(d)
}

/// The native module `regcloth._regcloth`; the package `regcloth` re-exports it.
#[pymodule]
fn _regcloth(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DivergenceError", py.get_type::<DivergenceError>())?;
    scene::register(m)?;
    simulation::register(m)?;
    learning::register(m)?;
    export::register(m)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    Ok(())
}

/// An array argument as a float64 array of `D`'s dimensions (converted from any array-like);
/// anything else is a `ValueError` naming `field` and what was given.
pub(crate) fn float_array<'py, D: numpy::ndarray::Dimension + 'py>(
    value: &Bound<'py, PyAny>,
    field: &str,
) -> PyResult<numpy::PyArrayLike<'py, f64, D, numpy::AllowTypeChange>> {
    value.extract().map_err(|_| {
        let given = match value.getattr("shape") {
            Ok(shape) => format!("an array of shape {}", shape.repr().map_or_else(|_| "?".into(), |r| r.to_string())),
            Err(_) => value.repr().map_or_else(|_| "?".into(), |r| r.to_string()),
        };
        let dims = D::NDIM.map_or_else(|| "an".to_owned(), |n| format!("a {n}-dimensional"));
        invalid(field, given, &format!("must be {dims} array of numbers"))
    })
}

/// Panics inside [`guard`]: the test of the promise that no panic reaches Python.
#[pyfunction]
fn _panic_for_tests() -> PyResult<()> {
    guard(|| panic!("a panic raised on purpose"))
}
