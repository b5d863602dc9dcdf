//! Second-order sections: coefficients, the stability test, and a fixed streaming cascade.
//!
//! Rows come in scipy's layout `[b0, b1, b2, a0, a1, a2]` and are normalised by `a0` on
//! construction, so a section computes y = b0 x0 + b1 x1 + b2 x2 - a1 y1 - a2 y2.
//!
//! Coefficients ([`Biquad`]) are kept apart from state ([`SosState`]), as in idsp: the same
//! coefficients can drive several states, and a state can be saved and restored on its own.
//!
//! The fixed cascade runs in transposed direct form II, the structure of `scipy.signal.sosfilt`,
//! with the same order of operations, so that both agree to rounding. Its state is scipy's `zi`
//! (two values per section). The variable phaser (in [`crate::phaser`]) uses direct form I, which
//! tolerates coefficients that change every sample; see docs/filters.md for the measurement.

use crate::error::Error;
use crate::headroom::{linear_limits, Linearised, StateLimits, LINEAR_MAX};
use crate::streaming::forward_streaming;

/// Number of values in one scipy SOS row.
pub const ROW: usize = 6;

// The subnormal guard and the state flush lived here before they got a module of their own;
// these names stay importable from `sos`.
pub use crate::denormal::{flush, DenormalGuard, CHUNK, FLUSH};

/// One normalised second-order section (a0 = 1), scipy's sign convention.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Biquad {
    pub b0: f64,
    pub b1: f64,
    pub b2: f64,
    pub a1: f64,
    pub a2: f64,
}

impl Biquad {
    /// The section that passes its input unchanged.
    pub const IDENTITY: Biquad = Biquad { b0: 1.0, b1: 0.0, b2: 0.0, a1: 0.0, a2: 0.0 };

    /// From a scipy row `[b0, b1, b2, a0, a1, a2]`, normalised by `a0`. `arg` and `index` name the
    /// row in the error (a0 = 0, or a value that is not finite).
    pub fn from_row(row: &[f64], arg: &'static str, index: usize) -> Result<Self, Error> {
        if row.len() != ROW {
            return Err(Error::shape(arg, "(n, 6)", format!("a row of length {}", row.len())));
        }
        if let Some(k) = row.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid_at(arg, index, format!("column {k} is {}; only finite values are allowed", row[k])));
        }
        let a0 = row[3];
        if a0 == 0.0 {
            return Err(Error::invalid_at(arg, index, "a0 (column 3) is 0; a section needs a0 != 0"));
        }
        // Subnormal coefficients are taken as zero: the filters compute under denormals-are-zero
        // (`denormal::DenormalGuard`), so that is what they are to the arithmetic, and the state
        // bounds (`headroom`) are derived from the same values on every target.
        let f = crate::denormal::flush_subnormal;
        let q = Biquad { b0: f(row[0] / a0), b1: f(row[1] / a0), b2: f(row[2] / a0), a1: f(row[4] / a0), a2: f(row[5] / a0) };
        if [q.b0, q.b1, q.b2, q.a1, q.a2].iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid_at(arg, index, "normalising by a0 overflows; a0 is too small"));
        }
        Ok(q)
    }

    /// The row `[b0, b1, b2, 1, a1, a2]`.
    pub fn to_row(&self) -> [f64; ROW] {
        [self.b0, self.b1, self.b2, 1.0, self.a1, self.a2]
    }

    /// The five coefficients in a fixed order (b0, b1, b2, a1, a2), for interpolation tables.
    pub fn to_array(&self) -> [f64; 5] {
        [self.b0, self.b1, self.b2, self.a1, self.a2]
    }

    pub fn from_array(c: [f64; 5]) -> Self {
        Biquad { b0: c[0], b1: c[1], b2: c[2], a1: c[3], a2: c[4] }
    }

    /// Both poles strictly inside the unit circle: the stability triangle |a2| < 1, |a1| < 1 + a2.
    /// The triangle is convex, so any convex combination of stable denominators is stable: this
    /// is why piecewise-linear interpolation of coefficients between stable designs is safe.
    pub fn is_stable(&self) -> bool {
        self.a2.abs() < 1.0 && self.a1.abs() < 1.0 + self.a2
    }

    /// Largest pole radius (for messages and tests).
    pub fn pole_radius(&self) -> f64 {
        let disc = self.a1 * self.a1 - 4.0 * self.a2;
        if disc < 0.0 {
            self.a2.abs().sqrt()
        } else {
            let s = disc.sqrt();
            ((-self.a1 + s) / 2.0).abs().max(((-self.a1 - s) / 2.0).abs())
        }
    }

    /// Complex response at the normalised angular frequency `w` (rad/sample): (re, im).
    pub fn response(&self, w: f64) -> (f64, f64) {
        let (c1, s1) = (w.cos(), -w.sin());
        let (c2, s2) = ((2.0 * w).cos(), -(2.0 * w).sin());
        let nr = self.b0 + self.b1 * c1 + self.b2 * c2;
        let ni = self.b1 * s1 + self.b2 * s2;
        let dr = 1.0 + self.a1 * c1 + self.a2 * c2;
        let di = self.a1 * s1 + self.a2 * s2;
        let d = dr * dr + di * di;
        ((nr * dr + ni * di) / d, (ni * dr - nr * di) / d)
    }
}

