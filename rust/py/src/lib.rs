//! phaserkit-py: the only crate that knows Python. It exposes `phaserkit._native`, a private
//! module; the public classes, their docs and pickling live in `python/phaserkit`.
//!
//! Every call that takes numpy memory follows one rule (blocks.rs, docs/contracts.md "Native
//! memory"): it checks the values it processes on a copy of its own (so neither a bad block
//! nor another thread writing the input meanwhile can leave the object changed or let a
//! refused value through), borrows arrays through numpy's registry (the short-block path skips
//! it only while no borrow of this crate is live), and releases the GIL only through
//! `blocks::without_gil`.

// Every unsafe operation sits in its own `unsafe` block with a `// SAFETY:` comment saying why it
// holds, also inside unsafe functions, and every unsafe function documents its contract.
#![deny(unsafe_op_in_unsafe_fn)]
#![deny(clippy::undocumented_unsafe_blocks)]
#![warn(clippy::missing_safety_doc)]

use pyo3::prelude::*;

mod blocks;
mod closedloop;
mod convert;
mod filters;
mod halfloops;
mod inverse;
mod lfilter;
mod standins;
mod plant;
mod preisach;
mod streaming;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The core owns the limit; Python checks it before a call to word the refusal its own way.
    m.add("MAX_CAPACITY", phaserkit_core::preisach::MAX_CAPACITY)?;
    m.add("MAX_TOTAL_WEIGHT", phaserkit_core::preisach::MAX_TOTAL_WEIGHT)?;
    // Built with the `portable` feature (no assembly, no intrinsics, no flush-to-zero guard):
    // tests of the x86-64 guard's behaviour skip on such a build.
    m.add("PORTABLE", cfg!(feature = "portable"))?;
    // The largest input the linear filters take (a larger one would overflow their state).
    m.add("LINEAR_MAX", convert::LINEAR_MAX)?;
    preisach::register(m)?;
    inverse::register(m)?;
    plant::register(m)?;
    filters::register(m)?;
    closedloop::register(m)?;
    lfilter::register(m)?;
    standins::register(m)?;
    halfloops::register(m)?;
    Ok(())
}
