//! Bindings of the streaming filters (`phaserkit._native.SosFilter`, `VariablePhaser`,
//! `HilbertPhaser`, `PDPhaser`). Thin on purpose: the Python classes in `phaserkit.filters`
//! carry the documentation, the argument handling and pickling, and pass flat float64 arrays.
//! Each class's streaming verbs come from `streaming_pymethods!` (streaming.rs); only its
//! constructor and accessors are written here.

use crate::blocks::{into_new, readonly, run_block, short_block, Input};
use crate::convert::{check_aligned, slice, to_py};
use numpy::{BorrowError, PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use phaserkit_core::estimator::{Estimator, EstimatorState};
use phaserkit_core::phaser::{
    estimator_kind, HilbertPhaser, Interp, PdPhaser, PhaseSchedule, Structure, VariablePhaser, VariableTable,
};
use phaserkit_core::sos::SosCascade;
use phaserkit_core::Streaming;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::types::PyFloat;
use pyo3::prelude::*;
use crate::streaming::streaming_pymethods;

/// `out` as a contiguous float64 array of length n. Wrong type, layout or a read-only buffer
/// raise TypeError so that the Python wrapper coerces and checks it with its own messages.
fn out_array<'py>(out: &Bound<'py, PyAny>, n: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let oa = out
        .downcast::<PyArray1<f64>>()
        .map_err(|_| PyTypeError::new_err("out: expected a 1-D float64 numpy array"))?;
    if !oa.is_c_contiguous() {
        return Err(PyTypeError::new_err("out: expected a C-contiguous float64 array"));
    }
    if oa.len() != n {
        return Err(PyValueError::new_err(format!("out: expected shape ({n},) like the input, got ({},)", oa.len())));
    }
    Ok(oa.clone())
}

fn not_writeable(e: BorrowError) -> PyErr {
    match e {
        BorrowError::NotWriteable => PyTypeError::new_err("out: array is read-only"),
        other => PyValueError::new_err(format!(
            "out: cannot write into this array ({other}): it must not share memory with the input, nor with an array another call is using; pass a separate buffer"
        )),
    }
}

/// The one-call streaming entry point shared by the filter and plant bindings.
///
/// `x` is a Python float (one sample) or a 1-D C-contiguous float64 array; `out` is None or a
/// writeable C-contiguous float64 array of the same length not sharing memory with `x` (that
/// raises ValueError naming `out`). Anything else raises TypeError, the signal for the Python
/// wrapper to coerce and call again, so the common case costs one call. Every sample is checked
/// on the copy that `p` processes, and a refused one leaves the state as it was
/// (`crate::blocks::run_block`); arrays are borrowed through numpy's registry except on the
/// short-block path, which takes them only when no borrow of this crate is live
/// (`crate::blocks::short_block`). Returns `out` when given, else a new array.
pub(crate) fn process_any<'py, P>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    out: Option<&Bound<'py, PyAny>>,
    arg: &'static str,
    limit: f64,
    p: &mut P,
) -> PyResult<Bound<'py, PyArray1<f64>>>
where
    P: Streaming + Send,
{
    if let Ok(v) = x.downcast::<PyFloat>() {
        // One sample, copied out of the float: `xs` is this call's own.
        let xs = [v.value()];
        let Some(o) = out else {
            return into_new(py, 1, |ys| run_block(py, Input::of(&xs), ys, arg, limit, p));
        };
        let oa = out_array(o, 1)?;
        check_aligned(&oa, "out")?;
        let mut rw = oa.try_readwrite().map_err(not_writeable)?;
        let ys = rw.as_slice_mut().map_err(|_| PyTypeError::new_err("out: expected a C-contiguous float64 array"))?;
        run_block(py, Input::of(&xs), ys, arg, limit, p)?;
        drop(rw);
        return Ok(oa);
    }
    let xa = x
        .downcast::<PyArray1<f64>>()
        .map_err(|_| PyTypeError::new_err(format!("{arg}: expected a 1-D float64 numpy array")))?;
    if let Some(r) = short_block(py, xa, out, arg, limit, p) {
        return r;
    }
    check_aligned(xa, arg)?;
    let ro = readonly(xa, arg)?;
    let xs = ro
        .as_slice()
        .map_err(|_| PyTypeError::new_err(format!("{arg}: expected a C-contiguous float64 array")))?;
    let Some(o) = out else {
        return into_new(py, xs.len(), |ys| run_block(py, Input::of(xs), ys, arg, limit, p));
    };
    let oa = out_array(o, xs.len())?;
    check_aligned(&oa, "out")?;
    match oa.try_readwrite() {
        Ok(mut rw) => {
            let ys = rw.as_slice_mut().map_err(|_| PyTypeError::new_err("out: expected a C-contiguous float64 array"))?;
            run_block(py, Input::of(xs), ys, arg, limit, p)?;
        }
        // `out` overlaps `x` (out=x): a ValueError, not a panic. The Python wrapper then copies
        // `x` and calls again, so in-place use works there without a copy on every call.
        Err(e) => return Err(not_writeable(e)),
    }
    Ok(oa)
}

