//! Binding of `measures.tracking`'s half-loops (`phaserkit._native.half_loops`, core
//! `halfloops::half_loops`).
//!
//! The native memory rule (blocks.rs): every array is borrowed through numpy's registry and
//! copied before it is checked; the walk runs on the copies with the GIL released.

use crate::blocks::{readonly, without_gil};
use crate::convert::check_aligned;
use numpy::PyArray1;
use phaserkit_core::halfloops::half_loops as core_half_loops;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

fn copied<T: numpy::Element + Copy>(a: &Bound<'_, PyArray1<T>>, arg: &str) -> PyResult<Vec<T>> {
    let r = readonly(a, arg)?;
    check_aligned(a, arg)?;
    let v = r.as_slice().map_err(|_| PyTypeError::new_err(format!("{arg}: expected a C-contiguous 1-D array")))?.to_vec();
    Ok(v)
}

/// For each interior reversal of `idx` (sample indices, ascending, with `kind` +1 at a maximum
/// and -1 at a minimum): `(spans, sums)`, the half-loop's common span and its eq. (21) sum over
/// the levels `span * shape` (see the core module). `r` and `y` finite, of one length.
#[pyfunction]
fn half_loops<'py>(
    py: Python<'py>,
    r: &Bound<'py, PyArray1<f64>>,
    y: &Bound<'py, PyArray1<f64>>,
    idx: &Bound<'py, PyArray1<i64>>,
    kind: &Bound<'py, PyArray1<f64>>,
    shape: &Bound<'py, PyArray1<f64>>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
    let (rv, yv, kv, sv) = (copied(r, "r")?, copied(y, "y")?, copied(kind, "kind")?, copied(shape, "shape")?);
    let iv = copied(idx, "idx")?;
    if rv.len() != yv.len() {
        return Err(PyValueError::new_err(format!("y: expected {} samples like r, got {}", rv.len(), yv.len())));
    }
    if kv.len() != iv.len() {
        return Err(PyValueError::new_err(format!("kind: expected {} values like idx, got {}", iv.len(), kv.len())));
    }
    if let Some(i) = rv.iter().chain(&yv).position(|v| !v.is_finite()) {
        let (arg, at) = if i < rv.len() { ("r", i) } else { ("y", i - rv.len()) };
        return Err(PyValueError::new_err(format!("{arg}[{at}] is not finite")));
    }
    if sv.is_empty() || sv.iter().any(|s| !(0.0..=1.0).contains(s)) {
        return Err(PyValueError::new_err("shape: expected at least one level, each in [0, 1]"));
    }
    let mut at = Vec::with_capacity(iv.len());
    for (j, &i) in iv.iter().enumerate() {
        if i < 0 || i as usize >= rv.len() || (j > 0 && (i as usize) <= at[j - 1]) {
            return Err(PyValueError::new_err(format!(
                "idx[{j}]: expected ascending sample indices in [0, {}), got {i}",
                rv.len()
            )));
        }
        at.push(i as usize);
    }
    let m = at.len().saturating_sub(2);
    let (mut spans, mut sums) = (vec![0.0; m], vec![0.0; m]);
    without_gil(py, || core_half_loops(&rv, &yv, &at, &kv, &sv, &mut spans, &mut sums));
    Ok((PyArray1::from_vec(py, spans), PyArray1::from_vec(py, sums)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(half_loops, m)?)?;
    Ok(())
}
