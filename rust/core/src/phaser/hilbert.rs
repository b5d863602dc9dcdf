//! The FIR-Hilbert phaser (paper Section VI-A).

use super::schedule::{PhaseCache, PhaseSchedule};
use crate::denormal::DenormalGuard;
use crate::error::Error;
use crate::estimator::{Estimator, EstimatorState};
use crate::headroom::{short, within, StateLimits, HEADROOM, LINEAR_MAX};
use crate::streaming::forward_streaming;
use std::f64::consts::PI;

/// FIR-Hilbert phaser (paper Section VI-A), a LEAD of phi:
///
/// y[n] = cos(phi) u[n - D] + sin(phi) (g * u)[n],   g[k] = -w[k] 2 / (pi (k - D)) for k - D odd,
///
/// with D = (L - 1) / 2 and w a window of odd length L. The ideal taps 2/(pi k) (eq. 12) make
/// the Hilbert transformer H{cos} = sin, a quarter-period lag; its negative g is a quarter-period
/// lead, so the output leads u[n - D] (the input delayed by D samples) by phi. The paper's eq.
/// (9), y = cos(phi) u + sin(phi) H[u], is therefore a lag of phi.
#[derive(Clone, Debug)]
pub struct HilbertPhaser {
    numtaps: usize,
    // Nonzero taps only (every other one) and their lags.
    taps: Vec<f64>,
    lags: Vec<usize>,
    schedule: PhaseSchedule,
    estimator: Option<Estimator>,
    // Circular buffer of the last L inputs, stored twice so any window of L is contiguous.
    buf: Vec<f64>,
    pos: usize,
    cache: PhaseCache,
    /// What `set_state` accepts for the delay line (past inputs, as many as the output's
    /// headroom allows through the taps).
    limits: StateLimits,
}

impl HilbertPhaser {
    /// `window` has the odd length L (>= 3) of the filter. `estimator` is required when the
    /// schedule is not fixed.
    pub fn new(window: &[f64], schedule: PhaseSchedule, estimator: Option<Estimator>) -> Result<Self, Error> {
        let l = window.len();
        if l < 3 || l % 2 == 0 {
            return Err(Error::invalid("numtaps", format!("must be odd and >= 3, got {l}")));
        }
        if let Some(i) = window.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { arg: "window", index: i });
        }
        if !schedule.is_fixed() && estimator.is_none() {
            return Err(Error::invalid("estimator", "an amplitude-dependent phi needs an estimator"));
        }
        let d = (l - 1) / 2;
        let mut taps = Vec::new();
        let mut lags = Vec::new();
        for (k, w) in window.iter().enumerate() {
            let off = k as i64 - d as i64;
            if off % 2 != 0 {
                taps.push(-w * 2.0 / (PI * off as f64));
                lags.push(k);
            }
        }
        // The output is cos(phi) u[n - D] + sin(phi) sum g_k u[n - k]: at most (1 + sum |g|) times
        // the largest value in the delay line, partial sums included.
        let gain = 1.0 + taps.iter().map(|t| t.abs()).sum::<f64>();
        if !within(gain * LINEAR_MAX, HEADROOM) {
            return Err(Error::invalid(
                "window",
                format!(
                    "the taps add up to {} in magnitude: inputs up to {} could reach {} in the output, beyond {} \
                     where arithmetic overflows; scale the window down",
                    short(gain - 1.0),
                    short(LINEAR_MAX),
                    short(gain * LINEAR_MAX),
                    short(HEADROOM)
                ),
            ));
        }
        let limits = StateLimits::inputs(l, HEADROOM / gain);
        Ok(HilbertPhaser {
            numtaps: l,
            taps,
            lags,
            schedule,
            estimator,
            buf: vec![0.0; 2 * l],
            pos: 0,
            cache: PhaseCache::new(),
            limits,
        })
    }

    /// The largest |value| `set_state` accepts for each delay-line value (after the 5 estimator
    /// values of the flat state).
    pub fn state_limits(&self) -> &[f64] {
        self.limits.max()
    }

    pub fn numtaps(&self) -> usize {
        self.numtaps
    }

    /// D = (L - 1) / 2 samples: the output leads u[n - D].
    pub fn delay(&self) -> usize {
        (self.numtaps - 1) / 2
    }

    /// The full quadrature FIR g (length L, zeros included), lag k at index k.
    pub fn quadrature_taps(&self) -> Vec<f64> {
        let mut g = vec![0.0; self.numtaps];
        for (t, k) in self.taps.iter().zip(&self.lags) {
            g[*k] = *t;
        }
        g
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
        let l = self.numtaps;
        // Newest sample at buf[pos] (and its twin at pos + L); lag k lives at pos + k.
        self.pos = if self.pos == 0 { l - 1 } else { self.pos - 1 };
        self.buf[self.pos] = u;
        self.buf[self.pos + l] = u;
        let w = &self.buf[self.pos..self.pos + l];
        // The nonzero taps sit at every other lag from lags[0]. Four partial sums break the
        // chain of dependent additions (the cost of a long FIR is that chain, not the products).
        let xs = &w[self.lags[0]..];
        let taps = &self.taps[..];
        let n = taps.len();
        let mut acc = [0.0f64; 4];
        let mut i = 0;
        while i + 4 <= n {
            for j in 0..4 {
                acc[j] += taps[i + j] * xs[2 * (i + j)];
            }
            i += 4;
        }
        let mut q = (acc[0] + acc[1]) + (acc[2] + acc[3]);
        while i < n {
            q += taps[i] * xs[2 * i];
            i += 1;
        }
        let a = match self.estimator.as_mut() {
            Some(e) => e.update(u),
            None => 0.0,
        };
        let (c, s) = self.cache.get(&self.schedule, a);
        c * w[self.delay()] + s * q
    }

    pub fn process_block(&mut self, x: &[f64], y: &mut [f64]) {
        let _guard = DenormalGuard::new();
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            *yi = self.step(*xi);
        }
    }

    pub fn reset(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.pos = 0;
        if let Some(e) = self.estimator.as_mut() {
            e.reset();
        }
    }

    /// Flat state: 5 estimator values, then the last L inputs, newest first.
    pub fn state_vec(&self) -> Vec<f64> {
        let mut v = self.estimator.as_ref().map_or([0.0; 5], |e| e.state().to_array()).to_vec();
        v.extend_from_slice(&self.buf[self.pos..self.pos + self.numtaps]);
        v
    }

    pub fn set_state_vec(&mut self, v: &[f64]) -> Result<(), Error> {
        let want = EstimatorState::LEN + self.numtaps;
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
        let l = self.numtaps;
        self.pos = 0;
        self.buf[..l].copy_from_slice(&v[EstimatorState::LEN..]);
        self.buf[l..].copy_from_slice(&v[EstimatorState::LEN..]);
        Ok(())
    }
}

forward_streaming!(HilbertPhaser, Vec<f64>, state_vec, set_state_vec);
