//! The portable block kernels of the direct-form-I variable phaser: the sections of the cascade
//! run side by side as lanes of a wavefront, the coefficients filled per lane by the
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

/// The block loop of the direct-form-I variable phaser: per chunk, the estimator pass, then the
/// sections in a wavefront (see [`wave`]); tiny states flushed per chunk.
#[inline(always)]
pub(super) fn run_df1_generic<const N: usize, const M5: usize, M: Madd>(p: &mut VariablePhaser, x: &[f64], y: &mut [f64]) {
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
pub(super) fn wave_masked<const N: usize, M: Madd, F: FnMut(&[f64; N], &mut [[f64; N]; 5])>(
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
