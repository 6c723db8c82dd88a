//! Distance kernels: one query against a block of contiguous rows.
//!
//! The inner loops are written as fixed-width chunks with independent
//! accumulators so that LLVM turns them into packed SIMD without nightly
//! `std::simd`: a single accumulator would serialize every add on the previous
//! one (latency-bound); 32 lanes let the adds of consecutive chunks overlap.
//! On x86_64 an AVX2 version (explicit intrinsics) is picked at run time per block (the check is a
//! cached atomic load, negligible next to a block of rows).
//!
//! Accumulation is in f32: each of the 32 lanes sums about D/32 terms
//! (37 at D = 1176) before the lanes are added, so the relative rounding error
//! stays around 1e-5 even for the worst case, far below the spread between
//! neighbours, and f32 halves the register pressure compared to f64. Every
//! distance the index returns and ranks by comes from this one kernel, so the
//! ranking is deterministic whatever the thread count.

use crate::error::IndexError;
use crate::metric::Metric;

/// Lanes per chunk of the f32 kernels (four AVX2 registers).
const LANES: usize = 32;

/// L1 distance of two equal-length vectors, a, b  #D each.
#[inline(always)]
fn l1_f32(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; LANES];
    let ca = a.chunks_exact(LANES);
    let cb = b.chunks_exact(LANES);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..LANES {
            acc[i] += (x[i] - y[i]).abs();
        }
    }
    // The remainder: 8-lane chunks into the first 8 lanes, then scalars.
    let (ca, cb) = (ra.chunks_exact(8), rb.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += (x[i] - y[i]).abs();
        }
    }
    let mut tail = 0f32;
    for (x, y) in ra.iter().zip(rb) {
        tail += (x - y).abs();
    }
    reduce(&acc) + tail
}

/// Squared L2 distance of two equal-length vectors, a, b  #D each.
#[inline(always)]
fn l2sq_f32(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; LANES];
    let ca = a.chunks_exact(LANES);
    let cb = b.chunks_exact(LANES);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..LANES {
            let d = x[i] - y[i];
            acc[i] += d * d;
        }
    }
    let (ca, cb) = (ra.chunks_exact(8), rb.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            let d = x[i] - y[i];
            acc[i] += d * d;
        }
    }
    let mut tail = 0f32;
    for (x, y) in ra.iter().zip(rb) {
        let d = x - y;
        tail += d * d;
    }
    reduce(&acc) + tail
}

/// Sum of the lanes in a fixed order, shared by the portable and the AVX2
/// kernels so that both give bit-identical distances.
#[inline(always)]
fn reduce(acc: &[f32; LANES]) -> f32 {
    let mut s = [0f32; 8];
    for (j, v) in s.iter_mut().enumerate() {
        *v = (acc[j] + acc[j + 8]) + (acc[j + 16] + acc[j + 24]);
    }
    ((s[0] + s[4]) + (s[2] + s[6])) + ((s[1] + s[5]) + (s[3] + s[7]))
}

