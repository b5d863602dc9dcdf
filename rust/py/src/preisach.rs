//! Bindings of the Preisach operator (`phaserkit._native.Preisach`, `_native.relay_basis`).
//!
//! Thin on purpose: the Python class `phaserkit.Preisach` carries the docs, argument coercion and
//! pickling. Here every entry point validates before it touches state, borrows numpy memory
//! without copying and releases the GIL for long blocks. Arrays of the wrong type or layout raise
//! `TypeError` so that the Python wrapper can coerce them and call again (its fast path for the
//! common case costs one call).

use crate::blocks::{into_new, readonly, run_block, short_block, without_gil, Input};
use crate::convert::{check_aligned, check_finite, to_py};
use numpy::ndarray::Array2;
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods,
};
use phaserkit_core::nnls::{nnls_gram as core_nnls_gram, NnlsError};
use phaserkit_core::preisach::{
    basis_cells, relay_basis as core_relay_basis, relay_basis_rows as core_relay_basis_rows, Initial,
    Preisach, PreisachState,
};
use phaserkit_core::sos::parse_sos;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

#[pyclass(module = "phaserkit._native", name = "Preisach")]
#[derive(Clone)]
pub struct PyPreisach {
    pub inner: Preisach,
}

fn contiguous<'a>(a: &'a PyReadonlyArray1<'_, f64>, arg: &str) -> PyResult<&'a [f64]> {
    check_aligned(a, arg)?;
    a.as_slice().map_err(|_| PyTypeError::new_err(format!("{arg}: expected a C-contiguous float64 array")))
}

fn parse_initial(kind: &str, points: Option<PyReadonlyArray1<'_, f64>>, steps: Option<usize>, p: &Preisach) -> PyResult<Initial> {
    Ok(match kind {
        "negative" => Initial::Negative,
        "positive" => Initial::Positive,
        "demagnetised" | "demagnetized" => {
            let k = steps.unwrap_or_else(|| p.default_demag_steps());
            if k == 0 {
                return Err(PyValueError::new_err("demag_steps: must be >= 1, got 0"));
            }
            Initial::Demagnetised { steps: k }
        }
        "points" => {
            let a = points.ok_or_else(|| PyValueError::new_err("initial: turning points missing"))?;
            let x = contiguous(&a, "initial")?;
            check_finite(x, "initial")?;
            Initial::Points(x.to_vec())
        }
        other => {
            return Err(PyValueError::new_err(format!(
                "initial: expected 'negative', 'positive', 'demagnetised' or an array of turning points, got {other:?}"
            )))
        }
    })
}

#[pymethods]
impl PyPreisach {
    #[staticmethod]
    fn from_relays(
        alpha: &Bound<'_, PyArray1<f64>>,
        beta: &Bound<'_, PyArray1<f64>>,
        weight: &Bound<'_, PyArray1<f64>>,
    ) -> PyResult<Self> {
        let (alpha, beta, weight) = (readonly(alpha, "alpha")?, readonly(beta, "beta")?, readonly(weight, "weight")?);
        let inner = Preisach::from_relays(contiguous(&alpha, "alpha")?, contiguous(&beta, "beta")?, contiguous(&weight, "weight")?)
            .map_err(to_py)?;
        Ok(PyPreisach { inner })
    }

    #[staticmethod]
    #[pyo3(signature = (weights, u_min, u_max, reversible=None))]
    fn from_density(
        weights: &Bound<'_, PyArray2<f64>>,
        u_min: f64,
        u_max: f64,
        reversible: Option<&Bound<'_, PyArray1<f64>>>,
    ) -> PyResult<Self> {
        let weights = readonly(weights, "weights")?;
        let reversible = reversible.map(|a| readonly(a, "reversible")).transpose()?;
        let shape = weights.shape();
        if shape[0] != shape[1] {
            return Err(PyValueError::new_err(format!(
                "weights: expected a square (N, N) array, got shape ({}, {})",
                shape[0], shape[1]
            )));
        }
        let n = shape[0];
        check_aligned(&weights, "weights")?;
        let w = weights
            .as_slice()
            .map_err(|_| PyTypeError::new_err("weights: expected a C-contiguous float64 array"))?;
        let r = match &reversible {
            Some(a) => Some(contiguous(a, "reversible")?),
            None => None,
        };
        let inner = Preisach::from_density_with(w, r, n, u_min, u_max).map_err(to_py)?;
        Ok(PyPreisach { inner })
    }

