//! The D2 shape distribution (Osada, Funkhouser, Chazelle, Dobkin 2002):
//! the distribution of the distance between two random points of the
//! surface, as a histogram over distances divided by their mean (scale
//! invariance), compared by L1. Invariant to rigid motion, mirroring and
//! scale by construction; a reference to measure the others against.

use crate::samples::surface_samples;
use crate::ExtrinsicError;

/// Parameters of [`d2`].
#[derive(Debug, Clone, PartialEq)]
pub struct D2Params {
    /// Surface points (every pair of them is one distance; the paper's
    /// 1024² samples).
    pub points: usize,
    /// Histogram bins over [0, `range`) mean distances.
    pub bins: usize,
    pub range: f64,
}

impl Default for D2Params {
    fn default() -> Self {
        D2Params {
            points: 1024,
            bins: 64,
            range: 3.0,
        }
    }
}

/// The D2 histogram of a surface.
///
/// - `vertices`  #V by 3
/// - `faces`     #F by 3
///
/// Returns `bins` values summing to 1 (area-weighted pairs; pairs beyond
/// `range` fall into the last bin).
pub fn d2(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    params: &D2Params,
) -> Result<Vec<f32>, ExtrinsicError> {
    let (points, weights) =
        surface_samples(vertices, faces, params.points.max(2)).ok_or(ExtrinsicError::NoSurface)?;
    let n = points.len();
    let dist = |i: usize, j: usize| {
        let (a, b) = (points[i], points[j]);
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let (mut sum, mut mass) = (0.0, 0.0);
    for i in 0..n {
        for j in i + 1..n {
            let w = weights[i] * weights[j];
            sum += w * dist(i, j);
            mass += w;
        }
    }
    if sum.is_nan() || sum <= 0.0 {
        return Err(ExtrinsicError::NoSurface);
    }
    let mean = sum / mass;
    let bins = params.bins.max(1);
    let mut h = vec![0.0f64; bins];
    for i in 0..n {
        for j in i + 1..n {
            let x = dist(i, j) / mean / params.range * bins as f64;
            h[(x as usize).min(bins - 1)] += weights[i] * weights[j];
        }
    }
    Ok(h.iter().map(|&v| (v / mass) as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use heatseek_mesh::shapes::{capsule, icosphere, rotation, transformed};

    fn l1(a: &[f32], b: &[f32]) -> f32 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
    }

    #[test]
    fn the_same_surface_moved_scaled_and_remeshed_keeps_its_distribution() {
        let p = D2Params::default();
        let a = d2(&icosphere(1.0, 3).vertices, &icosphere(1.0, 3).faces, &p).unwrap();
        assert!((a.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        let fine = transformed(
            &icosphere(1.0, 4),
            rotation([1.0, 2.0, 0.5], 0.8),
            3.0,
            [1.0; 3],
        );
        let b = d2(&fine.vertices, &fine.faces, &p).unwrap();
        let long = capsule(0.5, 3.0, 3);
        let c = d2(&long.vertices, &long.faces, &p).unwrap();
        // On a sphere the chord d has density d/2R² on [0, 2R] (mean 4R/3):
        // d/mean reaches 1.5, bin 32 of 64 over [0, 3), the heaviest below.
        let peak = (0..a.len()).max_by(|&i, &j| a[i].total_cmp(&a[j])).unwrap();
        assert!((29..=31).contains(&peak), "{peak}");
        assert!(a[33..].iter().sum::<f32>() < 0.01);
        assert!(
            l1(&a, &b) < 0.1 * l1(&a, &c),
            "{} {}",
            l1(&a, &b),
            l1(&a, &c)
        );
    }
}
