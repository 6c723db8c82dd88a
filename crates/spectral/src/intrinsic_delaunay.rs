//! Intrinsic Delaunay triangulation by edge flips (Bobenko & Springborn 2007;
//! Fisher, Springborn, Schröder, Bobenko 2007).
//!
//! The surface metric is kept (edge lengths of the original triangles) while
//! the combinatorics change: every interior manifold edge whose opposite
//! angles sum to more than π is flipped, the new edge length being computed
//! in the planar unfolding of its two triangles. The resulting cotangent
//! weights are non-negative, which makes L a proper M-matrix even on meshes
//! with very obtuse triangles. Boundary and non-manifold edges are never
//! flipped.

use crate::boundary::edge_key;

const NONE: usize = usize::MAX;

/// An intrinsic triangulation: faces over the original vertices and the
/// length of the edge opposite each corner.
#[derive(Clone, Debug, PartialEq)]
pub struct IntrinsicTriangulation {
    /// #F by 3 vertex indices (same count as the input: flips keep #F)
    pub faces: Vec<[u32; 3]>,
    /// #F by 3 intrinsic lengths, `lengths[f][c]` opposite corner c
    pub lengths: Vec<[f64; 3]>,
    /// number of edge flips performed
    pub flips: usize,
    /// false if the flip budget ran out before every edge was Delaunay
    pub converged: bool,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Cotangent of the angle opposite edge `a` in a triangle with sides a, b, c;
/// finite even for degenerate triangles (area floored), so that an angle of π
/// gives a huge negative value and is flipped away.
fn cot_opposite(a: f64, b: f64, c: f64) -> f64 {
    let area = crate::geometry::heron_area(a, b, c).max(1e-300);
    (b * b + c * c - a * a) / (4.0 * area)
}

/// Angle between sides b and c of a triangle with opposite side a.
fn angle_opposite(a: f64, b: f64, c: f64) -> f64 {
    let cs = (b * b + c * c - a * a) / (2.0 * b * c);
    cs.clamp(-1.0, 1.0).acos()
}

/// Flips the input triangulation to an intrinsic Delaunay one.
///
/// Inputs: `vertices` #V by 3 positions, `faces` #F by 3 indices (validated).
/// Output: the intrinsic triangulation; its lumped/Voronoi masses and
/// cotangent weights are computed from `lengths`.
pub fn intrinsic_delaunay(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> IntrinsicTriangulation {
    let nf = faces.len();
    let mut fcs: Vec<[u32; 3]> = faces.to_vec();
    let mut len: Vec<[f64; 3]> = faces
        .iter()
        .map(|f| {
            let p = |c: usize| vertices[f[c] as usize];
            [dist(p(1), p(2)), dist(p(2), p(0)), dist(p(0), p(1))]
        })
        .collect();
    // twin half-edges: only edges with exactly two incident faces
    let mut keyed: Vec<(u64, usize)> = Vec::with_capacity(3 * nf);
    for (f, face) in fcs.iter().enumerate() {
        for c in 0..3 {
            let a = face[(c + 1) % 3];
            let b = face[(c + 2) % 3];
            if a != b && face[c] != a && face[c] != b {
                keyed.push((edge_key(a, b), 3 * f + c));
            }
        }
    }
    keyed.sort_unstable();
    let mut twin = vec![NONE; 3 * nf];
    let mut i = 0;
    while i < keyed.len() {
        let mut j = i + 1;
        while j < keyed.len() && keyed[j].0 == keyed[i].0 {
            j += 1;
        }
        if j - i == 2 {
            twin[keyed[i].1] = keyed[i + 1].1;
            twin[keyed[i + 1].1] = keyed[i].1;
        }
        i = j;
    }
    let mut stack: Vec<usize> = (0..3 * nf)
        .filter(|&h| twin[h] != NONE && h < twin[h])
        .collect();
    stack.reverse(); // process in increasing order (determinism is kept either way)
    let mut queued = vec![false; 3 * nf];
    for &h in &stack {
        queued[h] = true;
    }
    let budget = 50 * (3 * nf).max(1);
    let mut flips = 0usize;
    let mut converged = true;
    while let Some(h) = stack.pop() {
        queued[h] = false;
        let t = twin[h];
        if t == NONE {
            continue;
        }
        let (f, c) = (h / 3, h % 3);
        let (g, d) = (t / 3, t % 3);
        let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
        let (lf, lg) = (len[f], len[g]);
        let cot_f = cot_opposite(lf[c], lf[c1], lf[c2]);
        let cot_g = cot_opposite(lg[d], lg[(d + 1) % 3], lg[(d + 2) % 3]);
        if !(cot_f + cot_g < -1e-12) {
            continue; // locally Delaunay (or NaN: leave it alone)
        }
        let (vi, vj, vk) = (fcs[f][c], fcs[f][c1], fcs[f][c2]);
        let vl = fcs[g][d];
        if vl == vi || vl == vj || vl == vk {
            continue; // would create a loop edge: keep the triangulation simple
        }
        let Some(pj) = (0..3).find(|&x| fcs[g][x] == vj) else {
            continue;
        };
        let Some(pk) = (0..3).find(|&x| fcs[g][x] == vk) else {
            continue;
        };
        if flips >= budget {
            converged = false;
            break;
        }
        let l_jk = lf[c];
        let l_ik = lf[c1];
        let l_ij = lf[c2];
        let l_jl = lg[pk];
        let l_kl = lg[pj];
        // unfold the two triangles around j: angle(i j k) + angle(k j l)
        let theta = angle_opposite(l_ik, l_ij, l_jk) + angle_opposite(l_kl, l_jk, l_jl);
        let l_il2 = l_ij * l_ij + l_jl * l_jl - 2.0 * l_ij * l_jl * theta.cos();
        let l_il = l_il2.max(0.0).sqrt();
        // outer neighbours: A (i,j) B (k,i) from f; C (j,l) D (l,k) from g
        let na = twin[3 * f + c2];
        let nb = twin[3 * f + c1];
        let nc = twin[3 * g + pk];
        let nd = twin[3 * g + pj];
        // f' = [i, j, l], g' = [i, l, k]
        fcs[f] = [vi, vj, vl];
        len[f] = [l_jl, l_il, l_ij];
        fcs[g] = [vi, vl, vk];
        len[g] = [l_kl, l_ik, l_il];
        let set = |twin: &mut Vec<usize>, a: usize, b: usize| {
            twin[a] = b;
            if b != NONE {
                twin[b] = a;
            }
        };
        set(&mut twin, 3 * f, nc);
        set(&mut twin, 3 * f + 2, na);
        set(&mut twin, 3 * g, nd);
        set(&mut twin, 3 * g + 1, nb);
        set(&mut twin, 3 * f + 1, 3 * g + 2);
        flips += 1;
        for hh in [3 * f, 3 * f + 2, 3 * g, 3 * g + 1] {
            if twin[hh] != NONE && !queued[hh] && !queued[twin[hh]] {
                queued[hh] = true;
                stack.push(hh);
            }
        }
    }
    IntrinsicTriangulation {
        faces: fcs,
        lengths: len,
        flips,
        converged,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flips_bad_quad() {
        // a flat quad split along its long diagonal: the two opposite angles
        // are obtuse (sum > pi), so the edge flips to the short diagonal
        let v = [
            [0.0, 0.0, 0.0],
            [4.0, 0.0, 0.0],
            [2.0, 0.5, 0.0],
            [2.0, -0.5, 0.0],
        ];
        let f = [[0u32, 3, 1], [0, 1, 2]];
        let t = intrinsic_delaunay(&v, &f);
        assert_eq!(t.flips, 1);
        assert!(t.converged);
        // the new diagonal is 2-3 of length 1
        let mut found = false;
        for (face, l) in t.faces.iter().zip(&t.lengths) {
            for c in 0..3 {
                let a = face[(c + 1) % 3];
                let b = face[(c + 2) % 3];
                if (a == 2 && b == 3) || (a == 3 && b == 2) {
                    assert!((l[c] - 1.0).abs() < 1e-12);
                    found = true;
                }
            }
        }
        assert!(found);
    }
}
