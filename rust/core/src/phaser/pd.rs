//! The PD phaser (paper eqs. 13-15).

use super::schedule::PhaseSchedule;
use crate::denormal::{flush, DenormalGuard};
use crate::error::Error;
use crate::estimator::{Estimator, EstimatorState};
use crate::headroom::{linear_limits, short, Linearised, StateLimits, LINEAR_MAX};
use crate::streaming::forward_streaming;
use std::f64::consts::PI;

/// PD phaser (paper eqs. 13-15): y = alpha u + beta d, with d a band-limited derivative of u:
/// D(s) = s / (1 + s / w_r), discretised by the bilinear transform (no prewarping), so
/// d[n] = g (u[n] - u[n-1]) - p d[n-1] with g = 2 fs w_r / (2 fs + w_r), p = (w_r - 2 fs) / (2 fs + w_r).
///
/// The paper's weights are alpha = cos(phi), beta = sin(phi) / w0. The roll-off and the
/// discretisation turn the derivative's response at f0 into some d_r + j d_i instead of j w0;
/// with `exact` the weights are instead alpha = cos(phi) - sin(phi) d_r / d_i, beta = sin(phi) / d_i,
/// so that the response at f0 is exactly e^{j phi} (unit gain, lead phi).
#[derive(Clone, Debug)]
pub struct PdPhaser {
    f0_hz: f64,
    fs: f64,
    rolloff_hz: f64,
    exact: bool,
    g: f64,
    p: f64,
    d_re: f64,
    d_im: f64,
    w0: f64,
    schedule: PhaseSchedule,
    estimator: Option<Estimator>,
    // State: previous input and previous derivative output.
    u1: f64,
    d1: f64,
    // Cache of the weights for the last amplitude.
    last_a: f64,
    weights: (f64, f64),
    /// What `set_state` accepts for (u[n-1], d[n-1]) (see [`crate::headroom`]).
    limits: StateLimits,
}

