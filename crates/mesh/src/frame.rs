//! The principal frame of a surface: its area-weighted centroid and second
//! moments, and the eigen decomposition of a symmetric 3 × 3 matrix. The
//! working resolution's canonical pose and the thumbnails' views both stand
//! on it, each with its own rule for the axes' signs.
//!
//! Moments are exact integrals over each triangle (not vertex sums), so
//! they do not depend on how finely or evenly the surface is meshed.

// `!(x > 0.0)` is also true for NaN, which the guard must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use crate::vector::{sub, triangle_area, Vec3};

/// The zeroth, first and second area moments of a triangle mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct AreaMoments {
    /// Each face's area (#F).
    pub areas: Vec<f64>,
    /// Their sum.
    pub area: f64,
    /// The area-weighted centroid.
    pub centre: Vec3,
    /// ∫ (p − c)(p − c)ᵀ dA over the surface (not divided by the area).
    pub second: [[f64; 3]; 3],
}

/// The area moments of the triangles `faces` (#F by 3) over `vertices`
/// (#V by 3); `None` when the total area is not positive.
///
/// Over one triangle with corners d₀, d₁, d₂ relative to the centroid (s
/// their sum), ∫ d dᵀ dA = A/12 · (Σ dᵢ dᵢᵀ + s sᵀ).
pub fn area_moments(vertices: &[Vec3], faces: &[[u32; 3]]) -> Option<AreaMoments> {
    let v = vertices;
    let mut areas: Vec<f64> = Vec::with_capacity(faces.len());
    let mut area = 0.0;
    let mut c = [0.0f64; 3];
    for f in faces {
        let (a, b, d) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
        let w = triangle_area(a, b, d);
        areas.push(w);
        area += w;
        for k in 0..3 {
            c[k] += w * (a[k] + b[k] + d[k]) / 3.0;
        }
    }
    if !(area > 0.0) {
        return None;
    }
    for x in c.iter_mut() {
        *x /= area;
    }
    let mut cov = [[0.0f64; 3]; 3];
    for (f, &w) in faces.iter().zip(&areas) {
        let p = [v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]].map(|q| sub(q, c));
        let s = [0, 1, 2].map(|k| p[0][k] + p[1][k] + p[2][k]);
        for i in 0..3 {
            for j in 0..3 {
                let pp: f64 = p.iter().map(|q| q[i] * q[j]).sum();
                cov[i][j] += w * (pp + s[i] * s[j]) / 12.0;
            }
        }
    }
    Some(AreaMoments {
        areas,
        area,
        centre: c,
        second: cov,
    })
}

/// Eigenvalues (descending) and unit eigenvectors of a symmetric 3 × 3
/// matrix, by cyclic Jacobi rotations.
pub fn symmetric_eigen3(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let scale = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * scale || off == 0.0 {
            break;
        }
        for (p, r) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][r] == 0.0 {
                continue;
            }
            let theta = (a[r][r] - a[p][p]) / (2.0 * a[p][r]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let cs = 1.0 / (t * t + 1.0).sqrt();
            let sn = t * cs;
            for k in 0..3 {
                let (akp, akr) = (a[k][p], a[k][r]);
                a[k][p] = cs * akp - sn * akr;
                a[k][r] = sn * akp + cs * akr;
            }
            for k in 0..3 {
                let (apk, ark) = (a[p][k], a[r][k]);
                a[p][k] = cs * apk - sn * ark;
                a[r][k] = sn * apk + cs * ark;
            }
            for row in q.iter_mut() {
                let (qp, qr) = (row[p], row[r]);
                row[p] = cs * qp - sn * qr;
                row[r] = sn * qp + cs * qr;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| a[j][j].total_cmp(&a[i][i]));
    let vals = idx.map(|i| a[i][i]);
    let vecs = idx.map(|i| [q[0][i], q[1][i], q[2][i]]);
    (vals, vecs)
}
