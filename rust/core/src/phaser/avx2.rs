//! Explicit AVX2 kernels for cascades of up to 4 sections: the wavefront of
//! [`wave`](super::wavefront::wave) with the cascade padded to 4 lanes by identity sections
//! (y = v; they change nothing but the skew, which the masked fill and drain steps undo). Lane l
//! holds padded section 3 - l; a1 and a2 are stored negated. Same arithmetic, lane for lane, as
//! [`run_df1_generic`] with [`Fused`].
//!
//! Every `std::arch` intrinsic of the phasers is here; on x86-64 the kernels run when the CPU has
//! AVX2 and FMA ([`available`]), and the module is left out of a build with the `portable`
//! feature.

use super::table::Interp;
use super::variable::VariablePhaser;
use super::wavefront::run_df1_generic;
use crate::estimator::Madd;

/// Whether this CPU runs the kernels of this module (AVX2 and FMA).
pub(super) fn available() -> bool {
    std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("avx2")
}

/// Multiply-add fused (one rounding, one instruction): the [`Madd`] of the kernels compiled with
/// FMA, so that the portable kernels and the estimator compiled into them use it too.
struct Fused;
impl Madd for Fused {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

/// The direct-form-I block loop of [`VariablePhaser`] with AVX2 and FMA: the explicit kernels
/// below for up to 4 sections and the common interpolations, else the portable kernels compiled
/// with fused multiply-adds.
///
/// # Safety
/// The CPU must have AVX2 and FMA ([`available`]).
#[target_feature(enable = "fma,avx2")]
pub(super) unsafe fn run_df1_fma<const N: usize, const M5: usize>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
    let t = &p.table;
    let m = t.amplitudes.len();
    if N <= 4 && m >= 2 {
        // SAFETY: the CPU has AVX2 and FMA (this function's contract), all that the lane fills
        // and `run` require of their callers; their memory accesses are checked where they are.
        unsafe {
            match t.interp {
                Interp::Linear if m == 2 => {
                    let f = kernels::LinearTwo::new::<N>(t);
                    return kernels::run::<N, _>(p, x, y, &f);
                }
                Interp::Linear | Interp::Step if m <= 16 => {
                    let f = kernels::Blend::new::<N>(t);
                    return kernels::run::<N, _>(p, x, y, &f);
                }
                Interp::Poly { .. } if t.poly_len == 3 => {
                    let f = kernels::PolyQuad::new::<N>(t);
                    return kernels::run::<N, _>(p, x, y, &f);
                }
                _ => {}
            }
        }
    }
    run_df1_generic::<N, M5, Fused>(p, x, y)
}

/// The kernels, a module apart from [`run_df1_fma`], as they were when they were written: the
/// module boundary is also a boundary of the compiler's code-generation units, and the loops
/// are measured as compiled that way (inlined into `run_df1_fma`, they come out differently).
mod kernels {
    use super::Fused;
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
        /// # Safety
        /// The CPU must have AVX2 and FMA.
        #[target_feature(enable = "avx2,fma")]
        pub(super) unsafe fn new<const N: usize>(t: &VariableTable) -> Self {
            let x = &t.amplitudes;
            let m = x.len();
            // SAFETY: the CPU has AVX2 and FMA (this function's contract), all that `lanes` and the
            // broadcasts need.
            unsafe {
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
    }

    impl LaneFill for Blend {
        #[inline(always)]
        unsafe fn fill(&self, w: __m256d) -> [__m256d; 5] {
            // SAFETY: the CPU has AVX2 and FMA (the contract of `fill`); these intrinsics read and
            // write no memory.
            unsafe {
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

    /// The block loop of the explicit kernels: the wavefront of 4 lanes, coefficients from `f`.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "fma,avx2")]
    pub(super) unsafe fn run<const N: usize, F: LaneFill>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64], f: &F) {
        let (mut x1, mut x2, mut y1, mut y2) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4], [0.0f64; 4]);
        for k in 0..N {
            let l = 3 - k;
            (x1[l], x2[l], y1[l], y2[l]) = (p.sections[k][0], p.sections[k][1], p.sections[k][2], p.sections[k][3]);
        }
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
        // SAFETY: the CPU has AVX (this function's contract) and `a` holds the 4 f64 an unaligned
        // load of 32 bytes reads.
        let ld = |a: &[f64; 4]| unsafe { _mm256_loadu_pd(a.as_ptr()) };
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
                    // SAFETY: the CPU has AVX2 and FMA (this function's contract, what `fill` needs),
                    // and 3 <= s < len, so a[s - 3 ..= s] (the 4 values the load reads), xc[s] and
                    // yc[s - 3] are in bounds.
                    unsafe {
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
                }
                // SAFETY: the CPU has AVX (this function's contract) and `a` holds the 4 f64 an
                // unaligned store of 32 bytes writes.
                let st = |v: __m256d, a: &mut [f64; 4]| unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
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
