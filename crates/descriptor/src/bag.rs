//! Bags of geometric words: the bag of features (eq. 6) and the
//! spatially-sensitive bag of features (eq. 8), with their L1 distances
//! (eq. 7 and 9).

use faer::{Accum, Mat, Par};
use heatseek_spectral::simd::matmul;

use crate::{DescriptorError, PointSet, Spectrum, Vocabulary};

/// f(X) = Σ_x θ(x) a(x) (eq. 6): V entries summing to the (normalized) area
/// of the valid vertices.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BagOfFeatures(pub Vec<f64>);

impl BagOfFeatures {
    /// d_BoF = ‖f(X) − f(Y)‖₁ (eq. 7).
    pub fn distance(&self, other: &BagOfFeatures) -> f64 {
        l1(&self.0, &other.0)
    }
}

/// F(X) = Θᵀ A K_t A Θ (eq. 8), a V×V symmetric matrix, stored as its upper
/// triangle row by row with the off-diagonal entries doubled, so that the L1
/// distance of two packed vectors is exactly eq. 9's sum over all V² entries.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SpatialBag {
    pub words: usize,
    /// V(V+1)/2 entries.
    pub packed: Vec<f64>,
}

impl SpatialBag {
    /// Packs a symmetric V×V matrix.
    pub fn from_matrix(f: &Mat<f64>) -> SpatialBag {
        let v = f.nrows();
        let mut packed = Vec::with_capacity(v * (v + 1) / 2);
        for i in 0..v {
            packed.push(f[(i, i)]);
            for j in i + 1..v {
                // Symmetric in exact arithmetic; average the round-off away.
                packed.push(f[(i, j)] + f[(j, i)]);
            }
        }
        SpatialBag { words: v, packed }
    }

    /// Entry (i, j) of the full matrix.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (a, b) = (i.min(j), i.max(j));
        // Offset of row a in the packed upper triangle: Σ_{r<a} (V − r).
        let off = a * (2 * self.words - a + 1) / 2;
        let v = self.packed[off + (b - a)];
        if a == b {
            v
        } else {
            v / 2.0
        }
    }

    /// d_SS-BoF = Σ_ij |F(X)_ij − F(Y)_ij| (eq. 9).
    pub fn distance(&self, other: &SpatialBag) -> f64 {
        l1(&self.packed, &other.packed)
    }
}

fn l1(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

/// Both bags of one shape from its full eigenbasis (the exact computation;
/// [`crate::ShapeSummary::encode`] approximates it from the compact summary).
///
/// Inputs: `spectrum` (#V vertices, k pairs), `descriptors` #V by D (the
/// signature the vocabulary was trained in), the vocabulary, and the heat
/// diffusion time `t` of SS-BoF. F is computed as
/// (Θᵀ A Φ) diag(e^(−λt)) (Φᵀ A Θ), O(#V·V·k), never as a #V×#V kernel.
pub fn encode(
    spectrum: &Spectrum,
    descriptors: &PointSet,
    vocab: &Vocabulary,
    t: f64,
) -> Result<(BagOfFeatures, SpatialBag), DescriptorError> {
    let theta = vocab.assign_all(descriptors, &spectrum.valid)?;
    let n = spectrum.len();
    let v = vocab.words();
    let mut f = vec![0.0; v];
    for x in 0..n {
        let a = spectrum.mass[x];
        for (i, fi) in f.iter_mut().enumerate() {
            *fi += theta[(x, i)] * a;
        }
    }
    // Only the pairs the heat kernel still sees at time t matter.
    let k = spectrum
        .pairs_above(t, 1e-16)
        .max(1)
        .min(spectrum.eigenvalues.len());
    let a_phi = Mat::from_fn(n, k, |x, j| {
        spectrum.mass[x] * spectrum.eigenvectors[(x, j)]
    });
    let mut b = Mat::<f64>::zeros(v, k);
    matmul(
        b.as_mut(),
        Accum::Replace,
        theta.transpose(),
        a_phi.as_ref(),
        1.0,
        Par::Seq,
    );
    Ok((
        BagOfFeatures(f),
        spatial_bag(&b, &spectrum.eigenvalues[..k], t),
    ))
}

/// F = B diag(e^(−λt)) Bᵀ for B = Θᵀ A Φ (V by k).
pub(crate) fn spatial_bag(b: &Mat<f64>, eigenvalues: &[f64], t: f64) -> SpatialBag {
    let (v, k) = (b.nrows(), b.ncols());
    let be = Mat::from_fn(v, k, |i, j| b[(i, j)] * (-eigenvalues[j] * t).exp());
    let mut f = Mat::<f64>::zeros(v, v);
    matmul(
        f.as_mut(),
        Accum::Replace,
        be.as_ref(),
        b.transpose(),
        1.0,
        Par::Seq,
    );
    SpatialBag::from_matrix(&f)
}
