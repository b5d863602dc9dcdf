//! How a block call reaches numpy memory: which borrows it takes, the copy its checks run on,
//! and when it lets go of the GIL. One rule for every entry point of `phaserkit._native`
//! (docs/contracts.md, "Native memory"):
//!
//! 1. **The values checked are the values processed.** A block is copied, at most [`CHUNK`]
//!    samples at a time, into a buffer of the call's own, checked there and processed from
//!    there ([`run_block`]). A Python thread may write into the input at any moment (numpy gives
//!    no extension a way to stop it, and a block that released the GIL runs beside it), so the
//!    input's own memory is only ever read once, by the copy. A block of more than one chunk
//!    first takes the processor's state; a bad chunk puts it back before the error is raised,
//!    so the state is untouched whatever another thread did.
//! 2. **Borrows go through numpy's registry** (rust-numpy's `try_readonly` / `try_readwrite`),
//!    which refuses a writeable borrow of memory another borrow holds and any borrow of memory
//!    another call is writing. The one exception is the short-block path ([`short_block`]),
//!    which skips the registry only when it can tell that no borrow of this crate is live on
//!    another thread. A borrow can be live on another thread only while the thread holding it
//!    has let go of the GIL, and this crate lets go of it in two places only, both counted in
//!    [`RELEASED`]: [`without_gil`] (around the loops) and [`zeros`] (numpy lets go of the GIL
//!    while it allocates). With the count at zero, read with the GIL held, no other thread
//!    holds a borrow of this crate; the short path then keeps the GIL to its end with nothing
//!    inside that can release it, so none can be taken meanwhile. With the count above zero it
//!    takes the registry's borrows like any other call.
//!
//! What the count does not see: borrows other rust-numpy extensions hold while they released
//! the GIL (their registry entries are invisible without asking the registry, which is the cost
//! the short path avoids), and native code that writes numpy memory without any registry
//! (numpy's own ufuncs with `out=`). Neither can make a processed value differ from a checked
//! one (rule 1 holds for any writer).

use crate::convert::{check_input, check_input_at, has_flags};
use numpy::npyffi::{NPY_ARRAY_ALIGNED, NPY_ARRAY_WRITEABLE};
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use phaserkit_core::Streaming;
use pyo3::exceptions::PyValueError;
use pyo3::marker::Ungil;
use pyo3::prelude::*;
use std::marker::PhantomData;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Blocks shorter than this run with the GIL held: releasing and retaking it costs more than
/// processing a couple of thousand samples.
pub(crate) const GIL_RELEASE_MIN: usize = 2048;

/// Samples copied, checked and processed at a time: 16 KiB, so the copy stays in the first-level
/// cache while the kernel reads it, and a short block is a single chunk (checked in full before
/// anything is processed, so it needs no saved state).
pub(crate) const CHUNK: usize = GIL_RELEASE_MIN;

/// Calls of this crate that may have let go of the GIL now (inside [`without_gil`] or
/// [`zeros`]). Changed and read only with the GIL held: taking and releasing the GIL orders
/// every access, so relaxed loads and stores suffice (no locked instruction on the one-sample
/// path); the atomic only makes the static shareable.
static RELEASED: AtomicUsize = AtomicUsize::new(0);

/// One call counted in [`RELEASED`] while this lives: the count goes down when it is dropped,
/// also when the call unwinds (pyo3 retakes the GIL before a panic leaves `allow_threads`).
struct Released;

impl Released {
    /// With the GIL held (both callers have a `Python` token).
    fn enter() -> Self {
        RELEASED.store(RELEASED.load(Ordering::Relaxed) + 1, Ordering::Relaxed);
        Released
    }
}

impl Drop for Released {
    /// With the GIL held: after `zeros` returned, or after `allow_threads` took the GIL back (on
    /// an unwind too, pyo3 retakes it first).
    fn drop(&mut self) {
        RELEASED.store(RELEASED.load(Ordering::Relaxed) - 1, Ordering::Relaxed);
    }
}

