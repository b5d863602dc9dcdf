//! The per-cell outputs of a unit density along an input ([`relay_basis`]): the linear model
//! behind the fit of a Preisach density.

use super::stack::PAD;
use super::{Initial, Preisach};
use crate::error::Error;

/// Fraction of the mass of cell (i, j) (unit mass, uniform over its part with alpha >= beta)
/// inside {alpha <= a, beta < b}, given the positions `pa = (a - lo)/h - i` and
/// `qb = (b - lo)/h - j` clamped to [0, 1] by the caller.
#[inline(always)]
fn cell_fraction(diagonal: bool, p: f64, q: f64) -> f64 {
    if diagonal {
        if q >= p {
            p * p
        } else {
            2.0 * p * q - q * q
        }
    } else {
        p * q
    }
}

/// Output of every unit-mass cell of an `n x n` density grid along the input `u`: row t of
/// `out` (length `u.len() * n (n + 1) / 2`, row-major) holds cells (i, j), i >= j, in row-major
/// order of the lower triangle. `basis @ w_tri` equals `from_density(W).process_block(u)` (same
/// memory rules, same defaults for the stack), up to rounding. Non-finite inputs must be
/// refused by the caller (NaN would be skipped, as in `process`).
pub fn relay_basis(
    u: &[f64],
    n: usize,
    u_min: f64,
    u_max: f64,
    initial: &Initial,
    out: &mut [f64],
) -> Result<(), Error> {
    let cells = n.checked_mul(n + 1).map(|x| x / 2).ok_or_else(|| Error::invalid("n", "too large"))?;
    if out.len() != u.len().saturating_mul(cells) || u.len().checked_mul(cells).is_none() {
        return Err(Error::shape("out", format!("({}, {cells})", u.len()), format!("{} values", out.len())));
    }
    // The memory does not depend on the weights: run the operator on a zero density and read
    // its stack after every sample.
    let mut mem = Preisach::from_density(&vec![0.0; n * n], n, u_min, u_max)?.with_initial(initial)?;
    let inv_h = n as f64 / (u_max - u_min);
    let cap = mem.capacity();
    // cp[k * cells + c]: running staircase sum of stack entry k for cell c.
    let mut cp = vec![0.0; cap * cells];
    let mut fa = vec![0.0; n];
    let mut fb = vec![0.0; n];
    let pos = |v: f64, i: usize, inv: f64| ((v - u_min) * inv - i as f64).clamp(0.0, 1.0);
    // Fill cp for entries 1..len of the current stack, bottom up (used at start and after
    // every sample for the top entry only).
    let fill = |cp: &mut [f64], fa: &mut [f64], fb: &mut [f64], val: &[f64], t: usize| {
        let (lower, upper) = cp.split_at_mut(t * cells);
        let dst = &mut upper[..cells];
        if t == 1 {
            dst.iter_mut().for_each(|x| *x = 0.0);
            return;
        }
        let src = &lower[(t - 1) * cells..t * cells];
        // Even t: a minimum, + G(val[t-1], val[t]); odd t: a maximum, - G(val[t], val[t-1]).
        let (a, b, sign) = if t % 2 == 0 { (val[t - 1], val[t], 1.0) } else { (val[t], val[t - 1], -1.0) };
        for i in 0..n {
            fa[i] = pos(a, i, inv_h);
            fb[i] = pos(b, i, inv_h);
        }
        let mut c = 0;
        for i in 0..n {
            for j in 0..=i {
                dst[c] = src[c] + sign * cell_fraction(i == j, fa[i], fb[j]);
                c += 1;
            }
        }
    };
    // The stack's values, sentinel included (refreshed after every sample: O(memory)).
    let mut val: Vec<f64> = Vec::with_capacity(cap);
    let read_vals = |p: &Preisach, v: &mut Vec<f64>| {
        v.clear();
        v.extend(p.st[PAD..PAD + p.len].iter().map(|e| e.val));
    };
    let mut init_filled = 0usize;
    for (t, &x) in u.iter().enumerate() {
        if init_filled == 0 {
            // The initial memory (entries 1..len) before the first sample.
            read_vals(&mem, &mut val);
            for k in 1..mem.len {
                fill(&mut cp, &mut fa, &mut fb, &val, k);
            }
            init_filled = 1;
        }
        mem.process(x);
        let top = mem.len - 1;
        read_vals(&mem, &mut val);
        if top >= 1 {
            fill(&mut cp, &mut fa, &mut fb, &val, top);
        }
        let row = &mut out[t * cells..(t + 1) * cells];
        if top == 0 {
            row.iter_mut().for_each(|y| *y = -1.0);
            continue;
        }
        let base = &cp[top * cells..(top + 1) * cells];
        if top % 2 == 1 {
            // A live maximum adds H(val[top]) = G(val[top], u_max).
            let a = val[top];
            for i in 0..n {
                fa[i] = pos(a, i, inv_h);
            }
            let mut c = 0;
            for i in 0..n {
                for j in 0..=i {
                    row[c] = 2.0 * (base[c] + cell_fraction(i == j, fa[i], 1.0)) - 1.0;
                    c += 1;
                }
            }
        } else {
            for c in 0..cells {
                row[c] = 2.0 * base[c] - 1.0;
            }
        }
    }
    Ok(())
}
