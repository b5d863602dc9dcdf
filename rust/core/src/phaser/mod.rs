//! The streaming phasers: a variable biquad-cascade phaser whose coefficients follow the input
//! amplitude sample by sample, the FIR-Hilbert phaser (paper Section VI-A) and the PD phaser
//! (paper eqs. 13-15).
//!
//! Every phaser applies a phase LEAD phi > 0 (the paper's sign in eq. (9) is a lag; see
//! [`HilbertPhaser`]). Amplitudes are half of peak-to-peak; the paper's tables are peak-to-peak.
//!
//! Coefficients live apart from state: [`VariableTable`] holds the designs and their
//! interpolation data and never changes while filtering; [`VariableState`] is the memory.

// Lane and coefficient indices are the natural language of the SIMD kernels below.
#![allow(clippy::needless_range_loop)]

use crate::error::Error;
use crate::estimator::{Estimator, EstimatorKind, EstimatorState, Madd, Plain};
#[cfg(target_arch = "x86_64")]
use crate::estimator::Fused;
use crate::denormal::{flush, DenormalGuard, CHUNK};
use crate::sos::{Biquad, ROW};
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

    /// One sample, under the same floating-point mode as a block (see [`DenormalGuard`]).
    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let _guard = DenormalGuard::new();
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

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma,avx2")]
unsafe fn run_df1_fma<const N: usize, const M5: usize>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
    let t = &p.table;
    let m = t.amplitudes.len();
    if N <= 4 && m >= 2 {
        match t.interp {
            Interp::Linear if m == 2 => {
                let f = avx::LinearTwo::new::<N>(t);
                return avx::run::<N, _>(p, x, y, &f);
            }
            Interp::Linear | Interp::Step if m <= 16 => {
                let f = avx::Blend::new::<N>(t);
                return avx::run::<N, _>(p, x, y, &f);
            }
            Interp::Poly { .. } if t.poly_len == 3 => {
                let f = avx::PolyQuad::new::<N>(t);
                return avx::run::<N, _>(p, x, y, &f);
            }
            _ => {}
        }
    }
    run_df1_generic::<N, M5, Fused>(p, x, y)
}

