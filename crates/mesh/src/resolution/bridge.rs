//! Bridging: parts still separate and close to each other are joined by
//! two triangles.

// `!(x > 0.0)` is also true for NaN, which these guards must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use super::gaps::compact;
use super::grid::PointGrid;
use crate::topology::connected_components;
use crate::union_find::UnionFind;
use crate::vector::dist2;
use crate::Mesh;

/// Joins parts that lie within `gap` working edge lengths of each other.
///
/// Inputs: a mesh (V #V by 3, F #F by 3), `gap` in units of the edge
/// length ℓ of a uniform mesh of the same area and vertex count. Output:
/// the mesh with bridge faces added, and how many bridges. Each part gets
/// its own zero eigenvalue and a heat kernel blind to the others, so a
/// model exported as touching pieces (wheels and body, a handle and its
/// mug) would be described as pieces. Between the closest vertex pairs of
/// different parts, in increasing distance as long as they join parts not
/// yet joined (Kruskal's spanning forest over parts), two triangles
/// (v, v′, w) and (w, w′, v) are added, v′ and w′ the neighbours of v and
/// w nearest the other side. In the cotangent Laplacian their weights
/// couple v and w about as strongly as a mesh edge of the same length: a
/// gap of ℓ conducts like an edge, a wider one less. Parts farther apart
/// than `gap` · ℓ stay apart (a scene of separate objects). Vertices at
/// the same position are welded instead (zero-area triangles would carry
/// infinite cotangents).
pub fn bridge_parts(mesh: &Mesh, gap: f64) -> (Mesh, usize) {
    let n = mesh.vertices.len();
    let (label, count) = connected_components(n, &mesh.faces);
    if count < 2 || !(gap > 0.0) || mesh.faces.is_empty() {
        return (mesh.clone(), 0);
    }
    let area = mesh.total_area();
    // V ≈ 2A / (√3 ℓ²) for a uniform triangulation
    let edge = (2.0 * area / (3f64.sqrt() * n as f64)).sqrt();
    let reach = gap * edge;
    if !(reach > 0.0) || !reach.is_finite() {
        return (mesh.clone(), 0);
    }
    let mut grid = PointGrid::new(reach);
    for (v, p) in mesh.vertices.iter().enumerate() {
        grid.insert(*p, v as u32);
    }
    // per vertex, its nearest vertex of another part within reach
    let reach2 = reach * reach;
    let mut candidates: Vec<(f64, u32, u32)> = Vec::new();
    for (v, p) in mesh.vertices.iter().enumerate() {
        let mut best: Option<(f64, u32)> = None;
        for w in grid.near(*p) {
            if label[w as usize] == label[v] {
                continue;
            }
            let d = dist2(*p, mesh.vertices[w as usize]);
            if d <= reach2 && best.is_none_or(|(bd, bw)| (d, w) < (bd, bw)) {
                best = Some((d, w));
            }
        }
        if let Some((d, w)) = best {
            candidates.push((d, v.min(w as usize) as u32, v.max(w as usize) as u32));
        }
    }
    if candidates.is_empty() {
        return (mesh.clone(), 0);
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            neighbours[a as usize].push(b);
            neighbours[b as usize].push(a);
        }
    }
    let nearest_neighbour = |v: u32, to: u32| -> Option<u32> {
        neighbours[v as usize].iter().copied().min_by(|&a, &b| {
            dist2(mesh.vertices[a as usize], mesh.vertices[to as usize])
                .total_cmp(&dist2(
                    mesh.vertices[b as usize],
                    mesh.vertices[to as usize],
                ))
                .then(a.cmp(&b))
        })
    };
    let mut sets = UnionFind::new(count);
    let mut faces = mesh.faces.clone();
    let mut weld: Vec<u32> = (0..n as u32).collect();
    let mut bridges = 0;
    let same_point = (1e-12 * reach).powi(2);
    for (d, v, w) in candidates {
        if !sets.union(label[v as usize], label[w as usize]) {
            continue;
        }
        bridges += 1;
        if d <= same_point {
            weld[w as usize] = v;
            continue;
        }
        if let (Some(v2), Some(w2)) = (nearest_neighbour(v, w), nearest_neighbour(w, v)) {
            faces.push([v, v2, w]);
            faces.push([w, w2, v]);
        }
    }
    if weld.iter().enumerate().any(|(i, &r)| r as usize != i) {
        for f in faces.iter_mut() {
            *f = f.map(|i| weld[i as usize]);
        }
        faces.retain(|f| f[0] != f[1] && f[1] != f[2] && f[2] != f[0]);
        return (compact(&mesh.vertices, faces), bridges);
    }
    (
        Mesh {
            vertices: mesh.vertices.clone(),
            faces,
        },
        bridges,
    )
}
