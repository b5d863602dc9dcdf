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
//!
//! # Layout
//! * `relays.rs`: the relay kernel (discrete relays, a prefix-sum table) and `from_relays`;
//! * `grid.rs`: the density kernel (a record per cell pair, the exact Everett integral) and
//!   `from_density`;
//! * `stack.rs`: the stack of extrema, its sample step and the in-cell fast path;
//! * `noisy_run.rs`: runs of reversals (noise), the portable loop; `x86_64.rs`: the same loop
//!   written in assembly, used on x86-64 unless the crate is built with the `portable` feature;
//! * `basis.rs`: the per-cell outputs of a unit density ([`relay_basis`]);
//! * `inverse.rs`: the streaming inverse ([`InversePreisach`]); `branch_table.rs`: its first
//!   guesses on a density.

mod basis;
mod branch_table;
mod grid;
mod inverse;
mod lean;
mod noisy_run;
mod relays;
mod stack;
#[cfg(test)]
mod tests;
#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
mod x86_64;

use std::sync::Arc;

use crate::error::{check_finite, Error};
use crate::streaming::forward_streaming;
use grid::{GridKernel, GridOps};
use relays::{RelayKernel, RelayOps};
use stack::{quad, sign, FastCache, Slot, Stack, PAD};

pub use basis::{basis_cells, relay_basis, relay_basis_rows, MAX_BASIS_WORK};
pub use inverse::{InversePreisach, REACH_SLACK};

/// Above this many (alpha class x beta class) entries, the relay table keeps only every B-th
/// alpha row (and sums the remaining relays one by one) so memory stays bounded.
pub const RELAY_TABLE_LIMIT: usize = 1 << 22;

/// Largest stack capacity accepted (entries), and the longest demagnetising history: beyond them
/// a request is far more likely a mistake than a need, and the allocation could abort.
pub const MAX_CAPACITY: usize = 1 << 24;

/// Largest total weight W accepted (a quarter of `f64::MAX`): the output swings by 2 W when
/// every relay switches, and the Everett tables add two partial masses before subtracting, so
/// every value the operator forms stays finite below it.
pub const MAX_TOTAL_WEIGHT: f64 = f64::MAX / 4.0;

/// `Err` naming `arg[k]` where the running sum of the (non-negative) masses `w`, started at
/// `start`, first exceeds [`MAX_TOTAL_WEIGHT`]; the total otherwise.
pub(super) fn check_total(arg: &'static str, w: &[f64], start: f64, what: &str) -> Result<f64, Error> {
    let mut sum = start;
    for (k, &x) in w.iter().enumerate() {
        sum += x;
        if !crate::headroom::within(sum, MAX_TOTAL_WEIGHT) {
            return Err(Error::invalid_at(
                arg,
                k,
                format!(
                    "the running total of {what} reaches {} at this index; the total weight must be <= {} (the \
                     output swings by twice it when every relay switches, which must stay finite), got {}",
                    crate::headroom::short(sum),
                    crate::headroom::short(MAX_TOTAL_WEIGHT),
                    crate::headroom::short(x)
                ),
            ));
        }
    }
    Ok(sum)
}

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
    /// The stack: `PAD` slots of padding, then the sentinel (entry 0), then the extrema; `cap`
    /// entries in all, the live part `len`. The top's slot is written back after each call.
    st: Vec<Slot>,
    len: usize,
    y: f64,
    /// The memory `reset` returns to.
    init: Vec<f64>,
    fc: FastCache,
}

pub(super) fn check_len(arg: &'static str, x: &[f64], n: usize, like: &str) -> Result<(), Error> {
    if x.len() != n {
        return Err(Error::shape(arg, format!("({n},) like {like}"), format!("({},)", x.len())));
    }
    Ok(())
}

// The constructors are with their kernels: `from_relays` in relays.rs, `from_density` in grid.rs.
impl Preisach {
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
        let tol = crate::denormal::flush_subnormal(tol);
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
        // The in-cell fast path of `Stack::step` (the same arithmetic), tested on the operator's
        // own fields before the stack is assembled: on a slow input most samples end here, and
        // assembling and taking apart the stack costs three times the step itself.
        if let Kernel::Grid(k) = &*self.kern {
            let x = k.coord(u);
            let top = &mut self.st[PAD + self.len - 1];
            if self.fc.continues(top.key, x) {
                top.key = x;
                top.val = u;
                self.y = quad(&self.fc.y, x - self.fc.base);
                top.y = self.y;
                return self.y;
            }
        }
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

    /// `process` for a caller holding a [`DenormalGuard`] (the operator needs no mode of its own:
    /// the same as `process`).
    #[inline]
    pub fn process_within(&mut self, _held: &crate::denormal::DenormalGuard, u: f64) -> f64 {
        self.process(u)
    }

    /// A block; `y.len()` must equal `u.len()` (extra elements of the longer one are ignored).
    pub fn process_block(&mut self, u: &[f64], y: &mut [f64]) {
        let (mut st, kern) = self.stack();
        // A chatter tolerance merges extrema as they come: sample by sample only.
        let noisy = st.tol == 0.0;
        match kern {
            Kernel::Relays(k) => {
                let ops = RelayOps(k);
                let (lo, hi) = (st.lo, st.hi);
                for (yi, &ui) in y.iter_mut().zip(u) {
                    // A sample that continues the top inside its level (a slow input between two
                    // thresholds) switches no relay: the output stays and only the top's input
                    // moves, as `step` would do. Tested for both kinds at once with the top's
                    // direction d (+1 maximum, -1 minimum; exact sign flips): d v > d val and
                    // d v < end (the level's end times d), as one compare: the differences are
                    // positive exactly when the compares hold, and min is NaN only when both are
                    // (a NaN input stays NaN through this clamp). The sentinel never continues.
                    let d = sign(st.t & 1);
                    let v = if ui > hi { hi } else if ui < lo { lo } else { ui };
                    if (d * v - d * st.top.val).min(st.top.z - d * v) > 0.0 {
                        st.top.val = v;
                        *yi = st.y;
                    } else {
                        *yi = st.step(&ops, ui);
                    }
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

forward_streaming!(Preisach, PreisachState);
