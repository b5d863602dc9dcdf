//! A transducer model y = L[u] + Gamma[u] (eq. 3 and Fig. 6 of Cruz-Hernandez & Hayward 2001):
//! a linear time-invariant filter L in parallel with a rate-independent Preisach operator Gamma,
//! with optional static nonlinearities around the pair.
//!
//! Order of operations for one sample u:
//!
//! ```text
//! u -> input saturation -> input dead-band -> v
//! v -> L[v] + Gamma[v] -> w
//! w -> output dead-band -> output saturation -> y
//! ```
//!
//! The linear part is given in continuous time as num/den polynomials in s (s in rad/s, highest
//! power first, as scipy), realised in controllable canonical form (the realisation of
//! `scipy.signal.tf2ss`) and discretised at `fs` with nalgebra, either
//! * [`Method::Bilinear`] (Tustin, the default): H_d(z) = H(2 fs (z - 1)/(z + 1)). It keeps the
//!   direct feedthrough of L, so the linear branch adds no delay relative to the instantaneous
//!   Preisach branch, it maps stable to stable, and its frequency response is exactly the
//!   continuous one at the warped frequency 2 fs tan(pi f / fs) (relative error (pi f / fs)^2 / 3);
//! * [`Method::Zoh`] (zero-order hold): exact at the sample instants for an input held constant
//!   between samples (a DAC driving the device), but a strictly proper L then has no feedthrough:
//!   the linear branch lags the hysteretic one by about half a sample.
//!
//! The discrete filter runs in state space (x[k+1] = A x[k] + B v[k], w = C x[k] + D v[k]);
//! its state x is what `state()` returns next to the Preisach memory.

use crate::error::{check_finite, short_float, Error};
use crate::headroom::{linear_limits, short, Linearised, StateLimits, LINEAR_MAX};
use crate::preisach::{Preisach, PreisachState};
use crate::denormal::DenormalGuard;
use crate::streaming::forward_streaming;
use nalgebra::{DMatrix, DVector};

/// Discretisation of the continuous linear part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Tustin's bilinear transform, s = 2 fs (z - 1) / (z + 1), without pre-warping.
    Bilinear,
    /// Zero-order hold on the input (matrix exponential of the augmented system).
    Zoh,
}

impl Method {
    /// `"bilinear"` (also `"tustin"`) or `"zoh"`.
    pub fn parse(name: &str) -> Result<Self, Error> {
        match name {
            "bilinear" | "tustin" => Ok(Method::Bilinear),
            "zoh" => Ok(Method::Zoh),
            other => Err(Error::invalid("method", format!("must be 'bilinear' or 'zoh', got {other:?}"))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Method::Bilinear => "bilinear",
            Method::Zoh => "zoh",
        }
    }
}

/// A discretised single-input single-output LTI filter in state space, with its state.
#[derive(Clone, Debug)]
pub struct Linear {
    n: usize,
    /// n x n, row-major.
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: f64,
    x: Vec<f64>,
    /// Scratch for the state update, so that `process` never allocates.
    scratch: Vec<f64>,
    /// What `set_state` accepts (see [`crate::headroom`]), for inputs up to the bound the
    /// filter was built for.
    limits: StateLimits,
}

/// The fastest pole (rad/s) the zero-order hold takes, relative to fs (Hz). Measured on a slow
/// pole beside fast ones (companion form, fs = 10): the step response stays within 1e-8 of the
/// slow pole's up to 1e8 fs, is 1e-5 off at 1e10 fs, 2e-2 at 1e15 fs and meaningless at 1e20 fs
/// (the bilinear transform stays at rounding level throughout).
pub const ZOH_MAX_POLE_RATIO: f64 = 1e9;

/// Below this 1-norm nalgebra's `exp` is left to itself (its own scaling and squaring).
const EXP_NORM_MAX: f64 = 4294967296.0; // 2^32

/// exp(m), also for a huge norm: nalgebra chooses its squarings from the norms of powers of m up
/// to the tenth, which overflow to inf beyond a norm of about 1e30 (a pole of 1e40 rad/s at
/// fs = 1 Hz), and then squares u64::MAX times: a hang. A matrix beyond [`EXP_NORM_MAX`] is first
/// scaled by 2^-k (exact) to within it and the result squared k times (k <= 1024 for any finite
/// norm), the same identity exp(m) = exp(m / 2^k)^(2^k) nalgebra applies. None for a non-finite
/// matrix.
fn exp_scaled(m: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let norm = (0..m.ncols()).map(|j| m.column(j).iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max);
    if !norm.is_finite() {
        return None;
    }
    if norm <= EXP_NORM_MAX {
        return Some(m.exp());
    }
    let k = (norm / EXP_NORM_MAX).log2().ceil() as i32;
    let mut e = (m * 2f64.powi(-k)).exp();
    for _ in 0..k {
        e = &e * &e;
    }
    Some(e)
}

/// Drop leading (highest-power) zeros; an all-zero polynomial becomes empty.
fn trim_leading_zeros(p: &[f64]) -> &[f64] {
    let first = p.iter().position(|&v| v != 0.0).unwrap_or(p.len());
    &p[first..]
}

impl Linear {
    /// Discretise num(s)/den(s) at `fs` Hz. `num` may be shorter than `den`; a numerator of
    /// higher degree than the denominator (an improper, non-causal L) is refused.
    pub fn new(num: &[f64], den: &[f64], fs: f64, method: Method) -> Result<Self, Error> {
        Self::with_input_bound(num, den, fs, method, LINEAR_MAX)
    }

