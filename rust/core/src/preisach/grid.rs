//! The density kernel: a piecewise-uniform density on an `n x n` grid, the exact Everett
//! integral from one record per cell pair, and the constructor [`Preisach::from_density`].

use super::stack::{FastCache, Ops, Slot, KIND};
use super::{check_len, check_total, Kernel, Preisach, MAX_TOTAL_WEIGHT};
use crate::denormal::{flush_subnormal, flushed};
use crate::error::{check_finite, Error};

#[derive(Debug)]
pub(super) struct GridKernel {
    pub(super) n: usize,
    pub(super) lo: f64,
    pub(super) inv_h: f64,
    /// Per cell pair (i, j), n >= i >= j, at the triangular index `tri(i, j)` (noisy inputs read
    /// the table at random, one record per sample: one cache line each). For i > j:
    /// `[S, w, R, C, d_j, d_i, 0, 0]` with `S` the mass of the whole cells strictly between rows
    /// j and i (`j < j' <= i' < i`),
    /// `w = w[i][j]` (the corner), `R = sum_{j < j' < i} w[i][j']` (row i between the two cells),
    /// `C = sum_{j < i' < i} w[i'][j]` (column j between them), `d_j`, `d_i` the diagonal masses
    /// of the two cells. The reversible part between the cells is folded in: `S` takes the
    /// reversible mass of cells j + 1..i, `R` that of cell i, `C` that of cell j. The fixed
    /// entry's line sum is at offset `2 + mi`, the top's at `3 - mi`, the top's diagonal mass at
    /// `4 + mi` and the fixed entry's at `5 - mi` (`mi` = 1 when the top is the maximum of the
    /// pair): the kind picks an address, not values. For i = j (two keys in one cell):
    /// `[d_i, reversible mass of cell i, 0, ...]`. Cell n (the top edge alone, key n) has no
    /// mass of its own: keys need no clamp.
    pub(super) rec: Vec<Record>,
    /// `row[i]`: the address of record (i, 0) (the x86-64 noisy loop's table of `tri`). `rec` is
    /// never changed after construction and the kernel is not `Clone`, so its buffer stays put.
    pub(super) row: Vec<usize>,
}

#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(super) struct Record(pub(super) [f64; 8]);

/// Index of cell pair (i, j), i >= j, in a row-major lower triangle with its diagonal.
#[inline(always)]
pub(super) fn tri(i: usize, j: usize) -> usize {
    (i * (i + 1)) / 2 + j
}

/// The stack capacity of a grid of n cells a side unless set otherwise: `4 N + 64` entries
/// (saturating: a grid that large is refused before anything is built for it).
pub(super) fn default_capacity(n: usize) -> usize {
    n.saturating_mul(4).saturating_add(64)
}

/// `x` truncated towards zero, for x in i32 range: the saturating `as` (0 for NaN, i32::MIN for
/// -inf). Keys of a grid lie in [0, n] (cell n holds the top edge alone). On x86-64 the bare
/// conversion instruction takes its place (x86_64.rs), which gives the same for every key.
#[cfg(any(not(target_arch = "x86_64"), feature = "portable"))]
#[inline(always)]
pub(super) fn trunc_i32(x: f64) -> i32 {
    x as i32
}
#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
pub(super) use super::x86_64::trunc_i32;

impl GridKernel {
    /// Grid coordinate of a clamped input: x in [0, n].
    #[inline(always)]
    pub(super) fn coord(&self, v: f64) -> f64 {
        (v - self.lo) * self.inv_h
    }

