//! Cotangent stiffness matrix L (positive semidefinite convention, L = −Δ).
//!
//! L_ij = −(cot α_ij + cot β_ij)/2 for an edge ij, summed over every
//! incident triangle (so non-manifold edges get all their triangles), and
//! L_ii = −Σ_j L_ij.

use crate::csc::assemble_csc;
use crate::geometry::TriangleGeometry;
use faer::sparse::SparseColMat;

/// Assembles the stiffness matrix.
///
/// Inputs: `n` (#V), `faces` #F by 3 vertex indices, `tri` #F triangle
/// geometries (corner cotangents). Output: #V by #V symmetric CSC matrix,
/// both triangles stored, every diagonal entry present.
pub fn stiffness(
    n: usize,
    faces: &[[u32; 3]],
    tri: &[TriangleGeometry],
) -> SparseColMat<usize, f64> {
    let cap = 12 * faces.len();
    let mut rows = Vec::with_capacity(cap);
    let mut cols = Vec::with_capacity(cap);
    let mut vals = Vec::with_capacity(cap);
    for (f, t) in faces.iter().zip(tri) {
        for c in 0..3 {
            let w = 0.5 * t.cot[c];
            if w == 0.0 {
                continue;
            }
            let i = f[(c + 1) % 3] as usize;
            let j = f[(c + 2) % 3] as usize;
            if i == j {
                continue; // a self-edge carries no gradient
            }
            rows.extend_from_slice(&[i, j, i, j]);
            cols.extend_from_slice(&[j, i, i, j]);
            vals.extend_from_slice(&[-w, -w, w, w]);
        }
    }
    assemble_csc(n, &rows, &cols, &vals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{triangle_from_positions, ClampCounts};

    #[test]
    fn non_manifold_edge_sums_all_triangles() {
        // three triangles on edge (0, 1), apexes at 90 degrees around it
        let v = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 1.0, 0.0],
            [0.5, -1.0, 0.0],
            [0.5, 0.0, 1.0],
        ];
        let f = [[0u32, 1, 2], [1, 0, 3], [0, 1, 4]];
        let mut c = ClampCounts::default();
        let tri: Vec<_> = f
            .iter()
            .map(|t| {
                triangle_from_positions(
                    [v[t[0] as usize], v[t[1] as usize], v[t[2] as usize]],
                    1e6,
                    &mut c,
                )
            })
            .collect();
        let l = stiffness(5, &f, &tri);
        let dense = l.as_ref().to_dense();
        // the cotangent of each apex angle, computed directly
        let cot_apex = |apex: [f64; 3]| {
            let a = [v[0][0] - apex[0], v[0][1] - apex[1], v[0][2] - apex[2]];
            let b = [v[1][0] - apex[0], v[1][1] - apex[1], v[1][2] - apex[2]];
            let d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            let cr = [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ];
            d / (cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]).sqrt()
        };
        let expect = -0.5 * (cot_apex(v[2]) + cot_apex(v[3]) + cot_apex(v[4]));
        assert!((dense[(0, 1)] - expect).abs() < 1e-14);
        assert!((dense[(1, 0)] - expect).abs() < 1e-14);
        // rows sum to zero, symmetric
        for i in 0..5 {
            let s: f64 = (0..5).map(|j| dense[(i, j)]).sum();
            assert!(s.abs() < 1e-14);
            for j in 0..5 {
                assert_eq!(dense[(i, j)], dense[(j, i)]);
            }
        }
        assert_eq!(crate::boundary::edge_incidence(5, &f).non_manifold_edges, 1);
    }
}