/// Explicit AVX2 kernels for cascades of up to 4 sections: the wavefront of [`wave`] with the
/// cascade padded to 4 lanes by identity sections (y = v; they change nothing but the skew,
/// which the masked fill and drain steps undo). Lane l holds padded section 3 - l; a1 and a2
/// are stored negated. Same arithmetic, lane for lane, as [`run_df1_generic`] with [`Fused`].
#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{wave_masked, Interp, VariablePhaser, VariableTable};
    use crate::estimator::Fused;
    use crate::denormal::{flush, CHUNK};
    use std::arch::x86_64::*;

    /// Coefficients of the 4 lanes at the amplitudes `w` (one per lane, not clamped).
    pub(super) trait LaneFill {
        unsafe fn fill(&self, w: __m256d) -> [__m256d; 5];
    }

    /// Lane vectors of design `j` of `rows` (n sections per design); padding lanes get the
    /// identity (b0 = 1) when `identity`, zeros otherwise (for slopes).
    #[target_feature(enable = "avx2,fma")]
    unsafe fn lanes<const N: usize>(rows: &[[f64; 5]], j: usize, identity: bool) -> [__m256d; 5] {
        let mut c = [[0.0f64; 4]; 5];
        for l in 0..4 {
            let k = 3 - l;
            if k < N {
                for m in 0..5 {
                    let v = rows[j * N + k][m];
                    c[m][l] = if m >= 3 { -v } else { v };
                }
            } else if identity {
                c[0][l] = 1.0;
            }
        }
        let mut v = [_mm256_setzero_pd(); 5];
        for m in 0..5 {
            v[m] = _mm256_loadu_pd(c[m].as_ptr());
        }
        v
    }

    #[inline(always)]
    unsafe fn clamp(w: __m256d, lo: __m256d, hi: __m256d) -> __m256d {
        _mm256_min_pd(_mm256_max_pd(w, lo), hi)
    }

    pub(super) struct LinearTwo {
        d: [__m256d; 5],
        s: [__m256d; 5],
        lo: __m256d,
        hi: __m256d,
    }

    impl LinearTwo {
        #[target_feature(enable = "avx2,fma")]
        pub(super) unsafe fn new<const N: usize>(t: &VariableTable) -> Self {
            let x = &t.amplitudes;
            LinearTwo {
                d: lanes::<N>(&t.designs, 0, true),
                s: lanes::<N>(&t.slopes, 0, false),
                lo: _mm256_set1_pd(x[0]),
                hi: _mm256_set1_pd(x[1]),
            }
        }
    }

    impl LaneFill for LinearTwo {
        #[inline(always)]
        unsafe fn fill(&self, w: __m256d) -> [__m256d; 5] {
            // Plain loops, no closures: a closure here would be a function without AVX2, and the
            // intrinsics in it would become calls.
            let dx = _mm256_sub_pd(clamp(w, self.lo, self.hi), self.lo);
            let mut c = [_mm256_setzero_pd(); 5];
            for m in 0..5 {
                c[m] = _mm256_fmadd_pd(dx, self.s[m], self.d[m]);
            }
            c
        }
    }

    /// Linear (m > 2) or step: every lane evaluates every segment, a comparison picks one.
    pub(super) struct Blend {
        x: Vec<__m256d>,
        d: Vec<[__m256d; 5]>,
        s: Vec<[__m256d; 5]>,
        linear: bool,
        lo: __m256d,
        hi: __m256d,
    }

    impl Blend {
        #[target_feature(enable = "avx2,fma")]
        pub(super) unsafe fn new<const N: usize>(t: &VariableTable) -> Self {
            let x = &t.amplitudes;
            let m = x.len();
            Blend {
                x: x.iter().map(|v| _mm256_set1_pd(*v)).collect(),
                d: (0..m).map(|j| lanes::<N>(&t.designs, j, true)).collect(),
                s: (0..m - 1).map(|j| lanes::<N>(&t.slopes, j, false)).collect(),
                linear: t.interp == Interp::Linear,
                lo: _mm256_set1_pd(x[0]),
                hi: _mm256_set1_pd(x[m - 1]),
            }
        }
    }

    impl LaneFill for Blend {
        #[inline(always)]
        unsafe fn fill(&self, w: __m256d) -> [__m256d; 5] {
            let av = clamp(w, self.lo, self.hi);
            let m = self.x.len();
            let mut c = self.d[0];
            if self.linear {
                let dx = _mm256_sub_pd(av, self.x[0]);
                for q in 0..5 {
                    c[q] = _mm256_fmadd_pd(dx, self.s[0][q], self.d[0][q]);
                }
            }
            // Linear: segments start at x_1 .. x_{m-2}; step: designs x_1 .. x_{m-1} (the top
            // design is selected at a >= x_m).
            let top = if self.linear { m - 1 } else { m };
            for j in 1..top {
                let mask = _mm256_cmp_pd::<_CMP_GE_OQ>(av, self.x[j]);
                let mut cand = self.d[j];
                if self.linear {
                    let dx = _mm256_sub_pd(av, self.x[j]);
                    for q in 0..5 {
                        cand[q] = _mm256_fmadd_pd(dx, self.s[j][q], self.d[j][q]);
                    }
                }
                for q in 0..5 {
                    c[q] = _mm256_blendv_pd(c[q], cand[q], mask);
                }
            }
            c
        }
    }

    pub(super) struct PolyQuad {
        p: [[__m256d; 5]; 3],
        c0: __m256d,
        inv: __m256d,
        lo: __m256d,
        hi: __m256d,
    }

    impl PolyQuad {
        #[target_feature(enable = "avx2,fma")]
        pub(super) unsafe fn new<const N: usize>(t: &VariableTable) -> Self {
            let x = &t.amplitudes;
            let mut p = [[[0.0f64; 4]; 5]; 3];
            for l in 0..4 {
                let k = 3 - l;
                for m in 0..5 {
                    for q in 0..3 {
                        p[q][m][l] = if k < N {
                            let v = t.poly[(k * 5 + m) * 3 + q];
                            if m >= 3 {
                                -v
                            } else {
                                v
                            }
                        } else if m == 0 && q == 2 {
                            1.0 // identity: b0 = 1 (the constant term)
                        } else {
                            0.0
                        };
                    }
                }
            }
            PolyQuad {
                p: {
                    let mut v = [[_mm256_setzero_pd(); 5]; 3];
                    for q in 0..3 {
                        for m in 0..5 {
                            v[q][m] = _mm256_loadu_pd(p[q][m].as_ptr());
                        }
                    }
                    v
                },
                c0: _mm256_set1_pd(t.center),
                inv: _mm256_set1_pd(1.0 / t.scale),
                lo: _mm256_set1_pd(x[0]),
                hi: _mm256_set1_pd(x[x.len() - 1]),
            }
        }
    }

    impl LaneFill for PolyQuad {
        #[inline(always)]
        unsafe fn fill(&self, w: __m256d) -> [__m256d; 5] {
            let tt = _mm256_mul_pd(_mm256_sub_pd(clamp(w, self.lo, self.hi), self.c0), self.inv);
            let mut c = [_mm256_setzero_pd(); 5];
            for m in 0..5 {
                c[m] = _mm256_fmadd_pd(_mm256_fmadd_pd(self.p[0][m], tt, self.p[1][m]), tt, self.p[2][m]);
            }
            c
        }
    }

    #[target_feature(enable = "fma,avx2")]
    pub(super) unsafe fn run<const N: usize, F: LaneFill>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64], f: &F) {
        let (mut x1, mut x2, mut y1, mut y2) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4], [0.0f64; 4]);
        for k in 0..N {
            let l = 3 - k;
            (x1[l], x2[l], y1[l], y2[l]) = (p.sections[k][0], p.sections[k][1], p.sections[k][2], p.sections[k][3]);
        }
        // The masked fill/drain steps take the coefficients as arrays.
        let mut fill = |w: &[f64; 4], c: &mut [[f64; 4]; 5]| {
            let v = f.fill(_mm256_loadu_pd(w.as_ptr()));
            for m in 0..5 {
                _mm256_storeu_pd(c[m].as_mut_ptr(), v[m]);
            }
        };
        let ld = |a: &[f64; 4]| _mm256_loadu_pd(a.as_ptr());
        // Longer chunks than elsewhere: each chunk pays 6 masked fill/drain steps, and FTZ/DAZ
        // (always on in this path) already keeps the states out of the subnormal range.
        const LONG: usize = 8 * CHUNK;
        let mut amp = [0.0; LONG];
        let mut prev = [0.0f64; 4];
        let mut c5 = [[0.0f64; 4]; 5];
        for (xc, yc) in x.chunks(LONG).zip(y.chunks_mut(LONG)) {
            let a = &mut amp[..xc.len()];
            p.estimator.update_block_with::<Fused>(xc, a);
            let len = xc.len();
            let steps = len + 3;
            let head = 3.min(steps);
            for s in 0..head {
                wave_masked::<4, Fused, _>(s, xc, a, &mut fill, [&mut x1, &mut x2, &mut y1, &mut y2], &mut prev, &mut c5, yc);
            }
            if len > 3 {
                let (mut vx1, mut vx2, mut vy1, mut vy2) = (ld(&x1), ld(&x2), ld(&y1), ld(&y2));
                let mut vprev = ld(&prev);
                for s in 3..len {
                    // SAFETY: 3 <= s < len, so a[s - 3 ..= s] and xc[s], yc[s - 3] are in bounds.
                    let c = f.fill(_mm256_loadu_pd(a.as_ptr().add(s - 3)));
                    // v = [prev1, prev2, prev3, x[s]]: lane l takes lane l + 1's last output.
                    let shifted = _mm256_permute4x64_pd::<0b11_11_10_01>(vprev);
                    let v = _mm256_blend_pd::<0b1000>(shifted, _mm256_set1_pd(*xc.get_unchecked(s)));
                    let rest = _mm256_fmadd_pd(c[1], vx1, _mm256_fmadd_pd(c[2], vx2, _mm256_mul_pd(c[4], vy2)));
                    let out = _mm256_fmadd_pd(c[0], v, _mm256_fmadd_pd(c[3], vy1, rest));
                    vx2 = vx1;
                    vx1 = v;
                    vy2 = vy1;
                    vy1 = out;
                    vprev = out;
                    *yc.get_unchecked_mut(s - 3) = _mm256_cvtsd_f64(out);
                }
                let st = |v: __m256d, a: &mut [f64; 4]| _mm256_storeu_pd(a.as_mut_ptr(), v);
                st(vx1, &mut x1);
                st(vx2, &mut x2);
                st(vy1, &mut y1);
                st(vy2, &mut y2);
                st(vprev, &mut prev);
            }
            for s in head.max(len)..steps {
                wave_masked::<4, Fused, _>(s, xc, a, &mut fill, [&mut x1, &mut x2, &mut y1, &mut y2], &mut prev, &mut c5, yc);
            }
            for v in x1.iter_mut().chain(x2.iter_mut()).chain(y1.iter_mut()).chain(y2.iter_mut()) {
                *v = flush(*v);
            }
        }
        for k in 0..N {
            let l = 3 - k;
            p.sections[k] = [x1[l], x2[l], y1[l], y2[l]];
        }
    }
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