    /// [`new`](Self::new) for inputs up to `input_max` in magnitude (the plant's stages may
    /// bound or shift them): the state limits follow from it, and a filter whose gain would
    /// overflow on such inputs is refused.
    pub fn with_input_bound(num: &[f64], den: &[f64], fs: f64, method: Method, input_max: f64) -> Result<Self, Error> {
        check_finite("linear num", num)?;
        check_finite("linear den", den)?;
        if !(fs.is_finite() && fs > 0.0) {
            return Err(Error::invalid("fs", format!("must be > 0 and finite, got {fs}")));
        }
        let den = trim_leading_zeros(den);
        if den.is_empty() {
            return Err(Error::invalid("linear den", "must have a non-zero coefficient"));
        }
        let num = trim_leading_zeros(num);
        let n = den.len() - 1;
        if num.len() > den.len() {
            return Err(Error::invalid(
                "linear",
                format!(
                    "improper transfer function: numerator degree {} exceeds denominator degree {n}; \
                     L must be proper (at most as many zeros as poles)",
                    num.len() - 1
                ),
            ));
        }
        let a0 = den[0];
        let den_n: Vec<f64> = den.iter().map(|v| v / a0).collect();
        // Numerator padded to the denominator's length, normalised the same way.
        let mut num_n = vec![0.0; n + 1];
        for (k, v) in num.iter().enumerate() {
            num_n[n + 1 - num.len() + k] = v / a0;
        }
        // Controllable canonical form: the feedthrough is the leading numerator coefficient and
        // the strictly proper remainder num - D den gives C.
        let d_c = num_n[0];
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut b = DVector::<f64>::zeros(n);
        let mut c = DMatrix::<f64>::zeros(1, n);
        if n > 0 {
            for j in 0..n {
                a[(0, j)] = -den_n[j + 1];
                c[(0, j)] = num_n[j + 1] - d_c * den_n[j + 1];
            }
            for i in 1..n {
                a[(i, i - 1)] = 1.0;
            }
            b[0] = 1.0;
        }
        let t = 1.0 / fs;
        let (ad, bd, cd, dd) = match method {
            Method::Bilinear => {
                // With M = I - A T/2: A_d = M^-1 (I + A T/2), B_d = M^-1 B T, C_d = C M^-1,
                // D_d = D + C M^-1 B T/2. Its transfer function is H(2/T (z-1)/(z+1)).
                let eye = DMatrix::<f64>::identity(n, n);
                let m = &eye - &a * (t / 2.0);
                let minv = m.clone().lu().try_inverse().ok_or_else(|| {
                    Error::invalid(
                        "linear",
                        format!("has a pole at s = 2 fs = {} rad/s, where the bilinear transform is singular; use method='zoh'", 2.0 * fs),
                    )
                })?;
                let ad = &minv * (&eye + &a * (t / 2.0));
                let bd = &minv * &b * t;
                let cd = &c * &minv;
                let dd = d_c + (&cd * &b)[(0, 0)] * (t / 2.0);
                (ad, bd, cd, dd)
            }
            Method::Zoh => {
                // max |a_k / a_0|^(1/k) bounds the poles' magnitudes within a factor n (below) and
                // 2 (above): a cheap measure of the fastest pole, without computing the roots.
                let scale = (1..=n).map(|k| den_n[k].abs().powf(1.0 / k as f64)).fold(0.0, f64::max);
                if !scale.is_finite() || scale > ZOH_MAX_POLE_RATIO * fs {
                    return Err(Error::invalid(
                        "linear",
                        format!(
                            "has poles of about {} rad/s, {} times fs; method='zoh' takes poles up to {ZOH_MAX_POLE_RATIO:e} fs \
                             (such a pole decays within 1e-9 of a sample: it means nothing at this fs, and the matrix \
                             exponential loses accuracy): leave it out or use method='bilinear'",
                            short_float(scale),
                            short_float(scale / fs)
                        ),
                    ));
                }
                // exp([[A, B], [0, 0]] T) = [[A_d, B_d], [0, I]].
                let mut aug = DMatrix::<f64>::zeros(n + 1, n + 1);
                for i in 0..n {
                    for j in 0..n {
                        aug[(i, j)] = a[(i, j)] * t;
                    }
                    aug[(i, n)] = b[i] * t;
                }
                let e = exp_scaled(aug).ok_or_else(|| {
                    Error::invalid("linear", "discretisation overflowed (poles too fast for fs?)")
                })?;
                let ad = e.view((0, 0), (n, n)).into_owned();
                let bd = e.view((0, n), (n, 1)).column(0).into_owned();
                (ad, bd, c.clone(), d_c)
            }
        };
        let mut av = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                av.push(ad[(i, j)]);
            }
        }
        let mut lin = Linear {
            n,
            a: av,
            b: bd.iter().copied().collect(),
            c: cd.iter().copied().collect(),
            d: dd,
            x: vec![0.0; n],
            scratch: vec![0.0; n],
            limits: StateLimits::inputs(0, 0.0),
        };
        let all_finite = lin.a.iter().chain(&lin.b).chain(&lin.c).all(|v| v.is_finite()) && lin.d.is_finite();
        if !all_finite {
            return Err(Error::invalid("linear", "discretisation overflowed (poles too fast for fs?)"));
        }
        lin.limits = lin.state_space_limits(input_max)?;
        Ok(lin)
    }

    /// The limits of the state space x' = A x + B v, w = C x + D v for inputs up to `u`; its
    /// multiply-add chains are the rows of [A B] and [C D].
    fn state_space_limits(&self, u: f64) -> Result<StateLimits, Error> {
        let n = self.n;
        // Operands: the states 0..n, the output n, the input n + 1.
        let mut chains: Vec<Vec<(f64, usize)>> =
            (0..n).map(|i| (0..n).map(|j| (self.a[i * n + j], j)).chain([(self.b[i], n + 1)]).collect()).collect();
        chains.push((0..n).map(|i| (self.c[i], i)).chain([(self.d, n + 1)]).collect());
        let sys = Linearised {
            a: DMatrix::from_row_slice(n, n, &self.a),
            b: DVector::from_column_slice(&self.b),
            e: DMatrix::from_row_slice(1, n, &self.c),
            f: DVector::from_element(1, self.d),
            chains,
        };
        linear_limits(&[sys], u, "linear")
    }

    /// The largest |value| `set_state` accepts for each state variable.
    pub fn state_limits(&self) -> &[f64] {
        self.limits.max()
    }

    /// `set_state`'s checks without the change.
    pub fn check_state(&self, x: &[f64]) -> Result<(), Error> {
        if x.len() != self.n {
            return Err(Error::shape("state linear", format!("({},)", self.n), format!("({},)", x.len())));
        }
        check_finite("state linear", x)?;
        self.limits.check("state linear", 0, x)
    }

    /// Order of the filter (number of states).
    pub fn order(&self) -> usize {
        self.n
    }

    /// The discrete matrices (A row-major n*n, B, C, D).
    pub fn matrices(&self) -> (&[f64], &[f64], &[f64], f64) {
        (&self.a, &self.b, &self.c, self.d)
    }

    /// One sample. Orders up to 4 run through a fixed-size kernel (bounds checks and the
    /// state copy vanish at compile time); higher orders use the general loop.
    #[inline]
    pub fn process(&mut self, v: f64) -> f64 {
        match self.n {
            0 => self.d * v,
            1 => self.step_fixed::<1>(v),
            2 => self.step_fixed::<2>(v),
            3 => self.step_fixed::<3>(v),
            4 => self.step_fixed::<4>(v),
            _ => self.step_general(v),
        }
    }

    #[inline(always)]
    fn step_fixed<const N: usize>(&mut self, v: f64) -> f64 {
        let a = &self.a[..N * N];
        let b = &self.b[..N];
        let c = &self.c[..N];
        let x = &mut self.x[..N];
        let mut w = self.d * v;
        for i in 0..N {
            w += c[i] * x[i];
        }
        let mut xn = [0.0; N];
        for i in 0..N {
            let mut acc = b[i] * v;
            for j in 0..N {
                acc += a[i * N + j] * x[j];
            }
            xn[i] = acc;
        }
        x.copy_from_slice(&xn);
        w
    }

    /// `w[k] += L[v][k]` over a block; the order is dispatched once per block and the state
    /// stays in registers (same arithmetic, so the same result as `process` per sample).
    pub fn accumulate(&mut self, v: &[f64], w: &mut [f64]) {
        match self.n {
            0 => w.iter_mut().zip(v).for_each(|(wi, &vi)| *wi += self.d * vi),
            1 => self.accumulate_fixed::<1>(v, w),
            2 => self.accumulate_fixed::<2>(v, w),
            3 => self.accumulate_fixed::<3>(v, w),
            4 => self.accumulate_fixed::<4>(v, w),
            _ => w.iter_mut().zip(v).for_each(|(wi, &vi)| *wi += self.step_general(vi)),
        }
    }

    fn accumulate_fixed<const N: usize>(&mut self, v: &[f64], w: &mut [f64]) {
        let mut a = [[0.0; N]; N];
        for (i, row) in a.iter_mut().enumerate() {
            row.copy_from_slice(&self.a[i * N..(i + 1) * N]);
        }
        let mut b = [0.0; N];
        b.copy_from_slice(&self.b[..N]);
        let mut c = [0.0; N];
        c.copy_from_slice(&self.c[..N]);
        let mut x = [0.0; N];
        x.copy_from_slice(&self.x[..N]);
        let d = self.d;
        for (wi, &vi) in w.iter_mut().zip(v) {
            let mut y = d * vi;
            for i in 0..N {
                y += c[i] * x[i];
            }
            let mut xn = [0.0; N];
            for i in 0..N {
                let mut acc = b[i] * vi;
                for j in 0..N {
                    acc += a[i][j] * x[j];
                }
                xn[i] = acc;
            }
            x = xn;
            *wi += y;
        }
        self.x[..N].copy_from_slice(&x);
    }

    fn step_general(&mut self, v: f64) -> f64 {
        let n = self.n;
        let mut w = self.d * v;
        for (ci, xi) in self.c.iter().zip(&self.x) {
            w += ci * xi;
        }
        for (i, row) in self.a.chunks_exact(n).enumerate() {
            let mut acc = self.b[i] * v;
            for (aij, xj) in row.iter().zip(&self.x) {
                acc += aij * xj;
            }
            self.scratch[i] = acc;
        }
        std::mem::swap(&mut self.x, &mut self.scratch);
        w
    }

    pub fn reset(&mut self) {
        self.x.iter_mut().for_each(|v| *v = 0.0);
    }

    pub fn state(&self) -> &[f64] {
        &self.x
    }

    pub fn set_state(&mut self, x: &[f64]) -> Result<(), Error> {
        self.check_state(x)?;
        self.x.copy_from_slice(x);
        Ok(())
    }
}

