//! Noisy inputs (a reversal nearly every sample), on a density grid: [`Stack::noisy_run`] and
//! its sample loop in portable Rust ([`noisy_loop`]). On x86-64 the same loop runs as
//! hand-written assembly (`x86_64.rs`); the Rust loop is the reference the tests hold it to.

use super::grid::{trunc_i32, GridKernel};
use super::stack::{clamp, FastCache, Slot, Stack, KIND, PAD};
#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
use super::x86_64::noisy_loop_x86;

impl Stack<'_> {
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
    pub(super) fn noisy_run(&mut self, g: &GridKernel, u: &[f64], y: &mut [f64]) -> usize {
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
        // SAFETY: the asserts above are the contract of both loops: entry 0 of the stack at
        // s + PAD, above PAD slots, and t + nb + 2 <= cap entries from it; nb values in u and y.
        let (m, t) = unsafe {
            let (s, u, y) = (s.add(PAD), u.as_ptr(), y.as_mut_ptr());
            match () {
                #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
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
pub(super) unsafe fn noisy_loop(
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
    // SAFETY: by the contract, u and y hold nb values (m < nb indexes them) and the stack has
    // PAD slots below entry 0 and t + nb + 2 entries from it. The index t grows by at most one
    // per sample, so every slot a sample touches, t + 1 and, for t >= 1, down to t - 4 >= -PAD,
    // lies in the stack; a wipe never goes below entry 1 (the sentinel and the padding have a
    // signed key of +inf), so t - 1 >= 0 is an entry.
    unsafe {
        while m < nb {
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
    }
    (m, t)
}

// The tests run the Rust loop in place of the x86-64 one when this is set (per thread).
#[cfg(all(test, target_arch = "x86_64", not(feature = "portable")))]
thread_local! {
    pub(super) static PORTABLE_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

#[cfg(all(test, target_arch = "x86_64", not(feature = "portable")))]
fn portable_only() -> bool {
    PORTABLE_ONLY.with(|c| c.get())
}

#[cfg(all(not(test), target_arch = "x86_64", not(feature = "portable")))]
#[inline(always)]
fn portable_only() -> bool {
    false
}
