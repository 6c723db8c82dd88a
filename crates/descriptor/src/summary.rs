//! The compact per-shape summary the store keeps, so that a new vocabulary can
//! re-encode every shape without its mesh or a new eigen solve.
//!
//! Both bags are sums over vertices of functions of θ(x), the soft assignment
//! of the vertex's signature:
//!   f = Σ_x a(x) θ(x),    F = Σ_j e^(−λ_j t) (Σ_x a(x) φ_j(x) θ(x)) (…)ᵀ.
//! If the vertices are grouped into S micro-clusters s in signature space,
//! small enough that θ barely varies inside one, then with a_s = Σ_{x∈s} a(x),
//! p_s the area-weighted mean signature and b_sj = Σ_{x∈s} a(x) φ_j(x):
//!   f ≈ Σ_s a_s θ(p_s),    F ≈ Σ_j e^(−λ_j t) (Σ_s b_sj θ(p_s)) (…)ᵀ.
//! Nothing here needs spatial compactness: only θ must be nearly constant
//! within a micro-cluster. The summary keeps a_s, p_s and b_s for the
//! eigenpairs the heat kernel still sees at the smallest supported time.

use faer::{Accum, Mat, Par};
use heatseek_spectral::simd::matmul;

use crate::bag::spatial_bag;
use crate::kmeans::{kmeans, KMeansOptions};
use crate::{
    BagOfFeatures, DescriptorError, PointSet, SignatureParams, SpatialBag, Spectrum, Vocabulary,
};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SummaryParams {
    /// S, the number of micro-clusters.
    pub points: usize,
    /// Smallest SS-BoF diffusion time a re-encoding may use.
    pub min_time: f64,
    /// Eigenpairs with e^(−λ·min_time) below this are dropped.
    pub heat_tolerance: f64,
    pub seed: u64,
}

impl Default for SummaryParams {
    fn default() -> Self {
        SummaryParams {
            points: 256,
            min_time: 256.0,
            heat_tolerance: 1e-8,
            seed: 0x5eed,
        }
    }
}

/// What a shape needs to be re-encoded under any vocabulary of its signature.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShapeSummary {
    pub signature: SignatureParams,
    /// S micro-cluster areas a_s (normalized area).
    pub areas: Vec<f32>,
    /// S by D mean signatures p_s, row-major.
    pub descriptors: Vec<f32>,
    /// k' eigenvalues kept (normalized).
    pub eigenvalues: Vec<f64>,
    /// S by k' row-major: b_sj = Σ_{x∈s} a(x) φ_j(x).
    pub spectral: Vec<f32>,
}

impl ShapeSummary {
    /// The area-weighted mean signature of the shape, Σ_s a_s p_s / Σ_s a_s
    /// (length D): one vector that two tessellations of one surface should
    /// share.
    pub fn mean_signature(&self) -> Vec<f64> {
        let d = self.descriptors.len() / self.areas.len().max(1);
        let total: f64 = self.areas.iter().map(|&a| a as f64).sum();
        (0..d)
            .map(|j| {
                self.areas
                    .iter()
                    .enumerate()
                    .map(|(c, &a)| a as f64 * self.descriptors[c * d + j] as f64)
                    .sum::<f64>()
                    / total
            })
            .collect()
    }

