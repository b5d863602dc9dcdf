//! Explicit AVX2 kernels for cascades of up to 4 sections: the wavefront of
//! [`wave`](super::wavefront::wave) with the cascade padded to 4 lanes by identity sections
//! (y = v; they change nothing but the skew, which the masked fill and drain steps undo). Lane l
//! holds padded section 3 - l; a1 and a2 are stored negated. Same arithmetic, lane for lane, as
//! [`run_generic`] with [`Fused`], for every section structure ([`FormFma`]).
//!
//! Every `std::arch` intrinsic of the phasers is here; on x86-64 the kernels run when the CPU has
//! AVX2 and FMA ([`available`]), and the module is left out of a build with the `portable`
//! feature.

use super::table::Interp;
use super::variable::VariablePhaser;
use super::wavefront::{run_generic, Df1, Df2, Form, Tdf2};
use crate::estimator::{EstimatorKind, Madd};
use std::arch::x86_64::*;

/// Whether this CPU runs the kernels of this module (AVX2 and FMA).
pub(super) fn available() -> bool {
    std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2")
}

/// Multiply-add fused (one rounding, one instruction): the [`Madd`] of the kernels compiled with
/// FMA, so that the portable kernels and the estimator compiled into them use it too.
pub(super) struct Fused;
impl Madd for Fused {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

/// A section structure on 4 lanes at once: [`Form::step`] with [`Fused`], as vectors (the same
/// operations in the same order, so a lane gives the bits of the scalar step).
pub(crate) trait FormFma: Form {
    /// One step: coefficients `c` (b0, b1, b2, -a1, -a2), input `v`, memory `h` (updated).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA (inlined into the kernels, which run under them).
    unsafe fn vstep(c: &[__m256d; 5], v: __m256d, h: &mut [__m256d; 4]) -> __m256d;
}

impl FormFma for Df1 {
    #[inline(always)]
    unsafe fn vstep(c: &[__m256d; 5], v: __m256d, h: &mut [__m256d; 4]) -> __m256d {
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); no memory is touched.
        unsafe {
            let [x1, x2, y1, y2] = *h;
            let rest = _mm256_fmadd_pd(c[1], x1, _mm256_fmadd_pd(c[2], x2, _mm256_mul_pd(c[4], y2)));
            let y = _mm256_fmadd_pd(c[0], v, _mm256_fmadd_pd(c[3], y1, rest));
            *h = [v, x1, y, y1];
            y
        }
    }
}

impl FormFma for Tdf2 {
    #[inline(always)]
    unsafe fn vstep(c: &[__m256d; 5], v: __m256d, h: &mut [__m256d; 4]) -> __m256d {
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); no memory is touched.
        unsafe {
            let y = _mm256_fmadd_pd(c[0], v, h[0]);
            h[0] = _mm256_fmadd_pd(c[3], y, _mm256_fmadd_pd(c[1], v, h[1]));
            h[1] = _mm256_fmadd_pd(c[4], y, _mm256_mul_pd(c[2], v));
            y
        }
    }
}

impl FormFma for Df2 {
    #[inline(always)]
    unsafe fn vstep(c: &[__m256d; 5], v: __m256d, h: &mut [__m256d; 4]) -> __m256d {
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); no memory is touched.
        unsafe {
            let (w1, w2) = (h[0], h[1]);
            let w = _mm256_add_pd(v, _mm256_fmadd_pd(c[3], w1, _mm256_mul_pd(c[4], w2)));
            h[0] = w;
            h[1] = w1;
            _mm256_fmadd_pd(c[0], w, _mm256_fmadd_pd(c[1], w1, _mm256_mul_pd(c[2], w2)))
        }
    }
}

