//! Compact 8-bit codes: a scalar-quantized copy of the vectors that a search
//! scans first (a quarter of the bytes of f32), to pick candidates that are
//! then re-ranked exactly.
//!
//! Quantization: x̂_d = lo_d + s · c_d with c_d = round((x_d − lo_d) / s)
//! clamped to 0..=255, lo_d the per-dimension minimum and s one step shared by
//! all dimensions (a per-dimension range / 255, see [`Codes::fit`]). A shared step makes
//! the code distance a plain integer sum, Σ|Δc| (L1) or Σ Δc² (L2), which the
//! CPU computes 32 bytes per instruction (`vpsadbw`); per-dimension steps would
//! need a weighted sum in f32 and would make the code scan compute-bound.
//!
//! Exactness does not depend on the fit: each vector keeps its exact
//! quantization error e = ‖x − x̂‖ (in the index's metric), computed at encode
//! time, so values outside the fitted range (inserted later, clamped) only
//! widen that vector's own bound. By the triangle inequality, for a query q
//! with quantization q̂ and error e_q:
//!   ‖x − q‖ ≥ ‖x̂ − q̂‖ − e − e_q = s · code_distance − e − e_q.

use crate::Metric;

/// Relative slack subtracted from every lower bound so that the f32 rounding
/// of the exact kernel (≤ about 7e-5 relative at D = 1176 in the worst case,
/// 16 lanes of ≤ 74 adds plus the lane tree) can never make a computed
/// distance fall below its bound.
const SLACK: f64 = 2e-4;

#[derive(Debug, Clone)]
pub(crate) struct Codes {
    /// lo  #D per-dimension offsets.
    lo: Vec<f64>,
    /// The shared quantization step s > 0.
    step: f64,
    /// Bytes per code row: D rounded up to a multiple of 32 with zero padding
    /// (zero in every row and in the query, so it adds nothing to a
    /// distance), so the kernel needs no scalar tail (1176 = 36·32 + 24).
    pub(crate) stride: usize,
    /// codes  #N by stride, row-major, same row order as the f32 data.
    pub(crate) codes: Vec<u8>,
    /// err  #N: each row's exact quantization error ‖x − x̂‖.
    pub(crate) err: Vec<f64>,
}

impl Codes {
    /// Fit the quantizer to data  #N by D and encode every row.
    ///
    /// lo_d is the per-dimension minimum. The shared step is chosen from a
    /// sample of rows: among the ranges spanned by the per-dimension maxima
    /// and by high quantiles (which clamp the largest values of heavy-tailed
    /// entries), the one with the least mean quantization error of the
    /// sampled rows, which is what loosens the lower bounds.
    pub(crate) fn fit(metric: Metric, dim: usize, data: &[f32]) -> Codes {
        let n = data.len() / dim;
        let mut lo = vec![f64::INFINITY; dim];
        for row in data.chunks_exact(dim) {
            for (l, &x) in lo.iter_mut().zip(row) {
                *l = l.min(x as f64);
            }
        }
        for l in lo.iter_mut() {
            if !l.is_finite() {
                // No data yet: any offset is exact; the errors say how good.
                *l = 0.0;
            }
        }
        let step = choose_step(metric, dim, data, n, &lo);
        let stride = dim.div_ceil(32) * 32;
        let mut codes = Codes {
            lo,
            step,
            stride,
            codes: vec![0; n * stride],
            err: vec![0.0; n],
        };
        use rayon::prelude::*;
        let (lo, step) = (&codes.lo, codes.step);
        codes
            .codes
            .par_chunks_mut(stride)
            .zip(codes.err.par_iter_mut())
            .zip(data.par_chunks(dim))
            .for_each(|((c, e), x)| *e = encode_into(metric, lo, step, x, c));
        codes
    }

    /// Encode v  #D into out  #stride (padding left as is: zero); returns its
    /// quantization error.
    pub(crate) fn encode(&self, metric: Metric, v: &[f32], out: &mut [u8]) -> f64 {
        encode_into(metric, &self.lo, self.step, v, out)
    }

    /// Append the code of v  #D as a new last row.
    pub(crate) fn push(&mut self, metric: Metric, v: &[f32]) {
        let n = self.codes.len();
        self.codes.resize(n + self.stride, 0);
        let e = encode_into(metric, &self.lo, self.step, v, &mut self.codes[n..]);
        self.err.push(e);
    }