/// Parse a flat row-major `(n, 6)` array of scipy rows. Errors name `arg` and the row.
pub fn parse_sos(sos: &[f64], arg: &'static str) -> Result<Vec<Biquad>, Error> {
    if sos.len() % ROW != 0 {
        return Err(Error::shape(arg, "(n, 6)", format!("{} values (not a multiple of 6)", sos.len())));
    }
    sos.chunks_exact(ROW).enumerate().map(|(i, r)| Biquad::from_row(r, arg, i)).collect()
}

/// State of a transposed-direct-form-II cascade: scipy's `zi`, two values per section.
#[derive(Clone, Debug, PartialEq)]
pub struct SosState {
    pub zi: Vec<[f64; 2]>,
}

/// A fixed cascade of second-order sections (transposed direct form II, like scipy).
#[derive(Clone, Debug)]
pub struct SosCascade {
    coeffs: Vec<Biquad>,
    state: SosState,
    /// What `set_state` accepts (from the coefficients, see [`crate::headroom`]), flat as `zi`.
    limits: StateLimits,
}

impl SosCascade {
    /// From a flat row-major `(n, 6)` array in scipy's layout; `n >= 1`.
    pub fn new(sos: &[f64]) -> Result<Self, Error> {
        let coeffs = parse_sos(sos, "sos")?;
        Self::from_biquads(coeffs)
    }

    pub fn from_biquads(coeffs: Vec<Biquad>) -> Result<Self, Error> {
        if coeffs.is_empty() {
            return Err(Error::shape("sos", "(n, 6) with n >= 1", "(0, 6)"));
        }
        let n = coeffs.len();
        let limits = tdf2_limits(&coeffs)?;
        Ok(SosCascade { coeffs, state: SosState { zi: vec![[0.0; 2]; n] }, limits })
    }

    /// The largest |value| `set_state` accepts for each value of the flat `zi` (section by
    /// section, z0 then z1).
    pub fn state_limits(&self) -> &[f64] {
        self.limits.max()
    }

    pub fn n_sections(&self) -> usize {
        self.coeffs.len()
    }

    pub fn coefficients(&self) -> &[Biquad] {
        &self.coeffs
    }

    /// One sample. Same operation order as scipy's `sosfilt` (so the two agree to rounding), and
    /// under the same floating-point mode as a block (see [`DenormalGuard`]).
    #[inline]
    pub fn process(&mut self, x: f64) -> f64 {
        let guard = DenormalGuard::new();
        self.process_within(&guard, x)
    }

    /// One sample inside a [`DenormalGuard`] the caller holds (a loop over several processors
    /// sets the mode once): the arithmetic of `process`, without setting the mode again.
    #[inline]
    pub fn process_within(&mut self, _held: &DenormalGuard, x: f64) -> f64 {
        let mut v = x;
        for (c, z) in self.coeffs.iter().zip(self.state.zi.iter_mut()) {
            let y = c.b0 * v + z[0];
            z[0] = flush(c.b1 * v - c.a1 * y + z[1]);
            z[1] = flush(c.b2 * v - c.a2 * y);
            v = y;
        }
        v
    }

