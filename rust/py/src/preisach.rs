//! Bindings of the Preisach operator. INTERFACE SKETCH, completed by the foundation issue.

use crate::convert::{check_finite, run_block, slice, to_py};
use numpy::{PyArray1, PyReadonlyArray1, PyReadwriteArray1};
use phaserkit_core::preisach::Preisach;
use pyo3::prelude::*;

#[pyclass(module = "phaserkit._native", name = "Preisach")]
#[derive(Clone)]
pub struct PyPreisach {
    pub inner: Preisach,
}

#[pymethods]
impl PyPreisach {
    #[staticmethod]
    fn from_relays(
        alpha: PyReadonlyArray1<'_, f64>,
        beta: PyReadonlyArray1<'_, f64>,
        weight: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Self> {
        let inner = Preisach::from_relays(slice(&alpha, "alpha")?, slice(&beta, "beta")?, slice(&weight, "weight")?)
            .map_err(to_py)?;
        Ok(PyPreisach { inner })
    }

    #[pyo3(signature = (u, out=None))]
    fn process<'py>(
        &mut self,
        py: Python<'py>,
        u: PyReadonlyArray1<'py, f64>,
        out: Option<PyReadwriteArray1<'py, f64>>,
    ) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
        let x = slice(&u, "u")?;
        check_finite(x, "u")?;
        let inner = &mut self.inner;
        run_block(py, x, out, |x, y| inner.process_block(x, y))
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    fn output(&self) -> f64 {
        self.inner.output()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPreisach>()?;
    Ok(())
}
