//! Faces of no area dropped from the working mesh.

use crate::vector::is_degenerate;
use crate::Mesh;

/// Drops the faces of no area ([`crate::vector::is_degenerate`]) and the
/// vertices no other face uses. Returns the mesh and the faces dropped.
///
/// The Laplacian gives such a face no weight and no area, so it changes
/// nothing there, except that a vertex whose every face has no area
/// becomes a row of L of zeros with a mass of rounding size: an exact zero
/// eigenvalue of its own, one per such vertex (a bookset whose pages'
/// edges are zero-thickness strips had 52 of them, and Shape DNA ran out
/// of pairs). The refinement would also split such faces' long edges over
/// and over. Faces keep their order and the kept vertices theirs, so a
/// canonical input stays canonical.
pub fn drop_degenerate(mesh: Mesh) -> (Mesh, usize) {
    let v = &mesh.vertices;
    let before = mesh.faces.len();
    let keep: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .filter(|f| !is_degenerate(v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]))
        .copied()
        .collect();
    let dropped = before - keep.len();
    if dropped == 0 {
        return (mesh, 0);
    }
    let (vertices, faces, _) = crate::repair::compact_owned(mesh.vertices, keep);
    (Mesh { vertices, faces }, dropped)
}

/// The triangles of a meshoptimizer index list, without degenerate ones or
/// repeats of the same three vertices (a folded pair, which the Laplacian
/// would count twice).
pub(crate) fn distinct_faces(indices: &[u32]) -> Vec<[u32; 3]> {
    let mut seen = std::collections::HashSet::with_capacity(indices.len() / 3);
    indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[2] != t[0])
        .filter(|f| {
            let mut k = *f;
            k.sort_unstable();
            seen.insert(k)
        })
        .collect()
}