#[allow(clippy::too_many_arguments)]
fn make_estimator(
    name: Option<&str>,
    fs: Option<f64>,
    attack_s: f64,
    release_s: f64,
    hysteresis: f64,
    initial_amplitude: f64,
) -> PyResult<Option<Estimator>> {
    match name {
        None => Ok(None),
        Some(n) => {
            let kind = estimator_kind(n, fs, attack_s, release_s, hysteresis).map_err(to_py)?;
            Ok(Some(Estimator::new(kind, initial_amplitude).map_err(to_py)?))
        }
    }
}

#[pyclass(module = "phaserkit._native", name = "SosFilter")]
#[derive(Clone)]
pub struct PySosFilter {
    pub(crate) inner: SosCascade,
}

streaming_pymethods!(PySosFilter, state_doc = " Flat (n * 2) copy of scipy's zi.", {
    /// `sos` is the flat row-major (n, 6) array.
    #[new]
    fn new(sos: &Bound<'_, PyArray1<f64>>) -> PyResult<Self> {
        let sos = readonly(sos, "sos")?;
        Ok(PySosFilter { inner: SosCascade::new(slice(&sos, "sos")?).map_err(to_py)? })
    }

    /// Flat (n * 6) normalised coefficients.
    fn sos<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = self.inner.coefficients().iter().flat_map(|q| q.to_row()).collect();
        PyArray1::from_vec(py, v)
    }

    #[getter]
    fn n_sections(&self) -> usize {
        self.inner.n_sections()
    }

    /// The largest |value| `set_state` accepts, per value of the flat state.
    fn state_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.state_limits())
    }
});

/// The estimator's limits, then the memory's: per value of a phaser's flat state.
fn with_estimator<'py>(py: Python<'py>, memory: &[f64]) -> Bound<'py, PyArray1<f64>> {
    let mut v = EstimatorState::LIMITS.to_vec();
    v.extend_from_slice(memory);
    PyArray1::from_vec(py, v)
}

#[pyclass(module = "phaserkit._native", name = "VariablePhaser")]
#[derive(Clone)]
pub struct PyVariablePhaser {
    pub(crate) inner: VariablePhaser,
}

streaming_pymethods!(PyVariablePhaser, {
    /// `table` is the flat row-major (m, n_sections, 6) array.
    #[new]
    #[pyo3(signature = (amplitudes, table, n_sections, interp, poly_degree, estimator, fs, attack_s,
                        release_s, hysteresis, initial_amplitude, structure))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        amplitudes: &Bound<'_, PyArray1<f64>>,
        table: &Bound<'_, PyArray1<f64>>,
        n_sections: usize,
        interp: &str,
        poly_degree: usize,
        estimator: &str,
        fs: Option<f64>,
        attack_s: f64,
        release_s: f64,
        hysteresis: f64,
        initial_amplitude: f64,
        structure: &str,
    ) -> PyResult<Self> {
        let (amplitudes, table) = (readonly(amplitudes, "amplitudes")?, readonly(table, "sos_table")?);
        let interp = match interp {
            "linear" => Interp::Linear,
            "poly" => Interp::Poly { degree: poly_degree },
            "step" => Interp::Step,
            other => {
                return Err(PyValueError::new_err(format!(
                    "interp: must be one of \"linear\", \"poly\", \"step\", got {other:?}"
                )))
            }
        };
        let structure = match structure {
            "df1" => Structure::DirectForm1,
            "tdf2" => Structure::TransposedDirectForm2,
            "df2" => Structure::DirectForm2,
            other => {
                return Err(PyValueError::new_err(format!(
                    "structure: must be \"df1\", \"df2\" or \"tdf2\", got {other:?}"
                )))
            }
        };
        let tab = VariableTable::new(slice(&amplitudes, "amplitudes")?, slice(&table, "sos_table")?, n_sections, interp)
            .map_err(to_py)?;
        let est = make_estimator(Some(estimator), fs, attack_s, release_s, hysteresis, initial_amplitude)?
            .ok_or_else(|| PyValueError::new_err("estimator: required"))?;
        Ok(PyVariablePhaser { inner: VariablePhaser::new(tab, est, structure).map_err(to_py)? })
    }

    #[getter]
    fn amplitude(&self) -> f64 {
        self.inner.amplitude()
    }

    /// The largest |value| `set_state` accepts, per value of the flat state.
    fn state_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_estimator(py, self.inner.state_limits())
    }

    /// Flat (n * 6) normalised coefficients of design j.
    fn design<'py>(&self, py: Python<'py>, j: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let m = self.inner.table().amplitudes().len();
        if j >= m {
            return Err(PyValueError::new_err(format!("j: must be < {m}, got {j}")));
        }
        let v: Vec<f64> = self.inner.table().design(j).iter().flat_map(|q| q.to_row()).collect();
        Ok(PyArray1::from_vec(py, v))
    }
});

