//! Keeping recursive states out of the subnormal range: the one place that knows how.
//!
//! A decaying filter state, or a decaying input, ends up in the subnormal range (below
//! 2.2e-308), where most CPUs slow down by one to two orders of magnitude. Two mechanisms keep
//! the loops off that path, and every processor uses both the same way:
//!
//! * [`DenormalGuard`]: on x86-64 it switches the thread to flush-to-zero and
//!   denormals-are-zero for the duration of one call (one sample or a block), so that no
//!   arithmetic takes the slow path and a decaying state reaches exactly 0 whatever the chunking.
//! * [`flush`]: where there is no such mode under our control (other targets, or a build with
//!   the `portable` feature, which has no assembly), recursive states below [`FLUSH`] are set to
//!   0, per sample on the one-sample paths and once per chunk of [`CHUNK`] samples on the block
//!   paths. Where the guard works it is the identity.
//!
//! Parameters are taken with subnormal values flushed to zero ([`flush_subnormal`]), so that
//! what the guarded arithmetic reads is what every other path reads.
//!
//! "x86-64" below means x86-64 without the `portable` feature; a portable build behaves as
//! any other target.

/// Values below this are flushed to zero in the recursive states where the processor has no
/// flush-to-zero mode under our control (not x86-64). A state this small carries no information
/// for any signal of physical size, and letting it decay into the subnormal range (below
/// 2.2e-308) slows most CPUs by one to two orders of magnitude.
pub const FLUSH: f64 = 1e-280;

/// Flush a state value to zero when it is tiny (see [`FLUSH`]); on x86-64 the identity, since
/// every path there runs under [`DenormalGuard`] (one sample or a block, so that the result of a
/// decaying state does not depend on how the input was cut into calls). Elsewhere it is applied
/// per sample on the one-sample path and once per chunk of [`CHUNK`] samples on the block path,
/// so a response decaying through 1e-280 can differ at that level between chunkings.
#[inline(always)]
pub fn flush(v: f64) -> f64 {
    #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
    {
        v
    }
    #[cfg(any(not(target_arch = "x86_64"), feature = "portable"))]
    {
        if v.abs() < FLUSH {
            0.0
        } else {
            v
        }
    }
}

/// Zero (of the same sign) for a subnormal `v`, else `v`: how the parameters a processor keeps
/// are taken (the Preisach operator's thresholds, weights and range, the plant's saturation and
/// dead-band bounds). Under [`DenormalGuard`] the arithmetic reads a subnormal operand as zero;
/// a parameter flushed when it is taken is the same value on every path, also those that compare
/// or replay outside the guard (a state's validation, a memory rebuilt by `set_state`), and on
/// every target.
#[inline]
pub fn flush_subnormal(v: f64) -> f64 {
    if v.is_subnormal() {
        0.0f64.copysign(v)
    } else {
        v
    }
}

/// [`flush_subnormal`] of every value.
pub fn flushed(x: &[f64]) -> Vec<f64> {
    x.iter().map(|&v| flush_subnormal(v)).collect()
}

/// Block loops work in chunks of this many samples (and, off x86-64, flush tiny states between
/// chunks: from 1e-280 a state needs a pole radius below ~1e-4 to reach the subnormal range
/// within a chunk).
pub const CHUNK: usize = 256;

/// While alive, the current thread runs with flush-to-zero and denormals-are-zero (x86-64
/// MXCSR bits 15 and 6), so that no arithmetic of a block, not even on a decaying *input*, takes
/// the slow subnormal path; the previous mode is restored on drop. Elsewhere it does nothing and
/// the per-chunk state flush is what keeps states out of the subnormal range.
pub struct DenormalGuard {
    #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
    saved: u32,
}

impl DenormalGuard {
    #[inline]
    #[allow(clippy::new_without_default)]
    pub fn new() -> Self {
        #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
        {
            let saved = mxcsr::read();
            let mode = saved | mxcsr::FTZ_DAZ;
            mxcsr::write(&mode);
            DenormalGuard { saved }
        }
        #[cfg(any(not(target_arch = "x86_64"), feature = "portable"))]
        {
            DenormalGuard {}
        }
    }
}

impl Drop for DenormalGuard {
    #[inline]
    fn drop(&mut self) {
        #[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
        mxcsr::write(&self.saved);
    }
}

/// The SSE control and status register of the current thread (x86-64 only): the only
/// assembly of the guard.
#[cfg(all(target_arch = "x86_64", not(feature = "portable")))]
mod mxcsr {
    /// Flush-to-zero (bit 15) and denormals-are-zero (bit 6).
    pub(super) const FTZ_DAZ: u32 = 0x8040;

    #[inline(always)]
    pub(super) fn read() -> u32 {
        let mut saved: u32 = 0;
        // SAFETY: stmxcsr stores the SSE control register of this thread (present on every
        // x86-64 CPU) into `saved`, a live local u32; it touches no other memory and no stack.
        unsafe {
            core::arch::asm!("stmxcsr [{}]", in(reg) &mut saved as *mut u32, options(nostack, preserves_flags));
        }
        saved
    }

    /// Only ever called with a value read by [`read`], possibly with [`FTZ_DAZ`] added: valid
    /// MXCSR contents (no reserved bit set), so ldmxcsr cannot fault. By reference, so that the
    /// instruction reads the guard's own copy (no extra store on the one-sample paths).
    #[inline(always)]
    pub(super) fn write(mode: &u32) {
        // SAFETY: ldmxcsr loads the SSE control register of this thread from `mode`, a live u32
        // it only reads. The value holds no reserved bit (see above). Changing the floating-point
        // mode of this thread is what the guard is for; it restores the saved mode on drop.
        unsafe {
            core::arch::asm!("ldmxcsr [{}]", in(reg) mode as *const u32, options(nostack, preserves_flags, readonly));
        }
    }
}
