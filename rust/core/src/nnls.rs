//! Non-negative least squares on the normal equations ([`nnls_gram`]): the solver behind the
//! density fit of `phaserkit.model`.
//!
//! Lawson and Hanson's active-set iteration written on the Gram matrix (Bro and de Jong's form):
//! min x'Hx - 2b'x subject to x >= 0. The same steps as the Python reference
//! (`phaserkit.model.basis._nnls_gram_reference`), with one difference in how the sub-problems
//! are solved: the Cholesky factor of the passive set is updated when an index enters (one
//! triangular solve) or leaves (Givens rotations) instead of being computed again, so a step
//! costs O(k^2) instead of O(k^3) and no sub-matrix is copied.

use crate::error::Error;

/// Why [`nnls_gram`] gave up: a passive set whose sub-matrix is not numerically positive
/// definite (the caller falls back to a least-squares solve of that set).
#[derive(Debug, Clone, PartialEq)]
pub enum NnlsError {
    /// Bad arguments (shape, non-finite values).
    Invalid(Error),
    /// A pivot of the passive set's Cholesky factor was not positive.
    NotPositiveDefinite,
}

impl From<Error> for NnlsError {
    fn from(e: Error) -> Self {
        NnlsError::Invalid(e)
    }
}

/// Cholesky factor L (lower, row-major with stride p) of H restricted to `order`, the passive
/// indices in the order they entered.
struct Factor<'a> {
    h: &'a [f64],
    p: usize,
    l: Vec<f64>,
    order: Vec<usize>,
}

impl<'a> Factor<'a> {
    fn new(h: &'a [f64], p: usize) -> Self {
        Factor { h, p, l: vec![0.0; p * p], order: Vec::with_capacity(p) }
    }

    /// Appends index j: row k of L from one forward substitution.
    fn add(&mut self, j: usize) -> Result<(), NnlsError> {
        let (p, k) = (self.p, self.order.len());
        let mut d = self.h[j * p + j];
        for i in 0..k {
            let mut s = self.h[self.order[i] * p + j];
            for m in 0..i {
                s -= self.l[i * p + m] * self.l[k * p + m];
            }
            let v = s / self.l[i * p + i];
            self.l[k * p + i] = v;
            d -= v * v;
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return Err(NnlsError::NotPositiveDefinite);
        }
        self.l[k * p + k] = d.sqrt();
        self.order.push(j);
        Ok(())
    }

    /// Removes the index at position m: its row is dropped and the rows below, which then stick
    /// out one place above the diagonal, are rotated back to lower triangular form.
    fn remove_at(&mut self, m: usize) {
        let (p, k) = (self.p, self.order.len());
        for r in m..k - 1 {
            let (dst, src) = (r * p, (r + 1) * p);
            self.l.copy_within(src..src + r + 2, dst);
        }
        for i in m..k - 1 {
            let a = self.l[i * p + i];
            let b = self.l[i * p + i + 1];
            let rr = a.hypot(b);
            let (c, s) = if rr > 0.0 { (a / rr, b / rr) } else { (1.0, 0.0) };
            for r in i..k - 1 {
                let x = self.l[r * p + i];
                let y = self.l[r * p + i + 1];
                self.l[r * p + i] = c * x + s * y;
                self.l[r * p + i + 1] = -s * x + c * y;
            }
            self.l[i * p + i + 1] = 0.0;
        }
        self.order.remove(m);
    }

    /// The solution of H[order, order] s = b[order], scattered into `out` (zero elsewhere).
    fn solve(&self, b: &[f64], y: &mut Vec<f64>, out: &mut [f64]) {
        let (p, k) = (self.p, self.order.len());
        y.clear();
        for i in 0..k {
            let row = &self.l[i * p..i * p + i];
            let s = b[self.order[i]] - row.iter().zip(y.iter()).map(|(l, v)| l * v).sum::<f64>();
            y.push(s / self.l[i * p + i]);
        }
        for i in (0..k).rev() {
            let s = y[i] - (i + 1..k).map(|m| self.l[m * p + i] * y[m]).sum::<f64>();
            y[i] = s / self.l[i * p + i];
        }
        out.iter_mut().for_each(|v| *v = 0.0);
        for (i, &j) in self.order.iter().enumerate() {
            out[j] = y[i];
        }
    }

