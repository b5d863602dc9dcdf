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
//! With `G(a, b) = mu{alpha <= a, beta < b}` (the Everett function in this threshold convention)
//! and `H(a) = mu{alpha <= a}`, inclusion-exclusion over the staircase gives
//! `mu(S+) = sum_k G(M_k, m_k) - sum_k G(M_{k+1}, m_k)`. Each stack entry stores the running sum
//! up to itself, so a sample costs one or two Everett evaluations plus the amortised pops: O(1)
//! amortised, the output updated incrementally, and no allocation (the stack is preallocated).
//!
//! # Everett evaluation
//! * Relays: a relay's state depends on a maximum only through the number of distinct `alpha`
//!   values `<= M` (its *class*), and on a minimum through the number of distinct `beta` values
//!   `< m`. The stack stores those classes, `G` is a lookup in a prefix-sum table over
//!   (alpha class, beta class), and the live input costs one binary search. Wiping compares
//!   classes, so extrema that no relay tells apart are merged *exactly*: the stack never holds
//!   more than `2 min(n_alpha, n_beta) + 3` entries. When the full table would exceed
//!   [`RELAY_TABLE_LIMIT`] entries, only every `B`-th row is tabulated and the remainder is summed
//!   relay by relay (still exact, slower).
//! * Densities on an `N x N` grid: cell `(i, j)` (i along alpha, j along beta, `i >= j`) spreads
//!   its mass uniformly over its part with `alpha >= beta` (diagonal cells are triangles). `G` is
//!   the exact integral: a 2-D prefix sum of whole cells, a row prefix and a column prefix for
//!   the partial cells, and a closed form for the corner cell: O(1) per evaluation, continuous in
//!   the input. An optional reversible part (mass on `alpha = beta`, uniform along each cell's
//!   diagonal) enters `G` as `R(min(a, b))`; it is single-valued and has no memory.
//!   A slow input stays in one cell for many samples, where the output is a cached quadratic
//!   (`FastCache`); an input that reverses nearly every sample (noise) is processed in runs
//!   that keep the stack bookkeeping off the evaluation's dependency chain
//!   (`Stack::noisy_run`). Every path evaluates the same formulas on the same memory, so
//!   outputs are bitwise independent of chunking and of the path taken.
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
//!   the memory) is merged, and the running sums above it are refreshed: O(capacity), rare.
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
    /// Packed per cell pair (i, j), i > j, at the triangular index `i (i - 1) / 2 + j`, so one
    /// evaluation touches one half cache line and the table stays small (noisy inputs read it at
    /// random): `[C, R, K, w]` with `C` the mass of whole cells i' < i, j' < j (plus the
    /// reversible mass of cells j' < j); `R = sum_{j' < j} w[i][j']` (row i left of j);
    /// `K = sum_{j < i' < i} w[i'][j] + 2 w[j][j]` (column j below row i, plus the diagonal
    /// cell's linear term, plus the reversible mass of cell j); `w = w[i][j]`.
    node: Vec<[f64; 4]>,
    /// The same for i == j: `[C[i][i], R[i][i], 0, w[i][i]]`.
    dnode: Vec<[f64; 4]>,
    /// Diagonal cell masses w[j][j] (length n).
    diag: Vec<f64>,
    /// H(a) = mu{alpha <= a} per row i: `[mass of rows < i (+ reversible prefix), off-diagonal
    /// mass of row i (+ reversible mass of cell i), w[i][i]]`.
    hrow: Vec<[f64; 3]>,
    /// Reversible part: per-cell mass and its prefix (zeros when absent: no branch needed).
    rev: Vec<f64>,
    rev_pre: Vec<f64>,
    /// Per cell i and kind of top (index 2 i + 1 for a maximum, 2 i for a minimum), the
    /// kind-dependent terms of [`GridKernel::coeffs`], so that the kind picks a record instead of
    /// multiplying terms by 0 or 1: `[H0, H1, tp2, y2, bz]` with H = hrow[i] for a maximum (0 for
    /// a minimum), tp2 the top's running sum's f^2 coefficient (0, or -w[i][i] for a minimum),
    /// y2 the output's (2 w[i][i] or -2 w[i][i]); and, for an entry in cell i below a top of
    /// that kind, bz = w[i][i] below a maximum (the p^2 term of the minimum under it), else 0.
    /// One table for both roles: one base pointer fewer on the noisy path.
    kind: Vec<[f64; 5]>,
    /// Start of row i in `node`: tri(i, 0) (a load instead of a multiply on the noisy path).
    row: Vec<usize>,
}

#[inline(always)]
fn tri(i: usize, j: usize) -> usize {
    i * (i - 1) / 2 + j
}

/// `x` truncated towards zero, for x in i32 range; NaN and values out of range give a value
/// <= 0 (i32::MIN on x86-64: the bare conversion instruction, without the fix-ups Rust's
/// saturating `as` adds; elsewhere the saturating `as`, which gives 0 for NaN and i32::MIN for
/// -inf). The grid clamps the result to [0, n - 1], and keys never exceed n.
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

impl GridKernel {
    /// Grid coordinate of a clamped input: x in [0, n].
    #[inline(always)]
    fn coord(&self, v: f64) -> f64 {
        (v - self.lo) * self.inv_h
    }

    /// Cell index and position inside it; the top edge belongs to the last cell (frac 1).
    /// x is a key in [0, n] (or -inf for the sentinel, whose fraction is never used).
    #[inline(always)]
    fn cell(&self, x: f64) -> (usize, f64) {
        let i = trunc_i32(x).min(self.n as i32 - 1).max(0);
        (i as usize, x - i as f64)
    }

    /// `cell` for a key of the stack, which lies in [0, n] (a clamped input), so only the top
    /// edge needs clamping.
    /// Returns the index, the cell's base as a float (converted from i32: a usize conversion
    /// costs four instructions) and the fraction.
    #[inline(always)]
    fn key_cell(&self, x: f64) -> (usize, f64, f64) {
        debug_assert!(x >= 0.0 && x <= self.n as f64 * (1.0 + 1e-12));
        let i = trunc_i32(x).min(self.n as i32 - 1);
        let b = i as f64;
        (i as usize, b, x - b)
    }

    /// H(a) = mu{alpha <= a} (including the reversible part), a given as a grid coordinate.
    #[inline(always)]
    fn h(&self, xa: f64) -> f64 {
        let (i, f) = self.cell(xa);
        let r = &self.hrow[i];
        r[0] + f * r[1] + f * f * r[2]
    }

