//! Where the branches of a density reach given fractions of their mass: the inverse's first
//! guess of the cell holding a target.
//!
//! From a base at a cell edge `e`, a rising (or falling) input switches the mass of the triangle
//! between `e` and the input, a monotone function of the input from 0 at `e` to the whole mass
//! on that side at the range's end. For each edge and direction the table holds the keys where
//! that function, linear between cell edges, reaches `q / Q` of its end value (`q = 0..=Q`). A
//! base inside a cell is guessed by blending the tables of the cell's two edges. The guess only
//! decides where the search looks first (its answer is checked on the exact edge values), so
//! it is kept in `f32`, a small table that stays in cache.

use super::grid::{trunc_i32, GridKernel};
use super::stack::Slot;

/// Fractions of the mass per edge and direction: 32 steps resolve the S-shaped branches of
/// smooth densities to about a cell, in `2 (n + 1) 33` values (27 KB for n = 100).
const Q: usize = 32;

#[derive(Debug, Default)]
pub(super) struct BranchTable {
    n: usize,
    /// `pos[(mi * (n + 1) + e) * (Q + 1) + q]`: the key where the branch of kind `mi` (1: rising,
    /// the top a maximum) from edge `e` reaches `q / Q` of its end mass.
    pos: Vec<f32>,
    /// `Q` over the end mass of each branch (`mi * (n + 1) + e`); 0 where it has none.
    scale: Vec<f64>,
}

impl BranchTable {
    pub(super) fn of(k: &GridKernel) -> Self {
        let n = k.n;
        let mut pos = vec![0.0f32; 2 * (n + 1) * (Q + 1)];
        let mut scale = vec![0.0; 2 * (n + 1)];
        let mut mass = vec![0.0; n + 1];
        for mi in 0..2 {
            let s2 = if mi == 1 { 2.0 } else { -2.0 };
            for e in 0..=n {
                // The base: the extremum of the other kind at key e (its cell and fraction as
                // the forward operator stores them; its output taken as 0).
                let base = Slot { y: 0.0, ..k.top(1 - mi, e as f64, e as i32, 0.0, &Slot::PAD) };
                // mass[i]: the switched mass at the i-th edge from e in the direction of motion.
                let steps = if mi == 1 { n - e } else { e };
                for (i, m) in mass.iter_mut().enumerate().take(steps + 1) {
                    let c = if mi == 1 { e + i } else { e - i };
                    *m = if i == 0 { 0.0 } else { k.top(mi, c as f64, trunc_i32(c as f64), 0.0, &base).y / s2 };
                }
                // Rounding must not make the function fall (the search tolerates it; the guess
                // wants a monotone curve).
                for i in 1..=steps {
                    mass[i] = mass[i].max(mass[i - 1]);
                }
                let row = mi * (n + 1) + e;
                let end = mass[steps];
                scale[row] = if end > 0.0 { Q as f64 / end } else { 0.0 };
                let mut i = 0;
                for q in 0..=Q {
                    let m = end * q as f64 / Q as f64;
                    while i < steps && mass[i + 1] < m {
                        i += 1;
                    }
                    // Between edges i and i + 1 (in the direction of motion), linearly.
                    let off = if i < steps && mass[i + 1] > mass[i] {
                        i as f64 + ((m - mass[i]) / (mass[i + 1] - mass[i])).clamp(0.0, 1.0)
                    } else {
                        i as f64
                    };
                    let key = if mi == 1 { e as f64 + off } else { e as f64 - off };
                    pos[row * (Q + 1) + q] = key as f32;
                }
            }
        }
        BranchTable { n, pos, scale }
    }

    /// The guessed key where the branch of kind `mi` from a base at key `xb` has switched mass
    /// `m >= 0`. Any value for a table that was not built (it is only a guess).
    #[inline(always)]
    pub(super) fn guess(&self, mi: usize, xb: f64, m: f64) -> f64 {
        if self.pos.is_empty() {
            return xb;
        }
        let n = self.n;
        let e0 = (trunc_i32(xb).max(0) as usize).min(n);
        let e1 = (e0 + 1).min(n);
        let phi = xb - e0 as f64;
        let at = |e: usize| {
            let row = (mi & 1) * (n + 1) + e;
            // r lies in [0, Q) (a NaN goes to the cap, as `f64::min` would take it; plain
            // comparisons, where `min` and `max` cost a NaN test each), so its truncation is a
            // bare conversion and q + 1 <= Q: the row's values q and q + 1 exist. (A zero of
            // either sign gives the same guess: `f` is then that zero and `p0 >= 0`.)
            debug_assert!(row < self.scale.len());
            // SAFETY: row < 2 (n + 1) = scale.len() (mi & 1 <= 1, e <= n).
            let r = m * unsafe { *self.scale.get_unchecked(row) };
            let cap = Q as f64 - 1e-9;
            let r = if r < cap { r } else { cap };
            let r = if r > 0.0 { r } else { 0.0 };
            let q = trunc_i32(r) as usize;
            let f = r - q as f64;
            debug_assert!(q < Q && (row + 1) * (Q + 1) <= self.pos.len());
            // SAFETY: row < 2 (n + 1) (mi & 1 <= 1, e <= n), q + 1 <= Q, and `pos` holds Q + 1
            // values per row.
            let (p0, p1) = unsafe { (*self.pos.get_unchecked(row * (Q + 1) + q), *self.pos.get_unchecked(row * (Q + 1) + q + 1)) };
            p0 as f64 + f * (p1 as f64 - p0 as f64)
        };
        at(e0) + phi * (at(e1) - at(e0))
    }
}
