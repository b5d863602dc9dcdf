//! Binding of the row filter behind `phaserkit.model`'s generic stage
//! (`phaserkit._native.lfilter_rows`, core `lfilter::lfilter_rows`: scipy's lfilter bit for bit).
//!
//! The native memory rule (blocks.rs): every array is borrowed through numpy's registry and
//! copied before it is checked; the filter runs on the copy of `x` with the GIL released and that
//! copy becomes the result (no second buffer).

use crate::blocks::{readonly, without_gil};
use crate::convert::{check_aligned, to_py};
use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2, PyArray3, PyUntypedArrayMethods};
use phaserkit_core::lfilter::{lfilter_rows as core_lfilter_rows, sosfilt_rows as core_sosfilt_rows};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

fn copied<D: numpy::ndarray::Dimension>(a: &Bound<'_, numpy::PyArray<f64, D>>, arg: &str) -> PyResult<Vec<f64>> {
    let r = readonly(a, arg)?;
    check_aligned(a, arg)?;
    let v = r.as_slice().map_err(|_| PyTypeError::new_err(format!("{arg}: expected a C-contiguous float64 array")))?.to_vec();
    Ok(v)
}

/// Each row of `x` (rows, n) filtered by b / a from the delay state `zi` (rows, m - 1), or from
/// rest: `scipy.signal.lfilter(b, a, x, axis=-1, zi=zi)[0]` bit for bit when len(a) > 1.
#[pyfunction]
#[pyo3(signature = (b, a, x, zi=None))]
fn lfilter_rows<'py>(
    py: Python<'py>,
    b: &Bound<'py, PyArray1<f64>>,
    a: &Bound<'py, PyArray1<f64>>,
    x: &Bound<'py, PyArray2<f64>>,
    zi: Option<&Bound<'py, PyArray2<f64>>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (rows, n) = (x.shape()[0], x.shape()[1]);
    let (bv, av) = (copied(b, "b")?, copied(a, "a")?);
    let mut xv = copied(x, "x")?;
    let zv = zi.map(|z| copied(z, "zi")).transpose()?;
    if let (Some(z), Some(za)) = (&zv, zi) {
        let m = bv.len().max(av.len());
        if za.shape()[0] != rows || z.len() != rows * m.saturating_sub(1) {
            return Err(to_py(phaserkit_core::Error::shape("zi", format!("({rows}, {})", m.saturating_sub(1)), format!("{:?}", za.shape()))));
        }
    }
    without_gil(py, || core_lfilter_rows(&bv, &av, &mut xv, n, zv.as_deref())).map_err(to_py)?;
    let arr = Array2::from_shape_vec((rows, n), xv).map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, arr))
}

/// Each row of `x` (rows, n) through the sections `sos` (sections, 6) from the states `zi`
/// (rows, sections, 2), or from rest: `scipy.signal.sosfilt(sos, x, axis=-1, zi=zi)[0]` bit for bit.
#[pyfunction]
#[pyo3(signature = (sos, x, zi=None))]
fn sosfilt_rows<'py>(
    py: Python<'py>,
    sos: &Bound<'py, PyArray2<f64>>,
    x: &Bound<'py, PyArray2<f64>>,
    zi: Option<&Bound<'py, PyArray3<f64>>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (rows, n) = (x.shape()[0], x.shape()[1]);
    if sos.shape()[1] != 6 {
        return Err(to_py(phaserkit_core::Error::shape("sos", "(sections, 6)", format!("{:?}", sos.shape()))));
    }
    let sv = copied(sos, "sos")?;
    let mut xv = copied(x, "x")?;
    let zv = zi.map(|z| copied(z, "zi")).transpose()?;
    if let Some(za) = zi {
        if za.shape() != [rows, sos.shape()[0], 2] {
            return Err(to_py(phaserkit_core::Error::shape("zi", format!("({rows}, {}, 2)", sos.shape()[0]), format!("{:?}", za.shape()))));
        }
    }
    without_gil(py, || core_sosfilt_rows(&sv, &mut xv, n, zv.as_deref())).map_err(to_py)?;
    let arr = Array2::from_shape_vec((rows, n), xv).map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, arr))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(lfilter_rows, m)?)?;
    m.add_function(wrap_pyfunction!(sosfilt_rows, m)?)?;
    Ok(())
}