    /// Set the initial state (and go there). `kind` in negative/positive/demagnetised/points.
    #[pyo3(signature = (kind, points=None, steps=None))]
    fn set_initial(&mut self, kind: &str, points: Option<&Bound<'_, PyArray1<f64>>>, steps: Option<usize>) -> PyResult<()> {
        let points = points.map(|a| readonly(a, "initial")).transpose()?;
        let init = parse_initial(kind, points, steps, &self.inner)?;
        self.inner = self.inner.clone().with_initial(&init).map_err(to_py)?;
        Ok(())
    }

    fn set_capacity(&mut self, capacity: usize) -> PyResult<()> {
        self.inner = self.inner.clone().with_capacity(capacity).map_err(to_py)?;
        Ok(())
    }

    fn set_chatter_tol(&mut self, tol: f64) -> PyResult<()> {
        self.inner = self.inner.clone().with_chatter_tolerance(tol).map_err(to_py)?;
        Ok(())
    }

    /// Process a C-contiguous float64 1-D array; `out` (same length, writeable) is filled and
    /// returned when given. Non-finite input raises before any state changes.
    #[pyo3(signature = (u, out=None))]
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        u: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let ua = u
            .downcast::<PyArray1<f64>>()
            .map_err(|_| PyTypeError::new_err("u: expected a 1-D float64 numpy array"))?;
        let inner = &mut self.inner;
        if let Some(r) = short_block(py, ua, out, "u", f64::INFINITY, inner) {
            return r;
        }
        let ro = readonly(ua, "u")?;
        let oa = match out {
            None => None,
            Some(o) => {
                let oa = o
                    .downcast::<PyArray1<f64>>()
                    .map_err(|_| PyTypeError::new_err("out: expected a 1-D float64 numpy array"))?;
                if oa.len() != ua.len() {
                    return Err(PyValueError::new_err(format!(
                        "out: expected shape ({},) like u, got ({},)",
                        ua.len(),
                        oa.len()
                    )));
                }
                if !oa.is_contiguous() {
                    return Err(PyTypeError::new_err("out: expected a C-contiguous float64 array"));
                }
                Some(oa.clone())
            }
        };
        let oa = match oa {
            Some(oa) => oa,
            None => {
                let x = contiguous(&ro, "u")?;
                return into_new(py, x.len(), |ys| run_block(py, Input::of(x), ys, "u", f64::INFINITY, inner));
            }
        };
        check_aligned(&oa, "out")?;
        match oa.try_readwrite() {
            Ok(mut rw) => {
                let x = contiguous(&ro, "u")?;
                let ys = rw
                    .as_slice_mut()
                    .map_err(|_| PyTypeError::new_err("out: expected a writeable C-contiguous float64 array"))?;
                run_block(py, Input::of(x), ys, "u", f64::INFINITY, inner)?;
            }
            Err(_) => {
                // `out` overlaps `u` (in-place use) or is read-only: work from a copy of `u`.
                let xv = contiguous(&ro, "u")?.to_vec();
                check_finite(&xv, "u")?;
                drop(ro);
                let mut rw = oa
                    .try_readwrite()
                    .map_err(|e| PyValueError::new_err(format!("out: cannot write into this array ({e})")))?;
                let ys = rw
                    .as_slice_mut()
                    .map_err(|_| PyTypeError::new_err("out: expected a writeable C-contiguous float64 array"))?;
                run_block(py, Input::of(&xv), ys, "u", f64::INFINITY, inner)?;
            }
        }
        Ok(oa)
    }

    /// One sample as a Python float (the cheapest call); non-finite raises ValueError.
    fn step(&mut self, u: f64) -> PyResult<f64> {
        if !u.is_finite() {
            return Err(PyValueError::new_err(format!("u is {u}; only finite values are allowed")));
        }
        Ok(self.inner.process(u))
    }

    /// `step` under the streaming vocabulary's name, taking any numpy floating scalar too.
    fn process_sample(&mut self, u: &Bound<'_, PyAny>) -> PyResult<f64> {
        let v = crate::convert::sample_value(u, "u")?;
        self.step(v)
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    fn output(&self) -> f64 {
        self.inner.output()
    }

    fn total_weight(&self) -> f64 {
        self.inner.total_weight()
    }

    fn input_range(&self) -> (f64, f64) {
        self.inner.input_range()
    }

    fn capacity(&self) -> usize {
        self.inner.capacity()
    }

    fn chatter_tol(&self) -> f64 {
        self.inner.chatter_tol()
    }

    fn grid_size(&self) -> Option<usize> {
        self.inner.grid_size()
    }

    fn memory<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.memory())
    }

    fn initial_memory<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.initial_memory())
    }

    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.state().points)
    }

    fn set_state(&mut self, points: &Bound<'_, PyArray1<f64>>) -> PyResult<()> {
        let points = readonly(points, "state")?;
        let s = PreisachState { points: contiguous(&points, "state")?.to_vec() };
        self.inner.set_state(&s).map_err(to_py)
    }

    fn copy(&self) -> Self {
        self.clone()
    }

    fn __repr__(&self) -> String {
        let (lo, hi) = self.inner.input_range();
        match self.inner.grid_size() {
            Some(n) => format!("Preisach(grid {n}x{n} on [{lo}, {hi}], total_weight={})", self.inner.total_weight()),
            None => format!("Preisach(relays on [{lo}, {hi}], total_weight={})", self.inner.total_weight()),
        }
    }
}

