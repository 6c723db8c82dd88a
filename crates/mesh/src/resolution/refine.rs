//! Refinement below the band: conforming red–green splits of the long
//! edges.

// `!(x > 0.0)` is also true for NaN, which these guards must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use std::collections::HashMap;

use crate::vector::{dist2, triangle_area};
use crate::Mesh;

/// Refines until the mesh has about `min_vertices` vertices: each pass
/// splits every edge longer than ℓ at its midpoint (ℓ the edge length of a
/// uniform triangulation of the same area with `min_vertices` vertices,
/// V ≈ 2A / (√3 ℓ²)), closes the marking so that no face has exactly two
/// split edges, and splits faces conformingly (red–green refinement: one
/// split edge → 2 triangles, three → 4). Long edges go first, so badly
/// shaped triangles improve; positions are only ever midpoints, so the
/// surface does not change, and the result does not depend on vertex or
/// face order.
pub fn refine(mesh: &Mesh, min_vertices: usize) -> Mesh {
    let mut v = mesh.vertices.clone();
    let mut faces = mesh.faces.clone();
    let area: f64 = faces
        .iter()
        .map(|f| triangle_area(v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]))
        .sum();
    if !(area > 0.0) || faces.is_empty() {
        return mesh.clone();
    }
    let mut ell = (2.0 * area / (3f64.sqrt() * min_vertices as f64)).sqrt();
    // a cap so that no pass can explode (a pass at most quadruples faces)
    let cap = 4 * min_vertices.max(v.len());
    for _pass in 0..24 {
        if v.len() >= min_vertices {
            break;
        }
        let ell2 = ell * ell;
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        for f in &faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                if !mid.contains_key(&key) && dist2(v[a as usize], v[b as usize]) > ell2 {
                    let (pa, pb) = (v[a as usize], v[b as usize]);
                    mid.insert(key, v.len() as u32);
                    v.push([0, 1, 2].map(|i| 0.5 * (pa[i] + pb[i])));
                }
            }
        }
        if mid.is_empty() {
            // every edge is below ℓ but the band is not reached: shorter ℓ
            ell /= std::f64::consts::SQRT_2;
            continue;
        }
        // Closure: a face with two split edges gets its third split too, so
        // that every face splits in 2 or in 4 and no diagonal has to be
        // chosen (on symmetric meshes the two diagonals tie, and the choice
        // would depend on vertex numbering).
        loop {
            let mut added = false;
            for f in &faces {
                let keys = [0, 1, 2].map(|k| {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    (a.min(b), a.max(b))
                });
                if keys.iter().filter(|k| mid.contains_key(k)).count() == 2 {
                    for key in keys {
                        if let std::collections::hash_map::Entry::Vacant(e) = mid.entry(key) {
                            let (pa, pb) = (v[key.0 as usize], v[key.1 as usize]);
                            e.insert(v.len() as u32);
                            v.push([0, 1, 2].map(|i| 0.5 * (pa[i] + pb[i])));
                            added = true;
                        }
                    }
                }
            }
            if !added {
                break;
            }
        }
        let mut next = Vec::with_capacity(faces.len() * 2);
        for f in &faces {
            let m: [Option<u32>; 3] = [0, 1, 2].map(|k| {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                mid.get(&(a.min(b), a.max(b))).copied()
            });
            split_face(*f, m, &v, &mut next);
        }
        faces = next;
        if v.len() >= cap {
            break;
        }
    }
    Mesh { vertices: v, faces }
}

/// Splits face f = [v0, v1, v2] given the midpoints m[k] of its edges
/// (v_k, v_{k+1}), keeping its orientation.
pub(crate) fn split_face(
    f: [u32; 3],
    m: [Option<u32>; 3],
    v: &[[f64; 3]],
    out: &mut Vec<[u32; 3]>,
) {
    let marked = m.iter().filter(|x| x.is_some()).count();
    match marked {
        0 => out.push(f),
        1 => {
            // rotate so that the split edge is (a, b)
            let k = m.iter().position(|x| x.is_some()).unwrap_or(0);
            let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            let mab = m[k].unwrap_or(a);
            out.push([a, mab, c]);
            out.push([mab, b, c]);
        }
        2 => {
            // rotate so that the unsplit edge is (c, a): split ab and bc
            let k = m.iter().position(|x| x.is_none()).unwrap_or(0);
            // unsplit edge index k is (f[k], f[k+1]); call its ends c, a
            let (c, a, b) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            let mab = m[(k + 1) % 3].unwrap_or(a);
            let mbc = m[(k + 2) % 3].unwrap_or(b);
            out.push([mab, b, mbc]);
            // the quad a, mab, mbc, c: the shorter diagonal
            if dist2(v[a as usize], v[mbc as usize]) <= dist2(v[mab as usize], v[c as usize]) {
                out.push([a, mab, mbc]);
                out.push([a, mbc, c]);
            } else {
                out.push([a, mab, c]);
                out.push([mab, mbc, c]);
            }
        }
        _ => {
            let (m01, m12, m20) = (
                m[0].unwrap_or(f[0]),
                m[1].unwrap_or(f[1]),
                m[2].unwrap_or(f[2]),
            );
            out.push([f[0], m01, m20]);
            out.push([m01, f[1], m12]);
            out.push([m20, m12, f[2]]);
            out.push([m01, m12, m20]);
        }
    }
}