    /// The output and the top's running sum as quadratics in the top's fraction f inside its
    /// cell: `(base, y, tp)` with f = k - base (see [`Ops::cache`] for the arguments). None when
    /// the top shares its cell with the entry below (the triangle makes the formula piecewise
    /// there).
    ///
    /// Both kinds of top read the same cell pair (I, J) = (cell of the maximum, cell of the
    /// minimum) and the same formula; the kind only picks records (which of the pair's row and
    /// column sums multiplies the fixed entry's fraction, and the kind-dependent terms in `top`
    /// and `below`), by index, not by a branch or a select (the kind is random for noise: a
    /// branch mispredicts half the time, and LLVM turns selects of floats back into branches).
    #[inline(always)]
    fn coeffs(&self, t: usize, k: f64, kb: f64, pb: f64, total: f64) -> Option<(f64, [f64; 3], [f64; 3])> {
        let (ik, base, _) = self.key_cell(k);
        if t == 1 {
            // The first maximum: mu = H(x), no running sum below it.
            let r = &self.hrow[ik];
            return Some((base, [2.0 * r[0] - total, 2.0 * r[1], 2.0 * r[2]], [0.0; 3]));
        }
        let (ib, _, p) = self.key_cell(kb);
        if ik == ib {
            return None;
        }
        // A maximum lies above the minimum below it and vice versa, so the cell of the maximum
        // is the larger index either way.
        let (ci, cj) = (ik.max(ib), ik.min(ib));
        let mi = t & 1; // 1: the top is a maximum
        debug_assert!(cj < ci && ci < self.n);
        // SAFETY: `key_cell` gives indices in [0, n - 1] and cj < ci here, so row[ci] + cj =
        // tri(ci, cj) < n (n - 1) / 2 = node.len(); 1 + mi and 2 - mi lie in 1..=2; row has n
        // entries, kind 2 n (built with these lengths in `from_density_with`).
        let (nd, q, sv, bz, tc) = unsafe {
            let nd = self.node.get_unchecked(*self.row.get_unchecked(ci) + cj);
            (
                nd,
                *nd.get_unchecked(1 + mi),
                *nd.get_unchecked(2 - mi),
                self.kind.get_unchecked(2 * ib + mi)[4],
                self.kind.get_unchecked(2 * ik + mi),
            )
        };
        // G over the pair as a quadratic in the top's fraction f (p: the fixed entry's):
        // a maximum (alpha fraction f): C + p K - p^2 w[J][J] + f (R + p w);
        // a minimum (beta fraction f):  C + p R + f (K + p w) - f^2 w[J][J].
        let x0 = nd[0] + p * q - p * p * bz;
        let x1 = sv + p * nd[3];
        // The top's running sum: pre_below - G for a maximum, pre_below + G for a minimum;
        // mu adds H(x) for a maximum.
        let s = SIGN[1 - mi];
        let tp = [pb + s * x0, s * x1, tc[2]];
        // y0 = 2 tp0 + (2 H0 - W): the running sum below enters y0 and tp0 through tp0 alone,
        // so the noisy runs on AVX2 can compute everything else four samples at a time.
        let y = [2.0 * tp[0] + (2.0 * tc[0] - total), 2.0 * (tp[1] + tc[1]), tc[3]];
        Some((base, y, tp))
    }

    /// See [`Ops::cache`].
    #[inline(always)]
    fn cache(&self, t: usize, k: f64, kb: f64, pb: f64, kprev: f64, total: f64) -> Option<FastCache> {
        let (base, y, tp) = self.coeffs(t, k, kb, pb, total)?;
        // Stay in the cell and short of the wiping threshold: a maximum below
        // min(I + 1, previous maximum), a minimum above max(J, previous minimum) (written with
        // the direction d = +-1: d min(d edge, d previous)). For a minimum the previous
        // minimum may be the sentinel -inf; the first maximum has none.
        if t == 1 {
            return Some(FastCache { base, y, tp, lim: base + 1.0, dir: 1.0 });
        }
        let m = (t & 1) as f64;
        let d = 2.0 * m - 1.0;
        let (e, q) = (d * (base + m), d * kprev);
        let lim = d * if q < e { q } else { e };
        Some(FastCache { base, y, tp, lim, dir: d })
    }

    /// G(a, b) = mu{alpha <= a, beta < b} for grid coordinates xa, xb: exact for
    /// piecewise-uniform mass (the closed form of the partial cells, see the module docs).
    #[inline(always)]
    fn g(&self, xa: f64, xb: f64) -> f64 {
        let (ia, fa) = self.cell(xa);
        let (jb, fb) = self.cell(xb);
        if ia > jb {
            let nd = &self.node[tri(ia, jb)];
            // whole cells + row ia (fraction fa) + column jb (fraction fb; its diagonal cell is
            // a triangle: 2 fb - fb^2 of its mass) + the corner square (fa fb); the reversible
            // part below b is folded into C and K.
            nd[0] + fa * nd[1] + fb * nd[2] - fb * fb * self.diag[jb] + fa * fb * nd[3]
        } else if ia == jb {
            let nd = &self.dnode[ia];
            // Diagonal triangle {q <= p}, p <= fa, q < fb (unit cell coordinates), area doubled.
            let frac = if fb >= fa { fa * fa } else { 2.0 * fa * fb - fb * fb };
            // alpha = beta = t is counted when t <= a and t < b: t < min(a, b) = b here.
            nd[0] + fa * nd[1] + frac * nd[3] + self.rev_pre[jb] + fb * self.rev[jb]
        } else {
            // b lies in a later cell: every cell with alpha <= a has beta < b.
            self.h(xa)
        }
    }
}

#[derive(Debug)]
enum Kernel {
    Relays(RelayKernel),
    Grid(GridKernel),
}

/// The streaming Preisach operator. Cloning shares the (immutable) Everett tables.
#[derive(Clone, Debug)]
pub struct Preisach {
    kern: Arc<Kernel>,
    lo: f64,
    hi: f64,
    total: f64,
    tol: f64,
    /// Stack of extrema (fixed length `cap`, live part `len`): values, keys (relay classes, or
    /// the value itself for a grid) and running sums of the staircase terms.
    val: Vec<f64>,
    key: Vec<f64>,
    pre: Vec<f64>,
    len: usize,
    y: f64,
    /// The memory `reset` returns to.
    init: Vec<f64>,
    fc: FastCache,
    /// Working memory of [`Stack::noisy_run`] (see there): per stack entry pushed in a run, the
    /// sample whose running sum it takes, and those running sums.
    src: Vec<u32>,
    /// Allocated by the first noisy run (relay models, one-sample use and the scratch copies
    /// that replay a memory never need it).
    run: Option<Box<RunScratch>>,
    /// Signed keys for the noisy runs' wipe tests: `skey[PAD + i] = key[i]` for a maximum (odd
    /// i), `-key[i]` for a minimum, so that one compare `signed key >= skey[PAD + t - 2]` tests
    /// either kind; the PAD entries below the stack are +inf (never wiped), as is the sentinel.
    /// Valid below index `sync` (code outside the runs writes `key` only and lowers `sync`).
    skey: Vec<f64>,
    sync: usize,
}

/// Entries of `skey` below the stack (a run reads two levels below the top without bounds
/// arithmetic).
const PAD: usize = 4;

/// Longest run of [`Stack::noisy_run`] (samples).
const RUN: usize = 512;

/// The top's running sum in a noisy run, per sample: `tp[0]` before the run, `tp[i + 1]` after
/// sample i. Entries pushed during the run refer to it (`Preisach::src`) until the run ends.
#[derive(Clone, Debug)]
struct RunScratch {
    tp: [f64; RUN + 1],
    v: VecRun,
}

/// Longest run of the AVX2 variant (its records must stay small next to the cell table in L1).
const VRUN: usize = 128;

/// Records of the AVX2 variant of a noisy run (see `Stack::noisy_run_simd`).
#[derive(Clone, Debug)]
struct VecRun {
    /// Per sample: the top's key, the key below it (the top's own key for the first maximum,
    /// which makes the cells equal and sends the sample to the scalar path), the sign s (-1
    /// for a maximum), the stack index of the top, where the running sum below is in `u`.
    k: [f64; VRUN],
    kb: [f64; VRUN],
    s: [f64; VRUN],
    t: [u32; VRUN],
    bs: [u32; VRUN],
    /// Running sums: `u[i + 1]` after sample i (`u[0]` before the run), `u[VRUN + 1 + i]` the
    /// stack's running sum below the top at sample i when that entry is older than the run.
    u: [f64; 2 * VRUN + 1],
    /// The vector pass's results: tp = (pb + c) + d, y = (2 (pb + c) + e) + b; `sp` marks the
    /// samples left to the scalar formulas (first maximum, top in the cell of the entry below).
    c: [f64; VRUN],
    d: [f64; VRUN],
    e: [f64; VRUN],
    b: [f64; VRUN],
    sp: [u32; VRUN],
}

