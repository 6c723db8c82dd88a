//! Diagonal mass matrices: lumped barycentric and mixed Voronoi
//! (Meyer, Desbrun, Schröder, Barr 2003).

use crate::geometry::TriangleGeometry;

/// Lumped mass: each vertex gets one third of the area of every incident
/// triangle.
///
/// Inputs: `n` (#V), `faces` #F by 3, `tri` #F geometries. Output: #V masses.
pub fn lumped(n: usize, faces: &[[u32; 3]], tri: &[TriangleGeometry]) -> Vec<f64> {
    let mut m = vec![0.0; n];
    for (f, t) in faces.iter().zip(tri) {
        let a = t.area / 3.0;
        for &v in f {
            m[v as usize] += a;
        }
    }
    m
}

/// Mixed Voronoi mass. Non-obtuse triangle: Voronoi area of each corner,
/// (|e_ab|² cot γ + |e_ac|² cot β)/8; obtuse triangle (some cot < 0; a right
/// angle is not obtuse): half the area to the obtuse corner, a quarter to the
/// other two.
///
/// Inputs/outputs as [`lumped`].
pub fn voronoi(n: usize, faces: &[[u32; 3]], tri: &[TriangleGeometry]) -> Vec<f64> {
    let mut m = vec![0.0; n];
    for (f, t) in faces.iter().zip(tri) {
        let any_obtuse = t.cot.iter().any(|&c| c < 0.0);
        for c in 0..3 {
            let part = if any_obtuse {
                if t.cot[c] < 0.0 {
                    t.area / 2.0
                } else {
                    t.area / 4.0
                }
            } else {
                let a = (c + 1) % 3;
                let b = (c + 2) % 3;
                (t.l2[b] * t.cot[b] + t.l2[a] * t.cot[a]) / 8.0
            };
            m[f[c] as usize] += part;
        }
    }
    m
}
