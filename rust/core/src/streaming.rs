//! The vocabulary every streaming processor of the core shares: [`Streaming`].

use crate::denormal::DenormalGuard;
use crate::error::Error;

/// A processor that turns an input stream into an output stream, one sample or one block at a
/// time, carrying its memory from call to call, so that any chunking of the input gives the same
/// output.
///
/// Implemented by [`SosCascade`](crate::sos::SosCascade),
/// [`VariablePhaser`](crate::phaser::VariablePhaser),
/// [`HilbertPhaser`](crate::phaser::HilbertPhaser), [`PdPhaser`](crate::phaser::PdPhaser),
/// [`Preisach`](crate::preisach::Preisach), its inverse
/// [`InversePreisach`](crate::preisach::InversePreisach) and [`Plant`](crate::plant::Plant). Each keeps
/// inherent methods of the same names (callers need not import the trait) and the trait forwards
/// to them. Two types with a similar shape are not processors in this sense:
/// [`Estimator`](crate::estimator::Estimator) returns an estimate, not a signal (its verb is
/// `update`, and its state cannot be refused), and the plant's [`Linear`](crate::plant::Linear)
/// part adds its output into a buffer (`accumulate`) rather than writing it.
///
/// Validation happens in the constructors (`new(..) -> Result<Self, Error>`), so the
/// processing verbs cannot fail.
pub trait Streaming {
    /// A full copy of the memory, the argument of [`set_state`](Streaming::set_state). Typed
    /// where the memory has a structure ([`SosState`](crate::sos::SosState),
    /// [`VariableState`](crate::phaser::VariableState), ...), a flat `Vec<f64>` for the Hilbert
    /// and PD phasers (estimator values, then their delay line).
    type State;

    /// One sample: never fails, never allocates.
    fn process(&mut self, x: f64) -> f64;

    /// One sample inside a [`DenormalGuard`] the caller holds: the same result as `process`,
    /// without switching the floating-point mode per call (what a loop over several processors
    /// calls, having set the mode once).
    fn process_within(&mut self, held: &DenormalGuard, x: f64) -> f64;

    /// A block: `y[i]` is the output for `x[i]`, as `process` would give it sample by sample (to
    /// rounding for the variable phaser, whose block kernels order the arithmetic differently).
    /// The lengths should agree; the shorter one is processed otherwise.
    fn process_block(&mut self, x: &[f64], y: &mut [f64]);

    /// Back to the initial memory (zero states; for the Preisach operator the initial memory it
    /// was given).
    fn reset(&mut self);

    /// A copy of the memory.
    fn state(&self) -> Self::State;

    /// Restore a memory taken from [`state`](Streaming::state) of a processor of the same
    /// structure. A refused state is an error naming `state` and leaves the processor as it was.
    fn set_state(&mut self, state: &Self::State) -> Result<(), Error>;
}

/// `impl Streaming for $ty` by forwarding each verb to the type's inherent method of the same
/// name (`state` and `set_state` may be named otherwise, e.g. `state_vec`). Every processor keeps
/// its inherent verbs (callers use them directly); this writes the forwarding once. Inherent
/// methods take precedence over trait methods in `Type::verb(self, ..)`, so nothing recurses.
macro_rules! forward_streaming {
    ($ty:ty, $state:ty) => {
        $crate::streaming::forward_streaming!($ty, $state, state, set_state);
    };
    ($ty:ty, $state:ty, $get:ident, $set:ident) => {
        impl $crate::streaming::Streaming for $ty {
            type State = $state;

            #[inline]
            fn process(&mut self, x: f64) -> f64 {
                <$ty>::process(self, x)
            }

            #[inline]
            fn process_within(&mut self, held: &$crate::denormal::DenormalGuard, x: f64) -> f64 {
                <$ty>::process_within(self, held, x)
            }

            #[inline]
            fn process_block(&mut self, x: &[f64], y: &mut [f64]) {
                <$ty>::process_block(self, x, y)
            }

            #[inline]
            fn reset(&mut self) {
                <$ty>::reset(self)
            }

            #[inline]
            fn state(&self) -> $state {
                <$ty>::$get(self)
            }

            #[inline]
            fn set_state(&mut self, state: &$state) -> Result<(), $crate::error::Error> {
                <$ty>::$set(self, state)
            }
        }
    };
}
pub(crate) use forward_streaming;

