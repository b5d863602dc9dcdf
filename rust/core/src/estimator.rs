//! Amplitude estimators: from the input samples of a phaser, a running estimate of the input's
//! amplitude (half of peak-to-peak), which selects the phase the variable phasers apply.
//!
//! * [`EstimatorKind::Instantaneous`]: |u[n]|, as the paper's eq. (25) reads (x = |u(t)|). Fast
//!   but it sweeps the whole range within every cycle.
//! * [`EstimatorKind::Peak`]: an upper and a lower envelope of u, each following u at once (or
//!   with the attack time constant) when u goes beyond it, and relaxing towards u with the release
//!   time constant otherwise; the estimate is half their distance, so an offset does not count.
//! * [`EstimatorKind::Reversal`]: half the distance between the last two reversals of u, the
//!   quantity that sets the size of a Preisach minor loop. A reversal is confirmed only once u has
//!   come back from its running extreme by more than `hysteresis`, so noise riding on a slow
//!   signal does not register as a train of tiny reversals. The first sample counts as a reversal.
//!
//! Until an estimator has seen enough input (before the first confirmed reversal, or on the very
//! first sample of the envelope) it reports `initial`.

use crate::error::Error;
use crate::headroom::{short, LINEAR_MAX, STATE_MARGIN};

/// Multiply-add, fused (one rounding, one instruction) where the CPU has FMA, plain otherwise.
/// The block kernels are compiled for both and chosen at run time (see `phaser::VariablePhaser`);
/// the fused one lives with the FMA kernels (phaser/avx2.rs).
pub(crate) trait Madd {
    fn madd(a: f64, b: f64, c: f64) -> f64;
}

pub(crate) struct Plain;
impl Madd for Plain {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// Which estimator, with its parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EstimatorKind {
    Instantaneous,
    /// Time constants in samples (0 means follow at once).
    Peak { attack_samples: f64, release_samples: f64 },
    /// Reversal detection threshold in input units (>= 0).
    Reversal { hysteresis: f64 },
}

/// The running memory of an estimator (a plain copyable value).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct EstimatorState {
    /// Current estimate.
    pub amplitude: f64,
    /// Peak: upper envelope. Reversal: running extreme since the last reversal.
    pub hi: f64,
    /// Peak: lower envelope. Reversal: value of the last confirmed reversal.
    pub lo: f64,
    /// Reversal: +1 rising, -1 falling, 0 not yet known.
    pub direction: f64,
    /// 0 before the first sample, 1 after.
    pub started: f64,
}

impl EstimatorState {
    pub const LEN: usize = 5;

    /// The largest |value| accepted for each value (see `from_slice`): the estimate and the two
    /// envelopes or extremes are input-scale values, the direction and the flag are -1, 0 or 1.
    pub const LIMITS: [f64; Self::LEN] =
        [STATE_MARGIN * LINEAR_MAX, STATE_MARGIN * LINEAR_MAX, STATE_MARGIN * LINEAR_MAX, 1.0, 1.0];

    pub fn to_array(&self) -> [f64; Self::LEN] {
        [self.amplitude, self.hi, self.lo, self.direction, self.started]
    }

    pub fn from_slice(v: &[f64], arg: &'static str, offset: usize) -> Result<Self, Error> {
        if v.len() < Self::LEN {
            return Err(Error::shape(arg, format!("{} estimator values", Self::LEN), format!("{}", v.len())));
        }
        if let Some(i) = v[..Self::LEN].iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { arg, index: offset + i });
        }
        let s = EstimatorState { amplitude: v[0], hi: v[1], lo: v[2], direction: v[3], started: v[4] };
        // The estimate, the envelopes and the extremes are input values or half the distance of
        // two: inputs up to LINEAR_MAX keep them there, and a box of STATE_MARGIN times that is
        // kept by every update (convex combinations, maxima, half differences), so half their
        // distance never overflows.
        let limit = Self::LIMITS[0];
        if let Some(i) = v[..3].iter().position(|x| x.abs() > limit) {
            return Err(Error::invalid_at(
                arg,
                offset + i,
                format!(
                    "|value| must be <= {} (the amplitude estimate and its envelopes or extremes are on the scale of \
                     the inputs, at most {}; {} times that is allowed), got {}",
                    short(limit),
                    short(LINEAR_MAX),
                    short(STATE_MARGIN),
                    short(v[i])
                ),
            ));
        }
        if s.amplitude < 0.0 {
            return Err(Error::invalid_at(arg, offset, "the amplitude estimate must be >= 0"));
        }
        if ![-1.0, 0.0, 1.0].contains(&s.direction) {
            return Err(Error::invalid_at(arg, offset + 3, "direction must be -1, 0 or 1"));
        }
        if ![0.0, 1.0].contains(&s.started) {
            return Err(Error::invalid_at(arg, offset + 4, "started flag must be 0 or 1"));
        }
        Ok(s)
    }
}

