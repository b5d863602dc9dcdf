//! Explicit AVX2 kernels for cascades of up to 4 sections: the wavefront of
//! [`wave`](super::wavefront::wave) with the cascade padded by identity sections (y = v; they
//! change nothing but the skew, which the masked fill and drain steps undo) to 4 lanes, or to 2
//! for up to 2 sections in the row kernel ([`Lanes`]). Lane l holds padded section L - 1 - l;
//! a1 and a2 are stored negated. Same arithmetic, lane for lane, as [`run_generic`] with
//! [`Fused`], for every section structure ([`FormFma`]).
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

/// The lane vectors of the kernels: 4 lanes of AVX (`__m256d`), or 2 lanes of SSE2 (`__m128d`)
/// for cascades of up to 2 sections, whose padding lanes would be work for nothing (and on CPUs
/// that split 256-bit operations in two, AMD's Zen 1 among them, twice the time). Lane l holds
/// section `L - 1 - l`; the operations are the scalar ones lane by lane, so both widths give the
/// bits of the portable kernels.
pub(crate) trait Lanes: Copy {
    /// # Safety (every method)
    /// The CPU must have AVX2 and FMA (the methods are inlined into the kernels, which have
    /// them); `load` and `store` touch `L` f64 at the pointer.
    unsafe fn splat(v: f64) -> Self;
    unsafe fn load(p: *const f64) -> Self;
    unsafe fn store(self, p: *mut f64);
    unsafe fn add(self, b: Self) -> Self;
    unsafe fn sub(self, b: Self) -> Self;
    unsafe fn mul(self, b: Self) -> Self;
    /// `self * b + c`, one rounding.
    unsafe fn fmadd(self, b: Self, c: Self) -> Self;
    /// Lane 0.
    unsafe fn first(self) -> f64;
    /// `[self[1], .., self[L - 1], x]`: each lane takes the next lane's last output, the last
    /// lane (the first section) the new input.
    unsafe fn shift_in(self, x: f64) -> Self;
}

impl Lanes for __m256d {
    #[inline(always)]
    unsafe fn splat(v: f64) -> Self {
        // SAFETY: the CPU has AVX (the trait's contract); no memory is touched.
        unsafe { _mm256_set1_pd(v) }
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        // SAFETY: p points to 4 readable f64 (the trait's contract); the load is unaligned.
        unsafe { _mm256_loadu_pd(p) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64) {
        // SAFETY: p points to 4 writable f64 (the trait's contract); the store is unaligned.
        unsafe { _mm256_storeu_pd(p, self) }
    }
    #[inline(always)]
    unsafe fn add(self, b: Self) -> Self {
        // SAFETY: the CPU has AVX (the trait's contract); no memory is touched.
        unsafe { _mm256_add_pd(self, b) }
    }
    #[inline(always)]
    unsafe fn sub(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { _mm256_sub_pd(self, b) }
    }
    #[inline(always)]
    unsafe fn mul(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { _mm256_mul_pd(self, b) }
    }
    #[inline(always)]
    unsafe fn fmadd(self, b: Self, c: Self) -> Self {
        // SAFETY: the CPU has FMA (the trait's contract); no memory is touched.
        unsafe { _mm256_fmadd_pd(self, b, c) }
    }
    #[inline(always)]
    unsafe fn first(self) -> f64 {
        // SAFETY: as in `add`.
        unsafe { _mm256_cvtsd_f64(self) }
    }
    #[inline(always)]
    unsafe fn shift_in(self, x: f64) -> Self {
        // SAFETY: the CPU has AVX2 (the trait's contract); no memory is touched.
        unsafe { _mm256_blend_pd::<0b1000>(_mm256_permute4x64_pd::<0b11_11_10_01>(self), _mm256_set1_pd(x)) }
    }
}

impl Lanes for __m128d {
    #[inline(always)]
    unsafe fn splat(v: f64) -> Self {
        // SAFETY: the CPU has SSE2 (the trait's contract); no memory is touched.
        unsafe { _mm_set1_pd(v) }
    }
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        // SAFETY: p points to 2 readable f64 (the trait's contract); the load is unaligned.
        unsafe { _mm_loadu_pd(p) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64) {
        // SAFETY: p points to 2 writable f64 (the trait's contract); the store is unaligned.
        unsafe { _mm_storeu_pd(p, self) }
    }
    #[inline(always)]
    unsafe fn add(self, b: Self) -> Self {
        // SAFETY: the CPU has SSE2 (the trait's contract); no memory is touched.
        unsafe { _mm_add_pd(self, b) }
    }
    #[inline(always)]
    unsafe fn sub(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { _mm_sub_pd(self, b) }
    }
    #[inline(always)]
    unsafe fn mul(self, b: Self) -> Self {
        // SAFETY: as in `add`.
        unsafe { _mm_mul_pd(self, b) }
    }
    #[inline(always)]
    unsafe fn fmadd(self, b: Self, c: Self) -> Self {
        // SAFETY: the CPU has FMA (the trait's contract); no memory is touched.
        unsafe { _mm_fmadd_pd(self, b, c) }
    }
    #[inline(always)]
    unsafe fn first(self) -> f64 {
        // SAFETY: as in `add`.
        unsafe { _mm_cvtsd_f64(self) }
    }
    #[inline(always)]
    unsafe fn shift_in(self, x: f64) -> Self {
        // SAFETY: as in `add`.
        unsafe { _mm_unpackhi_pd(self, _mm_set1_pd(x)) }
    }
}

/// A section structure on all lanes at once: [`Form::step`] with [`Fused`], as vectors (the same
/// operations in the same order, so a lane gives the bits of the scalar step).
pub(crate) trait FormFma: Form {
    /// One step: coefficients `c` (b0, b1, b2, -a1, -a2), input `v`, memory `h` (updated).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA (inlined into the kernels, which run under them).
    unsafe fn vstep<V: Lanes>(c: &[V; 5], v: V, h: &mut [V; 4]) -> V;
}

impl FormFma for Df1 {
    #[inline(always)]
    unsafe fn vstep<V: Lanes>(c: &[V; 5], v: V, h: &mut [V; 4]) -> V {
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); no memory is touched.
        unsafe {
            let [x1, x2, y1, y2] = *h;
            let rest = c[1].fmadd(x1, c[2].fmadd(x2, c[4].mul(y2)));
            let y = c[0].fmadd(v, c[3].fmadd(y1, rest));
            *h = [v, x1, y, y1];
            y
        }
    }
}

