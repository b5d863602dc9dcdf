//! The x86-64 code of the Preisach operator: the noisy-run loop written in assembly, and the
//! truncating conversion of a key to its cell as the bare instruction. Compiled on x86-64
//! unless the crate is built with the `portable` feature.

use super::grid::{GridKernel, Record};
use super::stack::{Slot, KIND};

/// `x` truncated towards zero, for x in i32 range; NaN and values out of range give i32::MIN:
/// the bare conversion instruction, without the fix-ups Rust's saturating `as` adds (grid.rs has
/// the portable one, the same for every key of a grid, which lie in [0, n]).
#[inline(always)]
pub(super) fn trunc_i32(x: f64) -> i32 {
    // SAFETY: SSE2 is part of x86-64; the instruction is defined for every input.
    unsafe { std::arch::x86_64::_mm_cvttsd_si32(std::arch::x86_64::_mm_set_sd(x)) }
}

/// [`noisy_loop`](super::noisy_run::noisy_loop) written out for x86-64 (SSE2 only, so every
/// x86-64 processor runs it): the same operations on the same values in the same order, so the
/// outputs are bitwise those of the Rust loop (and of `step_slow`). Why by hand: the loop is
/// bound by how many instructions the core issues, and the compiled Rust keeps ~8 values on the stack and reloads table addresses
/// every sample for want of registers (about 110 instructions per sample). Here everything lives
/// in registers (about 75): the stack as the address of the top's slot, the sample counter as a
/// negative index that ends at 0, the kind of the top as 0 or 8 (it scales the kind's row of
/// [`KIND`] and the kind's offsets in a record), the cell pair's record through `row` and the
/// diagonal masses inside the record (no second table).
///
/// Register map. Fixed: r15 sample index (from -nb up to 0), r14 end of u, r13 end of y, r12
/// address of the top's slot, r11 kind of the top x 8, r10 `KIND`, r9 `row`, xmm12 the previous
/// input, xmm13 1 / h, xmm14 hi, xmm15 lo. Per sample: xmm0 v, xmm1 key k, xmm2 signed key, xmm4
/// the moving fraction x; rax kind of the new top x 8, rcx 8 - rax, rdx its cell, rsi zero iff the
/// input stays in the top's cell without a reversal (the run ends), rdi / r8 scratch.
///
/// # Safety
/// As for [`noisy_loop`](super::noisy_run::noisy_loop).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
pub(super) unsafe fn noisy_loop_x86(
    g: &GridKernel,
    s: *mut Slot,
    t: usize,
    vp: f64,
    top_max: bool,
    (lo, hi): (f64, f64),
    u: *const f64,
    y: *mut f64,
    nb: usize,
) -> (usize, usize) {
    // Slot offsets, checked against the layout.
    const _: () = assert!(std::mem::size_of::<Slot>() == 64 && std::mem::size_of::<Record>() == 64);
    const _: () = assert!(std::mem::offset_of!(Slot, skey) == 0 && std::mem::offset_of!(Slot, val) == 8);
    const _: () = assert!(std::mem::offset_of!(Slot, key) == 16 && std::mem::offset_of!(Slot, y) == 24);
    const _: () = assert!(std::mem::offset_of!(Slot, z) == 32 && std::mem::offset_of!(Slot, cell) == 40);
    if nb == 0 {
        return (0, t);
    }
    let mut idx = -(nb as isize);
    // SAFETY: entry t lies in the stack (the contract).
    let mut top = unsafe { s.add(t) };
    // SAFETY: the loop of `noisy_loop` on the same memory, within the same bounds (the contract
    // of this function; see the SAFETY note there). Besides, it reads `KIND` (8 values) and the
    // records through `row`, whose entries are the addresses of the rows of `rec` (built from it;
    // `rec` never moves), at cells in [0, n] (the keys of clamped inputs). Every register it
    // writes is an output or a clobber, it uses no stack (nostack) and keeps the direction flag.
    unsafe {
        std::arch::asm!(
            // The loop head on a 32-byte boundary, so that its placement no longer moves with how
            // the crate is split into modules and codegen units (after the split into preisach/
            // the white-noise bench measured 3.6-3.7 ms per 2e5 samples where the old layout
            // had runs at 3.0 and at 3.6). The padding runs once per call.
            ".p2align 5",
            // One sample. Stop before a NaN or a repeated input (after the clamp).
            "2:",
            "movsd xmm0, qword ptr [r14 + 8*r15]",
            "ucomisd xmm0, xmm0",
            "jp 9f",
            "minsd xmm0, xmm14",
            "maxsd xmm0, xmm15",
            "ucomisd xmm0, xmm12",
            "je 9f",
            // CF: the input fell. eax = kind of the new top x 8 (8 for a maximum), ecx = 8 - eax.
            "sbb eax, eax",
            "mov ecx, eax",
            "and ecx, 8",
            "lea eax, [8*rax + 8]",
            // k = (v - lo) / h and the signed key k s.
            "movapd xmm1, xmm0",
            "subsd xmm1, xmm15",
            "mulsd xmm1, xmm13",
            "movapd xmm2, xmm1",
            "mulsd xmm2, qword ptr [r10 + 4*rax]",
            // Reversal x 8 (rdi), the cell, and rsi = (cell of the top ^ cell) | reversal.
            "mov edi, eax",
            "xor edi, r11d",
            "cvttsd2si edx, xmm1",
            "mov rsi, qword ptr [r12 + 40]",
            "xor rsi, rdx",
            "or rsi, rdi",
            // Slot of the top after a reversal (rdi), then the wipe tests: the first pair as a
            // conditional move, the second (rarer) out of line.
            "lea rdi, [r12 + 8*rdi]",
            "lea r12, [rdi - 128]",
            "ucomisd xmm2, qword ptr [rdi - 128]",
            "cmovb r12, rdi",
            "ucomisd xmm2, qword ptr [rdi - 256]",
            "jae 5f",
            "3:",
            // x = s (k - (cell + edge)); the new top's fields but its output.
            "xorps xmm3, xmm3",
            "cvtsi2sd xmm3, edx",
            "addsd xmm3, qword ptr [r10 + 4*rax + 16]",
            "movapd xmm4, xmm1",
            "subsd xmm4, xmm3",
            "mulsd xmm4, qword ptr [r10 + 4*rax]",
            "movsd qword ptr [r12], xmm2",
            "movsd qword ptr [r12 + 8], xmm0",
            "movsd qword ptr [r12 + 16], xmm1",
            "movsd qword ptr [r12 + 32], xmm4",
            "mov rdi, qword ptr [r12 - 24]",
            "mov qword ptr [r12 + 40], rdx",
            "cmp rdi, rdx",
            "je 6f",
            // Cells i > j of the pair: rdi = address of record (i, j). The kind's offsets in it:
            // + rax for the fixed entry's line sum and the top's diagonal mass, + rcx for the others.
            "mov r8, rdx",
            "cmovb rdx, rdi",
            "cmovb rdi, r8",
            "mov rdi, qword ptr [r9 + 8*rdi]",
            "shl rdx, 6",
            "add rdi, rdx",
            // a0 = S + z (cf + z dz), a1 = cm + z w with z the fraction of the entry below.
            "movsd xmm5, qword ptr [r12 - 32]",
            "movsd xmm6, qword ptr [rdi + rcx + 32]",
            "mulsd xmm6, xmm5",
            "addsd xmm6, qword ptr [rdi + rax + 16]",
            "mulsd xmm6, xmm5",
            "addsd xmm6, qword ptr [rdi]",
            "mulsd xmm5, qword ptr [rdi + 8]",
            "addsd xmm5, qword ptr [rdi + rcx + 16]",
            // y = (y_b + 2 s a0) + 2 s (x (a1 + x dm)).
            "movsd xmm7, qword ptr [rdi + rax + 32]",
            "mulsd xmm7, xmm4",
            "addsd xmm7, xmm5",
            "mulsd xmm7, xmm4",
            "mulsd xmm7, qword ptr [r10 + 4*rax + 8]",
            "mulsd xmm6, qword ptr [r10 + 4*rax + 8]",
            "addsd xmm6, qword ptr [r12 - 40]",
            "addsd xmm6, xmm7",
            "4:",
            "movsd qword ptr [r12 + 24], xmm6",
            "movsd qword ptr [r13 + 8*r15], xmm6",
            "movapd xmm12, xmm0",
            "mov r11d, eax",
            "inc r15",
            "jz 9f",
            "test rsi, rsi",
            "jnz 2b",
            "jmp 9f",
            // The second pair goes too (rare), and maybe more.
            "5:",
            "lea r12, [rdi - 256]",
            "7:",
            "ucomisd xmm2, qword ptr [r12 - 128]",
            "jb 3b",
            "sub r12, 128",
            "jmp 7b",
            // Both keys in one cell (rare): dd = s (k - k_b), y = y_b + 2 s (dd (dd d + rv)).
            "6:",
            "mov rdi, qword ptr [r9 + 8*rdx]",
            "shl rdx, 6",
            "add rdi, rdx",
            "movapd xmm5, xmm1",
            "subsd xmm5, qword ptr [r12 - 48]",
            "mulsd xmm5, qword ptr [r10 + 4*rax]",
            "movsd xmm6, qword ptr [rdi]",
            "mulsd xmm6, xmm5",
            "addsd xmm6, qword ptr [rdi + 8]",
            "mulsd xmm6, xmm5",
            "mulsd xmm6, qword ptr [r10 + 4*rax + 8]",
            "addsd xmm6, qword ptr [r12 - 40]",
            "jmp 4b",
            "9:",
            inout("r15") idx,
            in("r14") u.add(nb),
            in("r13") y.add(nb),
            inout("r12") top,
            inout("r11") (top_max as usize) * 8 => _,
            in("r10") KIND.as_ptr(),
            in("r9") g.row.as_ptr(),
            out("r8") _,
            out("rax") _,
            out("rcx") _,
            out("rdx") _,
            out("rsi") _,
            out("rdi") _,
            inout("xmm12") vp => _,
            in("xmm13") g.inv_h,
            in("xmm14") hi,
            in("xmm15") lo,
            out("xmm0") _,
            out("xmm1") _,
            out("xmm2") _,
            out("xmm3") _,
            out("xmm4") _,
            out("xmm5") _,
            out("xmm6") _,
            out("xmm7") _,
            options(nostack),
        );
    }
    // SAFETY: `top` points into the same stack as `s` (the loop moves it by whole slots).
    ((nb as isize + idx) as usize, unsafe { top.offset_from(s) } as usize)
}
