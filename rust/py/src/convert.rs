//! Shared glue: core errors to Python exceptions, numpy slices and the checks on inputs. (How
//! block calls borrow, copy and release the GIL is blocks.rs; float inputs and output buffers of
//! the filters live in filters.rs, shared with plant.rs.)

use numpy::npyffi::NPY_ARRAY_ALIGNED;
use numpy::{PyReadonlyArray1, PyUntypedArrayMethods};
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
    check_aligned(arr, arg)?;
    arr.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{arg}: must be a C-contiguous float64 array")))
}

/// rust-numpy's slices check contiguity, not alignment, and a slice of unaligned data is
/// undefined behaviour: an unaligned array (e.g. `np.frombuffer(b, offset=1)`) raises TypeError
/// (the Python layer copies such an input, and refuses such an `out`).
pub(crate) fn check_aligned<T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &Bound<'_, numpy::PyArray<T, D>>,
    arg: &str,
) -> PyResult<()> {
    if !has_flags(a, NPY_ARRAY_ALIGNED) {
        return Err(pyo3::exceptions::PyTypeError::new_err(format!("{arg}: expected an aligned float64 array")));
    }
    Ok(())
}

/// Validate finiteness before any state changes (the streaming contract: a bad block leaves
/// the processor as it was).
pub fn check_finite(x: &[f64], arg: &'static str) -> PyResult<()> {
    phaserkit_core::error::check_finite(arg, x).map_err(to_py)
}

/// The largest input magnitude the linear filters take (the core owns it, beside the state
/// limits derived from it).
pub use phaserkit_core::headroom::LINEAR_MAX;

/// Finite values of magnitude at most `limit` (`f64::INFINITY`: finite values), else
/// ValueError naming `arg` and the first bad index.
pub fn check_input(x: &[f64], arg: &'static str, limit: f64) -> PyResult<()> {
    check_input_at(x, arg, limit, 0)
}

/// [`check_input`] on the part of a block that starts at sample `offset`: the index in the
/// message counts from the block's start.
pub fn check_input_at(x: &[f64], arg: &'static str, limit: f64, offset: usize) -> PyResult<()> {
    if limit == f64::INFINITY {
        return phaserkit_core::error::check_finite(arg, x).map_err(|e| match e {
            Error::NonFinite { arg, index } => to_py(Error::NonFinite { arg, index: offset + index }),
            other => to_py(other),
        });
    }
    match x.iter().position(|v| !(v.abs() <= limit)) {
        None => Ok(()),
        Some(i) if !x[i].is_finite() => Err(to_py(phaserkit_core::error::Error::NonFinite { arg, index: offset + i })),
        Some(i) => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "{arg}[{}]: |value| must be <= {limit:e} (larger inputs overflow a linear filter's state), got {:e}",
            offset + i,
            x[i]
        ))),
    }
}

/// Whether an array's flags have all of `mask`.
pub(crate) fn has_flags<T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &Bound<'_, numpy::PyArray<T, D>>,
    mask: std::os::raw::c_int,
) -> bool {
    // SAFETY: reading the flags of a live array object.
    unsafe { (*a.as_array_ptr()).flags & mask == mask }
}

/// One sample handed in from Python, at full speed for every floating scalar: a float (numpy's
/// float64 is a subclass) is read directly, another numpy floating scalar (float32, float16,
/// longdouble) after one type check. Anything else raises TypeError, the signal for the Python
/// wrapper to check it with its own message and call again (the common case costs one call).
pub(crate) fn sample_value(x: &Bound<'_, PyAny>, arg: &str) -> PyResult<f64> {
    if let Ok(f) = x.downcast::<pyo3::types::PyFloat>() {
        return Ok(f.value());
    }
    static FLOATING: pyo3::sync::GILOnceCell<Py<pyo3::types::PyType>> = pyo3::sync::GILOnceCell::new();
    if x.is_instance(FLOATING.import(x.py(), "numpy", "floating")?)? {
        return x.extract::<f64>();
    }
    Err(pyo3::exceptions::PyTypeError::new_err(format!(
        "{arg}: expected a real number, got {}",
        x.get_type().name()?
    )))
}
