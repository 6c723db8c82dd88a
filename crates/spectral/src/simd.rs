//! The SIMD register state between faer's kernels and the rest of the code.
//!
//! faer's matrix-product microkernels (AVX-512 on this machine) return
//! without `vzeroupper`, leaving the upper halves of the vector registers
//! dirty. Every legacy-SSE instruction that runs afterwards on the same
//! thread (the whole crate graph is built for baseline x86-64, so that is
//! nearly all our own numeric code) then carries a false dependency on those
//! upper halves. Measured: the 256-centre k-means of a shape summary took
//! 420–433 ms right after an eigen solve and 144–179 ms after a
//! `vzeroupper` (107 ms in a fresh test process that ran no AVX code).
//!
//! So every call into faer that may run those kernels is followed by
//! [`clear_upper_state`]; [`matmul`] is faer's product followed by it.

use faer::{Accum, MatMut, MatRef, Par};

/// Clears the upper halves of the vector registers (`vzeroupper`) where
/// the CPU has AVX; nothing elsewhere.
#[inline]
pub fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU supports AVX (checked just above).
            unsafe { zeroupper() }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn zeroupper() {
    std::arch::x86_64::_mm256_zeroupper()
}

/// dst = alpha·lhs·rhs (+ dst with `Accum::Add`): faer's product, then
/// [`clear_upper_state`].
///
/// Inputs: `dst` m by n, `lhs` m by k, `rhs` k by n.
#[inline]
pub fn matmul(
    dst: MatMut<'_, f64>,
    beta: Accum,
    lhs: MatRef<'_, f64>,
    rhs: MatRef<'_, f64>,
    alpha: f64,
    par: Par,
) {
    faer::linalg::matmul::matmul(dst, beta, lhs, rhs, alpha, par);
    clear_upper_state();
}
