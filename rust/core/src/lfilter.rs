//! Rational filtering of many rows at once with the arithmetic of `scipy.signal.lfilter`
//! ([`lfilter_rows`]): the regressors of `phaserkit.model`'s generic stage.
//!
//! The model's searches compare candidates by their selection error and keep the best one by a
//! margin; a filter that rounded differently from the one the model was written against could
//! turn a near tie the other way. So this is not a faster filter of its own design but scipy's
//! direct form II transposed, step for step: the coefficients divided by `a[0]` once, the shorter
//! of `b` and `a` padded with zeros, then per sample
//!
//! ```text
//! y     = z[0] + b[0] x
//! z[k]  = (z[k+1] + x b[k+1]) - y a[k+1]      k = 0 .. m-3
//! z[m-2] = x b[m-1] - y a[m-1]
//! ```
//!
//! in that order (IEEE-754 addition and multiplication are commutative, so operand order inside
//! one operation does not matter; the order of the operations does). The rows are independent:
//! several are run side by side so that their recursions overlap in the processor (one row alone
//! waits on the multiply and add of its previous sample), each with exactly the operations it
//! would get alone. No flush-to-zero: scipy does not flush either.

use crate::error::{check_finite, Error};

/// Filters each row of `x` (`rows` x `n`, row-major) in place by `b / a`, starting from the
/// delay state `zi` (`rows` x (m - 1), m = max(len b, len a)) or from rest. Bitwise
/// `scipy.signal.lfilter(b, a, x, axis=-1, zi=zi)` for `len(a) > 1`; for `len(a) == 1` scipy
/// convolves instead, and this gives the same values only when `b` has one coefficient too.
pub fn lfilter_rows(b: &[f64], a: &[f64], x: &mut [f64], n: usize, zi: Option<&[f64]>) -> Result<(), Error> {
    if b.is_empty() {
        return Err(Error::invalid("b", "must hold at least one coefficient"));
    }
    if a.is_empty() {
        return Err(Error::invalid("a", "must hold at least one coefficient"));
    }
    check_finite("b", b)?;
    check_finite("a", a)?;
    if a[0] == 0.0 {
        return Err(Error::invalid_at("a", 0, "must not be zero (the filter divides by it)"));
    }
    if n == 0 {
        if !x.is_empty() {
            return Err(Error::shape("x", "(rows, 0)", format!("{} values", x.len())));
        }
    } else if x.len() % n != 0 {
        return Err(Error::shape("x", format!("(rows, {n})"), format!("{} values", x.len())));
    }
    let rows = if n == 0 { 0 } else { x.len() / n };
    let m = b.len().max(a.len());
    if let Some(z) = zi {
        if z.len() != rows * (m - 1) {
            return Err(Error::shape("zi", format!("({rows}, {})", m - 1), format!("{} values", z.len())));
        }
        check_finite("zi", z)?;
    }
    check_finite("x", x)?;
    // scipy's normalisation: every coefficient divided by a[0] once, then zeros to length m
    let mut bn = vec![0.0; m];
    let mut an = vec![0.0; m];
    for (d, s) in bn.iter_mut().zip(b) {
        *d = s / a[0];
    }
    for (d, s) in an.iter_mut().zip(a) {
        *d = s / a[0];
    }
    if m == 1 {
        for v in x.iter_mut() {
            *v *= bn[0];
        }
        return Ok(());
    }
    let start = |r: usize| -> &[f64] {
        match zi {
            Some(z) => &z[r * (m - 1)..(r + 1) * (m - 1)],
            None => &[],
        }
    };
    let mut r = 0;
    while r < rows {
        // lanes: 2, 4 or 8 (a short last group runs beside zero lanes whose results are dropped;
        // lanes never mix)
        let left = rows - r;
        let group = left.min(8);
        let part = &mut x[r * n..(r + group) * n];
        if left <= 2 {
            dispatch::<2>(&bn, &an, part, n, group, |l| start(r + l));
        } else if left <= 4 {
            dispatch::<4>(&bn, &an, part, n, group, |l| start(r + l));
        } else {
            dispatch::<8>(&bn, &an, part, n, group, |l| start(r + l));
        }
        r += group;
    }
    Ok(())
}

