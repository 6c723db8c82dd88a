//! The geometric vocabulary (Sec. 3.3): cluster centres of point signatures
//! pooled from many shapes, and the soft quantization of eq. 5.

use faer::Mat;

use crate::kmeans::{kmeans, KMeansOptions};
use crate::points::dist2;
use crate::{DescriptorError, PointSet, SignatureParams};

/// How σ of the soft assignment is chosen. The paper states it twice,
/// differently.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SigmaRule {
    /// "twice the median distance between the cluster centers" (Sec. 3.3).
    CenterDistance,
    /// "twice the median size of the clusters" (Sec. 4): size = RMS distance of
    /// a cluster's members to its centre.
    ClusterSize,
    /// σ → 0: each vertex votes for its nearest word only.
    Hard,
}

/// Training parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VocabularyParams {
    /// V, the number of geometric words.
    pub words: usize,
    pub sigma_rule: SigmaRule,
    /// The factor in front of the median ("twice").
    pub sigma_factor: f64,
    /// At most this many training points (drawn in proportion to area).
    pub max_samples: usize,
    pub restarts: usize,
    pub seed: u64,
}

impl Default for VocabularyParams {
    fn default() -> Self {
        VocabularyParams {
            words: 48,
            // Soft, σ twice the median cluster size (Sec. 4): with the
            // working resolution it ranked better than hard words on the
            // study's first half (SS-BoF "All" EER 9.39% against 9.62%,
            // mean of three vocabulary seeds; hard had won at full
            // resolution), and it gives different shapes different bags
            // (hard words put every near-spherical model in one word).
            sigma_rule: SigmaRule::ClusterSize,
            sigma_factor: 2.0,
            max_samples: 100_000,
            restarts: 4,
            seed: 0x5eed,
        }
    }
}

/// A trained vocabulary: V words in the space of one point signature.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Vocabulary {
    /// V by D centres.
    pub centers: PointSet,
    /// Width of the soft assignment; 0 for hard assignment.
    pub sigma: f64,
    pub sigma_rule: SigmaRule,
    /// The signature the words live in (queries must use the same).
    pub signature: SignatureParams,
    /// Training points used and the final k-means inertia (Σ w·d², weights
    /// summing to 1).
    pub training_points: usize,
    pub inertia: f64,
}

impl Vocabulary {
    /// Trains on pooled signatures `samples` (N by D) with `weights` (N, e.g.
    /// each vertex's share of its shape's area, so that dense meshes do not
    /// dominate). More than `max_samples` points are thinned by systematic
    /// sampling in proportion to weight (deterministic).
    pub fn train(
        samples: &PointSet,
        weights: &[f64],
        signature: SignatureParams,
        params: &VocabularyParams,
    ) -> Result<Vocabulary, DescriptorError> {
        if samples.dim != signature.dim() {
            return Err(DescriptorError::DimensionMismatch {
                expected: signature.dim(),
                got: samples.dim,
            });
        }
        let (points, w) = thin(samples, weights, params.max_samples);
        let km = kmeans(
            &points,
            &w,
            &KMeansOptions {
                k: params.words,
                restarts: params.restarts,
                seed: params.seed,
                ..KMeansOptions::default()
            },
        )?;
        let total_w: f64 = w.iter().sum();
        let sigma = match params.sigma_rule {
            SigmaRule::Hard => 0.0,
            SigmaRule::CenterDistance => {
                let mut d = Vec::new();
                for a in 0..km.centers.len() {
                    for b in a + 1..km.centers.len() {
                        d.push(dist2(km.centers.row(a), km.centers.row(b)).sqrt());
                    }
                }
                params.sigma_factor * median(&mut d)
            }
            SigmaRule::ClusterSize => {
                let k = km.centers.len();
                let (mut s, mut m) = (vec![0.0; k], vec![0.0; k]);
                for (i, &c) in km.assignment.iter().enumerate() {
                    let c = c as usize;
                    s[c] += w[i] * dist2(points.row(i), km.centers.row(c));
                    m[c] += w[i];
                }
                let mut sizes: Vec<f64> = (0..k)
                    .filter(|&c| m[c] > 0.0)
                    .map(|c| (s[c] / m[c]).sqrt())
                    .collect();
                params.sigma_factor * median(&mut sizes)
            }
        };
        Ok(Vocabulary {
            centers: km.centers,
            sigma,
            sigma_rule: params.sigma_rule,
            signature,
            training_points: points.len(),
            inertia: km.inertia / total_w.max(f64::MIN_POSITIVE),
        })
    }

    /// V.
    pub fn words(&self) -> usize {
        self.centers.len()
    }

    /// Soft quantization (eq. 5): θ_i(x) ∝ exp(−‖p(x) − p_i‖² / (2σ²)),
    /// ‖θ(x)‖₁ = 1; the nearest word alone when σ = 0. `theta` has V entries.
    pub fn soft_assign(&self, p: &[f64], theta: &mut [f64]) {
        let mut dmin = f64::INFINITY;
        let mut imin = 0;
        for (i, c) in self.centers.rows().enumerate() {
            let d = dist2(p, c);
            theta[i] = d;
            if d < dmin {
                dmin = d;
                imin = i;
            }
        }
        if self.sigma <= 0.0 {
            theta.iter_mut().for_each(|t| *t = 0.0);
            theta[imin] = 1.0;
            return;
        }
        // Subtracting the smallest distance cancels in the normalization and
        // keeps the exponentials away from underflow.
        let s = 1.0 / (2.0 * self.sigma * self.sigma);
        let mut total = 0.0;
        for t in theta.iter_mut() {
            *t = (-(*t - dmin) * s).exp();
            total += *t;
        }
        theta.iter_mut().for_each(|t| *t /= total);
    }

    /// Θ, #V by V: θ(x) of every vertex; rows of invalid vertices are 0.
    pub fn assign_all(
        &self,
        descriptors: &PointSet,
        valid: &[bool],
    ) -> Result<Mat<f64>, DescriptorError> {
        if descriptors.dim != self.centers.dim {
            return Err(DescriptorError::DimensionMismatch {
                expected: self.centers.dim,
                got: descriptors.dim,
            });
        }
        let v = self.words();
        let mut theta = Mat::<f64>::zeros(descriptors.len(), v);
        let mut row = vec![0.0; v];
        for x in 0..descriptors.len() {
            if valid[x] {
                self.soft_assign(descriptors.row(x), &mut row);
                for (i, &t) in row.iter().enumerate() {
                    theta[(x, i)] = t;
                }
            }
        }
        Ok(theta)
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// At most `max` points, drawn by systematic sampling in proportion to
/// weight (each drawn point gets weight 1/max); all points when fewer.
fn thin(points: &PointSet, weights: &[f64], max: usize) -> (PointSet, Vec<f64>) {
    let usable = weights.iter().filter(|&&w| w > 0.0).count();
    if usable <= max || max == 0 {
        return (points.clone(), weights.to_vec());
    }
    let total: f64 = weights.iter().sum();
    let step = total / max as f64;
    let mut out = PointSet::new(points.dim);
    let mut next = 0.5 * step;
    let mut acc = 0.0;
    for (i, &w) in weights.iter().enumerate() {
        acc += w;
        while acc > next && out.len() < max {
            out.push(points.row(i));
            next += step;
        }
    }
    let n = out.len();
    (out, vec![1.0 / n as f64; n])
}
