//! Bindings of the Preisach operator's inverse (`phaserkit._native.InversePreisach`).
//!
//! Thin like the others: the Python class `phaserkit.preisach.InversePreisach` carries the docs,
//! the coercion and pickling. The streaming verbs are those of `streaming_pymethods!` written
//! out, because the input here is a target named `y_target` (errors name it), not `x`: the same
//! entry points (`crate::filters::process_any`: every check before the state changes, the GIL
//! released for long blocks, `out` filled and returned; `crate::convert::sample_value`).

use crate::blocks::readonly;
use crate::convert::{check_input, sample_value, slice, to_py};
use crate::filters::process_any;
use crate::preisach::PyPreisach;
use numpy::PyArray1;
use phaserkit_core::preisach::{InversePreisach, PreisachState};
use phaserkit_core::Streaming;
use pyo3::prelude::*;

#[pyclass(module = "phaserkit._native", name = "InversePreisach")]
#[derive(Clone)]
pub struct PyInversePreisach {
    pub(crate) inner: InversePreisach,
}

#[pymethods]
impl PyInversePreisach {
    /// The inverse of `preisach` on its current memory (copied); `linear_gain` finite, >= 0.
    #[new]
    #[pyo3(signature = (preisach, linear_gain=0.0))]
    fn new(preisach: PyRef<'_, PyPreisach>, linear_gain: f64) -> PyResult<Self> {
        Ok(PyInversePreisach { inner: InversePreisach::new(&preisach.inner, linear_gain).map_err(to_py)? })
    }

    /// A float or a 1-D C-contiguous float64 array of finite targets (see `process_any`).
    #[pyo3(signature = (y_target, out=None))]
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        y_target: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        process_any(py, y_target, out, "y_target", f64::INFINITY, &mut self.inner)
    }

    fn process_sample(&mut self, y_target: &Bound<'_, PyAny>) -> PyResult<f64> {
        let y = sample_value(y_target, "y_target")?;
        check_input(&[y], "y_target", f64::INFINITY)?;
        Ok(self.inner.process(y))
    }

    fn reset(&mut self) {
        Streaming::reset(&mut self.inner);
    }

    /// An independent copy, memory and count included.
    fn copy(&self) -> Self {
        self.clone()
    }

    /// The operator copy's turning points, oldest first (as `Preisach.state`).
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.state().points)
    }

    fn set_state(&mut self, points: &Bound<'_, PyArray1<f64>>) -> PyResult<()> {
        let points = readonly(points, "state")?;
        let s = PreisachState { points: slice(&points, "state")?.to_vec() };
        self.inner.set_state(&s).map_err(to_py)
    }

    #[getter]
    fn clamped(&self) -> u64 {
        self.inner.clamped()
    }

    fn set_clamped(&mut self, n: u64) {
        self.inner.set_clamped(n);
    }

    #[getter]
    fn linear_gain(&self) -> f64 {
        self.inner.linear_gain()
    }

    /// The current input (the last one produced; the lower input limit in negative saturation).
    #[getter]
    fn input(&self) -> f64 {
        self.inner.input()
    }

    fn input_range(&self) -> (f64, f64) {
        self.inner.operator().input_range()
    }

    fn output_range(&self) -> (f64, f64) {
        self.inner.output_range()
    }

    /// A copy of the operator the inverse drives (its memory is the inverse's).
    fn operator(&self) -> PyPreisach {
        PyPreisach { inner: self.inner.operator().clone() }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyInversePreisach>()?;
    Ok(())
}
