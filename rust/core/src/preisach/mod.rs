//! The Preisach hysteresis operator: a stack of alternating dominant extrema with wiping-out,
//! evaluated through the Everett function.
//!
//! # Model
//! A relay with thresholds `alpha >= beta` is +1 once `u >= alpha` and -1 once `u <= beta`; the
//! output is `y = sum_k w_k r_k = 2 mu(S+) - W`, where `S+` is the set of relays that are up,
//! `mu` the (discrete or continuous) weight and `W` the total weight.
//!
//! # Memory
//! After any input history, `S+` is a staircase in the (alpha, beta) half-plane:
//! `S+ = union_k {alpha <= M_k, beta < m_k}` where `M_1 > M_2 > ...` are the dominant maxima and
//! `m_1 < m_2 < ...` the dominant minima that followed them (the last one is the current input;
//! while rising the last maximum has no minimum after it, i.e. `m = +inf`). We keep exactly that
//! sequence on a stack, oldest first, above a sentinel minimum at -inf (negative saturation):
//! `s = [-inf, M_1, m_1, M_2, m_2, ...]`; the top is the live extremum (the current input).
//! * Same direction as the top: the top moves with the input.
//! * A reversal: the input is pushed as a new extremum.
//! * Wiping-out: a rising input that reaches the previous maximum (`u >= M_k`) removes the pair
//!   `(M_k, m_k)`; a falling input that reaches the previous minimum (`u <= m_k`) removes the pair
//!   `(m_k, M_{k+1})`. Equality wipes: the region is then the same, and the stack stays minimal.
//!
//! A move of the input from an extremum `e` to `x` without wiping switches exactly the relays of
//! `{e <= beta <= alpha <= x}` (rising) or `{x <= beta <= alpha <= e}` (falling); with `E` the
//! mass of that triangle (the Everett function in this threshold convention), the output is
//! `y(x) = y(e) + 2 s E`, s = +1 rising, -1 falling, and a wipe only changes which entry `e` is
//! (the dominant one left below the top). So each stack entry stores the output at its turning
//! point (the sentinel: `-W`), and a sample costs one Everett evaluation plus the amortised pops:
//! O(1) amortised, the output updated incrementally, no allocation (the stack is preallocated).
//! The stored outputs depend only on the turning points (each is the evaluation from the entry
//! below it), so a memory restored from its turning points continues bitwise as the original.
//!
//! # Everett evaluation
//! * Relays: a relay's state depends on a maximum only through the number of distinct `alpha`
//!   values `<= M` (its *class*), and on a minimum through the number of distinct `beta` values
//!   `< m`. The stack stores those classes, `E` is two lookups in a prefix-sum table over
//!   (alpha class, beta class), and the live input costs one binary search. Wiping compares
//!   classes, so extrema that no relay tells apart are merged *exactly*: the stack never holds
//!   more than `2 min(n_alpha, n_beta) + 3` entries. When the full table would exceed
//!   [`RELAY_TABLE_LIMIT`] entries, only every `B`-th row is tabulated and the remainder is summed
//!   relay by relay (still exact, slower). Memoryless relays (`alpha == beta`) are kept apart.
//! * Densities on an `N x N` grid: cell `(i, j)` (i along alpha, j along beta, `i >= j`) spreads
//!   its mass uniformly over its part with `alpha >= beta` (diagonal cells are triangles). `E` is
//!   the exact integral: for keys in cells `i > j` the whole cells between them, the partial row
//!   and column, the corner cell and both diagonal triangles, from one 32-byte record per cell
//!   pair and the two diagonal masses (a quadratic in the top's fraction in its cell, see
//!   `GridKernel::top`); for two keys in one cell, the triangle between them. O(1) per evaluation, continuous in the input. An
//!   optional reversible part (mass on `alpha = beta`, uniform along each cell's diagonal) is a
//!   set of relays on the diagonal: it enters `E` through the same record.
//!   A slow input stays in one cell for many samples, where the output is a cached quadratic
//!   (`FastCache`); an input that reverses nearly every sample (noise) is processed in runs
//!   (`Stack::noisy_run`) whose bookkeeping is branch-free. Every path computes each output with
//!   the same operations on the same memory (the quadratic is the general formula with its exact
//!   factors moved), so outputs are bitwise independent of chunking and of the path taken.
//!
//! # Saturation of the input
//! Inputs are clamped to `[u_min, u_max]` before they reach the memory. For a density these are
//! the grid limits (outside them the operator is saturated); for relays they are
//! `[min(beta), max(alpha)]`, outside which no relay changes, so the clamp is exact. NaN inputs
//! are ignored by the core (the Python layer refuses them before any state changes).
//!
//! # Chatter tolerance and the stack bound (densities)
//! A density can tell every extremum apart, so a decaying oscillation could grow the stack
//! without bound. Two rules keep it bounded. Both merge a loop into the one around it: removing
//! two consecutive entries of the stack keeps it alternating and changes the state only inside
//! the rectangle spanned by the removed extrema and their neighbours of the same kind.
//! * `chatter_tol` (default 0: exact): when a reversal arrives and the extremum being left, `c`,
//!   lies within `chatter_tol` of the previous extremum of its kind, `a` (near-equal extrema),
//!   `c` and the extremum before it, `b`, are dropped and the input continues from `a`. The
//!   error is the mass of `{c < alpha <= a, b <= beta < u}` (falling input; mirrored when
//!   rising), inside a strip of width `chatter_tol` beside the dominant `a`, which is kept, so
//!   repeated merges do not drift. Stored maxima then differ by more than the tolerance, and so
//!   do minima: the stack holds at most `2 (u_max - u_min) / chatter_tol + 3` entries.
//! * `capacity` (default `4 N + 64` entries): when a reversal arrives and the stack is full, the
//!   consecutive pair of entries spanning the smallest rectangle (the tightest loop anywhere in
//!   the memory) is merged, and the entries above it are re-evaluated: O(capacity), rare.
//!   Ordinary signals never reach the default bound; relays never need it (their bound is
//!   exact).

use std::sync::Arc;

use crate::error::{check_finite, Error};

/// Above this many (alpha class x beta class) entries, the relay table keeps only every B-th
/// alpha row (and sums the remaining relays one by one) so memory stays bounded.
pub const RELAY_TABLE_LIMIT: usize = 1 << 22;

/// Largest stack capacity accepted (entries), and the longest demagnetising history: beyond them
/// a request is far more likely a mistake than a need, and the allocation could abort.
pub const MAX_CAPACITY: usize = 1 << 24;

/// How the operator starts (and where `reset` returns to).
#[derive(Clone, Debug, PartialEq)]
pub enum Initial {
    /// Every relay -1 (the default).
    Negative,
    /// Every relay +1 (as after the input reached `u_max`).
    Positive,
    /// AC-demagnetised: the input history `c + A_k (-1)^k` with amplitudes `A_k` decreasing
    /// linearly from the half range to 0 in `steps` turning points around the centre `c` of
    /// `[u_min, u_max]`. The staircase then approximates the line `alpha + beta = 2 c`.
    Demagnetised { steps: usize },
    /// An input history, applied from negative saturation (its dominant extrema are kept).
    Points(Vec<f64>),
}

/// A full copy of the memory: the turning points, oldest first (the first is a maximum, they
/// alternate, the last is the current input).
#[derive(Clone, Debug, PartialEq)]
pub struct PreisachState {
    pub points: Vec<f64>,
}

#[derive(Debug)]
struct RelayKernel {
    /// Distinct alpha values, ascending.
    au: Vec<f64>,
    /// Distinct beta values, ascending.
    bu: Vec<f64>,
    /// Every `block`-th alpha class row of the prefix table, each `bu.len() + 1` wide:
    /// `table[r * stride + j] = sum w_k [alpha class of k < r * block] [beta class of k < j]`.
    table: Vec<f64>,
    stride: usize,
    block: usize,
    /// Relays sorted by alpha class (CSR by alpha class), for the rows between tabulated ones.
    start: Vec<usize>,
    rel_beta: Vec<usize>,
    rel_w: Vec<f64>,
    /// Relays with alpha == beta are memoryless (+1 iff u >= alpha: the up rule wins at
    /// equality), kept apart: distinct thresholds ascending and the cumulative weight
    /// `diag_cum[k] = sum of weights with threshold < diag_t[k]` (length + 1).
    diag_t: Vec<f64>,
    diag_cum: Vec<f64>,
}

impl RelayKernel {
    #[inline(always)]
    fn key_max(&self, v: f64) -> f64 {
        self.au.partition_point(|&a| a <= v) as f64
    }
    #[inline(always)]
    fn key_min(&self, v: f64) -> f64 {
        self.bu.partition_point(|&b| b < v) as f64
    }
    /// mu{alpha class < ia, beta class < jb}.
    #[inline(always)]
    fn g(&self, ia: f64, jb: f64) -> f64 {
        let ia = ia as usize;
        let jb = jb as usize;
        if self.block == 1 {
            return self.table[ia * self.stride + jb];
        }
        let r = ia / self.block;
        let mut s = self.table[r * self.stride + jb];
        for k in self.start[r * self.block]..self.start[ia] {
            if self.rel_beta[k] < jb {
                s += self.rel_w[k];
            }
        }
        s
    }
}

