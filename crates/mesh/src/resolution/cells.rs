//! Vertex clustering on a grid fixed in the canonical frame (Rossignac and
//! Borrel's simplification, split by connectivity within a cell): the first
//! pass of [`super::simplify`] above [`super::CLUSTER_ABOVE`] × the band.
//!
//! Every decision here is local: a vertex's cell is `floor(p / h)`, and a
//! cluster's representative is the vertex of least distance from its
//! cell's centre plus a multiple of its quadric error. A
//! copy of a model whose coordinates were rounded (a float32 file: 6e-8 of
//! each coordinate) gets the same clusters unless a vertex lies within that
//! rounding of a cell's wall (about one in 10⁵ at the band's cells), so the
//! edge collapse after it is given the same mesh. A greedy collapse of the
//! whole model is not: its order between near-equal errors follows the
//! last bits of the positions, and one changed choice changes the choices
//! after it (a float32 copy of a TOSCA model kept 85% of its working
//! vertices).

use crate::union_find::UnionFind;
use crate::Mesh;

/// The weight of the quadric error against the distance from the cell's
/// centre in [`representatives`]: a vertex δ off a box's edge pays about
/// 2δ² (the error is a squared distance from the other face's plane,
/// weighted by that face's share of the cluster's area), against at most
/// 0.75 h² of distance from the centre, so edge vertices are preferred
/// without the error deciding alone where errors are alike. Chosen on the
/// resolution ladder (`ladder_model`: with the grid clustering at every
/// size, λ2..λ10 of the coarse rungs 4.2% from the finest at 0, 2.2% at 4,
/// 2.4% at 30; 30 failed the float32 test), and kept by the count of the
/// 94 real meshes whose float32 copies keep every working vertex (65 at 0
/// and at 4).
const FEATURE_WEIGHT: f64 = 4.0;

/// The clusters of `mesh` in grid cells of side `h` from the frame's
/// origin: vertices of one cell joined by the edges inside it, so that two
/// sheets passing through a cell (the sides of a thin plate, two fingers)
/// stay apart.
///
/// Input: the mesh (#V vertices), `h` > 0. Output: each vertex's cluster
/// (#V), clusters numbered in order of their first vertex, and their count.
pub(crate) fn cell_clusters(mesh: &Mesh, h: f64) -> (Vec<u32>, usize) {
    let cell: Vec<[i64; 3]> = mesh
        .vertices
        .iter()
        .map(|p| p.map(|x| (x / h).floor() as i64))
        .collect();
    let mut sets = UnionFind::new(mesh.vertices.len());
    for f in &mesh.faces {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            if cell[a as usize] == cell[b as usize] {
                sets.union(a, b);
            }
        }
    }
    // a set's root is its smallest member, met first
    let mut of = vec![u32::MAX; mesh.vertices.len()];
    let mut count = 0u32;
    for v in 0..mesh.vertices.len() as u32 {
        let r = sets.find(v);
        if r == v {
            of[v as usize] = count;
            count += 1;
        } else {
            of[v as usize] = of[r as usize];
        }
    }
    (of, count as usize)
}

/// The clustered mesh of [`cell_clusters`]' output: per cluster one
/// original vertex (see [`representatives`]), the faces whose three
/// corners fall in three clusters, each set of three corners once.
/// Vertices are in the order of their cells; faces by their corners.
pub(crate) fn clustered_mesh(mesh: &Mesh, of: &[u32], count: usize, h: f64) -> Mesh {
    let best = representatives(mesh, of, count, h);
    // clusters in the order of their cells (integers, the same in a
    // rounded copy), then of their representatives' coordinates (several
    // sheets in one cell): the collapse after this breaks ties by order
    let cell_of = |p: &[f64; 3]| p.map(|x| (x / h).floor() as i64);
    let mut order: Vec<u32> = (0..count as u32).collect();
    order.sort_by(|&a, &b| {
        let (pa, pb) = (
            &mesh.vertices[best[a as usize] as usize],
            &mesh.vertices[best[b as usize] as usize],
        );
        cell_of(pa)
            .cmp(&cell_of(pb))
            .then_with(|| pa.partial_cmp(pb).unwrap_or(std::cmp::Ordering::Equal))
    });
    let mut rank = vec![0u32; count];
    for (r, &c) in order.iter().enumerate() {
        rank[c as usize] = r as u32;
    }
    let vertices = order
        .iter()
        .map(|&c| mesh.vertices[best[c as usize] as usize])
        .collect();
    let mut faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| f.map(|v| rank[of[v as usize] as usize]))
        .collect();
    // faces too, by their corners' ranks, lowest corner first (winding kept)
    for f in faces.iter_mut() {
        let m = (0..3).min_by_key(|&k| f[k]).unwrap_or(0);
        f.rotate_left(m);
    }
    faces.sort_unstable();
    let faces = super::degenerate::distinct_faces(faces.as_flattened());
    Mesh { vertices, faces }
}

