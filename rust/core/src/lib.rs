//! phaserkit-core: the per-sample loops of phaserkit, in pure Rust (no Python here).
//!
//! * [`preisach`]: the Preisach hysteresis operator (stack of dominant extrema, Everett function).
//! * [`plant`]: a transducer model y = L[u] + Gamma[u]: a discretised linear filter in parallel
//!   with a Preisach operator, with saturation and dead-band.
//! * [`sos`] and [`phaser`]: streaming second-order-section cascades and the phasers built on them
//!   (fixed, variable with per-sample interpolation, FIR-Hilbert and PD forms).
//! * [`closedloop`]: the feedback loop of a plant, a compensator and a loop filter, per sample.
//! * [`lfilter`]: rational filtering of many rows with scipy's lfilter arithmetic (the model's
//!   generic stage).
//! * [`standins`]: the model's cubic B-spline basis and running median with scipy's numbers.
//! * [`estimator`]: the amplitude estimators that drive the variable phasers.
//! * [`headroom`]: the limits on inputs and restored states that keep every value finite.
//! * [`denormal`]: how every recursive loop stays out of the slow subnormal range (the x86-64
//!   flush-to-zero guard and the portable state flush).
//!
//! Architecture-specific code lives in files of its own beside the portable code it stands in
//! for (`preisach/x86_64.rs`, `phaser/avx2.rs`, the `mxcsr` module of `denormal.rs`). The cargo
//! feature `portable` leaves all of it out: no `asm!`, no `std::arch` intrinsic, no
//! `#[target_feature]` function is compiled, and the portable loops run everywhere.
//!
//! Conventions shared by every module:
//! * Units: seconds and Hz at the interfaces; continuous transfer functions in s with s in rad/s.
//! * Filter coefficients use scipy's sign: y = b0 x0 + b1 x1 + b2 x2 - a1 y1 - a2 y2.
//! * A positive phase phi is a phase *lead* of the output over the input.
//! * Streaming contract, the trait [`Streaming`]: every processor has `new(..) -> Result<Self,
//!   Error>` (validation happens there), `process(x) -> y` for one sample (never fails, never
//!   allocates), `process_block`, `reset()`, `state()` / `set_state()`. State is carried across
//!   calls, so any chunking of the input gives the same output.

// Every unsafe operation sits in its own `unsafe` block with a `// SAFETY:` comment saying why it
// holds, also inside unsafe functions, and every unsafe function documents its contract.
#![deny(unsafe_op_in_unsafe_fn)]
#![deny(clippy::undocumented_unsafe_blocks)]
#![warn(clippy::missing_safety_doc)]

pub mod closedloop;
pub mod denormal;
pub mod error;
pub mod estimator;
pub mod halfloops;
pub mod headroom;
pub mod lfilter;
pub mod nnls;
pub mod phaser;
pub mod plant;
pub mod preisach;
pub mod sos;
pub mod standins;
pub mod streaming;

pub use error::Error;
pub use streaming::Streaming;