#[derive(Debug)]
struct GridKernel {
    n: usize,
    lo: f64,
    inv_h: f64,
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
    rec: Vec<Record>,
    /// `row[i]`: the address of record (i, 0) (the x86-64 noisy loop's table of `tri`). `rec` is
    /// never changed after construction and the kernel is not `Clone`, so its buffer stays put.
    row: Vec<usize>,
}

#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Record([f64; 8]);

/// Index of cell pair (i, j), i >= j, in a row-major lower triangle with its diagonal.
#[inline(always)]
fn tri(i: usize, j: usize) -> usize {
    (i * (i + 1)) / 2 + j
}

/// `x` truncated towards zero, for x in i32 range; NaN and values out of range give a value
/// <= 0 (i32::MIN on x86-64: the bare conversion instruction, without the fix-ups Rust's
/// saturating `as` adds; elsewhere the saturating `as`, which gives 0 for NaN and i32::MIN for
/// -inf). Keys of a grid lie in [0, n] (cell n holds the top edge alone).
#[inline(always)]
fn trunc_i32(x: f64) -> i32 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: SSE2 is part of x86-64; the instruction is defined for every input.
        unsafe { std::arch::x86_64::_mm_cvttsd_si32(std::arch::x86_64::_mm_set_sd(x)) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        x as i32
    }
}

/// `x` clamped to [lo, hi] for a non-NaN x, as one compare-select each (Rust's `min`/`max`
/// add NaN fix-ups).
#[inline(always)]
fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    let x = if x < hi { x } else { hi };
    if x > lo {
        x
    } else {
        lo
    }
}

/// Picked by index with the kind of an extremum (`[minimum, maximum]`) rather than built or
/// selected per sample (the kind is random for noise; LLVM turns selects of floats back into
/// branches): per kind the direction s, 2 s, and where the moving fraction of a top is
/// measured from relative to its cell (the cell's bottom for a maximum, its top for a
/// minimum). One table: one base address on the noisy path.
/// Rows of four (32 bytes) so that the noisy loop addresses a row with the kind times 8, scaled.
static KIND: [[f64; 4]; 2] = [[-1.0, -2.0, 1.0, 0.0], [1.0, 2.0, 0.0, 0.0]];

/// The direction of a kind of extremum (`mi` = 1 for a maximum).
#[inline(always)]
fn sign(mi: usize) -> f64 {
    KIND[mi & 1][0]
}

impl GridKernel {
    /// Grid coordinate of a clamped input: x in [0, n].
    #[inline(always)]
    fn coord(&self, v: f64) -> f64 {
        (v - self.lo) * self.inv_h
    }

    /// The terms of the Everett mass for a top of kind `mi` in cell `ck` above entry `b` in
    /// another cell (see [`GridKernel::top`]): `(a0, a1, d)`, `a0` and `a1` from the entry below
    /// and the cells between, `d` the top's diagonal mass.
    #[inline(always)]
    fn pair_terms(&self, mi: usize, ck: usize, b: &Slot) -> (f64, f64, f64) {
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
    fn top(&self, mi: usize, k: f64, ck_raw: i32, v: f64, b: &Slot) -> Slot {
        self.top_of_kind(mi, KIND[mi & 1], k, ck_raw, v, b)
    }

    /// [`GridKernel::top`] with the kind's row of [`KIND`] given (read once per sample).
    #[inline(always)]
    fn top_of_kind(&self, mi: usize, kind: [f64; 4], k: f64, ck_raw: i32, v: f64, b: &Slot) -> Slot {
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
    fn cache(&self, mi: usize, top: &Slot, b: &Slot, sprev: f64) -> Option<FastCache> {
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
    fn refresh(&self, mi: usize, top: &mut Slot) {
        let [s, _, edge, _] = KIND[mi & 1];
        top.z = s * (top.key - (top.cell as f64 + edge));
        top.skey = top.key * s;
    }
}

#[derive(Debug)]
enum Kernel {
    Relays(RelayKernel),
    Grid(GridKernel),
}

/// One stack entry. The output at the turning point (`y`) is what the memory above it builds
/// on; the grid's cell data of the entry (its fraction in the orientation of its kind, its cell)
/// are kept so that an entry above it needs no conversion of this key. One
/// cache line per entry: a sample reads one line below the top and writes the buried top.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
struct Slot {
    /// Signed key for the wipe tests: the key for a maximum, minus the key for a minimum, so one
    /// compare `signed key >= skey of entry t - 2` tests either kind. +inf for the sentinel and
    /// the padding below it (never wiped).
    skey: f64,
    /// The (clamped) input at the turning point.
    val: f64,
    /// Relay class (relays) or grid coordinate (densities); 0 for the sentinel.
    key: f64,
    /// Hysteretic output with the input at this turning point (the memoryless relays apart).
    y: f64,
    /// Grid: the entry's fraction in its cell, measured in the orientation of its kind (see
    /// [`GridKernel::top`]), and the cell.
    z: f64,
    cell: i64,
}

impl Slot {
    const PAD: Slot = Slot { skey: f64::INFINITY, val: f64::NEG_INFINITY, key: 0.0, y: 0.0, z: 1.0, cell: 0 };
}

/// Slots below the sentinel (entry 0 is slot PAD): the wipe tests read two levels below the top
/// without bounds arithmetic.
const PAD: usize = 4;

/// Per-kernel operations used by the generic sample loop (monomorphised per kernel, so the
/// match on the kernel happens once per block, not once per sample).
trait Ops {
    fn kmax(&self, v: f64) -> f64;
    fn kmin(&self, v: f64) -> f64;
    /// The stack entry of a new top of kind `is_max` with key k (clamped input v) above entry b,
    /// its output included (see [`GridKernel::top`]).
    fn top(&self, is_max: bool, k: f64, v: f64, b: &Slot) -> Slot;
    /// Output of the memoryless relays at the (clamped) input v: `2 mu(up) - their weight`.
    fn memoryless(&self, v: f64) -> f64;
    /// Whether `cache` may return a quadratic (and keys are affine in the input).
    const FAST: bool;
    /// The output as a quadratic in the top's key while it stays in its grid cell (see
    /// [`FastCache`]); `sprev` is the signed key of the previous extremum of the top's kind.
    fn cache(&self, _is_max: bool, _top: &Slot, _b: &Slot, _sprev: f64) -> Option<FastCache> {
        None
    }
    /// Bring a top moved by the fast path up to date (its key and value are).
    fn refresh(&self, _is_max: bool, _top: &mut Slot) {}
}

struct RelayOps<'a>(&'a RelayKernel);
struct GridOps<'a> {
    k: &'a GridKernel,
}

impl Ops for RelayOps<'_> {
    const FAST: bool = false;
    #[inline(always)]
    fn kmax(&self, v: f64) -> f64 {
        self.0.key_max(v)
    }
    #[inline(always)]
    fn kmin(&self, v: f64) -> f64 {
        self.0.key_min(v)
    }
    #[inline(always)]
    fn top(&self, is_max: bool, k: f64, v: f64, b: &Slot) -> Slot {
        // Relays switched by the move from b: alpha class below the maximum's key and beta
        // class at or above the minimum's.
        let r = self.0;
        let h = |ka: f64| r.g(ka, r.bu.len() as f64);
        let e = if is_max { h(k) - r.g(k, b.key) } else { h(b.key) - r.g(b.key, k) };
        let mi = is_max as usize;
        let [s, s2, _, _] = KIND[mi];
        Slot { skey: k * s, val: v, key: k, y: b.y + s2 * e, z: 0.0, cell: 0 }
    }
    #[inline(always)]
    fn memoryless(&self, v: f64) -> f64 {
        let k = &self.0;
        match k.diag_cum.last() {
            Some(&w) if !k.diag_t.is_empty() => 2.0 * k.diag_cum[k.diag_t.partition_point(|&t| t <= v)] - w,
            _ => 0.0,
        }
    }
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
    fn memoryless(&self, _v: f64) -> f64 {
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

/// The streaming Preisach operator. Cloning shares the (immutable) Everett tables.
#[derive(Clone, Debug)]
pub struct Preisach {
    kern: Arc<Kernel>,
    lo: f64,
    hi: f64,
    total: f64,
    tol: f64,
    /// The stack: `PAD` slots of padding, then the sentinel (entry 0), then the extrema; `cap`
    /// entries in all, the live part `len`. The top's slot is written back after each call.
    st: Vec<Slot>,
    len: usize,
    y: f64,
    /// The memory `reset` returns to.
    init: Vec<f64>,
    fc: FastCache,
}

/// The stack during a block. The top (live extremum) is kept in registers and written to the
/// slots only when a reversal buries it or the block ends.
struct Stack<'a> {
    s: &'a mut [Slot],
    /// Index of the top (0 = the sentinel alone: negative saturation).
    t: usize,
    top: Slot,
    lo: f64,
    hi: f64,
    /// Wipe slack in key units: 0 for relays (classes are compared exactly), `chatter_tol`
    /// in grid coordinates for a density.
    tol: f64,
    /// The output (the top's plus the memoryless relays').
    y: f64,
    fc: FastCache,
}

/// Between reversals a slowly moving input stays in one grid cell for many samples, and there
/// the output is a fixed quadratic in the input. `FastCache` holds it; a sample that continues
/// the top's direction, stays in the cell and cannot wipe costs one affine map, two compares and
/// a quadratic, bitwise the value of the general evaluation. The cache is a function of the
/// memory alone (rebuilt after every sample that is not in it), so outputs do not depend on
/// chunking, copies or state round trips.
#[derive(Clone, Copy, Debug, PartialEq)]
struct FastCache {
    /// With f = k - base the output is y0 + f (y1 + f y2).
    base: f64,
    y: [f64; 3],
    /// The fast path holds while the key moves on in the top's direction `dir` (+1 for a
    /// maximum, -1 for a minimum, 0 when there is no cache) and stays short of `lim`.
    lim: f64,
    dir: f64,
}

impl FastCache {
    const OFF: FastCache = FastCache { base: 0.0, y: [0.0; 3], lim: 0.0, dir: 0.0 };

