//! The feedback connection of `phaserkit.closedloop` (the paper's Fig. 9), one sample at a time.
//!
//! With a target line `t[n]` (computed by the caller: `y_bias + model_gain * (r[n - D] - bias)`,
//! `D` the compensator's delay), per sample `n`:
//!
//! ```text
//! e    = t[n-1] - y[n-1]                       (the measurement one sample old)
//! c    = gain * F(e)                           (F the loop filter, or the identity)
//! x    = ff * (r[n] - bias)                    (ff = 1 with feedforward, else 0)
//! inside:  v = x + c,  u = bias + C(v)         (C the compensator, or the identity)
//! outside: v = x,      u = bias + C(v) + c
//! u    = clamp(u, lo, hi)
//! y[n] = P(u)                                   (P the plant)
//! ```
//!
//! with `t[-1] = y[-1] = t[0]` (the loop starts on target: no kick at the first sample). The
//! plant's output depends on its present input, so the loop cannot be cut into blocks; the
//! sample of measurement delay breaks the algebraic loop, as in a digital controller that reads
//! the sensor before it writes the actuator.
//!
//! The arithmetic is written in the order of the Python reference loop
//! (`phaserkit.closedloop._feedback_loop`), so both give the same numbers bitwise on the same
//! processors. A loop that runs away stops: when `|y|` reaches `bound`, or a processor's input
//! leaves its range (`input_limit`, for the plant as for the compensator and the filter),
//! the run ends there and every signal from that sample on is NaN.

use crate::denormal::DenormalGuard;
use crate::error::Error;
use crate::streaming::Streaming;

/// One sample in, one sample out: what the loop needs of each block. Every [`Streaming`]
/// processor is one; the trait is object safe (it has no associated state type), so one loop
/// runs any mix of plants, compensators and filters.
pub trait Sample {
    /// One sample inside the loop's [`DenormalGuard`].
    fn sample(&mut self, held: &DenormalGuard, x: f64) -> f64;
}

impl<T: Streaming> Sample for T {
    #[inline]
    fn sample(&mut self, held: &DenormalGuard, x: f64) -> f64 {
        Streaming::process_within(self, held, x)
    }
}

/// A compensator between two affine maps, `inner(offset + scale * x) - out_offset`: the inverse
/// of a plant model in the phaser's place, fed the target line (the arithmetic, in this order, of
/// `phaserkit.closedloop.InverseFeedforward`).
pub struct Affine<'a, S: ?Sized> {
    pub inner: &'a mut S,
    pub offset: f64,
    pub scale: f64,
    pub out_offset: f64,
}

impl<S: Sample + ?Sized> Sample for Affine<'_, S> {
    #[inline]
    fn sample(&mut self, held: &DenormalGuard, x: f64) -> f64 {
        self.inner.sample(held, self.offset + self.scale * x) - self.out_offset
    }
}

/// The constants of the loop (see the module docs for where each enters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopConfig {
    pub gain: f64,
    pub bias: f64,
    /// 1 to feed `r - bias` forward into the compensator, 0 for plain error feedback.
    pub feedforward: f64,
    /// The loop correction enters before the compensator (`true`) or after it.
    pub inside: bool,
    /// Control authority: `u` is clipped to `[lo, hi]` (infinite bounds: no clipping).
    pub lo: f64,
    pub hi: f64,
    /// The run stops when `|y|` is not below this (a diverging loop).
    pub bound: f64,
    /// The largest input magnitude the plant, the compensator and the loop filter take.
    pub input_limit: f64,
}