/// Cell-by-cell outputs of a unit-mass n x n density grid along `u` (see the Python docs).
#[pyfunction]
#[pyo3(signature = (u, n, u_min, u_max, kind="negative", points=None, steps=None))]
#[allow(clippy::too_many_arguments)]
fn relay_basis<'py>(
    py: Python<'py>,
    u: &Bound<'py, PyArray1<f64>>,
    n: usize,
    u_min: f64,
    u_max: f64,
    kind: &str,
    points: Option<&Bound<'py, PyArray1<f64>>>,
    steps: Option<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (u, points) = (readonly(u, "u")?, points.map(|a| readonly(a, "initial")).transpose()?);
    // Built from a copy, checked, with no borrow left while the GIL is released: a thread that
    // writes into `u` meanwhile changes nothing (the copy is 1 / cells of the basis's size).
    let x = contiguous(&u, "u")?.to_vec();
    drop(u);
    check_finite(&x, "u")?;
    // the working arrays first (with checked arithmetic: any n is refused, never a panic)
    let cells = basis_cells(n, None).map_err(to_py)?;
    if x.len().checked_mul(cells).is_none_or(|t| t > (1usize << 28)) {
        return Err(PyValueError::new_err(format!(
            "n: the basis ({} x n(n+1)/2 values) exceeds 2^28 values for n = {n}; use fewer samples or cells",
            x.len()
        )));
    }
    let init = checked_initial(n, u_min, u_max, kind, points, steps)?;
    let mut buf = vec![0.0; x.len() * cells];
    let res = without_gil(py, || core_relay_basis(&x, n, u_min, u_max, &init, &mut buf));
    res.map_err(to_py)?;
    let arr = Array2::from_shape_vec((x.len(), cells), buf).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, arr))
}

/// The initial state, checked on an operator of this grid (range included) before the long run;
/// `n` has passed `basis_cells`, so the probe's n x n zeros fit.
fn checked_initial(n: usize, u_min: f64, u_max: f64, kind: &str, points: Option<PyReadonlyArray1<'_, f64>>, steps: Option<usize>) -> PyResult<Initial> {
    let probe = Preisach::from_density(&vec![0.0; n * n], n, u_min, u_max).map_err(to_py)?;
    let init = parse_initial(kind, points, steps, &probe)?;
    probe.with_initial(&init).map_err(to_py)?;
    Ok(init)
}

/// Validates the grid and the initial state as `relay_basis` does; the number of cells.
fn basis_setup(n: usize, u_min: f64, u_max: f64, kind: &str, points: Option<PyReadonlyArray1<'_, f64>>, steps: Option<usize>) -> PyResult<(usize, Initial)> {
    let cells = basis_cells(n, None).map_err(to_py)?;
    if cells > (1usize << 20) {
        return Err(PyValueError::new_err(format!("n: {n} gives more than 2^20 cells")));
    }
    Ok((cells, checked_initial(n, u_min, u_max, kind, points, steps)?))
}