/// The block loop of the direct-form-I variable phaser: per chunk, the estimator pass, then the
/// sections in a wavefront (see [`wave`]); tiny states flushed per chunk.
#[inline(always)]
fn run_df1_generic<const N: usize, const M5: usize, M: Madd>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
    let mut st = [[0.0; 4]; N];
    st.copy_from_slice(&p.sections);
    let mut hint = p.hint;
    let mut amp = [0.0; CHUNK];
    let t = &p.table;
    let xs = &t.amplitudes[..];
    let (lo, hi) = (xs[0], xs[xs.len() - 1]);
    // Per-lane tables: lane L holds section N - 1 - L; a1 and a2 are stored negated.
    let lane_table = |j: usize, v: &[[f64; 5]]| -> [[f64; N]; 5] {
        let mut c = [[0.0; N]; 5];
        for l in 0..N {
            let q = v[j * N + (N - 1 - l)];
            for m in 0..5 {
                c[m][l] = if m >= 3 { -q[m] } else { q[m] };
            }
        }
        c
    };
    let two = t.interp == Interp::Linear && xs.len() == 2;
    let quadratic = matches!(t.interp, Interp::Poly { .. }) && t.poly_len == 3;
    // Other polynomial degrees: lane tables per power, highest first.
    let polyn = matches!(t.interp, Interp::Poly { .. }) && t.poly_len != 3 && t.poly_len <= 8;
    let poly_lanes: Vec<[[f64; N]; 5]> = if polyn {
        (0..t.poly_len)
            .map(|q| {
                let mut c = [[0.0; N]; 5];
                for l in 0..N {
                    let k = N - 1 - l;
                    for m in 0..5 {
                        let sign = if m >= 3 { -1.0 } else { 1.0 };
                        c[m][l] = sign * t.poly[(k * 5 + m) * t.poly_len + q];
                    }
                }
                c
            })
            .collect()
    } else {
        Vec::new()
    };
    let (d0, s0) = if two { (lane_table(0, &t.designs), lane_table(0, &t.slopes)) } else { ([[0.0; N]; 5], [[0.0; N]; 5]) };
    let mut poly = [[[0.0; N]; 5]; 3];
    if quadratic {
        for l in 0..N {
            let k = N - 1 - l;
            for m in 0..5 {
                let sign = if m >= 3 { -1.0 } else { 1.0 };
                for q in 0..3 {
                    poly[q][m][l] = sign * t.poly[(k * 5 + m) * 3 + q];
                }
            }
        }
    }
    let (c0, inv_scale) = (t.center, 1.0 / t.scale);
    let blends = ((t.interp == Interp::Linear && xs.len() > 2) || (t.interp == Interp::Step && xs.len() >= 2))
        && xs.len() <= 16;
    let (lanes_d, lanes_s): (Vec<[[f64; N]; 5]>, Vec<[[f64; N]; 5]>) = if blends {
        (
            (0..xs.len()).map(|j| lane_table(j, &t.designs)).collect(),
            (0..xs.len() - 1).map(|j| lane_table(j, &t.slopes)).collect(),
        )
    } else {
        (Vec::new(), Vec::new())
    };
    for (xc, yc) in x.chunks(CHUNK).zip(y.chunks_mut(CHUNK)) {
        let a = &mut amp[..xc.len()];
        p.estimator.update_block_with::<M>(xc, a);
        if two {
            wave::<N, M, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                for l in 0..N {
                    let dx = clamp_fast(w[l], lo, hi) - lo;
                    for m in 0..5 {
                        c[m][l] = M::madd(dx, s0[m][l], d0[m][l]);
                    }
                }
            });
        } else if quadratic {
            wave::<N, M, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                for l in 0..N {
                    let tt = (clamp_fast(w[l], lo, hi) - c0) * inv_scale;
                    for m in 0..5 {
                        c[m][l] = M::madd(M::madd(poly[0][m][l], tt, poly[1][m][l]), tt, poly[2][m][l]);
                    }
                }
            });
        } else if polyn {
            wave::<N, M, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                let mut tt = [0.0; N];
                for l in 0..N {
                    tt[l] = (clamp_fast(w[l], lo, hi) - c0) * inv_scale;
                }
                *c = poly_lanes[0];
                for pq in &poly_lanes[1..] {
                    for m in 0..5 {
                        for l in 0..N {
                            c[m][l] = M::madd(c[m][l], tt[l], pq[m][l]);
                        }
                    }
                }
            });
        } else if blends {
            // Segment selection by lane-wise blends over the (few) designs instead of a gather
            // per lane: every lane computes every candidate, the comparison picks one.
            let linear = t.interp == Interp::Linear;
            let m = xs.len();
            wave::<N, M, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                let mut av = [0.0; N];
                for l in 0..N {
                    av[l] = clamp_fast(w[l], lo, hi);
                }
                let (d, sl) = (&lanes_d[0], &lanes_s[0]);
                for q in 0..5 {
                    for l in 0..N {
                        c[q][l] = if linear { M::madd(av[l] - xs[0], sl[q][l], d[q][l]) } else { d[q][l] };
                    }
                }
                let top = if linear { m - 1 } else { m };
                for j in 1..top {
                    let (d, sl, xj) = (&lanes_d[j], &lanes_s[j.min(m.saturating_sub(2))], xs[j]);
                    for q in 0..5 {
                        for l in 0..N {
                            let cand = if linear { M::madd(av[l] - xj, sl[q][l], d[q][l]) } else { d[q][l] };
                            c[q][l] = if av[l] >= xj { cand } else { c[q][l] };
                        }
                    }
                }
            });
        } else {
            let mut full = [[0.0; 5]; N];
            wave::<N, M, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                for l in 0..N {
                    let k = N - 1 - l;
                    t.eval(w[l], &mut hint, &mut full);
                    for m in 0..5 {
                        c[m][l] = if m >= 3 { -full[k][m] } else { full[k][m] };
                    }
                }
            });
        }
        for v in st.iter_mut().flatten() {
            *v = flush(*v);
        }
    }
    p.hint = hint;
    p.sections.copy_from_slice(&st);
}

