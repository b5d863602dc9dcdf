//! The inverse of the Preisach operator: for each target `y` the input `u` at which the output
//! branch from the current memory reaches `y = P(u) + g u` (`g >= 0`, the linear gain), fed to
//! an own copy of the operator so that the memory follows the inputs produced.
//!
//! # The branch
//! From the current memory a move of the input in one direction follows a monotone branch: a
//! rising input (target above the current output) builds a maximum above a base entry, the
//! dominant minimum below it, and `P(u) = y(base) + 2 E(base, u)`; each time it reaches the
//! previous maximum, the pair wipes out and the base becomes the minimum below it (falling:
//! mirrored). The output is continuous across a wipe, and at the wiped maximum it is the output
//! stored with that entry (each entry holds the output at its turning point, computed from the
//! entry below it, which is the base after the wipe): the segment holding the target is found
//! by comparing it with those stored outputs, for free. The branch always ends in saturation
//! (`P(u_max) = W`, `P(u_min) = -W`), so the reachable outputs are `[-W + g u_min, W + g u_max]`
//! whatever the memory (the saturated end is taken as `+-W`, not evaluated); a target beyond them (by more than `1e-12` of that span) is clamped to
//! the input range's end and counted. A target within `1e-12` of the span of the current output
//! does not move the input (rounding alone would otherwise leave tiny loops in the memory).
//!
//! # Densities
//! Inside a segment the base is fixed and the output is, cell by cell along the moving key, the
//! grid kernel's quadratic (see `GridKernel::top`), plus the linear part. The cell holding the
//! target is found on the cell edges: for a small move (under 1/16 of the output span) by
//! galloping from the current key (one or two evaluations); for a large one (noise) from a guess
//! out of the branch table (`branch_table.rs`: where the branch from each edge reaches given
//! fractions of its mass), checked on the two edges around it read together, then by the
//! secant or bisection (about 1.1 rounds of two reads on white noise, where galloping took 7
//! dependent reads). Both find the same edge. Then the quadratic is solved in the
//! form without cancellation, `w = 2 r / (A + sqrt(A^2 + 4 B r))`, for the fraction `w >= 0`
//! moved into the cell. Cells without mass are plateaus: the first point reaching the target is
//! taken, the smallest move. The direction of a general move is guessed from the previous
//! target (known long before the output it met, which decides: a wrong guess solves again) so
//! that the branch on it does not wait for the previous sample. While the
//! input stays in the top's cell the forward operator's in-cell quadratic (`FastCache`) is the
//! same one, and a sample is solved from it directly.
//!
//! # Relays
//! The output is a step function of the input: it changes only at thresholds (a rising input
//! switches relays at `u >= alpha`, a falling one at `u <= beta`; memoryless relays at their
//! threshold, and just below it when falling). The knots are those values; the first knot (in
//! the direction of motion) whose output reaches the target within the slack is the smallest
//! input reaching it (bisected after galloping, each evaluation the forward step's own
//! arithmetic, wipes included, with what belongs to the knot alone computed once: its relay
//! class, the row total of a maximum there and the memoryless output; that halved the cost of
//! white noise). With a linear gain
//! the output rises inside a level too and the
//! target is met there exactly when it lies below the next jump.
//!
//! # Exactness
//! The input found is committed through the operator copy's own sample step (`Stack::step`, what
//! `Preisach::process` runs), so the memory is bitwise what a forward operator fed the same
//! inputs holds, in any chunking, and the output error is rounding (the
//! quadratic's root and the conversion between keys and inputs). A chatter tolerance merges the
//! top into the extremum before it at a reversal: the branch then leaves that extremum (the
//! output jumps against the move first), which the inverse follows, exact too. A full stack (compaction, rare: the default capacity is far
//! above what ordinary signals need) changes the memory at a reversal after the fact; that the
//! inverse does not model, and its error shows in `P(u)`.

use std::sync::Arc;

use super::branch_table::BranchTable;
use super::lean::LeanGrid;
use super::grid::{tri, trunc_i32, GridKernel, GridOps};
use super::relays::{RelayKernel, RelayOps};
use super::stack::{quad, FastCache, Ops, Slot, Stack, KIND, PAD};
use super::{Kernel, Preisach, PreisachState};
use crate::error::Error;
use crate::streaming::forward_streaming;

/// Targets within this fraction of the output span beyond what a branch reaches are reached at
/// its end (not clamped), targets within it of the current output do not move the input, and
/// for relays a level within it of the target reaches the target: sums of weights formed along
/// different memories differ by rounding.
pub const REACH_SLACK: f64 = 1e-12;

/// A move of the output by more than this fraction of its span is searched from the branch
/// table's guess; a shorter one by galloping from its start.
const LONG_MOVE: f64 = 1.0 / 16.0;

/// The streaming inverse of a [`Preisach`] operator (see the module docs). Cloning shares the
/// operator's tables.
#[derive(Clone, Debug)]
pub struct InversePreisach {
    op: Preisach,
    gain: f64,
    /// Absolute slack: [`REACH_SLACK`] times the output span.
    slack: f64,
    clamped: u64,
    /// Relays: the inputs where the output can change, rising and falling (empty for a grid).
    knots: Arc<Knots>,
    /// A density: the first guesses of the search (empty for relays).
    table: Arc<BranchTable>,
}

#[derive(Debug, Default)]
struct Knots {
    /// Inputs where a rising input switches relays up: the alpha values, the memoryless
    /// thresholds and the range's end, ascending and distinct.
    up: Vec<f64>,
    /// Inputs where a falling input switches relays down: the beta values, the largest input
    /// below each memoryless threshold and the range's start, ascending and distinct.
    down: Vec<f64>,
    /// Per knot, what an evaluation of the branch there needs besides the base entry (see
    /// [`KnotAt`]), in the order of `up` and `down`.
    up_at: Vec<KnotAt>,
    down_at: Vec<KnotAt>,
}

/// A knot's share (the key of a maximum at each `up` knot and of a minimum at each `down` knot
/// included: each evaluation of the search would otherwise pay a binary search for it) of the branch's output, computed once: the evaluation in [`solve_relays`]
/// would otherwise convert the key, search the memoryless class and read the row total for
/// every call. Each value is what `RelayOps::top` and `RelayOps::memoryless` compute at the
/// knot, so the output is bitwise theirs.
#[derive(Clone, Copy, Debug)]
struct KnotAt {
    /// The key (relay class) of a top at the knot, as `f64` (for the wipe tests) and as an index.
    key: f64,
    ku: usize,
    /// For a maximum (an `up` knot): `g(key, bu.len())`, the weight of the relays with alpha
    /// class below the key; unused for a minimum.
    row: f64,
    /// The memoryless relays' output at the knot.
    mem: f64,
}

impl Knots {
    fn of(k: &RelayKernel, lo: f64, hi: f64) -> Self {
        let tidy = |mut v: Vec<f64>| {
            v.retain(|&x| (lo..=hi).contains(&x));
            v.sort_by(|a, b| a.total_cmp(b));
            v.dedup_by(|a, b| a == b);
            v
        };
        let mut up: Vec<f64> = k.au.iter().chain(&k.diag_t).copied().collect();
        up.push(hi);
        let mut down: Vec<f64> = k.bu.iter().copied().chain(k.diag_t.iter().map(|t| t.next_down())).collect();
        down.push(lo);
        let (up, down) = (tidy(up), tidy(down));
        let up_key: Vec<f64> = up.iter().map(|&x| k.key_max(x)).collect();
        let down_key: Vec<f64> = down.iter().map(|&x| k.key_min(x)).collect();
        let ops = RelayOps(k);
        let nb = k.bu.len() as f64;
        let at = |x: f64, key: f64, row: f64| {
            // The memoryless output as `Stack::step` computes it, from the top's class there.
            let top = Slot { cell: k.diag_class(x) as i64, ..Slot::PAD };
            KnotAt { key, ku: key as usize, row, mem: ops.memoryless(x, &top) }
        };
        let up_at = up.iter().zip(&up_key).map(|(&x, &key)| at(x, key, k.g(key, nb))).collect();
        let down_at = down.iter().zip(&down_key).map(|(&x, &key)| at(x, key, 0.0)).collect();
        Knots { up, down, up_at, down_at }
    }
}