/// [`run`] with the filter length a constant for the common orders.
fn dispatch<'z, const L: usize>(b: &[f64], a: &[f64], x: &mut [f64], n: usize, group: usize, start: impl Fn(usize) -> &'z [f64]) {
    let mut init = [&[][..]; L];
    for (l, s) in init.iter_mut().enumerate().take(group) {
        *s = start(l);
    }
    match b.len() {
        2 => run::<2, L>(b, a, x, n, group, init),
        3 => run::<3, L>(b, a, x, n, group, init),
        4 => run::<4, L>(b, a, x, n, group, init),
        5 => run::<5, L>(b, a, x, n, group, init),
        6 => run::<6, L>(b, a, x, n, group, init),
        _ => run_any::<L>(b, a, x, n, group, init),
    }
}

/// Samples gathered per block: a block of every lane is copied into a local array (the lanes of
/// one sample side by side), filtered there and copied back.
const BLOCK: usize = 256;

/// `group` (<= L) consecutive rows of `x` (each `n` long) through the normalised filter of
/// order M - 1 (`b`, `a` of length M >= 2), each from its state `init[l]` (M - 1 values, or
/// empty: rest).
fn run<const M: usize, const L: usize>(b: &[f64], a: &[f64], x: &mut [f64], n: usize, group: usize, init: [&[f64]; L]) {
    let (bc, ac): ([f64; M], [f64; M]) = (b.try_into().unwrap_or([0.0; M]), a.try_into().unwrap_or([0.0; M]));
    // z[k][l]: delay k of lane l (M - 1 delays used; arrays of M keep the length a constant)
    let mut z = [[0.0f64; L]; M];
    for (l, s) in init.iter().enumerate() {
        for (k, v) in s.iter().enumerate().take(M - 1) {
            z[k][l] = *v;
        }
    }
    let mut buf = [[0.0f64; L]; BLOCK];
    let mut t0 = 0;
    while t0 < n {
        let len = BLOCK.min(n - t0);
        for l in 0..group {
            for (i, v) in x[l * n + t0..l * n + t0 + len].iter().enumerate() {
                buf[i][l] = *v;
            }
        }
        for s in buf.iter_mut().take(len) {
            let xs = *s;
            let mut ys = [0.0f64; L];
            for l in 0..L {
                ys[l] = z[0][l] + bc[0] * xs[l];
            }
            for k in 0..M - 2 {
                for l in 0..L {
                    z[k][l] = (z[k + 1][l] + xs[l] * bc[k + 1]) - ys[l] * ac[k + 1];
                }
            }
            for l in 0..L {
                z[M - 2][l] = xs[l] * bc[M - 1] - ys[l] * ac[M - 1];
            }
            *s = ys;
        }
        for l in 0..group {
            for (i, v) in x[l * n + t0..l * n + t0 + len].iter_mut().enumerate() {
                *v = buf[i][l];
            }
        }
        t0 += len;
    }
}

/// [`run`] for any length m >= 2 (orders above 5 are rare; the delays live on the heap).
fn run_any<const L: usize>(b: &[f64], a: &[f64], x: &mut [f64], n: usize, group: usize, init: [&[f64]; L]) {
    let m = b.len();
    let mut z = vec![[0.0f64; L]; m - 1];
    for (l, s) in init.iter().enumerate() {
        for (k, v) in s.iter().enumerate() {
            z[k][l] = *v;
        }
    }
    for t in 0..n {
        let mut xs = [0.0f64; L];
        for l in 0..group {
            xs[l] = x[l * n + t];
        }
        let mut ys = [0.0f64; L];
        for l in 0..L {
            ys[l] = z[0][l] + b[0] * xs[l];
        }
        for k in 0..m - 2 {
            for l in 0..L {
                z[k][l] = (z[k + 1][l] + xs[l] * b[k + 1]) - ys[l] * a[k + 1];
            }
        }
        for l in 0..L {
            z[m - 2][l] = xs[l] * b[m - 1] - ys[l] * a[m - 1];
        }
        for l in 0..group {
            x[l * n + t] = ys[l];
        }
    }
}

