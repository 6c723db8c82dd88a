//! The partiality transformation: holes grown from random faces, and a
//! planar cut.

#![allow(clippy::needless_range_loop)]

use std::collections::{HashMap, VecDeque};

use heatseek_mesh::vector::{dot, norm};
use heatseek_mesh::Mesh;

use super::edges::EdgeTable;
use super::geometry::*;
use super::rng::Rng;

/// Settings of [`cut_holes`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartialityParams {
    /// Number of holes.
    pub holes: usize,
    /// Area of each hole, as a fraction of the input's total area.
    pub hole_fraction: f64,
    /// Area cut off by a random plane, as a fraction of the total (0: no cut).
    pub cut_fraction: f64,
}

impl PartialityParams {
    /// The settings of strength `s` (clamped to 1..=5): `s` holes of 3% of the
    /// area each, and from s = 4 a planar cut of 10% (s = 4) or 20% (s = 5).
    /// Removed in all: 3%, 6%, 9%, 22%, 35%.
    pub fn for_strength(strength: u32) -> PartialityParams {
        let s = strength.clamp(1, 5);
        PartialityParams {
            holes: s as usize,
            hole_fraction: 0.03,
            cut_fraction: match s {
                4 => 0.1,
                5 => 0.2,
                _ => 0.0,
            },
        }
    }

    /// The fraction of the area these settings remove (before the small
    /// leftover components go).
    pub fn removed_fraction(&self) -> f64 {
        self.holes as f64 * self.hole_fraction + self.cut_fraction
    }
}

/// The partiality transformation at `strength` (see
/// [`PartialityParams::for_strength`]).
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3, F' #F' by 3, with open boundaries
pub fn partiality(mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
    cut_holes(mesh, &PartialityParams::for_strength(strength), seed)
}

/// Removes parts of the surface:
///
/// 1. when `cut_fraction > 0`, clips the mesh by a plane of random normal,
///    placed so that about that fraction of the area lies beyond it (the
///    crossing triangles are split at the plane, so the cut is straight);
/// 2. `holes` times, grows a patch of faces breadth-first (across shared
///    edges) from a random remaining face until it holds `hole_fraction` of
///    the input's area, and removes it;
/// 3. drops the components with fewer than 1% of the remaining faces (always
///    keeping the largest) and the vertices no face uses.
///
/// - `mesh`  V #V by 3, F #F by 3
/// - returns V' #V' by 3, F' #F' by 3
pub fn cut_holes(mesh: &Mesh, params: &PartialityParams, seed: u64) -> Mesh {
    if !is_valid(mesh) || mesh.faces.is_empty() {
        return mesh.clone();
    }
    let mut rng = Rng::new(seed);
    let total_area = mesh.total_area();
    let (vertices, faces) = if params.cut_fraction > 0.0 {
        let normal = loop {
            let g = [rng.gaussian(), rng.gaussian(), rng.gaussian()];
            if norm(g) > 1e-6 {
                break unit(g);
            }
        };
        plane_cut(mesh, normal, params.cut_fraction.min(1.0))
    } else {
        (mesh.vertices.clone(), mesh.faces.clone())
    };

    // Holes.
    let areas: Vec<f64> = faces
        .iter()
        .map(|f| 0.5 * norm(face_cross_idx(&vertices, *f)))
        .collect();
    let edges = EdgeTable::build(&faces);
    let adjacency = edges.face_adjacency(faces.len());
    let mut removed = vec![false; faces.len()];
    let mut queue = VecDeque::new();
    let mut in_patch = vec![false; faces.len()];
    for _ in 0..params.holes {
        let remaining: usize = removed.iter().filter(|r| !**r).count();
        if remaining == 0 {
            break;
        }
        // A uniformly random remaining face: the k-th one not removed.
        let k = rng.below(remaining as u64) as usize;
        let Some(seed_face) = (0..faces.len()).filter(|&f| !removed[f]).nth(k) else {
            break;
        };
        let goal = params.hole_fraction * total_area;
        let mut area = 0.0;
        let mut patch = Vec::new();
        queue.clear();
        queue.push_back(seed_face as u32);
        in_patch[seed_face] = true;
        while let Some(f) = queue.pop_front() {
            area += areas[f as usize];
            patch.push(f);
            if area >= goal {
                break;
            }
            for &g in adjacency.neighbours(f) {
                if !removed[g as usize] && !in_patch[g as usize] {
                    in_patch[g as usize] = true;
                    queue.push_back(g);
                }
            }
        }
        for &f in &patch {
            removed[f as usize] = true;
        }
        // Faces queued but not taken go back to the pool.
        for f in queue.drain(..) {
            in_patch[f as usize] = false;
        }
        for &f in &patch {
            in_patch[f as usize] = false;
        }
    }
    let faces: Vec<[u32; 3]> = faces
        .into_iter()
        .zip(removed)
        .filter(|(_, r)| !r)
        .map(|(f, _)| f)
        .collect();
    let faces = drop_small_components(vertices.len(), faces, 0.01);
    compact(&vertices, &faces)
}