/// The same sums as [`l1_f32`] / [`l2sq_f32`] (lane i of the portable
/// kernel is lane i % 8 of register i / 8 here), written with AVX2
/// intrinsics because LLVM's SLP vectorizer picks 2-wide vectors for the
/// portable form.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dist_f32_avx2<const SQUARED: bool>(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let full = n / LANES * LANES;
    let full8 = n / 8 * 8;
    let sign = _mm256_set1_ps(-0.0);
    let mut acc = [_mm256_setzero_ps(); 4];
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut i = 0;
    while i < full {
        for (j, r) in acc.iter_mut().enumerate() {
            // SAFETY: i + 8j + 8 ≤ full ≤ len of both slices.
            let (x, y) = unsafe {
                (
                    _mm256_loadu_ps(pa.add(i + 8 * j)),
                    _mm256_loadu_ps(pb.add(i + 8 * j)),
                )
            };
            let d = _mm256_sub_ps(x, y);
            let t = if SQUARED {
                _mm256_mul_ps(d, d)
            } else {
                _mm256_andnot_ps(sign, d)
            };
            *r = _mm256_add_ps(*r, t);
        }
        i += LANES;
    }
    while i < full8 {
        // SAFETY: i + 8 ≤ full8 ≤ len of both slices.
        let (x, y) = unsafe { (_mm256_loadu_ps(pa.add(i)), _mm256_loadu_ps(pb.add(i))) };
        let d = _mm256_sub_ps(x, y);
        let t = if SQUARED {
            _mm256_mul_ps(d, d)
        } else {
            _mm256_andnot_ps(sign, d)
        };
        acc[0] = _mm256_add_ps(acc[0], t);
        i += 8;
    }
    let mut lanes = [0f32; LANES];
    for (j, r) in acc.iter().enumerate() {
        // SAFETY: lanes has room for 8 floats at 8j.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr().add(8 * j), *r) };
    }
    let mut tail = 0f32;
    for (x, y) in a[full8..n].iter().zip(&b[full8..n]) {
        let d = x - y;
        tail += if SQUARED { d * d } else { d.abs() };
    }
    reduce(&lanes) + tail
}

/// Code L1 distance: Σ |a_d − b_d| over u8 codes, a, b  #D each. Written as
/// the `abs(sub(zext, zext))` reduction that LLVM lowers to `psadbw`.
#[inline(always)]
fn l1_u8(a: &[u8], b: &[u8]) -> u32 {
    const W: usize = 32;
    let mut acc = [0u32; W];
    let ca = a.chunks_exact(W);
    let cb = b.chunks_exact(W);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..W {
            acc[i] += (x[i] as i32 - y[i] as i32).unsigned_abs();
        }
    }
    let mut s: u32 = acc.iter().sum();
    for (x, y) in ra.iter().zip(rb) {
        s += (*x as i32 - *y as i32).unsigned_abs();
    }
    s
}

/// Code squared L2 distance: Σ (a_d − b_d)² over u8 codes, a, b  #D each.
/// Fits u32 for D ≤ 66051 (255² · D < 2³²); the index checks D at creation.
#[inline(always)]
fn l2sq_u8(a: &[u8], b: &[u8]) -> u32 {
    const W: usize = 16;
    let mut acc = [0u32; W];
    let ca = a.chunks_exact(W);
    let cb = b.chunks_exact(W);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..W {
            let d = x[i] as i32 - y[i] as i32;
            acc[i] += (d * d) as u32;
        }
    }
    let mut s: u32 = acc.iter().sum();
    for (x, y) in ra.iter().zip(rb) {
        let d = *x as i32 - *y as i32;
        s += (d * d) as u32;
    }
    s
}

/// Distances of one query to a block of rows.
///
/// rows  #R by D row-major; query  #D; out  #R, receives the metric's
/// distance (Euclidean, not squared, for L2).
#[inline(always)]
fn block_f32_generic(metric: Metric, rows: &[f32], query: &[f32], out: &mut [f32]) {
    let d = query.len();
    match metric {
        Metric::L1 => {
            for (row, o) in rows.chunks_exact(d).zip(out.iter_mut()) {
                *o = l1_f32(row, query);
            }
        }
        Metric::L2 => {
            for (row, o) in rows.chunks_exact(d).zip(out.iter_mut()) {
                *o = l2sq_f32(row, query).sqrt();
            }
        }
    }
}