#[allow(clippy::too_many_arguments)]
fn schedule(amplitudes: &[f64], phi_deg: &[f64]) -> PyResult<PhaseSchedule> {
    PhaseSchedule::new(amplitudes, phi_deg).map_err(to_py)
}

#[pyclass(module = "phaserkit._native", name = "HilbertPhaser")]
#[derive(Clone)]
pub struct PyHilbertPhaser {
    pub(crate) inner: HilbertPhaser,
}

streaming_pymethods!(PyHilbertPhaser, {
    /// `amplitudes` empty means a fixed phase (one value in `phi_deg`); `estimator` None then.
    #[new]
    #[pyo3(signature = (window, amplitudes, phi_deg, estimator, fs, attack_s, release_s, hysteresis,
                        initial_amplitude))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        window: &Bound<'_, PyArray1<f64>>,
        amplitudes: &Bound<'_, PyArray1<f64>>,
        phi_deg: &Bound<'_, PyArray1<f64>>,
        estimator: Option<&str>,
        fs: Option<f64>,
        attack_s: f64,
        release_s: f64,
        hysteresis: f64,
        initial_amplitude: f64,
    ) -> PyResult<Self> {
        let (window, amplitudes, phi_deg) = (readonly(window, "window")?, readonly(amplitudes, "amplitudes")?, readonly(phi_deg, "phi_deg")?);
        let sched = schedule(slice(&amplitudes, "amplitudes")?, slice(&phi_deg, "phi_deg")?)?;
        let est = make_estimator(estimator, fs, attack_s, release_s, hysteresis, initial_amplitude)?;
        let inner = HilbertPhaser::new(slice(&window, "window")?, sched, est).map_err(to_py)?;
        Ok(PyHilbertPhaser { inner })
    }

    #[getter]
    fn amplitude(&self) -> f64 {
        self.inner.amplitude()
    }

    /// The largest |value| `set_state` accepts, per value of the flat state.
    fn state_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_estimator(py, self.inner.state_limits())
    }

    #[getter]
    fn delay(&self) -> usize {
        self.inner.delay()
    }

    fn quadrature_taps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.quadrature_taps())
    }
});

#[pyclass(module = "phaserkit._native", name = "PDPhaser")]
#[derive(Clone)]
pub struct PyPdPhaser {
    pub(crate) inner: PdPhaser,
}

streaming_pymethods!(PyPdPhaser, {
    #[new]
    #[pyo3(signature = (f0_hz, fs, rolloff_hz, exact, amplitudes, phi_deg, estimator, attack_s, release_s,
                        hysteresis, initial_amplitude))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        f0_hz: f64,
        fs: f64,
        rolloff_hz: f64,
        exact: bool,
        amplitudes: &Bound<'_, PyArray1<f64>>,
        phi_deg: &Bound<'_, PyArray1<f64>>,
        estimator: Option<&str>,
        attack_s: f64,
        release_s: f64,
        hysteresis: f64,
        initial_amplitude: f64,
    ) -> PyResult<Self> {
        let (amplitudes, phi_deg) = (readonly(amplitudes, "amplitudes")?, readonly(phi_deg, "phi_deg")?);
        let sched = schedule(slice(&amplitudes, "amplitudes")?, slice(&phi_deg, "phi_deg")?)?;
        let est = make_estimator(estimator, Some(fs), attack_s, release_s, hysteresis, initial_amplitude)?;
        let inner = PdPhaser::new(f0_hz, fs, rolloff_hz, exact, sched, est).map_err(to_py)?;
        Ok(PyPdPhaser { inner })
    }

    #[getter]
    fn amplitude(&self) -> f64 {
        self.inner.amplitude()
    }

    /// The largest |value| `set_state` accepts, per value of the flat state.
    fn state_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        with_estimator(py, self.inner.state_limits())
    }

    /// (alpha, beta) output weights for a phase in degrees.
    fn weights(&self, phi_deg: f64) -> (f64, f64) {
        self.inner.weights(phi_deg.to_radians())
    }
});

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySosFilter>()?;
    m.add_class::<PyVariablePhaser>()?;
    m.add_class::<PyHilbertPhaser>()?;
    m.add_class::<PyPdPhaser>()?;
    Ok(())
}
