//! Shared glue: core errors to Python exceptions, numpy borrowing and output buffers.

use numpy::{PyArray1, PyReadonlyArray1, PyReadwriteArray1, PyUntypedArrayMethods};
use phaserkit_core::Error;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Core errors are caller mistakes: they become `ValueError` with the core's message.
pub fn to_py(e: Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A contiguous read-only view; the Python layer already made the array contiguous float64,
/// so failing here means someone called `_native` directly with a strided array.
pub fn slice<'a>(arr: &'a PyReadonlyArray1<'_, f64>, arg: &str) -> PyResult<&'a [f64]> {
    arr.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{arg}: must be a C-contiguous float64 array")))
}

/// Validate finiteness before any state changes (the streaming contract: a bad block leaves
/// the processor as it was).
pub fn check_finite(x: &[f64], arg: &'static str) -> PyResult<()> {
    phaserkit_core::error::check_finite(arg, x).map_err(to_py)
}

/// Run `f(x, y)` over `x` with the GIL released, writing into `out` if given (it must have the
/// same length and be contiguous) or into a new array moved into numpy without copying.
pub fn run_block<'py, F>(
    py: Python<'py>,
    x: &[f64],
    out: Option<PyReadwriteArray1<'py, f64>>,
    f: F,
) -> PyResult<Option<Bound<'py, PyArray1<f64>>>>
where
    F: FnOnce(&[f64], &mut [f64]) + Send,
{
    match out {
        Some(mut o) => {
            if o.len() != x.len() {
                return Err(PyValueError::new_err(format!(
                    "out: expected shape ({},) like x, got ({},)",
                    x.len(),
                    o.len()
                )));
            }
            let ys = o
                .as_slice_mut()
                .map_err(|_| PyValueError::new_err("out: must be a writeable C-contiguous float64 array"))?;
            py.allow_threads(|| f(x, ys));
            Ok(None)
        }
        None => {
            let mut v = vec![0.0; x.len()];
            py.allow_threads(|| f(x, &mut v));
            Ok(Some(PyArray1::from_vec(py, v)))
        }
    }
}
