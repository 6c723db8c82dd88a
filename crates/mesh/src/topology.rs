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
/// (lower, higher) vertex pair. O(#F): the 3·#F half-edges are bucketed by
/// their lower vertex (a counting sort), and each bucket — a vertex's few
/// edges to higher neighbours — is sorted on its own. Deterministic, and
/// several times faster than one sort of all half-edges on meshes of
/// millions of faces (measured 1.3 s on 4M faces for the global sort).
pub fn edge_faces(faces: &[[u32; 3]]) -> Vec<EdgeUse> {
    let n = faces
        .iter()
        .flat_map(|f| f.iter())
        .max()
        .map_or(0, |&m| m as usize + 1);
    // start[v]..start[v + 1]: the half-edges whose lower vertex is v
    let mut start = vec![0u32; n + 1];
    for tri in faces {
        for k in 0..3 {
            let (i, j) = (tri[k], tri[(k + 1) % 3]);
            start[i.min(j) as usize + 1] += 1;
        }
    }
    for v in 0..n {
        start[v + 1] += start[v];
    }
    // (higher vertex, face, forward) per half-edge, placed in its bucket
    let mut fill = start.clone();
    let mut half: Vec<(u32, u32, bool)> = vec![(0, 0, false); 3 * faces.len()];
    for (f, tri) in faces.iter().enumerate() {
        for k in 0..3 {
            let (i, j) = (tri[k], tri[(k + 1) % 3]);
            let lo = i.min(j) as usize;
            half[fill[lo] as usize] = (i.max(j), f as u32, i < j);
            fill[lo] += 1;
        }
    }
    drop(fill);
    let mut out = Vec::with_capacity(half.len() / 2 + 1);
    for v in 0..n {
        let bucket = &mut half[start[v] as usize..start[v + 1] as usize];
        bucket.sort_unstable();
        let mut s = 0;
        while s < bucket.len() {
            let mut e = s + 1;
            while e < bucket.len() && bucket[e].0 == bucket[s].0 {
                e += 1;
            }
            out.push(match e - s {
                1 => EdgeUse::Boundary,
                2 => EdgeUse::Manifold {
                    a: bucket[s].1,
                    a_forward: bucket[s].2,
                    b: bucket[s + 1].1,
                    b_forward: bucket[s + 1].2,
                },
                _ => EdgeUse::NonManifold,
            });
            s = e;
        }
    }
    out
}

/// Numbers of (boundary, non-manifold) edges of a mesh.
pub(crate) type EdgeCounts = (usize, usize);

/// How many of `edges` (from [`edge_faces`]) are boundary and non-manifold.
pub(crate) fn edge_counts(edges: &[EdgeUse]) -> EdgeCounts {
    edges.iter().fold((0, 0), |(b, n), e| match e {
        EdgeUse::Boundary => (b + 1, n),
        EdgeUse::NonManifold => (b, n + 1),
        EdgeUse::Manifold { .. } => (b, n),
    })
}

/// Sorts `items` whose order begins with a vertex index `lead(item)` < `n`:
/// a counting sort on that index, then a sort of each (small) bucket. The
/// same order as `sort_unstable`, in O(#items) plus the buckets' sorts,
/// which on meshes of millions of faces is several times faster than one
/// comparison sort of everything. `lead` must be the item order's first
/// key.
pub(crate) fn sort_by_leading_vertex<T: Ord + Copy>(
    items: &mut Vec<T>,
    n: usize,
    lead: impl Fn(&T) -> u32,
) {
    if items.len() < 4096 {
        items.sort_unstable();
        return;
    }
    let mut start = vec![0u32; n + 1];
    for it in items.iter() {
        start[lead(it) as usize + 1] += 1;
    }
    for v in 0..n {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut out: Vec<T> = Vec::with_capacity(items.len());
    // every slot is written exactly once below before it is read
    out.extend(std::iter::repeat_n(items[0], items.len()));
    for it in items.iter() {
        let l = lead(it) as usize;
        out[fill[l] as usize] = *it;
        fill[l] += 1;
    }
    for v in 0..n {
        out[start[v] as usize..start[v + 1] as usize].sort_unstable();
    }
    *items = out;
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
        let (boundary_edges, non_manifold_edges) = edge_counts(&edge_faces(&mesh.faces));
        Self::with_edge_counts(mesh, boundary_edges, non_manifold_edges)
    }

    /// [`MeshStats::of`] with the boundary and non-manifold edge counts
    /// already known (the repair's reorientation counts them).
    pub(crate) fn with_edge_counts(
        mesh: &Mesh,
        boundary_edges: usize,
        non_manifold_edges: usize,
    ) -> MeshStats {
        let (_, components) = connected_components(mesh.vertices.len(), &mesh.faces);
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
