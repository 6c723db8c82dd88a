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

/// The undirected edges of `faces` (#F by 3) and how faces use them, in
/// order of the sorted (lower, higher) vertex pair: [`EdgeFaces::iter`]
/// gives one [`EdgeUse`] per edge. O(#F): the 3·#F half-edges are bucketed
/// by their lower vertex (a counting sort), and each bucket — a vertex's
/// few edges to higher neighbours — is sorted on its own. Deterministic,
/// and several times faster than one sort of all half-edges on meshes of
/// millions of faces (measured 1.3 s on 4M faces for the global sort).
///
/// A half-edge is one u64, (higher vertex, face, forward) packed so that
/// integer order is the order of the triple, and the edges are read off
/// the sorted buckets when iterated rather than stored: on 10M faces this
/// is 240 MB of half-edges, where (u32, u32, bool) triples and a list of
/// edges took 540 MB of fresh pages, the largest allocation of a load.
///
/// Panics above 1,431,655,765 faces (3·#F half-edges are counted in u32,
/// and a face index shares 32 bits with the direction); the load limits
/// stop far below that.
pub fn edge_faces(faces: &[[u32; 3]]) -> EdgeFaces {
    assert!(
        faces.len() <= u32::MAX as usize / 3,
        "edge_faces: {} faces, at most {}",
        faces.len(),
        u32::MAX / 3
    );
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
    let mut half: Vec<u64> = vec![0; 3 * faces.len()];
    for (f, tri) in faces.iter().enumerate() {
        for k in 0..3 {
            let (i, j) = (tri[k], tri[(k + 1) % 3]);
            let lo = i.min(j) as usize;
            half[fill[lo] as usize] =
                (u64::from(i.max(j)) << 32) | ((f as u64) << 1) | u64::from(i < j);
            fill[lo] += 1;
        }
    }
    drop(fill);
    for v in 0..n {
        half[start[v] as usize..start[v + 1] as usize].sort_unstable();
    }
    EdgeFaces { start, half }
}

/// The edges of a face list, from [`edge_faces`].
#[derive(Debug, Clone)]
pub struct EdgeFaces {
    /// start[v]..start[v + 1]: the half-edges whose lower vertex is v
    start: Vec<u32>,
    /// sorted within each bucket: higher vertex << 32 | face << 1 | forward
    half: Vec<u64>,
}

impl EdgeFaces {
    /// One [`EdgeUse`] per undirected edge, in order of the sorted (lower,
    /// higher) vertex pair.
    pub fn iter(&self) -> EdgeIter<'_> {
        EdgeIter {
            edges: self.edges(),
        }
    }

    /// Number of undirected edges (one pass over the half-edges).
    pub fn len(&self) -> usize {
        self.iter().count()
    }

    /// Whether there is no edge (no face).
    pub fn is_empty(&self) -> bool {
        self.half.is_empty()
    }
}

impl EdgeFaces {
    /// The boundary edges (used by one face), each as that face runs it
    /// (from, to), in order of the sorted (lower, higher) vertex pair.
    pub fn boundary_half_edges(&self) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for v in 0..self.start.len().saturating_sub(1) {
            let bucket = &self.half[self.start[v] as usize..self.start[v + 1] as usize];
            let mut s = 0;
            while s < bucket.len() {
                let hi = bucket[s] >> 32;
                let mut e = s + 1;
                while e < bucket.len() && bucket[e] >> 32 == hi {
                    e += 1;
                }
                if e - s == 1 {
                    let (lo, hi) = (v as u32, hi as u32);
                    // forward: the face runs lower → higher
                    out.push(if bucket[s] & 1 == 1 {
                        (lo, hi)
                    } else {
                        (hi, lo)
                    });
                }
                s = e;
            }
        }
        out
    }
}

impl EdgeFaces {
    /// Every undirected edge with its vertices and the faces that use it,
    /// in order of the sorted (lower, higher) vertex pair.
    pub fn edges(&self) -> Edges<'_> {
        Edges {
            start: &self.start,
            half: &self.half,
            v: 0,
            pos: 0,
        }
    }
}

/// One undirected edge of [`EdgeFaces::edges`].
#[derive(Debug, Clone, Copy)]
pub struct Edge<'a> {
    /// Its lower and higher vertex.
    pub lo: u32,
    pub hi: u32,
    /// higher vertex << 32 | face << 1 | forward, in face order
    uses: &'a [u64],
}

