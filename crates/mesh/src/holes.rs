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
use crate::vector::{cross, dot, norm, sub, triangle_area};
use crate::Mesh;

/// Caps every boundary loop of `mesh` whose length is at most `fraction`
/// × √(area of its connected part), and that is short ([`ALWAYS_HOLE`])
/// or along which the surface leans into the cap (a hole, not a rim:
/// [`HOLE_COS`]), with a fan of triangles
/// around a new vertex at the loop's centroid, oriented like the faces
/// along the loop.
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
    // the face along each boundary edge u → next[u]
    let mut rim_face = vec![u32::MAX; n];
    for (fi, f) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k] as usize, f[(k + 1) % 3]);
            if next[a] == b {
                rim_face[a] = fi as u32;
            }
        }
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
        // A hole or a rim? A cap continues the surface across a hole: the
        // faces along the loop lie about in the cap's plane. Along a rim
        // the surface leaves that plane (a cup's wall stands at 90° to its
        // opening, a bowl's at 90° at its brim, a vase's neck too), and
        // capping would make a container a closed solid (a cup taller than
        // its radius has a rim of under 2 √area, the length rule alone
        // capped it).
        // Short loops are holes whatever the angle: a limb cut off a body
        // (the partiality of a scan) ends in a tube like a cup's wall, but
        // its loop is a small part of √area (a wrist 0.1, a thigh 0.4),
        // while a container's rim is its main dimension (a cup twice as
        // tall as wide 1.6, ten times 0.77).
        if !(length <= ALWAYS_HOLE * area.sqrt())
            && !(continuation(&vertices, &faces, &lp, &rim_face, c) >= HOLE_COS)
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

/// A loop longer than [`ALWAYS_HOLE`] × √area is capped only where the
/// surface along it leans into the cap: the length-weighted mean of |cos|
/// between the normals of the faces along the loop and the cap's
/// (vector-area) normal is at least this. The rim of a cup, a vase or a
/// hemispherical bowl, whose wall stands at 90° to its opening, has about
/// 0 (0.00 to 0.16 on the test set's vessels); the edge of a hole in a
/// sphere of half-angle θ has cos θ; a body cut by a plane (the partiality
/// of a scan) has 0.28 to 0.85 on the 25 cuts of the development benchmark
/// B0 whose loops the length rule admits (the largest threshold that caps
/// every one of them, rounded down to 0.05: leaving them open cost B0's
/// SS-BoF "All" EER 2.93% → 4.15%). A vessel whose wall leans more than
/// about 15° towards its opening (a flared lip, a bowl closing in past its
/// equator) reads like such a cut along its rim and is capped.
pub const HOLE_COS: f64 = 0.25;

/// Loops of at most this × √(area of their part) are capped whatever the
/// surface does along them (see [`fill_holes`]): a vessel keeps its rim
/// open up to a height of about 25 times its radius (a test tube's rim is
/// 0.5 √area).
pub const ALWAYS_HOLE: f64 = 0.5;

