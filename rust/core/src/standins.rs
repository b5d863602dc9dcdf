//! Two numerical routines of `phaserkit.model` that stand in for scipy's, with scipy's numbers:
//! the cubic B-spline basis of the generic stage's static maps ([`cubic_bspline_basis`],
//! `scipy.interpolate.BSpline` with the identity as coefficients) and the running median of the
//! residual tests' periodograms ([`running_median`], `scipy.ndimage.median_filter` with
//! `mode="nearest"`).
//!
//! The model's searches keep the best candidate by a margin, so a stand-in that rounded
//! differently could turn a near tie the other way: the basis repeats de Boor's recursion as
//! scipy writes it, operation for operation (`w = hh[n-1] / (t_b - t_a)`,
//! `h[n-1] += w (t_b - x)`, `h[n] = w (x - t_a)`, a zero-length knot span skipped); a median of an
//! odd count is one of the samples, so any exact selection gives scipy's value (only a -0.0
//! against a +0.0, which compare equal, is left open). They let the fit's process skip the
//! imports of scipy.interpolate and scipy.ndimage; numpy versions of both stay in Python as the
//! reference the tests compare with.

use crate::error::{check_finite, Error};

const DEGREE: usize = 3;

/// The (n_basis, len(x)) cubic B-spline basis (row-major in `out`) on the knot vector `t`
/// (non-decreasing, the breakpoints with each end repeated three more times, n_basis =
/// len(t) - 4), for `x` inside [t[3], t[n_basis]]: bit for bit
/// `BSpline(t, eye(n_basis), 3)(x).T`. The interval of x is the last `l` in [3, n_basis - 1]
/// with `t[l] <= x` (the right end belongs to the last interval), as scipy finds it.
pub fn cubic_bspline_basis(t: &[f64], x: &[f64]) -> Result<Vec<f64>, Error> {
    if t.len() < 2 * (DEGREE + 1) {
        return Err(Error::shape("t", format!("at least {} knots", 2 * (DEGREE + 1)), format!("{}", t.len())));
    }
    check_finite("t", t)?;
    if let Some(i) = t.windows(2).position(|w| w[1] < w[0]) {
        return Err(Error::invalid_at("t", i + 1, "knots must not decrease"));
    }
    check_finite("x", x)?;
    let nb = t.len() - DEGREE - 1;
    let (lo, hi) = (t[DEGREE], t[nb]);
    if let Some(i) = x.iter().position(|&v| v < lo || v > hi) {
        return Err(Error::invalid_at("x", i, "must lie inside the knots' range"));
    }
    let npts = x.len();
    let mut out = vec![0.0; nb * npts];
    for (i, &xv) in x.iter().enumerate() {
        let ell = (t.partition_point(|&v| v <= xv).saturating_sub(1)).clamp(DEGREE, nb - 1);
        let mut h = [0.0f64; DEGREE + 1];
        let mut hh = [0.0f64; DEGREE];
        h[0] = 1.0;
        for j in 1..=DEGREE {
            hh[..j].copy_from_slice(&h[..j]);
            h[0] = 0.0;
            for n in 1..=j {
                let xb = t[ell + n];
                let xa = t[ell + n - j];
                if xb == xa {
                    h[n] = 0.0;
                    continue;
                }
                let w = hh[n - 1] / (xb - xa);
                h[n - 1] += w * (xb - xv);
                h[n] = w * (xv - xa);
            }
        }
        for (a, v) in h.iter().enumerate() {
            out[(ell - DEGREE + a) * npts + i] = *v;
        }
    }
    Ok(out)
}

/// The running median of `x` over `size` samples (odd) centred on each, the ends extended by
/// their nearest sample: `scipy.ndimage.median_filter(x, size, mode="nearest")`. A sorted window
/// slides along `x`; the sample leaving it is removed by its bits (so a -0.0 and a +0.0 are not
/// confused).
pub fn running_median(x: &[f64], size: usize) -> Result<Vec<f64>, Error> {
    if size == 0 || size % 2 == 0 {
        return Err(Error::invalid("size", format!("must be odd and positive, got {size}")));
    }
    check_finite("x", x)?;
    let n = x.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    let half = size / 2;
    // sample j of the extended record (j in 0..n + 2 half)
    let at = |j: usize| -> f64 { x[j.saturating_sub(half).min(n - 1)] };
    let mut win: Vec<f64> = (0..size).map(at).collect();
    win.sort_by(|a, b| a.total_cmp(b));
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        out.push(win[half]);
        if i + 1 == n {
            break;
        }
        let (gone, come) = (at(i), at(i + size));
        // total_cmp orders -0.0 before +0.0, so equal bits are found exactly
        let k = win.binary_search_by(|v| v.total_cmp(&gone)).unwrap_or_else(|k| k);
        win.remove(k);
        let m = win.binary_search_by(|v| v.total_cmp(&come)).unwrap_or_else(|m| m);
        win.insert(m, come);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_basis_sums_to_one_and_refuses_points_outside() {
        let t = [0.0, 0.0, 0.0, 0.0, 0.3, 0.7, 1.0, 1.0, 1.0, 1.0];
        let x: Vec<f64> = (0..=50).map(|i| i as f64 / 50.0).collect();
        let b = cubic_bspline_basis(&t, &x).unwrap();
        let nb = t.len() - 4;
        for i in 0..x.len() {
            let s: f64 = (0..nb).map(|r| b[r * x.len() + i]).sum();
            assert!((s - 1.0).abs() < 1e-12, "partition of unity at {i}: {s}");
        }
        assert_eq!(b[(nb - 1) * x.len() + x.len() - 1], 1.0, "the right end is the last function's");
        assert!(matches!(cubic_bspline_basis(&t, &[1.5]), Err(Error::Invalid { arg: "x", index: Some(0), .. })));
        assert!(matches!(cubic_bspline_basis(&t[..5], &[0.5]), Err(Error::Shape { arg: "t", .. })));
    }

    #[test]
    fn the_running_median_is_the_sorted_windows_middle() {
        let x = [3.0, -1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0, 5.0, 3.0, 5.0];
        for size in [1usize, 3, 5, 7, 31] {
            let got = running_median(&x, size).unwrap();
            let h = size / 2;
            for i in 0..x.len() {
                let mut w: Vec<f64> = (0..size).map(|k| x[(i + k).saturating_sub(h).min(x.len() - 1)]).collect();
                w.sort_by(|a, b| a.total_cmp(b));
                assert_eq!(got[i], w[h], "size {size} at {i}");
            }
        }
        assert!(matches!(running_median(&x, 4), Err(Error::Invalid { arg: "size", .. })));
        assert!(matches!(running_median(&[1.0, f64::NAN], 3), Err(Error::NonFinite { arg: "x", index: 1 })));
    }
}