impl RunScratch {
    fn new() -> Box<Self> {
        Box::new(RunScratch {
            tp: [0.0; RUN + 1],
            v: VecRun {
                k: [0.0; VRUN],
                kb: [0.0; VRUN],
                s: [0.0; VRUN],
                t: [0; VRUN],
                bs: [0; VRUN],
                u: [0.0; 2 * VRUN + 1],
                c: [0.0; VRUN],
                d: [0.0; VRUN],
                e: [0.0; VRUN],
                b: [0.0; VRUN],
                sp: [0; VRUN],
            },
        })
    }
}

/// Per-kernel operations used by the generic sample loop (monomorphised per kernel, so the
/// match on the kernel happens once per block, not once per sample).
trait Ops {
    fn kmax(&self, v: f64) -> f64;
    fn kmin(&self, v: f64) -> f64;
    fn g(&self, kmax: f64, kmin: f64) -> f64;
    fn h(&self, kmax: f64) -> f64;
    /// Weight of the memoryless relays that are up at the (clamped) input v.
    fn memoryless(&self, v: f64) -> f64;
    /// Whether `cache` may return a quadratic (and keys are affine in the input).
    const FAST: bool;
    /// The output and the top's running sum as quadratics in the top's key while it stays in
    /// its grid cell (see [`FastCache`]), for a top at stack index `t >= 1` with key `k`; `kb`
    /// and `pb` are the key and running sum of the entry below it, `kprev` the key of the
    /// previous extremum of the top's kind (index t - 2, saturating). None when no quadratic
    /// holds.
    fn cache(&self, _t: usize, _k: f64, _kb: f64, _pb: f64, _kprev: f64, _total: f64) -> Option<FastCache> {
        None
    }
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
    fn g(&self, a: f64, b: f64) -> f64 {
        self.0.g(a, b)
    }
    #[inline(always)]
    fn h(&self, a: f64) -> f64 {
        self.0.g(a, self.0.bu.len() as f64)
    }
    #[inline(always)]
    fn memoryless(&self, v: f64) -> f64 {
        let k = &self.0;
        if k.diag_t.is_empty() {
            0.0
        } else {
            k.diag_cum[k.diag_t.partition_point(|&t| t <= v)]
        }
    }
}

impl Ops for GridOps<'_> {
    const FAST: bool = true;
    #[inline(always)]
    fn cache(&self, t: usize, k: f64, kb: f64, pb: f64, kprev: f64, total: f64) -> Option<FastCache> {
        self.k.cache(t, k, kb, pb, kprev, total)
    }
    #[inline(always)]
    fn kmax(&self, v: f64) -> f64 {
        self.k.coord(v)
    }
    #[inline(always)]
    fn kmin(&self, v: f64) -> f64 {
        self.k.coord(v)
    }
    #[inline(always)]
    fn g(&self, a: f64, b: f64) -> f64 {
        self.k.g(a, b)
    }
    #[inline(always)]
    fn h(&self, a: f64) -> f64 {
        self.k.h(a)
    }
    #[inline(always)]
    fn memoryless(&self, _v: f64) -> f64 {
        0.0
    }
}

/// The stack during a block. The top (live extremum) is kept in registers (`tv`, `tk`, `tp`)
/// and written to the arrays only when a reversal buries it or the block ends: reloading a
/// value stored by the previous sample would stall on store-to-load forwarding every sample.
struct Stack<'a> {
    val: &'a mut [f64],
    key: &'a mut [f64],
    pre: &'a mut [f64],
    src: &'a mut [u32],
    skey: &'a mut [f64],
    /// See `Preisach::skey`.
    sync: usize,
    /// Index of the top (0 = the sentinel alone: negative saturation).
    t: usize,
    tv: f64,
    tk: f64,
    tp: f64,
    lo: f64,
    hi: f64,
    /// Wipe slack in key units: 0 for relays (classes are compared exactly), `chatter_tol`
    /// in grid coordinates for a density.
    tol: f64,
    y: f64,
    total: f64,
    fc: FastCache,
}

/// Between reversals a slowly moving input stays in one grid cell for many samples, and there
/// the output is a fixed quadratic in the input. `FastCache` holds it; a sample that continues
/// the top's direction, stays in the cell and cannot wipe costs one affine map, two compares and
/// a quadratic. The slow path evaluates the output through the same quadratic whenever one
/// exists, so both paths give bitwise the same result, and the cache is a function of the
/// memory alone: outputs do not depend on chunking, copies or state round trips.
#[derive(Clone, Copy, Debug, PartialEq)]
struct FastCache {
    /// Base of the top's cell (grid coordinate); with f = k - base the output is
    /// y0 + f (y1 + f y2) and the top's running sum tp0 + f (tp1 + f tp2).
    base: f64,
    y: [f64; 3],
    tp: [f64; 3],
    /// The fast path holds while the key moves on in the top's direction `dir` (+1 for a
    /// maximum, -1 for a minimum, 0 when there is no cache) and stays short of `lim`.
    lim: f64,
    dir: f64,
}

impl FastCache {
    const OFF: FastCache = FastCache { base: 0.0, y: [0.0; 3], tp: [0.0; 3], lim: 0.0, dir: 0.0 };

    #[inline(always)]
    fn valid(&self) -> bool {
        self.dir != 0.0
    }

    /// Whether key x continues the top (key tk) inside the cached cell: tk < x < lim for a
    /// maximum, lim < x < tk for a minimum. Written for both kinds at once, without looking at
    /// the kind (random for noise, so a branch on it mispredicts half the time): the signs of
    /// the differences times `dir` (exact), both positive iff their minimum is. One compare and
    /// one branch, rarely taken on noise (two compares become two branches, and the first
    /// one's outcome is random). With dir = 0 the products are 0 or NaN and `min` returns NaN
    /// only when both are, so nothing continues; a NaN x fails too.
    #[inline(always)]
    fn continues(&self, tk: f64, x: f64) -> bool {
        ((x - tk) * self.dir).min((self.lim - x) * self.dir) > 0.0
    }
}

#[inline(always)]
fn quad(c: &[f64; 3], f: f64) -> f64 {
    c[0] + f * (c[1] + f * c[2])
}