/// The mean |cos| of [`HOLE_COS`] for loop `lp` (vertices in boundary
/// order) with the cap's centre `c`; `rim_face[u]` is the face along the
/// boundary edge from u. 0 when the cap has no normal.
fn continuation(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    lp: &[u32],
    rim_face: &[u32],
    c: [f64; 3],
) -> f64 {
    let m = lp.len();
    let mut area = [0.0; 3];
    for k in 0..m {
        let (p, q) = (vertices[lp[k] as usize], vertices[lp[(k + 1) % m] as usize]);
        let a = cross(sub(p, c), sub(q, c));
        for d in 0..3 {
            area[d] += a[d];
        }
    }
    let na = norm(area);
    if !(na > 0.0) {
        return 0.0;
    }
    let axis = area.map(|x| x / na);
    let (mut sum, mut total) = (0.0, 0.0);
    for k in 0..m {
        let (p, q) = (vertices[lp[k] as usize], vertices[lp[(k + 1) % m] as usize]);
        let l = norm(sub(p, q));
        let fi = rim_face[lp[k] as usize];
        if fi == u32::MAX {
            continue;
        }
        let [a, b, d] = faces[fi as usize].map(|i| vertices[i as usize]);
        let nf = cross(sub(b, a), sub(d, a));
        let nn = norm(nf);
        if nn > 0.0 {
            sum += l * (dot(nf, axis) / nn).abs();
            total += l;
        }
    }
    if total > 0.0 {
        sum / total
    } else {
        0.0
    }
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
        // a hemisphere's rim is 2π against √(2π) of area: open at 1; at 3
        // the length would allow it, but it is a rim (the surface meets
        // the opening at 90°)
        let mut m = icosphere(1.0, 3);
        let keep: Vec<bool> = m.vertices.iter().map(|p| p[2] >= -1e-9).collect();
        m.faces.retain(|f| f.iter().all(|&v| keep[v as usize]));
        let (same, filled) = fill_holes(m.clone(), 1.0);
        assert_eq!(filled, 0);
        assert_eq!(same, m);
        let (_, filled) = fill_holes(m.clone(), 3.0);
        assert_eq!(filled, 0);
        let (_, filled) = fill_holes(m, 0.0);
        assert_eq!(filled, 0);
    }

    /// The default of `[pipeline.resolution] fill_holes`.
    const DEFAULT: f64 = 2.0;

    fn loops_filled(m: &Mesh) -> usize {
        fill_holes(m.clone(), DEFAULT).1
    }

    #[test]
    fn rims_of_cups_bowls_and_vases_stay_open_at_the_default() {
        use crate::shapes::{revolution, sampled_profile};
        // single-sheet cups of radius 1 from a saucer's height to a tall
        // glass's: h = 2 has a rim of 1.6 √area, under the length rule
        for h in [0.25, 0.5, 1.0, 2.0, 4.0] {
            let cup = revolution(
                &sampled_profile(&[[0.0, 0.0], [1.0, 0.0], [1.0, h]], 0.1),
                48,
            );
            assert!(MeshStats::of(&cup).boundary_edges > 0);
            assert_eq!(loops_filled(&cup), 0, "a cup of height {h} was capped");
        }
        // bowls: a hemisphere, and one closing in 10° past its equator
        for top in [90.0f64, 100.0] {
            let profile: Vec<[f64; 2]> = (0..=40)
                .map(|k| {
                    let a = (k as f64 / 40.0 * top).to_radians();
                    [a.sin(), 1.0 - a.cos()]
                })
                .collect();
            let bowl = revolution(&profile, 48);
            assert_eq!(loops_filled(&bowl), 0, "a bowl to {top}° was capped");
        }
        // a vase: body, shoulder, neck, a lip flared by 6°
        let vase = revolution(
            &sampled_profile(
                &[
                    [0.0, 0.0],
                    [0.8, 0.0],
                    [1.0, 1.2],
                    [0.35, 2.0],
                    [0.3, 2.4],
                    [0.32, 2.6],
                ],
                0.08,
            ),
            48,
        );
        assert_eq!(loops_filled(&vase), 0, "the vase was capped");
    }

    #[test]
    fn holes_of_several_sizes_are_capped_at_the_default() {
        // a sphere with the faces within θ of its north pole removed: the
        // surface at the hole is tilted θ from the cap
        let sphere = icosphere(1.0, 4);
        let hole = |deg: f64| {
            let mut m = sphere.clone();
            let c = deg.to_radians().cos();
            let gone: Vec<bool> = m.vertices.iter().map(|p| p[2] > c).collect();
            m.faces.retain(|f| !f.iter().any(|&v| gone[v as usize]));
            m
        };
        for deg in [5.0, 10.0, 20.0, 30.0, 45.0] {
            let m = hole(deg);
            assert!(MeshStats::of(&m).boundary_edges > 0);
            assert_eq!(loops_filled(&m), 1, "a hole of {deg}° stayed open");
        }
        // 80° gone (a third of the sphere) is an opening, not a hole
        assert_eq!(loops_filled(&hole(80.0)), 0);
        // several small holes in a torus's outer and inner sides
        let mut t = crate::shapes::torus(2.0, 0.7, 64, 32);
        let centres = [[2.7, 0.0, 0.0], [-1.3, 0.0, 0.0], [0.0, 2.0, 0.7]];
        t.faces.retain(|f| {
            !f.iter().any(|&v| {
                let p = t.vertices[v as usize];
                centres
                    .iter()
                    .any(|c| (0..3).map(|d| (p[d] - c[d]).powi(2)).sum::<f64>() < 0.15 * 0.15)
            })
        });
        assert_eq!(loops_filled(&t), 3);
    }
}
