//! Shared glue: core errors to Python exceptions and numpy borrowing. (The one-sample fast
//! path and output buffers live in filters.rs, shared with plant.rs.)

use numpy::PyReadonlyArray1;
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