    #[inline(always)]
    fn valid(&self) -> bool {
        self.dir != 0.0
    }

    /// Whether key x continues the top (key tk) inside the cached cell: tk < x < lim for a
    /// maximum, lim < x < tk for a minimum. Written for both kinds at once, without looking at
    /// the kind (random for noise, so a branch on it mispredicts half the time): the signs of
    /// the differences times `dir` (exact), both positive iff their minimum is. One compare and
    /// one branch, rarely taken on noise. With dir = 0 the products are 0 or NaN and `min`
    /// returns NaN only when both are, so nothing continues; a NaN x fails too.
    #[inline(always)]
    fn continues(&self, tk: f64, x: f64) -> bool {
        ((x - tk) * self.dir).min((self.lim - x) * self.dir) > 0.0
    }
}

#[inline(always)]
fn quad(c: &[f64; 3], f: f64) -> f64 {
    c[0] + f * (c[1] + f * c[2])
}

/// Pop the extrema a new top (index `t >= 1`, signed key `sk`) wipes out: pairs while
/// `sk >= skey` of entry t - 2; the padding and the sentinel stop it. The first two tests are
/// branch-free (how many pairs go is random for noise); a third wipe is rarer and loops.
#[inline(always)]
fn wipe(s: &[Slot], mut t: usize, sk: f64) -> usize {
    debug_assert!(t >= 1 && PAD + t < s.len());
    // SAFETY: PAD + t - 4 >= 0 for t >= 1 and PAD + t < s.len() (callers assert it).
    let at = |i: usize| unsafe { s.get_unchecked(PAD + i - 4).skey };
    let w1 = sk >= at(t + 2);
    let w2 = w1 & (sk >= at(t));
    t -= 2 * (w1 as usize + w2 as usize);
    if w2 {
        while sk >= at(t + 2) {
            t -= 2;
        }
    }
    t
}

impl Stack<'_> {
    #[inline(always)]
    fn slot(&self, i: usize) -> &Slot {
        &self.s[PAD + i]
    }

    /// The stack is full and a reversal to key `kv` arrives: merge the consecutive pair of
    /// entries whose loop is the smallest (the rectangle it spans between its neighbours, in
    /// key units; that rectangle is the error), shift the entries above it down and
    /// re-evaluate them. Rare and O(capacity).
    #[cold]
    #[inline(never)]
    fn compact<O: Ops>(&mut self, ops: &O, kv: f64) {
        let t = self.t;
        // The top and the pending reversal (as index t + 1); the sentinel counts as -inf (it
        // cannot go, so neither can the pair that would join it).
        let key_at = |i: usize, st: &Stack<'_>| {
            if i == 0 {
                f64::NEG_INFINITY
            } else if i == t {
                st.top.key
            } else if i == t + 1 {
                kv
            } else {
                st.slot(i).key
            }
        };
        let mut best = (f64::INFINITY, 0usize);
        for j in 1..t {
            // Removing (j, j + 1) joins j - 1 to j + 2; the error is the rectangle between
            // the levels of j and j + 2 (same kind) and of j - 1 and j + 1 (same kind).
            let a = (key_at(j, self) - key_at(j + 2, self)).abs();
            let b = (key_at(j + 1, self) - key_at(j - 1, self)).abs();
            let area = a * b;
            if area < best.0 {
                best = (area, j);
            }
        }
        let j = best.1.max(1);
        self.s[PAD + t] = self.top;
        for i in j..=t - 2 {
            self.s[PAD + i] = self.s[PAD + i + 2];
        }
        let t = t - 2;
        for i in j..=t {
            let (b, e) = (self.s[PAD + i - 1], self.s[PAD + i]);
            self.s[PAD + i] = ops.top(i % 2 == 1, e.key, e.val, &b);
        }
        self.t = t;
        self.top = self.s[PAD + t];
        self.y = self.top.y + ops.memoryless(self.top.val);
        self.fc = FastCache::OFF;
    }

    /// One input sample. Returns the output.
    #[inline(always)]
    fn step<O: Ops>(&mut self, ops: &O, u: f64) -> f64 {
        if O::FAST {
            // Keys are affine in u, so out-of-range and NaN inputs fail these compares and take
            // the slow path (which clamps or skips them).
            let x = ops.kmax(u);
            if self.fc.continues(self.top.key, x) {
                self.top.key = x;
                self.top.val = u;
                self.y = quad(&self.fc.y, x - self.fc.base);
                self.top.y = self.y;
                return self.y;
            }
        }
        self.step_slow(ops, u)
    }

    /// `step` past its fast path.
    #[inline(always)]
    fn step_slow<O: Ops>(&mut self, ops: &O, u: f64) -> f64 {
        // NaN fails both comparisons and would be clamped to lo by min/max: skip it.
        if u.is_nan() || u == self.top.val {
            return self.y;
        }
        let v = clamp(u, self.lo, self.hi);
        if v == self.top.val {
            return self.y;
        }
        let mut t = self.t;
        let top_is_max = t % 2 == 1;
        let rising = v > self.top.val;
        let k = if rising { ops.kmax(v) } else { ops.kmin(v) };
        let reversal = rising != top_is_max;
        if self.fc.valid() {
            ops.refresh(top_is_max, &mut self.top);
        }
        // Chatter: the top about to be buried lies within `tol` of the previous extremum of its
        // kind (never true for tol = 0, the stack being strictly dominant; the sentinel is no
        // extremum, so a minimum needs t >= 4).
        let chatter = (t >= 3) & (self.tol > 0.0) && {
            let a = self.slot(t - 2).key;
            if top_is_max {
                a - self.top.key <= self.tol
            } else {
                self.top.key - a <= self.tol
            }
        };
        if reversal & chatter {
            // Chatter: forget the innermost loop, i.e. the top and the extremum below it; the
            // new reversal continues from the dominant extremum below them (intact).
            t -= 2;
            self.top = *self.slot(t);
        } else if reversal & (t + 1 + PAD == self.s.len()) {
            self.t = t;
            self.compact(ops, k);
            t = self.t;
        }
        // On a reversal the top is buried and the input becomes the new top. Written without a
        // branch (the direction of noise is random): when the top just moves on, the slot is
        // the top's own and is overwritten when it is buried or the block ends.
        assert!(PAD + t + (reversal as usize) < self.s.len());
        self.s[PAD + t] = self.top;
        t += reversal as usize;
        t = wipe(self.s, t, k * sign(rising as usize));
        self.t = t;
        let b = self.s[PAD + t - 1];
        self.top = ops.top(rising, k, v, &b);
        self.y = self.top.y + ops.memoryless(v);
        self.fc = match ops.cache(rising, &self.top, &b, self.s[PAD + t - 2].skey) {
            Some(fc) => fc,
            None => FastCache::OFF,
        };
        self.y
    }

    /// A run of grid samples that move the memory (noise: a reversal nearly every sample).
    /// Returns how many samples of `u` it took (0 when the first sample is not one it
    /// handles); the caller takes the others one by one.
    ///
    /// The bookkeeping of `step_slow` on the slots alone, branch-free for the common cases
    /// (the kind of the top from the input direction, the wipe tests on signed keys, kind-
    /// dependent terms picked by index), and the new top's output straight from the entry
    /// below: the output of the entry just buried is the previous sample's, so each sample waits
    /// on one addition of the previous one, and the processor overlaps the rest. The same
    /// formulas as `step_slow` on the same memory: the results are bitwise the same.
    ///
    /// A run stops before a sample that repeats the input or is NaN (nothing moves), after one
    /// that moves on inside the top's cell (a slow input: the caller's in-cell loop takes over),
    /// when the stack might need compacting (the caller's `step_slow` does it) and at the end of
    /// `u`. Not for a chatter tolerance (the caller checks).
    #[inline(never)]
    fn noisy_run(&mut self, g: &GridKernel, u: &[f64], y: &mut [f64]) -> usize {
        let cap = self.s.len() - PAD;
        // t grows by at most one per sample: stop while a reversal cannot fill the stack.
        let nb = u.len().min(y.len()).min((cap - 1).saturating_sub(self.t + 1));
        if nb == 0 {
            return 0;
        }
        let t = self.t;
        let mut top = self.top;
        if self.fc.valid() {
            g.refresh(t % 2, &mut top);
        }
        // The top is written through to its slot by every sample, so that only the input and the
        // kind of the top stay in registers from one sample to the next (its cell is read back):
        // fewer live values, fewer spills in the loop. (The kind could be the parity of the top's
        // index, but that puts two more operations on the chain of the index from sample to
        // sample.)
        self.s[PAD + t] = top;
        let (vp, top_max) = (top.val, t % 2 == 1);
        // The row table holds addresses into `rec` (see `GridKernel::row`).
        debug_assert_eq!(g.row[0], g.rec.as_ptr() as usize);
        assert!(t < cap && nb + t + 1 < cap && u.len() >= nb && y.len() >= nb);
        let (s, lim) = (self.s.as_mut_ptr(), (self.lo, self.hi));
        // SAFETY: the bounds asserted above (see the loops).
        let (m, t) = unsafe {
            let (s, u, y) = (s.add(PAD), u.as_ptr(), y.as_mut_ptr());
            match () {
                #[cfg(target_arch = "x86_64")]
                () if !portable_only() => noisy_loop_x86(g, s, t, vp, top_max, lim, u, y, nb),
                () => noisy_loop(g, s, t, vp, top_max, lim, u, y, nb),
            }
        };
        if m > 0 {
            let top = self.s[PAD + t];
            self.t = t;
            self.top = top;
            self.y = top.y;
            let (b, sprev) = (self.s[PAD + t - 1], self.s[PAD + t - 2].skey);
            self.fc = g.cache(t % 2, &top, &b, sprev).unwrap_or(FastCache::OFF);
        }
        m
    }
}

