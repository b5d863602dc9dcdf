//! Bindings of the model's stand-ins for scipy routines (`phaserkit._native.bspline_basis`,
//! `running_median`; core `standins`: scipy's numbers bit for bit).
//!
//! The native memory rule (blocks.rs): every array is borrowed through numpy's registry and
//! copied before it is checked; the work runs on the copies with the GIL released.

use crate::blocks::{readonly, without_gil};
use crate::convert::{check_aligned, to_py};
use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2};
use phaserkit_core::standins::{cubic_bspline_basis, running_median as core_running_median};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

fn copied(a: &Bound<'_, PyArray1<f64>>, arg: &str) -> PyResult<Vec<f64>> {
    let r = readonly(a, arg)?;
    check_aligned(a, arg)?;
    let v = r.as_slice().map_err(|_| PyTypeError::new_err(format!("{arg}: expected a C-contiguous float64 array")))?.to_vec();
    Ok(v)
}

/// The (len(t) - 4, len(x)) cubic B-spline basis on the knot vector `t` at the points `x`
/// (inside the knots' range): `BSpline(t, eye(len(t) - 4), 3)(x).T` bit for bit.
#[pyfunction]
fn bspline_basis<'py>(py: Python<'py>, t: &Bound<'py, PyArray1<f64>>, x: &Bound<'py, PyArray1<f64>>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (tv, xv) = (copied(t, "t")?, copied(x, "x")?);
    let npts = xv.len();
    let out = without_gil(py, || cubic_bspline_basis(&tv, &xv)).map_err(to_py)?;
    let rows = tv.len() - 4;
    let arr = Array2::from_shape_vec((rows, npts), out).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, arr))
}

/// The running median of `x` over `size` (odd) samples, ends extended by their nearest sample:
/// `scipy.ndimage.median_filter(x, size, mode="nearest")`.
#[pyfunction]
fn running_median<'py>(py: Python<'py>, x: &Bound<'py, PyArray1<f64>>, size: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let xv = copied(x, "x")?;
    let out = without_gil(py, || core_running_median(&xv, size)).map_err(to_py)?;
    Ok(PyArray1::from_vec(py, out))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(bspline_basis, m)?)?;
    m.add_function(wrap_pyfunction!(running_median, m)?)?;
    Ok(())
}
