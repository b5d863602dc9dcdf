//! The streaming phasers: a variable biquad-cascade phaser whose coefficients follow the input
//! amplitude sample by sample, the FIR-Hilbert phaser (paper Section VI-A) and the PD phaser
//! (paper eqs. 13-15).
//!
//! Every phaser applies a phase LEAD phi > 0 (the paper's sign in eq. (9) is a lag; see
//! [`HilbertPhaser`]). Amplitudes are half of peak-to-peak; the paper's tables are peak-to-peak.
//!
//! Coefficients live apart from state: [`VariableTable`] holds the designs and their
//! interpolation data and never changes while filtering; [`VariableState`] is the memory.

use crate::error::Error;
use crate::estimator::{Estimator, EstimatorKind, EstimatorState};
use crate::sos::{flush, Biquad, DenormalGuard, CHUNK, ROW};
use std::f64::consts::PI;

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

/// Section structure of the variable cascade. Direct form I is the default: its memory is past
/// inputs and outputs, which mean the same thing whatever the coefficients, so a coefficient
/// change causes no jump of its own (docs/filters.md has the measurement).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Structure {
    DirectForm1,
    TransposedDirectForm2,
    /// Direct form II (canonical): closest to the quasi-static output when the coefficients
    /// sweep fast (instantaneous estimator), but not transient-free on a held steady state.
    DirectForm2,
}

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

/// Index j of the segment [x_j, x_{j+1}] holding `a` (already clamped), starting from `hint`.
#[inline(always)]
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

/// The designs of a variable phaser and everything precomputed to interpolate them.
#[derive(Clone, Debug)]
pub struct VariableTable {
    amplitudes: Vec<f64>,
    n_sections: usize,
    interp: Interp,
    /// designs[j * n + k]: section k of the design at amplitudes[j], as (b0, b1, b2, a1, a2).
    designs: Vec<[f64; 5]>,
    /// slopes[j * n + k] = (designs[j + 1] - designs[j]) / (x_{j+1} - x_j), for Linear.
    slopes: Vec<[f64; 5]>,
    /// Poly: coefficients in t = (x - center) / scale, highest power first, [k][c][p] flattened.
    poly: Vec<f64>,
    poly_len: usize,
    center: f64,
    scale: f64,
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
                    s[c] = (b[c] - a[c]) / dx;
                }
                slopes.push(s);
            }
        }
        let mut t = VariableTable {
            amplitudes: amplitudes.to_vec(),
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
                    self.poly[(k * 5 + c) * (d + 1) + p] = sol[p];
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

    /// Section coefficients at amplitude `a` (clamped) into `out` (length n). `hint` caches the
    /// segment found last time; amplitude estimates move slowly, so the search is O(1).
    #[inline(always)]
    pub fn eval(&self, a: f64, hint: &mut usize, out: &mut [[f64; 5]]) {
        let n = self.n_sections;
        let x = &self.amplitudes;
        match self.interp {
            Interp::Linear => {
                if x.len() == 1 {
                    out.copy_from_slice(&self.designs[..n]);
                    return;
                }
                let a = self.clamp(a);
                let j = segment(x, a, *hint);
                *hint = j;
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
                let mut j = if x.len() == 1 { 0 } else { segment(x, a, *hint) };
                *hint = j;
                if a >= x[x.len() - 1] {
                    j = x.len() - 1;
                }
                out.copy_from_slice(&self.designs[j * n..(j + 1) * n]);
            }
            Interp::Poly { .. } => self.eval_poly(a, out),
        }
    }
}

/// The memory of a variable phaser: the estimator and, per section, (x1, x2, y1, y2) in direct
/// form I, (z0, z1, 0, 0) in transposed direct form II or (w1, w2, 0, 0) in direct form II.
#[derive(Clone, Debug, PartialEq)]
pub struct VariableState {
    pub estimator: EstimatorState,
    pub sections: Vec<[f64; 4]>,
}

impl VariableState {
    /// Flat layout: 5 estimator values, then 4 per section.
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = self.estimator.to_array().to_vec();
        v.extend(self.sections.iter().flatten());
        v
    }
}

