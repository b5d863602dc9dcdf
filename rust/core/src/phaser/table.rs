//! The designs of a variable phaser and their interpolation between the designed amplitudes.

use super::check_amplitudes;
use super::segment::SegmentIndex;
use crate::denormal::flush_subnormal;
use crate::error::Error;
use crate::sos::{Biquad, ROW};

/// How section coefficients are obtained between the designed amplitudes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interp {
    /// Piecewise-linear in each normalised section coefficient. Stable by construction: each
    /// denominator is a convex combination of two stable ones, and the stability triangle is convex.
    Linear,
    /// The paper's eq. (25) form: a least-squares polynomial in x of each section coefficient over
    /// the designs (degree min(degree, m - 1)), x clamped to [x_1, x_m]. Checked for stability
    /// over the clamped range at construction.
    Poly { degree: usize },
    /// The nearest lower design (x_j <= x). With two designs and the instantaneous estimator this
    /// is the two-level nonlinear phaser of eq. (6), switching at |r| = x_2.
    Step,
}

/// The designs of a variable phaser and everything precomputed to interpolate them.
#[derive(Clone, Debug)]
pub struct VariableTable {
    pub(super) amplitudes: Vec<f64>,
    /// The segment of an amplitude in O(1) (linear and step).
    pub(super) index: SegmentIndex,
    pub(super) n_sections: usize,
    pub(super) interp: Interp,
    /// designs[j * n + k]: section k of the design at amplitudes[j], as (b0, b1, b2, a1, a2).
    pub(super) designs: Vec<[f64; 5]>,
    /// slopes[j * n + k] = (designs[j + 1] - designs[j]) / (x_{j+1} - x_j), for Linear.
    pub(super) slopes: Vec<[f64; 5]>,
    /// Poly: coefficients in t = (x - center) / scale, highest power first, [k][c][p] flattened.
    pub(super) poly: Vec<f64>,
    pub(super) poly_len: usize,
    pub(super) center: f64,
    pub(super) scale: f64,
}

impl VariableTable {
    /// `table` is row-major (m, n, 6) in scipy's layout, one design per amplitude.
    pub fn new(amplitudes: &[f64], table: &[f64], n_sections: usize, interp: Interp) -> Result<Self, Error> {
        check_amplitudes(amplitudes, "amplitudes")?;
        let m = amplitudes.len();
        if n_sections == 0 {
            return Err(Error::shape("sos_table", "(m, n, 6) with n >= 1", "n = 0"));
        }
        if table.len() != m * n_sections * ROW {
            return Err(Error::shape(
                "sos_table",
                format!("({m}, {n_sections}, 6): one design per amplitude"),
                format!("{} values", table.len()),
            ));
        }
        let mut designs = Vec::with_capacity(m * n_sections);
        for j in 0..m {
            for k in 0..n_sections {
                let row = &table[(j * n_sections + k) * ROW..(j * n_sections + k + 1) * ROW];
                let q = Biquad::from_row(row, "sos_table", j).map_err(|e| match e {
                    Error::Invalid { arg, index, reason } => {
                        Error::Invalid { arg, index, reason: format!("section {k}: {reason}") }
                    }
                    other => other,
                })?;
                if !q.is_stable() {
                    return Err(Error::invalid_at(
                        "sos_table",
                        j,
                        format!(
                            "section {k}: unstable denominator (a1 = {}, a2 = {}, pole radius {:.6}); \
                             every design must have its poles inside the unit circle",
                            q.a1,
                            q.a2,
                            q.pole_radius()
                        ),
                    ));
                }
                designs.push(q.to_array());
            }
        }
        let mut slopes = Vec::new();
        for j in 0..m.saturating_sub(1) {
            let dx = amplitudes[j + 1] - amplitudes[j];
            for k in 0..n_sections {
                let (a, b) = (designs[j * n_sections + k], designs[(j + 1) * n_sections + k]);
                let mut s = [0.0; 5];
                for c in 0..5 {
                    // (a subnormal slope is zero to the guarded arithmetic: taken so everywhere)
                    s[c] = flush_subnormal((b[c] - a[c]) / dx);
                }
                slopes.push(s);
            }
        }
        let mut t = VariableTable {
            amplitudes: amplitudes.to_vec(),
            index: SegmentIndex::new(amplitudes),
            n_sections,
            interp,
            designs,
            slopes,
            poly: Vec::new(),
            poly_len: 0,
            center: 0.0,
            scale: 1.0,
        };
        if let Interp::Poly { degree } = interp {
            t.fit_poly(degree)?;
        }
        Ok(t)
    }