/// The loop of [`Stack::noisy_run`] in Rust, for every target (and the reference of the x86-64
/// one in the tests): from top index `t` (written to its slot), the previous input `vp`, the kind
/// of the top, over `nb` samples at most. Returns the samples taken and the top index after them.
///
/// # Safety
/// `s` points at entry 0 of a stack with `PAD` slots below it and at least `t + nb + 2` entries;
/// `u` and `y` hold `nb` values; `lo`, `hi` are the grid's limits.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn noisy_loop(
    g: &GridKernel,
    s: *mut Slot,
    mut t: usize,
    mut vp: f64,
    mut top_max: bool,
    (lo, hi): (f64, f64),
    u: *const f64,
    y: *mut f64,
    nb: usize,
) -> (usize, usize) {
    let inv_h = g.inv_h;
    let mut m = 0;
    while m < nb {
        // Every slot index t + 1 and, for t >= 1, t - 4 >= -PAD lies in the stack (t grows by at
        // most one per sample).
        let u0 = *u.add(m);
        let v = clamp(u0, lo, hi);
        if u0.is_nan() || v == vp {
            break;
        }
        let rising = v > vp;
        let mi = rising as usize;
        // After a sample the top is a maximum exactly when the input rose.
        let reversal = rising != top_max;
        let ctop = (*s.add(t)).cell;
        let k = (v - lo) * inv_h;
        // Picked by address from the static table: a local copy becomes a branch.
        let kr = KIND[mi & 1];
        let sk = k * kr[0];
        let ck = trunc_i32(k);
        let tn = t + reversal as usize;
        let at = |i: usize| (*s.offset(i as isize - 4)).skey;
        // Extrema of one kind are dominant (a deeper maximum is strictly higher, the padding and
        // the sentinel are +inf), so a top that wipes the second pair below it wipes the first:
        // two independent tests, each a conditional move on the chain of t from sample to sample.
        let w1 = sk >= at(tn + 2);
        let w2 = sk >= at(tn);
        debug_assert!(w1 | !w2);
        t = if w1 { tn - 2 } else { tn };
        t = if w2 { tn - 4 } else { t };
        if w2 {
            while sk >= at(t + 2) {
                t -= 2;
            }
        }
        let e = g.top_of_kind(mi, kr, k, ck, v, &*s.add(t - 1));
        // Field by field: a whole-struct copy would also copy the padding.
        let d = &mut *s.add(t);
        (d.skey, d.val, d.key, d.y, d.z, d.cell) = (e.skey, e.val, e.key, e.y, e.z, e.cell);
        *y.add(m) = e.y;
        // The input moves on inside the top's cell: the in-cell fast path's case (its result is
        // bitwise this one); the run ends after it. One integer test: LLVM turns
        // `!reversal & (ck == ctop)` into a branch on the kind.
        let stays = ((ck as i64 ^ ctop) | reversal as i64) == 0;
        (vp, top_max) = (v, rising);
        m += 1;
        if stays {
            break;
        }
    }
    (m, t)
}