/// A variable phaser: every sample, estimate the input amplitude, interpolate the section
/// coefficients at that amplitude (clamped to the designed range) and filter the sample.
#[derive(Clone, Debug)]
pub struct VariablePhaser {
    table: VariableTable,
    structure: Structure,
    estimator: Estimator,
    sections: Vec<[f64; 4]>,
    // Scratch, not state: current coefficients and the segment hint (outputs never depend on them).
    cur: Vec<[f64; 5]>,
    hint: usize,
    // The CPU has FMA: the block kernels use the fused build.
    fma: bool,
}

impl VariablePhaser {
    pub fn new(table: VariableTable, estimator: Estimator, structure: Structure) -> Self {
        let n = table.n_sections();
        #[cfg(target_arch = "x86_64")]
        let fma = std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let fma = false;
        VariablePhaser { table, structure, estimator, sections: vec![[0.0; 4]; n], cur: vec![[0.0; 5]; n], hint: 0, fma }
    }

    pub fn table(&self) -> &VariableTable {
        &self.table
    }

    pub fn structure(&self) -> Structure {
        self.structure
    }

    /// The current amplitude estimate (not clamped).
    pub fn amplitude(&self) -> f64 {
        self.estimator.amplitude()
    }

    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let a = self.estimator.update(u);
        self.table.eval(a, &mut self.hint, &mut self.cur);
        match self.structure {
            Structure::DirectForm1 => df1_step(&self.cur, &mut self.sections, u),
            Structure::TransposedDirectForm2 => tdf2_step(&self.cur, &mut self.sections, u),
            Structure::DirectForm2 => df2_step(&self.cur, &mut self.sections, u),
        }
    }

    pub fn process_block(&mut self, x: &[f64], y: &mut [f64]) {
        let _guard = DenormalGuard::new();
        // The order is fixed at compile time for the common cases (coefficients and states in
        // registers, the interpolation vectorised), each built twice: with and without FMA.
        match (self.structure, self.table.n_sections()) {
            (Structure::DirectForm1, 1) => self.run_df1::<1, 5>(x, y),
            (Structure::DirectForm1, 2) => self.run_df1::<2, 10>(x, y),
            (Structure::DirectForm1, 3) => self.run_df1::<3, 15>(x, y),
            (Structure::DirectForm1, 4) => self.run_df1::<4, 20>(x, y),
            (Structure::DirectForm1, 5) => self.run_df1::<5, 25>(x, y),
            (Structure::DirectForm1, 6) => self.run_df1::<6, 30>(x, y),
            _ => self.run_any(x, y),
        }
    }

    fn run_any(&mut self, x: &[f64], y: &mut [f64]) {
        let mut amp = [0.0; CHUNK];
        for (xc, yc) in x.chunks(CHUNK).zip(y.chunks_mut(CHUNK)) {
            let a = &mut amp[..xc.len()];
            self.estimator.update_block(xc, a);
            for ((xi, ai), yi) in xc.iter().zip(a.iter()).zip(yc.iter_mut()) {
                self.table.eval(*ai, &mut self.hint, &mut self.cur);
                *yi = match self.structure {
                    Structure::DirectForm1 => df1_step(&self.cur, &mut self.sections, *xi),
                    Structure::TransposedDirectForm2 => tdf2_step(&self.cur, &mut self.sections, *xi),
                    Structure::DirectForm2 => df2_step(&self.cur, &mut self.sections, *xi),
                };
            }
            self.sections.iter_mut().flatten().for_each(|v| *v = flush(*v));
        }
    }

    fn run_df1<const N: usize, const M5: usize>(&mut self, x: &[f64], y: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        {
            if self.fma {
                // SAFETY: the CPU has FMA and AVX2 (checked at construction).
                unsafe { run_df1_fma::<N, M5>(self, x, y) };
                return;
            }
        }
        run_df1_generic::<N, M5, Plain>(self, x, y);
    }

    pub fn reset(&mut self) {
        self.estimator.reset();
        self.sections.iter_mut().for_each(|s| *s = [0.0; 4]);
        self.hint = 0;
    }

    pub fn state(&self) -> VariableState {
        VariableState { estimator: self.estimator.state(), sections: self.sections.clone() }
    }

    pub fn set_state(&mut self, s: &VariableState) -> Result<(), Error> {
        if s.sections.len() != self.sections.len() {
            return Err(Error::shape(
                "state",
                format!("{} sections", self.sections.len()),
                format!("{} sections", s.sections.len()),
            ));
        }
        if let Some(i) = s.sections.iter().flatten().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { arg: "state", index: EstimatorState::LEN + i });
        }
        // Re-validate the estimator part through its own parser.
        let est = EstimatorState::from_slice(&s.estimator.to_array(), "state", 0)?;
        self.estimator.set_state(est);
        self.sections.copy_from_slice(&s.sections);
        Ok(())
    }

    /// From the flat layout of [`VariableState::to_vec`].
    pub fn set_state_vec(&mut self, v: &[f64]) -> Result<(), Error> {
        let want = EstimatorState::LEN + 4 * self.sections.len();
        if v.len() != want {
            return Err(Error::shape("state", format!("({want},)"), format!("({},)", v.len())));
        }
        let est = EstimatorState::from_slice(v, "state", 0)?;
        let sections: Vec<[f64; 4]> =
            v[EstimatorState::LEN..].chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
        self.set_state(&VariableState { estimator: est, sections })
    }
}

