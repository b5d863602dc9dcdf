//! Headroom: the limits that keep every number a linear processor computes finite.
//!
//! The linear filters take inputs up to [`LINEAR_MAX`] in magnitude. A stored state (from
//! `set_state` or a pickle) is held to a limit derived from the coefficients, so that processing
//! any accepted input after it gives finite outputs and states:
//!
//! * **What inputs can produce.** For a stable processor x' = A x + B u, with gamma between the
//!   spectral radius of A and 1, the sum P = sum_k (A^k)' A^k / gamma^(2k) (computed by doubling,
//!   O(n^3) per doubling, stopped once the remaining power is below 1/2 in norm) makes A a
//!   contraction: |A x|_P <= gamma |x|_P. So inputs |u| <= U keep |x|_P within
//!   V = U |B|_P / (1 - gamma) from the zero state, and each state variable within
//!   `reach_i = sqrt((P^-1)_ii) V`: a bound on what inputs can give it.
//! * **A generous multiple.** A state is accepted up to [`STATE_MARGIN`] times
//!   `max(reach_i, U)` (values on the scale of the inputs are always allowed).
//! * **Why it stays finite.** From any accepted state, |x|_P starts at most a radius R (a fixed
//!   filter's states are held to the ellipsoid |x|_P <= R itself; for a box of limits L,
//!   R = sqrt(sum |P_ij| L_i L_j)) and never exceeds max(R, V) afterwards (the contraction). Every
//!   value the arithmetic forms is bounded term by term: the operands (states, section outputs,
//!   the input) through |E|_{P^-1}, each multiply-add chain by the sum of |coefficient| times its
//!   operands' bounds. All of them must stay below [`HEADROOM`]; if they would not, the radius
//!   shrinks until they do, and if even the zero state would not, the constructor refuses the
//!   coefficients (the gain is too large for the input range).
//!
//! All of it runs in balanced coordinates (a diagonal similarity by powers of 2 that evens out
//! A's rows and columns), so that coefficients of very different sizes neither overflow the
//! sums nor slow the contraction down to nothing. A matrix that is nearly reducible (a chain
//! coupled through a coefficient like 1e-286) balances to scales up to 1e190 apart, and the
//! ellipsoid is then so elongated against the limits that its bounds overflow where the true
//! values are tiny; so the analysis is repeated with the scales held within 2^64 and with none
//! ([`BALANCE_CAPS`]), each a valid bound of its own, and the first that holds every value to
//! its target is used (else the one closest). A limit is never below what inputs can give the
//! value, so a processor always takes back its own state: a variable phaser for which no
//! balancing shows that is refused at construction.
//!
//! The coefficients are analysed as the processors compute with them: subnormal ones are zero
//! (denormals-are-zero, see [`crate::denormal`]; the step is also evaluated under the guard).
//!
//! A processor that is not stable (a pole on or outside the unit circle, e.g. an integrator, or
//! within [`NEAR_MARGINAL`] of it) has no such bound: inputs alone grow its state without limit. Its state is then held to
//! [`STATE_MARGIN`] times the largest input (one step from such a state stays finite), and so is a
//! processor too large to analyse ([`MAX_ANALYSED`] state variables).
//!
//! The variable phaser's coefficients change with the amplitude estimate: its limit is the
//! largest over the coefficient sets it can take (sampled: every design and the points between),
//! and the guarantee is per set (a schedule that switches between stable designs faster than the
//! state decays is not covered by a bound on each design, see docs/filters.md).

use crate::error::Error;
use nalgebra::{DMatrix, DVector};

/// The largest input magnitude the linear filters take: a finite 1e308 would overflow their
/// state to inf and then NaN for good (inf - inf), so it is refused before the state changes.
/// Far above any signal (a filter's gain would have to exceed 1e150 to overflow below it).
pub const LINEAR_MAX: f64 = 1e150;

/// Every value a processor computes stays at most this large in magnitude (a quarter of
/// `f64::MAX`: two such values still add up to a finite number).
pub const HEADROOM: f64 = f64::MAX / 4.0;

/// How far beyond what inputs can produce a restored state may go.
pub const STATE_MARGIN: f64 = 1e6;

/// A stable filter whose state decays by less than this per sample (a time constant beyond 1e9
/// samples) is analysed as one that is not stable: its bound would be as large as the time
/// constant is long, and a pole that close to 1 is an integrator rounded.
pub const NEAR_MARGINAL: f64 = 1e-9;

/// Above this many state variables the analysis (dense n x n products) is not run; the state is
/// then held to the limit of a processor that is not stable.
pub const MAX_ANALYSED: usize = 64;

/// `x <= limit`, false for NaN: a bound that is NaN counts as exceeded.
pub fn within(x: f64, limit: f64) -> bool {
    matches!(x.partial_cmp(&limit), Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal))
}

