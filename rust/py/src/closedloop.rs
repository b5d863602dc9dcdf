//! Binding of the core's feedback loop: `phaserkit._native.feedback_loop`. The Python module
//! `phaserkit.closedloop` owns the API (copies of the caller's objects, the target line, the
//! measures); this runs its per-sample loop on the native objects behind its processors.

use crate::blocks::{readonly, without_gil};
use crate::convert::{check_finite, slice, to_py, LINEAR_MAX};
use crate::filters::{PyHilbertPhaser, PyPdPhaser, PySosFilter, PyVariablePhaser};
use crate::inverse::PyInversePreisach;
use crate::plant::PyPlant;
use crate::preisach::PyPreisach;
use numpy::PyArray1;
use phaserkit_core::closedloop::{run, Affine, LoopConfig, LoopSignals, Sample};
use phaserkit_core::phaser::{HilbertPhaser, PdPhaser, VariablePhaser};
use phaserkit_core::plant::Plant;
use phaserkit_core::preisach::{InversePreisach, Preisach};
use phaserkit_core::sos::SosCascade;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// A native processor borrowed mutably for the whole run: the borrow flag stays set while the
/// GIL is released, so another thread using the same object meanwhile is refused ("Already
/// borrowed") instead of racing on its memory. One object passed twice is refused the same way.
enum Held<'py> {
    Sos(PyRefMut<'py, PySosFilter>),
    Variable(PyRefMut<'py, PyVariablePhaser>),
    Hilbert(PyRefMut<'py, PyHilbertPhaser>),
    Pd(PyRefMut<'py, PyPdPhaser>),
    Plant(PyRefMut<'py, PyPlant>),
    Preisach(PyRefMut<'py, PyPreisach>),
    Inverse(PyRefMut<'py, PyInversePreisach>),
}

impl Held<'_> {
    fn target(&mut self) -> Target<'_> {
        match self {
            Held::Sos(r) => Target::Sos(&mut r.inner),
            Held::Variable(r) => Target::Variable(&mut r.inner),
            Held::Hilbert(r) => Target::Hilbert(&mut r.inner),
            Held::Pd(r) => Target::Pd(&mut r.inner),
            Held::Plant(r) => Target::Plant(&mut r.inner),
            Held::Preisach(r) => Target::Preisach(&mut r.inner),
            Held::Inverse(r) => Target::Inverse(&mut r.inner),
        }
    }
}

/// The core object behind a held processor (plain `&mut`, so the loop can run without the GIL).
enum Target<'a> {
    Sos(&'a mut SosCascade),
    Variable(&'a mut VariablePhaser),
    Hilbert(&'a mut HilbertPhaser),
    Pd(&'a mut PdPhaser),
    Plant(&'a mut Plant),
    Preisach(&'a mut Preisach),
    Inverse(&'a mut InversePreisach),
}

impl<'a> Target<'a> {
    fn erased(self) -> &'a mut (dyn Sample + Send) {
        match self {
            Target::Sos(x) => x,
            Target::Variable(x) => x,
            Target::Hilbert(x) => x,
            Target::Pd(x) => x,
            Target::Plant(x) => x,
            Target::Preisach(x) => x,
            Target::Inverse(x) => x,
        }
    }
}

/// The affine maps around an inverse in the compensator's place: `(offset, scale, out_offset)`,
/// the compensator computing `inner(offset + scale * x) - out_offset` (see `Affine`).
type AffineMap = (f64, f64, f64);

/// The core loop for these processors: monomorphic (their one-sample code inlined into the loop,
/// a third of the time of calls through `dyn Sample`) for a `Plant` with any phaser, an inverse
/// between its affine maps, or none, and an `SosFilter` loop filter or none, what `closedloop`
/// builds; through `dyn Sample` otherwise.
fn run_on(
    cfg: &LoopConfig,
    p: Target<'_>,
    c: Option<Target<'_>>,
    affine: Option<AffineMap>,
    f: Option<Target<'_>>,
    s: LoopSignals<'_>,
) -> usize {
    if let Some((offset, scale, out_offset)) = affine {
        // an inverse feedforward: the compensator wrapped in its maps
        let Some(inner) = c else { return run(cfg, p.erased(), None::<&mut SosCascade>, f.map(Target::erased), s) };
        return match (p, inner, f) {
            (Target::Plant(p), Target::Inverse(x), None) => {
                run(cfg, p, Some(&mut Affine { inner: x, offset, scale, out_offset }), None::<&mut SosCascade>, s)
            }
            (Target::Plant(p), Target::Inverse(x), Some(Target::Sos(f))) => {
                run(cfg, p, Some(&mut Affine { inner: x, offset, scale, out_offset }), Some(f), s)
            }
            (p, inner, f) => {
                let mut a = Affine { inner: inner.erased(), offset, scale, out_offset };
                run(cfg, p.erased(), Some(&mut a), f.map(Target::erased), s)
            }
        };
    }
    macro_rules! with_compensator {
        ($p:expr, $f:expr) => {
            match c {
                None => run(cfg, $p, None::<&mut SosCascade>, $f, s),
                Some(Target::Sos(x)) => run(cfg, $p, Some(x), $f, s),
                Some(Target::Variable(x)) => run(cfg, $p, Some(x), $f, s),
                Some(Target::Hilbert(x)) => run(cfg, $p, Some(x), $f, s),
                Some(Target::Pd(x)) => run(cfg, $p, Some(x), $f, s),
                Some(other) => run(cfg, $p, Some(other.erased()), $f, s),
            }
        };
    }
    match (p, f) {
        (Target::Plant(p), None) => with_compensator!(p, None::<&mut SosCascade>),
        (Target::Plant(p), Some(Target::Sos(f))) => with_compensator!(p, Some(f)),
        (p, f) => run(cfg, p.erased(), c.map(Target::erased), f.map(Target::erased), s),
    }
}

fn hold<'py>(obj: &Bound<'py, PyAny>, arg: &str) -> PyResult<Held<'py>> {
    macro_rules! try_class {
        ($($variant:ident => $class:ty),*) => {
            $(if let Ok(c) = obj.downcast::<$class>() {
                return Ok(Held::$variant(c.try_borrow_mut()?));
            })*
        };
    }
    try_class!(Sos => PySosFilter, Variable => PyVariablePhaser, Hilbert => PyHilbertPhaser, Pd => PyPdPhaser,
               Plant => PyPlant, Preisach => PyPreisach, Inverse => PyInversePreisach);
    Err(PyTypeError::new_err(format!(
        "{arg}: expected a native processor (SosFilter, VariablePhaser, HilbertPhaser, PDPhaser, Plant, Preisach or \
         InversePreisach), got {}",
        obj.get_type().name()?
    )))
}

/// The feedback loop of `phaserkit.closedloop` over the whole reference, the GIL released.
///
/// Returns `(u, y, v, done)`: the plant input and output, the compensator's input, and the
/// samples run before the loop ran away (`len(reference)` when it did not; NaN from there on).
/// `affine = (offset, scale, out_offset)` puts the compensator between two affine maps,
/// `compensator(offset + scale * v) - out_offset` (`closedloop.InverseFeedforward`).
/// `reference` and `target` are copied before they are checked, so no other thread can change
/// them under the loop.
#[pyfunction]
#[pyo3(signature = (plant, compensator, loop_filter, reference, target, *, gain, bias, feedforward, inside, lo, hi, bound,
                    affine=None))]
#[allow(clippy::too_many_arguments)]
#[allow(clippy::type_complexity)]
pub fn feedback_loop<'py>(
    py: Python<'py>,
    plant: &Bound<'py, PyAny>,
    compensator: Option<&Bound<'py, PyAny>>,
    loop_filter: Option<&Bound<'py, PyAny>>,
    reference: &Bound<'py, PyArray1<f64>>,
    target: &Bound<'py, PyArray1<f64>>,
    gain: f64,
    bias: f64,
    feedforward: bool,
    inside: bool,
    lo: f64,
    hi: f64,
    bound: f64,
    affine: Option<AffineMap>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, usize)> {
    // The loop reads copies only: no numpy borrow is left while the GIL is released.
    let r = slice(&readonly(reference, "reference")?, "reference")?.to_vec();
    let t = slice(&readonly(target, "target")?, "target")?.to_vec();
    if r.len() != t.len() {
        return Err(PyValueError::new_err(format!(
            "target: expected shape ({},) like the reference, got ({},)",
            r.len(),
            t.len()
        )));
    }
    check_finite(&r, "reference")?;
    check_finite(&t, "target")?;
    let cfg = LoopConfig {
        gain,
        bias,
        feedforward: if feedforward { 1.0 } else { 0.0 },
        inside,
        lo,
        hi,
        bound,
        input_limit: LINEAR_MAX,
    };
    cfg.validate().map_err(to_py)?;
    if let Some((offset, scale, out_offset)) = affine {
        for (name, v) in [("offset", offset), ("scale", scale), ("out_offset", out_offset)] {
            if !v.is_finite() {
                return Err(PyValueError::new_err(format!("affine: {name} must be finite, got {v}")));
            }
        }
        if compensator.is_none() {
            return Err(PyValueError::new_err("affine: needs a compensator to wrap (compensator is None)"));
        }
    }
    let mut p = hold(plant, "plant")?;
    let mut c = compensator.map(|o| hold(o, "compensator")).transpose()?;
    let mut f = loop_filter.map(|o| hold(o, "loop_filter")).transpose()?;
    let n = r.len();
    let (mut u, mut y, mut v) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let (pt, ct, ft) = (p.target(), c.as_mut().map(Held::target), f.as_mut().map(Held::target));
    let done = without_gil(py, || {
        run_on(&cfg, pt, ct, affine, ft, LoopSignals { reference: &r, target: &t, u: &mut u, y: &mut y, v: &mut v })
    });
    Ok((PyArray1::from_vec(py, u), PyArray1::from_vec(py, y), PyArray1::from_vec(py, v), done))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(feedback_loop, m)?)?;
    Ok(())
}
