//! The triangulation transformation: 1→3 splits, edge flips and edge
//! collapses.

#![allow(clippy::needless_range_loop)]

use std::collections::HashSet;

use heatseek_mesh::vector::{add, dist2, dot, norm};
use heatseek_mesh::Mesh;

use super::edges::{vertex_faces, EdgeTable};
use super::geometry::*;
use super::rng::Rng;

/// Settings of [`remesh`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RemeshParams {
    /// Fraction of the faces split 1→3 at a random interior point.
    pub split_fraction: f64,
    /// Probability that an eligible interior edge is flipped.
    pub flip_fraction: f64,
    /// The vertex count to end at, as a multiple of the input's; collapses of
    /// short edges remove vertices until it is reached (or no collapse is
    /// left that keeps the surface valid).
    pub vertex_factor: f64,
}

impl RemeshParams {
    /// The settings of strength `s` (clamped to 1..=5): `6·s %` of the faces
    /// split, flip probability `0.1·s`, and a vertex count of `1 ± 0.04·s`
    /// times the input's (the sign drawn from `seed`: denser or coarser).
    pub fn for_strength(strength: u32, seed: u64) -> RemeshParams {
        let s = f64::from(strength.clamp(1, 5));
        let sign = if Rng::new(seed ^ 0x5157_4A1E).next_u64() & 1 == 0 {
            1.0
        } else {
            -1.0
        };
        RemeshParams {
            split_fraction: 0.06 * s,
            flip_fraction: 0.1 * s,
            vertex_factor: 1.0 + sign * 0.04 * s,
        }
    }
}

