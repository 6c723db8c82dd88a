//! Weighted k-means with k-means++ seeding and restarts, deterministic for a
//! seed: the vocabulary of geometric words (Sec. 3.3) and the per-shape
//! micro-clusters of [`crate::ShapeSummary`].

use heatseek_spectral::rng::SplitMix64;

use crate::points::dist2;
use crate::{DescriptorError, PointSet};

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KMeansOptions {
    /// Number of clusters.
    pub k: usize,
    /// Independent seedings; the run of lowest inertia wins.
    pub restarts: usize,
    pub max_iterations: usize,
    /// Stop when the inertia improves by less than this fraction.
    pub tolerance: f64,
    pub seed: u64,
}

impl Default for KMeansOptions {
    fn default() -> Self {
        KMeansOptions {
            k: 48,
            restarts: 4,
            max_iterations: 100,
            tolerance: 1e-6,
            seed: 0x5eed,
        }
    }
}

/// A k-means result.
#[derive(Debug, Clone)]
pub struct KMeans {
    /// k by d cluster centres.
    pub centers: PointSet,
    /// Nearest centre of each input point.
    pub assignment: Vec<u32>,
    /// Σ w·‖x − c(x)‖².
    pub inertia: f64,
    pub iterations: usize,
}

/// Weighted k-means of `points` (N by d) with non-negative `weights` (N).
/// Points of zero weight take part in nothing.
pub fn kmeans(
    points: &PointSet,
    weights: &[f64],
    opts: &KMeansOptions,
) -> Result<KMeans, DescriptorError> {
    let usable = weights.iter().filter(|&&w| w > 0.0).count();
    if opts.k == 0 || usable < opts.k {
        return Err(DescriptorError::TooFewPoints {
            words: opts.k,
            points: usable,
        });
    }
    let mut rng = SplitMix64::new(opts.seed);
    let mut best: Option<KMeans> = None;
    for _ in 0..opts.restarts.max(1) {
        let run = lloyd(
            points,
            weights,
            seed_plus_plus(points, weights, opts.k, &mut rng),
            opts,
        );
        if best.as_ref().is_none_or(|b| run.inertia < b.inertia) {
            best = Some(run);
        }
    }
    Ok(best.expect("at least one restart"))
}

fn uniform(rng: &mut SplitMix64) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// Index drawn with probability proportional to `p` (not all zero).
fn draw(p: &[f64], total: f64, rng: &mut SplitMix64) -> usize {
    let mut r = uniform(rng) * total;
    for (i, &v) in p.iter().enumerate() {
        r -= v;
        if r < 0.0 && v > 0.0 {
            return i;
        }
    }
    p.iter().rposition(|&v| v > 0.0).unwrap_or(0)
}

/// k-means++ (Arthur and Vassilvitskii 2007), weighted: each next centre is
/// drawn with probability ∝ w·D², D the distance to the nearest centre so far.
fn seed_plus_plus(points: &PointSet, weights: &[f64], k: usize, rng: &mut SplitMix64) -> PointSet {
    let n = points.len();
    let mut centers = PointSet::new(points.dim);
    let total_w: f64 = weights.iter().sum();
    let first = draw(weights, total_w, rng);
    centers.push(points.row(first));
    let mut d2: Vec<f64> = (0..n)
        .map(|i| dist2(points.row(i), points.row(first)))
        .collect();
    let mut p: Vec<f64> = vec![0.0; n];
    while centers.len() < k {
        for i in 0..n {
            p[i] = weights[i] * d2[i];
        }
        let total: f64 = p.iter().sum();
        // All remaining mass sits on the centres already chosen: duplicate
        // points; take any weighted point not yet a centre.
        let next = if total > 0.0 {
            draw(&p, total, rng)
        } else {
            draw(weights, total_w, rng)
        };
        centers.push(points.row(next));
        let c = centers.len() - 1;
        for (i, d) in d2.iter_mut().enumerate() {
            *d = d.min(dist2(points.row(i), centers.row(c)));
        }
    }
    centers
}

/// The nearest centre of `p` and its squared distance (the first of equal
/// ones).
///
/// The assignment step is most of a shape summary's cost (S = 256 centres
/// for each of about 4,000 vertices, 25 iterations: 40% of a search by
/// model). For the usual signature lengths the distance loop is unrolled
/// over a fixed dimension; it sums the same terms in the same order as
/// [`dist2`], so the result is bitwise the same.
fn nearest(p: &[f64], centers: &PointSet) -> (u32, f64) {
    match p.len() {
        4 => nearest_fixed::<4>(p, centers),
        6 => nearest_fixed::<6>(p, centers),
        8 => nearest_fixed::<8>(p, centers),
        10 => nearest_fixed::<10>(p, centers),
        12 => nearest_fixed::<12>(p, centers),
        16 => nearest_fixed::<16>(p, centers),
        _ => nearest_any(p, centers),
    }
}

fn nearest_any(p: &[f64], centers: &PointSet) -> (u32, f64) {
    let mut best = (0u32, f64::INFINITY);
    for (c, row) in centers.rows().enumerate() {
        let d = dist2(p, row);
        if d < best.1 {
            best = (c as u32, d);
        }
    }
    best
}

fn nearest_fixed<const D: usize>(p: &[f64], centers: &PointSet) -> (u32, f64) {
    let p: [f64; D] = p.try_into().expect("point of dimension D");
    let mut best = (0u32, f64::INFINITY);
    for (c, row) in centers.data.chunks_exact(D).enumerate() {
        // -0.0 is the start of f64's iterator sum, as in `dist2`
        let mut d = -0.0f64;
        for i in 0..D {
            let t = p[i] - row[i];
            d += t * t;
        }
        if d < best.1 {
            best = (c as u32, d);
        }
    }
    best
}