/// The block loop of [`VariablePhaser`] with AVX2 and FMA: the explicit kernels below for up to
/// 4 sections and the common interpolations, else the portable kernels compiled with fused
/// multiply-adds.
///
/// # Safety
/// The CPU must have AVX2 and FMA ([`available`]).
#[target_feature(enable = "fma,avx2")]
pub(super) unsafe fn run_fma<const N: usize, F: FormFma>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
    let t = &p.table;
    let m = t.amplitudes.len();
    if N <= 4 && m >= 2 {
        // SAFETY: the CPU has AVX2 and FMA (this function's contract), all that the lane fills
        // and the kernels require of their callers; their memory accesses are checked where
        // they are.
        unsafe {
            match t.interp {
                Interp::Linear if m == 2 => {
                    let f = kernels::LinearTwo::new::<N>(t);
                    return kernels::run::<N, F, _>(p, x, y, &f);
                }
                // The instantaneous estimate |u| changes segment nearly every few samples: there
                // each lane's own row (the portable kernel, fused) beats runs that keep breaking.
                Interp::Linear | Interp::Step if p.estimator.kind() != EstimatorKind::Instantaneous => {
                    return kernels::run_segments::<N, F>(p, x, y)
                }
                Interp::Poly { .. } if t.poly_len == 3 => {
                    let f = kernels::PolyQuad::new::<N>(t);
                    return kernels::run::<N, F, _>(p, x, y, &f);
                }
                _ => {}
            }
        }
    }
    run_generic::<N, Fused, F>(p, x, y)
}

/// The kernels, a module apart from [`run_df1_fma`], as they were when they were written: the
/// module boundary is also a boundary of the compiler's code-generation units, and the loops
/// are measured as compiled that way (inlined into `run_df1_fma`, they come out differently).
mod kernels {
    use super::{FormFma, Fused};
    use crate::denormal::{flush, CHUNK};
    use crate::phaser::table::{Interp, VariableTable};
    use crate::phaser::variable::VariablePhaser;
    use crate::phaser::wavefront::wave_masked;
    use std::arch::x86_64::*;

    /// Coefficients of the 4 lanes at the amplitudes `w` (one per lane, not clamped).
    pub(super) trait LaneFill {
        /// # Safety
        /// The CPU must have AVX2 and FMA (the fills are inlined into [`run`], which has them).
        unsafe fn fill(&self, w: __m256d) -> [__m256d; 5];
    }