/// A float the way Python's `%.3g` prints it (`2.4e+147`, `0.5`), for messages.
pub fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let e = x.abs().log10().floor() as i32;
    if (-4..3).contains(&e) {
        let digits = (2 - e).max(0) as usize;
        let s = format!("{x:.digits$}");
        let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
        return s;
    }
    let m = format!("{x:.2e}");
    let (mant, exp) = m.split_once('e').unwrap_or((&m, "0"));
    let mant = if mant.contains('.') { mant.trim_end_matches('0').trim_end_matches('.') } else { mant };
    let exp: i32 = exp.parse().unwrap_or(0);
    format!("{mant}e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs())
}

/// Why a state value has its limit (worded in the message).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Why {
    /// Filter memory of a stable processor: inputs keep it within `reach`; the limit is `factor`
    /// times max(reach, LINEAR_MAX).
    Reach { reach: f64, factor: f64 },
    /// A past input (delay lines, the PD phaser's u[n-1]).
    Input,
    /// Memory of a processor that is not stable or too large to analyse.
    Unbounded,
    /// A value the structure does not use: must be 0.
    Unused(&'static str),
}

/// Per-value limits of a processor's flat state, checked by `set_state` before anything changes.
#[derive(Clone, Debug, PartialEq)]
pub struct StateLimits {
    max: Vec<f64>,
    why: Vec<Why>,
    /// A fixed filter's states together: x' P x <= radius^2 (the values of `max` are this
    /// ellipsoid's bounding box).
    ellipsoid: Option<Ellipsoid>,
}

/// {x : x~' P~ x~ <= radius^2} with x~ = x / d (balanced coordinates), P~ row-major; `v_in`
/// the size inputs can give the state.
#[derive(Clone, Debug, PartialEq)]
struct Ellipsoid {
    p: Vec<f64>,
    d: Vec<f64>,
    radius: f64,
    v_in: f64,
}

impl Ellipsoid {
    /// sqrt(x' P x), scaled so that no square overflows; and the index of the largest term.
    fn size(&self, x: &[f64]) -> (f64, usize) {
        let n = x.len();
        let x: Vec<f64> = x.iter().zip(&self.d).map(|(v, d)| v / d).collect();
        let top = x.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
        if top == 0.0 {
            return (0.0, 0);
        }
        let mut q = 0.0;
        let (mut big, mut at) = (f64::NEG_INFINITY, 0);
        for (i, xi) in x.iter().enumerate() {
            let row: f64 = self.p[i * n..(i + 1) * n].iter().zip(&x).map(|(p, xj)| p * (xj / top)).sum();
            let t = row * (xi / top);
            if t > big {
                (big, at) = (t, i);
            }
            q += t;
        }
        // NaN (not expected: P is finite and the ratios at most 1) counts as outside.
        let size = top * q.max(0.0).sqrt();
        (if q.is_nan() { f64::INFINITY } else { size }, at)
    }
}

impl StateLimits {
    /// `n` values that are past inputs: each up to [`STATE_MARGIN`] times [`LINEAR_MAX`], or
    /// `max` if smaller (what keeps the output finite).
    pub fn inputs(n: usize, max: f64) -> Self {
        StateLimits { max: vec![max.min(STATE_MARGIN * LINEAR_MAX); n], why: vec![Why::Input; n], ellipsoid: None }
    }

    pub fn len(&self) -> usize {
        self.max.len()
    }

    pub fn is_empty(&self) -> bool {
        self.max.is_empty()
    }

    /// The largest magnitude accepted for each value.
    pub fn max(&self) -> &[f64] {
        &self.max
    }

    /// Mark value `i` as unused by the structure (only 0 is accepted); `what` says why.
    pub fn set_unused(&mut self, i: usize, what: &'static str) {
        self.max[i] = 0.0;
        self.why[i] = Why::Unused(what);
    }

    /// `Err` naming `arg[offset + i]` for the first value beyond its limit.
    pub fn check(&self, arg: &'static str, offset: usize, v: &[f64]) -> Result<(), Error> {
        for (i, (&x, (&m, why))) in v.iter().zip(self.max.iter().zip(&self.why)).enumerate() {
            if x.abs() <= m {
                continue;
            }
            if !x.is_finite() {
                return Err(Error::NonFinite { arg, index: offset + i });
            }
            let (g, u) = (short(x), short(LINEAR_MAX));
            let reason = match *why {
                Why::Reach { reach, factor } => {
                    let base = reach.max(LINEAR_MAX);
                    let what = if reach >= LINEAR_MAX {
                        format!("a bound on what inputs up to {u} can give it through these coefficients")
                    } else {
                        format!("the largest input; inputs up to {u} give it at most {} through these coefficients", short(reach))
                    };
                    format!("|value| must be <= {} ({} times {}, {what}), got {g}", short(m), short(factor), short(base))
                }
                Why::Input => format!(
                    "|value| must be <= {} (a past input: {} times the largest input, {u}), got {g}",
                    short(m),
                    short(m / LINEAR_MAX)
                ),
                Why::Unbounded => format!(
                    "|value| must be <= {} (this filter is not stable or too large to analyse, so no input bound \
                     holds for its memory: {} times the largest input, {u}), got {g}",
                    short(m),
                    short(m / LINEAR_MAX)
                ),
                Why::Unused(what) => format!("must be 0 ({what}), got {g}"),
            };
            return Err(Error::invalid_at(arg, offset + i, reason));
        }
        if let Some(e) = &self.ellipsoid {
            // Rounding slack: a state processing produced from an accepted one lies inside by a
            // margin far above it (the contraction), so only states built by hand meet this.
            let (size, at) = e.size(v);
            if size > e.radius * (1.0 + 1e-9) {
                return Err(Error::invalid(
                    arg,
                    format!(
                        "the values {}..{} are each within their limit but too large together for these \
                         coefficients: their size sqrt(x' P x) (P the sum of (A^k)' A^k) is {}, which must be <= {} ({} \
                         times {}, what inputs up to {} can give it); the largest share is {arg}[{}] = {}",
                        offset,
                        offset + v.len() - 1,
                        short(size),
                        short(e.radius),
                        short(e.radius / e.v_in),
                        short(e.v_in),
                        short(LINEAR_MAX),
                        offset + at,
                        short(v[at])
                    ),
                ));
            }
        }
        Ok(())
    }

}