    /// Drops every index whose flag in `passive` went false.
    fn sync(&mut self, passive: &[bool]) {
        let mut m = self.order.len();
        while m > 0 {
            m -= 1;
            if !passive[self.order[m]] {
                self.remove_at(m);
            }
        }
    }
}

/// Lawson and Hanson's backtracking step from `x` towards `s` (the passive set's unconstrained
/// solution) as far as every weight stays >= 0; the weights that reach zero leave `passive`.
fn step_back(x: &mut [f64], s: &[f64], passive: &mut [bool]) {
    let mut alpha = f64::INFINITY;
    for j in 0..x.len() {
        if passive[j] && s[j] <= 0.0 {
            alpha = alpha.min(x[j] / (x[j] - s[j]).max(1e-300));
        }
    }
    let mut top = f64::NEG_INFINITY;
    for j in 0..x.len() {
        x[j] += alpha * (s[j] - x[j]);
        top = top.max(x[j]);
    }
    let floor = 1e-15 * top.max(1e-300);
    for j in 0..x.len() {
        passive[j] = passive[j] && x[j] > floor;
        if !passive[j] {
            x[j] = 0.0;
        }
    }
}

fn positive_on(s: &[f64], passive: &[bool]) -> bool {
    s.iter().zip(passive).all(|(&v, &on)| !on || v > 0.0)
}