/// The memory as the solver reads it: the stack's slots, its live top (cell data brought up
/// to date: the in-cell fast path moves the key alone) and the output; and where the branch
/// starts, the current input (`u_min` in negative saturation) and the output
/// with the linear part.
struct View<'a> {
    s: &'a [Slot],
    t: usize,
    top: Slot,
    y: f64,
    lo: f64,
    hi: f64,
    /// The chatter tolerance in keys (0: none).
    tol: f64,
    /// The total weight W: the output in saturation is +-W.
    total: f64,
    /// The span of the outputs, `2 W + g (u_max - u_min)`.
    span: f64,
    u0: f64,
    g0: f64,
}

impl<'a> View<'a> {
    #[inline(always)]
    fn of(st: &'a Stack<'_>, kern: &Kernel, total: f64, gain: f64) -> View<'a> {
        let mut top = st.top;
        if st.t >= 1 {
            if let Kernel::Grid(k) = kern {
                k.refresh(st.t % 2, &mut top);
            }
        }
        let u0 = if st.t == 0 { st.lo } else { top.val };
        View { s: st.s, t: st.t, top, y: st.y, lo: st.lo, hi: st.hi, tol: st.tol, total, span: 2.0 * total + gain * (st.hi - st.lo), u0, g0: st.y + gain * u0 }
    }

    /// Stack entry `i` (the top is the refreshed copy).
    #[inline(always)]
    fn entry(&self, i: usize) -> Slot {
        if i == self.t {
            self.top
        } else {
            self.s[PAD + i]
        }
    }

    /// Entry `i - 1` as stored; for `i = 0` the padding below the sentinel (`skey = +inf`, as the
    /// sentinel's: neither is ever wiped).
    #[inline(always)]
    fn below(&self, i: usize) -> &Slot {
        &self.s[PAD + i - 1]
    }

    /// Index of the base entry of a move in direction `rising` (the top itself on a reversal).
    /// Not for a falling move from negative saturation (there is none).
    #[inline(always)]
    fn base(&self, rising: bool) -> usize {
        let top_is_max = self.t % 2 == 1;
        if top_is_max == rising {
            self.t - 1
        } else {
            self.t
        }
    }
}

/// The first `j` in `0..m` for which `reached(j)` holds (`m` when none does), for a predicate
/// that is monotone in `j`: by galloping from 0 (so a short move costs one or two calls), then
/// bisecting.
#[inline(always)]
fn first_reaching(m: usize, mut reached: impl FnMut(usize) -> bool) -> usize {
    let (mut lo, mut step) = (0usize, 1usize);
    let mut hi = m;
    while lo < m {
        let j = (lo + step - 1).min(m - 1);
        if reached(j) {
            hi = j;
            break;
        }
        lo = j + 1;
        step *= 2;
    }
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if reached(mid) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo
}

/// The first `j` in `0..m` whose value `val(j)` is `reached` (`m` when none is), for values
/// monotone in `j` between a start (position `p0` in `[-1, 0]`, value `f0`, not reached) and an
/// end (position `pm` in `[m - 1, m]`, value `fm`, taken as reached), by interpolation: the
/// crossing of the straight line through the bracket's ends gives an index `j`, and `j` and
/// `j + 1` are evaluated together (two independent reads, so the processor overlaps them); when
/// they straddle the target the search is over. On a smooth branch the first guess is usually
/// right or one cell off, where galloping and bisection take `2 log2` of the move in dependent
/// reads (about 7 for a jump across a 100-cell grid). A round that does not halve the bracket is
/// followed by a bisection, so no branch costs more than about twice the rounds of bisection.
/// For a monotone predicate the index is the one [`first_reaching`] finds.
#[inline(always)]
fn first_reaching_interpolated(
    m: usize,
    first_guess: impl Fn() -> f64,
    (p0, f0): (f64, f64),
    (pm, fm): (f64, f64),
    y: f64,
    val: impl Fn(usize) -> f64,
    reached: impl Fn(f64) -> bool,
) -> usize {
    // Invariant: lo (-1: the start) is not reached, hi (m: the end) is.
    let (mut lo, mut hi) = (-1isize, m as isize);
    let (mut p_lo, mut f_lo, mut p_hi, mut f_hi) = (p0, f0, pm, fm);
    // The pairs: first the two around the guess, then the secant's or the bisection's.
    let mut round = 0;
    let mut bisect = false;
    while hi - lo > 1 {
        let width = hi - lo;
        round += 1;
        let guess = if round == 1 {
            // The first guess is finite (a key off the branch table): the bare conversion.
            trunc_i32(first_guess()) as isize
        } else if bisect {
            lo + width / 2
        } else {
            // Truncation is the floor wherever the clamp does not decide (p >= 0); NaN gives 0.
            (p_lo + (y - f_lo) / (f_hi - f_lo) * (p_hi - p_lo)) as isize
        };
        let ja = guess.clamp(lo + 1, hi - 1);
        let jb = ja + 1;
        let fa = val(ja as usize);
        let fb = if jb < hi { val(jb as usize) } else { f_hi };
        if reached(fa) {
            (hi, p_hi, f_hi) = (ja, ja as f64, fa);
        } else if jb < hi && !reached(fb) {
            (lo, p_lo, f_lo) = (jb, jb as f64, fb);
        } else {
            (lo, p_lo, f_lo) = (ja, ja as f64, fa);
            if jb < hi {
                (hi, p_hi, f_hi) = (jb, jb as f64, fb);
            }
        }
        bisect = round > 1 && 2 * (hi - lo) > width;
    }
    hi as usize
}

/// `x` limited to `[a, b]` (a <= b) without the panics of `f64::clamp`.
#[inline(always)]
fn limit(x: f64, a: f64, b: f64) -> f64 {
    if x < a {
        a
    } else if x > b {
        b
    } else {
        x
    }
}

/// The smallest `w >= 0` with `a w + b w^2 = r` (`a, b >= 0`): the root without cancellation;
/// 0 for `r <= 0`, infinity on a plateau (`a = b = 0`) that never reaches `r > 0`.
#[inline(always)]
fn root(a: f64, b: f64, r: f64) -> f64 {
    if r > 0.0 {
        let d = a + (a * a + 4.0 * b * r).sqrt();
        if d > 0.0 {
            2.0 * r / d
        } else {
            f64::INFINITY
        }
    } else {
        0.0
    }
}

/// The ceiling of a key (keys are >= 0, so truncation is the floor; `f64::ceil` is a library
/// call on baseline x86-64).
#[inline(always)]
fn key_ceil(x: f64) -> f64 {
    let f = trunc_i32(x) as f64;
    if f < x {
        f + 1.0
    } else {
        f
    }
}

impl InversePreisach {
    /// The inverse of `op` on its current memory (copied), for `y = P(u) + linear_gain u`.
    /// `reset` returns to `op`'s initial state (the one `op.reset()` returns to).
    pub fn new(op: &Preisach, linear_gain: f64) -> Result<Self, Error> {
        if !(linear_gain >= 0.0 && linear_gain.is_finite()) {
            return Err(Error::invalid("linear_gain", format!("must be finite and >= 0, got {linear_gain}")));
        }
        let (lo, hi) = op.input_range();
        let span = 2.0 * op.total_weight() + linear_gain * (hi - lo);
        let (knots, table) = match &*op.kern {
            Kernel::Relays(k) => (Knots::of(k, lo, hi), BranchTable::default()),
            Kernel::Grid(k) => (Knots::default(), BranchTable::of(k)),
        };
        Ok(InversePreisach {
            op: op.clone(),
            gain: linear_gain,
            slack: REACH_SLACK * span,
            clamped: 0,
            knots: Arc::new(knots),
            table: Arc::new(table),
        })
    }

    /// The linear gain g of `y = P(u) + g u`.
    pub fn linear_gain(&self) -> f64 {
        self.gain
    }

    /// The operator copy the inverse drives (its memory follows the inputs produced).
    pub fn operator(&self) -> &Preisach {
        &self.op
    }