impl Stack<'_> {
    /// Running sum of entry i from entry i - 1 (i >= 1).
    fn pre_of<O: Ops>(&self, ops: &O, i: usize) -> f64 {
        if i == 1 {
            0.0
        } else if i % 2 == 0 {
            self.pre[i - 1] + ops.g(self.key[i - 1], self.key[i])
        } else {
            self.pre[i - 1] - ops.g(self.key[i], self.key[i - 1])
        }
    }

    /// The stack is full and a reversal to key `kv` arrives: merge the consecutive pair of
    /// entries whose loop is the smallest (the rectangle it spans between its neighbours, in
    /// input units; that rectangle is the error), shift the entries above it down and refresh
    /// their running sums. Rare and O(capacity).
    #[cold]
    #[inline(never)]
    fn compact<O: Ops>(&mut self, ops: &O, kv: f64) {
        let t = self.t;
        // Bring the top into the arrays, followed by the pending reversal as index t + 1.
        let key_at = |i: usize, key: &[f64], tk: f64| {
            if i == t {
                tk
            } else if i == t + 1 {
                kv
            } else {
                key[i]
            }
        };
        let mut best = (f64::INFINITY, 0usize);
        for j in 1..t {
            // Removing (j, j + 1) joins j - 1 to j + 2; the error is the rectangle between
            // the levels of j and j + 2 (same kind) and of j - 1 and j + 1 (same kind).
            let a = (key_at(j, self.key, self.tk) - key_at(j + 2, self.key, self.tk)).abs();
            let b = (key_at(j + 1, self.key, self.tk) - key_at(j - 1, self.key, self.tk)).abs();
            let area = a * b;
            if area < best.0 {
                best = (area, j);
            }
        }
        let j = best.1.max(1);
        self.sync = self.sync.min(j);
        self.val[t] = self.tv;
        self.key[t] = self.tk;
        for i in j..=t - 2 {
            self.val[i] = self.val[i + 2];
            self.key[i] = self.key[i + 2];
        }
        let t = t - 2;
        for i in j.max(1)..t {
            self.pre[i] = self.pre_of(ops, i);
        }
        self.t = t;
        self.tv = self.val[t];
        self.tk = self.key[t];
        self.tp = self.pre_of(ops, t);
        self.fc = FastCache::OFF;
    }

    /// One input sample. Returns the output.
    #[inline(always)]
    fn step<O: Ops>(&mut self, ops: &O, u: f64) -> f64 {
        if O::FAST {
            // Keys are affine in u, so out-of-range and NaN inputs fail these compares and take
            // the slow path (which clamps or skips them).
            let x = ops.kmax(u);
            if self.fc.continues(self.tk, x) {
                self.tk = x;
                self.tv = u;
                self.y = quad(&self.fc.y, x - self.fc.base);
                return self.y;
            }
        }
        self.step_slow(ops, u)
    }

    /// `step` past its fast path.
    #[inline(always)]
    fn step_slow<O: Ops>(&mut self, ops: &O, u: f64) -> f64 {
        // NaN fails both comparisons and would be clamped to lo by min/max: skip it.
        if u.is_nan() || u == self.tv {
            return self.y;
        }
        let v = clamp(u, self.lo, self.hi);
        if v == self.tv {
            return self.y;
        }
        let mut t = self.t;
        let top_is_max = t % 2 == 1;
        let rising = v > self.tv;
        let k = if rising { ops.kmax(v) } else { ops.kmin(v) };
        let reversal = rising != top_is_max;
        // Chatter: the top about to be buried lies within `tol` of the previous extremum of its
        // kind (never true for tol = 0, the stack being strictly dominant).
        let chatter = (t >= 2) & (self.tol > 0.0) && {
            let a = self.key[t - 2];
            if top_is_max {
                a - self.tk <= self.tol
            } else {
                self.tk - a <= self.tol
            }
        };
        if reversal & chatter {
            // Chatter: forget the innermost loop, i.e. the top and the extremum below it; the
            // new reversal continues from the dominant extremum below them (its running sum is
            // intact).
            t -= 2;
            self.tv = self.val[t];
            self.tk = self.key[t];
            self.tp = self.pre[t];
            self.fc = FastCache::OFF;
        } else if reversal & (t + 1 == self.val.len()) {
            self.t = t;
            self.compact(ops, k);
            t = self.t;
        }
        // On a reversal the top is buried and the input becomes the new top. Written without a
        // branch (the direction of noise is random): when the top just moves on, the entry is
        // the top itself and is overwritten below or when the block ends.
        let tp = if self.fc.valid() { quad(&self.fc.tp, self.tk - self.fc.base) } else { self.tp };
        let cap = self.val.len();
        // Invariant: t + 1 < cap after a reversal (a full stack was compacted just above), and
        // all three arrays have length cap (allocated together).
        assert!(t + 1 < cap || (!reversal && t < cap));
        assert!(self.key.len() == cap && self.pre.len() == cap);
        // SAFETY: t < cap by the assertion above; the arrays have length cap.
        unsafe {
            *self.val.get_unchecked_mut(t) = self.tv;
            *self.key.get_unchecked_mut(t) = self.tk;
            *self.pre.get_unchecked_mut(t) = tp;
        }
        self.sync = self.sync.min(t);
        t += reversal as usize;
        self.tv = v;
        self.tk = k;
        // Wiping-out: the top against the previous extremums of its kind.
        t = wipe(self.key, t, k);
        self.t = t;
        // SAFETY: 1 <= t < cap = key.len() = pre.len() (asserted above; t only decreased in
        // `wipe`, which never goes below 1 from t >= 1).
        let (kb, pb) = unsafe { (*self.key.get_unchecked(t - 1), *self.pre.get_unchecked(t - 1)) };
        if O::FAST {
            let kprev = unsafe { *self.key.get_unchecked(t.saturating_sub(2)) };
            if let Some(fc) = ops.cache(t, k, kb, pb, kprev, self.total) {
                self.fc = fc;
                self.y = quad(&fc.y, k - fc.base);
                return self.y;
            }
        }
        // No quadratic: the slow evaluation, and the cache is off (it was stale).
        self.fc = FastCache::OFF;
        let (tp, y) = evaluate(ops, t, k, kb, pb, v, self.total);
        self.tp = tp;
        self.y = y;
        y
    }

    /// A run of grid samples that move the memory (noise: a reversal nearly every sample).
    /// Returns how many samples of `u` it took (0 when the first sample is not one it
    /// handles); the caller takes the others one by one.
    ///
    /// `step_slow` buries the top with its running sum evaluated from the cache, so every
    /// sample waits on the previous sample's table lookup and arithmetic, and it branches on
    /// the kind of the top and on the wipes (random for noise). Here the stack bookkeeping is
    /// done on keys alone, branch-free for the common cases; the running sum of an entry
    /// pushed during the run stays a reference to the sample that computes it (`src`, into
    /// [`RunScratch::tp`]) until the run ends, so a sample's evaluation is off the chain the
    /// next sample waits on and the processor overlaps them. Each sample is evaluated with
    /// the formulas of `step_slow` (`GridKernel::coeffs`, `evaluate`) on the same memory, so
    /// the results are bitwise those of `step_slow` sample by sample.
    ///
    /// A run stops before a sample that repeats the input or is NaN (nothing moves), when the
    /// stack might need compacting (the caller's `step_slow` does it), after [`RUN`] samples,
    /// and after a sample that stays in the top's cell without a reversal (the input moves
    /// slowly: the caller's in-cell fast path takes over). Not for a chatter tolerance (the
    /// caller checks).
    #[inline(never)]
    fn noisy_run(&mut self, g: &GridKernel, u: &[f64], y: &mut [f64], r: &mut RunScratch) -> usize {
        #[cfg(target_arch = "x86_64")]
        {
            #[cfg(test)]
            let portable = tests::PORTABLE.with(|c| c.get());
            #[cfg(not(test))]
            let portable = false;
            if !portable && std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("bmi2") {
                // SAFETY: the features were just detected.
                return unsafe { self.noisy_run_avx2(g, u, y, r) };
            }
        }
        self.noisy_run_body(g, u, y, r)
    }

    /// [`noisy_run`](Self::noisy_run) compiled for AVX2 machines: three-operand instructions
    /// save register copies (a few per cent). No FMA: Rust never fuses a multiply and an add
    /// (the results stay bitwise those of the portable build and of `step_slow`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn noisy_run_avx2(&mut self, g: &GridKernel, u: &[f64], y: &mut [f64], r: &mut RunScratch) -> usize {
        // 32-bit gather indices: the cell table must stay below 2^31 / 4 records; and it must
        // not be empty (masked lanes still read record 0).
        if (2..=16384).contains(&g.n) {
            self.noisy_run_simd(g, u, y, r)
        } else {
            self.noisy_run_body(g, u, y, r)
        }
    }

    /// The AVX2 noisy run, in passes: the bookkeeping of `noisy_run_body` writing one record
    /// per sample; every sample's terms but the running sum below, four at a time (`vec_terms`);
    /// then a scalar sweep that adds the running sums in order. Same formulas, same results.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,avx2,bmi1,bmi2,lzcnt,popcnt")]
    unsafe fn noisy_run_simd(&mut self, g: &GridKernel, u: &[f64], y: &mut [f64], r: &mut RunScratch) -> usize {
        let (lo, hi, inv_h) = (self.lo, self.hi, g.inv_h);
        let (nb, mut run, tp0) = self.run_begin(u.len().min(y.len()).min(VRUN));
        let w = &mut r.v;
        w.u[0] = tp0;
        let mut m = 0;
        while m < nb {
            let Some((k, rising, stays)) = self.run_step(&mut run, u[m], m, lo, hi, inv_h) else {
                break;
            };
            let (t, jb, lw) = (run.t, run.t - 1, run.lw);
            // SAFETY: jb < t < cap (see `run_step`); m < VRUN; src values are sample indices
            // below VRUN or stale ones, only selected when jb >= lw (written in this run).
            unsafe {
                let kb = *self.key.get_unchecked(jb);
                *w.k.get_unchecked_mut(m) = k;
                *w.kb.get_unchecked_mut(m) = if t == 1 { k } else { kb };
                *w.s.get_unchecked_mut(m) = SIGN[!rising as usize];
                *w.t.get_unchecked_mut(m) = t as u32;
                *w.u.get_unchecked_mut(VRUN + 1 + m) = *self.pre.get_unchecked(jb);
                let sj = *self.src.get_unchecked(jb);
                *w.bs.get_unchecked_mut(m) =
                    std::hint::select_unpredictable(jb < lw, (VRUN + 1 + m) as u32, sj);
            }
            m += 1;
            if stays {
                break;
            }
        }
        if m == 0 {
            return 0;
        }
        let total = self.total;
        vec_terms(g, w, m, total);
        let ops = GridOps { k: g };
        let mut yl = self.y;
        for i in 0..m {
            // SAFETY: i < m <= VRUN; bs < 2 VRUN + 1; y.len() >= nb >= m.
            unsafe {
                let pb = *w.u.get_unchecked(*w.bs.get_unchecked(i) as usize);
                let tpi = if *w.sp.get_unchecked(i) == 0 {
                    let t0 = pb + *w.c.get_unchecked(i);
                    yl = (2.0 * t0 + *w.e.get_unchecked(i)) + *w.b.get_unchecked(i);
                    t0 + *w.d.get_unchecked(i)
                } else {
                    let (ti, k) = (*w.t.get_unchecked(i) as usize, *w.k.get_unchecked(i));
                    let kb = if ti == 1 { f64::NEG_INFINITY } else { *w.kb.get_unchecked(i) };
                    let (a, b) = evaluate_at(g, &ops, ti, k, kb, pb, total);
                    yl = b;
                    a
                };
                *w.u.get_unchecked_mut(i + 1) = tpi;
                *y.get_unchecked_mut(i) = yl;
            }
        }
        let pb = w.u[w.bs[m - 1] as usize];
        self.run_end(g, &run, &w.u, m, pb, yl);
        m
    }

    #[inline(always)]
    fn noisy_run_body(&mut self, g: &GridKernel, u: &[f64], y: &mut [f64], r: &mut RunScratch) -> usize {
        let (lo, hi, inv_h) = (self.lo, self.hi, g.inv_h);
        let (nb, mut run, tp0) = self.run_begin(u.len().min(y.len()).min(RUN));
        r.tp[0] = tp0;
        let total = self.total;
        let ops = GridOps { k: g };
        let mut yl = self.y;
        let mut pb_last = 0.0;
        let mut m = 0;
        while m < nb {
            let Some((k, _, stays)) = self.run_step(&mut run, u[m], m, lo, hi, inv_h) else {
                break;
            };
            let (t, jb) = (run.t, run.t - 1);
            // SAFETY: jb < t < cap (see `run_step`); src values are sample indices < RUN (tp
            // has RUN + 1).
            let (kb, pb) = unsafe {
                let kb = *self.key.get_unchecked(jb);
                // The running sum below: from the stack for an entry older than the run, else
                // from the sample that computed it (both read, one kept: which one is random).
                let old = *self.pre.get_unchecked(jb);
                let new = *r.tp.get_unchecked(*self.src.get_unchecked(jb) as usize);
                (kb, std::hint::select_unpredictable(jb < run.lw, old, new))
            };
            // Evaluate right away: nothing above depends on it, so the processor overlaps it
            // with the next sample's bookkeeping.
            let (tpi, yi) = evaluate_at(g, &ops, t, k, kb, pb, total);
            yl = yi;
            // SAFETY: m < RUN and y.len() >= nb > m.
            unsafe {
                *r.tp.get_unchecked_mut(m + 1) = tpi;
                *y.get_unchecked_mut(m) = yl;
            }
            pb_last = pb;
            m += 1;
            if stays {
                break;
            }
        }
        if m == 0 {
            return 0;
        }
        self.run_end(g, &run, &r.tp, m, pb_last, yl);
        m
    }

    /// Start a noisy run: how many samples it may take at most (`limit`, and few enough that
    /// the stack cannot need compacting: t grows by at most one per sample; 0 when it might,
    /// and the caller's `step_slow` compacts), the moving state, and the top's running sum
    /// before the run.
    #[inline(always)]
    fn run_begin(&mut self, limit: usize) -> (usize, Run, f64) {
        let cap = self.val.len();
        let nb = limit.min((cap - 1).saturating_sub(self.t + 1));
        assert!(self.key.len() == cap && self.pre.len() == cap && self.src.len() == cap && self.t < cap);
        assert!(self.skey.len() == cap + PAD);
        let (t, tk) = (self.t, self.tk);
        // Bring the signed keys below the top up to date (usually nothing or one entry).
        for i in self.sync..t {
            self.skey[PAD + i] = signed(self.key[i], i & 1 == 1);
        }
        let top_max = t % 2 == 1;
        let tp0 = if self.fc.valid() { quad(&self.fc.tp, tk - self.fc.base) } else { self.tp };
        (nb, Run { t, tv: self.tv, tk, tks: signed(tk, top_max), top_max, lw: t + 1 }, tp0)
    }

    /// One sample's stack bookkeeping in a noisy run (sample m of it, input u0): None when the
    /// input repeats or is NaN (the run ends before it); else the new top's key, whether the
    /// input rose, and whether it stayed in the top's cell without a reversal (the run ends
    /// after it). Buries the top with `src` = m: its running sum is the one after sample m - 1.
    #[inline(always)]
    fn run_step(&mut self, run: &mut Run, u0: f64, m: usize, lo: f64, hi: f64, inv_h: f64) -> Option<(f64, bool, bool)> {
        let v = clamp(u0, lo, hi);
        if u0.is_nan() || v == run.tv {
            return None;
        }
        let rising = v > run.tv;
        // After a sample the top is a maximum exactly when the input rose.
        let reversal = rising != run.top_max;
        run.top_max = rising;
        let k = (v - lo) * inv_h;
        let sk = signed(k, rising);
        let t = run.t;
        // SAFETY: t <= t0 + m < cap - 1 (the run length bound of `run_begin`; `wipe_signed`
        // only lowers t), every array has length cap (skey cap + PAD).
        unsafe {
            *self.val.get_unchecked_mut(t) = run.tv;
            *self.key.get_unchecked_mut(t) = run.tk;
            *self.skey.get_unchecked_mut(PAD + t) = run.tks;
            *self.src.get_unchecked_mut(t) = m as u32;
        }
        run.lw = run.lw.min(t);
        // (-inf for the sentinel truncates to a value no key gives.)
        let stays = !reversal & (trunc_i32(k) == trunc_i32(run.tk));
        run.t = wipe_signed(self.skey, t + reversal as usize, sk);
        run.tv = v;
        run.tk = k;
        run.tks = sk;
        Some((k, rising, stays))
    }

    /// End a noisy run of m samples: the running sums of the entries pushed in it (from `tp`,
    /// by `src`; the top's stays in `fc`/`tp`), the cache (or the running sum without one)
    /// after the last sample as `step_slow` leaves them (`pb`: the running sum below the top),
    /// and the top.
    #[inline(always)]
    fn run_end(&mut self, g: &GridKernel, run: &Run, tp: &[f64], m: usize, pb: f64, y: f64) {
        let t = run.t;
        for j in run.lw..t {
            self.pre[j] = tp[self.src[j] as usize];
        }
        let kb = if t == 1 { f64::NEG_INFINITY } else { self.key[t - 1] };
        match g.cache(t, run.tk, kb, pb, self.key[t.saturating_sub(2)], self.total) {
            Some(c) => self.fc = c,
            None => {
                self.fc = FastCache::OFF;
                self.tp = tp[m];
            }
        }
        self.t = t;
        self.tv = run.tv;
        self.tk = run.tk;
        self.y = y;
        // Everything below the top is in sync; the top's slot is written when it is buried.
        self.sync = t;
    }
}

