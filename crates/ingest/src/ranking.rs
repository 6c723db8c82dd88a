//! How bags are compared at search time: the normalization applied to a
//! stored BoF / SS-BoF before it enters the L1 index, and average query
//! expansion. Both are ranking choices, not part of a vocabulary version:
//! the store keeps the raw bags of eq. 6 and eq. 8, so changing them needs
//! no re-encoding (only a restart).
//!
//! Why (the retrieval-quality study in README):
//! - Raw bags compared by L1 are dominated by the few words that cover most
//!   of a shape's area. The Hellinger map √(f/‖f‖₁), the lesson of image
//!   retrieval ("RootSIFT", Arandjelović and Zisserman 2012), gives the rare
//!   words — limbs, tips — a say; with L1 on the result it is a monotone
//!   variant of the Hellinger kernel.
//! - Average query expansion ("Total Recall", Chum et al. 2007, the paper's
//!   reference [6] analogy): the query's vector is averaged with those of its
//!   `query_expansion` nearest shapes, and the library is ranked again by the
//!   distance to that average. A partial or welded query is pulled toward
//!   the complete members of its class, which is where the paper's pipeline
//!   loses most.

use serde::{Deserialize, Serialize};

/// The map applied to a bag (BoF, or the upper triangle of SS-BoF) before
/// L1 comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BagNormalization {
    /// The bag as eq. 6 / eq. 8 define it (the paper).
    None,
    /// f / ‖f‖₁.
    L1,
    /// √(f / ‖f‖₁) (negative round-off entries count as 0).
    #[default]
    Hellinger,
}

/// `[ranking]` in the configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RankingParams {
    pub bag_normalization: BagNormalization,
    /// Nearest shapes averaged into the query (0: no query expansion), at
    /// most a quarter of the library. Not applied to Shape DNA, the paper's
    /// baseline. 4 rather than the study's half-1 best of 8 (10.17% against
    /// 10.03% EER, within the vocabulary-seed spread): a class smaller than
    /// the expansion pulls strangers in.
    pub query_expansion: usize,
}

impl Default for RankingParams {
    fn default() -> Self {
        RankingParams {
            bag_normalization: BagNormalization::Hellinger,
            query_expansion: 4,
        }
    }
}

impl RankingParams {
    /// The paper's comparison: raw bags, no expansion.
    pub fn paper() -> Self {
        RankingParams {
            bag_normalization: BagNormalization::None,
            query_expansion: 0,
        }
    }
}

/// The vector the index compares for `bag` (length unchanged).
pub fn normalize_bag(bag: &[f32], normalization: BagNormalization) -> Vec<f32> {
    match normalization {
        BagNormalization::None => bag.to_vec(),
        BagNormalization::L1 | BagNormalization::Hellinger => {
            let total: f64 = bag.iter().map(|&v| v.max(0.0) as f64).sum();
            if total <= 0.0 {
                return vec![0.0; bag.len()];
            }
            bag.iter()
                .map(|&v| {
                    let p = v.max(0.0) as f64 / total;
                    if normalization == BagNormalization::Hellinger {
                        p.sqrt() as f32
                    } else {
                        p as f32
                    }
                })
                .collect()
        }
    }
}

/// Average query expansion: (q + Σ neighbours) / (1 + #neighbours).
pub fn expand_query<'a>(
    query: &[f32],
    neighbours: impl IntoIterator<Item = &'a [f32]>,
) -> Vec<f32> {
    let mut sum: Vec<f64> = query.iter().map(|&v| v as f64).collect();
    let mut count = 1usize;
    for n in neighbours {
        for (s, &v) in sum.iter_mut().zip(n) {
            *s += v as f64;
        }
        count += 1;
    }
    sum.iter().map(|&s| (s / count as f64) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hellinger_is_the_root_of_the_distribution() {
        let v = normalize_bag(&[1.0, 3.0, 0.0, -1e-9], BagNormalization::Hellinger);
        assert!((v[0] - 0.5).abs() < 1e-6);
        assert!((v[1] - 0.75f32.sqrt()).abs() < 1e-6);
        assert_eq!(v[2], 0.0);
        assert_eq!(v[3], 0.0);
        // Unit L2 norm: the Hellinger map lands on the sphere.
        let n: f32 = v.iter().map(|x| x * x).sum();
        assert!((n - 1.0).abs() < 1e-6);
        // Invariant to the bag's total (a shape's area normalization).
        assert_eq!(
            normalize_bag(&[2.0, 6.0, 0.0, 0.0], BagNormalization::Hellinger),
            v
        );
    }

    #[test]
    fn none_keeps_the_bag_and_empty_bags_stay_zero() {
        assert_eq!(
            normalize_bag(&[2.0, 1.0], BagNormalization::None),
            vec![2.0, 1.0]
        );
        assert_eq!(
            normalize_bag(&[0.0, 0.0], BagNormalization::L1),
            vec![0.0, 0.0]
        );
        let l1 = normalize_bag(&[2.0, 6.0], BagNormalization::L1);
        assert_eq!(l1, vec![0.25, 0.75]);
    }

    #[test]
    fn expansion_averages() {
        let q = [0.0f32, 3.0];
        let a = [3.0f32, 0.0];
        let b = [0.0f32, 0.0];
        assert_eq!(expand_query(&q, [&a[..], &b[..]]), vec![1.0, 1.0]);
        assert_eq!(expand_query(&q, std::iter::empty()), vec![0.0, 3.0]);
    }
}
