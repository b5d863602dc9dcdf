//! The streaming phasers: a variable biquad-cascade phaser whose coefficients follow the input
//! amplitude sample by sample, the FIR-Hilbert phaser (paper Section VI-A) and the PD phaser
//! (paper eqs. 13-15).
//!
//! Every phaser applies a phase LEAD phi > 0 (the paper's sign in eq. (9) is a lag; see
//! [`HilbertPhaser`]). Amplitudes are half of peak-to-peak; the paper's tables are peak-to-peak.
//!
//! Coefficients live apart from state: [`VariableTable`] holds the designs and their
//! interpolation data and never changes while filtering; [`VariableState`] is the memory.
//!
//! # Layout
//! * `table.rs`: [`VariableTable`], the designs and their interpolation ([`Interp`]);
//! * `variable.rs`: [`VariablePhaser`], its per-sample path and the section structures;
//! * `wavefront.rs`: the portable block kernels of the direct-form-I cascade (sections side by
//!   side as SIMD lanes);
//! * `avx2.rs`: the same kernels with AVX2 and FMA intrinsics, chosen at run time on x86-64
//!   (left out of a build with the `portable` feature);
//! * `schedule.rs`: [`PhaseSchedule`], the phase of the Hilbert and PD phasers;
//! * `hilbert.rs`: [`HilbertPhaser`]; `pd.rs`: [`PdPhaser`].

// Lane and coefficient indices are the natural language of the SIMD kernels (wavefront.rs,
// avx2.rs) and of the coefficient tables.
#![allow(clippy::needless_range_loop)]

#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
mod avx2;
mod hilbert;
mod pd;
mod schedule;
mod segment;
mod table;
#[cfg(test)]
mod tests;
mod variable;
mod wavefront;

pub use hilbert::HilbertPhaser;
pub use pd::PdPhaser;
pub use schedule::PhaseSchedule;
pub use table::{Interp, VariableTable};
pub use variable::{Structure, VariablePhaser, VariableState};

use crate::error::Error;
use crate::estimator::EstimatorKind;

/// Validate an amplitude grid: finite, >= 0, strictly increasing, at least one point.
pub fn check_amplitudes(x: &[f64], arg: &'static str) -> Result<(), Error> {
    if x.is_empty() {
        return Err(Error::shape(arg, "(m,) with m >= 1", "(0,)"));
    }
    for (i, v) in x.iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::NonFinite { arg, index: i });
        }
        if *v < 0.0 {
            return Err(Error::invalid_at(arg, i, format!("amplitudes are >= 0 (half peak-to-peak), got {v}")));
        }
        if i > 0 && *v <= x[i - 1] {
            return Err(Error::invalid_at(
                arg,
                i,
                format!("must be strictly increasing, got {v} after {}", x[i - 1]),
            ));
        }
    }
    Ok(())
}

/// Index j of the segment [x_j, x_{j+1}] holding `a` (already clamped), by a linear search from
/// `hint`: the search the schedules used before [`segment::SegmentIndex`], kept as its reference.
#[cfg(test)]
fn segment(x: &[f64], a: f64, hint: usize) -> usize {
    let last = x.len().saturating_sub(2);
    let mut j = hint.min(last);
    while j > 0 && a < x[j] {
        j -= 1;
    }
    while j < last && a >= x[j + 1] {
        j += 1;
    }
    j
}

/// Estimator kind from its name and parameters (for the bindings).
pub fn estimator_kind(
    name: &str,
    fs: Option<f64>,
    attack_s: f64,
    release_s: f64,
    hysteresis: f64,
) -> Result<EstimatorKind, Error> {
    match name {
        "instantaneous" => Ok(EstimatorKind::Instantaneous),
        "peak" => {
            let fs = fs.ok_or_else(|| Error::invalid("fs", "the \"peak\" estimator needs fs (Hz) for its time constants"))?;
            if !(fs.is_finite() && fs > 0.0) {
                return Err(Error::invalid("fs", format!("must be > 0 and finite, got {fs}")));
            }
            Ok(EstimatorKind::Peak { attack_samples: attack_s * fs, release_samples: release_s * fs })
        }
        "reversal" => Ok(EstimatorKind::Reversal { hysteresis }),
        other => Err(Error::invalid(
            "estimator",
            format!("must be one of \"instantaneous\", \"peak\", \"reversal\", got {other:?}"),
        )),
    }
}
