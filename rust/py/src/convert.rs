//! Shared glue: core errors to Python exceptions, numpy borrowing, and the short-block fast
//! path of every streaming processor. (Float inputs and output buffers of the filters live in
//! filters.rs, shared with plant.rs.)

use numpy::npyffi::{NPY_ARRAY_ALIGNED, NPY_ARRAY_WRITEABLE};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use phaserkit_core::Error;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Blocks shorter than this run with the GIL held: releasing and retaking it costs more than
/// processing a couple of thousand samples.
pub(crate) const GIL_RELEASE_MIN: usize = 2048;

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
    if limit == f64::INFINITY {
        return check_finite(x, arg);
    }
    match x.iter().position(|v| !(v.abs() <= limit)) {
        None => Ok(()),
        Some(i) if !x[i].is_finite() => Err(to_py(phaserkit_core::error::Error::NonFinite { arg, index: i })),
        Some(i) => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "{arg}[{i}]: |value| must be <= {limit:e} (larger inputs overflow a linear filter's state), got {:e}",
            x[i]
        ))),
    }
}

/// `f` over a block, the GIL released for long ones.
pub(crate) fn run<F>(py: Python<'_>, xs: &[f64], ys: &mut [f64], f: &mut F)
where
    F: FnMut(&[f64], &mut [f64]) + Send,
{
    if xs.len() >= GIL_RELEASE_MIN {
        py.allow_threads(|| f(xs, ys));
    } else {
        f(xs, ys);
    }
}

/// Process into a new array. It skips numpy's borrow registry, which is a large part of the
/// cost of a one-sample call.
pub(crate) fn into_fresh<'py, F>(py: Python<'py>, xs: &[f64], f: &mut F) -> PyResult<Bound<'py, PyArray1<f64>>>
where
    F: FnMut(&[f64], &mut [f64]) + Send,
{
    let arr = PyArray1::<f64>::zeros(py, xs.len(), false);
    // SAFETY: `arr` was created just above and nothing else refers to it yet (not Python, not
    // another thread), so this mutable view cannot alias.
    let ys = unsafe { arr.as_slice_mut() }.map_err(|_| PyValueError::new_err("internal: a new array is not contiguous"))?;
    run(py, xs, ys, f);
    Ok(arr)
}

/// Whether an array's flags have all of `mask`.
fn has_flags<T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &Bound<'_, numpy::PyArray<T, D>>,
    mask: std::os::raw::c_int,
) -> bool {
    // SAFETY: reading the flags of a live array object.
    unsafe { (*a.as_array_ptr()).flags & mask == mask }
}

/// A short block (one-sample calls in a control loop): `x` through `f` into a new array, or
/// into `out`, with slices taken without numpy's borrow registry, which costs about as much as
/// the rest of such a call. Sound because the GIL is held throughout and no Python code runs,
/// so nothing in this process can touch the arrays meanwhile except native code that released
/// the GIL, which the registry does not stop either; the output is a new array, or `out`
/// checked writeable and disjoint from `x`. Non-finite input raises before `f` runs.
///
/// None when this path does not apply (a long block, a strided or unaligned `x`, an `out` that
/// is not an aligned writeable C-contiguous float64 array of the same length disjoint from
/// `x`): the caller's general path handles it and reports what is wrong.
pub(crate) fn short_block<'py, F>(
    py: Python<'py>,
    xa: &Bound<'py, PyArray1<f64>>,
    out: Option<&Bound<'py, PyAny>>,
    arg: &'static str,
    limit: f64,
    f: &mut F,
) -> Option<PyResult<Bound<'py, PyArray1<f64>>>>
where
    F: FnMut(&[f64], &mut [f64]) + Send,
{
    let n = xa.len();
    if n == 0 || n >= GIL_RELEASE_MIN || !xa.is_c_contiguous() || !has_flags(xa, NPY_ARRAY_ALIGNED) {
        return None;
    }
    // SAFETY: as above; `x` is an aligned C-contiguous array of n float64 values.
    let x = unsafe { std::slice::from_raw_parts(xa.data(), n) };
    let Some(o) = out else {
        return Some(check_input(x, arg, limit).and_then(|_| into_fresh(py, x, f)));
    };
    let oa = o.downcast::<PyArray1<f64>>().ok()?;
    let (xp, op) = (xa.data() as usize, oa.data() as usize);
    let disjoint = xp + 8 * n <= op || op + 8 * n <= xp;
    if oa.len() != n || !oa.is_c_contiguous() || !has_flags(oa, NPY_ARRAY_WRITEABLE | NPY_ARRAY_ALIGNED) || !disjoint {
        return None;
    }
    Some(check_input(x, arg, limit).map(|_| {
        // SAFETY: as above; `out` is an aligned writeable C-contiguous array of n float64
        // values that does not overlap `x`.
        let ys = unsafe { std::slice::from_raw_parts_mut(oa.data(), n) };
        f(x, ys);
        oa.clone()
    }))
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