/// One fill or drain step of [`wave`]: lane l handles sample i = t + l + 1 - N when 0 <= i < len;
/// the other lanes compute but keep their state.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn wave_masked<const N: usize, M: Madd, F: FnMut(&[f64; N], &mut [[f64; N]; 5])>(
    t: usize,
    x: &[f64],
    amp: &[f64],
    fill: &mut F,
    hist: [&mut [f64; N]; 4],
    prev: &mut [f64; N],
    c5: &mut [[f64; N]; 5],
    y: &mut [f64],
) {
    let len = x.len();
    let [x1, x2, y1, y2] = hist;
    let mut w = [0.0; N];
    let mut active = [false; N];
    for l in 0..N {
        let i = (t + l + 1) as isize - N as isize;
        active[l] = i >= 0 && (i as usize) < len;
        w[l] = amp[i.clamp(0, len as isize - 1) as usize];
    }
    fill(&w, c5);
    let mut out = [0.0; N];
    for l in 0..N {
        let v = if l == N - 1 { x[t.min(len - 1)] } else { prev[l + 1] };
        let rest = M::madd(c5[1][l], x1[l], M::madd(c5[2][l], x2[l], c5[4][l] * y2[l]));
        let yl = M::madd(c5[0][l], v, M::madd(c5[3][l], y1[l], rest));
        if active[l] {
            x2[l] = x1[l];
            x1[l] = v;
            y2[l] = y1[l];
            y1[l] = yl;
            out[l] = yl;
        } else {
            out[l] = prev[l];
        }
    }
    if active[0] {
        y[t + 1 - N] = out[0];
    }
    *prev = out;
}