/// A processor that is linear in its state and input, one step: x' = A x + B u, the other
/// values its arithmetic forms, s = E x + F u (section outputs, the output), and its
/// multiply-add chains.
#[derive(Clone, Debug)]
pub struct Linearised {
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub e: DMatrix<f64>,
    pub f: DVector<f64>,
    /// Every multiply-add chain of the arithmetic as (coefficient, operand) pairs; operands are
    /// numbered state variables first (0..n), then signals (n..n + m), then the input (n + m).
    /// A chain's partial sums are at most the sum of |coefficient| times the operand's bound.
    pub chains: Vec<Vec<(f64, usize)>>,
}

impl Linearised {
    /// From the step function itself (`step(state, u, signals)` updates `state` in place and
    /// writes the `m` signals): column j is the step from the unit state j, B and F the step
    /// from the zero state with u = 1. Exact for a step that is linear (products by 0 and 1).
    pub fn from_step(
        n: usize,
        m: usize,
        chains: Vec<Vec<(f64, usize)>>,
        mut step: impl FnMut(&mut [f64], f64, &mut [f64]),
    ) -> Self {
        // The step runs in the mode the processors run in (flush-to-zero, denormals-are-zero).
        let _guard = crate::denormal::DenormalGuard::new();
        let mut a = DMatrix::zeros(n, n);
        let mut e = DMatrix::zeros(m, n);
        let mut x = vec![0.0; n];
        let mut s = vec![0.0; m];
        for j in 0..n {
            x.iter_mut().for_each(|v| *v = 0.0);
            x[j] = 1.0;
            step(&mut x, 0.0, &mut s);
            for i in 0..n {
                a[(i, j)] = x[i];
            }
            for i in 0..m {
                e[(i, j)] = s[i];
            }
        }
        x.iter_mut().for_each(|v| *v = 0.0);
        step(&mut x, 1.0, &mut s);
        Linearised { a, b: DVector::from_vec(x), e, f: DVector::from_vec(s), chains }
    }

    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// The operand number of the input.
    pub fn input(&self) -> usize {
        self.a.nrows() + self.e.nrows()
    }

    /// Bounds (share of v, fixed part) of every operand and every chain, from the operands'
    /// (share, fixed): a value is at most share * v + fixed for a state of size v.
    fn terms(&self, operands: &[(f64, f64)]) -> Vec<(f64, f64)> {
        let mut t = operands.to_vec();
        for c in &self.chains {
            let (mut a, mut b) = (0.0, 0.0);
            for &(k, o) in c {
                a += k.abs() * operands[o].0;
                b += k.abs() * operands[o].1;
            }
            t.push((a, b));
        }
        t
    }
}

/// What the Lyapunov sum tells about one stable system (see the module docs), kept in balanced
/// coordinates x~ = x / d (a diagonal similarity that evens out the rows and columns of A, so that
/// neither the sums nor their squares overflow for coefficients of very different sizes).
struct Envelope {
    /// The balancing scale, per state variable.
    d: Vec<f64>,
    /// P~ = sum_{k < K} (A~^k)' A~^k / gamma^(2k), with |(A~ / gamma)^K| <= 1/2.
    p: DMatrix<f64>,
    /// How much of |x|_P each state variable can hold: d_i sqrt((P~^-1)_ii).
    shares: Vec<f64>,
    /// How much of |x|_P each signal can hold: |E~_r|_{P~^-1}.
    signal_shares: Vec<f64>,
    /// The bound V on |x|_P that inputs up to U keep from the zero state.
    v_in: f64,
    /// V for inputs up to 1 (finite whenever the coefficients are).
    v_unit: f64,
}

/// How far the balancing may scale a state variable, as the largest |log2 d_i|, tried in this
/// order (see [`linear_limits`]): free (up to 2^1000, for coefficients of any size), 2^64, and
/// none. Balancing a matrix that is nearly reducible (a chain coupled through a coefficient like
/// 1e-286) drifts to scales 1e190 apart; the ellipsoid is then so elongated against the box of
/// limits that its bounds overflow where the true values are tiny. A scale kept closer to 1 (or
/// none) gives a valid bound there too.
const BALANCE_CAPS: [f64; 3] = [1000.0, 64.0, 0.0];