/// One sample through a direct-form-I cascade with coefficients `c` (b0, b1, b2, a1, a2).
#[inline(always)]
fn df1_step(c: &[[f64; 5]], st: &mut [[f64; 4]], u: f64) -> f64 {
    let mut v = u;
    for (q, s) in c.iter().zip(st.iter_mut()) {
        let y = flush(q[0] * v + q[1] * s[0] + q[2] * s[1] - q[3] * s[2] - q[4] * s[3]);
        *s = [v, s[0], y, s[2]];
        v = y;
    }
    v
}

/// Multiply-add, fused (one rounding, one instruction) where the CPU has FMA, plain otherwise.
/// The block kernels are compiled for both and chosen at run time (see [`VariablePhaser`]).
trait Madd {
    fn madd(a: f64, b: f64, c: f64) -> f64;
}

struct Plain;
impl Madd for Plain {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

#[cfg(target_arch = "x86_64")]
struct Fused;
#[cfg(target_arch = "x86_64")]
impl Madd for Fused {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma,avx2")]
unsafe fn run_df1_fma<const N: usize, const M5: usize>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
    run_df1_generic::<N, M5, Fused>(p, x, y)
}

/// Select-based clamp: the inputs are finite, so no NaN handling is needed (`f64::max` pays
/// for it with extra instructions on the per-sample path).
#[inline(always)]
fn clamp_fast(a: f64, lo: f64, hi: f64) -> f64 {
    let a = if a < lo { lo } else { a };
    if a > hi {
        hi
    } else {
        a
    }
}

/// The block loop of the direct-form-I variable phaser: per chunk, the estimator pass, then per
/// sample the coefficients at the estimate and one DF1 step; tiny states flushed per chunk.
#[inline(always)]
fn run_df1_generic<const N: usize, const M5: usize, M: Madd>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
    let mut st = [[0.0; 4]; N];
    st.copy_from_slice(&p.sections);
    let mut hint = p.hint;
    let mut amp = [0.0; CHUNK];
    let t = &p.table;
    let xs = &t.amplitudes[..];
    let (lo, hi) = (xs[0], xs[xs.len() - 1]);
    let flat = |v: &[[f64; 5]], j: usize| -> [f64; M5] {
        let mut c = [0.0; M5];
        c.copy_from_slice(&v.as_flattened()[j * M5..(j + 1) * M5]);
        c
    };
    // Two-design linear (the common case): one segment, loaded once.
    let two = t.interp == Interp::Linear && xs.len() == 2;
    let (d0, s0) = if two { (flat(&t.designs, 0), flat(&t.slopes, 0)) } else { ([0.0; M5], [0.0; M5]) };
    let mut poly = [[0.0; 3]; M5];
    let quadratic = matches!(t.interp, Interp::Poly { .. }) && t.poly_len == 3;
    if quadratic {
        for (i, q) in poly.iter_mut().enumerate() {
            q.copy_from_slice(&t.poly[i * 3..i * 3 + 3]);
        }
    }
    let (c0, inv_scale) = (t.center, 1.0 / t.scale);
    for (xc, yc) in x.chunks(CHUNK).zip(y.chunks_mut(CHUNK)) {
        let a = &mut amp[..xc.len()];
        p.estimator.update_block(xc, a);
        if two {
            for ((xi, ai), yi) in xc.iter().zip(a.iter()).zip(yc.iter_mut()) {
                let dx = clamp_fast(*ai, lo, hi) - lo;
                let mut c = [0.0; M5];
                for i in 0..M5 {
                    c[i] = M::madd(dx, s0[i], d0[i]);
                }
                *yi = df1_flat::<N, M5, M>(&c, &mut st, *xi);
            }
        } else if t.interp == Interp::Linear && xs.len() > 2 {
            for ((xi, ai), yi) in xc.iter().zip(a.iter()).zip(yc.iter_mut()) {
                let av = clamp_fast(*ai, lo, hi);
                let j = segment(xs, av, hint);
                hint = j;
                let dx = av - xs[j];
                let (d, s) = (&t.designs.as_flattened()[j * M5..(j + 1) * M5], &t.slopes.as_flattened()[j * M5..(j + 1) * M5]);
                let mut c = [0.0; M5];
                for i in 0..M5 {
                    c[i] = M::madd(dx, s[i], d[i]);
                }
                *yi = df1_flat::<N, M5, M>(&c, &mut st, *xi);
            }
        } else if t.interp == Interp::Step && xs.len() >= 2 {
            let last = xs.len() - 1;
            for ((xi, ai), yi) in xc.iter().zip(a.iter()).zip(yc.iter_mut()) {
                let av = clamp_fast(*ai, lo, hi);
                let mut j = segment(xs, av, hint);
                hint = j;
                if av >= hi {
                    j = last;
                }
                let c: &[f64; M5] = t.designs.as_flattened()[j * M5..(j + 1) * M5].try_into().unwrap_or(&[0.0; M5]);
                *yi = df1_flat::<N, M5, M>(c, &mut st, *xi);
            }
        } else if quadratic {
            for ((xi, ai), yi) in xc.iter().zip(a.iter()).zip(yc.iter_mut()) {
                let tt = (clamp_fast(*ai, lo, hi) - c0) * inv_scale;
                let mut c = [0.0; M5];
                for i in 0..M5 {
                    c[i] = M::madd(M::madd(poly[i][0], tt, poly[i][1]), tt, poly[i][2]);
                }
                *yi = df1_flat::<N, M5, M>(&c, &mut st, *xi);
            }
        } else {
            let mut c = [[0.0; 5]; N];
            for ((xi, ai), yi) in xc.iter().zip(a.iter()).zip(yc.iter_mut()) {
                t.eval(*ai, &mut hint, &mut c);
                let mut cf = [0.0; M5];
                cf.copy_from_slice(c.as_flattened());
                *yi = df1_flat::<N, M5, M>(&cf, &mut st, *xi);
            }
        }
        for v in st.iter_mut().flatten() {
            *v = flush(*v);
        }
    }
    p.hint = hint;
    p.sections.copy_from_slice(&st);
}

