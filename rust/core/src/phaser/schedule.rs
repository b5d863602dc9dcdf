//! The phase of the Hilbert and PD phasers: fixed, or piecewise-linear in the amplitude.

use super::check_amplitudes;
use super::segment::SegmentIndex;
use crate::error::Error;

/// A phase that is fixed, or piecewise-linear in the amplitude estimate (clamped at the ends).
#[derive(Clone, Debug, PartialEq)]
pub struct PhaseSchedule {
    amplitudes: Vec<f64>,
    phi_rad: Vec<f64>,
    index: SegmentIndex,
}

impl PhaseSchedule {
    /// `phi_deg` has one value (fixed phase; `amplitudes` empty) or one per amplitude; every
    /// value strictly inside (-90, 90) degrees.
    pub fn new(amplitudes: &[f64], phi_deg: &[f64]) -> Result<Self, Error> {
        if phi_deg.is_empty() {
            return Err(Error::shape("phi_deg", "a scalar or (m,)", "(0,)"));
        }
        for (i, p) in phi_deg.iter().enumerate() {
            if !p.is_finite() {
                return Err(Error::NonFinite { arg: "phi_deg", index: i });
            }
            if !(-90.0 < *p && *p < 90.0) {
                return Err(Error::invalid_at("phi_deg", i, format!("must lie in (-90, 90) degrees, got {p}")));
            }
        }
        if amplitudes.is_empty() {
            if phi_deg.len() != 1 {
                return Err(Error::shape(
                    "phi_deg",
                    "a scalar when amplitudes is None",
                    format!("({},)", phi_deg.len()),
                ));
            }
        } else {
            check_amplitudes(amplitudes, "amplitudes")?;
            if phi_deg.len() != amplitudes.len() {
                return Err(Error::shape(
                    "phi_deg",
                    format!("({},) like amplitudes", amplitudes.len()),
                    format!("({},)", phi_deg.len()),
                ));
            }
        }
        let index = SegmentIndex::new(if amplitudes.is_empty() { &[0.0] } else { amplitudes });
        Ok(PhaseSchedule { amplitudes: amplitudes.to_vec(), phi_rad: phi_deg.iter().map(|p| p.to_radians()).collect(), index })
    }

    pub fn is_fixed(&self) -> bool {
        self.phi_rad.len() == 1
    }

    pub fn amplitudes(&self) -> &[f64] {
        &self.amplitudes
    }

    /// Phase in radians at amplitude `a` (clamped to the grid); the segment in O(1).
    #[inline(always)]
    pub fn phi(&self, a: f64) -> f64 {
        let x = &self.amplitudes;
        if self.phi_rad.len() == 1 {
            return self.phi_rad[0];
        }
        let a = a.max(x[0]).min(x[x.len() - 1]);
        let j = self.index.find(a);
        let t = (a - x[j]) / (x[j + 1] - x[j]);
        self.phi_rad[j] + t * (self.phi_rad[j + 1] - self.phi_rad[j])
    }
}

/// Caches (cos phi, sin phi) for the last amplitude: the reversal and peak estimators hold their
/// value for many samples, so most samples skip the trigonometry.
#[derive(Clone, Debug)]
pub(super) struct PhaseCache {
    a: f64,
    cs: (f64, f64),
}

impl PhaseCache {
    pub(super) fn new() -> Self {
        PhaseCache { a: f64::NAN, cs: (1.0, 0.0) }
    }

    #[inline(always)]
    pub(super) fn get(&mut self, sched: &PhaseSchedule, a: f64) -> (f64, f64) {
        if a != self.a {
            let p = sched.phi(a);
            let (s, c) = p.sin_cos();
            self.cs = (c, s);
            self.a = a;
        }
        self.cs
    }
}
