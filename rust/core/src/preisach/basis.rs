//! The per-cell outputs of a unit density along an input ([`relay_basis`]): the linear model
//! behind the fit of a Preisach density. [`relay_basis_rows`] gives the part of it a fit needs
//! (the rows its least squares reads, of the basis filtered along time) without the `T x cells`
//! matrix, which at 10^5 samples and 136 cells is 100 MB.

use super::stack::PAD;
use super::{Initial, Preisach};
use crate::error::{short_float, Error};
use crate::sos::Biquad;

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

/// Number of cells of an `n x n` grid's lower triangle.
fn cell_count(n: usize) -> Result<usize, Error> {
    n.checked_add(1).and_then(|m| n.checked_mul(m)).map(|x| x / 2).ok_or_else(|| Error::invalid("n", "too large"))
}

/// Most float64 values the pass behind [`relay_basis`] and [`relay_basis_rows`] may hold in its
/// working arrays (2^28, 2 GiB), besides the output the caller allocates: the staircase sums
/// alone are capacity x cells, about 2 n^3 for the default capacity 4 n + 64, a terabyte at n = 4096.
pub const MAX_BASIS_WORK: usize = 1 << 28;

/// The cells of an `n x n` grid, after checking that the pass fits in [`MAX_BASIS_WORK`] with a
/// stack of `capacity` entries (None: the default capacity of a grid of n): the staircase sums
/// (capacity x cells) and the zero density and Everett table of its probe operator (about
/// 5 n^2). Checked with overflow-checked arithmetic before anything is allocated, so a caller can
/// call it first with any n.
pub fn basis_cells(n: usize, capacity: Option<usize>) -> Result<usize, Error> {
    if n == 0 {
        return Err(Error::invalid("n", "must be >= 1, got 0"));
    }
    let cap = capacity.unwrap_or_else(|| super::grid::default_capacity(n));
    let cells = n.checked_add(1).and_then(|m| n.checked_mul(m)).map(|c| c / 2);
    let probe = n.checked_mul(n).and_then(|nn| nn.checked_mul(5));
    let work = cells.and_then(|c| cap.checked_mul(c)).and_then(|sums| probe.and_then(|p| sums.checked_add(p)));
    match (cells, work) {
        (Some(c), Some(w)) if w <= MAX_BASIS_WORK => Ok(c),
        _ => {
            let (nf, capf) = (n as f64, cap as f64);
            let cellsf = nf * (nf + 1.0) / 2.0;
            let values = capf * cellsf + 5.0 * nf * nf;
            Err(Error::invalid(
                "n",
                format!(
                    "the basis of a {n} x {n} grid needs {} working values ({} GiB: {cap} stack entries x {} cells); \
                     at most 2^28 values (2 GiB) are allowed, use a smaller n",
                    short_float(values),
                    short_float(values * 8.0 / (1u64 << 30) as f64),
                    cells.map_or_else(|| short_float(cellsf), |c| c.to_string()),
                ),
            ))
        }
    }
}

/// Runs the cell outputs along `u` and hands the rows `want(t)` asks for (cells in row-major
/// order of the lower triangle) to `sink(t, row)`; the one pass behind every function of this
/// module. The staircase sums are brought up to date only for the rows handed out: between two
/// of them the stack moves, but only the entries from the lowest top it reached on are stale.
fn for_each_row(
    u: &[f64],
    n: usize,
    u_min: f64,
    u_max: f64,
    initial: &Initial,
    mut want: impl FnMut(usize) -> bool,
    mut sink: impl FnMut(usize, &[f64]),
) -> Result<(), Error> {
    // Nothing is allocated before the working arrays are known to fit, with the default
    // capacity and then with the one the initial memory gave the probe.
    basis_cells(n, None)?;
    // The memory does not depend on the weights: run the operator on a zero density and read
    // its stack after every sample.
    let mut mem = Preisach::from_density(&vec![0.0; n * n], n, u_min, u_max)?.with_initial(initial)?;
    let inv_h = n as f64 / (u_max - u_min);
    let cap = mem.capacity();
    let cells = basis_cells(n, Some(cap))?;
    // cp[k * cells + c]: running staircase sum of stack entry k for cell c.
    let mut cp = vec![0.0; cap * cells];
    let mut fa = vec![0.0; n];
    let mut fb = vec![0.0; n];
    let mut row = vec![0.0; cells];
    let pos = |v: f64, i: usize, inv: f64| ((v - u_min) * inv - i as f64).clamp(0.0, 1.0);
    // Fill cp for stack entry t from entry t - 1.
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
            // off the diagonal the fraction is p q (a loop the compiler vectorises)
            let sa = sign * fa[i];
            for ((d, s), q) in dst[c..c + i].iter_mut().zip(&src[c..c + i]).zip(&fb[..i]) {
                *d = s + sa * q;
            }
            c += i;
            dst[c] = src[c] + sign * cell_fraction(true, fa[i], fb[i]);
            c += 1;
        }
    };
    // The stack's values, sentinel included (read when the sums are brought up to date).
    let mut val: Vec<f64> = Vec::with_capacity(cap);
    let read_vals = |p: &Preisach, v: &mut Vec<f64>| {
        v.clear();
        v.extend(p.st[PAD..PAD + p.len].iter().map(|e| e.val));
    };
    // Entries stale_from.. of cp need a fill; the initial memory (entries 1..len) is all stale.
    let mut stale_from = 1usize;
    for (t, &x) in u.iter().enumerate() {
        mem.process(x);
        let top = mem.len - 1;
        stale_from = stale_from.min(top.max(1));
        if !want(t) {
            continue;
        }
        read_vals(&mem, &mut val);
        for k in stale_from..=top {
            fill(&mut cp, &mut fa, &mut fb, &val, k);
        }
        stale_from = top + 1;
        if top == 0 {
            row.iter_mut().for_each(|y| *y = -1.0);
        } else {
            let base = &cp[top * cells..(top + 1) * cells];
            if top % 2 == 1 {
                // A live maximum adds H(val[top]) = G(val[top], u_max): p off the diagonal,
                // p^2 on it.
                let a = val[top];
                let mut c = 0;
                for i in 0..n {
                    let p = pos(a, i, inv_h);
                    for (r, b) in row[c..c + i].iter_mut().zip(&base[c..c + i]) {
                        *r = 2.0 * (b + p) - 1.0;
                    }
                    c += i;
                    row[c] = 2.0 * (base[c] + cell_fraction(true, p, 1.0)) - 1.0;
                    c += 1;
                }
            } else {
                for (r, b) in row.iter_mut().zip(base) {
                    *r = 2.0 * b - 1.0;
                }
            }
        }
        sink(t, &row);
    }
    Ok(())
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
    let cells = cell_count(n)?;
    if out.len() != u.len().saturating_mul(cells) || u.len().checked_mul(cells).is_none() {
        return Err(Error::shape("out", format!("({}, {cells})", u.len()), format!("{} values", out.len())));
    }
    for_each_row(u, n, u_min, u_max, initial, |_| true, |t, row| out[t * cells..(t + 1) * cells].copy_from_slice(row))
}