/// A static stage: clip to [lo, hi] (saturation) or remove [lo, hi] (dead-band).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    fn new(arg: &'static str, lo: f64, hi: f64, strict: bool) -> Result<Self, Error> {
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(Error::invalid(arg, format!("bounds must be finite, got ({lo}, {hi})")));
        }
        if lo.abs() > LINEAR_MAX || hi.abs() > LINEAR_MAX {
            // A dead-band shifts its input by a bound and the linear part takes the result: with
            // bounds within the inputs' range neither can overflow.
            return Err(Error::invalid(
                arg,
                format!(
                    "bounds must lie within +-{} (the largest input of a linear part), got ({}, {})",
                    short(LINEAR_MAX),
                    short(lo),
                    short(hi)
                ),
            ));
        }
        if lo > hi || (strict && lo == hi) {
            let rel = if strict { "<" } else { "<=" };
            return Err(Error::invalid(arg, format!("needs lo {rel} hi, got ({lo}, {hi})")));
        }
        Ok(Interval { lo, hi })
    }

    /// Saturation: the value clipped to [lo, hi].
    #[inline]
    fn clip(&self, v: f64) -> f64 {
        v.max(self.lo).min(self.hi)
    }

    /// Dead-band: 0 inside [lo, hi], otherwise the distance past the nearer edge (continuous,
    /// unit slope outside).
    #[inline]
    fn dead(&self, v: f64) -> f64 {
        if v > self.hi {
            v - self.hi
        } else if v < self.lo {
            v - self.lo
        } else {
            0.0
        }
    }
}

