//! Geometry the transformations share: centroid, normals, edge lengths,
//! compaction.

use heatseek_mesh::vector::{add, dist2, norm, sub};
use heatseek_mesh::Mesh;

use super::edges::EdgeTable;

/// Mean length of the mesh's undirected edges (0 without faces).
///
/// - `mesh`  V #V by 3, F #F by 3
pub fn mean_edge_length(mesh: &Mesh) -> f64 {
    if !is_valid(mesh) {
        return 0.0;
    }
    EdgeTable::build(&mesh.faces).mean_length(&mesh.vertices)
}

/// Unit area-weighted vertex normals (the sum of the incident faces' cross
/// products, normalized); zero for a vertex without a well-defined normal.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns N #V by 3
pub fn vertex_normals(mesh: &Mesh) -> Vec<[f64; 3]> {
    let mut normals = vec![[0.0; 3]; mesh.vertices.len()];
    if !is_valid(mesh) {
        return normals;
    }
    for f in &mesh.faces {
        let n = face_cross_idx(&mesh.vertices, *f);
        for &i in f {
            normals[i as usize] = add(normals[i as usize], n);
        }
    }
    normals.into_iter().map(unit).collect()
}

/// The area-weighted centroid of the surface (vertex mean without area).
pub(crate) fn centroid(mesh: &Mesh) -> [f64; 3] {
    let mut c = [0.0; 3];
    let mut area = 0.0;
    for f in &mesh.faces {
        let [a, b, d] = f.map(|i| mesh.vertices[i as usize]);
        let w = 0.5 * norm(face_cross(a, b, d));
        for k in 0..3 {
            c[k] += w * (a[k] + b[k] + d[k]) / 3.0;
        }
        area += w;
    }
    if area > 0.0 && c.iter().all(|x| x.is_finite()) {
        return c.map(|x| x / area);
    }
    let n = mesh.vertices.len().max(1) as f64;
    let mut m = [0.0; 3];
    for p in &mesh.vertices {
        for k in 0..3 {
            m[k] += p[k] / n;
        }
    }
    m
}

pub(crate) fn diagonal(mesh: &Mesh) -> f64 {
    mesh.bounding_box()
        .map_or(0.0, |(lo, hi)| dist2(lo, hi).sqrt())
}

/// Faces index the vertices and every coordinate is finite.
pub(crate) fn is_valid(mesh: &Mesh) -> bool {
    let n = mesh.vertices.len();
    n < u32::MAX as usize
        && mesh
            .faces
            .iter()
            .all(|f| f.iter().all(|&i| (i as usize) < n))
        && mesh
            .vertices
            .iter()
            .all(|p| p.iter().all(|c| c.is_finite()))
}

/// Drops faces with a repeated corner and the vertices no face uses,
/// renumbering the rest in their old order.
pub(crate) fn compact(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Mesh {
    let mut index = vec![u32::MAX; vertices.len()];
    let faces: Vec<[u32; 3]> = faces
        .iter()
        .copied()
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
        .collect();
    for f in &faces {
        for &i in f {
            index[i as usize] = 0;
        }
    }
    let mut kept = Vec::with_capacity(vertices.len());
    for (i, p) in vertices.iter().enumerate() {
        if index[i] != u32::MAX {
            index[i] = kept.len() as u32;
            kept.push(*p);
        }
    }
    Mesh {
        vertices: kept,
        faces: faces
            .into_iter()
            .map(|f| f.map(|i| index[i as usize]))
            .collect(),
    }
}

pub(crate) fn referenced_count(n: usize, faces: &[[u32; 3]]) -> usize {
    let mut used = vec![false; n];
    for f in faces {
        for &i in f {
            used[i as usize] = true;
        }
    }
    used.into_iter().filter(|u| *u).count()
}

pub(crate) fn sorted(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

pub(crate) fn midpoint(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|k| 0.5 * (a[k] + b[k]))
}

pub(crate) fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a);
    if n > 0.0 && n.is_finite() {
        a.map(|x| x / n)
    } else {
        [0.0; 3]
    }
}

/// (b − a) × (c − a): twice the area times the unit normal.
pub(crate) fn face_cross(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let (u, v) = (sub(b, a), sub(c, a));
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

pub(crate) fn face_cross_idx(vertices: &[[f64; 3]], f: [u32; 3]) -> [f64; 3] {
    let [a, b, c] = f.map(|i| vertices[i as usize]);
    face_cross(a, b, c)
}