/// Rows `rows` (strictly increasing sample indices) of the basis with every column filtered
/// by the cascade `sos` (transposed direct form II, the structure of `scipy.signal.sosfilt`),
/// each section started in the steady state of its first input sample (scipy's
/// `sosfilt_zi` scaled by it, section by section): row k of `out` (row-major,
/// `rows.len() x cells`) is sample `rows[k]` of the filtered columns. Filtering and picking
/// happen along the pass, so only the filter's state (two values per section and cell) is held.
#[allow(clippy::too_many_arguments)]
pub fn relay_basis_rows(
    u: &[f64],
    n: usize,
    u_min: f64,
    u_max: f64,
    initial: &Initial,
    sos: &[Biquad],
    rows: &[usize],
    out: &mut [f64],
) -> Result<(), Error> {
    let cells = cell_count(n)?;
    if let Some(k) = rows.iter().position(|&r| r >= u.len()) {
        return Err(Error::invalid_at("rows", k, format!("sample {} is past the input's {} samples", rows[k], u.len())));
    }
    if let Some(k) = rows.windows(2).position(|w| w[1] <= w[0]) {
        return Err(Error::invalid_at("rows", k + 1, "rows must be strictly increasing"));
    }
    if out.len() != rows.len().saturating_mul(cells) || rows.len().checked_mul(cells).is_none() {
        return Err(Error::shape("out", format!("({}, {cells})", rows.len()), format!("{} values", out.len())));
    }
    // The filter state, two values per section and cell, counts against the same budget.
    if sos.len().checked_mul(cells).and_then(|v| v.checked_mul(2)).is_none_or(|v| v > MAX_BASIS_WORK) {
        return Err(Error::invalid(
            "sos",
            format!("{} sections hold 2 x {} x {cells} values of filter state; at most 2^28 values (2 GiB) are allowed", sos.len(), sos.len()),
        ));
    }
    // z0, z1: the two state values of every section (section-major, then cell): separate
    // arrays, so that the recursion, independent from cell to cell, runs in vector lanes.
    let mut z0 = vec![0.0f64; sos.len() * cells];
    let mut z1 = vec![0.0f64; sos.len() * cells];
    let mut x = vec![0.0; cells];
    let mut next = 0usize;
    let last = match rows.last() {
        Some(&r) => r,
        None => return Ok(()),
    };
    let mut filt = |t: usize, x: &mut [f64]| {
        for (s, q) in sos.iter().enumerate() {
            let za = &mut z0[s * cells..(s + 1) * cells];
            let zb = &mut z1[s * cells..(s + 1) * cells];
            if t == 0 {
                // Steady state for a held input x0: y = dc x0, z0 = (dc - b0) x0, z1 = (b2 - a2 dc) x0.
                let dc = (q.b0 + q.b1 + q.b2) / (1.0 + q.a1 + q.a2);
                let (c0, c1) = (dc - q.b0, q.b2 - q.a2 * dc);
                for ((a, b), &xc) in za.iter_mut().zip(zb.iter_mut()).zip(x.iter()) {
                    *a = c0 * xc;
                    *b = c1 * xc;
                }
            }
            for ((a, b), xc) in za.iter_mut().zip(zb.iter_mut()).zip(x.iter_mut()) {
                let xi = *xc;
                let y = q.b0 * xi + *a;
                *a = q.b1 * xi - q.a1 * y + *b;
                *b = q.b2 * xi - q.a2 * y;
                *xc = y;
            }
        }
    };
    let upto = &u[..=last];
    if sos.is_empty() {
        // no filter: only the rows asked for are formed
        let mut ask = 0usize;
        return for_each_row(
            upto,
            n,
            u_min,
            u_max,
            initial,
            |t| {
                let hit = ask < rows.len() && rows[ask] == t;
                ask += usize::from(hit);
                hit
            },
            |_, row| {
                out[next * cells..(next + 1) * cells].copy_from_slice(row);
                next += 1;
            },
        );
    }
    for_each_row(upto, n, u_min, u_max, initial, |_| true, |t, row| {
        x.copy_from_slice(row);
        filt(t, &mut x);
        if next < rows.len() && rows[next] == t {
            out[next * cells..(next + 1) * cells].copy_from_slice(&x);
            next += 1;
        }
    })
}