/// The optional static stages around the two branches; `None` means the stage is absent.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stages {
    pub input_saturation: Option<(f64, f64)>,
    pub input_deadband: Option<(f64, f64)>,
    pub output_deadband: Option<(f64, f64)>,
    pub output_saturation: Option<(f64, f64)>,
}

/// A full copy of a plant's memory: the linear state and the Preisach memory.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantState {
    pub linear: Vec<f64>,
    pub hysteresis: Option<PreisachState>,
}

/// y = L[u] + Gamma[u] with saturation and dead-band (see the module docs for the order).
#[derive(Clone, Debug)]
pub struct Plant {
    fs: f64,
    method: Method,
    linear: Option<Linear>,
    hysteresis: Option<Preisach>,
    /// The operator as it was handed in: `reset()` returns to this memory.
    hysteresis_initial: Option<PreisachState>,
    in_sat: Option<Interval>,
    in_db: Option<Interval>,
    out_db: Option<Interval>,
    out_sat: Option<Interval>,
}

impl Plant {
    /// `linear` is `(num, den)` in s (rad/s), highest power first; at least one of `linear` and
    /// `hysteresis` must be given. The operator's current memory becomes the plant's initial
    /// hysteresis state (what `reset()` returns to).
    pub fn new(
        fs: f64,
        hysteresis: Option<Preisach>,
        linear: Option<(&[f64], &[f64])>,
        method: Method,
        stages: Stages,
    ) -> Result<Self, Error> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(Error::invalid("fs", format!("must be > 0 and finite, got {fs}")));
        }
        if hysteresis.is_none() && linear.is_none() {
            return Err(Error::invalid(
                "hysteresis",
                "a plant needs a linear part, a hysteresis operator or both (both are None)",
            ));
        }
        let iv = |arg, v: Option<(f64, f64)>, strict| v.map(|(lo, hi)| Interval::new(arg, lo, hi, strict)).transpose();
        let in_sat = iv("input_saturation", stages.input_saturation, true)?;
        let in_db = iv("input_deadband", stages.input_deadband, false)?;
        let out_db = iv("output_deadband", stages.output_deadband, false)?;
        let out_sat = iv("output_saturation", stages.output_saturation, true)?;
        // What reaches the linear part: the input (up to LINEAR_MAX, see `input_limit`) or the
        // saturation's bounds, shifted by at most the dead-band's larger bound.
        let reach = |i: &Option<Interval>| i.map_or(0.0, |i| i.lo.abs().max(i.hi.abs()));
        let v_max = in_sat.map_or(LINEAR_MAX, |s| reach(&Some(s))) + reach(&in_db);
        let linear = match linear {
            Some((num, den)) => Some(Linear::with_input_bound(num, den, fs, method, v_max)?),
            None => None,
        };
        let mut hysteresis = hysteresis;
        let hysteresis_initial = hysteresis.as_ref().map(|h| h.state());
        if let (Some(h), Some(s0)) = (&mut hysteresis, &hysteresis_initial) {
            // The operator's memory was built outside the guard: rebuilt under it, as `reset` and
            // `set_state` rebuild it, so that every path starts from the same numbers.
            let _guard = DenormalGuard::new();
            h.set_state(s0).map_err(|e| {
                Error::invalid("hysteresis", format!("its memory is not one the plant can restore under flush-to-zero ({e})"))
            })?;
        }
        Ok(Plant { fs, method, linear, hysteresis, hysteresis_initial, in_sat, in_db, out_db, out_sat })
    }

    pub fn fs(&self) -> f64 {
        self.fs
    }

    pub fn method(&self) -> Method {
        self.method
    }

    /// The largest input magnitude `process` may be given: [`LINEAR_MAX`] when a linear part
    /// takes it unbounded (a larger one could overflow its state), any finite value otherwise (an
    /// input saturation bounds what the linear part sees; the Preisach operator clamps).
    pub fn input_limit(&self) -> f64 {
        if self.linear.is_some() && self.in_sat.is_none() {
            LINEAR_MAX
        } else {
            f64::INFINITY
        }
    }

    pub fn linear(&self) -> Option<&Linear> {
        self.linear.as_ref()
    }

    pub fn hysteresis(&self) -> Option<&Preisach> {
        self.hysteresis.as_ref()
    }

    /// One sample (never fails, never allocates), under the same floating-point mode as a block
    /// (see [`DenormalGuard`]: a decaying linear state never takes the slow subnormal path).
    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let guard = DenormalGuard::new();
        self.process_within(&guard, u)
    }

    /// One sample inside a [`DenormalGuard`] the caller holds (a loop over several processors
    /// sets the mode once): the arithmetic of `process`, without setting the mode again.
    #[inline]
    pub fn process_within(&mut self, _held: &DenormalGuard, u: f64) -> f64 {
        let mut v = u;
        if let Some(s) = &self.in_sat {
            v = s.clip(v);
        }
        if let Some(d) = &self.in_db {
            v = d.dead(v);
        }
        let mut w = 0.0;
        if let Some(l) = &mut self.linear {
            w += l.process(v);
        }
        if let Some(h) = &mut self.hysteresis {
            w += h.process(v);
        }
        if let Some(d) = &self.out_db {
            w = d.dead(w);
        }
        if let Some(s) = &self.out_sat {
            w = s.clip(w);
        }
        w
    }

    /// A block; `y.len()` must equal `u.len()` (the shorter length is processed otherwise).
    /// Same result as `process` sample by sample. Runs in stack chunks so that the Preisach
    /// operator gets whole blocks (its block loop keeps the top of its memory in registers),
    /// without allocating.
    pub fn process_block(&mut self, u: &[f64], y: &mut [f64]) {
        let _guard = DenormalGuard::new();
        const CHUNK: usize = 256;
        let n = u.len().min(y.len());
        let mut v = [0.0f64; CHUNK];
        let mut start = 0;
        while start < n {
            let m = CHUNK.min(n - start);
            let (uc, yc) = (&u[start..start + m], &mut y[start..start + m]);
            for (vi, &ui) in v[..m].iter_mut().zip(uc) {
                let mut x = ui;
                if let Some(s) = &self.in_sat {
                    x = s.clip(x);
                }
                if let Some(d) = &self.in_db {
                    x = d.dead(x);
                }
                *vi = x;
            }
            match &mut self.hysteresis {
                Some(h) => h.process_block(&v[..m], yc),
                None => yc.iter_mut().for_each(|w| *w = 0.0),
            }
            if let Some(l) = &mut self.linear {
                l.accumulate(&v[..m], yc);
            }
            if self.out_db.is_some() || self.out_sat.is_some() {
                for w in yc.iter_mut() {
                    if let Some(d) = &self.out_db {
                        *w = d.dead(*w);
                    }
                    if let Some(s) = &self.out_sat {
                        *w = s.clip(*w);
                    }
                }
            }
            start += m;
        }
    }

    /// Back to the initial state: linear state zero, Preisach memory as handed in. Like
    /// `process`, under the [`DenormalGuard`] (the memory's outputs are recomputed).
    pub fn reset(&mut self) {
        let _guard = DenormalGuard::new();
        if let Some(l) = &mut self.linear {
            l.reset();
        }
        if let (Some(h), Some(s0)) = (&mut self.hysteresis, &self.hysteresis_initial) {
            // The initial state came from this very operator, so it is always accepted.
            let _ = h.set_state(s0);
        }
    }

    pub fn state(&self) -> PlantState {
        PlantState {
            linear: self.linear.as_ref().map(|l| l.state().to_vec()).unwrap_or_default(),
            hysteresis: self.hysteresis.as_ref().map(|h| h.state()),
        }
    }

    /// Restore a state taken from a plant of the same structure. Everything is checked before
    /// anything changes, so a refused state leaves the plant as it was.
    /// Checked and replayed under the [`DenormalGuard`] as `process` runs, so that a state
    /// `process` left is taken and continues bit for bit (a turning point the guarded arithmetic
    /// clamped next to a subnormal bound, outputs of weights whose products underflow).
    pub fn set_state(&mut self, s: &PlantState) -> Result<(), Error> {
        let _guard = DenormalGuard::new();
        let n = self.linear.as_ref().map_or(0, |l| l.order());
        if s.linear.len() != n {
            return Err(Error::shape("state linear", format!("({n},)"), format!("({},)", s.linear.len())));
        }
        check_finite("state linear", &s.linear)?;
        if let Some(l) = &self.linear {
            l.check_state(&s.linear)?;
        }
        match (&mut self.hysteresis, &s.hysteresis) {
            (Some(h), Some(hs)) => {
                // Validate on a copy first: a Preisach set_state that failed half-way must not
                // leave this plant altered.
                let mut trial = h.clone();
                trial.set_state(hs)?;
                *h = trial;
            }
            (None, None) => {}
            (Some(_), None) => return Err(Error::invalid("state", "has no hysteresis memory but this plant has a Preisach operator")),
            (None, Some(_)) => return Err(Error::invalid("state", "has a hysteresis memory but this plant has no Preisach operator")),
        }
        if let Some(l) = &mut self.linear {
            l.set_state(&s.linear)?;
        }
        Ok(())
    }
}