// The tests run the Rust loop in place of the x86-64 one when this is set (per thread).
#[cfg(all(test, target_arch = "x86_64"))]
thread_local! {
    static PORTABLE_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

#[cfg(all(test, target_arch = "x86_64"))]
fn portable_only() -> bool {
    PORTABLE_ONLY.with(|c| c.get())
}

#[cfg(all(not(test), target_arch = "x86_64"))]
#[inline(always)]
fn portable_only() -> bool {
    false
}

/// [`noisy_loop`] written out for x86-64 (SSE2 only, so every x86-64 processor runs it): the
/// same operations on the same values in the same order, so the outputs are bitwise those of the
/// Rust loop (and of `step_slow`). Why by hand: the loop is bound by how many instructions the
/// core issues, and the compiled Rust keeps ~8 values on the stack and reloads table addresses
/// every sample for want of registers (about 110 instructions per sample). Here everything lives
/// in registers (about 75): the stack as the address of the top's slot, the sample counter as a
/// negative index that ends at 0, the kind of the top as 0 or 8 (it scales the kind's row of
/// [`KIND`] and the kind's offsets in a record), the cell pair's record through `row` and the
/// diagonal masses inside the record (no second table).
///
/// Register map. Fixed: r15 sample index (from -nb up to 0), r14 end of u, r13 end of y, r12
/// address of the top's slot, r11 kind of the top x 8, r10 `KIND`, r9 `row`, xmm12 the previous
/// input, xmm13 1 / h, xmm14 hi, xmm15 lo. Per sample: xmm0 v, xmm1 key k, xmm2 signed key, xmm4
/// the moving fraction x; rax kind of the new top x 8, rcx 8 - rax, rdx its cell, rsi zero iff the
/// input stays in the top's cell without a reversal (the run ends), rdi / r8 scratch.
///
/// # Safety
/// As for [`noisy_loop`].
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(never)]
unsafe fn noisy_loop_x86(
    g: &GridKernel,
    s: *mut Slot,
    t: usize,
    vp: f64,
    top_max: bool,
    (lo, hi): (f64, f64),
    u: *const f64,
    y: *mut f64,
    nb: usize,
) -> (usize, usize) {
    // Slot offsets, checked against the layout.
    const _: () = assert!(std::mem::size_of::<Slot>() == 64 && std::mem::size_of::<Record>() == 64);
    const _: () = assert!(std::mem::offset_of!(Slot, skey) == 0 && std::mem::offset_of!(Slot, val) == 8);
    const _: () = assert!(std::mem::offset_of!(Slot, key) == 16 && std::mem::offset_of!(Slot, y) == 24);
    const _: () = assert!(std::mem::offset_of!(Slot, z) == 32 && std::mem::offset_of!(Slot, cell) == 40);
    if nb == 0 {
        return (0, t);
    }
    let mut idx = -(nb as isize);
    let mut top = s.add(t);
    std::arch::asm!(
        // One sample. Stop before a NaN or a repeated input (after the clamp).
        "2:",
        "movsd xmm0, qword ptr [r14 + 8*r15]",
        "ucomisd xmm0, xmm0",
        "jp 9f",
        "minsd xmm0, xmm14",
        "maxsd xmm0, xmm15",
        "ucomisd xmm0, xmm12",
        "je 9f",
        // CF: the input fell. eax = kind of the new top x 8 (8 for a maximum), ecx = 8 - eax.
        "sbb eax, eax",
        "mov ecx, eax",
        "and ecx, 8",
        "lea eax, [8*rax + 8]",
        // k = (v - lo) / h and the signed key k s.
        "movapd xmm1, xmm0",
        "subsd xmm1, xmm15",
        "mulsd xmm1, xmm13",
        "movapd xmm2, xmm1",
        "mulsd xmm2, qword ptr [r10 + 4*rax]",
        // Reversal x 8 (rdi), the cell, and rsi = (cell of the top ^ cell) | reversal.
        "mov edi, eax",
        "xor edi, r11d",
        "cvttsd2si edx, xmm1",
        "mov rsi, qword ptr [r12 + 40]",
        "xor rsi, rdx",
        "or rsi, rdi",
        // Slot of the top after a reversal (rdi), then the wipe tests: the first pair as a
        // conditional move, the second (rarer) out of line.
        "lea rdi, [r12 + 8*rdi]",
        "lea r12, [rdi - 128]",
        "ucomisd xmm2, qword ptr [rdi - 128]",
        "cmovb r12, rdi",
        "ucomisd xmm2, qword ptr [rdi - 256]",
        "jae 5f",
        "3:",
        // x = s (k - (cell + edge)); the new top's fields but its output.
        "xorps xmm3, xmm3",
        "cvtsi2sd xmm3, edx",
        "addsd xmm3, qword ptr [r10 + 4*rax + 16]",
        "movapd xmm4, xmm1",
        "subsd xmm4, xmm3",
        "mulsd xmm4, qword ptr [r10 + 4*rax]",
        "movsd qword ptr [r12], xmm2",
        "movsd qword ptr [r12 + 8], xmm0",
        "movsd qword ptr [r12 + 16], xmm1",
        "movsd qword ptr [r12 + 32], xmm4",
        "mov rdi, qword ptr [r12 - 24]",
        "mov qword ptr [r12 + 40], rdx",
        "cmp rdi, rdx",
        "je 6f",
        // Cells i > j of the pair: rdi = address of record (i, j). The kind's offsets in it:
        // + rax for the fixed entry's line sum and the top's diagonal mass, + rcx for the others.
        "mov r8, rdx",
        "cmovb rdx, rdi",
        "cmovb rdi, r8",
        "mov rdi, qword ptr [r9 + 8*rdi]",
        "shl rdx, 6",
        "add rdi, rdx",
        // a0 = S + z (cf + z dz), a1 = cm + z w with z the fraction of the entry below.
        "movsd xmm5, qword ptr [r12 - 32]",
        "movsd xmm6, qword ptr [rdi + rcx + 32]",
        "mulsd xmm6, xmm5",
        "addsd xmm6, qword ptr [rdi + rax + 16]",
        "mulsd xmm6, xmm5",
        "addsd xmm6, qword ptr [rdi]",
        "mulsd xmm5, qword ptr [rdi + 8]",
        "addsd xmm5, qword ptr [rdi + rcx + 16]",
        // y = (y_b + 2 s a0) + 2 s (x (a1 + x dm)).
        "movsd xmm7, qword ptr [rdi + rax + 32]",
        "mulsd xmm7, xmm4",
        "addsd xmm7, xmm5",
        "mulsd xmm7, xmm4",
        "mulsd xmm7, qword ptr [r10 + 4*rax + 8]",
        "mulsd xmm6, qword ptr [r10 + 4*rax + 8]",
        "addsd xmm6, qword ptr [r12 - 40]",
        "addsd xmm6, xmm7",
        "4:",
        "movsd qword ptr [r12 + 24], xmm6",
        "movsd qword ptr [r13 + 8*r15], xmm6",
        "movapd xmm12, xmm0",
        "mov r11d, eax",
        "inc r15",
        "jz 9f",
        "test rsi, rsi",
        "jnz 2b",
        "jmp 9f",
        // The second pair goes too (rare), and maybe more.
        "5:",
        "lea r12, [rdi - 256]",
        "7:",
        "ucomisd xmm2, qword ptr [r12 - 128]",
        "jb 3b",
        "sub r12, 128",
        "jmp 7b",
        // Both keys in one cell (rare): dd = s (k - k_b), y = y_b + 2 s (dd (dd d + rv)).
        "6:",
        "mov rdi, qword ptr [r9 + 8*rdx]",
        "shl rdx, 6",
        "add rdi, rdx",
        "movapd xmm5, xmm1",
        "subsd xmm5, qword ptr [r12 - 48]",
        "mulsd xmm5, qword ptr [r10 + 4*rax]",
        "movsd xmm6, qword ptr [rdi]",
        "mulsd xmm6, xmm5",
        "addsd xmm6, qword ptr [rdi + 8]",
        "mulsd xmm6, xmm5",
        "mulsd xmm6, qword ptr [r10 + 4*rax + 8]",
        "addsd xmm6, qword ptr [r12 - 40]",
        "jmp 4b",
        "9:",
        inout("r15") idx,
        in("r14") u.add(nb),
        in("r13") y.add(nb),
        inout("r12") top,
        inout("r11") (top_max as usize) * 8 => _,
        in("r10") KIND.as_ptr(),
        in("r9") g.row.as_ptr(),
        out("r8") _,
        out("rax") _,
        out("rcx") _,
        out("rdx") _,
        out("rsi") _,
        out("rdi") _,
        inout("xmm12") vp => _,
        in("xmm13") g.inv_h,
        in("xmm14") hi,
        in("xmm15") lo,
        out("xmm0") _,
        out("xmm1") _,
        out("xmm2") _,
        out("xmm3") _,
        out("xmm4") _,
        out("xmm5") _,
        out("xmm6") _,
        out("xmm7") _,
        options(nostack),
    );
    ((nb as isize + idx) as usize, top.offset_from(s) as usize)
}

fn check_len(arg: &'static str, x: &[f64], n: usize, like: &str) -> Result<(), Error> {
    if x.len() != n {
        return Err(Error::shape(arg, format!("({n},) like {like}"), format!("({},)", x.len())));
    }
    Ok(())
}

impl Preisach {
    /// The discrete model: relay k is +1 once `u >= alpha[k]` and -1 once `u <= beta[k]`
    /// (`alpha[k] >= beta[k]`, `weight[k] >= 0`); output `sum_k weight[k] r_k`. Starts in
    /// negative saturation.
    pub fn from_relays(alpha: &[f64], beta: &[f64], weight: &[f64]) -> Result<Self, Error> {
        check_len("beta", beta, alpha.len(), "alpha")?;
        check_len("weight", weight, alpha.len(), "alpha")?;
        check_finite("alpha", alpha)?;
        check_finite("beta", beta)?;
        check_finite("weight", weight)?;
        for k in 0..alpha.len() {
            if alpha[k] < beta[k] {
                return Err(Error::invalid_at(
                    "alpha",
                    k,
                    format!("must be >= beta[{k}] ({} < {})", alpha[k], beta[k]),
                ));
            }
            if weight[k] < 0.0 {
                return Err(Error::invalid_at("weight", k, format!("must be >= 0, got {}", weight[k])));
            }
        }
        // Memoryless relays (alpha == beta) apart; the staircase holds the others.
        let mut dg: Vec<(f64, f64)> =
            (0..alpha.len()).filter(|&k| alpha[k] == beta[k]).map(|k| (alpha[k], weight[k])).collect();
        dg.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut diag_t: Vec<f64> = Vec::new();
        let mut diag_cum = vec![0.0];
        for &(t, w) in &dg {
            if diag_t.last() != Some(&t) {
                diag_t.push(t);
                let last = *diag_cum.last().unwrap_or(&0.0);
                diag_cum.push(last);
            }
            *diag_cum.last_mut().expect("non-empty") += w;
        }
        let lo_all = beta.iter().copied().fold(f64::INFINITY, f64::min);
        let hi_all = alpha.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let keep: Vec<usize> = (0..alpha.len()).filter(|&k| alpha[k] != beta[k]).collect();
        let alpha: Vec<f64> = keep.iter().map(|&k| alpha[k]).collect();
        let beta: Vec<f64> = keep.iter().map(|&k| beta[k]).collect();
        let weight_all = weight;
        let weight: Vec<f64> = keep.iter().map(|&k| weight[k]).collect();
        let mut au: Vec<f64> = alpha.to_vec();
        au.sort_by(|a, b| a.total_cmp(b));
        au.dedup();
        let mut bu: Vec<f64> = beta.to_vec();
        bu.sort_by(|a, b| a.total_cmp(b));
        bu.dedup();
        // -0.0 and 0.0 compare equal but total_cmp keeps both; merge them.
        au.dedup_by(|a, b| a == b);
        bu.dedup_by(|a, b| a == b);
        let na = au.len();
        let nb = bu.len();
        let ra: Vec<usize> = alpha.iter().map(|&a| au.partition_point(|&x| x < a)).collect();
        let rb: Vec<usize> = beta.iter().map(|&b| bu.partition_point(|&x| x < b)).collect();
        let stride = nb + 1;
        let mut block = 1usize;
        while (na / block + 1) * stride > RELAY_TABLE_LIMIT && block < na.max(1) {
            block *= 2;
        }
        // CSR of the relays by alpha class.
        let mut start = vec![0usize; na + 1];
        for &r in &ra {
            start[r + 1] += 1;
        }
        for i in 0..na {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut rel_beta = vec![0usize; alpha.len()];
        let mut rel_w = vec![0.0; alpha.len()];
        for k in 0..alpha.len() {
            let p = fill[ra[k]];
            fill[ra[k]] += 1;
            rel_beta[p] = rb[k];
            rel_w[p] = weight[k];
        }
        // Tabulated rows r * block, r = 0..=na / block: a running per-beta-class histogram.
        let rows = na / block + 1;
        let mut table = vec![0.0; rows * stride];
        let mut hist = vec![0.0; nb];
        for r in 1..rows {
            for k in start[(r - 1) * block]..start[r * block] {
                hist[rel_beta[k]] += rel_w[k];
            }
            let mut acc = 0.0;
            for j in 0..nb {
                acc += hist[j];
                table[r * stride + j + 1] = acc;
            }
        }
        let (mut lo, hi) = if lo_all <= hi_all { (lo_all, hi_all) } else { (0.0, 0.0) };
        // A memoryless relay at the lowest threshold is up at u == lo but down below it, so the
        // lower clamp must then sit strictly below lo (any such value acts the same).
        if diag_t.first() == Some(&lo) {
            lo -= 1.0 + lo.abs();
        }
        let total: f64 = weight_all.iter().sum();
        let kern = RelayKernel { au, bu, table, stride, block, start, rel_beta, rel_w, diag_t, diag_cum };
        let cap = 2 * na.min(nb) + 8;
        Ok(Self::build(Kernel::Relays(kern), lo, hi, total, cap))
    }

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
        Ok(Self::build(Kernel::Grid(kern), u_min, u_max, total, 4 * n + 64))
    }

