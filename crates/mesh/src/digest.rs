//! A fingerprint of a clean mesh's content, to tell when two uploads are the
//! same mesh although their bytes differ (OBJ and PLY of one mesh, another
//! exporter's number formatting, vertices or faces in another order).
//!
//! Hashing coordinates cannot do it: a float written as text and read back
//! differs in its last bits, and any rounding grid has values on both sides
//! of a cell boundary. So the digest has an exact part and a tolerant part:
//!
//! - exact: the vertex and face counts and a hash of the sorted vertex
//!   degrees (connectivity, invariant under renumbering) — the lookup key;
//! - tolerant: the bounding box, the surface area, and the area-weighted
//!   centroid and second moments of the surface, compared within a small
//!   fraction of the bounding-box diagonal (1e-6 for lengths): a million
//!   times larger than single-precision rounding, a million times smaller
//!   than any visible difference.
//!
//! Every part is invariant under vertex and face permutation; none is
//! invariant under moving the mesh (a translated copy is other content).
//!
//! The digest dilutes a local change over the whole surface (one vertex
//! moved by 1e-4 of the size changes the moments by far less than that), so
//! a match is a candidate; [`same_content`] decides, vertex by vertex.

use crate::vector::{cross, norm, sub};
use crate::Mesh;

/// The content fingerprint of a clean mesh ([`MeshDigest::of`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeshDigest {
    pub vertices: u64,
    pub faces: u64,
    /// FNV-1a of the sorted vertex degrees.
    pub connectivity: u64,
    /// `[min x, min y, min z, max x, max y, max z, area, cx, cy, cz,
    /// Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`: bounding box, surface area,
    /// area-weighted centroid, and area-weighted second moments of the
    /// surface about its centroid.
    pub sketch: Vec<f64>,
}

/// Relative tolerance of lengths (of the bounding-box diagonal).
const LENGTH_TOLERANCE: f64 = 1e-6;

impl MeshDigest {
    /// The digest of `mesh` (#V vertices, #F faces): O(#V + #F).
    pub fn of(mesh: &Mesh) -> MeshDigest {
        let mut degree = vec![0u32; mesh.vertices.len()];
        for f in &mesh.faces {
            for &v in f {
                if let Some(d) = degree.get_mut(v as usize) {
                    *d += 1;
                }
            }
        }
        // the sorted degrees, hashed in order, from their histogram (a
        // counting sort: degrees are small; the same bytes as sorting)
        let top = degree.iter().copied().max().unwrap_or(0) as usize;
        let mut histogram = vec![0usize; top + 1];
        for &d in &degree {
            histogram[d as usize] += 1;
        }
        drop(degree);
        let mut hash = Fnv::new();
        for (d, &count) in histogram.iter().enumerate() {
            let bytes = (d as u32).to_le_bytes();
            for _ in 0..count {
                hash.write(&bytes);
            }
        }
        let (lo, hi) = mesh.bounding_box().unwrap_or(([0.0; 3], [0.0; 3]));
        // Surface integrals over each triangle: area, first moments (area ×
        // centroid) and second moments, exactly for a linear triangle
        // (∫ x x^T dA = A/12 · (Σ p p^T + (Σ p)(Σ p)^T)).
        let mut area = 0.0;
        let mut first = [0.0; 3];
        let mut second = [[0.0; 3]; 3];
        for f in &mesh.faces {
            let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
            let t = 0.5 * norm(cross(sub(b, a), sub(c, a)));
            area += t;
            let s = [0, 1, 2].map(|k| a[k] + b[k] + c[k]);
            for k in 0..3 {
                first[k] += t * s[k] / 3.0;
                for l in 0..3 {
                    let pp = a[k] * a[l] + b[k] * b[l] + c[k] * c[l];
                    second[k][l] += t / 12.0 * (pp + s[k] * s[l]);
                }
            }
        }
        let centroid = if area > 0.0 {
            first.map(|m| m / area)
        } else {
            [0.0; 3]
        };
        // Central moments: ∫ (x - c)(x - c)^T dA = ∫ x x^T dA - A c c^T.
        let m = |k: usize, l: usize| second[k][l] - area * centroid[k] * centroid[l];
        MeshDigest {
            vertices: mesh.vertices.len() as u64,
            faces: mesh.faces.len() as u64,
            connectivity: hash.finish(),
            sketch: vec![
                lo[0],
                lo[1],
                lo[2],
                hi[0],
                hi[1],
                hi[2],
                area,
                centroid[0],
                centroid[1],
                centroid[2],
                m(0, 0),
                m(1, 1),
                m(2, 2),
                m(0, 1),
                m(0, 2),
                m(1, 2),
            ],
        }
    }