/// `f` with the GIL released, counted in [`RELEASED`] for the whole release: the only way this
/// crate releases the GIL (`tests/robustness/test_threads.py` checks that no other file calls
/// `allow_threads`). Callers take their numpy borrows before and drop them after, so every borrow
/// that is live while the GIL is free is covered by the count.
pub(crate) fn without_gil<T, F>(py: Python<'_>, f: F) -> T
where
    F: Ungil + FnOnce() -> T,
    T: Ungil,
{
    let _counted = Released::enter();
    py.allow_threads(f)
}

/// A new float64 array of n zeros, counted like [`without_gil`]: numpy releases the GIL while
/// it allocates (`calloc` from 1 KiB on), and a caller may hold borrows meanwhile (the general
/// path has borrowed `x` by then). The only way this crate makes an array to write into
/// (`tests/robustness/test_threads.py` checks that).
fn zeros(py: Python<'_>, n: usize) -> Bound<'_, PyArray1<f64>> {
    let _counted = Released::enter();
    PyArray1::<f64>::zeros(py, n, false)
}

/// Whether no call of this crate has let go of the GIL, so no borrow of this crate is live on
/// another thread (read with the GIL held).
fn none_released() -> bool {
    RELEASED.load(Ordering::Relaxed) == 0
}

/// An input block as a pointer and a length, living no longer than the slice it was made from:
/// the loop reads it only by copying out of it, and holds no reference to memory a Python thread
/// may be writing meanwhile.
#[derive(Clone, Copy)]
pub(crate) struct Input<'a> {
    ptr: *const f64,
    len: usize,
    _of: PhantomData<&'a [f64]>,
}

// SAFETY: an `Input` points into a slice that outlives it (its lifetime) and is only read from;
// sending it to the thread-free part of the same call is what a `&[f64]` would allow.
unsafe impl Send for Input<'_> {}
// SAFETY: as for `Send`: shared, it is still only read from.
unsafe impl Sync for Input<'_> {}

impl<'a> Input<'a> {
    pub(crate) fn of(x: &'a [f64]) -> Self {
        Input { ptr: x.as_ptr(), len: x.len(), _of: PhantomData }
    }

    /// The first `n` values (n at most `len`).
    fn first(self, n: usize) -> Self {
        Input { len: n.min(self.len), ..self }
    }
}

/// Copy samples `start..start + m` of `x` into `buf` and check them there: Ok(the copy) or
/// Err((the index in `x` of the first refused sample, its value as copied)).
fn copy_chunk<'b>(x: Input<'_>, start: usize, buf: &'b mut [MaybeUninit<f64>], limit: f64) -> Result<&'b [f64], (usize, f64)> {
    let m = buf.len();
    assert!(start <= x.len && m <= x.len - start, "a chunk inside the block");
    // SAFETY: `x` points at `x.len` readable, aligned float64 values (see `Input::of`) and
    // `start + m <= x.len` (asserted); `buf` holds `m` values and is the caller's own, so the
    // two do not overlap. A Python thread writing `x` meanwhile makes some values old and some
    // new: each is read once, here, and the copy is what is checked and processed.
    unsafe { std::ptr::copy_nonoverlapping(x.ptr.add(start), buf.as_mut_ptr().cast::<f64>(), m) };
    // SAFETY: the `m` values of `buf` were written just above.
    let xs = unsafe { std::slice::from_raw_parts(buf.as_ptr().cast::<f64>(), m) };
    if all_within(xs, limit) {
        return Ok(xs);
    }
    let i = xs.iter().position(|&v| !within(v, limit)).unwrap_or(0);
    Err((start + i, xs[i]))
}

/// Finite with magnitude at most `limit` (NaN fails `<=`; `f64::MAX` refuses the infinities
/// when `limit` is infinite).
#[inline(always)]
fn within(v: f64, limit: f64) -> bool {
    v.abs() <= limit.min(f64::MAX)
}

/// Whether every value is [`within`] `limit`: one pass the compiler vectorises.
fn all_within(xs: &[f64], limit: f64) -> bool {
    xs.iter().fold(true, |ok, &v| ok & within(v, limit))
}

/// `p` over the copy of `x`, chunk by chunk, into `ys` (at most `x.len` values): Err at the
/// first refused sample, the chunks before it processed.
fn chunks<P: Streaming>(x: Input<'_>, ys: &mut [f64], limit: f64, p: &mut P) -> Result<(), (usize, f64)> {
    // A one-sample call (a control loop's) copies into a buffer of a cache line or two: a 16 KiB
    // frame costs it tens of nanoseconds in stack probes and cold lines.
    if ys.len() <= SMALL {
        return chunks_in::<SMALL, P>(x, ys, limit, p);
    }
    chunks_in::<CHUNK, P>(x, ys, limit, p)
}

/// Blocks up to this long use a small copy buffer.
const SMALL: usize = 16;

fn chunks_in<const C: usize, P: Streaming>(x: Input<'_>, ys: &mut [f64], limit: f64, p: &mut P) -> Result<(), (usize, f64)> {
    let mut buf = [MaybeUninit::<f64>::uninit(); C];
    for (k, y) in ys.chunks_mut(C).enumerate() {
        let xs = copy_chunk(x, k * C, &mut buf[..y.len()], limit)?;
        p.process_block(xs, y);
    }
    Ok(())
}

/// `p` over `x` into `ys` (the shorter length), the GIL released from [`GIL_RELEASE_MIN`]
/// samples on. Every sample is checked (finite, magnitude at most `limit`) on the copy that is
/// processed; a refused one raises ValueError naming `arg` and its index, with `p`'s state as it
/// was. A block longer than one chunk is first checked in full where it lies (so a bad block
/// raises before anything runs and `ys` stays untouched), and its state is saved: only when
/// another thread changed `x` during the call can a later chunk be refused, and then the state
/// is put back (`ys` holds the chunks before it).
pub(crate) fn run_block<P>(py: Python<'_>, x: Input<'_>, ys: &mut [f64], arg: &'static str, limit: f64, p: &mut P) -> PyResult<()>
where
    P: Streaming + Send,
{
    let n = x.len.min(ys.len());
    let x = x.first(n);
    let ys = &mut ys[..n];
    if n == 1 {
        // A control loop's one-sample call: the copy is a local (the chunk loop's memcpy call
        // and buffer cost it some 20 ns).
        // SAFETY: `x` points at one readable, aligned float64 value (see `Input::of`).
        let v = unsafe { x.ptr.read() };
        if !within(v, limit) {
            return Err(refused(v, 0, arg, limit));
        }
        p.process_block(&[v], ys);
        return Ok(());
    }
    let saved = if n > CHUNK {
        // SAFETY: `x` points at n readable, aligned float64 values (see `Input::of`); the GIL
        // is held, and this view is dropped before it is released.
        let xs = unsafe { std::slice::from_raw_parts(x.ptr, n) };
        if !all_within(xs, limit) {
            check_input(xs, arg, limit)?;
        }
        Some(p.state())
    } else {
        None
    };
    let res = if n >= GIL_RELEASE_MIN {
        without_gil(py, || chunks(x, ys, limit, p))
    } else {
        chunks(x, ys, limit, p)
    };
    let Err((i, v)) = res else { return Ok(()) };
    let err = refused(v, i, arg, limit);
    if let (true, Some(s)) = (i >= CHUNK, &saved) {
        // A state `state()` gave is always taken back (the trait's contract); should a core bug
        // break that, the message says so rather than claim the state is untouched.
        if let Err(e) = p.set_state(s) {
            return Err(PyValueError::new_err(format!("{}; the state could not be put back: {e}", err.value(py))));
        }
    }
    Err(err)
}

/// The error for sample `i` of a block, `v` as this call read it: the message a check before the
/// call gives.
#[cold]
fn refused(v: f64, i: usize, arg: &'static str, limit: f64) -> PyErr {
    match check_input_at(&[v], arg, limit, i) {
        Err(e) => e,
        // `within` refused a value `check_input_at` accepts: the two tests disagree (a bug),
        // said plainly rather than a panic.
        Ok(()) => PyValueError::new_err(format!("{arg}[{i}]: refused by the block check but not by the input check (a phaserkit bug)")),
    }
}

/// `a` borrowed read-only through numpy's registry, or ValueError naming `arg` when another
/// call is writing it (rust-numpy's `PyReadonlyArray` taken as an argument panics then, so
/// every entry point takes `&Bound<PyArray>` and borrows through this).
pub(crate) fn readonly<'py, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &Bound<'py, numpy::PyArray<T, D>>,
    arg: &str,
) -> PyResult<numpy::PyReadonlyArray<'py, T, D>> {
    a.try_readonly().map_err(|e| {
        PyValueError::new_err(format!(
            "{arg}: cannot read this array ({e}): another call is writing it; pass a separate array"
        ))
    })
}