    fn build(kern: Kernel, lo: f64, hi: f64, total: f64, cap: usize) -> Self {
        let cap = cap.max(8);
        let mut p = Preisach {
            kern: Arc::new(kern),
            lo,
            hi,
            total,
            tol: 0.0,
            st: vec![Slot::PAD; PAD + cap],
            len: 1,
            y: -total,
            init: Vec::new(),
            fc: FastCache::OFF,
        };
        p.reset();
        p
    }

    /// Stack capacity (entries, including the sentinel).
    pub fn capacity(&self) -> usize {
        self.st.len() - PAD
    }

    /// Change the stack capacity (at least 8); resets to the initial state, whose memory must fit.
    pub fn with_capacity(mut self, cap: usize) -> Result<Self, Error> {
        if !(8..=MAX_CAPACITY).contains(&cap) {
            return Err(Error::invalid("capacity", format!("must lie in [8, {MAX_CAPACITY}], got {cap}")));
        }
        if self.init.len() + 1 > cap {
            return Err(Error::invalid(
                "capacity",
                format!("the initial memory needs {} entries, got {cap}", self.init.len() + 1),
            ));
        }
        self.st = vec![Slot::PAD; PAD + cap];
        self.reset();
        Ok(self)
    }

    /// Merge extrema closer than `tol` to the previous extremum of the same kind (densities
    /// only; relays already merge exactly by class). Resets to the initial state.
    pub fn with_chatter_tolerance(mut self, tol: f64) -> Result<Self, Error> {
        if !(tol >= 0.0 && tol.is_finite()) {
            return Err(Error::invalid("chatter_tol", format!("must be finite and >= 0, got {tol}")));
        }
        if matches!(*self.kern, Kernel::Grid(_)) {
            self.tol = tol;
        }
        self.init = self.replay_memory(&self.init.clone());
        self.reset();
        Ok(self)
    }

    /// Set the initial state (and go there).
    pub fn with_initial(mut self, initial: &Initial) -> Result<Self, Error> {
        let pts: Vec<f64> = match initial {
            Initial::Negative => Vec::new(),
            Initial::Positive => vec![self.hi],
            Initial::Demagnetised { steps } => {
                if *steps > MAX_CAPACITY {
                    return Err(Error::invalid("demag_steps", format!("must be <= {MAX_CAPACITY}, got {steps}")));
                }
                let c = 0.5 * (self.lo + self.hi);
                let a = 0.5 * (self.hi - self.lo);
                let k = (*steps).max(1);
                (0..k)
                    .map(|i| {
                        let amp = a * (1.0 - i as f64 / k as f64);
                        if i % 2 == 0 {
                            c + amp
                        } else {
                            c - amp
                        }
                    })
                    .collect()
            }
            Initial::Points(p) => {
                check_finite("initial", p)?;
                p.clone()
            }
        };
        let mem = self.replay_memory(&pts);
        if mem.len() + 1 > self.capacity() {
            return Err(Error::invalid(
                "initial",
                format!(
                    "the initial memory needs {} stack entries but the capacity is {}",
                    mem.len() + 1,
                    self.capacity()
                ),
            ));
        }
        self.init = mem;
        self.reset();
        Ok(self)
    }

    /// The dominant extrema left by an input history (from negative saturation), without
    /// touching `self`. Uses a scratch stack large enough for any history.
    fn replay_memory(&self, pts: &[f64]) -> Vec<f64> {
        let cap = (pts.len() + 2).max(self.capacity());
        let mut tmp = Preisach {
            kern: Arc::clone(&self.kern),
            init: Vec::new(),
            st: vec![Slot::PAD; PAD + cap],
            ..*self
        };
        tmp.go_negative();
        for &u in pts {
            tmp.process(u);
        }
        tmp.memory()
    }

    fn go_negative(&mut self) {
        // The sentinel: the hysteretic output in negative saturation (the memoryless relays
        // apart).
        let w_mem = match &*self.kern {
            Kernel::Relays(r) => r.diag_cum.last().copied().unwrap_or(0.0),
            Kernel::Grid(_) => 0.0,
        };
        self.st[PAD] = Slot { y: -(self.total - w_mem), ..Slot::PAD };
        self.len = 1;
        self.y = -self.total;
        self.fc = FastCache::OFF;
    }

    /// Chatter tolerance in input units (always 0 for relays).
    pub fn chatter_tol(&self) -> f64 {
        self.tol
    }

    /// Turning points used by `Initial::Demagnetised` when none is given: `2 N + 2` for a grid
    /// (amplitude steps of about a quarter cell), `2 (n_alpha + n_beta) + 2` (at most 4096) for
    /// relays.
    pub fn default_demag_steps(&self) -> usize {
        match &*self.kern {
            Kernel::Grid(g) => 2 * g.n + 2,
            Kernel::Relays(r) => (2 * (r.au.len() + r.bu.len() + r.diag_t.len()) + 2).min(4096),
        }
    }

    /// Lower and upper input limits (inputs are clamped to them).
    pub fn input_range(&self) -> (f64, f64) {
        (self.lo, self.hi)
    }

    /// Total weight W (the output lies in [-W, W]).
    pub fn total_weight(&self) -> f64 {
        self.total
    }

    /// Grid size N of a density model, or None for relays.
    pub fn grid_size(&self) -> Option<usize> {
        match &*self.kern {
            Kernel::Grid(g) => Some(g.n),
            Kernel::Relays(_) => None,
        }
    }

    /// The current turning points, oldest first (first a maximum, alternating, the last is the
    /// current clamped input). Empty in negative saturation.
    pub fn memory(&self) -> Vec<f64> {
        self.st[PAD + 1..PAD + self.len].iter().map(|e| e.val).collect()
    }

    /// The memory `reset` returns to.
    pub fn initial_memory(&self) -> &[f64] {
        &self.init
    }

    /// Current output.
    pub fn output(&self) -> f64 {
        self.y
    }

    /// Back to the initial state (negative saturation unless set otherwise). No allocation.
    pub fn reset(&mut self) {
        self.go_negative();
        // The initial memory always fits (checked when it was set), so no entry is dropped.
        for k in 0..self.init.len() {
            let u = self.init[k];
            self.process(u);
        }
    }

    #[inline(always)]
    fn stack(&mut self) -> (Stack<'_>, &Kernel) {
        let t = self.len - 1;
        (
            Stack {
                top: self.st[PAD + t],
                t,
                s: &mut self.st,
                lo: self.lo,
                hi: self.hi,
                // Keys of a grid are grid coordinates: the tolerance in those units.
                tol: match &*self.kern {
                    Kernel::Grid(g) => self.tol * g.inv_h,
                    Kernel::Relays(_) => 0.0,
                },
                y: self.y,
                fc: self.fc,
            },
            &self.kern,
        )
    }

    /// Write the top back and take the stack's scalars.
    #[inline(always)]
    fn finish(st: Stack<'_>) -> (usize, f64, FastCache) {
        let Stack { s, t, top, y, fc, .. } = st;
        s[PAD + t] = top;
        (t + 1, y, fc)
    }

