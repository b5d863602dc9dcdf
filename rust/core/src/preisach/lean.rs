//! The inverse's lean path on a density: one sample of the general solver (`solve_grid`), for
//! the memory and target noise brings nearly every sample, read straight off the stack.
//!
//! The general solver reads the memory through a `View` (a copy of the stack's fields, built
//! per sample), tries the direction the previous target suggests and, when that was wrong, the
//! other, and returns its answer through an `Option` of a tuple; callgrind counted about 900
//! instructions a white-noise sample on a 100 x 100 grid (the forward operator takes about 75).
//! Here the cases that need none of that are taken first: a move of the output in the guessed
//! direction, from a top (not negative saturation), without a chatter tolerance, to a target the
//! branch reaches before saturation, with room on the stack for a reversal. The walk to the
//! segment holding the target is the general one, and the segment is solved by the same
//! function (`solve_segment`), so the input found is the general solver's to the bit; the input
//! is committed through `Stack::step`, as there. Anything else returns `None` before the memory
//! changes, and the general solver takes the sample.

use super::branch_table::BranchTable;
use super::grid::{trunc_i32, GridKernel, GridOps};
use super::inverse::{cell_holds, solve_segment, CellTerms, Segment};
use super::stack::{clamp, wipe, FastCache, Slot, Stack, KIND, PAD};

/// What the lean path needs of the inverse, formed once per block.
pub(super) struct LeanGrid<'a> {
    pub(super) k: &'a GridKernel,
    pub(super) bt: &'a BranchTable,
    pub(super) gain: f64,
    pub(super) slack: f64,
    /// The total weight W (the output in saturation is +-W).
    pub(super) total: f64,
    /// The span of the outputs, `2 W + g (u_max - u_min)`, as `View::of` forms it.
    pub(super) span: f64,
    /// The cell width in inputs, as `solve_grid` forms it.
    pub(super) hu: f64,
}

impl LeanGrid<'_> {
    /// The targets from `y[i]` on that the lean path takes, solved into `u` and committed to
    /// `st`; returns the index of the first it does not take (`n` when it took them all): a
    /// target the top's cell holds (`cell_holds`, tested first, as `process_block` does, so
    /// the in-cell solver keeps those) or one `sample` declines. One loop out of line, with
    /// the per-sample test and the direction's guess inside it: the general block loop around
    /// it keeps many values live, and a call per sample paid for saving them.
    #[inline(never)]
    pub(super) fn run(&self, st: &mut Stack<'_>, y: &[f64], u: &mut [f64], mut i: usize) -> usize {
        let n = y.len().min(u.len());
        let (gain, slack, hu) = (self.gain, self.slack, self.hu);
        if i >= n {
            return i;
        }
        // The previous target (as `process_block` forms it): the output it met, to rounding.
        let mut prev = if i > 0 { y[i - 1] } else { st.y + gain * if st.t == 0 { st.lo } else { st.top.val } };
        // Whether the top is one `commit` built itself (not moved by the in-cell fast path since).
        let mut fresh = false;
        while i < n {
            // SAFETY: i < n <= y.len() and u.len().
            let yi = unsafe { *y.get_unchecked(i) };
            if cell_holds(st, gain, slack, hu, yi) {
                break;
            }
            let got = if yi > prev { self.sample::<true>(st, yi, fresh) } else { self.sample::<false>(st, yi, fresh) };
            let Some((ui, built)) = got else { break };
            fresh = built;
            // SAFETY: as above.
            unsafe { *u.get_unchecked_mut(i) = ui };
            prev = yi;
            i += 1;
        }
        i
    }

    /// The input reaching target `y` by a move in direction `UP` (rising), committed to `st`;
    /// `None`, with `st` untouched, when the sample is not one for the lean path. The stack's
    /// chatter tolerance must be 0 (the caller checks it once a block). `fresh`: the top is one
    /// `commit` built (its fraction and signed key are then up to date: `GridKernel::refresh`
    /// would recompute the same bits from its key and cell, the operations `top_of_kind` ran).
    /// Also returns whether the top after the sample is again one `commit` built.
    #[inline(always)]
    pub(super) fn sample<const UP: bool>(&self, st: &mut Stack<'_>, y: f64, fresh: bool) -> Option<(f64, bool)> {
        let t = st.t;
        // The sentinel alone (no top to move), or a reversal that might need compacting.
        if t == 0 || t + 1 + PAD >= st.s.len() {
            return None;
        }
        let (k, gain) = (self.k, self.gain);
        let mut top = st.top;
        // The in-cell fast path moves the key alone; recomputing the rest is exact either way.
        if !fresh {
            k.refresh(t % 2, &mut top);
        }
        let u0 = top.val;
        let g0 = st.y + gain * u0;
        let sg = if UP { 1.0 } else { -1.0 };
        // A move beyond the slack in this direction (NaN fails).
        if !(sg * (y - g0) > self.slack) {
            return None;
        }
        let top_is_max = t % 2 == 1;
        let mut bi = if top_is_max == UP { t - 1 } else { t };
        let (mut xs, mut gs) = (top.key, g0);
        let s = &*st.s;
        let (xe, ue, ge) = loop {
            if bi >= 2 {
                // SAFETY: 2 <= bi <= t and PAD + t + 1 < s.len() (checked above).
                let w = unsafe { at(s, PAD + bi - 1) };
                let gw = w.y + gain * w.val;
                if sg * (gw - y) >= 0.0 {
                    break (w.key, w.val, gw);
                }
                (xs, gs) = (w.key, gw);
                bi -= 2;
            } else {
                let (xe, ue) = if UP { (k.n as f64, st.hi) } else { (0.0, st.lo) };
                let g_end = sg * self.total + gain * ue;
                if sg * (g_end - y) < 0.0 {
                    // Beyond the branch's end: clamped, the general solver counts it.
                    return None;
                }
                break (xe, ue, g_end);
            }
        };
        // SAFETY: bi <= t, as above.
        let b = if bi == t { &top } else { unsafe { at(s, PAD + bi) } };
        let seg = Segment { xs, gs, xe, ue, ge };
        let (u, terms) = solve_segment::<UP>(k, self.bt, b, &seg, gain, st.lo, self.hu, u0, g0, self.span, y);
        let built = commit::<UP>(st, k, u, bi, &terms, &top);
        Some((u, built))
    }
}