/// One direct-form-I step with flat coefficients (b0, b1, b2, a1, a2 per section), for the
/// block path (which runs under a [`DenormalGuard`] and flushes per chunk). The feedforward sum
/// does not depend on the last output, so only `- a1 y1` sits on the sample-to-sample recursion.
#[inline(always)]
fn df1_flat<const N: usize, const M5: usize, M: Madd>(c: &[f64; M5], st: &mut [[f64; 4]; N], u: f64) -> f64 {
    let mut v = u;
    for k in 0..N {
        let s = &mut st[k];
        let (b0, b1, b2, a1, a2) = (c[5 * k], c[5 * k + 1], c[5 * k + 2], c[5 * k + 3], c[5 * k + 4]);
        let ff = M::madd(b0, v, M::madd(b1, s[0], M::madd(b2, s[1], -a2 * s[3])));
        let yk = M::madd(-a1, s[2], ff);
        *s = [v, s[0], yk, s[2]];
        v = yk;
    }
    v
}

/// One sample through a direct-form-II cascade (internal signal w[n-1], w[n-2] in s[0], s[1]).
#[inline(always)]
fn df2_step(c: &[[f64; 5]], st: &mut [[f64; 4]], u: f64) -> f64 {
    let mut v = u;
    for (q, s) in c.iter().zip(st.iter_mut()) {
        let w = flush(v - q[3] * s[0] - q[4] * s[1]);
        let y = q[0] * w + q[1] * s[0] + q[2] * s[1];
        s[1] = s[0];
        s[0] = w;
        v = y;
    }
    v
}

