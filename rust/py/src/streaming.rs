//! The Python verbs of a streaming filter, written once: [`streaming_pymethods!`] generates
//! `process`, `process_sample`, `reset`, `state` and `set_state` for every filter class, on the
//! core's [`Streaming`] trait and the flat float64 state layout of [`FlatState`].
//!
//! Used by the four filter classes (filters.rs). Not by the other two streaming classes, whose
//! Python verbs differ: `Plant.process` and `Plant.process_sample` take `u` (any finite value
//! up to the plant's `input_limit`: LINEAR_MAX when a linear part takes it unbounded), and its state is a pair (the linear state, the
//! Preisach turning points or None) set by a two-argument `set_state`; `Preisach.process` takes
//! arrays only, works from a copy when `out` is the input, its one-sample verbs are `step` and
//! `process_sample`, and its state is the turning points (`set_state(points)`). Both share the
//! checks and the GIL handling through `crate::filters::process_any` (Plant) and
//! `crate::convert` (both).

use crate::convert::to_py;
use phaserkit_core::phaser::{HilbertPhaser, PdPhaser, VariablePhaser};
use phaserkit_core::sos::{SosCascade, SosState};
use phaserkit_core::Streaming;
use pyo3::exceptions::PyValueError;
use pyo3::PyResult;

/// The state of a filter as Python sees it: one flat float64 array (its layout is each core
/// type's, documented there).
pub(crate) trait FlatState {
    fn flat_state(&self) -> Vec<f64>;
    /// Refused states raise ValueError naming `state`; the filter is then unchanged.
    fn set_flat_state(&mut self, v: &[f64]) -> PyResult<()>;
}

/// scipy's `zi`, (n, 2) flattened.
impl FlatState for SosCascade {
    fn flat_state(&self) -> Vec<f64> {
        Streaming::state(self).zi.iter().flatten().copied().collect()
    }

    fn set_flat_state(&mut self, v: &[f64]) -> PyResult<()> {
        let n = self.n_sections();
        if v.len() != 2 * n {
            return Err(PyValueError::new_err(format!("state: expected shape ({n}, 2), got {} values", v.len())));
        }
        let zi = v.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
        Streaming::set_state(self, &SosState { zi }).map_err(to_py)
    }
}

/// [`phaserkit_core::phaser::VariableState::to_vec`]'s layout.
impl FlatState for VariablePhaser {
    fn flat_state(&self) -> Vec<f64> {
        Streaming::state(self).to_vec()
    }

    fn set_flat_state(&mut self, v: &[f64]) -> PyResult<()> {
        self.set_state_vec(v).map_err(to_py)
    }
}

/// The core's flat state already (its `Streaming::State` is `Vec<f64>`).
impl FlatState for HilbertPhaser {
    fn flat_state(&self) -> Vec<f64> {
        Streaming::state(self)
    }

    fn set_flat_state(&mut self, v: &[f64]) -> PyResult<()> {
        // The slice form of `Streaming::set_state` (no copy into a Vec).
        self.set_state_vec(v).map_err(to_py)
    }
}

/// The core's flat state already (its `Streaming::State` is `Vec<f64>`).
impl FlatState for PdPhaser {
    fn flat_state(&self) -> Vec<f64> {
        Streaming::state(self)
    }

    fn set_flat_state(&mut self, v: &[f64]) -> PyResult<()> {
        self.set_state_vec(v).map_err(to_py)
    }
}

/// The `#[pymethods]` block of a filter class whose `inner` field is a core [`Streaming`]
/// processor with a [`FlatState`]: the shared verbs, then the class's own methods (its
/// constructor and accessors), given in braces.
///
/// * `process(x, out=None)`: a float or a 1-D float64 array through
///   `crate::filters::process_any` (inputs up to `LINEAR_MAX`, checked on the copy that is
///   processed, a refused one leaving the state as it was; the GIL released for long blocks;
///   `out` filled and returned);
/// * `process_sample(x)`: one finite float or numpy floating scalar (at most `LINEAR_MAX`) to
///   one float (`crate::convert::sample_value`);
/// * `reset()`, `copy()`, `state()` (a new flat float64 array) and `set_state(s)`.
///
/// `state_doc = "..."` gives `state` a docstring (pyo3 strips the leading space, as it does for
/// `///` comments).
macro_rules! streaming_pymethods {
    ($class:ident, state_doc = $doc:literal, { $($own:tt)* }) => {
        $crate::streaming::streaming_pymethods!(@impl $class [#[doc = $doc]] { $($own)* });
    };
    ($class:ident, { $($own:tt)* }) => {
        $crate::streaming::streaming_pymethods!(@impl $class [] { $($own)* });
    };
    (@impl $class:ident [$(#[$state_attr:meta])*] { $($own:tt)* }) => {
        #[::pyo3::pymethods]
        impl $class {
            /// A float or a 1-D C-contiguous float64 array; `out` may be the input (see `process_any`).
            #[pyo3(signature = (x, out=None))]
            fn process<'py>(
                &mut self,
                py: ::pyo3::Python<'py>,
                x: &::pyo3::Bound<'py, ::pyo3::PyAny>,
                out: ::std::option::Option<&::pyo3::Bound<'py, ::pyo3::PyAny>>,
            ) -> ::pyo3::PyResult<::pyo3::Bound<'py, ::numpy::PyArray1<f64>>> {
                $crate::filters::process_any(py, x, out, "x", $crate::convert::LINEAR_MAX, &mut self.inner)
            }

            fn process_sample(&mut self, x: &::pyo3::Bound<'_, ::pyo3::PyAny>) -> ::pyo3::PyResult<f64> {
                let x = $crate::convert::sample_value(x, "x")?;
                $crate::convert::check_input(&[x], "x", $crate::convert::LINEAR_MAX)?;
                Ok(::phaserkit_core::Streaming::process(&mut self.inner, x))
            }

            fn reset(&mut self) {
                ::phaserkit_core::Streaming::reset(&mut self.inner);
            }

            /// An independent copy, memory included.
            fn copy(&self) -> Self {
                self.clone()
            }

            $(#[$state_attr])*
            fn state<'py>(&self, py: ::pyo3::Python<'py>) -> ::pyo3::Bound<'py, ::numpy::PyArray1<f64>> {
                ::numpy::PyArray1::from_vec(py, $crate::streaming::FlatState::flat_state(&self.inner))
            }

            fn set_state(&mut self, s: &::pyo3::Bound<'_, ::numpy::PyArray1<f64>>) -> ::pyo3::PyResult<()> {
                let s = $crate::blocks::readonly(s, "state")?;
                $crate::streaming::FlatState::set_flat_state(&mut self.inner, $crate::convert::slice(&s, "state")?)
            }

            $($own)*
        }
    };
}
pub(crate) use streaming_pymethods;