forward_streaming!(Plant, PlantState);

#[cfg(test)]
mod tests {
    use super::*;

    fn relays() -> Preisach {
        Preisach::from_relays(&[0.5, 0.2, -0.1], &[-0.5, 0.0, -0.3], &[1.0, 0.5, 0.25]).unwrap()
    }

    #[test]
    fn first_order_bilinear_matches_hand_formula() {
        // H(s) = 1/(s + 1) at fs = 10: Tustin gives b = T/(2+T) (1 + z^-1), a1 = (T-2)/(T+2).
        let t = 0.1;
        let mut l = Linear::new(&[1.0], &[1.0, 1.0], 10.0, Method::Bilinear).unwrap();
        let (b0, a1) = (t / (2.0 + t), (t - 2.0) / (t + 2.0));
        let u = [1.0, 0.0, -2.0, 3.0, 0.5, 0.5, 0.5];
        let (mut um1, mut ym1) = (0.0, 0.0);
        for &x in &u {
            let yref = b0 * (x + um1) - a1 * ym1;
            let y = l.process(x);
            assert!((y - yref).abs() < 1e-14, "{y} vs {yref}");
            um1 = x;
            ym1 = yref;
        }
    }

    #[test]
    fn first_order_zoh_matches_hand_formula() {
        // H(s) = 1/(s + 1), ZOH: y[k+1] = e^-T y[k] + (1 - e^-T) u[k].
        let t: f64 = 0.1;
        let mut l = Linear::new(&[1.0], &[1.0, 1.0], 1.0 / t, Method::Zoh).unwrap();
        let p = (-t).exp();
        let mut yref = 0.0;
        for &x in &[1.0, 0.0, -2.0, 3.0, 0.5] {
            let y = l.process(x);
            assert!((y - yref).abs() < 1e-14);
            yref = p * yref + (1.0 - p) * x;
        }
    }