    /// The exact part, for a lookup table.
    pub fn key(&self) -> [u64; 3] {
        [self.vertices, self.faces, self.connectivity]
    }

    /// Whether `other` is the same content: the same key, and every
    /// measure within tolerance (lengths: 1e-6 of the bounding-box
    /// diagonal; areas and moments: the same relative to their scale).
    pub fn matches(&self, other: &MeshDigest) -> bool {
        if self.key() != other.key() || self.sketch.len() != 16 || other.sketch.len() != 16 {
            return false;
        }
        let (a, b) = (&self.sketch, &other.sketch);
        let diag = ((a[3] - a[0]).powi(2) + (a[4] - a[1]).powi(2) + (a[5] - a[2]).powi(2)).sqrt();
        let length = LENGTH_TOLERANCE * diag.max(f64::MIN_POSITIVE);
        let close = |x: f64, y: f64, tol: f64| (x - y).abs() <= tol;
        // Positions (box corners, centroid) within `length`; the area within
        // the same fraction of its own scale diag²; moments (area × length²)
        // within that of area · diag².
        let lengths = [0, 1, 2, 3, 4, 5, 7, 8, 9];
        let area_tol = 4.0 * LENGTH_TOLERANCE * diag * diag;
        let moment_tol = 4.0 * LENGTH_TOLERANCE * a[6].abs().max(b[6].abs()) * diag * diag;
        lengths.iter().all(|&i| close(a[i], b[i], length))
            && close(a[6], b[6], area_tol)
            && (10..16).all(|i| close(a[i], b[i], moment_tol))
    }
}

/// Whether two clean meshes are the same content: as many vertices and
/// faces, every vertex of `a` within `tolerance` × the bounding-box
/// diagonal (per axis) of a distinct vertex of `b`, and the same oriented
/// triangles under that correspondence. O((#V + #F) log #V).
pub fn same_content(a: &Mesh, b: &Mesh, tolerance: f64) -> bool {
    if a.vertices.len() != b.vertices.len() || a.faces.len() != b.faces.len() {
        return false;
    }
    let Some((lo, hi)) = a.bounding_box() else {
        return b.vertices.is_empty();
    };
    let diag = norm(sub(hi, lo));
    let tol = tolerance * diag;
    // b's vertices sorted by x: the candidates of a vertex of a are a range.
    let mut order: Vec<u32> = (0..b.vertices.len() as u32).collect();
    order.sort_by(|&i, &j| b.vertices[i as usize][0].total_cmp(&b.vertices[j as usize][0]));
    let xs: Vec<f64> = order.iter().map(|&i| b.vertices[i as usize][0]).collect();
    let mut map = vec![u32::MAX; a.vertices.len()];
    let mut taken = vec![false; b.vertices.len()];
    for (i, p) in a.vertices.iter().enumerate() {
        let from = xs.partition_point(|&x| x < p[0] - tol);
        let mut best: Option<(f64, usize)> = None;
        for (k, &x) in xs.iter().enumerate().skip(from) {
            if x > p[0] + tol {
                break;
            }
            let q = b.vertices[order[k] as usize];
            let d = (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0, f64::max);
            if d <= tol && !taken[order[k] as usize] && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, k));
            }
        }
        let Some((_, k)) = best else {
            return false;
        };
        taken[order[k] as usize] = true;
        map[i] = order[k];
    }
    let canonical = |f: [u32; 3]| {
        let r = (0..3).min_by_key(|&k| f[k]).unwrap_or(0);
        [f[r], f[(r + 1) % 3], f[(r + 2) % 3]]
    };
    let mut fa: Vec<[u32; 3]> = a
        .faces
        .iter()
        .map(|f| canonical(f.map(|i| map[i as usize])))
        .collect();
    let mut fb: Vec<[u32; 3]> = b.faces.iter().map(|&f| canonical(f)).collect();
    fa.sort_unstable();
    fb.sort_unstable();
    fa == fb
}

