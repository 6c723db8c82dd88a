//! The scale transformation: uniform scaling about the area centroid.

#![allow(clippy::needless_range_loop)]

use heatseek_mesh::Mesh;

use super::geometry::*;
use super::rng::Rng;

/// The scale factor of `strength` (clamped to 1..=5): `5^(s/5)` or its
/// inverse, the direction drawn from `seed` (s = 1: ×1.38 or ×0.72,
/// s = 3: ×2.63 or ×0.38, s = 5: ×5 or ×0.2).
pub fn scale_factor(strength: u32, seed: u64) -> f64 {
    let m = 5f64.powf(f64::from(strength.clamp(1, 5)) / 5.0);
    if Rng::new(seed).next_u64() & 1 == 0 {
        m
    } else {
        1.0 / m
    }
}

/// The scale transformation at `strength`: [`scale_about_centroid`] by
/// [`scale_factor`].
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V by 3, F unchanged; area × factor²
pub fn scale(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    scale_about_centroid(mesh, scale_factor(strength, seed))
}

/// Scales `mesh` by `factor` about its area-weighted centroid (the vertex
/// mean when the area is zero), so the shape stays where it was.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V by 3, F unchanged
pub fn scale_about_centroid(mesh: &Mesh, factor: f64) -> Mesh {
    if !is_valid(mesh) || !factor.is_finite() {
        return mesh.clone();
    }
    let c = centroid(mesh);
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| [0, 1, 2].map(|k| c[k] + factor * (p[k] - c[k])))
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}