/// Each cluster's representative (#clusters vertex indices): the vertex of
/// least `|p − c|² + FEATURE_WEIGHT · e(p)`, with c its cell's centre and
/// e(p) its error against the cluster's quadric (Garland and Heckbert's
/// plane quadrics of the faces touching the cluster, area-weighted, divided
/// by their area: a squared distance). The error term keeps a box's edges
/// and corners, as meshoptimizer's clustering keeps them by the least error
/// alone; the distance term decides where errors are near-equal (a flat or
/// evenly curved patch, which rounding would order), and it has no ties:
/// the nearest to the cluster's mean would (the two vertices of a cluster
/// of two are equally near it). One continuous score, no threshold, so a
/// rounded copy changes the choice only where two candidates' scores agree
/// to the rounding. Before the score, a vertex that shares its position
/// with another (the copies of a non-manifold vertex the split made, where
/// two parts touch) is kept, so that the parts still touch there for the
/// bridging after (the resolution ladder's bead on a box's corner, at
/// 115k vertices: its mode 18.6% from the finest rung's without this,
/// 9.8% with it).
fn representatives(mesh: &Mesh, of: &[u32], count: usize, h: f64) -> Vec<u32> {
    let v = &mesh.vertices;
    // cluster quadrics: [a², ab, ac, ad, b², bc, bd, c², cd, d²] and area
    let mut quadric = vec![[0.0f64; 11]; count];
    for f in &mesh.faces {
        let [p, q, r] = f.map(|i| v[i as usize]);
        let n = crate::vector::cross(crate::vector::sub(q, p), crate::vector::sub(r, p));
        let len = crate::vector::norm(n);
        if !(len > 0.0) {
            continue;
        }
        let area = 0.5 * len;
        let [a, b, c] = n.map(|x| x / len);
        let d = -(a * p[0] + b * p[1] + c * p[2]);
        let terms = [
            a * a,
            a * b,
            a * c,
            a * d,
            b * b,
            b * c,
            b * d,
            c * c,
            c * d,
            d * d,
        ];
        let mut seen = [u32::MAX; 3];
        for (k, &i) in f.iter().enumerate() {
            let cl = of[i as usize];
            if seen[..k].contains(&cl) {
                continue;
            }
            seen[k] = cl;
            let qc = &mut quadric[cl as usize];
            for (t, x) in qc.iter_mut().zip(terms) {
                *t += area * x;
            }
            qc[10] += area;
        }
    }
    let error = |q: &[f64; 11], p: &[f64; 3]| {
        let [x, y, z] = *p;
        q[0] * x * x
            + 2.0 * q[1] * x * y
            + 2.0 * q[2] * x * z
            + 2.0 * q[3] * x
            + q[4] * y * y
            + 2.0 * q[5] * y * z
            + 2.0 * q[6] * y
            + q[7] * z * z
            + 2.0 * q[8] * z
            + q[9]
    };
    // (the repair's exact weld: each vertex to the first at its position)
    let mut coincident = vec![false; v.len()];
    for (i, &first) in crate::repair::weld_map(v, [0.0; 3], 0.0).iter().enumerate() {
        if first as usize != i {
            coincident[i] = true;
            coincident[first as usize] = true;
        }
    }
    let mut best = vec![(u8::MAX, f64::INFINITY, u32::MAX); count];
    for (i, (p, &c)) in v.iter().zip(of).enumerate() {
        let q = &quadric[c as usize];
        let share = error(q, p).max(0.0) / q[10].max(f64::MIN_POSITIVE);
        let centre: f64 = (0..3)
            .map(|k| (p[k] - ((p[k] / h).floor() + 0.5) * h).powi(2))
            .sum();
        let key = (
            u8::from(!coincident[i]),
            centre + FEATURE_WEIGHT * share,
            i as u32,
        );
        let b = &best[c as usize];
        if key.0 < b.0 || (key.0 == b.0 && key.1 < b.1) {
            best[c as usize] = key;
        }
    }
    best.into_iter().map(|b| b.2).collect()
}

/// The clustering of [`cell_clusters`] with the most clusters at or below
/// `max`, its cell side searched (a surface of area `area` meets about
/// 1.5 area / h² cells; each try is one pass over the mesh, three in all
/// on the benchmark's models); `None` when none of ten tries gets there (a
/// soup of more separate pieces than `max`).
pub(crate) fn cluster_into(mesh: &Mesh, area: f64, max: usize) -> Option<Mesh> {
    if mesh.vertices.is_empty() || !(area > 0.0) || max == 0 {
        return None;
    }
    let mut h = (1.5 * area / max as f64).sqrt();
    let mut best: Option<(Vec<u32>, usize, f64)> = None;
    for _ in 0..10 {
        let (of, count) = cell_clusters(mesh, h);
        if count <= max {
            let more = best.as_ref().is_none_or(|b| count > b.1);
            let enough = count as f64 >= 0.9 * max as f64;
            if more {
                best = Some((of, count, h));
            }
            if enough {
                break;
            }
        }
        // the count goes about as 1 / h²; aim a little below the top
        h *= (count as f64 / (0.95 * max as f64)).sqrt();
    }
    let (of, count, h) = best?;
    let m = clustered_mesh(mesh, &of, count, h);
    (m.faces.len() >= 4).then(|| super::gaps::compact(&m.vertices, m.faces))
}