/// The moving part of a noisy run: the top (index, value, key, signed key, kind) and the
/// lowest stack index written so far (entries below it keep their running sums; live entries
/// at or above it were all pushed in this run, the stack being contiguous).
struct Run {
    t: usize,
    tv: f64,
    tk: f64,
    tks: f64,
    top_max: bool,
    lw: usize,
}

/// The top's running sum and the output of a noisy-run sample by the one-sample formulas
/// (`GridKernel::coeffs`, else `evaluate`).
#[inline(always)]
fn evaluate_at(g: &GridKernel, ops: &GridOps<'_>, t: usize, k: f64, kb: f64, pb: f64, total: f64) -> (f64, f64) {
    match g.coeffs(t, k, kb, pb, total) {
        Some((base, c, ct)) => {
            let f = k - base;
            (quad(&ct, f), quad(&c, f))
        }
        None => evaluate(ops, t, k, kb, pb, 0.0, total),
    }
}

/// Pop the extrema the new top (index `t >= 1`, key `k`) wipes out: pairs while it reaches the
/// previous extremum of its kind (index t - 2). The first two tests are branch-free (how many
/// pairs go is random for noise); a third wipe is rarer and loops.
#[inline(always)]
fn wipe(key: &[f64], mut t: usize, k: f64) -> usize {
    let is_max = t & 1 == 1;
    debug_assert!(t >= 1 && t < key.len());
    // Compares rather than a sign times a difference: this is the chain every sample of a
    // noisy run waits on (t -> load -> compare -> t). `&`/`|` keep them branch-free.
    // SAFETY: indices are saturating t - 2 <= t < key.len() (callers assert it).
    let wipes = |t: usize| {
        let kp = unsafe { *key.get_unchecked(t.saturating_sub(2)) };
        (t >= 2) & ((is_max & (k >= kp)) | (!is_max & (k <= kp)))
    };
    let w1 = wipes(t);
    let w2 = w1 & wipes(t.saturating_sub(2));
    t -= 2 * (w1 as usize + w2 as usize);
    if w2 {
        while wipes(t) {
            t -= 2;
        }
    }
    t
}