/// One sample through a transposed-direct-form-II cascade (states in s[0], s[1]).
#[inline(always)]
fn tdf2_step(c: &[[f64; 5]], st: &mut [[f64; 4]], u: f64) -> f64 {
    let mut v = u;
    for (q, s) in c.iter().zip(st.iter_mut()) {
        let y = q[0] * v + s[0];
        s[0] = flush(q[1] * v - q[3] * y + s[1]);
        s[1] = flush(q[2] * v - q[4] * y);
        v = y;
    }
    v
}

/// A phase that is fixed, or piecewise-linear in the amplitude estimate (clamped at the ends).
#[derive(Clone, Debug, PartialEq)]
pub struct PhaseSchedule {
    amplitudes: Vec<f64>,
    phi_rad: Vec<f64>,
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
        Ok(PhaseSchedule { amplitudes: amplitudes.to_vec(), phi_rad: phi_deg.iter().map(|p| p.to_radians()).collect() })
    }

    pub fn is_fixed(&self) -> bool {
        self.phi_rad.len() == 1
    }

    pub fn amplitudes(&self) -> &[f64] {
        &self.amplitudes
    }

    /// Phase in radians at amplitude `a` (clamped to the grid), `hint` as in [`segment`].
    #[inline(always)]
    pub fn phi(&self, a: f64, hint: &mut usize) -> f64 {
        let x = &self.amplitudes;
        if self.phi_rad.len() == 1 {
            return self.phi_rad[0];
        }
        let a = a.max(x[0]).min(x[x.len() - 1]);
        let j = segment(x, a, *hint);
        *hint = j;
        let t = (a - x[j]) / (x[j + 1] - x[j]);
        self.phi_rad[j] + t * (self.phi_rad[j + 1] - self.phi_rad[j])
    }
}

/// Caches (cos phi, sin phi) for the last amplitude: the reversal and peak estimators hold their
/// value for many samples, so most samples skip the trigonometry.
#[derive(Clone, Debug)]
struct PhaseCache {
    a: f64,
    cs: (f64, f64),
    hint: usize,
}

impl PhaseCache {
    fn new() -> Self {
        PhaseCache { a: f64::NAN, cs: (1.0, 0.0), hint: 0 }
    }