impl FormFma for Tdf2 {
    #[inline(always)]
    unsafe fn vstep<V: Lanes>(c: &[V; 5], v: V, h: &mut [V; 4]) -> V {
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); no memory is touched.
        unsafe {
            let y = c[0].fmadd(v, h[0]);
            h[0] = c[3].fmadd(y, c[1].fmadd(v, h[1]));
            h[1] = c[4].fmadd(y, c[2].mul(v));
            y
        }
    }
}

impl FormFma for Df2 {
    #[inline(always)]
    unsafe fn vstep<V: Lanes>(c: &[V; 5], v: V, h: &mut [V; 4]) -> V {
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); no memory is touched.
        unsafe {
            let (w1, w2) = (h[0], h[1]);
            let w = v.add(c[3].fmadd(w1, c[4].mul(w2)));
            h[0] = w;
            h[1] = w1;
            c[0].fmadd(w, c[1].fmadd(w1, c[2].mul(w2)))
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
                // Up to 2 sections: the 2-lane row kernel (one row for m = 2), whatever the
                // estimate.
                Interp::Linear if N <= 2 && m == 2 => return kernels::run_segments::<N, F>(p, x, y),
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
    use super::{FormFma, Fused, Lanes};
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

    /// Lane arrays (L lanes) of design `j` of `rows` (n sections per design), as [`lanes`]
    /// loads them for 4.
    fn lane_rows<const N: usize, const L: usize>(rows: &[[f64; 5]], j: usize, identity: bool) -> [[f64; L]; 5] {
        let mut c = [[0.0f64; L]; 5];
        for l in 0..L {
            let k = L - 1 - l;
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

    /// Load the L-lane memory of the cascade from the sections (padding lanes: zeros).
    fn load_hist<const N: usize, const L: usize>(p: &VariablePhaser) -> [[f64; L]; 4] {
        let mut h = [[0.0f64; L]; 4];
        for k in 0..N {
            for q in 0..4 {
                h[q][L - 1 - k] = p.sections[k][q];
            }
        }
        h
    }

    fn store_hist<const N: usize, const L: usize>(p: &mut VariablePhaser, h: &[[f64; L]; 4]) {
        for k in 0..N {
            for q in 0..4 {
                p.sections[k][q] = h[q][L - 1 - k];
            }
        }
    }

    /// Longer chunks than elsewhere: each chunk pays 6 masked fill/drain steps, and FTZ/DAZ
    /// (always on in this path) already keeps the states out of the subnormal range.
    const LONG: usize = 8 * CHUNK;

    /// The interior steps s (from <= s < to, L - 1 <= from) of a chunk in registers, on L lanes
    /// of `V`: `coeffs(s)` gives the lane coefficients of step s, or None to stop there; memory
    /// and the last outputs go in and out through `hist`, `prev`. Returns the step it stopped at.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA; `V` must hold L lanes; `coeffs` must be safe to call for
    /// L - 1 <= s < len.
    #[inline(always)]
    unsafe fn interior<V: Lanes, const L: usize, F: FormFma, C: FnMut(usize) -> Option<[V; 5]>>(
        xc: &[f64],
        yc: &mut [f64],
        from: usize,
        to: usize,
        hist: &mut [[f64; L]; 4],
        prev: &mut [f64; L],
        mut coeffs: C,
    ) -> usize {
        debug_assert!(L - 1 <= from && to <= xc.len() && to <= yc.len());
        let mut s = from;
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); every load and store
        // touches the L f64 of a [f64; L]; L - 1 <= s < to <= len, so xc[s] and yc[s + 1 - L]
        // are in bounds.
        unsafe {
            let mut h = [V::splat(0.0); 4];
            for q in 0..4 {
                h[q] = V::load(hist[q].as_ptr());
            }
            let mut vprev = V::load(prev.as_ptr());
            while s < to {
                let Some(c) = coeffs(s) else { break };
                // v = [prev1, .., prev(L-1), x[s]]: lane l takes lane l + 1's last output.
                let v = vprev.shift_in(*xc.get_unchecked(s));
                let out = F::vstep(&c, v, &mut h);
                vprev = out;
                *yc.get_unchecked_mut(s + 1 - L) = out.first();
                s += 1;
            }
            for q in 0..4 {
                h[q].store(hist[q].as_mut_ptr());
            }
            vprev.store(prev.as_mut_ptr());
        }
        s
    }

    /// The block loop of the explicit kernels: the wavefront of 4 lanes, coefficients from `f`.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "fma,avx2")]
    pub(super) unsafe fn run<const N: usize, F: FormFma, L: LaneFill>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64], f: &L) {
        let mut hist = load_hist::<N, 4>(p);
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
                    interior::<__m256d, 4, F, _>(xc, yc, 3, len, &mut hist, &mut prev, |s| Some(f.fill(_mm256_loadu_pd(ap.add(s - 3)))));
                }
            }
            for s in head.max(len)..steps {
                wave_masked::<4, Fused, F, _>(s, xc, a, &mut fill, &mut hist, &mut prev, &mut c5, yc);
            }
            hist.iter_mut().flatten().for_each(|v| *v = flush(*v));
        }
        store_hist::<N, 4>(p, &hist);
    }

    /// The lane tables (L lanes) of a linear or step schedule: rows of designs (and slopes,
    /// linear), and the amplitudes where each row holds, `[lower, upper)`.
    struct Rows<'a, const L: usize> {
        t: &'a VariableTable,
        linear: bool,
        d: Vec<[[f64; L]; 5]>,
        s: Vec<[[f64; L]; 5]>,
        lower: Vec<f64>,
        upper: Vec<f64>,
    }

    impl<'a, const L: usize> Rows<'a, L> {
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
                d: (0..m).map(|j| lane_rows::<N, L>(&t.designs, j, true)).collect(),
                s: if linear { (0..m - 1).map(|j| lane_rows::<N, L>(&t.slopes, j, false)).collect() } else { Vec::new() },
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
        fn per_lane(&self, av: &[f64; L], c: &mut [[f64; L]; 5]) {
            for l in 0..L {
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

    /// Linear (any m >= 2) and step (any m >= 2) schedules, the segment found in O(1). The
    /// lanes hold consecutive samples: while their amplitudes share a row, the coefficients are
    /// one multiply-add per vector from that row's lane tables, read-only for the run (an
    /// amplitude estimate changes row rarely); a step whose window spans a change takes each
    /// lane's own row. Both give, lane for lane, the bits of the portable kernel's per-lane
    /// evaluation. Cascades of up to 2 sections run on 2 lanes, longer ones on 4.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "fma,avx2")]
    pub(super) unsafe fn run_segments<const N: usize, F: FormFma>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
        let linear = p.table.interp == Interp::Linear;
        // SAFETY: the CPU has AVX2 and FMA (this function's contract); __m128d holds 2 lanes,
        // __m256d 4.
        unsafe {
            match (N <= 2, linear) {
                (true, true) => run_rows::<N, __m128d, 2, F, true>(p, x, y),
                (true, false) => run_rows::<N, __m128d, 2, F, false>(p, x, y),
                (false, true) => run_rows::<N, __m256d, 4, F, true>(p, x, y),
                (false, false) => run_rows::<N, __m256d, 4, F, false>(p, x, y),
            }
        }
    }

    /// [`run_segments`] on L lanes of `V` for a linear (`LINEAR`) or step schedule: a const, so
    /// that the run's loop carries no test of it and its tables stay loop invariants.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA; `V` must hold L lanes, and N <= L.
    #[target_feature(enable = "fma,avx2")]
    unsafe fn run_rows<const N: usize, V: Lanes, const L: usize, F: FormFma, const LINEAR: bool>(
        p: &mut VariablePhaser,
        x: &[f64],
        y: &mut [f64],
    ) {
        debug_assert!(N <= L);
        let t = &p.table;
        let xs = &t.amplitudes[..];
        let m = xs.len();
        debug_assert!(m >= 2 && LINEAR == (t.interp == Interp::Linear));
        let rows = Rows::<L>::new::<N>(t);
        let (lo, hi) = (xs[0], xs[m - 1]);
        // Amplitudes clamped as `clamp` does it lane by lane (max then min, x86's operand
        // order). The chunk's are clamped once, in place, before the runs read them; the
        // masked fill and drain steps clamp what they pass (idempotent on clamped values).
        let clamp1 = |v: f64| {
            let w = if v > lo { v } else { lo };
            if w < hi {
                w
            } else {
                hi
            }
        };
        let mut fill = |w: &[f64; L], c: &mut [[f64; L]; 5]| rows.per_lane(&w.map(clamp1), c);
        let mut hist = load_hist::<N, L>(p);
        let mut amp = [0.0; LONG];
        let mut prev = [0.0f64; L];
        let mut c5 = [[0.0f64; L]; 5];
        let lag = L - 1;
        for (xc, yc) in x.chunks(LONG).zip(y.chunks_mut(LONG)) {
            let len = xc.len();
            let a = &mut amp[..len];
            p.estimator.update_block_with::<Fused>(xc, a);
            for v in a.iter_mut() {
                *v = clamp1(*v);
            }
            let steps = len + lag;
            let head = lag.min(steps);
            for s in 0..head {
                wave_masked::<L, Fused, F, _>(s, xc, a, &mut fill, &mut hist, &mut prev, &mut c5, yc);
            }
            let ap = a.as_ptr();
            let mut s = lag;
            while s < len {
                // A run in the row of the newest lane: the steps whose lanes all hold
                // amplitudes of that row, found by a scalar scan before the run, so that the
                // run's loop does no test (with the tests and the row switch in the loop, the
                // compiler kept the cascade's memory on the stack: about 4 cycles a step).
                let j = rows.row(a[s]);
                let (lower, upper) = (rows.lower[j], rows.upper[j]);
                let inside = |v: f64| v >= lower && v < upper;
                let end = if a[s - lag..s].iter().all(|v| inside(*v)) {
                    let mut e = s + 1;
                    while e < len && inside(a[e]) {
                        e += 1;
                    }
                    e
                } else {
                    s
                };
                let (d, sv) = (&rows.d[j], if LINEAR { &rows.s[j] } else { &rows.d[j] });
                // SAFETY: the CPU has AVX2 and FMA (this function's contract, what `interior`
                // needs); each load reads the L f64 of a [f64; L]; for lag <= s < len,
                // a[s - lag ..= s] (what the closures' loads read) is in bounds.
                unsafe {
                    if end > s {
                        let mut vd = [V::splat(0.0); 5];
                        let mut vs = [V::splat(0.0); 5];
                        for q in 0..5 {
                            vd[q] = V::load(d[q].as_ptr());
                            vs[q] = V::load(sv[q].as_ptr());
                        }
                        let vlower = V::splat(lower);
                        s = interior::<V, L, F, _>(xc, yc, s, end, &mut hist, &mut prev, |s| {
                            if !LINEAR {
                                return Some(vd);
                            }
                            let dx = V::load(ap.add(s - lag)).sub(vlower);
                            let mut c = [V::splat(0.0); 5];
                            for q in 0..5 {
                                c[q] = dx.fmadd(vs[q], vd[q]);
                            }
                            Some(c)
                        });
                    }
                    if s < len && end < len {
                        // The window spans a change of row: each lane from its own.
                        s = interior::<V, L, F, _>(xc, yc, s, s + 1, &mut hist, &mut prev, |s| {
                            let mut cl = [[0.0f64; L]; 5];
                            rows.per_lane(&*(ap.add(s - lag) as *const [f64; L]), &mut cl);
                            let mut c = [V::splat(0.0); 5];
                            for q in 0..5 {
                                c[q] = V::load(cl[q].as_ptr());
                            }
                            Some(c)
                        });
                    }
                }
            }
            for s in head.max(len)..steps {
                wave_masked::<L, Fused, F, _>(s, xc, a, &mut fill, &mut hist, &mut prev, &mut c5, yc);
            }
            hist.iter_mut().flatten().for_each(|v| *v = flush(*v));
        }
        store_hist::<N, L>(p, &hist);
    }
}