/// D^-1 A D with D diagonal (powers of 2, so exact) evening out each state's row and column
/// (Osborne's iteration on max-norms, which cannot overflow; a few sweeps suffice here), and D,
/// with every |log2 d_i| <= `cap`.
fn balance(a: &DMatrix<f64>, cap: f64) -> (DMatrix<f64>, Vec<f64>) {
    let n = a.nrows();
    let mut m = a.clone();
    let mut d = vec![1.0f64; n];
    for _ in 0..32 {
        let mut changed = false;
        for i in 0..n {
            let col = (0..n).filter(|&k| k != i).map(|k| m[(k, i)].abs()).fold(0.0, f64::max);
            let row = (0..n).filter(|&k| k != i).map(|k| m[(i, k)].abs()).fold(0.0, f64::max);
            if col == 0.0 || row == 0.0 || !(col.is_finite() && row.is_finite()) {
                continue;
            }
            // f = 2^e with col f ~ row / f: scale column i by f, row i by 1 / f.
            let e = ((row / col).log2() / 2.0).round();
            if !e.is_finite() {
                continue;
            }
            // d_i stays within 2^-cap..2^cap (log2 of a power of 2 is exact).
            let have = d[i].log2();
            let e = e.clamp(-500.0, 500.0).clamp(-cap - have, cap - have);
            if e.abs() < 1.0 {
                continue;
            }
            let f = 2f64.powi(e as i32);
            if !(f.is_finite() && f > 0.0 && d[i] * f > 0.0 && (d[i] * f).is_finite()) {
                continue;
            }
            for k in 0..n {
                if k != i {
                    m[(k, i)] *= f;
                    m[(i, k)] /= f;
                }
            }
            d[i] *= f;
            changed = true;
        }
        if !changed {
            break;
        }
    }
    (m, d)
}

/// sqrt(v' M v) for a positive definite M, scaled so that no square overflows; inf when it is
/// not finite (never NaN, which every comparison would let through).
fn quad_norm(v: &DVector<f64>, m: &DMatrix<f64>) -> f64 {
    let top = v.amax();
    if top == 0.0 {
        return 0.0;
    }
    let w = v / top;
    let q = (w.transpose() * m * &w)[(0, 0)];
    let r = top * q.max(0.0).sqrt();
    if r.is_nan() || q.is_nan() {
        f64::INFINITY
    } else {
        r
    }
}

/// `(P, M^K, K)`: P = sum_{k < K} (M^k)' M^k with |M^K| <= 1/2 (Frobenius), by doubling (60
/// steps at most); None when M^K does not fall that far or the sums overflow.
fn lyapunov_sum(m: &DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>, f64)> {
    let n = m.nrows();
    let mut p = DMatrix::<f64>::identity(n, n);
    let mut q = m.clone();
    let mut k = 1.0;
    for _ in 0..60 {
        if q.norm() <= 0.5 {
            return Some((p, q, k));
        }
        p = &p + q.transpose() * &p * &q;
        q = &q * &q;
        k *= 2.0;
        if !(p.iter().all(|v| v.is_finite()) && q.iter().all(|v| v.is_finite())) {
            return None;
        }
    }
    None
}

/// The envelope of a stable system for inputs up to `u`, or None when A^K does not fall to 1/2
/// within 2^60 steps (a pole on or outside the unit circle, or so close to it that it makes no
/// difference).
///
/// With rho = |A^K|^(1/K) (at least the spectral radius) and gamma between rho and 1, the sum P
/// of A / gamma makes |A x|_P <= gamma |x|_P whatever the scale of A's entries (a contraction
/// read off P's largest eigenvalue alone would be as slow as the largest gain is large).
fn envelope(sys: &Linearised, u: f64, cap: f64) -> Option<Envelope> {
    let (a, d) = balance(&sys.a, cap);
    let (_, q, k) = lyapunov_sum(&a)?;
    // Below 1 since |A^K| <= 1/2. A decay slower than NEAR_MARGINAL per sample (an integrator
    // whose pole rounding put a hair inside the unit circle) proves nothing useful: such a
    // filter is treated as not stable.
    let rho = q.norm().powf(1.0 / k);
    if 1.0 - rho < NEAR_MARGINAL {
        return None;
    }
    let mut gamma = 0.5 * (1.0 + rho);
    let mut found = None;
    for _ in 0..8 {
        if let Some((p, _, _)) = lyapunov_sum(&(&a / gamma)) {
            found = Some(p);
            break;
        }
        gamma = 0.5 * (1.0 + gamma);
    }
    let p = found?;
    // Symmetrise the rounding; P >= I by construction.
    let p = (&p + p.transpose()) * 0.5;
    let n = sys.order();
    let b = DVector::from_fn(n, |i, _| sys.b[i] / d[i]);
    let b_p = quad_norm(&b, &p);
    // u times the bound for unit inputs: the product is inf (refused by the caller) rather than
    // an overflow inside.
    let v_unit = b_p / (1.0 - gamma);
    let v_in = u * v_unit;
    let pinv = p.clone().cholesky().map(|c| c.inverse());
    // P >= I, so 1 bounds the diagonal of its inverse if the factor failed.
    let shares = (0..n)
        .map(|i| d[i] * pinv.as_ref().map_or(1.0, |m| if m[(i, i)].is_nan() { 1.0 } else { m[(i, i)].clamp(0.0, 1.0).sqrt() }))
        .collect();
    let signal_shares = (0..sys.e.nrows())
        .map(|r| {
            let row = DVector::from_fn(n, |j, _| sys.e[(r, j)] * d[j]);
            match &pinv {
                Some(m) => quad_norm(&row, m),
                None => row.amax() * (row.len() as f64).sqrt(),
            }
        })
        .collect();
    Some(Envelope { d: d.to_vec(), p, shares, signal_shares, v_in, v_unit })
}