#[cfg(test)]
mod tests {
    use super::Streaming;
    use crate::estimator::{Estimator, EstimatorKind};
    use crate::phaser::{HilbertPhaser, Interp, PdPhaser, PhaseSchedule, Structure, VariablePhaser, VariableTable};
    use crate::plant::{Method, Plant, Stages};
    use crate::preisach::Preisach;
    use crate::sos::SosCascade;

    /// Through the trait alone: a block in two calls with a state round trip into a fresh copy
    /// between them gives the output of one call, and `reset` starts over.
    fn chunked_with_state_round_trip<P: Streaming + Clone>(fresh: P, name: &str) {
        let x: Vec<f64> = (0..700).map(|i| 0.8 * (i as f64 * 0.05).sin() + 0.3 * (i as f64 * 0.9).sin()).collect();
        let mut whole = fresh.clone();
        let mut y = vec![0.0; x.len()];
        whole.process_block(&x, &mut y);
        let mut first = fresh.clone();
        let mut z = vec![0.0; x.len()];
        first.process_block(&x[..321], &mut z[..321]);
        let mut second = fresh.clone();
        second.set_state(&first.state()).unwrap();
        z[321] = second.process(x[321]);
        second.process_block(&x[322..], &mut z[322..]);
        for i in 0..x.len() {
            assert!((y[i] - z[i]).abs() <= 1e-12 * (1.0 + y[i].abs()), "{name} {i}: {} vs {}", y[i], z[i]);
        }
        whole.reset();
        let mut again = vec![0.0; x.len()];
        whole.process_block(&x, &mut again);
        assert_eq!(y, again, "{name}: reset");
    }

    #[test]
    fn every_processor_streams_through_the_trait() {
        let sos = [1.0, -0.5, 0.2, 1.0, -1.2, 0.5, 0.5, 0.1, 0.0, 1.0, -0.3, 0.0];
        chunked_with_state_round_trip(SosCascade::new(&sos).unwrap(), "sos");
        let mut table = sos.to_vec();
        table.extend([1.0, -0.4, 0.1, 1.0, -1.0, 0.4, 0.4, 0.2, 0.0, 1.0, -0.2, 0.0]);
        let est = Estimator::new(EstimatorKind::Reversal { hysteresis: 0.01 }, 0.2).unwrap();
        let tab = VariableTable::new(&[0.2, 1.0], &table, 2, Interp::Linear).unwrap();
        chunked_with_state_round_trip(VariablePhaser::new(tab, est.clone(), Structure::DirectForm1).unwrap(), "variable");
        let sched = PhaseSchedule::new(&[0.2, 1.0], &[10.0, 40.0]).unwrap();
        let window = vec![1.0; 31];
        chunked_with_state_round_trip(HilbertPhaser::new(&window, sched.clone(), Some(est.clone())).unwrap(), "hilbert");
        chunked_with_state_round_trip(PdPhaser::new(5.0, 1000.0, 100.0, true, sched, Some(est)).unwrap(), "pd");
        let w = [1.0, 0.0, 0.5, 2.0];
        let preisach = Preisach::from_density(&w, 2, -1.0, 1.0).unwrap();
        chunked_with_state_round_trip(preisach.clone(), "preisach");
        chunked_with_state_round_trip(preisach.inverse(0.5).unwrap(), "inverse preisach");
        let plant = Plant::new(1000.0, Some(preisach), Some((&[1.0], &[1.0, 30.0])), Method::Bilinear, Stages::default());
        chunked_with_state_round_trip(plant.unwrap(), "plant");
    }
}