    /// Targets reachable from any memory: `[-W + g u_min, W + g u_max]`.
    pub fn output_range(&self) -> (f64, f64) {
        let (lo, hi) = self.op.input_range();
        let w = self.op.total_weight();
        (-w + self.gain * lo, w + self.gain * hi)
    }

    /// Samples whose target lay beyond the reachable outputs (since construction or `reset`).
    pub fn clamped(&self) -> u64 {
        self.clamped
    }

    /// Set the clamped count (restoring a copy).
    pub fn set_clamped(&mut self, n: u64) {
        self.clamped = n;
    }

    /// The current input (the last one produced; `u_min` in negative saturation).
    pub fn input(&self) -> f64 {
        if self.op.len == 1 {
            self.op.lo
        } else {
            self.op.st[PAD + self.op.len - 1].val
        }
    }

    /// One target: the input reaching it (clamped to the input range when out of reach), which
    /// is also fed to the operator copy. Never fails, never allocates. NaN counts as a target at
    /// the current output (the Python layer refuses it before any state changes).
    #[inline]
    pub fn process(&mut self, y: f64) -> f64 {
        let mut u = [0.0];
        self.process_block(&[y], &mut u);
        u[0]
    }

    /// `process` for a caller holding a [`DenormalGuard`](crate::denormal::DenormalGuard).
    #[inline]
    pub fn process_within(&mut self, _held: &crate::denormal::DenormalGuard, y: f64) -> f64 {
        self.process(y)
    }

    /// A block of targets; `u.len()` should equal `y.len()` (the shorter one is processed).
    /// Each input is found on the memory the previous ones left and committed through the
    /// operator's own sample step (`Stack::step`), so a forward operator fed `u` holds the same
    /// memory bitwise, in any chunking.
    pub fn process_block(&mut self, y: &[f64], u: &mut [f64]) {
        let n = y.len().min(u.len());
        let (y, u) = (&y[..n], &mut u[..n]);
        let (gain, slack, total) = (self.gain, self.slack, self.op.total);
        let mut clamped = 0u64;
        let (mut st, kern) = self.op.stack();
        match kern {
            Kernel::Grid(k) => {
                let ops = GridOps { k };
                let hu = (st.hi - st.lo) / k.n as f64;
                // The lean path takes the common samples (it needs no chatter tolerance).
                let lean_ok = st.tol == 0.0;
                let lean = LeanGrid { k, bt: &self.table, gain, slack, total, span: 2.0 * total + gain * (st.hi - st.lo), hu };
                let mut i = 0;
                while i < n {
                    if lean_ok {
                        i = lean.run(&mut st, y, u, i);
                        if i >= n {
                            break;
                        }
                    }
                    let (done, general) = if cell_holds(&st, gain, slack, hu, y[i]) {
                        in_cell_run(&mut st, k, gain, slack, &y[i..], &mut u[i..])
                    } else {
                        (0, true)
                    };
                    i += done;
                    if lean_ok && done > 0 {
                        // The next target goes to the lean path first.
                        continue;
                    }
                    if general && i < n {
                        // The previous target: the output it met, to rounding (or not, when it
                        // was clamped; the first of a block has the output itself).
                        let prev = if i > 0 { y[i - 1] } else { st.y + gain * if st.t == 0 { st.lo } else { st.top.val } };
                        let up = y[i] > prev;
                        let v = View::of(&st, kern, total, gain);
                        let table = &self.table;
                        let found = if up {
                            solve_grid::<true>(&v, k, table, gain, slack, y[i])
                        } else {
                            solve_grid::<false>(&v, k, table, gain, slack, y[i])
                        };
                        let (ui, out) = found
                            .or_else(|| {
                                if up {
                                    solve_grid::<false>(&v, k, table, gain, slack, y[i])
                                } else {
                                    solve_grid::<true>(&v, k, table, gain, slack, y[i])
                                }
                            })
                            .unwrap_or((v.u0, false));
                        clamped += out as u64;
                        st.step(&ops, ui);
                        u[i] = ui;
                        i += 1;
                    }
                }
            }
            Kernel::Relays(k) => {
                let ops = RelayOps(k);
                for (ui, &yi) in u.iter_mut().zip(y) {
                    let (v, out) = solve_relays(&View::of(&st, kern, total, gain), k, &self.knots, gain, slack, yi);
                    clamped += out as u64;
                    st.step(&ops, v);
                    *ui = v;
                }
            }
        }
        let (len, yv, fc) = Preisach::finish(st);
        self.op.len = len;
        self.op.y = yv;
        self.op.fc = fc;
        self.clamped += clamped;
    }

    /// Back to the operator's initial state; the clamped count back to 0.
    pub fn reset(&mut self) {
        self.op.reset();
        self.clamped = 0;
    }

    /// The memory: the operator copy's turning points ([`Preisach::state`]).
    pub fn state(&self) -> PreisachState {
        self.op.state()
    }

    /// Restore a memory ([`Preisach::set_state`]'s checks; refused: unchanged). The clamped
    /// count is kept.
    pub fn set_state(&mut self, s: &PreisachState) -> Result<(), Error> {
        self.op.set_state(s)
    }
}

forward_streaming!(InversePreisach, PreisachState);

impl Preisach {
    /// The streaming inverse on the current memory (see [`InversePreisach`]).
    pub fn inverse(&self, linear_gain: f64) -> Result<InversePreisach, Error> {
        InversePreisach::new(self, linear_gain)
    }
}

/// The forward operator's in-cell quadratic (`FastCache`) solved for targets: while the top
/// continues in its direction short of the cache's limit, the output with the linear part is
/// `c0 + f (a + f c2)` in `f = x - base`, i.e. `c0 + s (a w + b w^2)` in the move
/// `w = s f >= 0` (s the direction, `b = s c2 >= 0`).
struct CellRoot {
    c0: f64,
    a: f64,
    b: f64,
    base: f64,
    lo: f64,
    hu: f64,
    /// The input at the limit and the output (with the linear part) there.
    ul: f64,
    gl: f64,
}

impl CellRoot {
    #[inline(always)]
    fn of(fc: &FastCache, k: &GridKernel, lo: f64, hi: f64, gain: f64) -> CellRoot {
        let hu = (hi - lo) / k.n as f64;
        // Key n maps back to u_max only up to rounding: inputs stay inside the range.
        let ul = limit(lo + fc.lim * hu, lo, hi);
        CellRoot {
            c0: fc.y[0] + gain * (lo + fc.base * hu),
            a: fc.y[1] + gain * hu,
            b: fc.dir * fc.y[2],
            base: fc.base,
            lo,
            hu,
            ul,
            gl: quad(&fc.y, fc.lim - fc.base) + gain * ul,
        }
    }
}

/// Targets met inside the top's cell, from the start of `y`, committed with the forward fast
/// path's arithmetic (`Stack::step`'s first branch) and the top kept in registers, one loop per
/// direction (`UP`: a rising maximum). A target the cell holds (beyond the current output by more
/// than the slack, strictly short of the output at the cache's limit) is solved on the cache's quadratic; should its
/// input leave the fast path after all (rounding at the limit), it is committed through
/// `Stack::step` and the run ends. Returns the samples done, and whether the run stopped at a
/// target the cell does not hold (the general search takes it). Every target the cell holds is
/// solved here, whatever the chunking, so the input found depends only on the memory.
#[inline(always)]
fn in_cell_loop<const UP: bool>(st: &mut Stack<'_>, k: &GridKernel, gain: f64, slack: f64, y: &[f64], u: &mut [f64]) -> (usize, bool) {
    let fc = st.fc;
    let cr = CellRoot::of(&fc, k, st.lo, st.hi, gain);
    let (lo, inv_h) = (k.lo, k.inv_h);
    let (mut tk, mut u0, mut p) = (st.top.key, st.top.val, st.y);
    let mut g0 = p + gain * u0;
    let mut i = 0;
    // The same operations as the generic form c0 + s (a w + b w^2) with u = lo + (base + s w) hu
    // (the factors s are exact sign flips), never behind the current input nor past the limit.
    let solve = |yi: f64, u0: f64| {
        if UP {
            limit(cr.lo + (cr.base + root(cr.a, cr.b, yi - cr.c0)) * cr.hu, u0, cr.ul)
        } else {
            limit(cr.lo + (cr.base - root(cr.a, cr.b, cr.c0 - yi)) * cr.hu, cr.ul, u0)
        }
    };
    let mut general = false;
    while i < y.len() {
        let yi = y[i];
        let holds = if UP { yi - g0 > slack && yi < cr.gl } else { g0 - yi > slack && yi > cr.gl };
        if !holds {
            general = true;
            break;
        }
        let ui = solve(yi, u0);
        let x = (ui - lo) * inv_h;
        let fast = if UP { x > tk && x < fc.lim } else { x < tk && x > fc.lim };
        if !fast {
            break;
        }
        tk = x;
        u0 = ui;
        p = quad(&fc.y, x - fc.base);
        g0 = p + gain * ui;
        u[i] = ui;
        i += 1;
    }
    if i > 0 {
        st.top.key = tk;
        st.top.val = u0;
        st.top.y = p;
        st.y = p;
    }
    if !general && i < y.len() {
        // Rounding took the input out of the fast path: the general step commits it.
        let ui = solve(y[i], u0);
        st.step(&GridOps { k }, ui);
        u[i] = ui;
        i += 1;
    }
    (i, general)
}