/// An amplitude estimator: parameters plus state.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimator {
    kind: EstimatorKind,
    initial: f64,
    // Peak: per-sample smoothing factors (1 - exp(-1/tau)); 1 means follow at once.
    k_attack: f64,
    k_release: f64,
    state: EstimatorState,
}

impl Estimator {
    /// `initial` is the estimate reported before the input has shown an amplitude (>= 0).
    pub fn new(kind: EstimatorKind, initial: f64) -> Result<Self, Error> {
        if !(initial.is_finite() && initial >= 0.0) {
            return Err(Error::invalid("initial_amplitude", format!("must be >= 0 and finite, got {initial}")));
        }
        if initial > LINEAR_MAX {
            // The peak envelopes start at u +- initial: an amplitude beyond the inputs' range
            // could overflow their distance.
            return Err(Error::invalid(
                "initial_amplitude",
                format!("must be <= {} (the largest input), got {}", short(LINEAR_MAX), short(initial)),
            ));
        }
        let smoothing = |tau: f64, arg: &'static str| -> Result<f64, Error> {
            if !(tau.is_finite() && tau >= 0.0) {
                return Err(Error::invalid(arg, format!("must be >= 0 and finite, got {tau} samples")));
            }
            Ok(if tau == 0.0 { 1.0 } else { 1.0 - (-1.0 / tau).exp() })
        };
        let (k_attack, k_release) = match kind {
            EstimatorKind::Peak { attack_samples, release_samples } => {
                let ka = smoothing(attack_samples, "attack_s")?;
                let kr = smoothing(release_samples, "release_s")?;
                (ka, kr)
            }
            EstimatorKind::Reversal { hysteresis } => {
                if !(hysteresis.is_finite() && hysteresis >= 0.0) {
                    return Err(Error::invalid("hysteresis", format!("must be >= 0 and finite, got {hysteresis}")));
                }
                (1.0, 1.0)
            }
            EstimatorKind::Instantaneous => (1.0, 1.0),
        };
        let mut e = Estimator { kind, initial, k_attack, k_release, state: EstimatorState::default() };
        e.reset();
        Ok(e)
    }

    pub fn kind(&self) -> EstimatorKind {
        self.kind
    }

    /// Feed one input sample, return the new estimate.
    #[inline(always)]
    pub fn update(&mut self, u: f64) -> f64 {
        match self.kind {
            EstimatorKind::Instantaneous => {
                self.state.amplitude = u.abs();
            }
            EstimatorKind::Peak { .. } => self.update_peak(u),
            EstimatorKind::Reversal { hysteresis } => self.update_reversal(u, hysteresis),
        }
        self.state.amplitude
    }

    /// Estimates for a block (the kind is matched once, not per sample). Inlined so that it is
    /// compiled with the caller's target features (the FMA build of the phaser kernels).
    #[inline(always)]
    pub fn update_block(&mut self, u: &[f64], a: &mut [f64]) {
        self.update_block_with::<Plain>(u, a)
    }

    #[inline(always)]
    pub(crate) fn update_block_with<M: Madd>(&mut self, u: &[f64], a: &mut [f64]) {
        match self.kind {
            EstimatorKind::Instantaneous => {
                for (ui, ai) in u.iter().zip(a.iter_mut()) {
                    *ai = ui.abs();
                }
                if let Some(last) = u.last() {
                    self.state.amplitude = last.abs();
                }
            }
            EstimatorKind::Peak { .. } => {
                let mut i = 0;
                while i < u.len() && self.state.started == 0.0 {
                    self.update_peak(u[i]);
                    a[i] = self.state.amplitude;
                    i += 1;
                }
                // Locals, so the envelopes stay in registers (same arithmetic as update_peak).
                let (ka, kr) = (self.k_attack, self.k_release);
                let (mut hi, mut lo) = (self.state.hi, self.state.lo);
                let (ra, rr) = (1.0 - ka, 1.0 - kr);
                for (ui, ai) in u[i..].iter().zip(a[i..].iter_mut()) {
                    let x = *ui;
                    // Both candidate updates are computed and one is selected: no branch on
                    // the recursion.
                    let (ha, hr) = (M::madd(ra, hi, ka * x), M::madd(rr, hi, kr * x));
                    let (la, lr) = (M::madd(ra, lo, ka * x), M::madd(rr, lo, kr * x));
                    hi = if x > hi { ha } else { hr };
                    lo = if x < lo { la } else { lr };
                    let half = 0.5 * (hi - lo);
                    *ai = if half > 0.0 { half } else { 0.0 };
                }
                self.state.hi = hi;
                self.state.lo = lo;
                if let Some(last) = a.last() {
                    self.state.amplitude = *last;
                }
            }
            EstimatorKind::Reversal { hysteresis } => {
                let mut i = 0;
                while i < u.len() && self.state.direction == 0.0 {
                    self.update_reversal(u[i], hysteresis);
                    a[i] = self.state.amplitude;
                    i += 1;
                }
                // With a known direction the running extreme is a max (rising) or a min
                // (falling). A reversal is rare, so each direction runs its own tight loop
                // (a max or min, a compare, a store) until the next reversal; one loop with the
                // direction tested per sample took about 6 cycles a sample.
                let s = &mut self.state;
                let (mut ext, mut last, mut d, mut amp) = (s.hi, s.lo, s.direction, s.amplitude);
                let (u, a) = (&u[i..], &mut a[i..]);
                let n = u.len().min(a.len());
                let mut k = 0;
                while k < n {
                    if d > 0.0 {
                        while k < n {
                            let x = u[k];
                            ext = if x > ext { x } else { ext };
                            if ext - x > hysteresis {
                                break;
                            }
                            a[k] = amp;
                            k += 1;
                        }
                    } else {
                        while k < n {
                            let x = u[k];
                            ext = if x < ext { x } else { ext };
                            if x - ext > hysteresis {
                                break;
                            }
                            a[k] = amp;
                            k += 1;
                        }
                    }
                    if k < n {
                        // The extreme at `ext` is confirmed by sample k.
                        amp = 0.5 * (ext - last).abs();
                        last = ext;
                        ext = u[k];
                        d = if d > 0.0 { -1.0 } else { 1.0 };
                        a[k] = amp;
                        k += 1;
                    }
                }
                s.hi = ext;
                s.lo = last;
                s.direction = d;
                s.amplitude = amp;
            }
        }
    }

    #[inline(always)]
    fn update_peak(&mut self, u: f64) {
        let s = &mut self.state;
        if s.started == 0.0 {
            s.hi = u + self.initial;
            s.lo = u - self.initial;
            s.started = 1.0;
        } else {
            // (1 - k) e + k u, the same arithmetic as the block loop of update_block.
            let kh = if u > s.hi { self.k_attack } else { self.k_release };
            let kl = if u < s.lo { self.k_attack } else { self.k_release };
            s.hi = (1.0 - kh) * s.hi + kh * u;
            s.lo = (1.0 - kl) * s.lo + kl * u;
        }
        s.amplitude = (0.5 * (s.hi - s.lo)).max(0.0);
    }

    #[inline(always)]
    fn update_reversal(&mut self, u: f64, h: f64) {
        let s = &mut self.state;
        if s.started == 0.0 {
            // The starting point acts as the first reversal.
            s.hi = u;
            s.lo = u;
            s.direction = 0.0;
            s.started = 1.0;
            return;
        }
        if s.direction > 0.0 {
            if u > s.hi {
                s.hi = u;
            } else if s.hi - u > h {
                // A maximum at s.hi is confirmed.
                s.amplitude = 0.5 * (s.hi - s.lo).abs();
                s.lo = s.hi;
                s.hi = u;
                s.direction = -1.0;
            }
        } else if s.direction < 0.0 {
            if u < s.hi {
                s.hi = u;
            } else if u - s.hi > h {
                s.amplitude = 0.5 * (s.hi - s.lo).abs();
                s.lo = s.hi;
                s.hi = u;
                s.direction = 1.0;
            }
        } else {
            // Direction still unknown: wait until u has left the start by more than h.
            if u - s.lo > h {
                s.direction = 1.0;
                s.hi = u;
            } else if s.lo - u > h {
                s.direction = -1.0;
                s.hi = u;
            }
        }
    }

    pub fn amplitude(&self) -> f64 {
        self.state.amplitude
    }

    pub fn reset(&mut self) {
        self.state = EstimatorState { amplitude: self.initial, ..EstimatorState::default() };
    }

    pub fn state(&self) -> EstimatorState {
        self.state
    }

    pub fn set_state(&mut self, s: EstimatorState) {
        self.state = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(n: usize, a: f64, off: f64, per: f64) -> Vec<f64> {
        (0..n).map(|i| off + a * (2.0 * std::f64::consts::PI * i as f64 / per).sin()).collect()
    }

    #[test]
    fn reversal_reads_half_peak_to_peak_with_offset() {
        let mut e = Estimator::new(EstimatorKind::Reversal { hysteresis: 0.01 }, 0.0).unwrap();
        let mut a = 0.0;
        for u in sine(1000, 0.7, 3.0, 100.0) {
            a = e.update(u);
        }
        assert!((a - 0.7).abs() < 1e-3, "{a}");
    }

    #[test]
    fn reversal_ignores_chatter_below_hysteresis() {
        let mut e = Estimator::new(EstimatorKind::Reversal { hysteresis: 0.05 }, 0.2).unwrap();
        for i in 0..1000 {
            e.update(if i % 2 == 0 { 0.0 } else { 0.04 });
        }
        assert_eq!(e.amplitude(), 0.2);
    }

    #[test]
    fn peak_follows_at_once_and_releases() {
        let mut e =
            Estimator::new(EstimatorKind::Peak { attack_samples: 0.0, release_samples: 1e6 }, 0.0).unwrap();
        let mut a = 0.0;
        for u in sine(400, 1.5, -2.0, 100.0) {
            a = e.update(u);
        }
        assert!((a - 1.5).abs() < 1e-2, "{a}");
        for _ in 0..100 {
            a = e.update(-2.0);
        }
        assert!(a > 1.4 && a < 1.5, "{a}");
    }

    /// The block estimate is the per-sample one, bit for bit, however the samples are cut into
    /// blocks (the reversal block loop runs a tight loop per direction).
    #[test]
    fn block_estimate_equals_per_sample_bitwise() {
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let u: Vec<f64> = (0..6000)
            .map(|i| {
                let env = 1.0 + 0.8 * (i as f64 * 0.003).sin();
                env * (i as f64 * 0.04).sin() + 0.02 * (next() - 0.5) + if i % 997 < 3 { 0.5 } else { 0.0 }
            })
            .collect();
        let kinds = [
            EstimatorKind::Instantaneous,
            EstimatorKind::Reversal { hysteresis: 0.01 },
            EstimatorKind::Reversal { hysteresis: 0.0 },
            EstimatorKind::Peak { attack_samples: 3.0, release_samples: 400.0 },
        ];
        for kind in kinds {
            let mut a = Estimator::new(kind, 0.3).unwrap();
            let want: Vec<f64> = u.iter().map(|v| a.update(*v)).collect();
            let mut b = Estimator::new(kind, 0.3).unwrap();
            let mut got = vec![0.0; u.len()];
            let mut i = 0;
            while i < u.len() {
                let e = (i + 1 + (next() * 700.0) as usize).min(u.len());
                b.update_block_with::<Plain>(&u[i..e], &mut got[i..e]);
                i = e;
            }
            for k in 0..u.len() {
                assert_eq!(want[k].to_bits(), got[k].to_bits(), "{kind:?} sample {k}");
            }
            assert_eq!(a.state(), b.state(), "{kind:?}");
        }
    }
}