    #[test]
    fn zoh_of_a_pole_far_beyond_nyquist_is_refused_never_a_hang() {
        // H(s) = 1/(s + p) at fs = 1: A_d = e^-p = 0, B_d = (1 - e^-p)/p = 1/p up to the limit;
        // poles from 1e35 to 1e60 took nalgebra's exp into 2^64 squarings (a hang, issue 17).
        for p in [1e3, 1e9] {
            let l = Linear::new(&[1.0], &[1.0, p], 1.0, Method::Zoh).unwrap();
            let (a, b, _, _) = l.matrices();
            assert_eq!(a, &[0.0][..], "pole {p}");
            assert!((b[0] - 1.0 / p).abs() <= 1e-14 / p, "pole {p}: B_d = {}", b[0]);
        }
        for p in [2e9, 1e35, 1e40, 1e60, 1e300, -1e40] {
            let e = Linear::new(&[1.0], &[1.0, p], 1.0, Method::Zoh).unwrap_err().to_string();
            assert!(e.starts_with("linear: has poles of about ") && e.contains("method='bilinear'"), "{e}");
        }
        assert!(Linear::new(&[1.0], &[1.0, 1e40], 1.0, Method::Bilinear).is_ok());
    }

    #[test]
    fn zoh_of_a_huge_companion_norm_is_scaled() {
        // A pole at 100 rad/s beside three at 5e10..6e10 rad/s (6e7 fs, within the limit) at
        // fs = 1e3: the companion matrix times T has a 1-norm of 2e31, where nalgebra's exp alone
        // squares forever. The step response is the slow pole's zero-order hold, 1 - e^(-0.1 k),
        // one sample late (the fast poles lag by 1e-11 s).
        let p: [f64; 4] = [1e2, 5e10, 5.5e10, 6e10];
        let mut den = vec![1.0];
        for r in p {
            let mut next = den.clone();
            next.push(0.0);
            for (i, c) in den.iter().enumerate() {
                next[i + 1] += r * c;
            }
            den = next;
        }
        let mut l = Linear::new(&[p.iter().product::<f64>()], &den, 1e3, Method::Zoh).unwrap();
        for k in 0..6 {
            let want = 1.0 - (-0.1 * k as f64).exp();
            let y = l.process(1.0);
            assert!((y - want).abs() < 1e-6, "sample {k}: {y} vs {want}");
        }
    }

