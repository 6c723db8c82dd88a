//! Closing gaps: boundary vertices of different components within a
//! tolerance of each other are welded.

// `!(x > 0.0)` is also true for NaN, which these guards must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use super::grid::PointGrid;
use crate::topology::connected_components;
use crate::union_find::UnionFind;
use crate::vector::{diagonal, dist2};
use crate::Mesh;

/// Welds boundary vertices of different components within `tolerance` ×
/// the bounding-box diagonal. Returns the mesh (unreferenced vertices and
/// collapsed faces dropped) and the number of vertices welded away.
///
/// Only boundary vertices take part and only across components: a slit or
/// a small hole inside one surface stays as it is, and no interior detail
/// finer than the tolerance is touched. A vertex is welded to the nearest
/// boundary vertex of each other component within the tolerance that has
/// it as its own nearest there, so a seam finer than the tolerance is
/// welded vertex to vertex, not into one point.
pub fn close_gaps(mesh: &Mesh, tolerance: f64) -> (Mesh, usize) {
    let (label, _) = connected_components(mesh.vertices.len(), &mesh.faces);
    close_gaps_between(mesh, tolerance, &label, &[])
}

/// [`close_gaps`] given the component `label` of each vertex, never
/// welding two copies of one vertex: the last `copies.len()` vertices are
/// copies of the vertices `copies` names (from
/// [`crate::nonmanifold::split_nonmanifold`]).
pub(crate) fn close_gaps_between(
    mesh: &Mesh,
    tolerance: f64,
    label: &[u32],
    copies: &[u32],
) -> (Mesh, usize) {
    let n = mesh.vertices.len();
    let first_copy = n - copies.len();
    let origin = |v: usize| {
        if v < first_copy {
            v
        } else {
            copies[v - first_copy] as usize
        }
    };
    let tol = tolerance * diagonal(&mesh.vertices);
    if !(tol > 0.0) || n == 0 {
        return (mesh.clone(), 0);
    }
    // boundary edges: used by exactly one face
    let mut edges: Vec<(u32, u32)> = Vec::with_capacity(mesh.faces.len() * 3);
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            edges.push((a.min(b), a.max(b)));
        }
    }
    edges.sort_unstable();
    let mut on_boundary = vec![false; n];
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j] == edges[i] {
            j += 1;
        }
        if j - i == 1 {
            on_boundary[edges[i].0 as usize] = true;
            on_boundary[edges[i].1 as usize] = true;
        }
        i = j;
    }
    drop(edges);
    let mut grid = PointGrid::new(tol);
    for v in 0..n {
        if on_boundary[v] {
            grid.insert(mesh.vertices[v], v as u32);
        }
    }
    // Each boundary vertex is welded to the nearest boundary vertex of each
    // other part within the tolerance, where that vertex sees it as its
    // nearest in return (mutual nearest neighbours per pair of parts). A
    // union of every pair within the tolerance chained along a seam once the
    // mesh was finer than the tolerance (a box of 1.9M vertices cut in two:
    // each vertex within reach of three of the other side, the whole seam
    // welded into one vertex and a hole torn there).
    let tol2 = tol * tol;
    let mut nearest: std::collections::HashMap<(u32, u32), (f64, u32)> =
        std::collections::HashMap::new();
    for v in 0..n {
        if !on_boundary[v] {
            continue;
        }
        let p = mesh.vertices[v];
        for w in grid.near(p) {
            let w = w as usize;
            if label[w] == label[v] || origin(w) == origin(v) {
                continue;
            }
            let d = dist2(p, mesh.vertices[w]);
            if !(d <= tol2) {
                continue;
            }
            let e = nearest.entry((v as u32, label[w])).or_insert((d, w as u32));
            if d < e.0 || (d == e.0 && (w as u32) < e.1) {
                *e = (d, w as u32);
            }
        }
    }
    let mut sets = UnionFind::new(n);
    let mut pairs: Vec<(u32, u32)> = nearest
        .iter()
        .filter(|(&(v, _), &(_, w))| {
            v < w && nearest.get(&(w, label[v as usize])).map(|x| x.1) == Some(v)
        })
        .map(|(&(v, _), &(_, w))| (v, w))
        .collect();
    // (the map's order is not the mesh's: unions in a fixed order)
    pairs.sort_unstable();
    for (v, w) in pairs {
        sets.union(v, w);
    }
    let mut welded = 0;
    let mut faces = Vec::with_capacity(mesh.faces.len());
    for f in &mesh.faces {
        let g = [sets.find(f[0]), sets.find(f[1]), sets.find(f[2])];
        if g[0] != g[1] && g[1] != g[2] && g[2] != g[0] {
            faces.push(g);
        }
    }
    for v in 0..n as u32 {
        if sets.find(v) != v {
            welded += 1;
        }
    }
    (compact(&mesh.vertices, faces), welded)
}

/// The mesh of `faces` over the vertices they use (kept in their order, so
/// a canonically ordered mesh stays so): `repair`'s compaction.
pub(crate) fn compact(vertices: &[[f64; 3]], faces: Vec<[u32; 3]>) -> Mesh {
    let (vertices, faces, _) = crate::repair::compact(vertices, faces);
    Mesh { vertices, faces }
}
