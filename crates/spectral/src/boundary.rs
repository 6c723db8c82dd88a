//! Edge incidence: boundary vertices (on edges with exactly one incident
//! face) and the count of non-manifold edges (three or more faces).

/// Result of the edge-incidence analysis.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EdgeIncidence {
    /// `#V` flags: true for vertices on a boundary edge
    pub boundary: Vec<bool>,
    /// number of distinct undirected edges
    pub n_edges: usize,
    /// number of boundary edges (one incident face)
    pub boundary_edges: usize,
    /// number of non-manifold edges (three or more incident faces)
    pub non_manifold_edges: usize,
}

/// Undirected edge key: (min, max) packed into one u64.
pub(crate) fn edge_key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

/// Analyses the edges of a triangle mesh.
///
/// Inputs: `n_vertices` (#V), `faces` #F by 3 vertex indices (already
/// validated to be < #V). Output: boundary flags for the #V vertices and edge
/// counts. Faces with a repeated vertex contribute their edges like the
/// reference does (a self-edge (i, i) is ignored).
pub fn edge_incidence(n_vertices: usize, faces: &[[u32; 3]]) -> EdgeIncidence {
    let mut keys: Vec<u64> = Vec::with_capacity(3 * faces.len());
    for f in faces {
        for c in 0..3 {
            let a = f[(c + 1) % 3];
            let b = f[(c + 2) % 3];
            if a != b {
                keys.push(edge_key(a, b));
            }
        }
    }
    keys.sort_unstable();
    let mut out = EdgeIncidence {
        boundary: vec![false; n_vertices],
        ..Default::default()
    };
    let mut i = 0;
    while i < keys.len() {
        let mut j = i + 1;
        while j < keys.len() && keys[j] == keys[i] {
            j += 1;
        }
        out.n_edges += 1;
        match j - i {
            1 => {
                out.boundary_edges += 1;
                out.boundary[(keys[i] >> 32) as usize] = true;
                out.boundary[(keys[i] & 0xFFFF_FFFF) as usize] = true;
            }
            2 => {}
            _ => out.non_manifold_edges += 1,
        }
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_triangles() {
        let e = edge_incidence(4, &[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(e.n_edges, 5);
        assert_eq!(e.boundary_edges, 4);
        assert_eq!(e.boundary, vec![true; 4]);
        let t = edge_incidence(5, &[[0, 1, 2], [0, 2, 3], [0, 2, 4]]);
        assert_eq!(t.non_manifold_edges, 1);
    }
}