impl<'a> Edge<'a> {
    /// (face, forward) of each face using the edge, in face order; forward:
    /// the face runs it from the lower vertex to the higher.
    pub fn faces(&self) -> impl Iterator<Item = (u32, bool)> + 'a {
        self.uses.iter().map(|&x| ((x as u32) >> 1, x & 1 == 1))
    }

    /// How many faces use it.
    pub fn count(&self) -> usize {
        self.uses.len()
    }
}

/// Iterator of [`EdgeFaces::edges`].
#[derive(Debug, Clone)]
pub struct Edges<'a> {
    start: &'a [u32],
    half: &'a [u64],
    v: usize,
    pos: usize,
}

impl<'a> Iterator for Edges<'a> {
    type Item = Edge<'a>;

    fn next(&mut self) -> Option<Edge<'a>> {
        let s = self.pos;
        if s >= self.half.len() {
            return None;
        }
        while self.start[self.v + 1] as usize <= s {
            self.v += 1;
        }
        let end = self.start[self.v + 1] as usize;
        let hi = self.half[s] >> 32;
        let mut e = s + 1;
        while e < end && self.half[e] >> 32 == hi {
            e += 1;
        }
        self.pos = e;
        Some(Edge {
            lo: self.v as u32,
            hi: hi as u32,
            uses: &self.half[s..e],
        })
    }
}

/// Iterator of [`EdgeFaces::iter`].
#[derive(Debug, Clone)]
pub struct EdgeIter<'a> {
    edges: Edges<'a>,
}

impl Iterator for EdgeIter<'_> {
    type Item = EdgeUse;

    fn next(&mut self) -> Option<EdgeUse> {
        let e = self.edges.next()?;
        Some(match e.count() {
            1 => EdgeUse::Boundary,
            2 => {
                let mut faces = e.faces();
                let ((a, a_forward), (b, b_forward)) =
                    (faces.next().expect("two"), faces.next().expect("two"));
                EdgeUse::Manifold {
                    a,
                    a_forward,
                    b,
                    b_forward,
                }
            }
            _ => EdgeUse::NonManifold,
        })
    }
}

/// Numbers of (boundary, non-manifold) edges of a mesh.
pub(crate) type EdgeCounts = (usize, usize);

/// How many of `edges` (from [`edge_faces`]) are boundary and non-manifold.
pub(crate) fn edge_counts(edges: &EdgeFaces) -> EdgeCounts {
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
    let mut sets = crate::union_find::UnionFind::new(n);
    for f in faces {
        sets.union(f[0], f[1]);
        sets.union(f[0], f[2]);
    }
    sets.labels()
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
        let d = crate::vector::sub(bbox_max, bbox_min);
        MeshStats {
            vertices: mesh.vertices.len(),
            faces: mesh.faces.len(),
            components,
            boundary_edges,
            non_manifold_edges,
            area: mesh.total_area(),
            bbox_min,
            bbox_max,
            diagonal: crate::vector::norm(d),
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

    /// The packed half-edges give what a plain sort of (lower, higher,
    /// face, forward) tuples gives, on random faces over few vertices (so
    /// that edges with one, two and many faces all occur, and several
    /// buckets hold the same higher vertex).
    #[test]
    fn edge_faces_matches_a_sort_of_all_half_edges() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |m: u32| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % u64::from(m)) as u32
        };
        for (nv, nf) in [(4, 3), (9, 40), (30, 200), (200, 300)] {
            let faces: Vec<[u32; 3]> = (0..nf)
                .map(|_| loop {
                    let f = [next(nv), next(nv), next(nv)];
                    if f[0] != f[1] && f[1] != f[2] && f[0] != f[2] {
                        break f;
                    }
                })
                .collect();
            let mut all: Vec<(u32, u32, u32, bool)> = Vec::new();
            for (f, t) in faces.iter().enumerate() {
                for k in 0..3 {
                    let (i, j) = (t[k], t[(k + 1) % 3]);
                    all.push((i.min(j), i.max(j), f as u32, i < j));
                }
            }
            all.sort_unstable();
            let mut want = Vec::new();
            for g in all.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
                want.push(match g {
                    [_] => EdgeUse::Boundary,
                    [x, y] => EdgeUse::Manifold {
                        a: x.2,
                        a_forward: x.3,
                        b: y.2,
                        b_forward: y.3,
                    },
                    _ => EdgeUse::NonManifold,
                });
            }
            let edges = edge_faces(&faces);
            let got: Vec<EdgeUse> = edges.iter().collect();
            assert_eq!(got, want, "{nv} vertices, {nf} faces");
            assert_eq!(edges.len(), want.len());
        }
        assert!(edge_faces(&[]).is_empty());
        assert_eq!(edge_faces(&[]).iter().count(), 0);
    }
}