/// Filters each row of `x` (`rows` x `n`, row-major) in place through the second-order sections
/// `sos` (`sections` x 6, scipy's rows `b0 b1 b2 a0 a1 a2`, every `a0` = 1), starting from the
/// section states `zi` (`rows` x `sections` x 2) or from rest. Bitwise
/// `scipy.signal.sosfilt(sos, x, axis=-1, zi=zi)[0]`: scipy's section step, per sample and
/// section in order,
///
/// ```text
/// y     = b0 x + z0
/// z0    = (b1 x - a1 y) + z1
/// z1    = b2 x - a2 y
/// ```
///
/// (the output of a section is the input of the next). `phaserkit.model` filters its columns by
/// it (a mode, a filter after the hysteresis), which is why it follows scipy and not
/// [`crate::sos`]'s structures.
pub fn sosfilt_rows(sos: &[f64], x: &mut [f64], n: usize, zi: Option<&[f64]>) -> Result<(), Error> {
    if sos.is_empty() || sos.len() % 6 != 0 {
        return Err(Error::shape("sos", "(sections >= 1, 6)", format!("{} values", sos.len())));
    }
    check_finite("sos", sos)?;
    let sections = sos.len() / 6;
    for s in 0..sections {
        if sos[6 * s + 3] != 1.0 {
            return Err(Error::invalid_at("sos", 6 * s + 3, "a0 of every section must be 1 (as scipy.signal.sosfilt requires)"));
        }
    }
    if n == 0 {
        if !x.is_empty() {
            return Err(Error::shape("x", "(rows, 0)", format!("{} values", x.len())));
        }
    } else if x.len() % n != 0 {
        return Err(Error::shape("x", format!("(rows, {n})"), format!("{} values", x.len())));
    }
    let rows = if n == 0 { 0 } else { x.len() / n };
    if let Some(z) = zi {
        if z.len() != rows * sections * 2 {
            return Err(Error::shape("zi", format!("({rows}, {sections}, 2)"), format!("{} values", z.len())));
        }
        check_finite("zi", z)?;
    }
    check_finite("x", x)?;
    let mut z = vec![0.0f64; sections * 2];
    for r in 0..rows {
        match zi {
            Some(init) => z.copy_from_slice(&init[r * sections * 2..(r + 1) * sections * 2]),
            None => z.iter_mut().for_each(|v| *v = 0.0),
        }
        for v in x[r * n..(r + 1) * n].iter_mut() {
            let mut cur = *v;
            for (c, st) in sos.chunks_exact(6).zip(z.chunks_exact_mut(2)) {
                let y = c[0] * cur + st[0];
                st[0] = (c[1] * cur - c[4] * y) + st[1];
                st[1] = c[2] * cur - c[5] * y;
                cur = y;
            }
            *v = cur;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The difference equation written out plainly, one row at a time (the reference).
    fn plain(b: &[f64], a: &[f64], x: &[f64], zi: &[f64]) -> Vec<f64> {
        let m = b.len().max(a.len());
        let coef = |c: &[f64], k: usize| if k < c.len() { c[k] / a[0] } else { 0.0 };
        let mut z: Vec<f64> = if zi.is_empty() { vec![0.0; m - 1] } else { zi.to_vec() };
        x.iter()
            .map(|&xv| {
                let y = z[0] + coef(b, 0) * xv;
                for k in 0..m - 2 {
                    z[k] = z[k + 1] + xv * coef(b, k + 1) - y * coef(a, k + 1);
                }
                z[m - 2] = xv * coef(b, m - 1) - y * coef(a, m - 1);
                y
            })
            .collect()
    }

    #[test]
    fn rows_side_by_side_give_each_rows_own_result() {
        // orders 3 (a longer than b, a[0] != 1) and 6 (b longer than a: the heap-state loop)
        let cases: [(&[f64], &[f64]); 2] = [(&[0.3, -0.1], &[2.0, -1.1, 0.4, -0.05]), (&[0.2, 0.1, 0.0, 0.3, -0.2, 0.1, 0.05], &[1.0, -0.5])];
        for (b, a) in cases {
            let (n, rows) = (300, 6); // one group of L, one short group; more than a BLOCK
            let d = b.len().max(a.len()) - 1;
            let x: Vec<f64> = (0..rows * n).map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0).collect();
            let zi: Vec<f64> = (0..rows * d).map(|i| i as f64 * 0.01 - 0.05).collect();
            let mut got = x.clone();
            lfilter_rows(b, a, &mut got, n, Some(&zi)).unwrap();
            for r in 0..rows {
                let want = plain(b, a, &x[r * n..(r + 1) * n], &zi[r * d..(r + 1) * d]);
                assert_eq!(&got[r * n..(r + 1) * n], &want[..], "row {r}");
            }
            let mut rest = x.clone();
            lfilter_rows(b, a, &mut rest, n, None).unwrap();
            assert_eq!(&rest[..n], &plain(b, a, &x[..n], &[])[..]);
        }
    }

    #[test]
    fn bad_arguments_are_refused_naming_them() {
        let mut x = vec![1.0; 6];
        assert!(matches!(lfilter_rows(&[], &[1.0], &mut x, 3, None), Err(Error::Invalid { arg: "b", .. })));
        assert!(matches!(lfilter_rows(&[1.0], &[0.0, 1.0], &mut x, 3, None), Err(Error::Invalid { arg: "a", index: Some(0), .. })));
        assert!(matches!(lfilter_rows(&[1.0], &[1.0, 0.5], &mut x, 4, None), Err(Error::Shape { arg: "x", .. })));
        assert!(matches!(lfilter_rows(&[1.0], &[1.0, 0.5], &mut x, 3, Some(&[0.0])), Err(Error::Shape { arg: "zi", .. })));
        x[4] = f64::NAN;
        assert!(matches!(lfilter_rows(&[1.0], &[1.0, 0.5], &mut x, 3, None), Err(Error::NonFinite { arg: "x", index: 4 })));
        assert_eq!(x[0], 1.0, "a refused call leaves x as it was");
    }

    #[test]
    fn sosfilt_rows_is_the_plain_section_step_and_refuses_bad_arguments() {
        let sos = [0.2, 0.3, 0.1, 1.0, -0.5, 0.2, 1.0, -0.4, 0.0, 1.0, 0.3, 0.0];
        let n = 50;
        let x: Vec<f64> = (0..2 * n).map(|i| ((i * 31) % 17) as f64 / 8.0 - 1.0).collect();
        let zi: Vec<f64> = (0..8).map(|i| i as f64 * 0.1 - 0.3).collect();
        let mut got = x.clone();
        sosfilt_rows(&sos, &mut got, n, Some(&zi)).unwrap();
        for r in 0..2 {
            let mut z = zi[r * 4..(r + 1) * 4].to_vec();
            for t in 0..n {
                let mut v = x[r * n + t];
                for s in 0..2 {
                    let c = &sos[6 * s..6 * s + 6];
                    let y = c[0] * v + z[2 * s];
                    z[2 * s] = (c[1] * v - c[4] * y) + z[2 * s + 1];
                    z[2 * s + 1] = c[2] * v - c[5] * y;
                    v = y;
                }
                assert_eq!(got[r * n + t].to_bits(), v.to_bits(), "row {r} sample {t}");
            }
        }
        let mut x2 = x.clone();
        assert!(matches!(sosfilt_rows(&sos[..5], &mut x2, n, None), Err(Error::Shape { arg: "sos", .. })));
        let mut bad = sos;
        bad[9] = 2.0;
        assert!(matches!(sosfilt_rows(&bad, &mut x2, n, None), Err(Error::Invalid { arg: "sos", index: Some(9), .. })));
        assert!(matches!(sosfilt_rows(&sos, &mut x2, n, Some(&zi[..3])), Err(Error::Shape { arg: "zi", .. })));
        assert_eq!(x2, x, "a refused call leaves x as it was");
    }
}
