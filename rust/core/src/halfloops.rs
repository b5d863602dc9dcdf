//! The half-loops of `phaserkit.measures.tracking`: M_a on the loops that the reversals of a
//! reference cut (eq. (21) of the paper, read from each turn outward).
//!
//! For each interior reversal `j` (turn `idx[j]`, `kind[j]` +1 at a maximum, -1 at a minimum) the
//! branch arriving (from `idx[j - 1]`) and the branch leaving (to `idx[j + 1]`) are read outward
//! from the turn: at step `s` the distance from the turn's input is `w_s = (r[turn] - r[i_s]) *
//! kind`. The common span is the smaller of the two branches' largest `w`; at each level
//! `span * shape[l]` both branches are read where their running maximum of `w` first reaches the
//! level, `y` interpolated linearly between that sample and the one before (the fraction clipped
//! to [0, 1]; 1 where the two samples' `w` are equal), and the half-loop's value is the sum over
//! the levels of the two readings' distance.
//!
//! This is the arithmetic of the numpy version (`measures._half_loops`), which stays as the
//! reference: the same operations on the same numbers per level, only the sum over the levels is
//! taken in order rather than pairwise. A branch is walked once: its running maximum only grows,
//! and the levels ascend, so the first passages are a merge (time linear in samples plus levels,
//! where the numpy version searches every level).

/// One branch read outward from `turn` towards `far`: `(w, y)` at each step, step 0 the turn.
fn outward(r: &[f64], y: &[f64], turn: usize, far: usize, kind: f64, w: &mut Vec<f64>, yy: &mut Vec<f64>) {
    w.clear();
    yy.clear();
    let rt = r[turn];
    let mut push = |i: usize| {
        w.push((rt - r[i]) * kind);
        yy.push(y[i]);
    };
    if far >= turn {
        (turn..=far).for_each(&mut push);
    } else {
        (far..=turn).rev().for_each(&mut push);
    }
}

/// The branch's reading at each level of `levels` (ascending), written to `out`.
fn first_passages(w: &[f64], y: &[f64], levels: impl Iterator<Item = f64>, out: &mut Vec<f64>) {
    out.clear();
    let last = w.len() - 1;
    let mut k = 0usize; // first step whose running maximum reaches the level (or `last`)
    let mut run = w[0];
    for lv in levels {
        while run < lv && k < last {
            k += 1;
            run = run.max(w[k]);
        }
        let kk = if run >= lv { k } else { last };
        let km = kk.saturating_sub(1);
        let dw = w[kk] - w[km];
        let frac = if dw > 0.0 { (lv - w[km]) / dw } else { 1.0 };
        out.push(y[km] + frac.clamp(0.0, 1.0) * (y[kk] - y[km]));
    }
}

/// For each interior reversal `j = 1 .. idx.len() - 2`: its common span and its eq. (21) sum, in
/// `spans[j - 1]` and `sums[j - 1]` (`spans` and `sums` hold `idx.len() - 2` values; a span of 0
/// gives a sum of 0). `idx` are sample indices into `r` and `y` (same length), ascending.
pub fn half_loops(r: &[f64], y: &[f64], idx: &[usize], kind: &[f64], shape: &[f64], spans: &mut [f64], sums: &mut [f64]) {
    let (mut wb, mut yb, mut wf, mut yf) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut vb, mut vf) = (Vec::with_capacity(shape.len()), Vec::with_capacity(shape.len()));
    for j in 1..idx.len().saturating_sub(1) {
        let (turn, k) = (idx[j], kind[j]);
        outward(r, y, turn, idx[j - 1], k, &mut wb, &mut yb);
        outward(r, y, turn, idx[j + 1], k, &mut wf, &mut yf);
        let max_of = |w: &[f64]| w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let span = max_of(&wb).min(max_of(&wf));
        spans[j - 1] = span;
        if !(span > 0.0) {
            sums[j - 1] = 0.0;
            continue;
        }
        first_passages(&wb, &yb, shape.iter().map(|s| span * s), &mut vb);
        first_passages(&wf, &yf, shape.iter().map(|s| span * s), &mut vf);
        sums[j - 1] = vb.iter().zip(&vf).map(|(a, b)| (a - b).abs()).sum();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lagging_ellipse_has_the_closed_form_half_loop() {
        // r = -cos, y = -cos(t - lag): the half-loop at the maximum; level distances are those of
        // the ellipse at equal input
        let n = 4000;
        let lag = 0.3_f64;
        let t: Vec<f64> = (0..=n).map(|i| 2.0 * std::f64::consts::PI * i as f64 / n as f64).collect();
        let r: Vec<f64> = t.iter().map(|&t| -t.cos()).collect();
        let y: Vec<f64> = t.iter().map(|&t| -(t - lag).cos()).collect();
        let idx = [0, n / 2, n];
        let kind = [-1.0, 1.0, -1.0];
        let m = 50;
        let shape: Vec<f64> = (0..=m).map(|j| 0.5 * (1.0 - (std::f64::consts::PI * j as f64 / m as f64).cos())).collect();
        let (mut spans, mut sums) = ([0.0], [0.0]);
        half_loops(&r, &y, &idx, &kind, &shape, &mut spans, &mut sums);
        assert!((spans[0] - 2.0).abs() < 1e-12);
        // at input level u = 1 - span * s (from the top), the two paths' outputs differ by
        // 2 sin(lag) sin(theta) where cos(theta) = -u
        let want: f64 = shape
            .iter()
            .map(|s| {
                let u: f64 = 1.0 - 2.0 * s;
                2.0 * lag.sin() * (1.0 - u * u).max(0.0).sqrt()
            })
            .sum();
        assert!((sums[0] - want).abs() < 1e-3 * want, "{} vs {}", sums[0], want);
    }

    #[test]
    fn a_flat_turn_has_no_span() {
        let r = [0.0, 1.0, 1.0, 0.0];
        let y = r;
        let (mut spans, mut sums) = ([9.0], [9.0]);
        half_loops(&r, &y, &[0, 1, 3], &[-1.0, 1.0, -1.0], &[0.0, 1.0], &mut spans, &mut sums);
        assert_eq!(spans[0], 1.0);
        assert_eq!(sums[0], 0.0); // y follows r: no distance
        half_loops(&r, &y, &[1, 2, 3], &[1.0, 1.0, -1.0], &[0.0, 1.0], &mut spans, &mut sums);
        assert_eq!((spans[0], sums[0]), (0.0, 0.0));
    }
}