/// The triangulation transformation at `strength` (see
/// [`RemeshParams::for_strength`]).
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3 (#V' ≈ `vertex_factor`·#V), F' #F' by 3
pub fn triangulation(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    remesh(mesh, &RemeshParams::for_strength(strength, seed), seed)
}

/// A new triangulation of the same surface, in three passes:
///
/// 1. 1→3 split of a random `split_fraction` of the faces at a random interior
///    point (barycentric weights in [0.2, 0.6]): new vertices on the surface;
/// 2. flips of interior edges, each with probability `flip_fraction`, when the
///    two triangles are nearly coplanar (normals within 15°), the quad is
///    convex (the new normals agree with the old within 25°), the new diagonal
///    is not an edge yet, and the new triangles are not worse than the old
///    (or than a quality of 0.2);
/// 3. collapses of edges shorter than the median to their midpoint, in rounds
///    of independent collapses (no two share a 1-ring), until the vertex count
///    reaches `vertex_factor`·#V. A collapse keeps the topology (link
///    condition, no boundary vertex, no valence below 3) and folds nothing
///    (every moved triangle turns by under 25°).
///
/// Collapsed vertices sit at edge midpoints, so every vertex stays on (or,
/// after repeated collapses, within a chord of) the input surface; the area
/// changes by the flattening of those chords only. A closed mesh stays closed
/// and the number of components stays the same.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3, F' #F' by 3
pub fn remesh(mesh: &Mesh, params: &RemeshParams, seed: u64) -> Mesh {
    if !is_valid(mesh) || mesh.faces.is_empty() {
        return mesh.clone();
    }
    let mut rng = Rng::new(seed);
    let mut vertices = mesh.vertices.clone();
    let mut faces = mesh.faces.clone();

    // 1. Splits.
    let original_faces = faces.len();
    for f in 0..original_faces {
        if rng.uniform() >= params.split_fraction {
            continue;
        }
        let [a, b, c] = faces[f];
        let w = [
            0.5 + rng.uniform(),
            0.5 + rng.uniform(),
            0.5 + rng.uniform(),
        ];
        let sum = w[0] + w[1] + w[2];
        let (pa, pb, pc) = (
            vertices[a as usize],
            vertices[b as usize],
            vertices[c as usize],
        );
        let p = [0, 1, 2].map(|k| (w[0] * pa[k] + w[1] * pb[k] + w[2] * pc[k]) / sum);
        let m = vertices.len() as u32;
        vertices.push(p);
        faces[f] = [a, b, m];
        faces.push([b, c, m]);
        faces.push([c, a, m]);
    }

    // 2. Flips.
    flip_edges(&vertices, &mut faces, params.flip_fraction, &mut rng);

    // 3. Collapses.
    let alive = referenced_count(vertices.len(), &faces);
    let target = (params.vertex_factor * mesh.vertices.len() as f64).round() as usize;
    if alive > target {
        collapse_edges(&mut vertices, &mut faces, alive - target, &mut rng);
    }
    compact(&vertices, &faces)
}

/// Mesh quality of a triangle: 4√3·area / (sum of squared edge lengths),
/// 1 for an equilateral triangle, 0 for a degenerate one.
pub(crate) fn quality(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let s = dist2(a, b) + dist2(b, c) + dist2(c, a);
    if s > 0.0 {
        4.0 * 3f64.sqrt() * 0.5 * norm(face_cross(a, b, c)) / s
    } else {
        0.0
    }
}

pub(crate) fn flip_edges(
    vertices: &[[f64; 3]],
    faces: &mut [[u32; 3]],
    fraction: f64,
    rng: &mut Rng,
) {
    const COPLANAR: f64 = 0.966; // cos 15°
    const AGREE: f64 = 0.906; // cos 25°
    let edges = EdgeTable::build(faces);
    let mut existing: HashSet<(u32, u32)> = edges.pairs.iter().map(|&[a, b]| (a, b)).collect();
    let mut order: Vec<u32> = (0..edges.pairs.len() as u32).collect();
    rng.shuffle(&mut order);
    let mut locked = vec![false; faces.len()];
    for e in order {
        if rng.uniform() >= fraction {
            continue;
        }
        let e = e as usize;
        let inc = edges.incident(e);
        if inc.len() != 2 || inc[0].1 == inc[1].1 {
            continue;
        }
        // f1 runs a→b (a < b), f2 runs b→a.
        let (f1, f2) = if inc[0].1 {
            (inc[0].0, inc[1].0)
        } else {
            (inc[1].0, inc[0].0)
        };
        let (f1, f2) = (f1 as usize, f2 as usize);
        if locked[f1] || locked[f2] {
            continue;
        }
        let [a, b] = edges.pairs[e];
        let c = third(faces[f1], a, b);
        let d = third(faces[f2], a, b);
        if c == d || existing.contains(&(c.min(d), c.max(d))) {
            continue;
        }
        let p = |i: u32| vertices[i as usize];
        let n1 = unit(face_cross(p(a), p(b), p(c)));
        let n2 = unit(face_cross(p(b), p(a), p(d)));
        if dot(n1, n2) < COPLANAR {
            continue;
        }
        let avg = unit(add(n1, n2));
        let t1 = [a, d, c];
        let t2 = [d, b, c];
        let m1 = unit(face_cross(p(t1[0]), p(t1[1]), p(t1[2])));
        let m2 = unit(face_cross(p(t2[0]), p(t2[1]), p(t2[2])));
        if dot(m1, avg) < AGREE || dot(m2, avg) < AGREE {
            continue;
        }
        let old_q = quality(p(a), p(b), p(c)).min(quality(p(b), p(a), p(d)));
        let new_q =
            quality(p(t1[0]), p(t1[1]), p(t1[2])).min(quality(p(t2[0]), p(t2[1]), p(t2[2])));
        if new_q < old_q.min(0.2) {
            continue;
        }
        faces[f1] = t1;
        faces[f2] = t2;
        locked[f1] = true;
        locked[f2] = true;
        existing.remove(&(a, b));
        existing.insert((c.min(d), c.max(d)));
    }
}

/// Collapses up to `wanted` short edges, in rounds of independent collapses.
pub(crate) fn collapse_edges(
    vertices: &mut [[f64; 3]],
    faces: &mut Vec<[u32; 3]>,
    wanted: usize,
    rng: &mut Rng,
) {
    const AGREE: f64 = 0.906; // cos 25°
    const MAX_VALENCE: usize = 12;
    let mut done = 0;
    for _round in 0..64 {
        if done >= wanted {
            break;
        }
        let n = vertices.len();
        let edges = EdgeTable::build(faces);
        if edges.pairs.is_empty() {
            break;
        }
        let adjacency = edges.vertex_adjacency(n);
        let incidence = vertex_faces(n, faces);
        // Vertices on a boundary, a non-manifold or an inconsistently oriented
        // edge never move: collapsing there could change the topology.
        let mut fixed = vec![false; n];
        for e in 0..edges.pairs.len() {
            let inc = edges.incident(e);
            if inc.len() != 2 || inc[0].1 == inc[1].1 {
                let [a, b] = edges.pairs[e];
                fixed[a as usize] = true;
                fixed[b as usize] = true;
            }
        }
        let lengths: Vec<f64> = edges
            .pairs
            .iter()
            .map(|&[a, b]| dist2(vertices[a as usize], vertices[b as usize]))
            .collect();
        let median = {
            let mut sorted_lengths = lengths.clone();
            let mid = sorted_lengths.len() / 2;
            sorted_lengths.select_nth_unstable_by(mid, f64::total_cmp);
            sorted_lengths[mid]
        };
        let mut order: Vec<u32> = (0..edges.pairs.len() as u32)
            .filter(|&e| {
                let [a, b] = edges.pairs[e as usize];
                lengths[e as usize] <= median && !fixed[a as usize] && !fixed[b as usize]
            })
            .collect();
        rng.shuffle(&mut order);
        let mut locked = vec![false; n];
        // Valences as this round's collapses change them (an opposite vertex
        // may be shared by two collapses of the round).
        let mut degree: Vec<usize> = (0..n as u32)
            .map(|v| adjacency.neighbours(v).len())
            .collect();
        let mut collapses: Vec<(u32, u32, [f64; 3])> = Vec::new();
        for e in order {
            if done + collapses.len() >= wanted {
                break;
            }
            let [a, b] = edges.pairs[e as usize];
            if locked[a as usize] || locked[b as usize] {
                continue;
            }
            let inc = edges.incident(e as usize);
            if inc.len() != 2 {
                continue;
            }
            let c = third(faces[inc[0].0 as usize], a, b);
            let d = third(faces[inc[1].0 as usize], a, b);
            let (na, nb) = (adjacency.neighbours(a), adjacency.neighbours(b));
            // Link condition: a and b share exactly the two opposite vertices.
            if c == d || common_count(na, nb) != 2 {
                continue;
            }
            // The merged vertex has valence deg a + deg b − 4, and c and d
            // lose one each: keep every valence at 3 or more.
            let merged = na.len() + nb.len();
            if degree[c as usize] <= 3
                || degree[d as usize] <= 3
                || merged < 7
                || merged - 4 > MAX_VALENCE
            {
                continue;
            }
            let m = midpoint(vertices[a as usize], vertices[b as usize]);
            let moved_ok = incidence
                .neighbours(a)
                .iter()
                .chain(incidence.neighbours(b))
                .all(|&f| {
                    let tri = faces[f as usize];
                    if tri.contains(&a) && tri.contains(&b) {
                        return true;
                    }
                    let old = tri.map(|i| vertices[i as usize]);
                    let new = tri.map(|i| {
                        if i == a || i == b {
                            m
                        } else {
                            vertices[i as usize]
                        }
                    });
                    let (no, nn) = (
                        unit(face_cross(old[0], old[1], old[2])),
                        unit(face_cross(new[0], new[1], new[2])),
                    );
                    let (qo, qn) = (
                        quality(old[0], old[1], old[2]),
                        quality(new[0], new[1], new[2]),
                    );
                    dot(no, nn) >= AGREE && qn >= qo.min(0.1)
                });
            if !moved_ok {
                continue;
            }
            for &x in na.iter().chain(nb) {
                locked[x as usize] = true;
            }
            locked[a as usize] = true;
            locked[b as usize] = true;
            degree[c as usize] -= 1;
            degree[d as usize] -= 1;
            collapses.push((a, b, m));
        }
        if collapses.is_empty() {
            break;
        }
        done += collapses.len();
        let mut target: Vec<u32> = (0..n as u32).collect();
        for &(a, b, m) in &collapses {
            vertices[a as usize] = m;
            target[b as usize] = a;
        }
        faces.retain_mut(|f| {
            *f = f.map(|i| target[i as usize]);
            f[0] != f[1] && f[1] != f[2] && f[0] != f[2]
        });
    }
}

/// Size of the intersection of two sorted lists.
pub(crate) fn common_count(a: &[u32], b: &[u32]) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

/// The corner of `tri` that is neither `a` nor `b`.
pub(crate) fn third(tri: [u32; 3], a: u32, b: u32) -> u32 {
    tri.into_iter()
        .find(|&x| x != a && x != b)
        .unwrap_or(tri[0])
}