    /// The terms of the Everett mass for a top of kind `mi` in cell `ck` above entry `b` in
    /// another cell (see [`GridKernel::top`]): `(a0, a1, d)`, `a0` and `a1` from the entry below
    /// and the cells between, `d` the top's diagonal mass.
    #[inline(always)]
    pub(super) fn pair_terms(&self, mi: usize, ck: usize, b: &Slot) -> (f64, f64, f64) {
        let cb = b.cell as usize;
        let (i, j) = (ck.max(cb), ck.min(cb));
        debug_assert!(j < i && i <= self.n && mi < 2);
        // SAFETY: cells lie in [0, n] (keys do; the sentinel's is 0) and j <= i, so
        // tri(i, j) < (n + 1) (n + 2) / 2 = rec.len(); mi <= 1, so the offsets lie in 2..=5.
        let (r, cf, cm, dm, dz) = unsafe {
            let r = &self.rec.get_unchecked(tri(i, j)).0;
            let mi = mi & 1;
            (r, *r.get_unchecked(2 + mi), *r.get_unchecked(3 - mi), *r.get_unchecked(4 + mi), *r.get_unchecked(5 - mi))
        };
        let z = b.z;
        (r[0] + z * (cf + z * dz), cm + z * r[1], dm)
    }

    /// The stack entry of a new top: kind `mi` (1 for a maximum), key `k` (`ck_raw` its
    /// truncation), clamped input `v`, above entry `b`. Its output is the output at `b` plus
    /// `2 s E`, E the mass of `{lo <= beta <= alpha <= hi}` between the two keys (relays that
    /// the move from `b` to the top switched), s = +1 for a maximum, -1 for a minimum.
    ///
    /// With the top's moving fraction x (from its cell's bottom for a maximum, from its top for
    /// a minimum) and the fixed entry's fraction z measured the same way for its kind,
    /// `E = a0 + x (a1 + x d)`: a quadratic in x, and the output is evaluated as
    /// `(y_b + 2 s a0) + 2 s x (a1 + x d)`, which is bitwise the fast path's quadratic in
    /// `k - base` (the factors s and 2 s are exact), so both paths agree to the bit. Two keys
    /// in one cell meet inside its diagonal triangle: `E = dd (dd d + rv)`, dd = |k - key_b|.
    #[inline(always)]
    pub(super) fn top(&self, mi: usize, k: f64, ck_raw: i32, v: f64, b: &Slot) -> Slot {
        self.top_of_kind(mi, KIND[mi & 1], k, ck_raw, v, b)
    }

    /// [`GridKernel::top`] with the kind's row of [`KIND`] given (read once per sample).
    #[inline(always)]
    pub(super) fn top_of_kind(&self, mi: usize, kind: [f64; 4], k: f64, ck_raw: i32, v: f64, b: &Slot) -> Slot {
        let ck = ck_raw;
        let [s, s2, edge, _] = kind;
        let x = s * (k - (ck as f64 + edge));
        let ck = ck as usize;
        let y = if ck as i64 == b.cell {
            // SAFETY: ck <= n, so tri(ck, ck) < rec.len() (keys lie in [0, n], so ck_raw >= 0).
            let r = unsafe { &self.rec.get_unchecked(tri(ck, ck)).0 };
            let (dm, rvm) = (r[0], r[1]);
            let dd = s * (k - b.key);
            b.y + s2 * (dd * (dd * dm + rvm))
        } else {
            let (a0, a1, dm) = self.pair_terms(mi, ck, b);
            (b.y + s2 * a0) + s2 * (x * (a1 + x * dm))
        };
        Slot { skey: k * s, val: v, key: k, y, z: x, cell: ck as i64 }
    }

    /// The quadratic of [`GridKernel::top`] for a top of kind `mi` while it moves on inside its
    /// cell, and the key where that stops (the cell's edge or the previous extremum of its kind,
    /// signed key `sprev`). None when the top shares its cell with the entry below.
    #[inline(always)]
    pub(super) fn cache(&self, mi: usize, top: &Slot, b: &Slot, sprev: f64) -> Option<FastCache> {
        if top.cell == b.cell {
            return None;
        }
        let (a0, a1, dm) = self.pair_terms(mi, top.cell as usize, b);
        let [d, s2, edge, _] = KIND[mi & 1];
        let base = top.cell as f64 + edge;
        let y = [b.y + s2 * a0, 2.0 * a1, s2 * dm];
        // A maximum continues below min(next cell, previous maximum), a minimum above
        // max(its cell's bottom, previous minimum), both strictly: x in [c, c + 1) with c the
        // top's cell, and no wipe; keys stay below n (inputs above u_max are clamped there).
        let c = top.cell as f64;
        let edge = if mi == 1 { (c + 1.0).min(self.n as f64) } else { c.next_down() };
        let e = d * edge;
        let lim = d * if sprev < e { sprev } else { e };
        Some(FastCache { base, y, lim, dir: d })
    }