impl PdPhaser {
    pub fn new(
        f0_hz: f64,
        fs: f64,
        rolloff_hz: f64,
        exact: bool,
        schedule: PhaseSchedule,
        estimator: Option<Estimator>,
    ) -> Result<Self, Error> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(Error::invalid("fs", format!("must be > 0 and finite, got {fs}")));
        }
        if !(f0_hz.is_finite() && f0_hz > 0.0 && f0_hz < fs / 2.0) {
            return Err(Error::invalid("f0_hz", format!("must lie in (0, fs/2) = (0, {}), got {f0_hz}", fs / 2.0)));
        }
        if !(rolloff_hz.is_finite() && rolloff_hz > 0.0) {
            return Err(Error::invalid("rolloff_hz", format!("must be > 0 and finite, got {rolloff_hz}")));
        }
        if !schedule.is_fixed() && estimator.is_none() {
            return Err(Error::invalid("estimator", "an amplitude-dependent phi needs an estimator"));
        }
        let wr = 2.0 * PI * rolloff_hz;
        let k = 2.0 * fs;
        let g = wr * k / (k + wr);
        let p = (wr - k) / (k + wr);
        // Response of the discrete derivative at f0: g (1 - z^-1) / (1 + p z^-1).
        let w = 2.0 * PI * f0_hz / fs;
        let (zr, zi) = (w.cos(), -w.sin());
        let (nr, ni) = (g * (1.0 - zr), -g * zi);
        let (dr, di) = (1.0 + p * zr, p * zi);
        let den = dr * dr + di * di;
        let (d_re, d_im) = ((nr * dr + ni * di) / den, (ni * dr - nr * di) / den);
        // Bounds on the weights over every phase in (-90, 90) degrees: |alpha| <= 1 + |d_r / d_i|
        // and |beta| <= 1 / |d_i| with `exact`, 1 and 1 / w0 without. Both forms need the
        // derivative's coefficients finite (without `exact` nothing else would notice).
        let w0 = 2.0 * PI * f0_hz;
        let (alpha_max, beta_max) = if exact { (1.0 + (d_re / d_im).abs(), 1.0 / d_im.abs()) } else { (1.0, 1.0 / w0) };
        let coefficients = [g, p, alpha_max, beta_max];
        if !coefficients.iter().all(|v| v.is_finite()) || (exact && !(d_re.is_finite() && d_im.is_finite())) {
            return Err(Error::invalid(
                "f0_hz, rolloff_hz, fs",
                format!(
                    "the weights (bounds {} and {} over the phases) or the derivative's coefficients (g = {}, p = {}) \
                     are not finite with f0_hz={}, rolloff_hz={}, fs={}; bring the three closer together",
                    short(alpha_max),
                    short(beta_max),
                    short(g),
                    short(p),
                    short(f0_hz),
                    short(rolloff_hz),
                    short(fs)
                ),
            ));
        }
        // The state (u[n-1], d[n-1]) of d[n] = g (u[n] - u[n-1]) - p d[n-1]; its chains are the
        // derivative and the output alpha u + beta d (at the weights' bounds).
        // Operands: u[n-1] 0, d[n-1] 1, d 2, u 3.
        let chains = vec![vec![(g, 3), (g, 0), (p, 1)], vec![(alpha_max, 3), (beta_max, 2)]];
        let sys = Linearised::from_step(2, 1, chains, |x, u, s| {
            let d = g * (u - x[0]) - p * x[1];
            x[0] = u;
            x[1] = d;
            s[0] = d;
        });
        let limits = linear_limits(&[sys], LINEAR_MAX, "f0_hz, rolloff_hz, fs")?;
        Ok(PdPhaser {
            f0_hz,
            fs,
            rolloff_hz,
            exact,
            g,
            p,
            d_re,
            d_im,
            w0,
            schedule,
            estimator,
            u1: 0.0,
            d1: 0.0,
            last_a: f64::NAN,
            weights: (1.0, 0.0),
            limits,
        })
    }

    /// The largest |value| `set_state` accepts for u[n-1] and d[n-1] (after the 5 estimator
    /// values of the flat state).
    pub fn state_limits(&self) -> &[f64] {
        self.limits.max()
    }

    pub fn f0_hz(&self) -> f64 {
        self.f0_hz
    }
    pub fn fs(&self) -> f64 {
        self.fs
    }
    pub fn rolloff_hz(&self) -> f64 {
        self.rolloff_hz
    }

    /// (alpha, beta) for phase `phi` (radians).
    pub fn weights(&self, phi: f64) -> (f64, f64) {
        let (s, c) = phi.sin_cos();
        if self.exact {
            (c - s * self.d_re / self.d_im, s / self.d_im)
        } else {
            (c, s / self.w0)
        }
    }

    pub fn amplitude(&self) -> f64 {
        self.estimator.as_ref().map_or(0.0, |e| e.amplitude())
    }

    /// One sample, under the same floating-point mode as a block (see [`DenormalGuard`]).
    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let _guard = DenormalGuard::new();
        self.step(u)
    }

    /// One sample inside a [`DenormalGuard`] the caller holds (a loop over several processors
    /// sets the mode once): the arithmetic of `process`, without setting the mode again.
    #[inline]
    pub fn process_within(&mut self, _held: &DenormalGuard, u: f64) -> f64 {
        self.step(u)
    }

    #[inline(always)]
    fn step(&mut self, u: f64) -> f64 {
        let d = flush(self.g * (u - self.u1) - self.p * self.d1);
        self.u1 = u;
        self.d1 = d;
        let a = match self.estimator.as_mut() {
            Some(e) => e.update(u),
            None => 0.0,
        };
        if a != self.last_a {
            let phi = self.schedule.phi(a);
            self.weights = self.weights(phi);
            self.last_a = a;
        }
        self.weights.0 * u + self.weights.1 * d
    }

    pub fn process_block(&mut self, x: &[f64], y: &mut [f64]) {
        let _guard = DenormalGuard::new();
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            *yi = self.step(*xi);
        }
    }

    pub fn reset(&mut self) {
        self.u1 = 0.0;
        self.d1 = 0.0;
        if let Some(e) = self.estimator.as_mut() {
            e.reset();
        }
    }

    /// Flat state: 5 estimator values, then u[n-1] and d[n-1].
    pub fn state_vec(&self) -> Vec<f64> {
        let mut v = self.estimator.as_ref().map_or([0.0; 5], |e| e.state().to_array()).to_vec();
        v.push(self.u1);
        v.push(self.d1);
        v
    }

    pub fn set_state_vec(&mut self, v: &[f64]) -> Result<(), Error> {
        let want = EstimatorState::LEN + 2;
        if v.len() != want {
            return Err(Error::shape("state", format!("({want},)"), format!("({},)", v.len())));
        }
        let est = EstimatorState::from_slice(v, "state", 0)?;
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { arg: "state", index: i });
        }
        self.limits.check("state", EstimatorState::LEN, &v[EstimatorState::LEN..])?;
        if let Some(e) = self.estimator.as_mut() {
            e.set_state(est);
        }
        self.u1 = v[5];
        self.d1 = v[6];
        Ok(())
    }
}

forward_streaming!(PdPhaser, Vec<f64>, state_vec, set_state_vec);
