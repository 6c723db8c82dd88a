//! Filling holes: boundary loops short against their part's size.
//!
//! A hole changes the heat kernel far beyond its rim: with the Neumann
//! condition heat piles up along a boundary, so every rim becomes a ring
//! of signatures that the whole shape does not have, and a shape with
//! holes is described by its holes (a scan with gaps, a benchmark's
//! "partiality"). Capping a short loop gives back a closed surface whose
//! spectrum is close to the one without the hole; long loops (the border
//! of a face mask, of a sheet, the rim of a cup) are what the shape is and
//! stay open.

// `!(x > 0.0)` is also true for NaN, which these guards must catch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::topology::{connected_components, edge_faces};
use crate::vector::{norm, sub, triangle_area};
use crate::Mesh;

/// Caps every boundary loop of `mesh` whose length is at most `fraction`
/// × √(area of its connected part) with a fan of triangles around a new
/// vertex at the loop's centroid, oriented like the faces along the loop.
///
/// - `mesh`  V #V by 3, F #F by 3, consistently oriented, every vertex a
///   single fan (as after [`crate::nonmanifold::split_nonmanifold`])
/// - returns the mesh (the original vertices and faces first, then one
///   vertex per hole and its fan) and the number of holes filled (0:
///   `mesh` itself, untouched)
///
/// A loop that cannot be traced unambiguously (a vertex with two outgoing
/// boundary edges: inconsistent orientation or a non-manifold vertex), or
/// whose cap would enclose almost no area (a slit), is left open. A circular hole of area a has length 2√(πa): with
/// `fraction` = 1 holes of up to 8% of their part's area are filled.
///
/// Cost: one [`edge_faces`] (O(#F)) and a walk along the boundary.
pub fn fill_holes(mesh: Mesh, fraction: f64) -> (Mesh, usize) {
    if !(fraction > 0.0) || mesh.faces.is_empty() {
        return (mesh, 0);
    }
    let n = mesh.vertices.len();
    const NONE: u32 = u32::MAX;
    const BAD: u32 = u32::MAX - 1;
    // each boundary edge as its face runs it; a vertex with two outgoing
    // ones is ambiguous
    let mut next = vec![NONE; n];
    for (u, v) in edge_faces(&mesh.faces).boundary_half_edges() {
        let u = u as usize;
        next[u] = if next[u] == NONE { v } else { BAD };
    }
    if next.iter().all(|&v| v == NONE) {
        return (mesh, 0);
    }
    let (label, parts) = connected_components(n, &mesh.faces);
    let mut part_area = vec![0.0; parts];
    for f in &mesh.faces {
        let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
        part_area[label[f[0] as usize] as usize] += triangle_area(a, b, c);
    }
    let Mesh {
        mut vertices,
        mut faces,
    } = mesh;
    let mut seen = vec![false; n];
    let mut filled = 0;
    let mut lp: Vec<u32> = Vec::new();
    for start in 0..n {
        if seen[start] || next[start] == NONE {
            continue;
        }
        lp.clear();
        let mut v = start;
        let closed = loop {
            if seen[v] || next[v] == BAD || next[v] == NONE {
                break false;
            }
            seen[v] = true;
            lp.push(v as u32);
            v = next[v] as usize;
            if v == start {
                break true;
            }
        };
        if !closed || lp.len() < 3 {
            continue;
        }
        // the loop's edges (p, q) and their lengths
        let edge = |k: usize| {
            let (p, q) = (
                vertices[lp[k] as usize],
                vertices[lp[(k + 1) % lp.len()] as usize],
            );
            (p, q, norm(sub(p, q)))
        };
        let length: f64 = (0..lp.len()).map(|k| edge(k).2).sum();
        let area = part_area[label[start] as usize];
        if !(length <= fraction * area.sqrt()) {
            continue;
        }
        // the centroid of the loop as a polygon (its vertices weighted by
        // their two half edges), so that a loop sampled unevenly gets its
        // middle, not the middle of its dense side
        let mut c = [0.0; 3];
        for k in 0..lp.len() {
            let (p, q, l) = edge(k);
            for d in 0..3 {
                c[d] += l * (p[d] + q[d]) / 2.0;
            }
        }
        if !(length > 0.0) {
            continue;
        }
        let c = c.map(|x| x / length);
        // a loop that encloses (almost) nothing is a slit, not a hole (the
        // two sides of a T-junction, a seam exported twice): a cap would
        // be triangles of no area, on which the Laplacian has no weights.
        // A circle encloses L²/4π; caps under a hundredth of that, or with
        // a triangle of none, are left open.
        let fan = |k: usize| {
            let (p, q, _) = edge(k);
            triangle_area(p, q, c)
        };
        let cap: f64 = (0..lp.len()).map(fan).sum();
        let least = (0..lp.len()).map(fan).fold(f64::INFINITY, f64::min);
        if !(cap >= 0.01 * length * length / (4.0 * std::f64::consts::PI))
            || !(least > 1e-6 * length * length)
        {
            continue;
        }
        let centre = vertices.len() as u32;
        vertices.push(c);
        // the faces along the loop run u → v; the cap runs v → u
        for k in 0..lp.len() {
            let (u, v) = (lp[k], lp[(k + 1) % lp.len()]);
            faces.push([v, u, centre]);
        }
        filled += 1;
    }
    (Mesh { vertices, faces }, filled)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;
    use crate::topology::MeshStats;

    /// A sphere with the faces around `count` vertices removed (holes of
    /// one ring each).
    fn holed(count: usize) -> Mesh {
        let mut m = icosphere(1.0, 3);
        let centres: Vec<u32> = (0..count as u32).map(|k| 7 + 97 * k).collect();
        m.faces.retain(|f| !f.iter().any(|v| centres.contains(v)));
        m
    }

    #[test]
    fn small_holes_are_capped_and_the_surface_closes() {
        let m = holed(3);
        let before = MeshStats::of(&m);
        assert!(before.boundary_edges > 0);
        let (f, filled) = fill_holes(m.clone(), 1.0);
        assert_eq!(filled, 3);
        let after = MeshStats::of(&f);
        assert_eq!((after.boundary_edges, after.non_manifold_edges), (0, 0));
        // the original vertices and faces come first, untouched
        assert_eq!(&f.vertices[..m.vertices.len()], &m.vertices[..]);
        assert_eq!(&f.faces[..m.faces.len()], &m.faces[..]);
        // the caps are oriented like the sphere: its volume is the whole
        // sphere's again (within the caps' flatness)
        let whole = icosphere(1.0, 3).signed_volume();
        let capped = f.signed_volume();
        assert!((capped - whole).abs() < 1e-3 * whole, "{capped} {whole}");
    }

    #[test]
    fn a_slit_stays_open() {
        // a sheet cut along the middle of its middle row: the faces below
        // the cut use a copy of its inner vertex, so the boundary runs
        // along the cut and back, a loop that encloses nothing
        let mut m = crate::shapes::rectangle(4.0, 2.0, 4, 2);
        // vertex 7 = (2, 1); the faces of the lower row use vertex 15
        m.vertices.push(m.vertices[7]);
        let lower = 2 * 4;
        for f in m.faces[..lower].iter_mut() {
            for v in f.iter_mut() {
                if *v == 7 {
                    *v = 15;
                }
            }
        }
        // (at 2, the sheet's border, 12 against √8 of area, stays open)
        let (same, filled) = fill_holes(m.clone(), 2.0);
        assert_eq!(filled, 0);
        assert_eq!(same, m);
        // the same loop opened into a hole (the copy moved down) is capped
        m.vertices[15][1] = 0.5;
        let (_, filled) = fill_holes(m, 2.0);
        assert_eq!(filled, 1);
    }

    #[test]
    fn long_loops_stay_open() {
        // a hemisphere's rim is 2π against √(2π) of area: open at 1, capped
        // at 3
        let mut m = icosphere(1.0, 3);
        let keep: Vec<bool> = m.vertices.iter().map(|p| p[2] >= -1e-9).collect();
        m.faces.retain(|f| f.iter().all(|&v| keep[v as usize]));
        let (same, filled) = fill_holes(m.clone(), 1.0);
        assert_eq!(filled, 0);
        assert_eq!(same, m);
        let (_, filled) = fill_holes(m.clone(), 3.0);
        assert_eq!(filled, 1);
        let (_, filled) = fill_holes(m, 0.0);
        assert_eq!(filled, 0);
    }
}
