//! The portable block kernels of the variable phaser (every section structure): the sections of
//! the cascade run side by side as lanes of a wavefront, the coefficients filled per lane by the
//! interpolation of the table. Generic over [`Madd`], so the AVX2 build (avx2.rs) compiles the
//! same code with fused multiply-adds.

use super::table::Interp;
use super::variable::VariablePhaser;
use crate::denormal::{flush, CHUNK};
use crate::estimator::Madd;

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

/// A section structure, lane by lane: one step of a section with coefficients `c` (b0, b1, b2,
/// -a1, -a2) on input `v` with memory `h` (the four values of [`VariableState`]'s section), the
/// output and the new memory. The AVX2 kernels (avx2.rs) compute the same operations on vectors.
///
/// [`VariableState`]: super::variable::VariableState
pub(super) trait Form {
    fn step<M: Madd>(c: [f64; 5], v: f64, h: [f64; 4]) -> (f64, [f64; 4]);
}

/// Direct form I, memory (x1, x2, y1, y2). The input v (the neighbour lane's last output in the
/// wavefront) enters last: both recursions, through y1 and through the shuffle, are then two
/// operations per step.
pub(super) struct Df1;
impl Form for Df1 {
    #[inline(always)]
    fn step<M: Madd>(c: [f64; 5], v: f64, h: [f64; 4]) -> (f64, [f64; 4]) {
        let [x1, x2, y1, y2] = h;
        let rest = M::madd(c[1], x1, M::madd(c[2], x2, c[4] * y2));
        let y = M::madd(c[0], v, M::madd(c[3], y1, rest));
        (y, [v, x1, y, y1])
    }
}

/// Transposed direct form II, memory (z0, z1, 0, 0): y = b0 v + z0, z0 <- b1 v - a1 y + z1,
/// z1 <- b2 v - a2 y.
pub(super) struct Tdf2;
impl Form for Tdf2 {
    #[inline(always)]
    fn step<M: Madd>(c: [f64; 5], v: f64, h: [f64; 4]) -> (f64, [f64; 4]) {
        let [z0, z1, _, _] = h;
        let y = M::madd(c[0], v, z0);
        (y, [M::madd(c[3], y, M::madd(c[1], v, z1)), M::madd(c[4], y, c[2] * v), 0.0, 0.0])
    }
}

/// Direct form II, memory (w1, w2, 0, 0): w = v - a1 w1 - a2 w2, y = b0 w + b1 w1 + b2 w2; v
/// enters by one addition, so the shuffle path is an addition and one multiply-add per step.
pub(super) struct Df2;
impl Form for Df2 {
    #[inline(always)]
    fn step<M: Madd>(c: [f64; 5], v: f64, h: [f64; 4]) -> (f64, [f64; 4]) {
        let [w1, w2, _, _] = h;
        let w = v + M::madd(c[3], w1, c[4] * w2);
        (M::madd(c[0], w, M::madd(c[1], w1, c[2] * w2)), [w, w1, 0.0, 0.0])
    }
}

/// The coefficients of every lane: [coefficient][lane].
type LaneRow<const N: usize> = [[f64; N]; 5];

/// Lane tables of design (or slope) row j: lane L holds section N - 1 - L; a1 and a2 negated.
#[inline(always)]
fn lane_table<const N: usize>(j: usize, v: &[[f64; 5]]) -> [[f64; N]; 5] {
    let mut c = [[0.0; N]; 5];
    for l in 0..N {
        let q = v[j * N + (N - 1 - l)];
        for m in 0..5 {
            c[m][l] = if m >= 3 { -q[m] } else { q[m] };
        }
    }
    c
}