/// A new float64 array of n values, `f` run on a mutable view of it first (the array is
/// returned when `f` succeeds).
pub(crate) fn into_new<'py>(
    py: Python<'py>,
    n: usize,
    f: impl FnOnce(&mut [f64]) -> PyResult<()>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let arr = zeros(py, n);
    // SAFETY: `arr` was created just above and nothing else refers to it yet (not Python, not
    // another thread), so this mutable view cannot alias.
    let ys = unsafe { arr.as_slice_mut() }.map_err(|_| PyValueError::new_err("internal: a new array is not contiguous"))?;
    f(ys)?;
    Ok(arr)
}

/// A short block (one-sample calls in a control loop) without numpy's borrow registry, which
/// costs about as much as the rest of such a call: `x` through `p` into a new array or into
/// `out`. Taken only when no borrow of this crate is live ([`RELEASED`] at zero, see the module
/// docs); from that check to its return the call holds the GIL and runs nothing that could
/// release it, so no borrow can be made meanwhile either. The output array is made before the
/// check (numpy may release the GIL while it allocates). The input is copied before it is
/// checked ([`run_block`]), and `out` is checked writeable and disjoint from `x`.
///
/// None when this path does not apply (a long block, a live borrow, a strided or unaligned `x`,
/// an `out` that is not an aligned writeable C-contiguous float64 array of the same length
/// disjoint from `x`): the caller's general path takes the registry's borrows and reports
/// what is wrong.
pub(crate) fn short_block<'py, P>(
    py: Python<'py>,
    xa: &Bound<'py, PyArray1<f64>>,
    out: Option<&Bound<'py, PyAny>>,
    arg: &'static str,
    limit: f64,
    p: &mut P,
) -> Option<PyResult<Bound<'py, PyArray1<f64>>>>
where
    P: Streaming + Send,
{
    let n = xa.len();
    if n == 0 || n >= GIL_RELEASE_MIN || !xa.is_c_contiguous() || !has_flags(xa, NPY_ARRAY_ALIGNED) {
        return None;
    }
    // SAFETY: `x` is an aligned C-contiguous array of n float64 values that lives through this
    // call; `Input` only copies out of it.
    let x = Input::of(unsafe { std::slice::from_raw_parts(xa.data(), n) });
    let Some(o) = out else {
        // numpy may release the GIL while it allocates (`calloc` from 1 KiB on): the array is
        // made before the count is read, and nothing after that releases the GIL.
        let arr = zeros(py, n);
        if !none_released() {
            return None;
        }
        // SAFETY: `arr` was created just above and nothing else refers to it yet.
        let ys = unsafe { arr.as_slice_mut() }.ok()?;
        return Some(run_block(py, x, ys, arg, limit, p).map(|()| arr));
    };
    let oa = o.downcast::<PyArray1<f64>>().ok()?;
    let (xp, op) = (xa.data() as usize, oa.data() as usize);
    let disjoint = xp + 8 * n <= op || op + 8 * n <= xp;
    if oa.len() != n || !oa.is_c_contiguous() || !has_flags(oa, NPY_ARRAY_WRITEABLE | NPY_ARRAY_ALIGNED) || !disjoint {
        return None;
    }
    if !none_released() {
        return None;
    }
    // SAFETY: `out` is an aligned writeable C-contiguous array of n float64 values that does not
    // overlap `x`; no borrow of this crate is live elsewhere (just checked), and the GIL stays
    // held until this view is dropped, so none can be made meanwhile.
    let ys = unsafe { std::slice::from_raw_parts_mut(oa.data(), n) };
    Some(run_block(py, x, ys, arg, limit, p).map(|()| oa.clone()))
}