impl Envelope {
    /// sup |x|_P over the box |x_i| <= lim_i (scaled so that no square overflows).
    fn box_size(&self, lim: &[f64]) -> f64 {
        let lt: Vec<f64> = lim.iter().zip(&self.d).map(|(l, d)| l / d).collect();
        let top = lt.iter().copied().fold(0.0, f64::max);
        if top == 0.0 {
            return 0.0;
        }
        let mut s = 0.0;
        for (i, li) in lt.iter().enumerate() {
            for (j, lj) in lt.iter().enumerate() {
                s += self.p[(i, j)].abs() * (li / top) * (lj / top);
            }
        }
        top * s.sqrt()
    }

    /// Every value (operand or partial sum of a chain) from a state of P-size `v0` with inputs up
    /// to `u`: the largest bound, and the scale c <= 1 of `v0` that keeps every bound within
    /// HEADROOM.
    fn peak(&self, sys: &Linearised, v0: f64, u: f64) -> (f64, f64) {
        self.peak_with(sys, v0, u, self.v_in)
    }

    /// [`peak`](Self::peak) with inputs up to `u` keeping |x|_P within `v_in`.
    fn peak_with(&self, sys: &Linearised, v0: f64, u: f64, v_in: f64) -> (f64, f64) {
        let v = v0.max(v_in);
        let mut operands: Vec<(f64, f64)> = self.shares.iter().map(|&s| (s, 0.0)).collect();
        operands.extend(self.signal_shares.iter().zip(sys.f.iter()).map(|(&s, f)| (s, f.abs() * u)));
        operands.push((0.0, u));
        let mut peak = 0.0f64;
        let mut scale = 1.0f64;
        for (share, fixed) in sys.terms(&operands) {
            // (a value that does not depend on the state stays at `fixed` even when v is inf)
            let value = if share == 0.0 { fixed } else { share * v + fixed };
            peak = peak.max(if value.is_nan() { f64::INFINITY } else { value });
            if share * v0 > 0.0 && share * v0 + fixed > HEADROOM {
                scale = scale.min(((HEADROOM - fixed) / (share * v0)).max(0.0));
            }
        }
        (peak, scale)
    }
}

impl Envelope {
    /// The largest P-size of a state from which every value stays within HEADROOM with inputs
    /// up to `u` (at least `v_in` once the zero state passes, see [`linear_limits`]); at most
    /// `f64::MAX`, never NaN.
    fn max_radius(&self, sys: &Linearised, u: f64) -> f64 {
        let mut operands: Vec<(f64, f64)> = self.shares.iter().map(|&s| (s, 0.0)).collect();
        operands.extend(self.signal_shares.iter().zip(sys.f.iter()).map(|(&s, f)| (s, f.abs() * u)));
        operands.push((0.0, u));
        let mut r = f64::MAX;
        for (share, fixed) in sys.terms(&operands) {
            if share > 0.0 {
                let room = (HEADROOM - fixed).max(0.0) / share;
                // (a NaN share or room counts as no room at all)
                r = if room.is_nan() { 0.0 } else { r.min(room) };
            }
        }
        r
    }

    /// The reach of each state variable: what inputs up to `u` can give it.
    fn reach(&self) -> Vec<f64> {
        self.shares.iter().map(|s| s * self.v_in).collect()
    }
}

/// `s` with every subnormal coefficient taken as zero: what the processors compute with under
/// [`crate::denormal::DenormalGuard`] (denormals-are-zero), so the bounds are of that arithmetic.
fn flushed_system(s: &Linearised) -> Linearised {
    let f = crate::denormal::flush_subnormal;
    Linearised {
        a: s.a.map(f),
        b: s.b.map(f),
        e: s.e.map(f),
        f: s.f.map(f),
        chains: s.chains.iter().map(|c| c.iter().map(|&(k, o)| (f(k), o)).collect()).collect(),
    }
}