impl LoopConfig {
    /// Checks what the loop cannot run with; the error names the argument.
    pub fn validate(&self) -> Result<(), Error> {
        let finite = [("gain", self.gain), ("bias", self.bias), ("feedforward", self.feedforward)];
        for (name, v) in finite {
            if !v.is_finite() {
                return Err(Error::invalid(name, format!("must be finite, got {v}")));
            }
        }
        if self.lo.is_nan() || self.hi.is_nan() || self.lo >= self.hi {
            return Err(Error::invalid("u_limits", format!("needs lo < hi, got ({}, {})", self.lo, self.hi)));
        }
        if self.bound.is_nan() || self.bound <= 0.0 {
            return Err(Error::invalid("bound", format!("must be > 0, got {}", self.bound)));
        }
        if self.input_limit.is_nan() || self.input_limit <= 0.0 {
            return Err(Error::invalid("input_limit", format!("must be > 0, got {}", self.input_limit)));
        }
        Ok(())
    }
}

/// The signals of one run: `reference` and `target` in, `u`, `y` and `v` (the compensator's
/// input) out, all of one length.
pub struct LoopSignals<'a> {
    pub reference: &'a [f64],
    pub target: &'a [f64],
    pub u: &'a mut [f64],
    pub y: &'a mut [f64],
    pub v: &'a mut [f64],
}

/// Runs the loop over the whole reference; returns the number of samples done before it ran away
/// (the length when it did not). The lengths of the signals must agree (the shortest is run
/// otherwise). Never fails, never allocates.
///
/// Generic so that a caller knowing the processors' types gets one loop with their one-sample
/// code inlined (a third faster than calls through `dyn Sample`, which also works: the types may
/// be unsized).
pub fn run<P, C, F>(
    cfg: &LoopConfig,
    plant: &mut P,
    mut compensator: Option<&mut C>,
    mut filter: Option<&mut F>,
    s: LoopSignals<'_>,
) -> usize
where
    P: Sample + ?Sized,
    C: Sample + ?Sized,
    F: Sample + ?Sized,
{
    // One flush-to-zero scope for the whole run: the processors run inside it (`process_within`)
    // instead of switching the mode twice per call each.
    let guard = DenormalGuard::new();
    let m = s.reference.len().min(s.target.len()).min(s.u.len()).min(s.y.len()).min(s.v.len());
    if m == 0 {
        return 0;
    }
    let (k, b, ff) = (cfg.gain, cfg.bias, cfg.feedforward);
    let mut y_prev = s.target[0];
    let mut t_prev = y_prev;
    for i in 0..m {
        let e = t_prev - y_prev;
        t_prev = s.target[i];
        let corr = match filter.as_deref_mut() {
            Some(f) => {
                if out_of(e, cfg.input_limit) {
                    return ran_away(i, s.u, s.y, s.v);
                }
                k * f.sample(&guard, e)
            }
            None => k * e,
        };
        let x = ff * (s.reference[i] - b);
        let vi = if cfg.inside { x + corr } else { x };
        let shifted = match compensator.as_deref_mut() {
            Some(c) => {
                if out_of(vi, cfg.input_limit) {
                    return ran_away(i, s.u, s.y, s.v);
                }
                c.sample(&guard, vi)
            }
            None => vi,
        };
        let mut ui = if cfg.inside { b + shifted } else { b + shifted + corr };
        if ui < cfg.lo {
            ui = cfg.lo;
        } else if ui > cfg.hi {
            ui = cfg.hi;
        }
        s.v[i] = vi;
        s.u[i] = ui;
        if out_of(ui, cfg.input_limit) {
            return ran_away(i, s.u, s.y, s.v);
        }
        y_prev = plant.sample(&guard, ui);
        s.y[i] = y_prev;
        if y_prev.is_nan() || y_prev.abs() >= cfg.bound {
            return ran_away(i, s.u, s.y, s.v);
        }
    }
    m
}

/// Whether `x` is NaN or larger in magnitude than `limit`.
#[inline(always)]
fn out_of(x: f64, limit: f64) -> bool {
    x.is_nan() || x.abs() > limit
}