/// The terms of `GridKernel::coeffs` that do not depend on the running sum below, for the
/// first `m` records of a noisy run, four samples at a time (AVX2 gathers from the cell and
/// kind tables); the same operations in the same order as the scalar formulas, without FMA.
/// Samples whose top shares its cell with the entry below (and the first maximum, recorded
/// that way) are marked in `sp` for the scalar path.
///
/// # Safety
/// The CPU has AVX2; `g.n >= 2` (so record 0 exists for the masked lanes); every entry of
/// `w.k` and `w.kb` up to the next multiple of four past `m` is a key of this grid (in
/// [0, n]) and every `w.s` is -1, 0 or 1: the records' initial zeros and any earlier run's
/// records are, which keeps every load inside the cell and kind tables.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2")]
unsafe fn vec_terms(g: &GridKernel, w: &mut VecRun, m: usize, total: f64) {
    use std::arch::x86_64::*;
    let nodep = g.node.as_ptr() as *const f64;
    let kindp = g.kind.as_ptr() as *const f64;
    let nmax = _mm_set1_epi32(g.n as i32 - 1);
    let one_i = _mm_set1_epi32(1);
    let two = _mm256_set1_pd(2.0);
    let tot = _mm256_set1_pd(total);
    let zero_pd = _mm256_setzero_pd();
    let mut i = 0;
    // Whole groups of four; the last partial group reads past m into the records' spare
    // entries (initialised, never used) and writes results nobody reads.
    while i < m {
        debug_assert!(i + 4 <= VRUN);
        let k = _mm256_loadu_pd(w.k.as_ptr().add(i));
        let kb = _mm256_loadu_pd(w.kb.as_ptr().add(i));
        let sv = _mm256_loadu_pd(w.s.as_ptr().add(i));
        let ik = _mm_min_epi32(_mm256_cvttpd_epi32(k), nmax);
        let ib = _mm_min_epi32(_mm256_cvttpd_epi32(kb), nmax);
        let base = _mm256_cvtepi32_pd(ik);
        let f = _mm256_sub_pd(k, base);
        let p = _mm256_sub_pd(kb, _mm256_cvtepi32_pd(ib));
        // mi = (1 - s) / 2: 1 for a maximum.
        let mi = _mm_srli_epi32::<1>(_mm_sub_epi32(one_i, _mm256_cvtpd_epi32(sv)));
        let special = _mm_cmpeq_epi32(ik, ib);
        let ci = _mm_max_epi32(ik, ib);
        let cj = _mm_min_epi32(ik, ib);
        // tri(ci, cj) = ci (ci - 1) / 2 + cj; 0 for the special lanes (any valid record).
        let tri = _mm_add_epi32(_mm_srli_epi32::<1>(_mm_mullo_epi32(ci, _mm_sub_epi32(ci, one_i))), cj);
        let tri = _mm_andnot_si128(special, tri);
        // Each lane's record is 4 contiguous doubles: four loads and a 4 x 4 transpose are
        // fewer micro-operations than four gathers.
        let mut ti = [0i32; 4];
        _mm_storeu_si128(ti.as_mut_ptr() as *mut __m128i, tri);
        let r0 = _mm256_loadu_pd(nodep.add(4 * ti[0] as usize));
        let r1 = _mm256_loadu_pd(nodep.add(4 * ti[1] as usize));
        let r2 = _mm256_loadu_pd(nodep.add(4 * ti[2] as usize));
        let r3 = _mm256_loadu_pd(nodep.add(4 * ti[3] as usize));
        let (nd0, nd1, nd2, nd3) = transpose4(r0, r1, r2, r3);
        // kind records: (2 ib + mi) and (2 ik + mi), 5 doubles each.
        let five = _mm_set1_epi32(5);
        let kb5 = _mm_mullo_epi32(_mm_add_epi32(_mm_add_epi32(ib, ib), mi), five);
        let kt5 = _mm_mullo_epi32(_mm_add_epi32(_mm_add_epi32(ik, ik), mi), five);
        let kb5 = _mm_andnot_si128(special, kb5);
        let kt5 = _mm_andnot_si128(special, kt5);
        let bz = _mm256_i32gather_pd::<8>(kindp, _mm_add_epi32(kb5, _mm_set1_epi32(4)));
        let mut ki = [0i32; 4];
        _mm_storeu_si128(ki.as_mut_ptr() as *mut __m128i, kt5);
        let (tc0, tc1, tc2, tc3) = transpose4(
            _mm256_loadu_pd(kindp.add(ki[0] as usize)),
            _mm256_loadu_pd(kindp.add(ki[1] as usize)),
            _mm256_loadu_pd(kindp.add(ki[2] as usize)),
            _mm256_loadu_pd(kindp.add(ki[3] as usize)),
        );
        // q = K (nd2) for a maximum, R (nd1) for a minimum; sv the other one.
        let maxmask = _mm256_cmp_pd::<_CMP_LT_OQ>(sv, zero_pd);
        let q = _mm256_blendv_pd(nd1, nd2, maxmask);
        let s2 = _mm256_blendv_pd(nd2, nd1, maxmask);
        // x0 = nd0 + p q - p p bz; x1 = s2 + p nd3
        let x0 = _mm256_sub_pd(_mm256_add_pd(nd0, _mm256_mul_pd(p, q)), _mm256_mul_pd(_mm256_mul_pd(p, p), bz));
        let x1 = _mm256_add_pd(s2, _mm256_mul_pd(p, nd3));
        let c = _mm256_mul_pd(sv, x0);
        let t1 = _mm256_mul_pd(sv, x1);
        let d = _mm256_mul_pd(f, _mm256_add_pd(t1, _mm256_mul_pd(f, tc2)));
        let e = _mm256_sub_pd(_mm256_mul_pd(two, tc0), tot);
        let y1 = _mm256_mul_pd(two, _mm256_add_pd(t1, tc1));
        let b = _mm256_mul_pd(f, _mm256_add_pd(y1, _mm256_mul_pd(f, tc3)));
        _mm256_storeu_pd(w.c.as_mut_ptr().add(i), c);
        _mm256_storeu_pd(w.d.as_mut_ptr().add(i), d);
        _mm256_storeu_pd(w.e.as_mut_ptr().add(i), e);
        _mm256_storeu_pd(w.b.as_mut_ptr().add(i), b);
        _mm_storeu_si128(w.sp.as_mut_ptr().add(i) as *mut __m128i, special);
        i += 4;
    }
}