/// Whether the top's cell holds target `y0` ([`in_cell_loop`]'s test for its first target, the
/// same operations; `hu` the cell width in inputs, as [`CellRoot::of`] forms it). Tested before
/// the loop is entered: on noise the answer is nearly always no, a branch the processor
/// predicts, where the direction of the target alone (ahead of the top or behind it) is a coin
/// toss.
#[inline(always)]
pub(super) fn cell_holds(st: &Stack<'_>, gain: f64, slack: f64, hu: f64, y0: f64) -> bool {
    let fc = &st.fc;
    let g0 = st.y + gain * st.top.val;
    let ul = limit(st.lo + fc.lim * hu, st.lo, st.hi);
    let gl = quad(&fc.y, fc.lim - fc.base) + gain * ul;
    // dir = 0 (no cache) fails both.
    let up = (fc.dir > 0.0) & (y0 - g0 > slack) & (y0 < gl);
    let down = (fc.dir < 0.0) & (g0 - y0 > slack) & (y0 > gl);
    (st.t > 0) & (up | down)
}

/// [`in_cell_loop`] in the direction of the cache, for a first target the cell holds
/// ([`cell_holds`]).
#[inline(never)]
fn in_cell_run(st: &mut Stack<'_>, k: &GridKernel, gain: f64, slack: f64, y: &[f64], u: &mut [f64]) -> (usize, bool) {
    if st.fc.dir > 0.0 {
        in_cell_loop::<true>(st, k, gain, slack, y, u)
    } else {
        in_cell_loop::<false>(st, k, gain, slack, y, u)
    }
}

/// A density: `(u, out_of_reach)` for target `y`, by the general search (a target the top's
/// cell holds never gets here: `in_cell_run` takes it).
///
/// Written for one direction of the move (`UP`: rising); `None` when the target lies the other
/// way. The caller picks the direction from the previous target, known long before the output
/// it met: the branch on the direction (a coin toss on noise) then resolves early, and a wrong
/// pick (a target within rounding of the previous output, a clamped one) costs a second call.
fn solve_grid<const UP: bool>(v: &View<'_>, k: &GridKernel, bt: &BranchTable, gain: f64, slack: f64, y: f64) -> Option<(f64, bool)> {
    let moves = (y - v.g0).abs() > slack;
    if !moves {
        // Within the slack of the current output (or NaN): no move.
        return Some((v.u0, false));
    }
    if (y > v.g0) != UP {
        return None;
    }
    let rising = UP;
    let (lo, hi) = (v.lo, v.hi);
    if v.t == 0 && !rising {
        // Negative saturation: nothing lies below.
        return Some((lo, v.g0 - y > slack));
    }
    let sg = if rising { 1.0 } else { -1.0 };
    let n = k.n as f64;
    let hu = (hi - lo) / n;
    let mut bi = v.base(rising);
    let mut xs = if v.t == 0 { 0.0 } else { v.top.key };
    // The output (with the linear part) at xs, for the search's first guess (after a chatter
    // merge the branch starts lower: the guess is then off, the search still exact).
    let mut gs = v.g0;
    if bi == v.t && v.t >= 3 && v.tol > 0.0 {
        // A reversal from a top within the chatter tolerance of the previous extremum of its
        // kind merges them (`Stack::step_slow`): the top and the entry below it go, and the
        // branch leaves that earlier extremum, from the current key. The merge keeps the
        // relays that the dropped loop had switched back, so the output first jumps against
        // the move and the merged branch still passes the target: solved on it, exact.
        let a = v.s[PAD + v.t - 2].key;
        if if rising { v.top.key - a <= v.tol } else { a - v.top.key <= v.tol } {
            bi = v.t - 2;
        }
    }
    // The segment holding the target: its end key and input.
    let (xe, ue, ge) = loop {
        if bi >= 2 {
            let w = v.below(bi);
            let gw = w.y + gain * w.val;
            if sg * (gw - y) >= 0.0 {
                break (w.key, w.val, gw);
            }
            (xs, gs) = (w.key, gw);
            bi -= 2;
        } else {
            // The branch ends in saturation, +-W whatever the memory (no evaluation needed).
            let (xe, ue) = if rising { (n, hi) } else { (0.0, lo) };
            let g_end = sg * v.total + gain * ue;
            if sg * (g_end - y) < 0.0 {
                return Some((ue, sg * (y - g_end) > slack));
            }
            break (xe, ue, g_end);
        }
    };
    let b = v.entry(bi);
    let seg = Segment { xs, gs, xe, ue, ge };
    Some((solve_segment::<UP>(k, bt, &b, &seg, gain, lo, hu, v.u0, v.g0, v.span, y).0, false))
}

/// A segment of the branch from the current input: its start (key `xs`, output with the
/// linear part `gs`; the current key, or a wiped extremum's) and its end (key, input and
/// output: the first stored extremum whose output reaches the target, or saturation).
#[derive(Clone, Copy)]
pub(super) struct Segment {
    pub(super) xs: f64,
    pub(super) gs: f64,
    pub(super) xe: f64,
    pub(super) ue: f64,
    pub(super) ge: f64,
}