fn lloyd(
    points: &PointSet,
    weights: &[f64],
    mut centers: PointSet,
    opts: &KMeansOptions,
) -> KMeans {
    let (n, d, k) = (points.len(), points.dim, centers.len());
    let mut assignment = vec![0u32; n];
    let mut inertia = f64::INFINITY;
    let mut iterations = 0;
    for it in 0..opts.max_iterations.max(1) {
        iterations = it + 1;
        let mut new_inertia = 0.0;
        let mut far = (0usize, -1.0);
        for i in 0..n {
            let (c, dd) = nearest(points.row(i), &centers);
            assignment[i] = c;
            new_inertia += weights[i] * dd;
            if weights[i] > 0.0 && weights[i] * dd > far.1 {
                far = (i, weights[i] * dd);
            }
        }
        // Weighted means.
        let mut sums = vec![0.0; k * d];
        let mut mass = vec![0.0; k];
        for i in 0..n {
            let c = assignment[i] as usize;
            let w = weights[i];
            if w > 0.0 {
                mass[c] += w;
                for (s, x) in sums[c * d..(c + 1) * d].iter_mut().zip(points.row(i)) {
                    *s += w * x;
                }
            }
        }
        for c in 0..k {
            if mass[c] > 0.0 {
                for (dst, s) in centers.row_mut(c).iter_mut().zip(&sums[c * d..(c + 1) * d]) {
                    *dst = s / mass[c];
                }
            } else {
                // An empty cluster takes the point worst served so far.
                centers.row_mut(c).copy_from_slice(points.row(far.0));
                far.1 = -1.0;
            }
        }
        let improved = inertia - new_inertia;
        inertia = new_inertia;
        if improved.abs() <= opts.tolerance * new_inertia.max(f64::MIN_POSITIVE) {
            break;
        }
    }
    // Final assignment and inertia for the final centres.
    inertia = 0.0;
    for i in 0..n {
        let (c, dd) = nearest(points.row(i), &centers);
        assignment[i] = c;
        inertia += weights[i] * dd;
    }
    KMeans {
        centers,
        assignment,
        inertia,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unrolled assignment gives the same centre and the same distance,
    /// bit for bit, as the generic one, in every dimension it covers (equal
    /// centres: the first wins in both).
    #[test]
    fn unrolled_nearest_is_bitwise_the_generic_one() {
        let mut rng = SplitMix64::new(42);
        for d in [1usize, 4, 6, 8, 10, 12, 16, 20] {
            let mut centers = PointSet::new(d);
            for _ in 0..40 {
                let c: Vec<f64> = (0..d).map(|_| 100.0 * uniform(&mut rng) - 50.0).collect();
                centers.push(&c);
            }
            let dup = centers.row(7).to_vec();
            centers.push(&dup);
            for _ in 0..200 {
                let p: Vec<f64> = (0..d).map(|_| 100.0 * uniform(&mut rng) - 50.0).collect();
                let (a, da) = nearest(&p, &centers);
                let (b, db) = nearest_any(&p, &centers);
                assert_eq!((a, da.to_bits()), (b, db.to_bits()), "dimension {d}");
            }
            let (a, _) = nearest(&dup, &centers);
            assert_eq!(a, 7, "dimension {d}: the first of equal centres");
        }
    }

    /// Well separated Gaussian-ish blobs in 3-D.
    fn blobs(seed: u64) -> (PointSet, Vec<[f64; 3]>) {
        let truth = vec![
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [0.0, 10.0, 0.0],
            [0.0, 0.0, 10.0],
            [10.0, 10.0, 10.0],
        ];
        let mut rng = SplitMix64::new(seed);
        let mut p = PointSet::new(3);
        for c in &truth {
            for _ in 0..200 {
                p.push(&[
                    c[0] + rng.uniform_pm1(),
                    c[1] + rng.uniform_pm1(),
                    c[2] + rng.uniform_pm1(),
                ]);
            }
        }
        (p, truth)
    }

    #[test]
    fn recovers_separated_clusters_and_is_deterministic() {
        let (p, truth) = blobs(7);
        let w = vec![1.0; p.len()];
        let opts = KMeansOptions {
            k: 5,
            ..Default::default()
        };
        let km = kmeans(&p, &w, &opts).unwrap();
        for t in &truth {
            let (_, d) = nearest(t, &km.centers);
            assert!(d.sqrt() < 0.3, "centre near {t:?} at {}", d.sqrt());
        }
        // Each true cluster maps to one label.
        for c in 0..5 {
            let labels: std::collections::HashSet<u32> = km.assignment[c * 200..(c + 1) * 200]
                .iter()
                .copied()
                .collect();
            assert_eq!(labels.len(), 1);
        }
        let again = kmeans(&p, &w, &opts).unwrap();
        assert_eq!(again.centers, km.centers, "same seed, same result");
    }

    #[test]
    fn weights_move_centres_and_zero_weight_points_are_ignored() {
        let mut p = PointSet::new(1);
        for x in [0.0, 1.0, 100.0] {
            p.push(&[x]);
        }
        let km = kmeans(
            &p,
            &[1.0, 3.0, 0.0],
            &KMeansOptions {
                k: 1,
                ..Default::default()
            },
        )
        .unwrap();
        assert!((km.centers.row(0)[0] - 0.75).abs() < 1e-12);
        assert!(kmeans(
            &p,
            &[1.0, 0.0, 0.0],
            &KMeansOptions {
                k: 2,
                ..Default::default()
            }
        )
        .is_err());
    }
}
