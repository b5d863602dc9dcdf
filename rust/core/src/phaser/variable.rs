//! The variable phaser: the estimator, the interpolated coefficients and the cascade, sample
//! by sample; the block paths choose a kernel (wavefront.rs, avx2.rs) by order and CPU.

#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
use super::avx2::{self, run_fma};
use super::table::{Interp, VariableTable};
use super::wavefront::{run_generic, Df1, Df2, Form, Tdf2};
use crate::denormal::{flush, DenormalGuard, CHUNK};
use crate::error::Error;
use crate::estimator::{Estimator, EstimatorState, Plain};
use crate::headroom::{linear_limits, Linearised, StateLimits, LINEAR_MAX};
use crate::streaming::forward_streaming;

/// Section structure of the variable cascade. Direct form I is the default: its memory is past
/// inputs and outputs, which mean the same thing whatever the coefficients, so a coefficient
/// change causes no jump of its own (docs/filters.md has the measurement).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Structure {
    DirectForm1,
    TransposedDirectForm2,
    /// Direct form II (canonical): closest to the quasi-static output when the coefficients
    /// sweep fast (instantaneous estimator), but not transient-free on a held steady state.
    DirectForm2,
}

/// The memory of a variable phaser: the estimator and, per section, (x1, x2, y1, y2) in direct
/// form I, (z0, z1, 0, 0) in transposed direct form II or (w1, w2, 0, 0) in direct form II.
#[derive(Clone, Debug, PartialEq)]
pub struct VariableState {
    pub estimator: EstimatorState,
    pub sections: Vec<[f64; 4]>,
}

impl VariableState {
    /// Flat layout: 5 estimator values, then 4 per section.
    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = self.estimator.to_array().to_vec();
        v.extend(self.sections.iter().flatten());
        v
    }
}

/// A variable phaser: every sample, estimate the input amplitude, interpolate the section
/// coefficients at that amplitude (clamped to the designed range) and filter the sample.
#[derive(Clone, Debug)]
pub struct VariablePhaser {
    pub(super) table: VariableTable,
    pub(super) structure: Structure,
    pub(super) estimator: Estimator,
    pub(super) sections: Vec<[f64; 4]>,
    /// What `set_state` accepts for the section values (flat, 4 per section; see
    /// [`crate::headroom`]): the largest over the coefficient sets the schedule can take.
    limits: StateLimits,
    // Scratch, not state: the current coefficients.
    pub(super) cur: Vec<[f64; 5]>,
    // The CPU has FMA and AVX2: the block kernels use the fused build (avx2.rs).
    #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
    pub(super) fma: bool,
}

impl VariablePhaser {
    /// Refuses (naming `sos_table`) designs whose gain would overflow on inputs up to
    /// [`LINEAR_MAX`].
    pub fn new(table: VariableTable, estimator: Estimator, structure: Structure) -> Result<Self, Error> {
        let n = table.n_sections();
        let limits = section_limits(&table, structure)?;
        #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
        let fma = avx2::available();
        Ok(VariablePhaser {
            table,
            structure,
            estimator,
            sections: vec![[0.0; 4]; n],
            limits,
            cur: vec![[0.0; 5]; n],
            #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
            fma,
        })
    }

    /// The largest |value| `set_state` accepts for each section value (4 per section, after the
    /// 5 estimator values of the flat state); 0 for the values a structure does not use.
    pub fn state_limits(&self) -> &[f64] {
        self.limits.max()
    }

    pub fn table(&self) -> &VariableTable {
        &self.table
    }

    pub fn structure(&self) -> Structure {
        self.structure
    }

    /// The current amplitude estimate (not clamped).
    pub fn amplitude(&self) -> f64 {
        self.estimator.amplitude()
    }

    /// One sample, under the same floating-point mode as a block (see [`DenormalGuard`]).
    #[inline]
    pub fn process(&mut self, u: f64) -> f64 {
        let guard = DenormalGuard::new();
        self.process_within(&guard, u)
    }

    /// One sample inside a [`DenormalGuard`] the caller holds (a loop over several processors
    /// sets the mode once): the arithmetic of `process`, without setting the mode again.
    #[inline]
    pub fn process_within(&mut self, _held: &DenormalGuard, u: f64) -> f64 {
        let a = self.estimator.update(u);
        self.table.eval(a, &mut self.cur);
        match self.structure {
            Structure::DirectForm1 => df1_step(&self.cur, &mut self.sections, u),
            Structure::TransposedDirectForm2 => tdf2_step(&self.cur, &mut self.sections, u),
            Structure::DirectForm2 => df2_step(&self.cur, &mut self.sections, u),
        }
    }

    pub fn process_block(&mut self, x: &[f64], y: &mut [f64]) {
        let _guard = DenormalGuard::new();
        match self.structure {
            Structure::DirectForm1 => self.run_form::<Df1>(x, y),
            Structure::TransposedDirectForm2 => self.run_form::<Tdf2>(x, y),
            Structure::DirectForm2 => self.run_form::<Df2>(x, y),
        }
    }