    /// The moving fraction of a top (of kind `mi`) after the fast path moved its key.
    #[inline(always)]
    pub(super) fn refresh(&self, mi: usize, top: &mut Slot) {
        let [s, _, edge, _] = KIND[mi & 1];
        top.z = s * (top.key - (top.cell as f64 + edge));
        top.skey = top.key * s;
    }
}

pub(super) struct GridOps<'a> {
    pub(super) k: &'a GridKernel,
}

impl Ops for GridOps<'_> {
    const FAST: bool = true;
    #[inline(always)]
    fn kmax(&self, v: f64) -> f64 {
        self.k.coord(v)
    }
    #[inline(always)]
    fn kmin(&self, v: f64) -> f64 {
        self.k.coord(v)
    }
    #[inline(always)]
    fn top(&self, is_max: bool, k: f64, v: f64, b: &Slot) -> Slot {
        self.k.top(is_max as usize, k, trunc_i32(k), v, b)
    }
    #[inline(always)]
    fn memoryless(&self, _v: f64, _top: &Slot) -> f64 {
        0.0
    }
    #[inline(always)]
    fn cache(&self, is_max: bool, top: &Slot, b: &Slot, sprev: f64) -> Option<FastCache> {
        self.k.cache(is_max as usize, top, b, sprev)
    }
    #[inline(always)]
    fn refresh(&self, is_max: bool, top: &mut Slot) {
        self.k.refresh(is_max as usize, top)
    }
}

impl Preisach {
    /// A density on a uniform `n x n` grid over `[u_min, u_max]^2`: `weights[i * n + j]` is the
    /// mass of cell i along alpha, j along beta (only `i >= j` may be non-zero), spread uniformly
    /// over the cell's part with `alpha >= beta`. Starts in negative saturation.
    pub fn from_density(weights: &[f64], n: usize, u_min: f64, u_max: f64) -> Result<Self, Error> {
        Self::from_density_with(weights, None, n, u_min, u_max)
    }