/// Rows `rows` (increasing) of the relay basis with every column filtered by `sos` (see
/// `phaserkit.model.basis.basis_rows`).
#[pyfunction]
#[pyo3(signature = (u, n, u_min, u_max, rows, sos=None, kind="negative", points=None, steps=None))]
#[allow(clippy::too_many_arguments)]
fn relay_basis_rows<'py>(
    py: Python<'py>,
    u: &Bound<'py, PyArray1<f64>>,
    n: usize,
    u_min: f64,
    u_max: f64,
    rows: &Bound<'py, PyArray1<i64>>,
    sos: Option<&Bound<'py, PyArray2<f64>>>,
    kind: &str,
    points: Option<&Bound<'py, PyArray1<f64>>>,
    steps: Option<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (u, rows) = (readonly(u, "u")?, readonly(rows, "rows")?);
    let sos = sos.map(|a| readonly(a, "sos")).transpose()?;
    let points = points.map(|a| readonly(a, "initial")).transpose()?;
    // From copies, as `relay_basis`: `u` costs 8 bytes a sample beside the pass's own memory.
    let x = contiguous(&u, "u")?.to_vec();
    drop(u);
    check_finite(&x, "u")?;
    let (cells, init) = basis_setup(n, u_min, u_max, kind, points, steps)?;
    check_aligned(&rows, "rows")?;
    let r = rows.as_slice().map_err(|_| PyTypeError::new_err("rows: expected a C-contiguous int64 array"))?;
    let mut idx = Vec::with_capacity(r.len());
    for (k, &v) in r.iter().enumerate() {
        if v < 0 {
            return Err(PyValueError::new_err(format!("rows[{k}]: must be >= 0, got {v}")));
        }
        idx.push(v as usize);
    }
    if idx.len().checked_mul(cells).is_none_or(|t| t > (1usize << 28)) {
        return Err(PyValueError::new_err(format!("rows: {} rows x {cells} cells exceed 2^28 values", idx.len())));
    }
    let sections = match &sos {
        Some(a) => {
            if a.shape()[1] != 6 {
                return Err(PyValueError::new_err(format!("sos: expected shape (k, 6), got {:?}", a.shape())));
            }
            check_aligned(a, "sos")?;
            let flat = a.as_slice().map_err(|_| PyTypeError::new_err("sos: expected a C-contiguous float64 array"))?;
            parse_sos(flat, "sos").map_err(to_py)?
        }
        None => Vec::new(),
    };
    drop((rows, sos));
    let mut buf = vec![0.0; idx.len() * cells];
    let res = without_gil(py, || core_relay_basis_rows(&x, n, u_min, u_max, &init, &sections, &idx, &mut buf));
    res.map_err(to_py)?;
    let arr = Array2::from_shape_vec((idx.len(), cells), buf).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(PyArray2::from_owned_array(py, arr))
}

/// min x'Hx - 2b'x subject to x >= 0 (active set on the Gram, Cholesky factor updated); None
/// when a passive set's sub-matrix is not positive definite (the caller falls back).
#[pyfunction]
#[pyo3(signature = (h, b, x0=None, maxiter=0))]
fn nnls_gram<'py>(
    py: Python<'py>,
    h: &Bound<'py, PyArray2<f64>>,
    b: &Bound<'py, PyArray1<f64>>,
    x0: Option<&Bound<'py, PyArray1<f64>>>,
    maxiter: usize,
) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
    let (h, b) = (readonly(h, "h")?, readonly(b, "b")?);
    let x0 = x0.map(|a| readonly(a, "x0")).transpose()?;
    // The solver reads `h` again at every step: it works on copies, checked by the core, with no
    // borrow left while the GIL is released (the copy of `h` costs a p x p matrix, against the
    // solver's O(p^3) work).
    let bv = contiguous(&b, "b")?.to_vec();
    let p = bv.len();
    if h.shape() != [p, p] {
        return Err(PyValueError::new_err(format!("h: expected shape ({p}, {p}) like b, got {:?}", h.shape())));
    }
    check_aligned(&h, "h")?;
    let hv = h.as_slice().map_err(|_| PyTypeError::new_err("h: expected a C-contiguous float64 array"))?.to_vec();
    let xv = match &x0 {
        Some(a) => Some(contiguous(a, "x0")?.to_vec()),
        None => None,
    };
    drop((h, b, x0));
    match without_gil(py, || core_nnls_gram(&hv, &bv, xv.as_deref(), maxiter)) {
        Ok(x) => Ok(Some(PyArray1::from_vec(py, x))),
        Err(NnlsError::NotPositiveDefinite) => Ok(None),
        Err(NnlsError::Invalid(e)) => Err(to_py(e)),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPreisach>()?;
    m.add_function(wrap_pyfunction!(relay_basis, m)?)?;
    m.add_function(wrap_pyfunction!(relay_basis_rows, m)?)?;
    m.add_function(wrap_pyfunction!(nnls_gram, m)?)?;
    Ok(())
}