/// The block loop of the variable phaser for structure `F`: per chunk, the estimator pass, then
/// the sections in a wavefront (see [`wave`]); tiny states flushed per chunk. The segment of
/// every lane's amplitude (linear and step schedules) is found in O(1) (segment.rs).
#[inline(always)]
pub(super) fn run_generic<const N: usize, M: Madd, F: Form>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
    let mut st = [[0.0; 4]; N];
    st.copy_from_slice(&p.sections);
    let mut amp = [0.0; CHUNK];
    let t = &p.table;
    let xs = &t.amplitudes[..];
    let m = xs.len();
    let (lo, hi) = (xs[0], xs[m - 1]);
    let two = t.interp == Interp::Linear && m == 2;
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
    let (d0, s0) = if two { (lane_table::<N>(0, &t.designs), lane_table::<N>(0, &t.slopes)) } else { ([[0.0; N]; 5], [[0.0; N]; 5]) };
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
    let linear = t.interp == Interp::Linear && m > 2;
    let step = t.interp == Interp::Step && m >= 2;
    let (lanes_d, lanes_s): (Vec<LaneRow<N>>, Vec<LaneRow<N>>) = if linear || step {
        (
            (0..m).map(|j| lane_table::<N>(j, &t.designs)).collect(),
            (0..m - 1).map(|j| lane_table::<N>(j, &t.slopes)).collect(),
        )
    } else {
        (Vec::new(), Vec::new())
    };
    for (xc, yc) in x.chunks(CHUNK).zip(y.chunks_mut(CHUNK)) {
        let a = &mut amp[..xc.len()];
        p.estimator.update_block_with::<M>(xc, a);
        if two {
            wave::<N, M, F, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                for l in 0..N {
                    let dx = clamp_fast(w[l], lo, hi) - lo;
                    for m in 0..5 {
                        c[m][l] = M::madd(dx, s0[m][l], d0[m][l]);
                    }
                }
            });
        } else if quadratic {
            wave::<N, M, F, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                for l in 0..N {
                    let tt = (clamp_fast(w[l], lo, hi) - c0) * inv_scale;
                    for m in 0..5 {
                        c[m][l] = M::madd(M::madd(poly[0][m][l], tt, poly[1][m][l]), tt, poly[2][m][l]);
                    }
                }
            });
        } else if polyn {
            wave::<N, M, F, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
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
        } else if linear || step {
            // Each lane's segment in O(1), then its row of the lane tables.
            wave::<N, M, F, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                for l in 0..N {
                    let av = clamp_fast(w[l], lo, hi);
                    let j = t.segment(av);
                    if linear {
                        let (d, sl, xj) = (&lanes_d[j], &lanes_s[j], xs[j]);
                        for q in 0..5 {
                            c[q][l] = M::madd(av - xj, sl[q][l], d[q][l]);
                        }
                    } else {
                        // Step: the top design once a reaches x_m.
                        let d = &lanes_d[j + (av >= hi) as usize];
                        for q in 0..5 {
                            c[q][l] = d[q][l];
                        }
                    }
                }
            });
        } else {
            let mut full = [[0.0; 5]; N];
            wave::<N, M, F, _>(&mut st, xc, a, yc, #[inline(always)] |w, c| {
                for l in 0..N {
                    let k = N - 1 - l;
                    t.eval(w[l], &mut full);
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
    p.sections.copy_from_slice(&st);
}

/// One fill or drain step of [`wave`]: lane l handles sample i = t + l + 1 - N when 0 <= i < len;
/// the other lanes compute but keep their state.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn wave_masked<const N: usize, M: Madd, F: Form, G: FnMut(&[f64; N], &mut [[f64; N]; 5])>(
    t: usize,
    x: &[f64],
    amp: &[f64],
    fill: &mut G,
    hist: &mut [[f64; N]; 4],
    prev: &mut [f64; N],
    c5: &mut [[f64; N]; 5],
    y: &mut [f64],
) {
    let len = x.len();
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
        let h = [hist[0][l], hist[1][l], hist[2][l], hist[3][l]];
        let (yl, hn) = F::step::<M>([c5[0][l], c5[1][l], c5[2][l], c5[3][l], c5[4][l]], v, h);
        if active[l] {
            for q in 0..4 {
                hist[q][l] = hn[q];
            }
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

/// A cascade run as a wavefront: at step t, section k filters sample t - k, so the N sections of
/// one step are independent and run side by side (one SIMD lane each) instead of one after the
/// other. Lane L holds section N - 1 - L, so the amplitudes a lane step needs are the contiguous
/// window amp[t + 1 - N ..= t]. The first and last N - 1 steps of a chunk are masked (lanes
/// outside the chunk keep their state), so every chunk starts and ends with all sections at the
/// same sample, and the per-section state stays the plain memory of the structure `F`.
///
/// `fill(window, c)` writes the coefficients of every lane for its amplitude: b0, b1, b2, -a1, -a2.
#[inline(always)]
fn wave<const N: usize, M: Madd, F: Form, G: FnMut(&[f64; N], &mut [[f64; N]; 5])>(
    st: &mut [[f64; 4]; N],
    x: &[f64],
    amp: &[f64],
    y: &mut [f64],
    mut fill: G,
) {
    let len = x.len();
    if len == 0 {
        return;
    }
    let mut hist = [[0.0; N]; 4];
    for k in 0..N {
        let l = N - 1 - k;
        for q in 0..4 {
            hist[q][l] = st[k][q];
        }
    }
    let mut prev = [0.0; N];
    let mut c5 = [[0.0; N]; 5];
    let steps = len + N - 1;
    let head = (N - 1).min(steps);
    for t in 0..head {
        wave_masked::<N, M, F, G>(t, x, amp, &mut fill, &mut hist, &mut prev, &mut c5, y);
    }
    if len > N - 1 {
        for t in (N - 1)..len {
            let w: &[f64; N] = amp[t + 1 - N..=t].try_into().unwrap_or(&[0.0; N]);
            fill(w, &mut c5);
            let mut v = [0.0; N];
            v[..N - 1].copy_from_slice(&prev[1..]);
            v[N - 1] = x[t];
            let mut out = [0.0; N];
            let mut hn = [[0.0; N]; 4];
            for l in 0..N {
                let h = [hist[0][l], hist[1][l], hist[2][l], hist[3][l]];
                let (yl, h2) = F::step::<M>([c5[0][l], c5[1][l], c5[2][l], c5[3][l], c5[4][l]], v[l], h);
                out[l] = yl;
                for q in 0..4 {
                    hn[q][l] = h2[q];
                }
            }
            hist = hn;
            prev = out;
            y[t + 1 - N] = out[0];
        }
    }
    for t in head.max(len)..steps {
        wave_masked::<N, M, F, G>(t, x, amp, &mut fill, &mut hist, &mut prev, &mut c5, y);
    }
    for k in 0..N {
        let l = N - 1 - k;
        for q in 0..4 {
            st[k][q] = hist[q][l];
        }
    }
}