    /// One sample: never fails, never allocates. NaN is ignored; other inputs are clamped.
    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let (mut st, kern) = self.stack();
        match kern {
            Kernel::Relays(k) => st.step(&RelayOps(k), u),
            Kernel::Grid(k) => st.step(&GridOps { k }, u),
        };
        let (len, y, fc) = Self::finish(st);
        self.len = len;
        self.y = y;
        self.fc = fc;
        y
    }

    /// A block; `y.len()` must equal `u.len()` (extra elements of the longer one are ignored).
    pub fn process_block(&mut self, u: &[f64], y: &mut [f64]) {
        let (mut st, kern) = self.stack();
        // A chatter tolerance merges extrema as they come: sample by sample only.
        let noisy = st.tol == 0.0;
        match kern {
            Kernel::Relays(k) => {
                let ops = RelayOps(k);
                for (yi, &ui) in y.iter_mut().zip(u) {
                    *yi = st.step(&ops, ui);
                }
            }
            Kernel::Grid(k) => {
                let ops = GridOps { k };
                let n = u.len().min(y.len());
                let (u, y) = (&u[..n], &mut y[..n]);
                let (lo, inv_h) = (k.lo, k.inv_h);
                let mut i = 0;
                // Whether the previous sample missed the fast path.
                let mut slow = false;
                while i < n {
                    // A run of in-cell samples with the quadratic in registers (same arithmetic as
                    // `step`'s fast path). Whether a run starts at all is tested without looking
                    // at the kind of the top (random for noise, where runs are nearly always
                    // empty); inside a run, which is long on slow inputs, the loop for that kind
                    // tests two compares.
                    let fc = st.fc;
                    let mut tk = st.top.key;
                    let start = i;
                    if fc.continues(tk, (u[i] - lo) * inv_h) {
                        if st.t % 2 == 1 {
                            while i < n {
                                let x = (u[i] - lo) * inv_h;
                                if !(x > tk && x < fc.lim) {
                                    break;
                                }
                                tk = x;
                                y[i] = quad(&fc.y, x - fc.base);
                                i += 1;
                            }
                        } else {
                            while i < n {
                                let x = (u[i] - lo) * inv_h;
                                if !(x < tk && x > fc.lim) {
                                    break;
                                }
                                tk = x;
                                y[i] = quad(&fc.y, x - fc.base);
                                i += 1;
                            }
                        }
                    }
                    if i > start {
                        st.top.key = tk;
                        st.top.val = u[i - 1];
                        st.top.y = y[i - 1];
                        st.y = y[i - 1];
                        slow = false;
                    }
                    if i < n {
                        // A noisy run pays off when samples keep missing the fast path (noise);
                        // a slow input misses it once per cell crossing, one sample at a time.
                        let m = if noisy & slow { st.noisy_run(k, &u[i..], &mut y[i..]) } else { 0 };
                        slow = true;
                        if m == 0 {
                            y[i] = st.step_slow(&ops, u[i]);
                            i += 1;
                        } else {
                            i += m;
                        }
                    }
                }
            }
        }
        let (len, yv, fc) = Self::finish(st);
        self.len = len;
        self.y = yv;
        self.fc = fc;
    }

    /// A full copy of the memory.
    pub fn state(&self) -> PreisachState {
        PreisachState { points: self.memory() }
    }

    /// Restore a memory from [`state`](Self::state). The points must be finite, inside the input
    /// range and form a stack this operator would hold (alternating dominant extrema); otherwise
    /// an error names `state` and `self` is unchanged.
    pub fn set_state(&mut self, s: &PreisachState) -> Result<(), Error> {
        check_finite("state", &s.points)?;
        if let Some(k) = s.points.iter().position(|&p| p < self.lo || p > self.hi) {
            return Err(Error::invalid_at(
                "state",
                k,
                format!("turning point {} is outside the input range [{}, {}]", s.points[k], self.lo, self.hi),
            ));
        }
        if s.points.len() + 1 > self.capacity() {
            return Err(Error::invalid(
                "state",
                format!("{} turning points exceed the stack capacity {}", s.points.len(), self.capacity() - 1),
            ));
        }
        let mem = self.replay_memory(&s.points);
        if mem != s.points {
            return Err(Error::invalid(
                "state",
                "not a memory of this operator: turning points must alternate (max, min, ...) with \
                 strictly decreasing maxima and strictly increasing minima",
            ));
        }
        self.go_negative();
        for &u in &s.points {
            self.process(u);
        }
        Ok(())
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    /// Relay by relay, the obvious way.
    struct Naive {
        a: Vec<f64>,
        b: Vec<f64>,
        w: Vec<f64>,
        r: Vec<f64>,
    }
    impl Naive {
        fn new(a: &[f64], b: &[f64], w: &[f64]) -> Self {
            Naive { a: a.to_vec(), b: b.to_vec(), w: w.to_vec(), r: vec![-1.0; a.len()] }
        }
        fn step(&mut self, u: f64) -> f64 {
            let mut y = 0.0;
            for k in 0..self.r.len() {
                if u >= self.a[k] {
                    self.r[k] = 1.0;
                } else if u <= self.b[k] {
                    self.r[k] = -1.0;
                }
                y += self.w[k] * self.r[k];
            }
            y
        }
    }

    /// process_block (the noisy runs and the in-cell fast path) against one sample
    /// at a time through `process`, bitwise, on inputs that exercise every exit of a run:
    /// plateaus, NaN, clamping, slow stretches, a small stack that must compact, the first
    /// maximum, tops sharing a cell with the entry below (coarse grids), a reversible part;
    /// and in random chunks with state round trips.
    #[test]
    fn noisy_runs_equal_sample_by_sample() {
        // On x86-64 the blocks take the hand-written loop, then the Rust one.
        #[cfg(target_arch = "x86_64")]
        for portable in [false, true] {
            PORTABLE_ONLY.with(|c| c.set(portable));
            noisy_runs_case(5);
            noisy_runs_case(6);
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            noisy_runs_case(5);
            noisy_runs_case(6);
        }
    }

    fn noisy_runs_case(seed: u64) {
        let mut g = Lcg(seed);
        for case in 0..24 {
            let n = [1, 2, 3, 7, 40][case % 5];
            let w: Vec<f64> =
                (0..n * n).map(|k| if k % n <= k / n { g.next() + 0.01 * (case % 2) as f64 } else { 0.0 }).collect();
            let rev: Vec<f64> = (0..n).map(|_| g.next() * (case % 3) as f64).collect();
            let make = || {
                let p = Preisach::from_density_with(&w, Some(&rev), n, -1.0, 1.0).unwrap();
                if case % 4 == 3 {
                    p.with_capacity(8).unwrap()
                } else {
                    p
                }
            };
            let len = 3000;
            let mut u = Vec::with_capacity(len);
            let mut x: f64 = 0.0;
            while u.len() < len {
                match (g.next() * 6.0) as u32 {
                    0 => u.extend(std::iter::repeat(g.next() * 2.4 - 1.2).take(1 + (g.next() * 5.0) as usize)),
                    1 => u.push(f64::NAN),
                    2 => {
                        // a slow stretch
                        let d = (g.next() - 0.5) * 0.01;
                        for _ in 0..(g.next() * 200.0) as usize {
                            x = (x + d).clamp(-1.3, 1.3);
                            u.push(x);
                        }
                    }
                    3 => u.push(g.grid(8)),
                    _ => {
                        for _ in 0..(g.next() * 300.0) as usize {
                            u.push(g.next() * 2.2 - 1.1);
                        }
                    }
                }
            }
            u.truncate(len);
            let mut one = make();
            let ys: Vec<f64> = u.iter().map(|&v| one.process(v)).collect();
            let mut blk = make();
            let mut yb = vec![0.0; len];
            blk.process_block(&u, &mut yb);
            for i in 0..len {
                assert_eq!(ys[i].to_bits(), yb[i].to_bits(), "case {case} sample {i}: {} vs {}", ys[i], yb[i]);
            }
            assert_eq!(one.memory(), blk.memory());
            // random chunks with a state round trip between them
            let mut c = make();
            let mut yc = vec![0.0; len];
            let mut i = 0;
            while i < len {
                let m = (1 + (g.next() * 400.0) as usize).min(len - i);
                c.process_block(&u[i..i + m], &mut yc[i..i + m]);
                let st = c.state();
                let mut d = make();
                d.set_state(&st).unwrap();
                c = d;
                i += m;
            }
            for i in 0..len {
                assert_eq!(ys[i].to_bits(), yc[i].to_bits(), "case {case} chunked, sample {i}");
            }
        }
    }

    /// A small deterministic generator (no dependencies).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn grid(&mut self, k: u32) -> f64 {
            // Values on a coarse grid so that ties with thresholds are frequent.
            (self.next() * k as f64).floor() / k as f64 * 2.0 - 1.0
        }
    }

    fn random_relays(g: &mut Lcg, n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut a = Vec::new();
        let mut b = Vec::new();
        let mut w = Vec::new();
        for _ in 0..n {
            let x = g.grid(16);
            let y = g.grid(16);
            a.push(x.max(y));
            b.push(x.min(y));
            w.push(g.next());
        }
        (a, b, w)
    }

    #[test]
    fn relays_match_naive_with_ties() {
        let mut g = Lcg(7);
        for trial in 0..40 {
            let (a, b, w) = random_relays(&mut g, 1 + trial * 3);
            let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
            let mut q = Naive::new(&a, &b, &w);
            let tot: f64 = w.iter().sum();
            let mut u = 0.0;
            for _ in 0..2000 {
                if g.next() < 0.7 {
                    u = g.grid(16) * 1.2;
                }
                let y1 = p.process(u);
                let y2 = q.step(u);
                assert!((y1 - y2).abs() <= 1e-12 * tot.max(1e-300), "{y1} vs {y2} at trial {trial}");
            }
            assert!(p.len <= p.capacity());
        }
    }

    #[test]
    fn block_equals_samples_and_state_round_trip() {
        let mut g = Lcg(11);
        let (a, b, w) = random_relays(&mut g, 50);
        let u: Vec<f64> = (0..500).map(|_| g.grid(10)).collect();
        let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
        let mut y1 = vec![0.0; u.len()];
        p.process_block(&u, &mut y1);
        let mut q = Preisach::from_relays(&a, &b, &w).unwrap();
        q.process_block(&u[..200], &mut vec![0.0; 200]);
        let s = q.state();
        let mut r = Preisach::from_relays(&a, &b, &w).unwrap();
        r.set_state(&s).unwrap();
        let mut y2 = vec![0.0; 300];
        r.process_block(&u[200..], &mut y2);
        assert_eq!(&y1[200..], &y2[..]);
        p.reset();
        let mut y3 = vec![0.0; u.len()];
        p.process_block(&u, &mut y3);
        assert_eq!(y1, y3);
    }

    #[test]
    fn bad_state_is_refused_and_leaves_state() {
        let mut p = Preisach::from_density(&[1.0, 0.0, 1.0, 1.0], 2, -1.0, 1.0).unwrap();
        p.process(0.5);
        let before = p.state();
        assert!(p.set_state(&PreisachState { points: vec![0.5, 0.6] }).is_err());
        assert!(p.set_state(&PreisachState { points: vec![2.0] }).is_err());
        assert!(p.set_state(&PreisachState { points: vec![f64::NAN] }).is_err());
        assert_eq!(p.state(), before);
    }

    #[test]
    fn bad_relays_and_densities_are_refused() {
        assert!(Preisach::from_relays(&[0.0], &[1.0], &[1.0]).is_err());
        assert!(Preisach::from_relays(&[1.0], &[0.0], &[-1.0]).is_err());
        assert!(Preisach::from_relays(&[1.0], &[0.0, 0.0], &[1.0]).is_err());
        assert!(Preisach::from_density(&[0.0, 1.0, 0.0, 0.0], 2, 0.0, 1.0).is_err());
        assert!(Preisach::from_density(&[1.0; 3], 2, 0.0, 1.0).is_err());
        assert!(Preisach::from_density(&[1.0], 1, 1.0, 1.0).is_err());
        // Ranges whose keys would overflow (inf * 0 = NaN keys index no cell).
        assert!(Preisach::from_density(&[1.0], 1, -1e308, 1e308).is_err());
        assert!(Preisach::from_density(&[1.0; 4], 2, 0.0, 5e-324).is_err());
        let mut p = Preisach::from_density(&[1.0, 0.0, 1.0, 1.0], 2, -1e307, 1e307).unwrap();
        for u in [-1e307, 1e307, 0.0, -3e306, 5e306, f64::MAX, f64::MIN] {
            assert!(p.process(u).is_finite());
        }
    }

    /// Subdivide every cell into m x m relays at sub-cell centres (diagonal cells: the sub-cells
    /// on or below the diagonal, the diagonal sub-cells counted half).
    fn subdivided(w: &[f64], n: usize, lo: f64, hi: f64, m: usize) -> Preisach {
        let h = (hi - lo) / n as f64;
        let (mut a, mut b, mut ww) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..n {
            for j in 0..=i {
                let mass = w[i * n + j];
                for p in 0..m {
                    for q in 0..m {
                        let al = lo + h * (i as f64 + (p as f64 + 0.5) / m as f64);
                        let be = lo + h * (j as f64 + (q as f64 + 0.5) / m as f64);
                        let share = if i > j {
                            1.0 / (m * m) as f64
                        } else if p > q {
                            2.0 / (m * m) as f64
                        } else if p == q {
                            1.0 / (m * m) as f64
                        } else {
                            0.0
                        };
                        if share > 0.0 {
                            a.push(al);
                            b.push(be);
                            ww.push(mass * share);
                        }
                    }
                }
            }
        }
        Preisach::from_relays(&a, &b, &ww).unwrap()
    }

    #[test]
    fn density_converges_to_subdivided_relays() {
        let n = 4;
        let mut g = Lcg(3);
        let mut w = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..=i {
                w[i * n + j] = g.next();
            }
        }
        let u: Vec<f64> = (0..400).map(|k| (k as f64 * 0.05).sin() * (1.0 - k as f64 / 500.0) * 1.1).collect();
        let mut p = Preisach::from_density(&w, n, -1.0, 1.0).unwrap();
        let mut y = vec![0.0; u.len()];
        p.process_block(&u, &mut y);
        let mut errs = Vec::new();
        for m in [8, 32] {
            let mut q = subdivided(&w, n, -1.0, 1.0, m);
            let mut z = vec![0.0; u.len()];
            q.process_block(&u, &mut z);
            errs.push(y.iter().zip(&z).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
        }
        let tot = p.total_weight();
        assert!(errs[1] < errs[0] * 0.5, "{errs:?}");
        assert!(errs[1] < 0.05 * tot, "{errs:?}");
    }

    #[test]
    fn saturation_and_initial_states() {
        let w = [1.0, 0.0, 2.0, 3.0];
        let p = Preisach::from_density(&w, 2, -1.0, 1.0).unwrap();
        assert_eq!(p.output(), -6.0);
        let mut q = p.clone().with_initial(&Initial::Positive).unwrap();
        assert!((q.output() - 6.0).abs() < 1e-12);
        q.process(-5.0);
        assert!((q.output() + 6.0).abs() < 1e-12);
        let d = p.clone().with_initial(&Initial::Demagnetised { steps: 40 }).unwrap();
        assert!(d.output().abs() < 6.0);
        assert_eq!(d.memory().len(), 40);
    }

    #[test]
    fn relay_basis_matches_density() {
        let n = 5;
        let mut g = Lcg(9);
        let mut w = vec![0.0; n * n];
        let mut tri = Vec::new();
        for i in 0..n {
            for j in 0..=i {
                w[i * n + j] = g.next();
                tri.push(w[i * n + j]);
            }
        }
        let mut u: Vec<f64> = (0..300).map(|_| g.next() * 2.4 - 1.2).collect();
        // Slow decaying oscillations and ramps (the fast in-cell path), then noise again.
        u.extend((0..3000).map(|k| (k as f64 * 0.01).sin() * (1.3 - k as f64 / 3000.0)));
        u.extend((0..300).map(|_| g.next() * 2.4 - 1.2));
        for init in [Initial::Negative, Initial::Positive, Initial::Demagnetised { steps: 12 }] {
            let mut p = Preisach::from_density(&w, n, -1.0, 1.0).unwrap().with_initial(&init).unwrap();
            let mut y = vec![0.0; u.len()];
            p.process_block(&u, &mut y);
            let cells = tri.len();
            let mut basis = vec![0.0; u.len() * cells];
            relay_basis(&u, n, -1.0, 1.0, &init, &mut basis).unwrap();
            for t in 0..u.len() {
                let z: f64 = (0..cells).map(|c| basis[t * cells + c] * tri[c]).sum();
                assert!((z - y[t]).abs() < 1e-12 * p.total_weight(), "{t}: {z} vs {}", y[t]);
            }
        }
    }

    #[test]
    fn big_relay_sets_use_the_blocked_table() {
        let mut g = Lcg(5);
        let n = 3000;
        let mut a = Vec::new();
        let mut b = Vec::new();
        for _ in 0..n {
            let x = g.next() * 2.0 - 1.0;
            let y = g.next() * 2.0 - 1.0;
            a.push(x.max(y));
            b.push(x.min(y));
        }
        let w = vec![1.0; n];
        let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
        if let Kernel::Relays(k) = &*p.kern {
            assert!(k.block > 1);
        }
        let mut q = Naive::new(&a, &b, &w);
        for _ in 0..300 {
            let u = g.next() * 2.2 - 1.1;
            assert!((p.process(u) - q.step(u)).abs() < 1e-9);
        }
    }
}
#[cfg(test)]
mod tiny {
    use super::*;

