//! Edge and component structure of a triangle mesh, and the statistics a user
//! (and every stored record) sees.

use crate::Mesh;

/// How the faces of one undirected edge use it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeUse {
    /// One incident face: the edge lies on an open boundary.
    Boundary,
    /// Exactly two incident faces `a` and `b`; `*_forward` tells whether the
    /// face traverses the edge from its lower to its higher vertex index.
    Manifold {
        a: u32,
        a_forward: bool,
        b: u32,
        b_forward: bool,
    },
    /// Three or more incident faces.
    NonManifold,
}

/// One entry per undirected edge of `faces` (#F by 3), in order of the sorted
/// (lower, higher) vertex pair. O(#F log #F): a sort of the 3·#F half-edges
/// instead of a hash map, which is both faster and deterministic.
pub fn edge_faces(faces: &[[u32; 3]]) -> Vec<EdgeUse> {
    let mut half: Vec<(u32, u32, u32, bool)> = Vec::with_capacity(3 * faces.len());
    for (f, tri) in faces.iter().enumerate() {
        for k in 0..3 {
            let (i, j) = (tri[k], tri[(k + 1) % 3]);
            half.push((i.min(j), i.max(j), f as u32, i < j));
        }
    }
    half.sort_unstable();
    let mut out = Vec::with_capacity(half.len() / 2 + 1);
    let mut s = 0;
    while s < half.len() {
        let mut e = s + 1;
        while e < half.len() && half[e].0 == half[s].0 && half[e].1 == half[s].1 {
            e += 1;
        }
        out.push(match e - s {
            1 => EdgeUse::Boundary,
            2 => EdgeUse::Manifold {
                a: half[s].2,
                a_forward: half[s].3,
                b: half[s + 1].2,
                b_forward: half[s + 1].3,
            },
            _ => EdgeUse::NonManifold,
        });
        s = e;
    }
    out
}

/// Connected components (through shared vertices): a label per vertex in
/// `0..count`, numbered in order of first appearance. Inputs: `n` vertices,
/// `faces` #F by 3.
pub fn connected_components(n: usize, faces: &[[u32; 3]]) -> (Vec<u32>, usize) {
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for f in faces {
        for k in 1..3 {
            let (a, b) = (find(&mut parent, f[0]), find(&mut parent, f[k]));
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut count = 0u32;
    for v in 0..n as u32 {
        let r = find(&mut parent, v) as usize;
        if label[r] == u32::MAX {
            label[r] = count;
            count += 1;
        }
        label[v as usize] = label[r];
    }
    (label, count as usize)
}

/// What a user needs to know about a mesh.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshStats {
    pub vertices: usize,
    pub faces: usize,
    pub components: usize,
    pub boundary_edges: usize,
    pub non_manifold_edges: usize,
    /// Total surface area.
    pub area: f64,
    pub bbox_min: [f64; 3],
    pub bbox_max: [f64; 3],
    /// Length of the bounding-box diagonal.
    pub diagonal: f64,
}

impl MeshStats {
    pub fn of(mesh: &Mesh) -> MeshStats {
        let (_, components) = connected_components(mesh.vertices.len(), &mesh.faces);
        let mut boundary_edges = 0;
        let mut non_manifold_edges = 0;
        for e in edge_faces(&mesh.faces) {
            match e {
                EdgeUse::Boundary => boundary_edges += 1,
                EdgeUse::NonManifold => non_manifold_edges += 1,
                EdgeUse::Manifold { .. } => {}
            }
        }
        let (bbox_min, bbox_max) = mesh.bounding_box().unwrap_or(([0.0; 3], [0.0; 3]));
        let d = crate::mesh::sub(bbox_max, bbox_min);
        MeshStats {
            vertices: mesh.vertices.len(),
            faces: mesh.faces.len(),
            components,
            boundary_edges,
            non_manifold_edges,
            area: mesh.total_area(),
            bbox_min,
            bbox_max,
            diagonal: crate::mesh::norm(d),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_boundary_nonmanifold_and_components() {
        // Three triangles sharing edge 0-1 (non-manifold), plus a separate one.
        let mesh = Mesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, -1.0, 0.0],
                [0.0, 0.0, 1.0],
                [5.0, 0.0, 0.0],
                [6.0, 0.0, 0.0],
                [5.0, 1.0, 0.0],
            ],
            faces: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4], [5, 6, 7]],
        };
        let s = MeshStats::of(&mesh);
        assert_eq!(s.components, 2);
        assert_eq!(s.non_manifold_edges, 1);
        assert_eq!(s.boundary_edges, 6 + 3);
        assert!((s.area - 2.0).abs() < 1e-12);
    }
}