/// Code distances of one quantized query to a block of code rows.
///
/// rows  #R by D u8 codes; query  #D u8; out  #R, receives Σ|Δc| (L1) or
/// Σ Δc² (L2, squared).
#[inline(always)]
fn block_u8_generic(metric: Metric, rows: &[u8], query: &[u8], out: &mut [u32]) {
    let d = query.len();
    match metric {
        Metric::L1 => {
            for (row, o) in rows.chunks_exact(d).zip(out.iter_mut()) {
                *o = l1_u8(row, query);
            }
        }
        Metric::L2 => {
            for (row, o) in rows.chunks_exact(d).zip(out.iter_mut()) {
                *o = l2sq_u8(row, query);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_f32_avx2(metric: Metric, rows: &[f32], query: &[f32], out: &mut [f32]) {
    let d = query.len();
    let pairs = rows.chunks_exact(d).zip(out.iter_mut());
    // SAFETY (both arms): this function only runs where AVX2 is present.
    match metric {
        Metric::L1 => pairs.for_each(|(row, o)| *o = unsafe { dist_f32_avx2::<false>(row, query) }),
        Metric::L2 => {
            pairs.for_each(|(row, o)| *o = unsafe { dist_f32_avx2::<true>(row, query) }.sqrt())
        }
    }
}

/// Σ|a−b| (L1) or Σ(a−b)² (L2) over u8 codes with AVX2: `vpsadbw` sums 32
/// absolute differences per instruction; `vpmaddwd` squares and pairs 16.
/// Integer sums, so equal to the portable kernels exactly.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dist_u8_avx2<const SQUARED: bool>(a: &[u8], b: &[u8]) -> u32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let full = n / 32 * 32;
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut acc = _mm256_setzero_si256();
    let mut i = 0;
    while i < full {
        // SAFETY: i + 32 ≤ full ≤ len of both slices.
        let (x, y) = unsafe {
            (
                _mm256_loadu_si256(pa.add(i) as *const __m256i),
                _mm256_loadu_si256(pb.add(i) as *const __m256i),
            )
        };
        if SQUARED {
            let lo = _mm256_sub_epi16(
                _mm256_cvtepu8_epi16(_mm256_castsi256_si128(x)),
                _mm256_cvtepu8_epi16(_mm256_castsi256_si128(y)),
            );
            let hi = _mm256_sub_epi16(
                _mm256_cvtepu8_epi16(_mm256_extracti128_si256::<1>(x)),
                _mm256_cvtepu8_epi16(_mm256_extracti128_si256::<1>(y)),
            );
            acc = _mm256_add_epi32(acc, _mm256_madd_epi16(lo, lo));
            acc = _mm256_add_epi32(acc, _mm256_madd_epi16(hi, hi));
        } else {
            // Four u64 partial sums, each < 2^32 for D ≤ 65536.
            acc = _mm256_add_epi64(acc, _mm256_sad_epu8(x, y));
        }
        i += 32;
    }
    let mut lanes = [0u32; 8];
    // SAFETY: lanes has room for 32 bytes.
    unsafe { _mm256_storeu_si256(lanes.as_mut_ptr() as *mut __m256i, acc) };
    // For L1 the odd u32 lanes are the (zero) high halves of the u64 sums.
    let mut s: u32 = lanes.iter().sum();
    for (x, y) in a[full..n].iter().zip(&b[full..n]) {
        let d = x.abs_diff(*y) as u32;
        s += if SQUARED { d * d } else { d };
    }
    s
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_u8_avx2(metric: Metric, rows: &[u8], query: &[u8], out: &mut [u32]) {
    let d = query.len();
    let pairs = rows.chunks_exact(d).zip(out.iter_mut());
    // SAFETY (both arms): this function only runs where AVX2 is present.
    match metric {
        Metric::L1 => pairs.for_each(|(row, o)| *o = unsafe { dist_u8_avx2::<false>(row, query) }),
        Metric::L2 => pairs.for_each(|(row, o)| *o = unsafe { dist_u8_avx2::<true>(row, query) }),
    }
}

/// See [`block_f32_generic`]; dispatches to the widest SIMD the CPU has.
pub(crate) fn block_f32(metric: Metric, rows: &[f32], query: &[f32], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports the features the function is compiled for.
        return unsafe { block_f32_avx2(metric, rows, query, out) };
    }
    block_f32_generic(metric, rows, query, out)
}

/// See [`block_u8_generic`]; dispatches to the widest SIMD the CPU has.
pub(crate) fn block_u8(metric: Metric, rows: &[u8], query: &[u8], out: &mut [u32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports the features the function is compiled for.
        return unsafe { block_u8_avx2(metric, rows, query, out) };
    }
    block_u8_generic(metric, rows, query, out)
}

/// The distance the index ranks by between two vectors, a, b  #D each.
pub(crate) fn distance(metric: Metric, a: &[f32], b: &[f32]) -> f32 {
    let mut out = [0f32];
    block_f32(metric, a, b, &mut out);
    out[0]
}

impl Metric {
    /// The distance between a, b  #D each exactly as the index computes it
    /// (same kernel, same rounding). Errors if the lengths differ.
    pub fn distance(self, a: &[f32], b: &[f32]) -> Result<f32, IndexError> {
        if a.len() != b.len() {
            return Err(IndexError::DimensionMismatch {
                expected: a.len(),
                got: b.len(),
            });
        }
        Ok(distance(self, a, b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 and portable kernels give bit-identical distances, so results
    /// do not depend on the CPU the index runs on.
    #[test]
    fn avx2_matches_portable_bitwise() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            for d in [1usize, 7, 8, 31, 32, 33, 41, 100, 1176] {
                let a: Vec<f32> = (0..d).map(|i| ((i * 37 % 101) as f32).sin()).collect();
                let b: Vec<f32> = (0..d).map(|i| ((i * 53 % 97) as f32).cos()).collect();
                // SAFETY: AVX2 was detected.
                let (x1, x2) = unsafe {
                    (
                        dist_f32_avx2::<false>(&a, &b),
                        dist_f32_avx2::<true>(&a, &b),
                    )
                };
                assert_eq!(x1.to_bits(), l1_f32(&a, &b).to_bits());
                assert_eq!(x2.to_bits(), l2sq_f32(&a, &b).to_bits());
                let ca: Vec<u8> = (0..d).map(|i| (i * 37 % 256) as u8).collect();
                let cb: Vec<u8> = (0..d).map(|i| (i * 91 % 256) as u8).collect();
                // SAFETY: AVX2 was detected.
                let (c1, c2) = unsafe {
                    (
                        dist_u8_avx2::<false>(&ca, &cb),
                        dist_u8_avx2::<true>(&ca, &cb),
                    )
                };
                assert_eq!(c1, l1_u8(&ca, &cb));
                assert_eq!(c2, l2sq_u8(&ca, &cb));
            }
        }
    }

    #[test]
    fn kernels_match_plain_sums() {
        let a: Vec<f32> = (0..1176).map(|i| ((i * 37 % 101) as f32) * 0.01).collect();
        let b: Vec<f32> = (0..1176).map(|i| ((i * 53 % 97) as f32) * 0.013).collect();
        let l1: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).abs() as f64).sum();
        let l2: f64 = a
            .iter()
            .zip(&b)
            .map(|(x, y)| ((x - y) as f64).powi(2))
            .sum();
        assert!((distance(Metric::L1, &a, &b) as f64 - l1).abs() < 1e-4 * l1);
        assert!((distance(Metric::L2, &a, &b) as f64 - l2.sqrt()).abs() < 1e-4 * l2.sqrt());

        let ca: Vec<u8> = (0..1177).map(|i| (i * 37 % 256) as u8).collect();
        let cb: Vec<u8> = (0..1177).map(|i| (i * 91 % 256) as u8).collect();
        let s1: u32 = ca.iter().zip(&cb).map(|(x, y)| x.abs_diff(*y) as u32).sum();
        let s2: u32 = ca
            .iter()
            .zip(&cb)
            .map(|(x, y)| (x.abs_diff(*y) as u32).pow(2))
            .sum();
        let mut o = [0u32];
        block_u8(Metric::L1, &ca, &cb, &mut o);
        assert_eq!(o[0], s1);
        block_u8(Metric::L2, &ca, &cb, &mut o);
        assert_eq!(o[0], s2);
    }
}
