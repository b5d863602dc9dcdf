//! The segment of a piecewise-linear schedule holding an amplitude, in O(1) for any number of
//! breakpoints: an index of uniform cells over the designed range, each cell knowing how many
//! inner breakpoints lie in the cells before it.
//!
//! The cell of `a` is `((a - x_1) * inv) as usize`, monotone in `a` (a subtraction and a
//! multiplication by a positive constant round monotonically). So a breakpoint in an earlier cell
//! than `a`'s is below `a`, one in a later cell is above it, and only breakpoints in `a`'s own cell
//! need a comparison. The cell count is chosen so that every inner breakpoint has a cell of its
//! own (one comparison); a schedule whose breakpoints are closer than 2^-16 of its range keeps a
//! short loop. The segment is the one the linear search gives: `j` with `x_j <= a < x_{j+1}`, and
//! the last one for `a = x_m`.

/// Cells of the index, at most (a schedule with breakpoints closer than range / this keeps a
/// loop over the breakpoints of a cell).
const MAX_CELLS: usize = 1 << 16;

#[derive(Clone, Debug, PartialEq)]
pub(super) struct SegmentIndex {
    x0: f64,
    inv: f64,
    /// `first[c]`: inner breakpoints (x_2 .. x_{m-1}) in cells before c, i.e. the segment of
    /// the lowest amplitudes of cell c. `cells + 1` entries (a = x_m may land in the last).
    first: Vec<u32>,
    /// `next[j] = x_{j+1}` for the segments j < m - 2, +inf for the last (never left upwards).
    next: Vec<f64>,
    /// Every inner breakpoint has a cell of its own: at most one comparison per lookup.
    single: bool,
}

impl SegmentIndex {
    /// For strictly increasing breakpoints `x` (at least one).
    pub(super) fn new(x: &[f64]) -> Self {
        let m = x.len();
        let (lo, hi) = (x[0], x[m - 1]);
        let mut next: Vec<f64> = x.iter().skip(1).copied().collect();
        if let Some(last) = next.last_mut() {
            *last = f64::INFINITY;
        }
        if m < 3 || hi <= lo {
            return SegmentIndex { x0: lo, inv: 0.0, first: vec![0, 0], next, single: true };
        }
        let inner = &x[1..m - 1];
        let mut cells = (4 * (m - 1)).next_power_of_two();
        loop {
            let inv = cells as f64 / (hi - lo);
            let cell = |a: f64| (((a - lo) * inv) as usize).min(cells);
            let of: Vec<usize> = inner.iter().map(|&b| cell(b)).collect();
            let single = of.windows(2).all(|w| w[0] < w[1]);
            if single || cells >= MAX_CELLS {
                let mut first = vec![0u32; cells + 1];
                for (c, f) in first.iter_mut().enumerate() {
                    *f = of.iter().filter(|&&k| k < c).count() as u32;
                }
                return SegmentIndex { x0: lo, inv, first, next, single };
            }
            cells *= 2;
        }
    }

    /// The segment j (0 ..= m - 2; 0 when m = 1) of an amplitude already clamped to [x_1, x_m].
    #[inline(always)]
    pub(super) fn find(&self, a: f64) -> usize {
        let c = (((a - self.x0) * self.inv) as usize).min(self.first.len() - 1);
        // SAFETY: c < first.len(); first[c] <= m - 2 < next.len() for m >= 2 (it counts inner
        // breakpoints), and next is only read while j < m - 2 (next[m - 2] = +inf stops the loop).
        unsafe {
            let mut j = *self.first.get_unchecked(c) as usize;
            if self.next.is_empty() {
                return 0;
            }
            if self.single {
                j += (a >= *self.next.get_unchecked(j)) as usize;
            } else {
                while a >= *self.next.get_unchecked(j) {
                    j += 1;
                }
            }
            j
        }
    }
}