    /// Replace row `row` with the code of v  #D.
    pub(crate) fn set(&mut self, metric: Metric, row: usize, v: &[f32]) {
        let w = self.stride;
        let e = encode_into(
            metric,
            &self.lo,
            self.step,
            v,
            &mut self.codes[row * w..(row + 1) * w],
        );
        self.err[row] = e;
    }

    /// Move the last row into `row` and drop the last (mirrors the f32 data).
    pub(crate) fn swap_remove(&mut self, row: usize) {
        let last = self.err.len() - 1;
        let w = self.stride;
        if row != last {
            self.codes.copy_within(last * w..(last + 1) * w, row * w);
        }
        self.codes.truncate(last * w);
        self.err.swap_remove(row);
    }

    /// A lower bound on the exact distance of row `row` to the query, given
    /// the code distance (Σ|Δc| or Σ Δc²) and the query's quantization error.
    #[inline]
    pub(crate) fn lower_bound(&self, metric: Metric, code: u32, row_err: f64, q_err: f64) -> f32 {
        let scaled = match metric {
            Metric::L1 => self.step * code as f64,
            Metric::L2 => self.step * (code as f64).sqrt(),
        };
        let raw = scaled - row_err - q_err;
        (raw - SLACK * (scaled + row_err + q_err)) as f32
    }

    pub(crate) fn memory_bytes(&self) -> usize {
        self.codes.capacity() + self.err.capacity() * 8 + self.lo.capacity() * 8
    }
}

/// Rows sampled to choose the step.
const SAMPLE_ROWS: usize = 2048;

/// The shared step for data  #N by D with offsets lo  #D (see [`Codes::fit`]).
fn choose_step(metric: Metric, dim: usize, data: &[f32], n: usize, lo: &[f64]) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let stride = n.div_ceil(SAMPLE_ROWS);
    // The sampled rows copied together first: the loop below reads them a
    // dimension at a time, which in rows kept in a mapped file
    // ([`crate::Index::keep_rows_in`]) under little page cache would read
    // each sampled page again for every dimension (at 1M rows of 1,176
    // entries in 6 GB: half a terabyte of reads).
    let copied: Vec<f32> = data
        .chunks_exact(dim)
        .step_by(stride)
        .flatten()
        .copied()
        .collect();
    let sample: Vec<&[f32]> = copied.chunks_exact(dim).collect();
    // Per-dimension sorted sampled values minus the offset.
    let mut col = vec![0f64; sample.len()];
    let quantiles = [1.0, 0.9999, 0.999, 0.995, 0.99, 0.98, 0.95, 0.9];
    let mut range = [0f64; 8];
    for d in 0..dim {
        for (c, row) in col.iter_mut().zip(&sample) {
            *c = row[d] as f64 - lo[d];
        }
        col.sort_by(f64::total_cmp);
        for (r, q) in range.iter_mut().zip(quantiles) {
            let i = ((col.len() - 1) as f64 * q).round() as usize;
            *r = r.max(col[i]);
        }
    }
    let mut best = (f64::INFINITY, 1.0);
    let mut buf = vec![0u8; dim];
    for r in range {
        if r <= 0.0 {
            continue;
        }
        let step = r / 255.0;
        let mean: f64 = sample
            .iter()
            .map(|x| encode_into(metric, lo, step, x, &mut buf))
            .sum::<f64>()
            / sample.len() as f64;
        if mean < best.0 {
            best = (mean, step);
        }
    }
    best.1
}

/// Quantize x  #D into out  #D; returns ‖x − x̂‖ in the metric (f64, so the
/// bound itself adds no rounding worth speaking of).
fn encode_into(metric: Metric, lo: &[f64], step: f64, x: &[f32], out: &mut [u8]) -> f64 {
    let mut err = 0f64;
    for ((o, &l), &v) in out.iter_mut().zip(lo).zip(x) {
        let v = v as f64;
        let c = ((v - l) / step).round().clamp(0.0, 255.0);
        *o = c as u8;
        let e = (v - (l + step * c)).abs();
        err += match metric {
            Metric::L1 => e,
            Metric::L2 => e * e,
        };
    }
    match metric {
        Metric::L1 => err,
        Metric::L2 => err.sqrt(),
    }
}
