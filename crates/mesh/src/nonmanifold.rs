//! Splitting a mesh at its non-manifold vertices and edges.
//!
//! Where two sheets of a surface meet in one vertex (two fans of faces
//! around it that share no edge) or along an edge of three or more faces,
//! the cotangent Laplacian joins them there: heat crosses from one sheet to
//! the other as across any edge of the mesh. A smooth surface that touches
//! itself in a point conducts nothing through it (a point has no capacity),
//! so the discrete operator's shortcut is an artefact of the tessellation,
//! and it grows with the edge length: at the working resolution's coarse
//! edges a weld that a fine mesh barely feels joins a hand to a thigh or
//! closes a mouth (the SHREC'10 "topology" transformation is exactly such
//! welds). Splitting gives each fan its own copy of the vertex, so that
//! faces stay connected only across manifold edges.

use crate::topology::{edge_faces, EdgeUse};
use crate::union_find::UnionFind;
use crate::Mesh;

/// Splits `mesh` so that every vertex is a single fan of faces connected
/// across manifold edges (after libigl's `split_nonmanifold`): the corners
/// of a vertex are grouped by the manifold edges (exactly two faces) that
/// join their faces, and each group becomes a vertex. The positions are the
/// original ones (the copies of a vertex coincide).
///
/// - `mesh`  V #V by 3, F #F by 3 (no duplicate faces)
/// - returns the split mesh (#V' ≥ #V vertices, the same faces in the same
///   order; vertex v keeps its index for the group of its first corner, the
///   copies are numbered from #V in order of their first corner) and the
///   vertex each copy was made from (#V' − #V; empty: `mesh` itself,
///   untouched)
///
/// Cost: one [`edge_faces`] and a union–find over the 3·#F corners.
pub fn split_nonmanifold(mut mesh: Mesh) -> (Mesh, Vec<u32>) {
    let nf = mesh.faces.len();
    // the smaller corner is a group's root, so a group's root is its first
    // corner
    let mut corners = UnionFind::new(3 * nf);
    for e in edge_faces(&mesh.faces).iter() {
        if let EdgeUse::Manifold { a, b, .. } = e {
            let (fa, fb) = (mesh.faces[a as usize], mesh.faces[b as usize]);
            // the two faces share exactly this edge's two vertices
            for (i, v) in fa.iter().enumerate() {
                if let Some(j) = fb.iter().position(|w| w == v) {
                    corners.union(3 * a + i as u32, 3 * b + j as u32);
                }
            }
        }
    }
    let n = mesh.vertices.len();
    // group root (a corner) → vertex; vertex v's first group keeps v
    const NONE: u32 = u32::MAX;
    let mut vertex_of_root = vec![NONE; 3 * nf];
    let mut first_root = vec![NONE; n];
    let mut copies: Vec<u32> = Vec::new();
    // in place: a corner of a vertex's first group keeps its index, so a
    // mesh with nothing to split is written over with itself
    for c in 0..3 * nf {
        let r = corners.find(c as u32) as usize;
        let v = mesh.faces[c / 3][c % 3];
        if vertex_of_root[r] == NONE {
            vertex_of_root[r] = if first_root[v as usize] == NONE {
                first_root[v as usize] = r as u32;
                v
            } else {
                copies.push(v);
                (n + copies.len() - 1) as u32
            };
        }
        mesh.faces[c / 3][c % 3] = vertex_of_root[r];
    }
    mesh.vertices.reserve_exact(copies.len());
    for &v in &copies {
        mesh.vertices.push(mesh.vertices[v as usize]);
    }
    (mesh, copies)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::{connected_components, MeshStats};

    /// Appends the tetrahedron on `ids` (unit corner at `off`); a vertex id
    /// already in `out` is shared, not placed again.
    fn tetra(off: [f64; 3], ids: [u32; 4], out: &mut Mesh) {
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        for (k, &id) in ids.iter().enumerate() {
            let id = id as usize;
            if out.vertices.len() <= id {
                out.vertices.resize(id + 1, [0.0; 3]);
                out.vertices[id] = [p[k][0] + off[0], p[k][1] + off[1], p[k][2] + off[2]];
            }
        }
        let [a, b, c, d] = ids;
        out.faces
            .extend_from_slice(&[[a, c, b], [a, b, d], [b, c, d], [c, a, d]]);
    }

    #[test]
    fn a_pinch_vertex_gets_one_copy_per_fan() {
        let mut m = Mesh::default();
        tetra([0.0; 3], [0, 1, 2, 3], &mut m);
        // the second tetrahedron's first corner is the first one's apex
        tetra([0.0, 0.0, 1.0], [3, 4, 5, 6], &mut m);
        assert_eq!(connected_components(m.vertices.len(), &m.faces).1, 1);
        let faces = m.faces.clone();
        let (s, copies) = split_nonmanifold(m);
        assert_eq!(copies, [3]);
        assert_eq!(s.vertices.len(), 8);
        assert_eq!(s.faces.len(), faces.len());
        // two closed parts now, each its own fan at the former pinch
        assert_eq!(connected_components(s.vertices.len(), &s.faces).1, 2);
        let st = MeshStats::of(&s);
        assert_eq!((st.boundary_edges, st.non_manifold_edges), (0, 0));
        // the copy sits where the vertex was, and only vertex 3 was copied
        assert_eq!(s.vertices[7], s.vertices[3]);
        for (f, g) in faces.iter().zip(&s.faces) {
            for k in 0..3 {
                assert!(f[k] == g[k] || (f[k] == 3 && g[k] == 7));
            }
        }
    }

    #[test]
    fn a_shared_edge_is_split_and_a_manifold_mesh_is_left_alone() {
        let mut m = Mesh::default();
        tetra([0.0; 3], [0, 1, 2, 3], &mut m);
        let (same, copies) = split_nonmanifold(m.clone());
        assert!(copies.is_empty());
        assert_eq!(same, m);
        // a second tetrahedron on the edge 2–3 of the first: four faces
        // meet along it
        m.vertices.push([-1.0, 1.0, 0.5]);
        m.vertices.push([-1.0, 0.0, 1.0]);
        m.faces
            .extend_from_slice(&[[2, 3, 4], [3, 5, 4], [2, 4, 5], [2, 5, 3]]);
        assert_eq!(MeshStats::of(&m).non_manifold_edges, 1);
        let (s, copies) = split_nonmanifold(m);
        assert_eq!(copies, [2, 3], "both ends of the shared edge get a copy");
        let st = MeshStats::of(&s);
        assert_eq!((st.boundary_edges, st.non_manifold_edges), (0, 0));
        assert_eq!(connected_components(s.vertices.len(), &s.faces).1, 2);
    }
}