/// The limits of a processor's state when its coefficients are, at any time, one of `systems`
/// (all of one order), with inputs up to `u`. Refuses (naming `arg`) coefficients for which
/// inputs alone would overflow.
///
/// One system (a fixed filter): the accepted states are those of P-size at most a radius
/// (`STATE_MARGIN` times what inputs can give it, at least enough for every value alone to reach
/// `STATE_MARGIN * u`, less where a value would pass HEADROOM, never less than what inputs give
/// it), checked per value first (the ellipsoid's bounding box) and then as a whole. The contraction keeps processing inside, so every state the processor reaches from an
/// accepted one is accepted again. Several systems (a variable phaser): the box of the largest
/// per-value limits, which processing may leave when the coefficients switch.
pub fn linear_limits(systems: &[Linearised], u: f64, arg: &'static str) -> Result<StateLimits, Error> {
    let systems: Vec<Linearised> = systems.iter().map(flushed_system).collect();
    let n = systems.first().map_or(0, |s| s.order());
    // Every system with each balancing of BALANCE_CAPS that works (the first, free balancing,
    // decides whether the system counts as stable); each gives a valid bound of its own.
    let mut envs: Vec<Vec<Envelope>> = Vec::with_capacity(systems.len());
    if n <= MAX_ANALYSED {
        for s in &systems {
            match envelope(s, u, BALANCE_CAPS[0]) {
                None => break,
                Some(first) => {
                    let mut all = vec![first];
                    all.extend(BALANCE_CAPS[1..].iter().filter_map(|&cap| envelope(s, u, cap)));
                    envs.push(all);
                }
            }
        }
    }
    if envs.len() != systems.len() || systems.is_empty() {
        return unbounded_limits(&systems, u, arg);
    }
    // What inputs can give each state variable, the largest over the systems: through the free
    // balancing (`reach`), and the smallest of the valid bounds per system (`least`).
    let mut reach = vec![0.0f64; n];
    let mut least_reach = vec![0.0f64; n];
    for (sys, cands) in systems.iter().zip(&envs) {
        let env = &cands[0];
        let (peak, _) = env.peak(sys, 0.0, u);
        if !within(peak, HEADROOM) {
            let (gain, _) = env.peak_with(sys, 0.0, 1.0, env.v_unit);
            return Err(Error::invalid(
                arg,
                format!(
                    "inputs up to {} can reach {} inside this filter ({} times them, a bound through its \
                     coefficients), beyond {} where arithmetic overflows; scale the gain down",
                    short(u),
                    short(peak),
                    short(gain),
                    short(HEADROOM)
                ),
            ));
        }
        for i in 0..n {
            reach[i] = reach[i].max(env.shares[i] * env.v_in);
            let least = cands.iter().map(|e| e.shares[i] * e.v_in).fold(f64::INFINITY, f64::min);
            least_reach[i] = least_reach[i].max(least);
        }
    }
    let why = |reach: &[f64], lim: &[f64]| -> Vec<Why> {
        reach.iter().zip(lim).map(|(&ri, &l)| Why::Reach { reach: ri, factor: l / ri.max(u) }).collect()
    };
    if let ([sys], [cands]) = (&systems[..], &envs[..]) {
        // The ellipsoid of each balancing: P-size up to STATE_MARGIN times what inputs give it (at
        // least enough for every value alone to reach STATE_MARGIN * u), less where some value
        // would pass HEADROOM; never below v_in (the zero state passed above), so every state
        // processing reaches is accepted. The first balancing that meets the target everywhere
        // is kept, else the one closest to it.
        let mut best: Option<(f64, StateLimits)> = None;
        for env in cands {
            let floor = env.shares.iter().map(|s| u / s.max(f64::MIN_POSITIVE)).fold(0.0, f64::max);
            let radius = (STATE_MARGIN * env.v_in.max(floor)).min(env.max_radius(sys, u));
            let max: Vec<f64> = env.shares.iter().map(|&s| if s == 0.0 { 0.0 } else { s * radius }).collect();
            let score = max
                .iter()
                .zip(env.reach())
                .map(|(m, r)| m / (STATE_MARGIN * r.max(u)))
                .fold(f64::INFINITY, f64::min);
            let p = env.p.iter().copied().collect();
            let ellipsoid = Some(Ellipsoid { p, d: env.d.clone(), radius, v_in: env.v_in });
            let lim = StateLimits { why: why(&env.reach(), &max), max, ellipsoid };
            // (rounding leaves a met target a few ulps short of 1)
            let done = score >= 1.0 - 1e-9;
            if best.as_ref().map_or(true, |(b, _)| score > *b) {
                best = Some((score, lim));
            }
            if done {
                break;
            }
        }
        let (_, lim) = best.expect("one balancing at least");
        return Ok(lim);
    }
    // Several systems: the box of STATE_MARGIN times the reach (at least the input scale), shrunk
    // until every system keeps every value within HEADROOM from each of its states. Through the
    // free balancing first; where that shrinks the box, also with the least reach and, per
    // system, the balancing that allows the most, and the box that keeps more is used.
    let shrunk = |reach: &[f64], all: bool| -> Vec<f64> {
        let mut lim: Vec<f64> = reach.iter().map(|ri| STATE_MARGIN * ri.max(u)).collect();
        let mut scale = 1.0f64;
        for (sys, cands) in systems.iter().zip(&envs) {
            let cands = if all { &cands[..] } else { &cands[..1] };
            let c = cands.iter().map(|env| env.peak(sys, env.box_size(&lim), u).1).fold(0.0, f64::max);
            scale = scale.min(c);
        }
        lim.iter_mut().for_each(|l| *l *= scale);
        lim
    };
    // how much of the target a box keeps (the least over the values), NaN counting as nothing
    let kept = |lim: &[f64], reach: &[f64]| -> f64 {
        lim.iter().zip(reach).map(|(l, r)| l / (STATE_MARGIN * r.max(u))).fold(f64::INFINITY, |m, k| if k.is_nan() { 0.0 } else { m.min(k) })
    };
    let mut lim = shrunk(&reach, false);
    if kept(&lim, &reach) < 1.0 - 1e-9 {
        let other = shrunk(&least_reach, true);
        if kept(&other, &reach) > kept(&lim, &reach) {
            lim = other;
            reach = least_reach;
        }
    }
    // A box that no longer holds what inputs give each value would refuse the processor's own
    // states: such designs are refused instead (their coefficients are too far apart in size
    // for this analysis to bound them, or the gain too close to the overflow).
    if let Some(i) = (0..n).find(|&i| !(lim[i] >= reach[i])) {
        return Err(Error::invalid(
            arg,
            format!(
                "state value {i} can reach {} on inputs up to {}, but the limit that keeps every value \
                 within {} for all the coefficient sets is {}; scale the gain down or keep the \
                 coefficients closer in size",
                short(reach[i]),
                short(u),
                short(HEADROOM),
                short(lim[i])
            ),
        ));
    }
    let why = why(&reach, &lim);
    Ok(StateLimits { max: lim, why, ellipsoid: None })
}