    /// The order is fixed at compile time for the common cases (coefficients and states in
    /// registers, the interpolation vectorised), each built twice: with and without FMA.
    fn run_form<F: Form + FormFma>(&mut self, x: &[f64], y: &mut [f64]) {
        match self.table.n_sections() {
            1 => self.run::<1, F>(x, y),
            2 => self.run::<2, F>(x, y),
            3 => self.run::<3, F>(x, y),
            4 => self.run::<4, F>(x, y),
            5 => self.run::<5, F>(x, y),
            6 => self.run::<6, F>(x, y),
            _ => self.run_any(x, y),
        }
    }

    fn run_any(&mut self, x: &[f64], y: &mut [f64]) {
        let mut amp = [0.0; CHUNK];
        for (xc, yc) in x.chunks(CHUNK).zip(y.chunks_mut(CHUNK)) {
            let a = &mut amp[..xc.len()];
            self.estimator.update_block(xc, a);
            for ((xi, ai), yi) in xc.iter().zip(a.iter()).zip(yc.iter_mut()) {
                self.table.eval(*ai, &mut self.cur);
                *yi = match self.structure {
                    Structure::DirectForm1 => df1_step(&self.cur, &mut self.sections, *xi),
                    Structure::TransposedDirectForm2 => tdf2_step(&self.cur, &mut self.sections, *xi),
                    Structure::DirectForm2 => df2_step(&self.cur, &mut self.sections, *xi),
                };
            }
            self.sections.iter_mut().flatten().for_each(|v| *v = flush(*v));
        }
    }

    fn run<const N: usize, F: Form + FormFma>(&mut self, x: &[f64], y: &mut [f64]) {
        #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
        {
            if self.fma {
                // SAFETY: the CPU has FMA and AVX2 (checked at construction).
                unsafe { run_fma::<N, F>(self, x, y) };
                return;
            }
        }
        run_generic::<N, Plain, F>(self, x, y);
    }

    pub fn reset(&mut self) {
        self.estimator.reset();
        self.sections.iter_mut().for_each(|s| *s = [0.0; 4]);
    }

    pub fn state(&self) -> VariableState {
        VariableState { estimator: self.estimator.state(), sections: self.sections.clone() }
    }

    pub fn set_state(&mut self, s: &VariableState) -> Result<(), Error> {
        if s.sections.len() != self.sections.len() {
            return Err(Error::shape(
                "state",
                format!("{} sections", self.sections.len()),
                format!("{} sections", s.sections.len()),
            ));
        }
        if let Some(i) = s.sections.iter().flatten().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { arg: "state", index: EstimatorState::LEN + i });
        }
        let flat: Vec<f64> = s.sections.iter().flatten().copied().collect();
        self.limits.check("state", EstimatorState::LEN, &flat)?;
        // Re-validate the estimator part through its own parser.
        let est = EstimatorState::from_slice(&s.estimator.to_array(), "state", 0)?;
        self.estimator.set_state(est);
        self.sections.copy_from_slice(&s.sections);
        Ok(())
    }

    /// From the flat layout of [`VariableState::to_vec`].
    pub fn set_state_vec(&mut self, v: &[f64]) -> Result<(), Error> {
        let want = EstimatorState::LEN + 4 * self.sections.len();
        if v.len() != want {
            return Err(Error::shape("state", format!("({want},)"), format!("({},)", v.len())));
        }
        let est = EstimatorState::from_slice(v, "state", 0)?;
        let sections: Vec<[f64; 4]> =
            v[EstimatorState::LEN..].chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
        self.set_state(&VariableState { estimator: est, sections })
    }
}

forward_streaming!(VariablePhaser, VariableState);

/// The coefficient sets a schedule can take, sampled: every design and, between two designs,
/// the point halfway (linear and polynomial interpolation; a step schedule takes the designs only).
fn coefficient_sets(t: &VariableTable) -> Vec<Vec<[f64; 5]>> {
    let x = t.amplitudes();
    let mut amps = Vec::with_capacity(2 * x.len());
    for j in 0..x.len() {
        amps.push(x[j]);
        if j + 1 < x.len() && t.interp() != Interp::Step {
            amps.push(0.5 * (x[j] + x[j + 1]));
        }
    }
    // Evaluated in the mode the processor evaluates them in (denormals-are-zero).
    let _guard = DenormalGuard::new();
    amps.iter()
        .map(|&a| {
            let mut c = vec![[0.0; 5]; t.n_sections()];
            t.eval(a, &mut c);
            c
        })
        .collect()
}

/// One step of the cascade in structure `F` (the block kernels' arithmetic, section by section),
/// the section outputs in `out`.
fn cascade_step<F: Form>(c: &[[f64; 5]], h: &mut [f64], u: f64, out: &mut [f64]) {
    let mut v = u;
    for (k, q) in c.iter().enumerate() {
        let lane = [q[0], q[1], q[2], -q[3], -q[4]];
        let (y, hn) = F::step::<Plain>(lane, v, [h[4 * k], h[4 * k + 1], h[4 * k + 2], h[4 * k + 3]]);
        h[4 * k..4 * k + 4].copy_from_slice(&hn);
        out[k] = y;
        v = y;
    }
}