    #[inline(always)]
    fn get(&mut self, sched: &PhaseSchedule, a: f64) -> (f64, f64) {
        if a != self.a {
            let p = sched.phi(a, &mut self.hint);
            let (s, c) = p.sin_cos();
            self.cs = (c, s);
            self.a = a;
        }
        self.cs
    }
}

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
        Ok(HilbertPhaser {
            numtaps: l,
            taps,
            lags,
            schedule,
            estimator,
            buf: vec![0.0; 2 * l],
            pos: 0,
            cache: PhaseCache::new(),
        })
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

    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let l = self.numtaps;
        // Newest sample at buf[pos] (and its twin at pos + L); lag k lives at pos + k.
        self.pos = if self.pos == 0 { l - 1 } else { self.pos - 1 };
        self.buf[self.pos] = u;
        self.buf[self.pos + l] = u;
        let w = &self.buf[self.pos..self.pos + l];
        let mut q = 0.0;
        for (t, k) in self.taps.iter().zip(&self.lags) {
            q += t * w[*k];
        }
        let a = match self.estimator.as_mut() {
            Some(e) => e.update(u),
            None => 0.0,
        };
        let (c, s) = self.cache.get(&self.schedule, a);
        c * w[self.delay()] + s * q
    }

    pub fn process_block(&mut self, x: &[f64], y: &mut [f64]) {
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            *yi = self.process(*xi);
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
    hint: usize,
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
        Ok(PdPhaser {
            f0_hz,
            fs,
            rolloff_hz,
            exact,
            g,
            p,
            d_re,
            d_im,
            w0: 2.0 * PI * f0_hz,
            schedule,
            estimator,
            u1: 0.0,
            d1: 0.0,
            last_a: f64::NAN,
            weights: (1.0, 0.0),
            hint: 0,
        })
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

    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let d = flush(self.g * (u - self.u1) - self.p * self.d1);
        self.u1 = u;
        self.d1 = d;
        let a = match self.estimator.as_mut() {
            Some(e) => e.update(u),
            None => 0.0,
        };
        if a != self.last_a {
            let phi = self.schedule.phi(a, &mut self.hint);
            self.weights = self.weights(phi);
            self.last_a = a;
        }
        self.weights.0 * u + self.weights.1 * d
    }

    pub fn process_block(&mut self, x: &[f64], y: &mut [f64]) {
        for (xi, yi) in x.iter().zip(y.iter_mut()) {
            *yi = self.process(*xi);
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
        if let Some(e) = self.estimator.as_mut() {
            e.set_state(est);
        }
        self.u1 = v[5];
        self.d1 = v[6];
        Ok(())
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sos::SosCascade;

    fn lead_rows(scale: f64) -> Vec<f64> {
        // Two stable sections whose coefficients vary with `scale`.
        vec![1.0, -0.9 * scale, 0.1, 1.0, -0.95, 0.2, 0.8, -0.5, 0.0, 1.0, -0.6 * scale, 0.0]
    }

    #[test]
    fn equal_designs_equal_fixed_cascade() {
        let mut t = lead_rows(1.0);
        t.extend(lead_rows(1.0));
        let tab = VariableTable::new(&[0.5, 2.0], &t, 2, Interp::Linear).unwrap();
        let est = Estimator::new(EstimatorKind::Instantaneous, 0.0).unwrap();
        let mut v = VariablePhaser::new(tab, est, Structure::DirectForm1);
        let mut f = SosCascade::new(&lead_rows(1.0)).unwrap();
        for i in 0..500 {
            let u = (i as f64 * 0.1).sin() * 3.0;
            let (a, b) = (v.process(u), f.process(u));
            assert!((a - b).abs() < 1e-12 * (1.0 + b.abs()), "{i}: {a} vs {b}");
        }
    }

    #[test]
    fn rejects_unstable_and_non_increasing() {
        let mut t = lead_rows(1.0);
        let mut bad = lead_rows(1.0);
        bad[10] = -2.5; // a1 of section 1 outside the triangle
        t.extend(bad);
        let e = VariableTable::new(&[0.5, 2.0], &t, 2, Interp::Linear).unwrap_err();
        assert!(e.to_string().starts_with("sos_table[1]: section 1: unstable"), "{e}");
        let mut t2 = lead_rows(1.0);
        t2.extend(lead_rows(0.9));
        let e = VariableTable::new(&[2.0, 2.0], &t2, 2, Interp::Linear).unwrap_err();
        assert!(e.to_string().starts_with("amplitudes[1]"), "{e}");
    }

    #[test]
    fn hilbert_leads() {
        let l = 63;
        let w: Vec<f64> = (0..l).map(|k| 0.54 - 0.46 * (2.0 * PI * k as f64 / (l - 1) as f64).cos()).collect();
        let sched = PhaseSchedule::new(&[], &[30.0]).unwrap();
        let mut h = HilbertPhaser::new(&w, sched, None).unwrap();
        let per = 20.0;
        let n = 2000;
        let mut y = vec![0.0; n];
        for i in 0..n {
            y[i] = h.process((2.0 * PI * i as f64 / per).cos());
        }
        // Correlate the last whole periods with cos/sin of the delayed input.
        let d = h.delay() as f64;
        let (mut c, mut s) = (0.0, 0.0);
        for i in 1000..2000 {
            let th = 2.0 * PI * (i as f64 - d) / per;
            c += y[i] * th.cos();
            s += y[i] * th.sin();
        }
        // y ~ cos(th + phi) = cos th cos phi - sin th sin phi: lead means s < 0.
        let phi = (-s).atan2(c).to_degrees();
        assert!((phi - 30.0).abs() < 0.5, "{phi}");
    }
}