/// The input where the branch above base `b` (fixed along the segment) reaches `y` inside
/// `seg`, from the current input `u0` (output `g0`): the cell by the search on its edges, then
/// the cell's quadratic (and the cell's terms, for the lean path's commit). One function for the general solver and the lean path (`lean.rs`),
/// so that both decide alike to the bit.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn solve_segment<const UP: bool>(
    k: &GridKernel,
    bt: &BranchTable,
    b: &Slot,
    seg: &Segment,
    gain: f64,
    lo: f64,
    hu: f64,
    u0: f64,
    g0: f64,
    span: f64,
    y: f64,
) -> (f64, CellTerms) {
    let rising = UP;
    let sg = if rising { 1.0 } else { -1.0 };
    let mi = rising as usize;
    let Segment { xs, gs, xe, ue, ge } = *seg;
    let s2 = KIND[mi][1];
    // Cell edges strictly between xs and xe in the direction of motion: knot j is key
    // `first + d j`. At an edge the top's fraction in the cell ahead of it is 0 (rising: the
    // cell above the edge; falling: the one below), so the output there is the record's
    // constant term alone; that cell is never the base's (the base lies behind xs).
    let (first, m, d) = if rising {
        let f = trunc_i32(xs) + 1;
        (f, (key_ceil(xe) as i32 - f).max(0), 1)
    } else {
        let f = key_ceil(xs) as i32 - 1;
        (f, (f - trunc_i32(xe)).max(0), -1)
    };
    let cell_ahead = if rising { 0 } else { -1 };
    let at = |j: usize| {
        let key = first + d * j as i32;
        let (a0, _, _) = k.pair_terms(mi, (key + cell_ahead) as usize, b);
        (b.y + s2 * a0) + gain * (lo + key as f64 * hu)
    };
    let knot = |j: usize| (first + d * j as i32) as f64;
    let m = m as usize;
    let pos = |x: f64| d as f64 * (x - first as f64);
    // The first guess from the branch table, on the mass the move must switch; with a linear
    // part that mass depends on the input reached: one correction, at the input the mass alone
    // would need.
    // (Written out at its one call, not as a closure: LLVM kept the closure out of line.)
    let guess = |xg: f64| pos(if gain > 0.0 { bt.guess(mi, b.key, 0.5 * sg * (y - b.y) - 0.5 * gain * hu * sg * (xg - b.key)) } else { xg });
    let reached = |f: f64| sg * (f - y) >= 0.0;
    // A short move (a slow or band-limited target) ends within an edge or two of the start,
    // where galloping needs one or two reads and nothing to compute first; a long one (noise)
    // starts from the table's guess. Both find the same edge.
    let j = if (y - g0).abs() < LONG_MOVE * span {
        first_reaching(m, |j| reached(at(j)))
    } else if m == 0 {
        0
    } else {
        // The search's first round written out (the common end of it: the guess or the edge
        // after it is the first reached, or edge 0 is), the same reads and tests as its
        // round 1, so the edge is the one it finds; otherwise the search from the start.
        let g = guess(bt.guess(mi, b.key, 0.5 * sg * (y - b.y)));
        let ja = (trunc_i32(g) as isize).clamp(0, m as isize - 1) as usize;
        let jb = ja + 1;
        let fa = at(ja);
        let fb = if jb < m { at(jb) } else { ge };
        let (ra, rb) = (reached(fa), jb == m || reached(fb));
        if !ra & rb {
            jb
        } else if ra & (ja == 0) {
            0
        } else {
            first_reaching_interpolated(m, || g, (pos(xs), gs), (pos(xe), ge), y, at, reached)
        }
    };
    let a = if j == 0 { xs } else { knot(j - 1) };
    let e = if j == m { xe } else { knot(j) };
    let (x, terms) = solve_cell(k, b, mi, gain, hu, lo, y, a, e);
    let u = if x == xe { ue } else { lo + x * hu };
    // Rounding must neither reverse the move nor pass the segment's end.
    (if rising { limit(u, u0, ue) } else { limit(u, ue, u0) }, terms)
}

/// The key in `[a, e]` (from `a` in the direction of motion) where the output of a top of kind
/// `mi` above base `b`, plus the linear part, reaches `y`; `a` and `e` lie in one cell.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn solve_cell(k: &GridKernel, b: &Slot, mi: usize, gain: f64, hu: f64, lo: f64, y: f64, a: f64, e: f64) -> (f64, CellTerms) {
    if a == e {
        return (a, CellTerms::NONE);
    }
    let [s, s2, edge, _] = KIND[mi];
    let c = trunc_i32(0.5 * (a + e)) as usize;
    // P = y_ref + s2 w (p1 + w p2) with w = s (x - x_ref) >= 0 the move into the cell.
    let (x_ref, y_ref, p1, p2, terms) = if c as i64 == b.cell {
        let r = &k.rec[tri(c, c)].0;
        (b.key, b.y, r[1], r[0], CellTerms::NONE)
    } else {
        let (a0, a1, dm) = k.pair_terms(mi, c, b);
        (c as f64 + edge, b.y + s2 * a0, a1, dm, CellTerms { cell: c as i64, a0, a1, dm })
    };
    // With u = lo + x hu the whole output is c0 + s (A w + B w^2).
    let c0 = y_ref + gain * (lo + x_ref * hu);
    let w = root(2.0 * p1 + gain * hu, 2.0 * p2, s * (y - c0));
    let (wa, we) = (s * (a - x_ref), s * (e - x_ref));
    (x_ref + s * limit(w, wa, we), terms)
}

/// The terms of the Everett mass (`GridKernel::pair_terms`) of the cell a solve ended in, over
/// its base: what the commit of a top landing in that cell over that base reads again (the lean
/// path reuses them). `cell` is -1 when there are none (the cell is the base's own).
#[derive(Clone, Copy, Debug)]
pub(super) struct CellTerms {
    pub(super) cell: i64,
    pub(super) a0: f64,
    pub(super) a1: f64,
    pub(super) dm: f64,
}

impl CellTerms {
    const NONE: CellTerms = CellTerms { cell: -1, a0: 0.0, a1: 0.0, dm: 0.0 };
}

/// Relays: `(u, out_of_reach)` for target `y`.
#[inline(always)]
fn solve_relays(v: &View<'_>, k: &RelayKernel, knots: &Knots, gain: f64, slack: f64, y: f64) -> (f64, bool) {
    let moves = (y - v.g0).abs() > slack;
    if !moves {
        // Within the slack of the current output (or NaN): no move.
        return (v.u0, false);
    }
    if y > v.g0 {
        solve_relays_in::<true>(v, k, knots, gain, slack, y)
    } else if v.t == 0 {
        (v.lo, true)
    } else {
        solve_relays_in::<false>(v, k, knots, gain, slack, y)
    }
}

/// [`solve_relays`] for a move in direction `UP`, out of line (one copy per direction): the
/// search over the knots beyond the current input for the first whose output reaches `y`.
#[inline(never)]
fn solve_relays_in<const UP: bool>(v: &View<'_>, k: &RelayKernel, knots: &Knots, gain: f64, slack: f64, y: f64) -> (f64, bool) {
    let sg = if UP { 1.0 } else { -1.0 };
    let s2 = 2.0 * sg;
    let bi = v.base(UP);
    let nb = k.bu.len();
    // The output at a knot on the branch: `RelayOps::top`'s sum and the memoryless output,
    // the same operations in the same order, with the knot's share read from `KnotAt`.
    let level = |a: &KnotAt| {
        let sk = a.key * sg;
        let mut i = bi;
        // The padding below the sentinel and the sentinel itself never wipe (skey = +inf).
        while sk >= v.below(i).skey {
            i -= 2;
        }
        let b = if i == v.t { &v.top } else { &v.s[PAD + i] };
        // Keys are class counts: integers in [0, 2^31) (exact in i32).
        let bk = trunc_i32(b.key) as usize;
        let e = if UP { a.row - k.g_at(a.ku, bk) } else { k.g_at(bk, nb) - k.g_at(bk, a.ku) };
        (b.y + s2 * e) + a.mem
    };
    let (list, at_list) = if UP {
        let i0 = knots.up.partition_point(|&x| x <= v.u0);
        (&knots.up[i0..], &knots.up_at[i0..])
    } else {
        let i1 = knots.down.partition_point(|&x| x < v.u0);
        (&knots.down[..i1], &knots.down_at[..i1])
    };
    let m = list.len();
    let at = |j: usize| if UP { j } else { m - 1 - j };
    let knot = |j: usize| list[at(j)];
    let level_at = |j: usize| level(&at_list[at(j)]);
    let j = first_reaching(m, |j| sg * (level_at(j) + gain * knot(j) - y) >= -slack);
    if j == m {
        let ue = if UP { v.hi } else { v.lo };
        return (ue, true);
    }
    let tau = knot(j);
    if gain > 0.0 {
        // The level before the jump at tau rises with the linear part: met there first?
        let (x0, p0) = if j == 0 { (v.u0, v.y) } else { (knot(j - 1), level_at(j - 1)) };
        let x = (y - p0) / gain;
        if sg * (tau - x) > 0.0 {
            return (if sg * (x - x0) > 0.0 { x } else { x0 }, false);
        }
    }
    (tau, false)
}