    #[test]
    fn general_and_fixed_kernels_agree() {
        // Order 6 runs the general loop; the same filter as two order-3 halves in cascade runs
        // the fixed one. Both must give the product's response.
        let (n1, d1) = ([1.0, 2.0], [1.0, 3.0, 5.0, 2.0]);
        let (n2, d2) = ([0.5, 0.0, 4.0], [1.0, 1.5, 7.0, 3.0]);
        let conv = |p: &[f64], q: &[f64]| {
            let mut r = vec![0.0; p.len() + q.len() - 1];
            for (i, a) in p.iter().enumerate() {
                for (j, b) in q.iter().enumerate() {
                    r[i + j] += a * b;
                }
            }
            r
        };
        let (n, d) = (conv(&n1, &n2), conv(&d1, &d2));
        // Bilinear commutes with the product (ZOH does not), so the cascade is an exact oracle.
        {
            let m = Method::Bilinear;
            let mut big = Linear::new(&n, &d, 100.0, m).unwrap();
            let mut h1 = Linear::new(&n1, &d1, 100.0, m).unwrap();
            let mut h2 = Linear::new(&n2, &d2, 100.0, m).unwrap();
            assert_eq!(big.order(), 6);
            for k in 0..300 {
                let x = ((k * 7919) % 13) as f64 - 6.0;
                let y = big.process(x);
                let yr = h2.process(h1.process(x));
                assert!((y - yr).abs() < 1e-10 * (1.0 + yr.abs()), "{k}: {y} vs {yr}");
            }
        }
    }

    #[test]
    fn pure_gain_and_improper() {
        let mut l = Linear::new(&[2.5], &[1.0], 100.0, Method::Bilinear).unwrap();
        assert_eq!(l.order(), 0);
        assert_eq!(l.process(2.0), 5.0);
        let e = Linear::new(&[1.0, 0.0], &[1.0], 100.0, Method::Bilinear).unwrap_err();
        assert!(e.to_string().contains("improper"), "{e}");
        // Leading zeros in the numerator do not make it improper.
        assert!(Linear::new(&[0.0, 0.0, 1.0], &[1.0, 1.0], 100.0, Method::Zoh).is_ok());
        assert!(Linear::new(&[1.0], &[0.0], 100.0, Method::Zoh).is_err());
    }

    #[test]
    fn stages_in_documented_order() {
        let stages = Stages {
            input_saturation: Some((-1.0, 2.0)),
            input_deadband: Some((-0.5, 0.5)),
            output_deadband: Some((-0.25, 0.25)),
            output_saturation: Some((-0.6, 0.6)),
        };
        let mut p = Plant::new(1.0, None, Some((&[1.0], &[1.0])), Method::Bilinear, stages).unwrap();
        // 3 -> 2 (sat) -> 1.5 (dead) -> 1.5 (gain) -> 1.25 (out dead) -> 0.6 (out sat)
        assert_eq!(p.process(3.0), 0.6);
        // 0.8 -> 0.8 -> 0.3 -> 0.3 -> 0.05 -> 0.05
        assert!((p.process(0.8) - 0.05).abs() < 1e-15);
        // -5 -> -1 -> -0.5 -> -0.5 -> -0.25 -> -0.25
        assert_eq!(p.process(-5.0), -0.25);
        assert_eq!(p.process(0.4), 0.0);
    }

    #[test]
    fn parallel_sum_and_state_round_trip() {
        let num = [1.0, 3.0];
        let den = [1.0, 2.0, 5.0];
        let mut p = Plant::new(50.0, Some(relays()), Some((&num, &den)), Method::Bilinear, Stages::default()).unwrap();
        let mut l = Linear::new(&num, &den, 50.0, Method::Bilinear).unwrap();
        let mut h = relays();
        let u: Vec<f64> = (0..200).map(|k| (k as f64 * 0.37).sin() * 0.8).collect();
        let mut s_mid = None;
        let mut tail = Vec::new();
        for (k, &x) in u.iter().enumerate() {
            if k == 100 {
                s_mid = Some(p.state());
            }
            let y = p.process(x);
            assert!((y - (l.process(x) + h.process(x))).abs() < 1e-13);
            if k >= 100 {
                tail.push(y);
            }
        }
        p.set_state(s_mid.as_ref().unwrap()).unwrap();
        for (k, &x) in u[100..].iter().enumerate() {
            assert_eq!(p.process(x), tail[k]);
        }
        p.reset();
        let mut fresh = Plant::new(50.0, Some(relays()), Some((&num, &den)), Method::Bilinear, Stages::default()).unwrap();
        for &x in &u {
            assert_eq!(p.process(x), fresh.process(x));
        }
    }