/// Limits for a processor without an input bound on its state: [`STATE_MARGIN`] times the
/// largest input, less if one step from there could overflow. Refuses (naming `arg`) a gain for
/// which inputs alone overflow within a few steps (bounded through |A|, |B|, |E|, |F|).
fn unbounded_limits(systems: &[Linearised], u: f64, arg: &'static str) -> Result<StateLimits, Error> {
    let n = systems.first().map_or(0, |s| s.order());
    // Bounds of every operand and chain when the states are at most `x` (per variable).
    let bounds = |s: &Linearised, x: &DVector<f64>| -> f64 {
        let sig = s.e.abs() * x + s.f.abs() * u;
        let mut ops: Vec<(f64, f64)> = x.iter().map(|&v| (0.0, v)).collect();
        ops.extend(sig.iter().map(|&v| (0.0, v)));
        ops.push((0.0, u));
        s.terms(&ops).iter().map(|t| t.1).fold(0.0, f64::max)
    };
    let mut lim = STATE_MARGIN * u;
    for s in systems {
        let (abs_a, abs_b) = (s.a.abs(), s.b.abs() * u);
        let mut w = abs_b.clone();
        for _ in 0..16 {
            let top = bounds(s, &w);
            if !within(top, HEADROOM) {
                return Err(Error::invalid(
                    arg,
                    format!(
                        "inputs up to {} can reach {} inside this filter within a few samples, beyond {} where \
                         arithmetic overflows; scale the gain down",
                        short(u),
                        short(top),
                        short(HEADROOM)
                    ),
                ));
            }
            w = &abs_a * &w + &abs_b;
        }
        // One step from states at `lim` stays within HEADROOM (halve until it does).
        while lim > u {
            let x = DVector::from_element(n, lim);
            if within(bounds(s, &x).max((&abs_a * &x + &abs_b).amax()), HEADROOM) {
                break;
            }
            lim *= 0.5;
        }
    }
    Ok(StateLimits { max: vec![lim; n], why: vec![Why::Unbounded; n], ellipsoid: None })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// x' = a x + b u, s = x (the output y = x).
    fn first_order(a: f64, b: f64) -> Linearised {
        Linearised::from_step(1, 1, vec![vec![(a, 0), (b, 2)]], |x, u, s| {
            x[0] = a * x[0] + b * u;
            s[0] = x[0];
        })
    }

    #[test]
    fn short_prints_like_python_g() {
        assert_eq!(short(2.4e147), "2.4e+147");
        assert_eq!(short(1e150), "1e+150");
        assert_eq!(short(0.5), "0.5");
        assert_eq!(short(1e-7), "1e-07");
        assert_eq!(short(4.4942328371557893e307), "4.49e+307");
        assert_eq!(short(12345.0), "1.23e+04");
    }

    #[test]
    fn reach_is_close_to_the_l1_norm_of_the_impulse_response() {
        for &a in &[0.0, 0.5, -0.9, 0.9999] {
            let sys = first_order(a, 2.0);
            let env = envelope(&sys, 1.0, BALANCE_CAPS[0]).unwrap();
            let exact = 2.0 / (1.0 - f64::abs(a));
            let bound = env.shares[0] * env.v_in;
            assert!(bound >= exact && bound <= 4.0 * exact, "a = {a}: {bound} vs {exact}");
        }
    }

    #[test]
    fn limits_hold_the_state_and_the_output_finite() {
        // A resonant pair in transposed direct form II: from points on the accepted ellipsoid,
        // inputs of the largest size and either sign keep everything finite, and the state they
        // leave is accepted again.
        let (a1, a2) = (-1.99, 0.995);
        let chains = vec![vec![(1.0, 3), (1.0, 0)], vec![(a1, 2), (1.0, 1)], vec![(a2, 2)]];
        let sys = Linearised::from_step(2, 1, chains, |x, u, s| {
            let y = u + x[0];
            x[0] = -a1 * y + x[1];
            x[1] = -a2 * y;
            s[0] = y;
        });
        let lim = linear_limits(&[sys], LINEAR_MAX, "sos").unwrap();
        let m = lim.max().to_vec();
        assert!(m[0] >= STATE_MARGIN * LINEAR_MAX && m[1] >= STATE_MARGIN * LINEAR_MAX);
        let e = lim.ellipsoid.clone().unwrap();
        for k in 0..8 {
            let t = k as f64 * 0.7;
            let d = [t.cos(), t.sin()];
            let (size, _) = e.size(&d);
            let (mut z0, mut z1) = (d[0] * e.radius / size, d[1] * e.radius / size);
            lim.check("state", 0, &[z0, z1]).unwrap();
            for i in 0..100_000 {
                let u = if (i / (45 + 10 * k)) % 2 == 0 { LINEAR_MAX } else { -LINEAR_MAX };
                let y = u + z0;
                z0 = -a1 * y + z1;
                z1 = -a2 * y;
                assert!(y.is_finite() && z0.is_finite() && z1.is_finite(), "{k} {i}");
            }
            lim.check("state", 0, &[z0, z1]).unwrap();
        }
        let err = lim.check("state", 0, &[1e308, 0.0]).unwrap_err();
        assert!(err.to_string().starts_with("state[0]: |value| must be <= "), "{err}");
        // The box's corner is outside the ellipsoid.
        let err = lim.check("state", 5, &[m[0], -m[1]]).unwrap_err();
        assert!(err.to_string().starts_with("state: the values 5..6 are each within their limit"), "{err}");
    }

    /// x' = (u, x0, k x1, x2), s = k x1: a delay line cut nearly in two by a tiny coefficient.
    fn cut_chain(k: f64) -> Linearised {
        Linearised::from_step(4, 1, vec![vec![(k, 1)]], |x, u, s| {
            let y = k * x[1];
            let next = [u, x[0], y, x[2]];
            x.copy_from_slice(&next);
            s[0] = y;
        })
    }

    #[test]
    fn a_chain_cut_nearly_in_two_keeps_input_scale_limits() {
        // Balanced freely, x1 and x2 end up 1e190 apart in scale and every bound through the
        // ellipsoid overflows (the limits were 0); a balancing kept near 1 proves the input scale.
        for systems in [vec![cut_chain(-7.6e-286)], vec![cut_chain(-7.6e-286), cut_chain(0.0)]] {
            let lim = linear_limits(&systems, LINEAR_MAX, "sos").unwrap();
            assert!(lim.max().iter().all(|&l| l.is_finite() && l >= STATE_MARGIN * LINEAR_MAX), "{:?}", lim.max());
            lim.check("state", 0, &[LINEAR_MAX, -LINEAR_MAX, 1.0, 0.0]).unwrap();
        }
    }

    #[test]
    fn limits_are_never_nan() {
        // z0' = 0.6 z0 + z1, z1' = -a z0: a coupling from the subnormal range up. The share of
        // z1 underflowed, the wanted radius was inf, scaled by 0: NaN limits refused every state.
        for a in [1.3e-313, 2.3e-308, 1e-300, 1e-200] {
            let chains = vec![vec![(0.6, 0), (1.0, 1), (1.0, 3)], vec![(a, 0)]];
            let sys = Linearised::from_step(2, 1, chains, |z, u, s| {
                let y = z[0];
                let next = [0.6 * z[0] + z[1] + u, -a * y];
                z.copy_from_slice(&next);
                s[0] = y;
            });
            let lim = linear_limits(&[sys], LINEAR_MAX, "sos").unwrap();
            assert!(lim.max().iter().all(|&l| l.is_finite() && l >= STATE_MARGIN * LINEAR_MAX), "{a}: {:?}", lim.max());
            lim.check("state", 0, &[0.0, 0.0]).unwrap();
            lim.check("state", 0, &[LINEAR_MAX, LINEAR_MAX]).unwrap();
        }
    }

    #[test]
    fn a_gain_too_large_for_the_input_range_is_refused() {
        let sys = first_order(0.5, 1e160);
        let e = linear_limits(&[sys], LINEAR_MAX, "sos").unwrap_err();
        assert!(e.to_string().starts_with("sos: inputs up to 1e+150 can reach"), "{e}");
    }

    #[test]
    fn an_integrator_gets_the_input_scale_limit() {
        let lim = linear_limits(&[first_order(1.0, 1.0)], LINEAR_MAX, "sos").unwrap();
        assert_eq!(lim.max(), &[STATE_MARGIN * LINEAR_MAX]);
        let e = lim.check("state", 3, &[2e156]).unwrap_err();
        assert!(e.to_string().contains("state[3]: |value| must be <= 1e+156 (this filter is not stable"), "{e}");
    }
}