/// The relay solver before the per-knot data ([`KnotAt`]): each evaluation through
/// `RelayOps::top`. Kept for the tests, which check [`solve_relays`] against it bitwise.
#[cfg(test)]
fn solve_relays_general(v: &View<'_>, k: &RelayKernel, knots: &Knots, gain: f64, slack: f64, y: f64) -> (f64, bool) {
    let moves = (y - v.g0).abs() > slack;
    if !moves {
        // Within the slack of the current output (or NaN): no move.
        return (v.u0, false);
    }
    let rising = y > v.g0;
    if v.t == 0 && !rising {
        return (v.lo, true);
    }
    let sg = if rising { 1.0 } else { -1.0 };
    let bi = v.base(rising);
    let ops = RelayOps(k);
    // The output at input x (key kk) on the branch: the forward step's arithmetic (wipes
    // included).
    let level = |x: f64, kk: f64| {
        let sk = kk * sg;
        let mut i = bi;
        // The padding below the sentinel and the sentinel itself never wipe (skey = +inf).
        while sk >= v.below(i).skey {
            i -= 2;
        }
        let top = ops.top(rising, kk, x, &v.entry(i));
        top.y + ops.memoryless(x, &top)
    };
    let (list, keys, m) = if rising {
        let i0 = knots.up.partition_point(|&x| x <= v.u0);
        (&knots.up[i0..], knots.up_at[i0..].iter().map(|a| a.key).collect::<Vec<_>>(), knots.up.len() - i0)
    } else {
        let i1 = knots.down.partition_point(|&x| x < v.u0);
        (&knots.down[..i1], knots.down_at[..i1].iter().map(|a| a.key).collect::<Vec<_>>(), i1)
    };
    let at = |j: usize| if rising { j } else { m - 1 - j };
    let knot = |j: usize| list[at(j)];
    let level_at = |j: usize| level(list[at(j)], keys[at(j)]);
    let j = first_reaching(m, |j| sg * (level_at(j) + gain * knot(j) - y) >= -slack);
    if j == m {
        let ue = if rising { v.hi } else { v.lo };
        return (ue, true);
    }
    let tau = knot(j);
    if gain > 0.0 {
        // The level before the jump at tau rises with the linear part: met there first?
        let (x0, p0) = if j == 0 { (v.u0, v.y) } else { (knot(j - 1), level_at(j - 1)) };
        let x = (y - p0) / gain;
        if sg * (tau - x) > 0.0 {
            return (if sg * (x - x0) > 0.0 { x } else { x0 }, false);
        }
    }
    (tau, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// A random density on an n x n grid over [-1, 1], with whole zero rows/columns and zero
    /// cells (plateaus), sometimes a reversible part.
    fn density(g: &mut Lcg, n: usize, case: usize) -> Preisach {
        let zero_row = (g.next() * n as f64) as usize;
        let w: Vec<f64> = (0..n * n)
            .map(|k| {
                let (i, j) = (k / n, k % n);
                if j > i || i == zero_row || g.next() < 0.3 {
                    0.0
                } else {
                    g.next()
                }
            })
            .collect();
        let rev: Vec<f64> = (0..n).map(|_| if case.is_multiple_of(3) { g.next() * 0.2 } else { 0.0 }).collect();
        Preisach::from_density_with(&w, Some(&rev), n, -1.0, 1.0).unwrap()
    }

    fn drive(p: &mut Preisach, g: &mut Lcg, steps: usize) {
        for _ in 0..steps {
            p.process(2.4 * g.next() - 1.2);
        }
    }

    /// Densities: P(inverse(y)) + g u == y within 1e-9 of the span for random targets inside the
    /// range, on random memories, and the forward operator fed the inputs keeps the same memory.
    #[test]
    fn density_inverse_is_exact() {
        let mut g = Lcg(11);
        let mut worst: f64 = 0.0;
        for case in 0..60 {
            let n = [1, 2, 3, 5, 8, 20][case % 6];
            let mut p = density(&mut g, n, case);
            drive(&mut p, &mut g, case % 7);
            let gain = if case % 4 == 3 { g.next() * 2.0 } else { 0.0 };
            let mut inv = p.inverse(gain).unwrap();
            let mut fwd = p.clone();
            let (ylo, yhi) = inv.output_range();
            let span = yhi - ylo;
            for i in 0..400 {
                // Targets: random, small steps, repeats and the range's ends.
                let y = match i % 5 {
                    0 => ylo,
                    1 => yhi,
                    _ => ylo + span * g.next(),
                };
                let u = inv.process(y);
                let got = fwd.process(u) + gain * u;
                let err = (got - y).abs() / span.max(1e-300);
                worst = worst.max(err);
                assert!(err <= 1e-9, "case {case} n {n} sample {i}: target {y}, got {got} at u = {u}");
                assert_eq!(fwd.memory(), inv.operator().memory());
            }
            assert_eq!(inv.clamped(), 0, "case {case}");
        }
        eprintln!("worst relative error {worst:e}");
    }

    /// Slow targets (the in-cell path) and a plateau: exact, and a target at a plateau's value
    /// takes the smallest move.
    #[test]
    fn plateaus_take_the_smallest_move() {
        // Mass only in cell (3, 0) and (3, 3): rising from -1 the output is flat until the
        // alpha row 3 begins at u = 0.5.
        let n = 4;
        let mut w = vec![0.0; n * n];
        w[3 * n] = 1.0;
        w[3 * n + 3] = 1.0;
        let p = Preisach::from_density(&w, n, -1.0, 1.0).unwrap();
        let mut inv = p.inverse(0.0).unwrap();
        // -W = -2 at u_min; the same target: no move.
        assert_eq!(inv.process(-2.0), -1.0);
        // A target just above -2 lies just past u = 0.5.
        let u = inv.process(-2.0 + 1e-9);
        assert!((0.5..0.5 + 1e-6).contains(&u), "{u}");
        // The top of the range, then down: the diagonal cell (3, 3) switches off between 1 and
        // 0.5, leaving 0 on a plateau down to -0.5, where column 0 begins. Target 0: the
        // plateau's near end, 0.5; again 0: no move.
        assert_eq!(inv.process(2.0), 1.0);
        let u = inv.process(0.0);
        assert!((u - 0.5).abs() < 1e-12, "{u}");
        assert_eq!(inv.process(0.0), u);
        // Rising again to 2 needs u = 1 again (the diagonal cell switched off), a plateau
        // crossed in the other direction.
        assert_eq!(inv.process(2.0), 1.0);
    }

    /// The relay solver with the per-knot data is bitwise the general one, over random relay
    /// sets (repeated and memoryless thresholds, zero weights, a set large enough for a blocked
    /// table), memories, gains and targets (reachable levels, random values, repeats, beyond the
    /// range).
    #[test]
    fn relay_knot_data_is_the_general_solver() {
        let mut g = Lcg(29);
        let mut compared = 0usize;
        for case in 0..61 {
            let k = if case == 60 { 3000 } else { 1 + (g.next() * 40.0) as usize };
            let grid = [4.0, 16.0, 1e9][case % 3];
            let q = |x: f64| (x * grid).floor() / grid;
            let (mut a, mut b, mut w) = (Vec::new(), Vec::new(), Vec::new());
            for _ in 0..k {
                let x = q(2.0 * g.next() - 1.0);
                let z = if g.next() < 0.2 { x } else { q(2.0 * g.next() - 1.0) };
                a.push(x.max(z));
                b.push(x.min(z));
                w.push(if g.next() < 0.15 { 0.0 } else { g.next() });
            }
            let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
            for _ in 0..case % 6 {
                p.process(2.4 * g.next() - 1.2);
            }
            let gain = [0.0, 0.0, 0.3, 2.0][case % 4];
            let mut inv = p.inverse(gain).unwrap();
            let (ylo, yhi) = inv.output_range();
            let (lo, hi) = p.input_range();
            let samples = if case == 60 { 300 } else { 400 };
            let mut prev = 0.0;
            for i in 0..samples {
                let y = match i % 6 {
                    0 => {
                        let mut probe = inv.operator().clone();
                        let v = lo + (hi - lo) * g.next();
                        probe.process(v) + gain * v
                    }
                    1 => ylo + (yhi - ylo) * g.next(),
                    2 => prev,
                    3 if g.next() < 0.2 => if g.next() < 0.5 { ylo - 1.0 } else { yhi + 1.0 },
                    _ => ylo + (yhi - ylo) * (1.2 * g.next() - 0.1),
                };
                prev = y;
                {
                    let (total, slack) = (inv.op.total, inv.slack);
                    let knots = inv.knots.clone();
                    let (st, kern) = inv.op.stack();
                    let Kernel::Relays(kr) = kern else { unreachable!() };
                    let v = View::of(&st, kern, total, gain);
                    let (u1, o1) = solve_relays(&v, kr, &knots, gain, slack, y);
                    let (u2, o2) = solve_relays_general(&v, kr, &knots, gain, slack, y);
                    assert_eq!((u1.to_bits(), o1), (u2.to_bits(), o2), "case {case} sample {i}: target {y}");
                }
                inv.process(y);
                compared += 1;
            }
        }
        assert_eq!(compared, 60 * 400 + 300);
    }

    /// Relays: the smallest input reaching the target, exactly a threshold (steps), and the
    /// largest one falling; out-of-range targets clamp and count.
    #[test]
    fn relays_smallest_input_and_clamping() {
        let mut g = Lcg(5);
        for case in 0..40 {
            let k = 1 + case % 9;
            let mut a = Vec::new();
            let mut b = Vec::new();
            let mut w = Vec::new();
            for _ in 0..k {
                let x = (g.next() * 8.0).floor() / 4.0 - 1.0;
                let z = if case % 3 == 0 { x } else { (g.next() * 8.0).floor() / 4.0 - 1.0 };
                a.push(x.max(z));
                b.push(x.min(z));
                w.push(if g.next() < 0.2 { 0.0 } else { g.next() });
            }
            let mut p = Preisach::from_relays(&a, &b, &w).unwrap();
            for _ in 0..case % 5 {
                p.process(2.4 * g.next() - 1.2);
            }
            let gain = if case % 4 == 1 { 0.5 } else { 0.0 };
            let mut inv = p.inverse(gain).unwrap();
            let mut fwd = p.clone();
            let (lo, hi) = p.input_range();
            let mut clamped = 0;
            for _ in 0..200 {
                // A target that some input reaches: the output of a probe at a random input.
                let mut probe = fwd.clone();
                let v = lo - 0.1 + (hi - lo + 0.2) * g.next();
                let v = v.clamp(lo, hi);
                let y = probe.process(v) + gain * v;
                let before = fwd.clone();
                let u = inv.process(y);
                let got = fwd.process(u) + gain * u;
                assert!((got - y).abs() <= 1e-9 * (1.0 + y.abs()), "case {case}: target {y} got {got} at u {u}");
                // Smallest move: no input strictly between the start and u reaches the target.
                let u0 = if before.memory().is_empty() { lo } else { *before.memory().last().unwrap() };
                for f in [0.25, 0.5, 0.75, 0.999] {
                    let mid = u0 + f * (u - u0);
                    if mid != u && mid != u0 {
                        let mut q = before.clone();
                        let ym = q.process(mid) + gain * mid;
                        assert!((ym - y).abs() > 1e-12 || gain > 0.0, "case {case}: {mid} between {u0} and {u} reaches {y}");
                    }
                }
                if g.next() < 0.1 {
                    let (ylo, yhi) = inv.output_range();
                    let far = if g.next() < 0.5 { ylo - 1.0 } else { yhi + 1.0 };
                    let u = inv.process(far);
                    fwd.process(u);
                    assert_eq!(u, if far > 0.0 { hi } else { lo });
                    clamped += 1;
                }
                assert_eq!(fwd.memory(), inv.operator().memory());
            }
            assert_eq!(inv.clamped(), clamped);
        }
    }

    /// Through the trait: chunked blocks with a state round trip equal one block bitwise, and
    /// reset starts over (counts included).
    #[test]
    fn chunks_and_state_round_trips_are_bitwise() {
        let mut g = Lcg(3);
        let p = density(&mut g, 10, 1);
        let relays = Preisach::from_relays(&[0.5, 0.0, 0.2], &[-0.5, 0.0, -0.7], &[1.0, 2.0, 0.5]).unwrap();
        for op in [p, relays] {
            let y: Vec<f64> =
                (0..900).map(|i| 1.2 * (i as f64 * 0.013).sin() * op.total_weight() + 0.3 * (g.next() - 0.5)).collect();
            let mut whole = op.inverse(0.3).unwrap();
            let mut u = vec![0.0; y.len()];
            whole.process_block(&y, &mut u);
            let mut first = op.inverse(0.3).unwrap();
            let mut v = vec![0.0; y.len()];
            first.process_block(&y[..333], &mut v[..333]);
            let mut second = op.inverse(0.3).unwrap();
            second.set_state(&first.state()).unwrap();
            second.process_block(&y[333..], &mut v[333..]);
            assert_eq!(u, v);
            assert!(whole.clamped() > 0);
            whole.reset();
            assert_eq!(whole.clamped(), 0);
            let mut again = vec![0.0; y.len()];
            whole.process_block(&y, &mut again);
            assert_eq!(u, again);
            // One sample at a time, and in chunks of varying length.
            let mut single = op.inverse(0.3).unwrap();
            let one: Vec<f64> = y.iter().map(|&t| single.process(t)).collect();
            assert_eq!(u, one);
            let mut chunked = op.inverse(0.3).unwrap();
            let mut w = vec![0.0; y.len()];
            let mut i = 0;
            for len in (1..).map(|k| 1 + (k * 7) % 23) {
                let e = (i + len).min(y.len());
                chunked.process_block(&y[i..e], &mut w[i..e]);
                i = e;
                if i == y.len() {
                    break;
                }
            }
            assert_eq!(u, w);
        }
    }

    /// Slow targets, mostly met inside the top's cell (the in-cell loop), on a fine grid with a
    /// linear gain: exact, and the same bitwise sample by sample as in one block.
    #[test]
    fn slow_targets_are_exact_in_the_cell() {
        let mut g = Lcg(8);
        for case in 0..6 {
            let mut p = density(&mut g, 60, case);
            drive(&mut p, &mut g, 3);
            let gain = [0.0, 0.7][case % 2];
            let mut inv = p.inverse(gain).unwrap();
            let (ylo, yhi) = inv.output_range();
            let span = yhi - ylo;
            let y: Vec<f64> = (0..5000)
                .map(|i| 0.5 * (ylo + yhi) + 0.45 * span * ((i as f64 * 0.004).sin() + 0.1 * (i as f64 * 0.031).sin()))
                .collect();
            let mut u = vec![0.0; y.len()];
            inv.process_block(&y, &mut u);
            let mut fwd = p.clone();
            for i in 0..y.len() {
                let got = fwd.process(u[i]) + gain * u[i];
                assert!((got - y[i]).abs() <= 1e-9 * span, "case {case} sample {i}: {got} vs {}", y[i]);
            }
            let mut single = p.inverse(gain).unwrap();
            for i in 0..y.len() {
                assert_eq!(single.process(y[i]), u[i], "case {case} sample {i}");
            }
        }
    }

    /// With a chatter tolerance a reversal near the previous extremum merges the two (a jump in
    /// the output, against the move): the inverse follows the merged branch and stays exact
    /// (solving on the unmerged branch misses by far more than 1e-9 of the span).
    #[test]
    fn chatter_merges_are_followed() {
        let mut g = Lcg(21);
        for case in 0..8 {
            let p = density(&mut g, 25, case).with_chatter_tolerance(0.05).unwrap();
            let mut inv = p.inverse(0.0).unwrap();
            let mut fwd = p.clone();
            let (ylo, yhi) = inv.output_range();
            let span = yhi - ylo;
            for i in 0..3000 {
                // a decaying oscillation with noise: many reversals near earlier extrema
                let y = 0.5 * (ylo + yhi) + 0.4 * span * (i as f64 * 0.05).sin() * (-(i as f64) / 1500.0).exp()
                    + 0.01 * span * (g.next() - 0.5);
                let u = inv.process(y);
                let got = fwd.process(u);
                assert!((got - y).abs() <= 1e-9 * span, "case {case} sample {i}: {got} vs {y}");
            }
            assert_eq!(fwd.memory(), inv.operator().memory());
        }
    }

    /// The search from a guess finds the edge galloping finds, for monotone values with
    /// plateaus and steps, whatever the guess (far off, negative, infinite, NaN).
    #[test]
    fn the_guided_search_finds_the_galloping_edge() {
        let mut g = Lcg(31);
        for case in 0..3000 {
            let m = case % 40;
            let mut vals = Vec::with_capacity(m);
            let mut f = 0.0;
            for _ in 0..m {
                // steps, plateaus and jumps
                f += match (g.next() * 4.0) as usize {
                    0 => 0.0,
                    1 => g.next() * 1e-3,
                    2 => g.next(),
                    _ => g.next() * 10.0,
                };
                vals.push(f);
            }
            let end = f + g.next();
            let y = if m > 0 && g.next() < 0.3 { vals[(g.next() * m as f64) as usize] } else { end * g.next() + 1e-9 };
            let guess = [g.next() * m as f64, -3.0, 1e9, f64::INFINITY, f64::NAN, 0.0][case % 6];
            let reached = |v: f64| v >= y;
            let want = first_reaching(m, |j| reached(vals[j]));
            let got = first_reaching_interpolated(m, || guess, (-0.5, 0.0), (m as f64, end), y, |j| vals[j], reached);
            assert_eq!(got, want, "case {case}: m {m}, y {y}, guess {guess}, {vals:?}");
        }
    }

    /// White-noise targets (a long move nearly every sample: the table's path) on fine random
    /// densities with and without a linear gain: exact, and in step with the forward operator.
    #[test]
    fn long_moves_are_exact() {
        let mut g = Lcg(41);
        for case in 0..8 {
            let p = density(&mut g, [40, 100][case % 2], case);
            let gain = [0.0, 0.0, 0.4, 3.0][case % 4];
            let mut inv = p.inverse(gain).unwrap();
            let mut fwd = p.clone();
            let (ylo, yhi) = inv.output_range();
            let span = yhi - ylo;
            let y: Vec<f64> = (0..3000).map(|_| ylo + span * (0.02 + 0.96 * g.next())).collect();
            let mut u = vec![0.0; y.len()];
            inv.process_block(&y, &mut u);
            for i in 0..y.len() {
                let got = fwd.process(u[i]) + gain * u[i];
                assert!((got - y[i]).abs() <= 1e-9 * span, "case {case} sample {i}: {got} vs {}", y[i]);
            }
            assert_eq!(fwd.memory(), inv.operator().memory());
            assert_eq!(inv.clamped(), 0);
        }
    }

    /// The direction of a move is guessed from the previous target; after a clamped target (or
    /// one the output met only to rounding) the guess is wrong, and the answer must be the one
    /// a block of one sample gives (where the guess is the output itself).
    #[test]
    fn a_wrong_direction_guess_changes_nothing() {
        let mut g = Lcg(51);
        for case in 0..6 {
            let p = density(&mut g, 30, case);
            let gain = [0.0, 0.5][case % 2];
            let (ylo, yhi) = p.inverse(gain).unwrap().output_range();
            let span = yhi - ylo;
            let mut y = Vec::new();
            for _ in 0..400 {
                let r = g.next();
                let prev = y.last().copied().unwrap_or(0.0);
                y.push(match (g.next() * 5.0) as usize {
                    // beyond the range, then less far beyond (rising from a clamped target)
                    0 => ylo - span * (1.0 + r),
                    1 => yhi + span * (1.0 + r),
                    // within the slack of the previous target
                    2 => prev + span * 1e-13 * (r - 0.5),
                    _ => ylo + span * r,
                });
            }
            let mut block = p.inverse(gain).unwrap();
            let mut u = vec![0.0; y.len()];
            block.process_block(&y, &mut u);
            let mut single = p.inverse(gain).unwrap();
            for (i, &t) in y.iter().enumerate() {
                assert_eq!(single.process(t), u[i], "case {case} sample {i}");
            }
            assert_eq!(block.clamped(), single.clamped());
            assert!(block.clamped() > 0);
        }
    }

    /// One target on a copy of `inv`: by the lean path (`None` when it declines the sample, in
    /// the direction of the move) or by the general solver, committed as `process_block` does.
    fn one_target(inv: &InversePreisach, y: f64, lean: bool) -> (Option<f64>, InversePreisach) {
        let mut c = inv.clone();
        let (gain, slack, total) = (c.gain, c.slack, c.op.total);
        let table = c.table.clone();
        let (mut st, kern) = c.op.stack();
        let Kernel::Grid(k) = kern else { panic!("a density") };
        let g0 = st.y + gain * if st.t == 0 { st.lo } else { st.top.val };
        let u = if lean {
            let hu = (st.hi - st.lo) / k.n as f64;
            let lg = LeanGrid { k, bt: &table, gain, slack, total, span: 2.0 * total + gain * (st.hi - st.lo), hu };
            let got = if y > g0 { lg.sample::<true>(&mut st, y, false) } else { lg.sample::<false>(&mut st, y, false) };
            if let Some((_, true)) = got {
                // A top `commit` built is what a refresh gives back (`LeanGrid::run` then skips
                // the refresh): the same bits.
                let mut again = st.top;
                k.refresh(st.t % 2, &mut again);
                assert_eq!((again.z.to_bits(), again.skey.to_bits()), (st.top.z.to_bits(), st.top.skey.to_bits()));
            }
            got.map(|r| r.0)
        } else {
            let v = View::of(&st, kern, total, gain);
            let (u, _) = solve_grid::<true>(&v, k, &table, gain, slack, y)
                .or_else(|| solve_grid::<false>(&v, k, &table, gain, slack, y))
                .unwrap_or((v.u0, false));
            st.step(&GridOps { k }, u);
            Some(u)
        };
        let (len, yv, fc) = Preisach::finish(st);
        (c.op.len, c.op.y, c.op.fc) = (len, yv, fc);
        (u, c)
    }

    /// The lean path gives the general solver's input to the bit, and the memory after it is the
    /// general solver's (slots, output and in-cell cache), over random densities (gains,
    /// reversible parts, plateaus), memories and targets: noise, short moves, targets at the
    /// outputs stored in the memory (segment ends) and near the range's ends. It takes most
    /// noise targets (else it would test nothing).
    #[test]
    fn the_lean_path_is_the_general_solver() {
        let mut g = Lcg(61);
        let (mut taken, mut total_targets) = (0, 0);
        for case in 0..40 {
            let n = [3, 7, 20, 50][case % 4];
            let mut p = density(&mut g, n, case);
            drive(&mut p, &mut g, case % 9);
            let gain = [0.0, 0.0, 0.3, 2.0][case % 4];
            let mut inv = p.inverse(gain).unwrap();
            let (ylo, yhi) = inv.output_range();
            let span = yhi - ylo;
            for i in 0..300 {
                let st = &inv.op.st[PAD + 1..PAD + inv.op.len];
                let y = match i % 6 {
                    0 if !st.is_empty() => {
                        let e = &st[(g.next() * st.len() as f64) as usize];
                        e.y + gain * e.val
                    }
                    1 => ylo + span * (0.49 + 0.02 * g.next()),
                    2 => ylo + span * (1e-9 + g.next() * 1e-3),
                    _ => ylo + span * g.next(),
                };
                let (lean_u, lean_inv) = one_target(&inv, y, true);
                let (gen_u, gen_inv) = one_target(&inv, y, false);
                total_targets += 1;
                if let Some(u) = lean_u {
                    taken += 1;
                    assert_eq!(u.to_bits(), gen_u.unwrap().to_bits(), "case {case} sample {i}: target {y}");
                    let len = gen_inv.op.len;
                    assert_eq!(lean_inv.op.len, len, "case {case} sample {i}");
                    assert_eq!(lean_inv.op.st[..PAD + len], gen_inv.op.st[..PAD + len], "case {case} sample {i}");
                    assert_eq!(lean_inv.op.y.to_bits(), gen_inv.op.y.to_bits(), "case {case} sample {i}");
                    assert_eq!(lean_inv.op.fc, gen_inv.op.fc, "case {case} sample {i}");
                }
                // Move on along the general solver's memory.
                inv = gen_inv;
            }
        }
        assert!(taken * 2 > total_targets, "the lean path took {taken} of {total_targets}");
    }

    #[test]
    fn a_negative_gain_is_refused() {
        let p = Preisach::from_density(&[1.0], 1, 0.0, 1.0).unwrap();
        assert!(p.inverse(-1.0).is_err());
        assert!(p.inverse(f64::NAN).is_err());
        assert!(p.inverse(f64::INFINITY).is_err());
    }
}