/// NaN from sample `i` on; returns `i`.
fn ran_away(i: usize, u: &mut [f64], y: &mut [f64], v: &mut [f64]) -> usize {
    for sig in [u, y, v] {
        sig[i..].iter_mut().for_each(|w| *w = f64::NAN);
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Method, Plant, Stages};
    use crate::preisach::Preisach;
    use crate::sos::SosCascade;

    fn plant() -> Plant {
        let h = Preisach::from_relays(&[0.5, 0.2, -0.1], &[-0.5, 0.0, -0.3], &[1.0, 0.5, 0.25]).unwrap();
        Plant::new(100.0, Some(h), Some((&[1.0], &[0.05, 1.0])), Method::Bilinear, Stages::default()).unwrap()
    }

    fn cfg(inside: bool) -> LoopConfig {
        LoopConfig {
            gain: 0.7,
            bias: 0.1,
            feedforward: 1.0,
            inside,
            lo: -1.5,
            hi: 1.5,
            bound: 1e6,
            input_limit: 1e150,
        }
    }

    /// The loop written out by hand with the processors' own one-sample verbs.
    fn by_hand(c: &LoopConfig, r: &[f64], t: &[f64]) -> Vec<f64> {
        let (mut p, mut ph, mut f) = (plant(), phaser(), filter());
        let (mut yp, mut tp) = (t[0], t[0]);
        let mut out = Vec::new();
        for i in 0..r.len() {
            let e = tp - yp;
            tp = t[i];
            let corr = c.gain * f.process(e);
            let x = c.feedforward * (r[i] - c.bias);
            let u = if c.inside { c.bias + ph.process(x + corr) } else { c.bias + ph.process(x) + corr };
            yp = p.process(u.clamp(c.lo, c.hi));
            out.push(yp);
        }
        out
    }

    fn phaser() -> SosCascade {
        SosCascade::new(&[0.9, -0.7, 0.0, 1.0, -0.75, 0.0]).unwrap()
    }

    fn filter() -> SosCascade {
        SosCascade::new(&[0.2, 0.2, 0.0, 1.0, -0.6, 0.0]).unwrap()
    }

    fn run_once(c: &LoopConfig, r: &[f64], t: &[f64]) -> (Vec<f64>, usize) {
        let (mut p, mut ph, mut f) = (plant(), phaser(), filter());
        let n = r.len();
        let (mut u, mut y, mut v) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let done = run(c, &mut p, Some(&mut ph), Some(&mut f), LoopSignals { reference: r, target: t, u: &mut u, y: &mut y, v: &mut v });
        (y, done)
    }

    #[test]
    fn matches_the_loop_written_by_hand() {
        let r: Vec<f64> = (0..500).map(|i| 0.1 + 0.9 * (i as f64 * 0.03).sin()).collect();
        let t: Vec<f64> = r.iter().map(|x| 0.2 + 1.3 * (x - 0.1)).collect();
        for inside in [true, false] {
            let c = cfg(inside);
            let (y, done) = run_once(&c, &r, &t);
            assert_eq!(done, r.len());
            assert_eq!(y, by_hand(&c, &r, &t), "inside={inside}");
        }
    }

    #[test]
    fn a_runaway_loop_stops_with_nan() {
        let r: Vec<f64> = (0..300).map(|i| (i as f64 * 0.05).sin()).collect();
        let t = r.clone();
        let c = LoopConfig { gain: 1e3, lo: f64::NEG_INFINITY, hi: f64::INFINITY, bound: 1e3, ..cfg(true) };
        let (y, done) = run_once(&c, &r, &t);
        assert!(done < r.len());
        assert!(y[done..].iter().all(|v| v.is_nan()));
        assert!(y[..done].iter().all(|v| v.is_finite()));
    }

    #[test]
    fn validate_names_the_argument() {
        let bad = LoopConfig { lo: 1.0, hi: 1.0, ..cfg(true) };
        assert!(bad.validate().unwrap_err().to_string().starts_with("u_limits"));
        let bad = LoopConfig { gain: f64::NAN, ..cfg(true) };
        assert!(bad.validate().unwrap_err().to_string().starts_with("gain"));
        assert!(cfg(false).validate().is_ok());
    }
}