    #[test]
    fn block_equals_per_sample() {
        let stages = Stages {
            input_saturation: Some((-0.9, 0.8)),
            input_deadband: Some((-0.05, 0.1)),
            output_deadband: Some((-0.1, 0.1)),
            output_saturation: Some((-1.5, 1.2)),
        };
        let make = || Plant::new(30.0, Some(relays()), Some((&[1.0, 2.0][..], &[1.0, 3.0, 9.0][..])), Method::Bilinear, stages).unwrap();
        let u: Vec<f64> = (0..1000).map(|k| ((k as f64) * 0.05).sin() * 1.2 + ((k * 31 % 17) as f64 - 8.0) * 0.02).collect();
        let (mut a, mut b) = (make(), make());
        let mut yb = vec![0.0; u.len()];
        // Uneven blocks straddling the internal chunk size.
        let mut s = 0;
        for len in [1, 300, 255, 257, 187] {
            b.process_block(&u[s..s + len], &mut yb[s..s + len]);
            s += len;
        }
        for (k, &x) in u.iter().enumerate() {
            assert_eq!(a.process(x), yb[k], "sample {k}");
        }
        // Linear only and hysteresis only.
        let mut p = Plant::new(30.0, None, Some((&[1.0][..], &[1.0, 1.0][..])), Method::Zoh, Stages::default()).unwrap();
        let mut q = p.clone();
        q.process_block(&u, &mut yb);
        for (k, &x) in u.iter().enumerate() {
            assert_eq!(p.process(x), yb[k]);
        }
        let mut p = Plant::new(30.0, Some(relays()), None, Method::Zoh, Stages::default()).unwrap();
        let mut q = p.clone();
        q.process_block(&u, &mut yb);
        for (k, &x) in u.iter().enumerate() {
            assert_eq!(p.process(x), yb[k]);
        }
    }

    #[test]
    fn refused_state_leaves_plant_untouched() {
        let mut p = Plant::new(10.0, Some(relays()), Some((&[1.0], &[1.0, 1.0])), Method::Zoh, Stages::default()).unwrap();
        p.process(0.7);
        let before = p.state();
        let bad = PlantState { linear: vec![f64::NAN], hysteresis: before.hysteresis.clone() };
        assert!(p.set_state(&bad).is_err());
        let bad = PlantState { linear: vec![0.0, 0.0], hysteresis: before.hysteresis.clone() };
        assert!(p.set_state(&bad).is_err());
        let bad = PlantState { linear: vec![0.0], hysteresis: None };
        assert!(p.set_state(&bad).is_err());
        assert_eq!(p.state(), before);
    }

    #[test]
    fn huge_linear_states_and_inputs_are_bounded() {
        let mut p = Plant::new(100.0, Some(relays()), Some((&[1.0, 2.0], &[0.01, 0.3, 1.0])), Method::Bilinear, Stages::default())
            .unwrap();
        assert_eq!(p.input_limit(), LINEAR_MAX);
        p.process(0.4);
        let before = p.state();
        let mut bad = before.clone();
        bad.linear[1] = 1e308;
        let e = p.set_state(&bad).unwrap_err();
        assert!(e.to_string().starts_with("state linear[1]: |value| must be <= "), "{e}");
        assert_eq!(p.state(), before);
        // The box's corner pulled in until it is accepted (the values also count together), then
        // the largest inputs: finite.
        let lim = p.linear().unwrap().state_limits().to_vec();
        let mut c = 1.0;
        let accepted = loop {
            let ok = PlantState { linear: vec![c * lim[0], -c * lim[1]], hysteresis: before.hysteresis.clone() };
            if p.set_state(&ok).is_ok() || c < 1e-6 {
                break c >= 1e-6;
            }
            c *= 0.8;
        };
        assert!(accepted);
        for i in 0..20_000 {
            assert!(p.process(if (i / 13) % 2 == 0 { LINEAR_MAX } else { -LINEAR_MAX }).is_finite());
        }
        // Saturated: any finite input; stage bounds beyond the input range are refused.
        let st = Stages { input_saturation: Some((-1.0, 1.0)), ..Stages::default() };
        let q = Plant::new(100.0, None, Some((&[1.0], &[0.01, 1.0])), Method::Bilinear, st).unwrap();
        assert_eq!(q.input_limit(), f64::INFINITY);
        let st = Stages { output_deadband: Some((-1e200, 1e200)), ..Stages::default() };
        let e = Plant::new(100.0, Some(relays()), None, Method::Bilinear, st).unwrap_err();
        assert!(e.to_string().starts_with("output_deadband: bounds must lie within"), "{e}");
    }

    #[test]
    fn constructor_errors_name_the_argument() {
        let e = Plant::new(10.0, None, None, Method::Zoh, Stages::default()).unwrap_err();
        assert!(e.to_string().starts_with("hysteresis"));
        let st = Stages { output_saturation: Some((1.0, -1.0)), ..Stages::default() };
        let e = Plant::new(10.0, Some(relays()), None, Method::Zoh, st).unwrap_err();
        assert!(e.to_string().starts_with("output_saturation"), "{e}");
        let e = Plant::new(-1.0, Some(relays()), None, Method::Zoh, Stages::default()).unwrap_err();
        assert!(e.to_string().starts_with("fs"));
        assert!(Method::parse("euler").is_err());
    }
}