/// Clips `mesh` by the plane of unit `normal` whose far side holds about
/// `fraction` of the area (measured by face centroids). Returns the vertices
/// (input ones, then the points on cut edges) and the kept faces.
pub(crate) fn plane_cut(
    mesh: &Mesh,
    normal: [f64; 3],
    fraction: f64,
) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let total = mesh.total_area();
    let mut by_height: Vec<(f64, f64)> = (0..mesh.faces.len())
        .map(|f| {
            let [a, b, c] = mesh.faces[f].map(|i| mesh.vertices[i as usize]);
            let centroid = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
            (dot(centroid, normal), mesh.face_area(f))
        })
        .collect();
    by_height.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut acc = 0.0;
    let mut offset = by_height.last().map_or(0.0, |x| x.0);
    for &(h, a) in &by_height {
        acc += a;
        if acc >= fraction * total {
            offset = h;
            break;
        }
    }
    let mut vertices = mesh.vertices.clone();
    // Signed distance beyond the plane; > 0 is cut away.
    let d: Vec<f64> = mesh
        .vertices
        .iter()
        .map(|&p| dot(p, normal) - offset)
        .collect();
    let mut on_edge: HashMap<(u32, u32), u32> = HashMap::new();
    // The point where edge i–j (i kept, j cut) crosses the plane.
    let mut cross_point = |i: u32, j: u32, vertices: &mut Vec<[f64; 3]>| -> u32 {
        let (di, dj) = (d[i as usize], d[j as usize]);
        let t = di / (di - dj);
        // A crossing within 0.01% of the edge from the kept corner is the
        // corner: the sliver it would leave is dropped as degenerate.
        if t.is_nan() || t <= 1e-4 {
            return i;
        }
        *on_edge.entry((i.min(j), i.max(j))).or_insert_with(|| {
            let (p, q) = (vertices[i as usize], vertices[j as usize]);
            vertices.push([0, 1, 2].map(|k| p[k] + t * (q[k] - p[k])));
            (vertices.len() - 1) as u32
        })
    };
    let mut faces = Vec::with_capacity(mesh.faces.len());
    for &tri in &mesh.faces {
        let cut = tri.map(|i| d[i as usize] > 0.0);
        match cut.iter().filter(|c| **c).count() {
            0 => faces.push(tri),
            3 => {}
            1 => {
                // Rotate so that the cut corner comes first: (c, k1, k2).
                let r = cut.iter().position(|c| *c).unwrap_or(0);
                let [c, k1, k2] = [tri[r], tri[(r + 1) % 3], tri[(r + 2) % 3]];
                let p1 = cross_point(k2, c, &mut vertices);
                let p2 = cross_point(k1, c, &mut vertices);
                faces.push([p2, k1, k2]);
                faces.push([p2, k2, p1]);
            }
            _ => {
                // Rotate so that the kept corner comes first: (k, c1, c2).
                let r = cut.iter().position(|c| !*c).unwrap_or(0);
                let [k, c1, c2] = [tri[r], tri[(r + 1) % 3], tri[(r + 2) % 3]];
                let p1 = cross_point(k, c1, &mut vertices);
                let p2 = cross_point(k, c2, &mut vertices);
                faces.push([k, p1, p2]);
            }
        }
    }
    faces.retain(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2]);
    (vertices, faces)
}

/// Keeps the faces of components (through shared vertices) that hold at least
/// `fraction` of the faces, and always the largest component.
pub(crate) fn drop_small_components(
    n: usize,
    faces: Vec<[u32; 3]>,
    fraction: f64,
) -> Vec<[u32; 3]> {
    if faces.is_empty() {
        return faces;
    }
    let (label, count) = heatseek_mesh::topology::connected_components(n, &faces);
    let mut size = vec![0usize; count];
    for f in &faces {
        size[label[f[0] as usize] as usize] += 1;
    }
    let largest = (0..count)
        .max_by_key(|&c| (size[c], std::cmp::Reverse(c)))
        .unwrap_or(0);
    let min = fraction * faces.len() as f64;
    faces
        .into_iter()
        .filter(|f| {
            let c = label[f[0] as usize] as usize;
            c == largest || size[c] as f64 >= min
        })
        .collect()
}
