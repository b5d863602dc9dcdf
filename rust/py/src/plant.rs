//! Bindings of the plant y = L[u] + Gamma[u]. The Python class `phaserkit.Plant` owns one of
//! these and carries the docs, the zpk -> num/den conversion and pickling.

use crate::blocks::readonly;
use crate::convert::{check_input, sample_value, slice, to_py};
use crate::filters::process_any;
use crate::preisach::PyPreisach;
use numpy::{PyArray1, PyArray2};
use phaserkit_core::plant::{Method, Plant, PlantState, Stages};
use phaserkit_core::preisach::PreisachState;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

#[pyclass(module = "phaserkit._native", name = "Plant")]
#[derive(Clone)]
pub struct PyPlant {
    pub inner: Plant,
}

#[pymethods]
impl PyPlant {
    #[new]
    #[pyo3(signature = (fs, hysteresis=None, num=None, den=None, method="bilinear",
                        input_saturation=None, input_deadband=None,
                        output_deadband=None, output_saturation=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        fs: f64,
        hysteresis: Option<PyRef<'_, PyPreisach>>,
        num: Option<Vec<f64>>,
        den: Option<Vec<f64>>,
        method: &str,
        input_saturation: Option<(f64, f64)>,
        input_deadband: Option<(f64, f64)>,
        output_deadband: Option<(f64, f64)>,
        output_saturation: Option<(f64, f64)>,
    ) -> PyResult<Self> {
        let method = Method::parse(method).map_err(to_py)?;
        let linear = match (&num, &den) {
            (Some(n), Some(d)) => Some((n.as_slice(), d.as_slice())),
            (None, None) => None,
            _ => return Err(PyValueError::new_err("linear: give both num and den, or neither")),
        };
        let stages = Stages { input_saturation, input_deadband, output_deadband, output_saturation };
        // The plant takes its own copy of the operator, memory included.
        let h = hysteresis.map(|p| p.inner.clone());
        let inner = Plant::new(fs, h, linear, method, stages).map_err(to_py)?;
        Ok(PyPlant { inner })
    }

    /// A float or a 1-D C-contiguous float64 array (finite, within `input_limit`: inputs a
    /// linear part takes unbounded are refused above LINEAR_MAX); `out` may be `u` itself. Shares
    /// the filters' entry point: every sample checked on the copy that is processed, the GIL kept
    /// for short blocks (see `crate::filters::process_any`).
    #[pyo3(signature = (u, out=None))]
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        u: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let limit = self.inner.input_limit();
        process_any(py, u, out, "u", limit, &mut self.inner)
    }

    /// One sample (a float or a numpy floating scalar, finite, within `input_limit`) to one
    /// float: the cheapest call for sample-by-sample loops.
    fn process_sample(&mut self, u: &Bound<'_, PyAny>) -> PyResult<f64> {
        let v = sample_value(u, "u")?;
        check_input(&[v], "u", self.inner.input_limit())?;
        Ok(self.inner.process(v))
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    /// An independent copy, memory included (the operator's Everett tables are shared, not
    /// rebuilt: they never change).
    fn copy(&self) -> Self {
        self.clone()
    }

    /// A copy of the state: the linear state vector (length `order`) and the Preisach memory
    /// as its turning points (None without hysteresis).
    fn state<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Option<Bound<'py, PyArray1<f64>>>) {
        let s = self.inner.state();
        let h = s.hysteresis.map(|h| PyArray1::from_vec(py, h.points));
        (PyArray1::from_vec(py, s.linear), h)
    }

    /// Restore the linear state and the Preisach turning points (None without hysteresis).
    /// Checked in full before anything changes.
    #[pyo3(signature = (linear, hysteresis=None))]
    fn set_state(&mut self, linear: &Bound<'_, PyArray1<f64>>, hysteresis: Option<&Bound<'_, PyArray1<f64>>>) -> PyResult<()> {
        let linear = readonly(linear, "state linear")?;
        let hysteresis = hysteresis.map(|a| readonly(a, "state hysteresis")).transpose()?;
        let x = slice(&linear, "state linear")?.to_vec();
        let h = match &hysteresis {
            Some(a) => Some(PreisachState { points: slice(a, "state hysteresis")?.to_vec() }),
            None => None,
        };
        self.inner.set_state(&PlantState { linear: x, hysteresis: h }).map_err(to_py)
    }

    /// The discretised linear part as (A (n, n), B (n,), C (n,), D), or None.
    fn discrete_linear<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, f64)>> {
        let Some(l) = self.inner.linear() else { return Ok(None) };
        let (a, b, c, d) = l.matrices();
        let n = l.order();
        let rows: Vec<Vec<f64>> = (0..n).map(|i| a[i * n..(i + 1) * n].to_vec()).collect();
        let a2 = if n == 0 {
            PyArray2::zeros(py, [0, 0], false)
        } else {
            PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))?
        };
        Ok(Some((a2, PyArray1::from_slice(py, b), PyArray1::from_slice(py, c), d)))
    }

    #[getter]
    fn fs(&self) -> f64 {
        self.inner.fs()
    }

    #[getter]
    fn method(&self) -> &'static str {
        self.inner.method().name()
    }

    /// The largest |value| `set_state` accepts for each linear state variable.
    fn state_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.linear().map_or(&[][..], |l| l.state_limits()))
    }

    /// The largest input magnitude `process` takes (LINEAR_MAX with a linear part and no input
    /// saturation, else inf).
    #[getter]
    fn input_limit(&self) -> f64 {
        self.inner.input_limit()
    }

    #[getter]
    fn order(&self) -> usize {
        self.inner.linear().map_or(0, |l| l.order())
    }

    #[getter]
    fn has_hysteresis(&self) -> bool {
        self.inner.hysteresis().is_some()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPlant>()?;
    Ok(())
}