    pub fn process_block(&mut self, x: &[f64], y: &mut [f64]) {
        let _guard = DenormalGuard::new();
        for (xc, yc) in x.chunks(CHUNK).zip(y.chunks_mut(CHUNK)) {
            // Specialise the common orders so the section loop is unrolled, states in registers.
            match self.coeffs.len() {
                1 => self.block_n::<1>(xc, yc),
                2 => self.block_n::<2>(xc, yc),
                3 => self.block_n::<3>(xc, yc),
                4 => self.block_n::<4>(xc, yc),
                5 => self.block_n::<5>(xc, yc),
                6 => self.block_n::<6>(xc, yc),
                _ => self.block_any(xc, yc),
            }
            self.state.zi.iter_mut().flatten().for_each(|v| *v = flush(*v));
        }
    }

    fn block_any(&mut self, x: &[f64], y: &mut [f64]) {
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            let mut v = *xi;
            for (c, z) in self.coeffs.iter().zip(self.state.zi.iter_mut()) {
                let out = c.b0 * v + z[0];
                z[0] = c.b1 * v - c.a1 * out + z[1];
                z[1] = c.b2 * v - c.a2 * out;
                v = out;
            }
            *yi = v;
        }
    }

    fn block_n<const N: usize>(&mut self, x: &[f64], y: &mut [f64]) {
        let mut c = [Biquad::IDENTITY; N];
        let mut z = [[0.0; 2]; N];
        c.copy_from_slice(&self.coeffs[..N]);
        z.copy_from_slice(&self.state.zi[..N]);
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            let mut v = *xi;
            for k in 0..N {
                let out = c[k].b0 * v + z[k][0];
                z[k][0] = c[k].b1 * v - c[k].a1 * out + z[k][1];
                z[k][1] = c[k].b2 * v - c[k].a2 * out;
                v = out;
            }
            *yi = v;
        }
        self.state.zi.copy_from_slice(&z);
    }

    pub fn reset(&mut self) {
        self.state.zi.iter_mut().for_each(|z| *z = [0.0; 2]);
    }

    pub fn state(&self) -> SosState {
        self.state.clone()
    }

    pub fn set_state(&mut self, s: &SosState) -> Result<(), Error> {
        if s.zi.len() != self.coeffs.len() {
            return Err(Error::shape("state", format!("({}, 2)", self.coeffs.len()), format!("({}, 2)", s.zi.len())));
        }
        if let Some(i) = s.zi.iter().flatten().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { arg: "state", index: i });
        }
        let flat: Vec<f64> = s.zi.iter().flatten().copied().collect();
        self.limits.check("state", 0, &flat)?;
        self.state = s.clone();
        Ok(())
    }

    /// Complex response of the cascade at `w` rad/sample.
    pub fn response(&self, w: f64) -> (f64, f64) {
        cascade_response(&self.coeffs, w)
    }
}

forward_streaming!(SosCascade, SosState);

/// The state limits of a transposed-direct-form-II cascade (states z0, z1 per section; the
/// section outputs are the other values its arithmetic forms; its chains are the three
/// multiply-adds per section), with inputs up to
/// [`LINEAR_MAX`]. Refuses (naming `sos`) a cascade whose gain overflows below that.
fn tdf2_limits(coeffs: &[Biquad]) -> Result<StateLimits, Error> {
    let n = coeffs.len();
    // Operands: z0, z1 of section k at 2k, 2k + 1; its output at 2n + k; the input at 3n.
    let mut chains = Vec::with_capacity(3 * n);
    for (k, c) in coeffs.iter().enumerate() {
        let v = if k == 0 { 3 * n } else { 2 * n + k - 1 };
        let y = 2 * n + k;
        chains.push(vec![(c.b0, v), (1.0, 2 * k)]);
        chains.push(vec![(c.b1, v), (c.a1, y), (1.0, 2 * k + 1)]);
        chains.push(vec![(c.b2, v), (c.a2, y)]);
    }
    let sys = Linearised::from_step(2 * n, n, chains, |z, u, out| {
        let mut v = u;
        for (k, c) in coeffs.iter().enumerate() {
            let y = c.b0 * v + z[2 * k];
            z[2 * k] = c.b1 * v - c.a1 * y + z[2 * k + 1];
            z[2 * k + 1] = c.b2 * v - c.a2 * y;
            out[k] = y;
            v = y;
        }
    });
    linear_limits(&[sys], LINEAR_MAX, "sos")
}