/// min x'Hx - 2b'x subject to x >= 0, for `h` (p x p, row-major, symmetric positive definite)
/// and `b` (p). `x0`: a warm start (the support of a nearby problem's solution; the optimum is
/// the same, reached in fewer steps). `maxiter` 0: 3p + 30 entering steps at most.
pub fn nnls_gram(h: &[f64], b: &[f64], x0: Option<&[f64]>, maxiter: usize) -> Result<Vec<f64>, NnlsError> {
    let p = b.len();
    if h.len() != p * p {
        return Err(Error::shape("h", format!("({p}, {p})"), format!("{} values", h.len())).into());
    }
    if let Some(x0) = x0 {
        if x0.len() != p {
            return Err(Error::shape("x0", format!("({p},)"), format!("{} values", x0.len())).into());
        }
        crate::error::check_finite("x0", x0)?;
    }
    crate::error::check_finite("h", h)?;
    crate::error::check_finite("b", b)?;
    let bmax = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = 1e-12 * bmax.max(1e-300) * (p.max(1) as f64);
    let maxiter = if maxiter == 0 { 3 * p + 30 } else { maxiter };
    let mut x = vec![0.0; p];
    let mut s = vec![0.0; p];
    let mut passive = vec![false; p];
    let mut grad = b.to_vec();
    let mut fac = Factor::new(h, p);
    let mut work = Vec::with_capacity(p);
    let gradient = |x: &[f64], grad: &mut [f64]| {
        for i in 0..p {
            let row = &h[i * p..(i + 1) * p];
            grad[i] = b[i] - row.iter().zip(x).map(|(a, c)| a * c).sum::<f64>();
        }
    };
    if let Some(x0) = x0.filter(|x0| x0.iter().any(|&v| v > 0.0)) {
        for j in 0..p {
            passive[j] = x0[j] > 0.0;
            x[j] = if passive[j] { x0[j] } else { 0.0 };
            if passive[j] {
                fac.add(j)?;
            }
        }
        // make the start feasible: solve on the passive set, step back towards x0 while any
        // weight would go negative, dropping those
        while passive.iter().any(|&v| v) {
            fac.solve(b, &mut work, &mut s);
            if positive_on(&s, &passive) {
                x.copy_from_slice(&s);
                break;
            }
            step_back(&mut x, &s, &mut passive);
            fac.sync(&passive);
        }
        gradient(&x, &mut grad);
    }
    for _ in 0..maxiter {
        let mut j = usize::MAX;
        let mut best = f64::NEG_INFINITY;
        for i in 0..p {
            if !passive[i] && grad[i] > tol && grad[i] > best {
                best = grad[i];
                j = i;
            }
        }
        if j == usize::MAX {
            break;
        }
        passive[j] = true;
        fac.add(j)?;
        loop {
            fac.solve(b, &mut work, &mut s);
            if positive_on(&s, &passive) {
                break;
            }
            step_back(&mut x, &s, &mut passive);
            fac.sync(&passive);
            if !passive.iter().any(|&v| v) {
                s.iter_mut().for_each(|v| *v = 0.0);
                break;
            }
        }
        x.copy_from_slice(&s);
        gradient(&x, &mut grad);
    }
    Ok(x.into_iter().map(|v| v.max(0.0)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
    }

    /// KKT conditions: x >= 0, gradient <= tol where x = 0, |gradient| small where x > 0.
    #[test]
    fn optimum_satisfies_kkt() {
        let mut seed = 7u64;
        for &p in &[1usize, 3, 10, 40] {
            let m = p + 5;
            let a: Vec<f64> = (0..m * p).map(|_| lcg(&mut seed)).collect();
            let mut h = vec![0.0; p * p];
            for i in 0..p {
                for j in 0..p {
                    h[i * p + j] = (0..m).map(|r| a[r * p + i] * a[r * p + j]).sum::<f64>() + if i == j { 1e-6 } else { 0.0 };
                }
            }
            let b: Vec<f64> = (0..p).map(|_| lcg(&mut seed)).collect();
            for warm in [None, Some(vec![1.0; p])] {
                let x = nnls_gram(&h, &b, warm.as_deref(), 0).unwrap();
                for i in 0..p {
                    let g = b[i] - (0..p).map(|j| h[i * p + j] * x[j]).sum::<f64>();
                    assert!(x[i] >= 0.0);
                    if x[i] > 0.0 {
                        assert!(g.abs() < 1e-9, "p {p} i {i} g {g}");
                    } else {
                        assert!(g < 1e-9, "p {p} i {i} g {g}");
                    }
                }
            }
        }
    }

    #[test]
    fn factor_downdate_matches_refactor() {
        let p = 6;
        let mut seed = 3u64;
        let a: Vec<f64> = (0..10 * p).map(|_| lcg(&mut seed)).collect();
        let mut h = vec![0.0; p * p];
        for i in 0..p {
            for j in 0..p {
                h[i * p + j] = (0..10).map(|r| a[r * p + i] * a[r * p + j]).sum::<f64>();
            }
        }
        let b: Vec<f64> = (0..p).map(|_| lcg(&mut seed)).collect();
        let mut f = Factor::new(&h, p);
        for j in [4, 1, 5, 0, 2] {
            f.add(j).unwrap();
        }
        f.remove_at(1);
        f.remove_at(2);
        let mut g = Factor::new(&h, p);
        for j in [4, 5, 2] {
            g.add(j).unwrap();
        }
        let (mut w, mut s1, mut s2) = (Vec::new(), vec![0.0; p], vec![0.0; p]);
        f.solve(&b, &mut w, &mut s1);
        g.solve(&b, &mut w, &mut s2);
        for i in 0..p {
            assert!((s1[i] - s2[i]).abs() < 1e-10 * (1.0 + s2[i].abs()), "{i}: {} {}", s1[i], s2[i]);
        }
    }

    #[test]
    fn bad_shapes_are_refused() {
        assert!(matches!(nnls_gram(&[1.0, 0.0, 0.0], &[1.0, 1.0], None, 0), Err(NnlsError::Invalid(_))));
        assert!(matches!(nnls_gram(&[1.0], &[1.0], Some(&[1.0, 2.0]), 0), Err(NnlsError::Invalid(_))));
        assert!(matches!(nnls_gram(&[f64::NAN], &[1.0], None, 0), Err(NnlsError::Invalid(_))));
        assert_eq!(nnls_gram(&[-1.0], &[1.0], None, 0), Err(NnlsError::NotPositiveDefinite));
    }
}