    fn fit_poly(&mut self, degree: usize) -> Result<(), Error> {
        let x = &self.amplitudes;
        let m = x.len();
        let d = degree.min(m - 1);
        let (lo, hi) = (x[0], x[m - 1]);
        // Centre and scale x so the Vandermonde matrix stays well conditioned.
        self.center = 0.5 * (lo + hi);
        self.scale = if hi > lo { 0.5 * (hi - lo) } else { 1.0 };
        let n = self.n_sections;
        let v = nalgebra::DMatrix::from_fn(m, d + 1, |i, p| ((x[i] - self.center) / self.scale).powi((d - p) as i32));
        let svd = v.svd(true, true);
        self.poly_len = d + 1;
        self.poly = vec![0.0; n * 5 * (d + 1)];
        for k in 0..n {
            for c in 0..5 {
                let b = nalgebra::DVector::from_fn(m, |i, _| self.designs[i * n + k][c]);
                let sol = svd.solve(&b, 1e-14).map_err(|e| Error::invalid("poly_degree", e.to_string()))?;
                for p in 0..=d {
                    self.poly[(k * 5 + c) * (d + 1) + p] = flush_subnormal(sol[p]);
                }
            }
        }
        // The fit may leave the stability triangle between designs: sample the clamped range.
        let mut cur = vec![[0.0; 5]; n];
        let samples = 2048;
        for i in 0..=samples {
            let a = lo + (hi - lo) * i as f64 / samples as f64;
            self.eval_poly(a, &mut cur);
            for (k, c) in cur.iter().enumerate() {
                let q = Biquad::from_array(*c);
                if !q.is_stable() {
                    return Err(Error::invalid(
                        "poly_degree",
                        format!(
                            "the degree-{d} fit of section {k} is unstable at amplitude {a} \
                             (pole radius {:.6}); use interp=\"linear\" or another degree",
                            q.pole_radius()
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    pub fn amplitudes(&self) -> &[f64] {
        &self.amplitudes
    }

    pub fn n_sections(&self) -> usize {
        self.n_sections
    }

    pub fn interp(&self) -> Interp {
        self.interp
    }

    /// Design j as a vector of sections.
    pub fn design(&self, j: usize) -> Vec<Biquad> {
        let n = self.n_sections;
        self.designs[j * n..(j + 1) * n].iter().map(|c| Biquad::from_array(*c)).collect()
    }

    /// Clamp an amplitude estimate to the designed range [x_1, x_m].
    #[inline(always)]
    pub fn clamp(&self, a: f64) -> f64 {
        a.max(self.amplitudes[0]).min(self.amplitudes[self.amplitudes.len() - 1])
    }

    #[inline(always)]
    fn eval_poly(&self, a: f64, out: &mut [[f64; 5]]) {
        let t = (self.clamp(a) - self.center) / self.scale;
        let l = self.poly_len;
        for (k, o) in out.iter_mut().enumerate() {
            for c in 0..5 {
                let p = &self.poly[(k * 5 + c) * l..(k * 5 + c + 1) * l];
                let mut acc = p[0];
                for q in &p[1..] {
                    acc = acc * t + q;
                }
                o[c] = acc;
            }
        }
    }

    /// The segment j (x_j <= a < x_{j+1}, the last one at a = x_m) of a clamped amplitude, O(1).
    #[inline(always)]
    pub(super) fn segment(&self, a: f64) -> usize {
        self.index.find(a)
    }

    /// Section coefficients at amplitude `a` (clamped) into `out` (length n).
    #[inline(always)]
    pub fn eval(&self, a: f64, out: &mut [[f64; 5]]) {
        let n = self.n_sections;
        let x = &self.amplitudes;
        match self.interp {
            Interp::Linear => {
                if x.len() == 1 {
                    out.copy_from_slice(&self.designs[..n]);
                    return;
                }
                let a = self.clamp(a);
                let j = self.segment(a);
                let dx = a - x[j];
                let d = &self.designs[j * n..(j + 1) * n];
                let s = &self.slopes[j * n..(j + 1) * n];
                for k in 0..n {
                    for c in 0..5 {
                        out[k][c] = d[k][c] + dx * s[k][c];
                    }
                }
            }
            Interp::Step => {
                let a = self.clamp(a);
                let mut j = self.segment(a);
                if a >= x[x.len() - 1] {
                    j = x.len() - 1;
                }
                out.copy_from_slice(&self.designs[j * n..(j + 1) * n]);
            }
            Interp::Poly { .. } => self.eval_poly(a, out),
        }
    }
}