/// Product of the section responses at `w` rad/sample: (re, im).
pub fn cascade_response(c: &[Biquad], w: f64) -> (f64, f64) {
    c.iter().fold((1.0, 0.0), |(ar, ai), q| {
        let (br, bi) = q.response(w);
        (ar * br - ai * bi, ar * bi + ai * br)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lowpass() -> Vec<f64> {
        // Two resonant sections (poles at radius 0.9 and 0.7), unnormalised on purpose.
        vec![2.0, 4.0, 2.0, 2.0, -2.0 * 0.9 * 1.8 * 0.5, 2.0 * 0.81, 0.3, 0.1, 0.0, 1.0, -0.7, 0.0]
    }

    #[test]
    fn normalises_by_a0_and_rejects_a0_zero() {
        let c = SosCascade::new(&lowpass()).unwrap();
        assert_eq!(c.coefficients()[0].b0, 1.0);
        let mut bad = lowpass();
        bad[9] = 0.0;
        let e = SosCascade::new(&bad).unwrap_err();
        assert!(e.to_string().starts_with("sos[1]: a0"), "{e}");
    }

    #[test]
    fn impulse_response_matches_difference_equation() {
        let mut c = SosCascade::new(&lowpass()).unwrap();
        let q = c.coefficients().to_vec();
        let mut x = vec![0.0; 50];
        x[0] = 1.0;
        let mut y = vec![0.0; 50];
        c.process_block(&x, &mut y);
        // Oracle: direct difference equation per section, section after section.
        let mut v = x.clone();
        for s in &q {
            let mut w = vec![0.0; v.len()];
            for n in 0..v.len() {
                let g = |a: &Vec<f64>, k: usize| if n >= k { a[n - k] } else { 0.0 };
                w[n] = s.b0 * v[n] + s.b1 * g(&v, 1) + s.b2 * g(&v, 2) - s.a1 * g(&w, 1) - s.a2 * g(&w, 2);
            }
            v = w;
        }
        for n in 0..50 {
            assert!((y[n] - v[n]).abs() < 1e-12, "{n}: {} vs {}", y[n], v[n]);
        }
    }

    #[test]
    fn chunking_and_state_round_trip() {
        let x: Vec<f64> = (0..200).map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.3).collect();
        let mut a = SosCascade::new(&lowpass()).unwrap();
        let mut ya = vec![0.0; 200];
        a.process_block(&x, &mut ya);
        let mut b = SosCascade::new(&lowpass()).unwrap();
        let mut yb = vec![0.0; 200];
        b.process_block(&x[..77], &mut yb[..77]);
        let s = b.state();
        let mut c = SosCascade::new(&lowpass()).unwrap();
        c.set_state(&s).unwrap();
        for i in 77..200 {
            yb[i] = c.process(x[i]);
        }
        assert_eq!(ya, yb);
    }

    #[test]
    fn stability_triangle() {
        assert!(Biquad { a1: -1.8, a2: 0.81, ..Biquad::IDENTITY }.is_stable());
        assert!(!Biquad { a1: -2.0, a2: 1.0, ..Biquad::IDENTITY }.is_stable());
        assert!(!Biquad { a1: 0.0, a2: -1.0, ..Biquad::IDENTITY }.is_stable());
        assert!(!Biquad { a1: 1.6, a2: 0.5, ..Biquad::IDENTITY }.is_stable());
    }

    #[test]
    fn decays_to_exact_zero() {
        let mut c = SosCascade::new(&lowpass()).unwrap();
        c.process(1.0);
        for _ in 0..20000 {
            c.process(0.0);
        }
        assert!(c.state().zi.iter().flatten().all(|v| *v == 0.0));
    }
}