/// The multiply-add chains of one step with coefficients `c` (see [`Linearised::chains`]): the
/// four values of section k at 4k..4k + 3, its output at 4n + k, the input at 5n.
fn chains(c: &[[f64; 5]], structure: Structure) -> Vec<Vec<(f64, usize)>> {
    let n = c.len();
    let mut out = Vec::with_capacity(3 * n);
    for (k, q) in c.iter().enumerate() {
        let [b0, b1, b2, a1, a2] = *q;
        let (s, v, y) = (4 * k, if k == 0 { 5 * n } else { 4 * n + k - 1 }, 4 * n + k);
        match structure {
            // y = b0 v + b1 x1 + b2 x2 - a1 y1 - a2 y2, one chain
            Structure::DirectForm1 => out.push(vec![(b0, v), (b1, s), (b2, s + 1), (a1, s + 2), (a2, s + 3)]),
            Structure::TransposedDirectForm2 => {
                out.push(vec![(b0, v), (1.0, s)]);
                out.push(vec![(b1, v), (a1, y), (1.0, s + 1)]);
                out.push(vec![(b2, v), (a2, y)]);
            }
            // w = v - a1 w1 - a2 w2 (the new w1), y = b0 w + b1 w1 + b2 w2
            Structure::DirectForm2 => {
                out.push(vec![(1.0, v), (a1, s), (a2, s + 1)]);
                out.push(vec![(b0, s), (b1, s), (b2, s + 1)]);
            }
        }
    }
    out
}

/// The limits of the section values for every coefficient set of the table (see
/// [`crate::headroom`]); the two values per section that the transposed and canonical direct
/// forms do not use must be 0.
fn section_limits(t: &VariableTable, structure: Structure) -> Result<StateLimits, Error> {
    let n = t.n_sections();
    let sets = coefficient_sets(t);
    let systems: Vec<Linearised> = sets
        .iter()
        .map(|c| {
            Linearised::from_step(4 * n, n, chains(c, structure), |h, u, out| match structure {
                Structure::DirectForm1 => cascade_step::<Df1>(c, h, u, out),
                Structure::TransposedDirectForm2 => cascade_step::<Tdf2>(c, h, u, out),
                Structure::DirectForm2 => cascade_step::<Df2>(c, h, u, out),
            })
        })
        .collect();
    let mut lim = linear_limits(&systems, LINEAR_MAX, "sos_table")?;
    let unused = match structure {
        Structure::DirectForm1 => None,
        Structure::TransposedDirectForm2 => Some("the tdf2 structure keeps z0, z1 in the first two values of a section; the other two are unused"),
        Structure::DirectForm2 => Some("the df2 structure keeps w1, w2 in the first two values of a section; the other two are unused"),
    };
    if let Some(what) = unused {
        for k in 0..n {
            lim.set_unused(4 * k + 2, what);
            lim.set_unused(4 * k + 3, what);
        }
    }
    Ok(lim)
}

/// The AVX2 kernels of a structure (avx2.rs); nothing to add in a portable build.
#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
pub(super) use super::avx2::FormFma;
#[cfg(any(not(target_arch = "x86_64"), feature = "portable"))]
pub(super) trait FormFma {}
#[cfg(any(not(target_arch = "x86_64"), feature = "portable"))]
impl<F: Form> FormFma for F {}

/// One sample through a direct-form-I cascade with coefficients `c` (b0, b1, b2, a1, a2).
#[inline(always)]
fn df1_step(c: &[[f64; 5]], st: &mut [[f64; 4]], u: f64) -> f64 {
    let mut v = u;
    for (q, s) in c.iter().zip(st.iter_mut()) {
        let y = flush(q[0] * v + q[1] * s[0] + q[2] * s[1] - q[3] * s[2] - q[4] * s[3]);
        *s = [v, s[0], y, s[2]];
        v = y;
    }
    v
}

/// One sample through a direct-form-II cascade (internal signal w[n-1], w[n-2] in s[0], s[1]).
#[inline(always)]
fn df2_step(c: &[[f64; 5]], st: &mut [[f64; 4]], u: f64) -> f64 {
    let mut v = u;
    for (q, s) in c.iter().zip(st.iter_mut()) {
        let w = flush(v - q[3] * s[0] - q[4] * s[1]);
        let y = q[0] * w + q[1] * s[0] + q[2] * s[1];
        s[1] = s[0];
        s[0] = w;
        v = y;
    }
    v
}

/// One sample through a transposed-direct-form-II cascade (states in s[0], s[1]).
#[inline(always)]
fn tdf2_step(c: &[[f64; 5]], st: &mut [[f64; 4]], u: f64) -> f64 {
    let mut v = u;
    for (q, s) in c.iter().zip(st.iter_mut()) {
        let y = q[0] * v + s[0];
        s[0] = flush(q[1] * v - q[3] * y + s[1]);
        s[1] = flush(q[2] * v - q[4] * y);
        v = y;
    }
    v
}