    /// Groups the valid vertices of a shape into micro-clusters of its
    /// signatures `descriptors` (#V by D) by weighted k-means (weights: vertex
    /// areas).
    pub fn build(
        spectrum: &Spectrum,
        descriptors: &PointSet,
        signature: &SignatureParams,
        params: &SummaryParams,
    ) -> Result<ShapeSummary, DescriptorError> {
        let d = descriptors.dim;
        let weights: Vec<f64> = (0..spectrum.len())
            .map(|x| {
                if spectrum.valid[x] {
                    spectrum.mass[x]
                } else {
                    0.0
                }
            })
            .collect();
        let usable = weights.iter().filter(|&&w| w > 0.0).count();
        if usable == 0 {
            return Err(DescriptorError::EmptySpectrum);
        }
        let s = params.points.min(usable);
        // k-means (its seeding) depends on the order of the points; order
        // them by their signatures (rounded to 1e-9, then exactly), which do
        // not depend on how the mesh's vertices were numbered, so that a
        // renumbered copy of a mesh gets the same micro-clusters.
        let key = |x: usize| -> Vec<i64> {
            descriptors
                .row(x)
                .iter()
                .map(|v| (v * 1e9).round() as i64)
                .collect()
        };
        let mut order: Vec<usize> = (0..descriptors.len()).collect();
        let keys: Vec<Vec<i64>> = order.iter().map(|&x| key(x)).collect();
        order.sort_by(|&a, &b| {
            keys[a].cmp(&keys[b]).then_with(|| {
                descriptors
                    .row(a)
                    .iter()
                    .zip(descriptors.row(b))
                    .fold(std::cmp::Ordering::Equal, |o, (x, y)| {
                        o.then(x.total_cmp(y))
                    })
            })
        });
        let mut sorted = PointSet::zeros(order.len(), d);
        for (i, &x) in order.iter().enumerate() {
            sorted.row_mut(i).copy_from_slice(descriptors.row(x));
        }
        let sorted_weights: Vec<f64> = order.iter().map(|&x| weights[x]).collect();
        let km_sorted = kmeans(
            &sorted,
            &sorted_weights,
            &KMeansOptions {
                k: s,
                restarts: 1,
                max_iterations: 25,
                tolerance: 1e-4,
                seed: params.seed,
            },
        )?;
        let mut assignment = vec![0u32; order.len()];
        for (i, &x) in order.iter().enumerate() {
            assignment[x] = km_sorted.assignment[i];
        }
        let k = spectrum
            .pairs_above(params.min_time, params.heat_tolerance)
            .clamp(1, spectrum.eigenvalues.len());
        let mut areas = vec![0.0f64; s];
        let mut means = vec![0.0f64; s * d];
        let mut b = vec![0.0f64; s * k];
        for (x, &w) in weights.iter().enumerate() {
            if w <= 0.0 {
                continue;
            }
            let c = assignment[x] as usize;
            areas[c] += w;
            for (m, p) in means[c * d..(c + 1) * d].iter_mut().zip(descriptors.row(x)) {
                *m += w * p;
            }
            for j in 0..k {
                b[c * k + j] += w * spectrum.eigenvectors[(x, j)];
            }
        }
        for c in 0..s {
            if areas[c] > 0.0 {
                means[c * d..(c + 1) * d]
                    .iter_mut()
                    .for_each(|m| *m /= areas[c]);
            }
        }
        Ok(ShapeSummary {
            signature: signature.clone(),
            areas: areas.iter().map(|&a| a as f32).collect(),
            descriptors: means.iter().map(|&m| m as f32).collect(),
            eigenvalues: spectrum.eigenvalues[..k].to_vec(),
            spectral: b.iter().map(|&v| v as f32).collect(),
        })
    }

    /// S.
    pub fn len(&self) -> usize {
        self.areas.len()
    }

    pub fn is_empty(&self) -> bool {
        self.areas.is_empty()
    }

    /// The micro-cluster signatures and areas, as vocabulary training points
    /// (weights sum to 1 per shape, so every shape counts the same).
    pub fn training_points(&self) -> (PointSet, Vec<f64>) {
        let d = self.signature.dim();
        let data = self.descriptors.iter().map(|&v| v as f64).collect();
        let total: f64 = self.areas.iter().map(|&a| a as f64).sum();
        let w = self
            .areas
            .iter()
            .map(|&a| a as f64 / total.max(f64::MIN_POSITIVE))
            .collect();
        (PointSet { dim: d, data }, w)
    }

    /// BoF and SS-BoF (diffusion time `t`) under `vocab`, from the summary.
    pub fn encode(
        &self,
        vocab: &Vocabulary,
        t: f64,
    ) -> Result<(BagOfFeatures, SpatialBag), DescriptorError> {
        let d = self.signature.dim();
        if vocab.centers.dim != d {
            return Err(DescriptorError::DimensionMismatch {
                expected: vocab.centers.dim,
                got: d,
            });
        }
        let (s, v, k) = (self.len(), vocab.words(), self.eigenvalues.len());
        // Θ (S by V): the soft assignment of each micro-cluster's signature.
        let mut theta_all = Mat::<f64>::zeros(s, v);
        let mut theta = vec![0.0; v];
        let mut p = vec![0.0; d];
        let mut f = vec![0.0; v];
        for c in 0..s {
            for (dst, &src) in p.iter_mut().zip(&self.descriptors[c * d..(c + 1) * d]) {
                *dst = src as f64;
            }
            vocab.soft_assign(&p, &mut theta);
            let a = self.areas[c] as f64;
            for i in 0..v {
                f[i] += theta[i] * a;
                theta_all[(c, i)] = theta[i];
            }
        }
        // B (S by k') and BW = Θᵀ·B (V by k'): one matrix product instead of
        // S rank-one updates (measured 2.4x faster per shape at V = 48).
        let b = Mat::<f64>::from_fn(s, k, |c, j| self.spectral[c * k + j] as f64);
        let mut bw = Mat::<f64>::zeros(v, k);
        matmul(
            bw.as_mut(),
            Accum::Replace,
            theta_all.transpose(),
            b.as_ref(),
            1.0,
            Par::Seq,
        );
        Ok((BagOfFeatures(f), spatial_bag(&bw, &self.eigenvalues, t)))
    }
}