/// A direct-form-I cascade run as a wavefront: at step t, section k filters sample t - k, so the
/// N sections of one step are independent and run side by side (one SIMD lane each) instead of
/// one after the other. Lane L holds section N - 1 - L, so the amplitudes a lane step needs are
/// the contiguous window amp[t + 1 - N ..= t]. The first and last N - 1 steps of a chunk are
/// masked (lanes outside the chunk keep their state), so every chunk starts and ends with all
/// sections at the same sample, and the per-section state stays the plain DF1 memory.
///
/// `fill(window, c)` writes the coefficients of every lane for its amplitude: b0, b1, b2, -a1, -a2.
#[inline(always)]
fn wave<const N: usize, M: Madd, F: FnMut(&[f64; N], &mut [[f64; N]; 5])>(
    st: &mut [[f64; 4]; N],
    x: &[f64],
    amp: &[f64],
    y: &mut [f64],
    mut fill: F,
) {
    let len = x.len();
    if len == 0 {
        return;
    }
    let (mut x1, mut x2, mut y1, mut y2) = ([0.0; N], [0.0; N], [0.0; N], [0.0; N]);
    for k in 0..N {
        let l = N - 1 - k;
        (x1[l], x2[l], y1[l], y2[l]) = (st[k][0], st[k][1], st[k][2], st[k][3]);
    }
    let mut prev = [0.0; N];
    let mut c5 = [[0.0; N]; 5];
    let steps = len + N - 1;
    let head = (N - 1).min(steps);
    for t in 0..head {
        wave_masked::<N, M, F>(t, x, amp, &mut fill, [&mut x1, &mut x2, &mut y1, &mut y2], &mut prev, &mut c5, y);
    }
    if len > N - 1 {
        for t in (N - 1)..len {
            let w: &[f64; N] = amp[t + 1 - N..=t].try_into().unwrap_or(&[0.0; N]);
            fill(w, &mut c5);
            let mut v = [0.0; N];
            for l in 0..N - 1 {
                v[l] = prev[l + 1];
            }
            v[N - 1] = x[t];
            let mut out = [0.0; N];
            for l in 0..N {
                // v (the neighbour lane's last output, shuffled in) enters last: both recursions,
                // through y1 and through the shuffle, are then two operations per step.
                let rest = M::madd(c5[1][l], x1[l], M::madd(c5[2][l], x2[l], c5[4][l] * y2[l]));
                out[l] = M::madd(c5[0][l], v[l], M::madd(c5[3][l], y1[l], rest));
            }
            x2 = x1;
            x1 = v;
            y2 = y1;
            y1 = out;
            prev = out;
            y[t + 1 - N] = out[0];
        }
    }
    for t in head.max(len)..steps {
        wave_masked::<N, M, F>(t, x, amp, &mut fill, [&mut x1, &mut x2, &mut y1, &mut y2], &mut prev, &mut c5, y);
    }
    for k in 0..N {
        let l = N - 1 - k;
        st[k] = [x1[l], x2[l], y1[l], y2[l]];
    }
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

    /// One sample, under the same floating-point mode as a block (see [`DenormalGuard`]).
    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let _guard = DenormalGuard::new();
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

    /// One sample, under the same floating-point mode as a block (see [`DenormalGuard`]).
    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let _guard = DenormalGuard::new();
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
            let phi = self.schedule.phi(a, &mut self.hint);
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

    /// Every block kernel (wavefront, AVX2, blends, polynomial, generic) against the plain
    /// per-sample path, for 1 to 7 sections, 2 and 3 designs, every interpolation, chunked.
    #[test]
    fn block_kernels_match_the_per_sample_path() {
        let design = |n: usize, r: f64| -> Vec<f64> {
            (0..n)
                .flat_map(|k| {
                    let rk = r - 0.05 * k as f64;
                    vec![0.5 + 0.1 * k as f64, -0.3, 0.1 * r, 1.0, -2.0 * rk * (0.1 + 0.05 * k as f64).cos(), rk * rk]
                })
                .collect()
        };
        let u: Vec<f64> = (0..1500).map(|i| 2.0 * (i as f64 * 0.013).sin() + 0.3 * (i as f64 * 0.71).sin()).collect();
        for n in 1..=7 {
            for m in [2usize, 3] {
                let amps: Vec<f64> = (0..m).map(|j| 0.5 + j as f64).collect();
                let table: Vec<f64> = (0..m).flat_map(|j| design(n, 0.9 - 0.1 * j as f64)).collect();
                for interp in [Interp::Linear, Interp::Step, Interp::Poly { degree: 2 }] {
                    for kind in [EstimatorKind::Instantaneous, EstimatorKind::Reversal { hysteresis: 0.01 }] {
                        let tab = VariableTable::new(&amps, &table, n, interp).unwrap();
                        let est = Estimator::new(kind, 0.5).unwrap();
                        let mut a = VariablePhaser::new(tab.clone(), est.clone(), Structure::DirectForm1);
                        let mut b = VariablePhaser::new(tab, est, Structure::DirectForm1);
                        let ya: Vec<f64> = u.iter().map(|v| a.process(*v)).collect();
                        let mut yb = vec![0.0; u.len()];
                        for (lo, hi) in [(0, 1), (1, 4), (4, 300), (300, 301), (301, 1500)] {
                            b.process_block(&u[lo..hi], &mut yb[lo..hi]);
                        }
                        for i in 0..u.len() {
                            assert!((ya[i] - yb[i]).abs() <= 1e-10 * (1.0 + ya[i].abs()), "n={n} m={m} {interp:?} {i}: {} vs {}", ya[i], yb[i]);
                        }
                        let (sa, sb) = (a.state(), b.state());
                        for (p, q) in sa.to_vec().iter().zip(sb.to_vec()) {
                            assert!((p - q).abs() <= 1e-10 * (1.0 + p.abs()));
                        }
                    }
                }
            }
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
