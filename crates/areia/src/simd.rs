//! The CPU's vector extensions, chosen at run time for the hot passes.
//!
//! The release build targets baseline x86-64 (SSE2), so that the binary
//! runs on every x86-64 CPU. The two scatter passes (the frictionless
//! `sim::passes` and the general `sim::granular`) are compiled a second
//! time with AVX2 enabled and taken when the CPU has it: LLVM then packs
//! more of a contact's arithmetic per instruction and saves register
//! copies with the three-operand VEX forms.
//!
//! The results are **bit for bit the same** on either path. Rust never
//! fuses a multiply and an add unless `mul_add` is written (and FMA is not
//! enabled here), LLVM does not reassociate floating-point sums without
//! fast-math flags, and the square roots and divisions are correctly
//! rounded in SSE2 and AVX alike, so every operation of every contact
//! gives the same IEEE-754 double (`sim::tests` checks the two paths
//! against each other). A checkpoint written on one CPU resumes on another
//! to the same bits.
//!
//! Set `AREIA_NO_AVX2=1` to stay on the baseline path (for a paired
//! benchmark, or a CPU whose AVX2 is slow).

use std::sync::OnceLock;

/// True when the hot passes may take their AVX2 copies: an x86-64 CPU with
/// AVX2, and `AREIA_NO_AVX2` unset (or empty, or `0`). Checked once per
/// process.
pub fn avx2() -> bool {
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| {
        let off = std::env::var_os("AREIA_NO_AVX2").is_some_and(|v| !v.is_empty() && v != "0");
        !off && has_avx2()
    })
}

#[cfg(target_arch = "x86_64")]
fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

#[cfg(not(target_arch = "x86_64"))]
fn has_avx2() -> bool {
    false
}