    /// [`from_density`](Self::from_density) with an optional reversible part: `reversible[i]` is
    /// mass on `alpha = beta`, spread uniformly along cell i's diagonal (a single-valued curve).
    pub fn from_density_with(
        weights: &[f64],
        reversible: Option<&[f64]>,
        n: usize,
        u_min: f64,
        u_max: f64,
    ) -> Result<Self, Error> {
        if n == 0 {
            return Err(Error::invalid("n", "must be >= 1"));
        }
        // Subnormal weights and limits are taken as zero (`denormal::flush_subnormal`).
        let (u_min, u_max) = (flush_subnormal(u_min), flush_subnormal(u_max));
        let (weights, reversible) = (flushed(weights), reversible.map(flushed));
        let (weights, reversible) = (&weights[..], reversible.as_deref());
        if !u_min.is_finite() {
            return Err(Error::invalid("u_min", format!("must be finite, got {u_min}")));
        }
        if !u_max.is_finite() {
            return Err(Error::invalid("u_max", format!("must be finite, got {u_max}")));
        }
        if !(u_min < u_max) {
            return Err(Error::invalid("u_max", format!("must be > u_min ({u_max} <= {u_min})")));
        }
        // Keys are (u - u_min) n / (u_max - u_min): both factors must be finite, or a key could be
        // inf * 0 = NaN (and index no cell).
        let width = u_max - u_min;
        if !width.is_finite() || !(n as f64 / width).is_finite() {
            return Err(Error::invalid(
                "u_max",
                format!("u_max - u_min = {width:e} is too {} for a grid of {n} cells", if width.is_finite() { "narrow" } else { "wide" }),
            ));
        }
        let nn = n.checked_mul(n).ok_or_else(|| Error::invalid("n", "too large"))?;
        if weights.len() != nn {
            return Err(Error::shape("weights", format!("({n}, {n})"), format!("{} values", weights.len())));
        }
        check_finite("weights", weights)?;
        for (k, &w) in weights.iter().enumerate() {
            let (i, j) = (k / n, k % n);
            if w < 0.0 {
                return Err(Error::invalid_at("weights", k, format!("cell ({i}, {j}) must be >= 0, got {w}")));
            }
            if j > i && w != 0.0 {
                return Err(Error::invalid_at(
                    "weights",
                    k,
                    format!("cell ({i}, {j}) is above the diagonal (i < j) and must be 0, got {w}"),
                ));
            }
        }
        let (rev, rev_pre) = match reversible {
            None => (Vec::new(), Vec::new()),
            Some(r) => {
                check_len("reversible", r, n, "the grid size n")?;
                check_finite("reversible", r)?;
                if let Some(k) = r.iter().position(|&x| x < 0.0) {
                    return Err(Error::invalid_at("reversible", k, format!("must be >= 0, got {}", r[k])));
                }
                let mut pre = vec![0.0; n + 1];
                for i in 0..n {
                    pre[i + 1] = pre[i] + r[i];
                }
                (r.to_vec(), pre)
            }
        };
        let (rev, rev_pre) = if rev.is_empty() { (vec![0.0; n], vec![0.0; n + 1]) } else { (rev, rev_pre) };
        // The total below is the grid's sum plus the reversible sum, each in this order.
        let grid_total = check_total("weights", weights, 0.0, "the cell masses")?;
        let rev_total = check_total("reversible", &rev, 0.0, "the reversible masses")?;
        if !crate::headroom::within(grid_total + rev_total, MAX_TOTAL_WEIGHT) {
            check_total("reversible", &rev, grid_total, "the cell masses and then the reversible masses")?;
        }
        let wt = |i: usize, j: usize| if i < n && j < n { weights[i * n + j] } else { 0.0 };
        // P[i][j]: mass of the whole cells i' < i, j' < j (2-D prefix, (n + 1) x (n + 1)).
        let s = n + 1;
        let mut pf = vec![0.0; s * s];
        for i in 0..n {
            for j in 0..n {
                pf[(i + 1) * s + j + 1] = pf[i * s + j + 1] + pf[(i + 1) * s + j] - pf[i * s + j] + wt(i, j);
            }
        }
        // Cell n holds the top edge alone (key n): no mass of its own, so the same formulas hold
        // there and keys need no clamp.
        let rev_at = |i: usize| if i < n { rev[i] } else { 0.0 };
        let mut rec = vec![Record([0.0; 8]); (n + 1) * (n + 2) / 2];
        for i in 0..=n {
            rec[tri(i, i)].0[..2].copy_from_slice(&[wt(i, i), rev_at(i)]);
        }
        for i in 1..=n {
            // R(i, j) = sum_{j < j' < i} w[i][j'], built from the diagonal leftwards.
            let mut r = 0.0;
            for j in (0..i).rev() {
                // Cells j < j' <= i' < i: rows below i, columns right of j (none of them lies
                // above the diagonal for rows <= j).
                let whole = pf[i * s + n] - pf[i * s + j + 1];
                let rr = r + rev_at(i);
                let d = [wt(j, j), wt(i, i)];
                rec[tri(i, j)] = Record([whole + (rev_pre[i] - rev_pre[j + 1]), wt(i, j), rr, 0.0, d[0], d[1], 0.0, 0.0]);
                r += wt(i, j);
            }
        }
        for j in 0..n {
            // C(i, j) = sum_{j < i' < i} w[i'][j], built from the diagonal downwards.
            let mut c = 0.0;
            for i in j + 1..=n {
                rec[tri(i, j)].0[3] = c + rev[j];
                c += wt(i, j);
            }
        }
        let total = weights.iter().sum::<f64>() + rev.iter().sum::<f64>();
        let row = (0..=n).map(|i| rec.as_ptr() as usize + tri(i, 0) * std::mem::size_of::<Record>()).collect();
        let kern = GridKernel { n, lo: u_min, inv_h: n as f64 / (u_max - u_min), rec, row };
        Ok(Self::build(Kernel::Grid(kern), u_min, u_max, total, default_capacity(n)))
    }
}