/// FNV-1a (64-bit): a stable hash, the same on every platform and release.
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{icosphere, torus, transformed};

    fn permuted(m: &Mesh) -> Mesh {
        // Reverse the vertex order, renumber, and rotate the face list.
        let n = m.vertices.len() as u32;
        let vertices = m.vertices.iter().rev().copied().collect();
        let mut faces: Vec<[u32; 3]> = m.faces.iter().map(|f| f.map(|i| n - 1 - i)).collect();
        faces.rotate_left(7);
        Mesh { vertices, faces }
    }

    #[test]
    fn the_same_mesh_matches_in_any_order_and_at_float_precision() {
        let m = transformed(
            &torus(2.0, 0.5, 20, 10),
            crate::shapes::rotation([1.0, 1.0, 0.0], 0.4),
            3.0,
            [1.0, 2.0, 3.0],
        );
        let d = MeshDigest::of(&m);
        assert!(d.matches(&MeshDigest::of(&permuted(&m))));
        let rounded = Mesh {
            vertices: m
                .vertices
                .iter()
                .map(|v| v.map(|c| c as f32 as f64))
                .collect(),
            faces: m.faces.clone(),
        };
        assert!(d.matches(&MeshDigest::of(&rounded)));
    }

    #[test]
    fn other_content_does_not_match() {
        let m = icosphere(1.0, 2);
        let d = MeshDigest::of(&m);
        let moved = transformed(
            &m,
            crate::shapes::rotation([0.0, 0.0, 1.0], 0.0),
            1.0,
            [1e-3, 0.0, 0.0],
        );
        assert!(!d.matches(&MeshDigest::of(&moved)), "a translated copy");
        let scaled = transformed(
            &m,
            crate::shapes::rotation([0.0, 0.0, 1.0], 0.0),
            1.0001,
            [0.0; 3],
        );
        assert!(!d.matches(&MeshDigest::of(&scaled)), "a scaled copy");
        // An ellipsoid of the same connectivity, flattened by 0.1%.
        let e = crate::shapes::ellipsoid(1.0, 1.0, 0.999, 2);
        assert!(!MeshDigest::of(&e).matches(&d));
        assert_ne!(MeshDigest::of(&icosphere(1.0, 1)).key(), d.key());
    }

    #[test]
    fn same_content_is_decided_vertex_by_vertex() {
        let m = transformed(
            &icosphere(1.0, 3),
            crate::shapes::rotation([1.0, 0.0, 1.0], 1.0),
            2.0,
            [3.0, 0.0, 0.0],
        );
        assert!(same_content(&m, &permuted(&m), 1e-6));
        let rounded = Mesh {
            vertices: m
                .vertices
                .iter()
                .map(|v| v.map(|c| c as f32 as f64))
                .collect(),
            faces: m.faces.clone(),
        };
        assert!(same_content(&m, &rounded, 1e-6));
        // One vertex nudged by 1e-4 of the size: the digest (a surface
        // integral) still matches, the vertex-wise check does not.
        let mut nudged = m.clone();
        nudged.vertices[5][1] += 4e-4;
        assert!(MeshDigest::of(&m).matches(&MeshDigest::of(&nudged)));
        assert!(!same_content(&m, &nudged, 1e-6));
        // The same vertices, one face flipped.
        let mut flipped = m.clone();
        flipped.faces[0].swap(1, 2);
        assert!(!same_content(&m, &flipped, 1e-6));
    }
}