/// Columns of four rows of four doubles.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,avx2")]
#[inline]
unsafe fn transpose4(
    r0: std::arch::x86_64::__m256d,
    r1: std::arch::x86_64::__m256d,
    r2: std::arch::x86_64::__m256d,
    r3: std::arch::x86_64::__m256d,
) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d, std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    let a = _mm256_unpacklo_pd(r0, r1); // r0[0] r1[0] r0[2] r1[2]
    let b = _mm256_unpackhi_pd(r0, r1); // r0[1] r1[1] r0[3] r1[3]
    let c = _mm256_unpacklo_pd(r2, r3);
    let d = _mm256_unpackhi_pd(r2, r3);
    (
        _mm256_permute2f128_pd::<0x20>(a, c),
        _mm256_permute2f128_pd::<0x20>(b, d),
        _mm256_permute2f128_pd::<0x31>(a, c),
        _mm256_permute2f128_pd::<0x31>(b, d),
    )
}

/// `[-1, 1]`: picked by index (0 or 1) rather than built or selected per sample (a local array
/// is stored to the stack every iteration; a select becomes a branch).
static SIGN: [f64; 2] = [-1.0, 1.0];

/// `k` for a maximum, `-k` for a minimum (exact).
#[inline(always)]
fn signed(k: f64, is_max: bool) -> f64 {
    k * SIGN[is_max as usize]
}