/// Slot `i` of the stack without the bounds check, for indices the lean path has shown to lie
/// in range (each call states why).
///
/// # Safety
/// `i < s.len()`.
#[inline(always)]
unsafe fn at(s: &[Slot], i: usize) -> &Slot {
    debug_assert!(i < s.len());
    // SAFETY: the caller's.
    unsafe { s.get_unchecked(i) }
}

/// `st.step(u)` kept out of the lean loop: the cases `commit` leaves to it are rare on noise,
/// and four inlined copies of the general step (two directions, two cases) left the loop
/// short of registers.
#[cold]
#[inline(never)]
fn step_out_of_line(st: &mut Stack<'_>, k: &GridKernel, u: f64) {
    st.step(&GridOps { k }, u);
}

/// `st.step(u)` for an input found by a move in direction `UP` (a top of that kind) over the
/// base at index `bi`, reusing the terms of the cell the solve ended in when the new top lands
/// in that cell over that base (what `GridKernel::top` and `GridKernel::cache` would read
/// again): the same operations on the same values, so the memory is the step's to the bit.
/// Whatever differs from that case (the in-cell fast path, no move, another cell or base) goes
/// through `Stack::step`. The stack's chatter tolerance is 0 and a reversal does not fill it
/// (the lean path's preconditions). `live` is the top refreshed (`GridKernel::refresh`), as
/// `sample` read it. Returns whether the new top is one built here (not by `Stack::step`).
#[inline(always)]
fn commit<const UP: bool>(st: &mut Stack<'_>, k: &GridKernel, u: f64, bi: usize, terms: &CellTerms, live: &Slot) -> bool {
    let x = k.coord(u);
    if st.fc.continues(st.top.key, x) || u.is_nan() || u == st.top.val {
        step_out_of_line(st, k, u);
        return false;
    }
    let v = clamp(u, st.lo, st.hi);
    if v == st.top.val || (v > st.top.val) != UP {
        step_out_of_line(st, k, u);
        return false;
    }
    let mi = UP as usize;
    let t = st.t;
    let reversal = UP != (t % 2 == 1);
    let kk = k.coord(v);
    debug_assert!(st.tol == 0.0 && PAD + t + 1 < st.s.len());
    // `Stack::step_slow` refreshes the top when the cache is on (the refresh `sample` did).
    // SAFETY: PAD + t + 1 < s.len() (the lean path's precondition, asserted above).
    unsafe { *st.s.get_unchecked_mut(PAD + t) = if st.fc.valid() { *live } else { st.top } };
    let [sd, s2, edge, _] = KIND[mi];
    let t = wipe(st.s, t + reversal as usize, kk * sd);
    st.t = t;
    // The wipe leaves 1 <= t <= the old t + 1, so PAD + t - 2 >= 0 and PAD + t - 1 < s.len().
    debug_assert!(t >= 1 && PAD + t < st.s.len());
    // SAFETY: as just stated.
    let b = unsafe { at(st.s, PAD + t - 1) };
    let ck = trunc_i32(kk);
    let top = if (ck as i64 == terms.cell) & (t - 1 == bi) {
        // `GridKernel::top_of_kind` for a cell other than the base's, on the solve's terms.
        let xf = sd * (kk - (ck as f64 + edge));
        let (a0, a1, dm) = (terms.a0, terms.a1, terms.dm);
        let y = (b.y + s2 * a0) + s2 * (xf * (a1 + xf * dm));
        let top = Slot { skey: kk * sd, val: v, key: kk, y, z: xf, cell: ck as i64 };
        // `GridKernel::cache` (the top's cell is not the base's), on the same terms.
        let base = top.cell as f64 + edge;
        let c = top.cell as f64;
        let e = if mi == 1 { (c + 1.0).min(k.n as f64) } else { c.next_down() };
        let e = sd * e;
        // SAFETY: PAD + t - 2 lies in range (see `b`).
        let sprev = unsafe { at(st.s, PAD + t - 2) }.skey;
        let lim = sd * if sprev < e { sprev } else { e };
        st.fc = FastCache { base, y: [b.y + s2 * a0, 2.0 * a1, s2 * dm], lim, dir: sd };
        top
    } else {
        let top = k.top(mi, kk, ck, v, b);
        // SAFETY: PAD + t - 2 lies in range (see `b`).
        let sprev = unsafe { at(st.s, PAD + t - 2) }.skey;
        st.fc = k.cache(mi, &top, b, sprev).unwrap_or(FastCache::OFF);
        top
    };
    st.top = top;
    // `Stack::step_slow`'s output: the top's plus the memoryless relays' (none on a grid).
    st.y = top.y + 0.0;
    true
}
