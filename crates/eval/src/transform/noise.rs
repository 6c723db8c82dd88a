//! The noise transformation: Gaussian displacement along the vertex
//! normals.

#![allow(clippy::needless_range_loop)]

use heatseek_mesh::Mesh;

use super::geometry::*;
use super::rng::Rng;

/// The noise level of `strength` (clamped to 1..=5): σ = 0.1·s × `mean_edge`.
pub fn noise_sigma(strength: u32, mean_edge: f64) -> f64 {
    0.1 * f64::from(strength.clamp(1, 5)) * mean_edge
}

/// The noise transformation at `strength`: [`normal_noise`] with
/// σ = [`noise_sigma`] of the mesh's [`mean_edge_length`].
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V by 3, F unchanged
pub fn noise(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    if !is_valid(mesh) {
        return mesh.clone();
    }
    normal_noise(mesh, noise_sigma(strength, mean_edge_length(mesh)), seed)
}

/// Moves every vertex along its unit area-weighted normal by an independent
/// N(0, σ²) amount (so the RMS displacement is σ, the mean absolute one
/// σ·√(2/π) ≈ 0.8σ). A vertex without a normal (no face, or only degenerate
/// ones) stays put, consuming its random number all the same.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - `sigma` standard deviation of the displacement, in mesh units
/// - returns V' #V by 3, F unchanged
pub fn normal_noise(mesh: &Mesh, sigma: f64, seed: u64) -> Mesh {
    if !is_valid(mesh) || !sigma.is_finite() {
        return mesh.clone();
    }
    let normals = vertex_normals(mesh);
    let mut rng = Rng::new(seed);
    let vertices = mesh
        .vertices
        .iter()
        .zip(&normals)
        .map(|(&p, &n)| {
            let t = sigma * rng.gaussian();
            [p[0] + t * n[0], p[1] + t * n[1], p[2] + t * n[2]]
        })
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}