    /// Many tiny models with thresholds and inputs on 5 levels: every tie case shows up.
    #[test]
    fn tiny_models_match_relay_by_relay() {
        let mut seed = 1u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 33) % 5) as f64
        };
        for _trial in 0..50000 {
            let nr = 1 + (rnd() as usize) % 5;
            let mut a = vec![];
            let mut b = vec![];
            let mut w = vec![];
            for _ in 0..nr {
                let x = rnd();
                let y = rnd();
                a.push(x.max(y));
                b.push(x.min(y));
                w.push(1.0);
            }
            let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
            let mut r = vec![-1.0; nr];
            let mut us = vec![];
            for _ in 0..30 {
                let u = rnd() - 0.0;
                us.push(u);
                let y1 = p.process(u);
                let mut y2 = 0.0;
                for k in 0..nr {
                    if u >= a[k] {
                        r[k] = 1.0
                    } else if u <= b[k] {
                        r[k] = -1.0
                    }
                    y2 += r[k];
                }
                if (y1 - y2).abs() > 1e-9 {
                    panic!("a={a:?} b={b:?} u={us:?} y1={y1} y2={y2} mem={:?} keys={:?}", p.memory(), p.st[PAD..PAD + p.len].iter().map(|e| e.key).collect::<Vec<_>>());
                }
            }
        }
    }
}