    /// Lane vectors of design `j` of `rows` (n sections per design); padding lanes get the
    /// identity (b0 = 1) when `identity`, zeros otherwise (for slopes).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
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
            // SAFETY: c[m] holds 4 f64, the 32 bytes the (unaligned) load reads.
            v[m] = unsafe { _mm256_loadu_pd(c[m].as_ptr()) };
        }
        v
    }

    /// `w` clamped to [lo, hi], lane by lane.
    ///
    /// # Safety
    /// The CPU must have AVX (inlined into the fills, which run under AVX2 and FMA).
    #[inline(always)]
    unsafe fn clamp(w: __m256d, lo: __m256d, hi: __m256d) -> __m256d {
        // SAFETY: the CPU has AVX (this function's contract); min and max read no memory.
        unsafe { _mm256_min_pd(_mm256_max_pd(w, lo), hi) }
    }

    pub(super) struct LinearTwo {
        d: [__m256d; 5],
        s: [__m256d; 5],
        lo: __m256d,
        hi: __m256d,
    }

    impl LinearTwo {
        /// # Safety
        /// The CPU must have AVX2 and FMA.
        #[target_feature(enable = "avx2,fma")]
        pub(super) unsafe fn new<const N: usize>(t: &VariableTable) -> Self {
            let x = &t.amplitudes;
            // SAFETY: the CPU has AVX2 and FMA (this function's contract), all that `lanes` needs.
            unsafe {
                LinearTwo {
                    d: lanes::<N>(&t.designs, 0, true),
                    s: lanes::<N>(&t.slopes, 0, false),
                    lo: _mm256_set1_pd(x[0]),
                    hi: _mm256_set1_pd(x[1]),
                }
            }
        }
    }

    impl LaneFill for LinearTwo {
        #[inline(always)]
        unsafe fn fill(&self, w: __m256d) -> [__m256d; 5] {
            // SAFETY: the CPU has AVX2 and FMA (the contract of `fill`); these intrinsics read and
            // write no memory.
            unsafe {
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
    }

    pub(super) struct PolyQuad {
        p: [[__m256d; 5]; 3],
        c0: __m256d,
        inv: __m256d,
        lo: __m256d,
        hi: __m256d,
    }

    impl PolyQuad {
        /// # Safety
        /// The CPU must have AVX2 and FMA.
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
                            // SAFETY: p[q][m] holds 4 f64, the 32 bytes the (unaligned) load reads.
                            v[q][m] = unsafe { _mm256_loadu_pd(p[q][m].as_ptr()) };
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
            // SAFETY: the CPU has AVX2 and FMA (the contract of `fill`); these intrinsics read and
            // write no memory.
            unsafe {
                let tt = _mm256_mul_pd(_mm256_sub_pd(clamp(w, self.lo, self.hi), self.c0), self.inv);
                let mut c = [_mm256_setzero_pd(); 5];
                for m in 0..5 {
                    c[m] = _mm256_fmadd_pd(_mm256_fmadd_pd(self.p[0][m], tt, self.p[1][m]), tt, self.p[2][m]);
                }
                c
            }
        }
    }

    /// Lane arrays of design `j` of `rows` (n sections per design), as [`lanes`] loads them.
    fn lane_rows<const N: usize>(rows: &[[f64; 5]], j: usize, identity: bool) -> [[f64; 4]; 5] {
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
        c
    }

    /// Load the 4-lane memory of the cascade from the sections (padding lanes: zeros).
    fn load_hist<const N: usize>(p: &VariablePhaser) -> [[f64; 4]; 4] {
        let mut h = [[0.0f64; 4]; 4];
        for k in 0..N {
            for q in 0..4 {
                h[q][3 - k] = p.sections[k][q];
            }
        }
        h
    }

    fn store_hist<const N: usize>(p: &mut VariablePhaser, h: &[[f64; 4]; 4]) {
        for k in 0..N {
            for q in 0..4 {
                p.sections[k][q] = h[q][3 - k];
            }
        }
    }

    /// Longer chunks than elsewhere: each chunk pays 6 masked fill/drain steps, and FTZ/DAZ
    /// (always on in this path) already keeps the states out of the subnormal range.
    const LONG: usize = 8 * CHUNK;

    /// The interior steps s (from <= s < to, 3 <= from) of a chunk in registers: `coeffs(s)`
    /// gives the lane coefficients of step s, or None to stop there; memory and the last outputs
    /// go in and out through `hist`, `prev`. Returns the step it stopped at.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA; `coeffs` must be safe to call for 3 <= s < len.
    #[inline(always)]
    unsafe fn interior<F: FormFma, C: FnMut(usize) -> Option<[__m256d; 5]>>(
        xc: &[f64],
        yc: &mut [f64],
        from: usize,
        to: usize,
        hist: &mut [[f64; 4]; 4],
        prev: &mut [f64; 4],
        mut coeffs: C,
    ) -> usize {
        debug_assert!(3 <= from && to <= xc.len() && to <= yc.len());
        let mut s = from;
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); every load and store
        // touches 4 f64 of a [f64; 4]; 3 <= s < to <= len, so xc[s] and yc[s - 3] are in bounds.
        unsafe {
            let mut h = [_mm256_setzero_pd(); 4];
            for q in 0..4 {
                h[q] = _mm256_loadu_pd(hist[q].as_ptr());
            }
            let mut vprev = _mm256_loadu_pd(prev.as_ptr());
            while s < to {
                let Some(c) = coeffs(s) else { break };
                // v = [prev1, prev2, prev3, x[s]]: lane l takes lane l + 1's last output.
                let shifted = _mm256_permute4x64_pd::<0b11_11_10_01>(vprev);
                let v = _mm256_blend_pd::<0b1000>(shifted, _mm256_set1_pd(*xc.get_unchecked(s)));
                let out = F::vstep(&c, v, &mut h);
                vprev = out;
                *yc.get_unchecked_mut(s - 3) = _mm256_cvtsd_f64(out);
                s += 1;
            }
            for q in 0..4 {
                _mm256_storeu_pd(hist[q].as_mut_ptr(), h[q]);
            }
            _mm256_storeu_pd(prev.as_mut_ptr(), vprev);
        }
        s
    }

    /// The block loop of the explicit kernels: the wavefront of 4 lanes, coefficients from `f`.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "fma,avx2")]
    pub(super) unsafe fn run<const N: usize, F: FormFma, L: LaneFill>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64], f: &L) {
        let mut hist = load_hist::<N>(p);
        // The masked fill/drain steps take the coefficients as arrays.
        let mut fill = |w: &[f64; 4], c: &mut [[f64; 4]; 5]| {
            // SAFETY: the CPU has AVX2 and FMA (this function's contract, what `fill` needs); `w`
            // and each c[m] hold the 4 f64 an unaligned load or store of 32 bytes touches.
            unsafe {
                let v = f.fill(_mm256_loadu_pd(w.as_ptr()));
                for m in 0..5 {
                    _mm256_storeu_pd(c[m].as_mut_ptr(), v[m]);
                }
            }
        };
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
                wave_masked::<4, Fused, F, _>(s, xc, a, &mut fill, &mut hist, &mut prev, &mut c5, yc);
            }
            if len > 3 {
                // SAFETY: the CPU has AVX2 and FMA (this function's contract, what `fill` and
                // `interior` need); for 3 <= s < len, a[s - 3 ..= s] (the 4 values the load
                // reads) is in bounds.
                unsafe {
                    let ap = a.as_ptr();
                    interior::<F, _>(xc, yc, 3, len, &mut hist, &mut prev, |s| Some(f.fill(_mm256_loadu_pd(ap.add(s - 3)))));
                }
            }
            for s in head.max(len)..steps {
                wave_masked::<4, Fused, F, _>(s, xc, a, &mut fill, &mut hist, &mut prev, &mut c5, yc);
            }
            hist.iter_mut().flatten().for_each(|v| *v = flush(*v));
        }
        store_hist::<N>(p, &hist);
    }

    /// The lane tables of a linear or step schedule: rows of designs (and slopes, linear), and
    /// the amplitudes where each row holds, `[lower, upper)`.
    struct Rows<'a> {
        t: &'a VariableTable,
        linear: bool,
        d: Vec<[[f64; 4]; 5]>,
        s: Vec<[[f64; 4]; 5]>,
        lower: Vec<f64>,
        upper: Vec<f64>,
    }

    impl<'a> Rows<'a> {
        fn new<const N: usize>(t: &'a VariableTable) -> Self {
            let xs = &t.amplitudes;
            let m = xs.len();
            let linear = t.interp == Interp::Linear;
            // Linear: segments 0 ..= m - 2, the last one closed at x_m. Step: designs 0 ..= m - 1,
            // the last one at x_m alone.
            let rows = if linear { m - 1 } else { m };
            let upper = (0..rows).map(|j| if j + 1 < rows { xs[j + 1] } else { f64::INFINITY }).collect();
            Rows {
                t,
                linear,
                d: (0..m).map(|j| lane_rows::<N>(&t.designs, j, true)).collect(),
                s: if linear { (0..m - 1).map(|j| lane_rows::<N>(&t.slopes, j, false)).collect() } else { Vec::new() },
                lower: xs[..rows].to_vec(),
                upper,
            }
        }

        /// The row of a clamped amplitude: its segment, or (step) its design.
        #[inline(always)]
        fn row(&self, av: f64) -> usize {
            let j = self.t.segment(av);
            if self.linear {
                j
            } else {
                j + (av >= self.t.amplitudes[self.t.amplitudes.len() - 1]) as usize
            }
        }

        /// Lanes at clamped amplitudes av, each from its own row.
        #[inline(always)]
        fn per_lane(&self, av: &[f64; 4], c: &mut [[f64; 4]; 5]) {
            for l in 0..4 {
                let j = self.row(av[l]);
                let d = &self.d[j];
                if self.linear {
                    let (sl, dx) = (&self.s[j], av[l] - self.lower[j]);
                    for q in 0..5 {
                        c[q][l] = dx.mul_add(sl[q][l], d[q][l]);
                    }
                } else {
                    for q in 0..5 {
                        c[q][l] = d[q][l];
                    }
                }
            }
        }
    }

    /// Linear (any m >= 3) and step (any m >= 2) schedules, the segment found in O(1). The 4
    /// lanes hold 4 consecutive samples: while their amplitudes share a segment (two compares
    /// per step tell), the coefficients are one multiply-add per vector from that segment's
    /// lane tables, kept in registers for the run (an amplitude estimate changes segment
    /// rarely); across a change, each lane takes its own segment's row. Both give, lane for
    /// lane, the bits of the portable kernel's per-lane evaluation.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "fma,avx2")]
    pub(super) unsafe fn run_segments<const N: usize, F: FormFma>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
        let t = &p.table;
        let xs = &t.amplitudes[..];
        let m = xs.len();
        debug_assert!(m >= 2 && matches!(t.interp, Interp::Linear | Interp::Step));
        let rows = Rows::new::<N>(t);
        let (vlo, vhi) = (_mm256_set1_pd(xs[0]), _mm256_set1_pd(xs[m - 1]));
        let clamp4 = |w: &[f64; 4]| -> [f64; 4] {
            let mut av = [0.0f64; 4];
            // SAFETY: the CPU has AVX2 and FMA (this function's contract); the load and the store
            // touch the 4 f64 of a [f64; 4].
            unsafe { _mm256_storeu_pd(av.as_mut_ptr(), clamp(_mm256_loadu_pd(w.as_ptr()), vlo, vhi)) };
            av
        };
        let mut fill = |w: &[f64; 4], c: &mut [[f64; 4]; 5]| rows.per_lane(&clamp4(w), c);
        let mut hist = load_hist::<N>(p);
        let mut amp = [0.0; LONG];
        let mut prev = [0.0f64; 4];
        let mut c5 = [[0.0f64; 4]; 5];
        for (xc, yc) in x.chunks(LONG).zip(y.chunks_mut(LONG)) {
            let len = xc.len();
            let a = &mut amp[..len];
            p.estimator.update_block_with::<Fused>(xc, a);
            let steps = len + 3;
            let head = 3.min(steps);
            for s in 0..head {
                wave_masked::<4, Fused, F, _>(s, xc, a, &mut fill, &mut hist, &mut prev, &mut c5, yc);
            }
            if len > 3 {
                // SAFETY: the CPU has AVX2 and FMA (this function's contract, what `interior`
                // needs); for 3 <= s < len, a[s - 3 ..= s] is in bounds; the other loads and
                // stores touch the 4 f64 of a [f64; 4].
                unsafe {
                    let ap = a.as_ptr();
                    let linear = rows.linear;
                    // The row of the current run and its lane tables (registers while it lasts).
                    let load_row = |j: usize| {
                        let (d, sv) = (&rows.d[j], if linear { rows.s[j] } else { [[0.0; 4]; 5] });
                        let mut vd = [_mm256_setzero_pd(); 5];
                        let mut vs = [_mm256_setzero_pd(); 5];
                        for q in 0..5 {
                            vd[q] = _mm256_loadu_pd(d[q].as_ptr());
                            vs[q] = _mm256_loadu_pd(sv[q].as_ptr());
                        }
                        (vd, vs, _mm256_set1_pd(rows.lower[j]), _mm256_set1_pd(rows.upper[j]))
                    };
                    let (mut vd, mut vs, mut lower, mut upper) = load_row(rows.row(clamp4(&[a[3]; 4])[0]));
                    interior::<F, _>(xc, yc, 3, len, &mut hist, &mut prev, |s| {
                        let av = clamp(_mm256_loadu_pd(ap.add(s - 3)), vlo, vhi);
                        let inside = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(av, lower), _mm256_cmp_pd::<_CMP_LT_OQ>(av, upper));
                        let eval = |vd: &[__m256d; 5], vs: &[__m256d; 5], lower: __m256d| {
                            if linear {
                                let dx = _mm256_sub_pd(av, lower);
                                let mut c = [_mm256_setzero_pd(); 5];
                                for q in 0..5 {
                                    c[q] = _mm256_fmadd_pd(dx, vs[q], vd[q]);
                                }
                                c
                            } else {
                                *vd
                            }
                        };
                        if _mm256_movemask_pd(inside) == 0b1111 {
                            // All 4 lanes in the run's row.
                            return Some(eval(&vd, &vs, lower));
                        }
                        // The window spans a change of row. The newest lane's row is the next
                        // run's candidate; lanes in neither row (rare) take their own.
                        let mut w = [0.0f64; 4];
                        _mm256_storeu_pd(w.as_mut_ptr(), av);
                        let old = eval(&vd, &vs, lower);
                        (vd, vs, lower, upper) = load_row(rows.row(w[3]));
                        let inside_new = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(av, lower), _mm256_cmp_pd::<_CMP_LT_OQ>(av, upper));
                        let mut c = eval(&vd, &vs, lower);
                        if _mm256_movemask_pd(_mm256_or_pd(inside, inside_new)) == 0b1111 {
                            for q in 0..5 {
                                c[q] = _mm256_blendv_pd(old[q], c[q], inside_new);
                            }
                        } else {
                            let mut cl = [[0.0f64; 4]; 5];
                            rows.per_lane(&w, &mut cl);
                            for q in 0..5 {
                                c[q] = _mm256_loadu_pd(cl[q].as_ptr());
                            }
                        }
                        Some(c)
                    });
                }
            }
            for s in head.max(len)..steps {
                wave_masked::<4, Fused, F, _>(s, xc, a, &mut fill, &mut hist, &mut prev, &mut c5, yc);
            }
            hist.iter_mut().flatten().for_each(|v| *v = flush(*v));
        }
        store_hist::<N>(p, &hist);
    }
}
