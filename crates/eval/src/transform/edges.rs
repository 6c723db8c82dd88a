//! Adjacency the transformations walk: compressed rows, and the edges of
//! a face list with their faces (from the mesh crate's `edge_faces`).

use heatseek_mesh::topology::edge_faces;
use heatseek_mesh::vector::dist2;

/// Compressed rows: row `i` is `items[start[i]..start[i + 1]]`.
pub(crate) struct Csr {
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Csr {
    /// Rows of `n` from (row, item) pairs; each row sorted and deduplicated.
    pub(crate) fn from_pairs(n: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> Csr {
        let mut count = vec![0u32; n + 1];
        for (r, _) in pairs.clone() {
            count[r as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; count[n] as usize];
        for (r, x) in pairs {
            items[fill[r as usize] as usize] = x;
            fill[r as usize] += 1;
        }
        // Sort and deduplicate each row in place, then repack.
        let mut start = vec![0u32; n + 1];
        let mut out = Vec::with_capacity(items.len());
        for i in 0..n {
            let row = &mut items[count[i] as usize..count[i + 1] as usize];
            row.sort_unstable();
            let mut last = None;
            for &x in row.iter() {
                if last != Some(x) {
                    out.push(x);
                    last = Some(x);
                }
            }
            start[i + 1] = out.len() as u32;
        }
        Csr { start, items: out }
    }

    pub(crate) fn neighbours(&self, i: u32) -> &[u32] {
        let i = i as usize;
        &self.items[self.start[i] as usize..self.start[i + 1] as usize]
    }
}

/// The faces incident to each vertex, in face order.
pub(crate) fn vertex_faces(n: usize, faces: &[[u32; 3]]) -> Csr {
    Csr::from_pairs(
        n,
        faces
            .iter()
            .enumerate()
            .flat_map(|(f, tri)| tri.map(|v| (v, f as u32))),
    )
}

/// Undirected edges in order of their sorted (lower, higher) vertex pair, each
/// with the faces that use it and whether they run lower → higher.
pub(crate) struct EdgeTable {
    pub(crate) pairs: Vec<[u32; 2]>,
    start: Vec<u32>,
    uses: Vec<(u32, bool)>,
}

impl EdgeTable {
    /// The table of `faces` (#F by 3), from the mesh crate's half-edge
    /// buckets ([`edge_faces`]): the edges in order of their sorted vertex
    /// pair, each one's faces in face order.
    pub(crate) fn build(faces: &[[u32; 3]]) -> EdgeTable {
        let edges = edge_faces(faces);
        let mut pairs = Vec::with_capacity(3 * faces.len() / 2 + 1);
        let mut start = Vec::with_capacity(3 * faces.len() / 2 + 2);
        let mut uses = Vec::with_capacity(3 * faces.len());
        for e in edges.edges() {
            pairs.push([e.lo, e.hi]);
            start.push(uses.len() as u32);
            uses.extend(e.faces());
        }
        start.push(uses.len() as u32);
        EdgeTable { pairs, start, uses }
    }

    pub(crate) fn incident(&self, e: usize) -> &[(u32, bool)] {
        &self.uses[self.start[e] as usize..self.start[e + 1] as usize]
    }

    pub(crate) fn vertex_adjacency(&self, n: usize) -> Csr {
        Csr::from_pairs(n, self.pairs.iter().flat_map(|&[a, b]| [(a, b), (b, a)]))
    }

    /// Faces sharing an edge with each face.
    pub(crate) fn face_adjacency(&self, f: usize) -> Csr {
        let pairs = (0..self.pairs.len()).flat_map(move |e| {
            let inc = self.incident(e);
            (0..inc.len()).flat_map(move |i| {
                (0..inc.len())
                    .filter(move |&j| j != i)
                    .map(move |j| (inc[i].0, inc[j].0))
            })
        });
        Csr::from_pairs(f, pairs)
    }

    pub(crate) fn mean_length(&self, vertices: &[[f64; 3]]) -> f64 {
        if self.pairs.is_empty() {
            return 0.0;
        }
        let total: f64 = self
            .pairs
            .iter()
            .map(|&[a, b]| dist2(vertices[a as usize], vertices[b as usize]).sqrt())
            .sum();
        total / self.pairs.len() as f64
    }
}