/// [`wipe`] on signed keys (see `Preisach::skey`): the top (index `t >= 1`, signed key `sk`)
/// wipes a pair while `sk >= skey[PAD + t - 2]`; the padding and the sentinel stop it, so no
/// bounds arithmetic is needed, and the kind needs no select.
#[inline(always)]
fn wipe_signed(skey: &[f64], mut t: usize, sk: f64) -> usize {
    debug_assert!(t >= 1 && PAD + t < skey.len());
    // SAFETY: PAD + t - 4 >= 0 for t >= 1 and PAD + t < skey.len() (callers assert it).
    let at = |i: usize| unsafe { *skey.get_unchecked(PAD + i - 4) };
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

/// The top's running sum and the output without a quadratic (general Everett evaluation), for
/// a top at index t >= 1 with key k above an entry with key kb and running sum pb; v is the
/// clamped input (for the memoryless relays).
#[inline(always)]
fn evaluate<O: Ops>(ops: &O, t: usize, k: f64, kb: f64, pb: f64, v: f64, total: f64) -> (f64, f64) {
    let (tp, mu) = if t % 2 == 1 {
        if t == 1 {
            (0.0, ops.h(k))
        } else {
            let tp = pb - ops.g(k, kb);
            (tp, tp + ops.h(k))
        }
    } else {
        let tp = pb + ops.g(kb, k);
        (tp, tp)
    };
    let mu = mu + ops.memoryless(v);
    (tp, 2.0 * mu - total)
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
        let s = n + 1;
        let wt = |i: usize, j: usize| {
            if i < n && j < n {
                weights[i * n + j]
            } else {
                0.0
            }
        };
        // C: 2-D prefix of whole cells.
        let mut c = vec![0.0; s * s];
        for i in 0..n {
            for j in 0..n {
                c[(i + 1) * s + j + 1] = c[i * s + j + 1] + c[(i + 1) * s + j] - c[i * s + j] + wt(i, j);
            }
        }
        let diag: Vec<f64> = (0..n).map(|i| wt(i, i)).collect();
        let mut node = vec![[0.0; 4]; n * n.saturating_sub(1) / 2];
        let mut dnode = vec![[0.0; 4]; n];
        for i in 0..n {
            // R: running row sum left of j.
            let mut r = 0.0;
            for j in 0..=i {
                let e = [c[i * s + j], r, 0.0, wt(i, j)];
                if j < i {
                    node[tri(i, j)] = e;
                } else {
                    dnode[i] = e;
                }
                r += wt(i, j);
            }
        }
        for j in 0..n {
            // K: running column sum below the diagonal, plus twice the diagonal cell.
            let mut k = 0.0;
            for i in j + 1..n {
                node[tri(i, j)][2] = k + 2.0 * diag[j];
                k += wt(i, j);
            }
        }
        let (rev, rev_pre) = if rev.is_empty() { (vec![0.0; n], vec![0.0; n + 1]) } else { (rev, rev_pre) };
        // The reversible part below b enters G(a, b) as R(b) = rev_pre[j] + fb rev[j] (for b in
        // cell j < cell of a): folded into C and K.
        for i in 1..n {
            for j in 0..i {
                let e = &mut node[tri(i, j)];
                e[0] += rev_pre[j];
                e[2] += rev[j];
            }
        }
        let mut hrow = vec![[0.0; 3]; n];
        let mut rows_below = 0.0;
        for i in 0..n {
            let off: f64 = (0..i).map(|j| wt(i, j)).sum();
            let (rp, rc) = (rev_pre[i], rev[i]);
            hrow[i] = [rows_below + rp, off + rc, diag[i]];
            rows_below += off + diag[i];
        }
        let total = weights.iter().sum::<f64>() + rev.iter().sum::<f64>();
        let mut kind = vec![[0.0; 5]; 2 * n];
        for i in 0..n {
            let (h, d) = (hrow[i], diag[i]);
            kind[2 * i] = [0.0, 0.0, -d, -2.0 * d, 0.0];
            kind[2 * i + 1] = [h[0], h[1], 0.0, 2.0 * h[2], d];
        }
        let kern = GridKernel {
            n,
            lo: u_min,
            inv_h: n as f64 / (u_max - u_min),
            node,
            dnode,
            diag,
            hrow,
            rev,
            rev_pre,
            kind,
            row: (0..n).map(|i| if i == 0 { 0 } else { tri(i, 0) }).collect(),
        };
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
            val: vec![0.0; cap],
            key: vec![0.0; cap],
            pre: vec![0.0; cap],
            len: 1,
            y: -total,
            init: Vec::new(),
            fc: FastCache::OFF,
            src: vec![0; cap],
            run: None,
            skey: vec![f64::INFINITY; cap + PAD],
            sync: 0,
        };
        p.reset();
        p
    }

    /// Stack capacity (entries, including the sentinel).
    pub fn capacity(&self) -> usize {
        self.val.len()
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
        self.val = vec![0.0; cap];
        self.key = vec![0.0; cap];
        self.pre = vec![0.0; cap];
        self.src = vec![0; cap];
        self.skey = vec![f64::INFINITY; cap + PAD];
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
            lo: self.lo,
            hi: self.hi,
            total: self.total,
            tol: self.tol,
            val: vec![0.0; cap],
            key: vec![0.0; cap],
            pre: vec![0.0; cap],
            len: 1,
            y: -self.total,
            init: Vec::new(),
            fc: FastCache::OFF,
            src: vec![0; cap],
            run: None,
            skey: vec![f64::INFINITY; cap + PAD],
            sync: 0,
        };
        tmp.go_negative();
        for &u in pts {
            tmp.process(u);
        }
        tmp.memory().to_vec()
    }

    fn go_negative(&mut self) {
        self.val[0] = f64::NEG_INFINITY;
        self.key[0] = f64::NEG_INFINITY;
        self.pre[0] = 0.0;
        self.len = 1;
        self.y = -self.total;
        self.fc = FastCache::OFF;
        self.sync = 0;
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
    pub fn memory(&self) -> &[f64] {
        &self.val[1..self.len]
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
    fn stack(&mut self) -> (Stack<'_>, &Kernel, &mut Option<Box<RunScratch>>) {
        let t = self.len - 1;
        (
            Stack {
                tv: self.val[t],
                tk: self.key[t],
                tp: self.pre[t],
                t,
                val: &mut self.val,
                key: &mut self.key,
                pre: &mut self.pre,
                src: &mut self.src,
                skey: &mut self.skey,
                sync: self.sync,
                lo: self.lo,
                hi: self.hi,
                // Keys of a grid are grid coordinates: the tolerance in those units.
                tol: match &*self.kern {
                    Kernel::Grid(g) => self.tol * g.inv_h,
                    Kernel::Relays(_) => 0.0,
                },
                y: self.y,
                total: self.total,
                fc: self.fc,
            },
            &self.kern,
            &mut self.run,
        )
    }

    /// Write the top back and take the stack's scalars.
    #[inline(always)]
    fn finish(st: Stack<'_>) -> (usize, f64, FastCache, usize) {
        let Stack { val, key, pre, t, tv, tk, tp, y, fc, sync, .. } = st;
        val[t] = tv;
        key[t] = tk;
        pre[t] = tp;
        (t + 1, y, fc, sync.min(t))
    }

    /// One sample: never fails, never allocates. NaN is ignored; other inputs are clamped.
    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let (mut st, kern, _) = self.stack();
        match kern {
            Kernel::Relays(k) => st.step(&RelayOps(k), u),
            Kernel::Grid(k) => st.step(&GridOps { k }, u),
        };
        let (len, y, fc, sync) = Self::finish(st);
        self.len = len;
        self.y = y;
        self.fc = fc;
        self.sync = sync;
        y
    }

    /// A block; `y.len()` must equal `u.len()` (extra elements of the longer one are ignored).
    pub fn process_block(&mut self, u: &[f64], y: &mut [f64]) {
        let (mut st, kern, run) = self.stack();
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
                    // `step`'s fast path, so the result does not depend on where runs start).
                    // Whether a run starts at all is tested without looking at the kind of the
                    // top (random for noise, where runs are nearly always empty); inside a run,
                    // which is long on slow inputs, the loop for that kind tests two compares.
                    let fc = st.fc;
                    let mut tk = st.tk;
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
                        st.tk = tk;
                        st.tv = u[i - 1];
                        st.y = y[i - 1];
                        slow = false;
                    }
                    if i < n {
                        // A noisy run pays off when samples keep missing the fast path (noise);
                        // a slow input misses it once per cell crossing, one sample at a time.
                        let m = if noisy & slow { st.noisy_run(k, &u[i..], &mut y[i..], run.get_or_insert_with(RunScratch::new)) } else { 0 };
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
        let (len, yv, fc, sync) = Self::finish(st);
        self.len = len;
        self.y = yv;
        self.fc = fc;
        self.sync = sync;
    }

    /// A full copy of the memory.
    pub fn state(&self) -> PreisachState {
        PreisachState { points: self.memory().to_vec() }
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
    let mut init_filled = 0usize;
    for (t, &x) in u.iter().enumerate() {
        if init_filled == 0 {
            // The initial memory (entries 1..len) before the first sample.
            for k in 1..mem.len {
                fill(&mut cp, &mut fa, &mut fb, &mem.val, k);
            }
            init_filled = 1;
        }
        mem.process(x);
        let top = mem.len - 1;
        if top >= 1 {
            fill(&mut cp, &mut fa, &mut fb, &mem.val, top);
        }
        let row = &mut out[t * cells..(t + 1) * cells];
        if top == 0 {
            row.iter_mut().for_each(|y| *y = -1.0);
            continue;
        }
        let base = &cp[top * cells..(top + 1) * cells];
        if top % 2 == 1 {
            // A live maximum adds H(val[top]) = G(val[top], u_max).
            let a = mem.val[top];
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

    /// process_block (the noisy runs, AVX2 and portable, and the in-cell fast path) against one sample
    /// at a time through `process`, bitwise, on inputs that exercise every exit of a run:
    /// plateaus, NaN, clamping, slow stretches, a small stack that must compact, the first
    /// maximum, tops sharing a cell with the entry below (coarse grids), a reversible part;
    /// and in random chunks with state round trips.
    #[test]
    fn noisy_runs_equal_sample_by_sample() {
        noisy_runs_case(5);
        // The portable path too (AVX2 machines take the vector one).
        PORTABLE.with(|c| c.set(true));
        noisy_runs_case(6);
        PORTABLE.with(|c| c.set(false));
    }

    thread_local! {
        /// Makes the noisy runs take the portable path (tests only).
        pub(super) static PORTABLE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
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
                    panic!("a={a:?} b={b:?} u={us:?} y1={y1} y2={y2} mem={:?} keys={:?}", p.memory(), &p.key[..p.len]);
                }
            }
        }
    }
}
