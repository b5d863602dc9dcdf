//! The stack of dominant extrema during a block: its entries ([`Slot`]), the sample step with
//! wiping-out and compaction, and the in-cell fast path ([`FastCache`]). Generic over the
//! kernel ([`Ops`]), so the match on the kernel happens once per block.

/// `x` clamped to [lo, hi] for a non-NaN x, as one compare-select each (Rust's `min`/`max`
/// add NaN fix-ups).
#[inline(always)]
pub(super) fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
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
pub(super) static KIND: [[f64; 4]; 2] = [[-1.0, -2.0, 1.0, 0.0], [1.0, 2.0, 0.0, 0.0]];

/// The direction of a kind of extremum (`mi` = 1 for a maximum).
#[inline(always)]
pub(super) fn sign(mi: usize) -> f64 {
    KIND[mi & 1][0]
}

/// One stack entry. The output at the turning point (`y`) is what the memory above it builds
/// on; the grid's cell data of the entry (its fraction in the orientation of its kind, its cell)
/// are kept so that an entry above it needs no conversion of this key. One
/// cache line per entry: a sample reads one line below the top and writes the buried top.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub(super) struct Slot {
    /// Signed key for the wipe tests: the key for a maximum, minus the key for a minimum, so one
    /// compare `signed key >= skey of entry t - 2` tests either kind. +inf for the sentinel and
    /// the padding below it (never wiped).
    pub(super) skey: f64,
    /// The (clamped) input at the turning point.
    pub(super) val: f64,
    /// Relay class (relays) or grid coordinate (densities); 0 for the sentinel.
    pub(super) key: f64,
    /// Hysteretic output with the input at this turning point (the memoryless relays apart).
    pub(super) y: f64,
    /// Grid: the entry's fraction in its cell, measured in the orientation of its kind (see
    /// [`GridKernel::top`](super::grid::GridKernel::top)), and the cell. Relays: the input
    /// beyond which the top leaves its level (see [`RelayKernel::level_end`]) times the top's
    /// direction.
    ///
    /// [`RelayKernel::level_end`]: super::relays::RelayKernel::level_end
    pub(super) z: f64,
    pub(super) cell: i64,
}

impl Slot {
    pub(super) const PAD: Slot = Slot { skey: f64::INFINITY, val: f64::NEG_INFINITY, key: 0.0, y: 0.0, z: 1.0, cell: 0 };
}

/// Slots below the sentinel (entry 0 is slot PAD): the wipe tests read two levels below the top
/// without bounds arithmetic.
pub(super) const PAD: usize = 4;

/// Per-kernel operations used by the generic sample loop (monomorphised per kernel, so the
/// match on the kernel happens once per block, not once per sample).
pub(super) trait Ops {
    fn kmax(&self, v: f64) -> f64;
    fn kmin(&self, v: f64) -> f64;
    /// The stack entry of a new top of kind `is_max` with key k (clamped input v) above entry b,
    /// its output included (see [`GridKernel::top`](super::grid::GridKernel::top)).
    fn top(&self, is_max: bool, k: f64, v: f64, b: &Slot) -> Slot;
    /// Output of the memoryless relays at the (clamped) input v of the top built for it by
    /// [`Ops::top`]: `2 mu(up) - their weight`.
    fn memoryless(&self, v: f64, top: &Slot) -> f64;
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

/// The stack during a block. The top (live extremum) is kept in registers and written to the
/// slots only when a reversal buries it or the block ends.
pub(super) struct Stack<'a> {
    pub(super) s: &'a mut [Slot],
    /// Index of the top (0 = the sentinel alone: negative saturation).
    pub(super) t: usize,
    pub(super) top: Slot,
    pub(super) lo: f64,
    pub(super) hi: f64,
    /// Wipe slack in key units: 0 for relays (classes are compared exactly), `chatter_tol`
    /// in grid coordinates for a density.
    pub(super) tol: f64,
    /// The output (the top's plus the memoryless relays').
    pub(super) y: f64,
    pub(super) fc: FastCache,
}

/// Between reversals a slowly moving input stays in one grid cell for many samples, and there
/// the output is a fixed quadratic in the input. `FastCache` holds it; a sample that continues
/// the top's direction, stays in the cell and cannot wipe costs one affine map, two compares and
/// a quadratic, bitwise the value of the general evaluation. The cache is a function of the
/// memory alone (rebuilt after every sample that is not in it), so outputs do not depend on
/// chunking, copies or state round trips.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct FastCache {
    /// With f = k - base the output is y0 + f (y1 + f y2).
    pub(super) base: f64,
    pub(super) y: [f64; 3],
    /// The fast path holds while the key moves on in the top's direction `dir` (+1 for a
    /// maximum, -1 for a minimum, 0 when there is no cache) and stays short of `lim`.
    pub(super) lim: f64,
    pub(super) dir: f64,
}

impl FastCache {
    pub(super) const OFF: FastCache = FastCache { base: 0.0, y: [0.0; 3], lim: 0.0, dir: 0.0 };

    #[inline(always)]
    pub(super) fn valid(&self) -> bool {
        self.dir != 0.0
    }

    /// Whether key x continues the top (key tk) inside the cached cell: tk < x < lim for a
    /// maximum, lim < x < tk for a minimum. Written for both kinds at once, without looking at
    /// the kind (random for noise, so a branch on it mispredicts half the time): the signs of
    /// the differences times `dir` (exact), both positive iff their minimum is. One compare and
    /// one branch, rarely taken on noise. With dir = 0 the products are 0 or NaN and `min`
    /// returns NaN only when both are, so nothing continues; a NaN x fails too.
    #[inline(always)]
    pub(super) fn continues(&self, tk: f64, x: f64) -> bool {
        ((x - tk) * self.dir).min((self.lim - x) * self.dir) > 0.0
    }
}

#[inline(always)]
pub(super) fn quad(c: &[f64; 3], f: f64) -> f64 {
    c[0] + f * (c[1] + f * c[2])
}

/// Pop the extrema a new top (index `t >= 1`, signed key `sk`) wipes out: pairs while
/// `sk >= skey` of entry t - 2; the padding and the sentinel stop it. The first two tests are
/// branch-free (how many pairs go is random for noise); a third wipe is rarer and loops.
#[inline(always)]
pub(super) fn wipe(s: &[Slot], mut t: usize, sk: f64) -> usize {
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
        self.y = self.top.y + ops.memoryless(self.top.val, &self.top);
        self.fc = FastCache::OFF;
    }

    /// One input sample. Returns the output.
    #[inline(always)]
    pub(super) fn step<O: Ops>(&mut self, ops: &O, u: f64) -> f64 {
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
    pub(super) fn step_slow<O: Ops>(&mut self, ops: &O, u: f64) -> f64 {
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
        self.y = self.top.y + ops.memoryless(v, &self.top);
        self.fc = match ops.cache(rising, &self.top, &b, self.s[PAD + t - 2].skey) {
            Some(fc) => fc,
            None => FastCache::OFF,
        };
        self.y
    }
}
