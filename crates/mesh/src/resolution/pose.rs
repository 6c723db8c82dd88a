//! The canonical pose: the model in a frame of its own (centred, on its
//! principal axes, unit RMS radius) and its vertices and faces in an order
//! given by those coordinates, so that a moved, rescaled or renumbered copy
//! is the same input to the steps after it.

// `!(x > 0.0)` is also true for NaN, which these guards must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use super::groups::{coordinate_groups, group_grid};
use crate::frame::{area_moments, symmetric_eigen3, AreaMoments};
use crate::vector::{cross, det3, diagonal, dot, sub};
use crate::Mesh;

/// The mesh in a frame of its own: centred on its area centroid, rotated
/// onto its principal axes (largest first, each axis's sign fixed by the
/// third moment along it), scaled to unit RMS radius; vertices and faces in
/// an order given by those coordinates.
///
/// The spectrum does not depend on any of this (the Laplacian is invariant
/// under rigid motions, and every shape is rescaled to the area A0 later),
/// but simplification, micro-clustering and k-means do depend on vertex
/// order and on f32 rounding of positions. In this frame a rigidly moved,
/// rescaled or renumbered copy of a mesh is the same input, bit for bit up
/// to rounding, so it gets the same working mesh and the same summary (the
/// "same shape found first" requirement). Shapes with symmetric inertia
/// (a sphere, a cube) have no unique frame; their copies still match up to
/// the simplification's choices.
pub fn canonical_pose(mesh: &Mesh) -> (Mesh, Frame) {
    canonical_frame(mesh, true)
}

/// [`canonical_pose`], in canonical order only if `order`.
pub(crate) fn canonical_frame(mesh: &Mesh, order: bool) -> (Mesh, Frame) {
    let sorted = |m: Mesh| if order { canonical_order(m) } else { m };
    let v = &mesh.vertices;
    let identity = Frame {
        centre: [0.0; 3],
        axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        scale: 1.0,
    };
    if v.is_empty() {
        return (mesh.clone(), identity);
    }
    // area-weighted centroid and second moments over the triangles (vertex
    // sums would depend on tessellation density)
    let Some(AreaMoments {
        areas,
        area,
        centre: c,
        second,
    }) = area_moments(v, &mesh.faces)
    else {
        return (sorted(mesh.clone()), identity);
    };
    let (vals, axes) = symmetric_eigen3(second);
    let rms = (vals.iter().sum::<f64>() / area).sqrt();
    if !(rms > 0.0) {
        return (sorted(mesh.clone()), identity);
    }
    let mut axes = axes;
    // third moments along the three axes in one pass over the faces (one
    // gather of each face's corners, not three: on millions of faces the
    // gathers are the cost)
    let mut skew = [0.0f64; 3];
    for (f, &w) in mesh.faces.iter().zip(&areas) {
        let m = sub(
            [0, 1, 2]
                .map(|k| (v[f[0] as usize][k] + v[f[1] as usize][k] + v[f[2] as usize][k]) / 3.0),
            c,
        );
        for (s, e) in skew.iter_mut().zip(&axes) {
            let t = dot(m, *e);
            *s += w * t * t * t;
        }
    }
    for (e, s) in axes.iter_mut().zip(skew) {
        if s < 0.0 {
            *e = e.map(|x| -x);
        }
    }
    // A third moment that vanishes to rounding (a mirror-symmetric area
    // distribution) leaves its axis's sign to noise, and two equal moments
    // (a body of revolution, a regular prism) leave their pair of axes to
    // the eigensolver: a copy would get another frame, another vertex
    // order and another simplification. Small models get a frame of their
    // own instead; above the limit, the noise decides.
    if mesh.faces.len() <= SYMMETRIC_FRAME_MAX_FACES {
        // rounding of a float file moves a third moment by about 1e-8 of
        // area × rms³, six-digit text by about 1e-6
        let tiny = 1e-5 * area * rms.powi(3);
        let mut undecided: Vec<usize> = (0..3).filter(|&k| skew[k].abs() <= tiny).collect();
        if let Some(unique) = degenerate_pair(vals) {
            if let Some((fixed, second)) = symmetric_plane_axes(mesh, &areas, c, axes, unique) {
                axes = fixed;
                // the plane's first axis is fixed by its angle, its second
                // is u × that axis: it follows u's sign
                let u_undecided = undecided.contains(&unique);
                undecided.clear();
                if u_undecided {
                    undecided.extend([unique, second]);
                }
            }
        }
        if !undecided.is_empty() {
            axes = least_of_flips(mesh, c, rms, axes, &undecided);
        }
    }
    let mirrored = det3(axes) < 0.0;
    let vertices = v
        .iter()
        .map(|p| {
            let d = sub(*p, c);
            [0, 1, 2].map(|k| dot(d, axes[k]) / rms)
        })
        .collect();
    let frame = Frame {
        centre: c,
        axes,
        scale: rms,
    };
    // a mirroring frame (an axis's sign chosen by its third moment) would
    // reverse every triangle's winding in the canonical mesh: keep it as
    // the model's, so that a mirror-symmetric model and its rotated copy
    // give simplification the same oriented triangles
    let faces = if mirrored {
        mesh.faces.iter().map(|f| [f[0], f[2], f[1]]).collect()
    } else {
        mesh.faces.clone()
    };
    (sorted(Mesh { vertices, faces }), frame)
}

/// Above this many faces a symmetric model's frame is left to rounding
/// (its search costs a few hundred harmonics per face and up to eight
/// sorts of the vertices; the models it serves are small CAD and generated
/// parts, and a larger one is clustered onto a grid anyway).
pub(crate) const SYMMETRIC_FRAME_MAX_FACES: usize = 400_000;

/// Highest angular harmonic searched: regular n-gons up to 256 sides.
pub(crate) const SYMMETRIC_PLANE_MAX_HARMONIC: usize = 256;

/// The index of the one moment that differs from the two others when two
/// of the three (sorted descending) agree to 1e-4 of the largest, so that
/// the rounding of a float file (1e-8) or of six-digit text (1e-6) would
/// turn their axes; None when all three are distinct or all three agree
/// (no axis to measure angles about).
pub(crate) fn degenerate_pair(vals: [f64; 3]) -> Option<usize> {
    let tol = 1e-4 * vals[0].abs();
    let close01 = (vals[0] - vals[1]).abs() <= tol;
    let close12 = (vals[1] - vals[2]).abs() <= tol;
    match (close01, close12) {
        (true, false) => Some(2),
        (false, true) => Some(0),
        _ => None,
    }
}

/// Fixes the two axes of a degenerate plane by the shape's own angular
/// structure: about the unique axis u, the first angular harmonic
/// c_m = Σ_faces area · r · e^{i m θ} (θ the centroid's angle in the
/// plane, r its distance from the axis) that is not zero to rounding gives
/// the angle arg(c_m)/m, defined up to a turn of 2π/m, which for a shape
/// whose lower harmonics vanish is (to rounding) a symmetry of it. Inputs:
/// the mesh, its face areas, its area centroid `c`, the principal axes
/// (rows, `unique` the index of u). Output: the axes with the plane's two
/// rotated to that angle (right-handed about u) and the index of the
/// plane's second axis (u × the first), or None when every
/// harmonic up to [`SYMMETRIC_PLANE_MAX_HARMONIC`] vanishes (a fine body of
/// revolution: any angle is as good).
pub(crate) fn symmetric_plane_axes(
    mesh: &Mesh,
    areas: &[f64],
    c: [f64; 3],
    axes: [[f64; 3]; 3],
    unique: usize,
) -> Option<([[f64; 3]; 3], usize)> {
    let u = axes[unique];
    let (i, j) = match unique {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let a = axes[i];
    let b = cross(u, a);
    let v = &mesh.vertices;
    // per face: its weight and e^{iθ}, then the harmonics by powers
    let mut unit: Vec<(f64, [f64; 2])> = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0;
    for (f, &w) in mesh.faces.iter().zip(areas) {
        let m = sub(
            [0, 1, 2]
                .map(|k| (v[f[0] as usize][k] + v[f[1] as usize][k] + v[f[2] as usize][k]) / 3.0),
            c,
        );
        let (x, y) = (dot(m, a), dot(m, b));
        let r = x.hypot(y);
        if w > 0.0 && r > 0.0 {
            unit.push((w * r, [x / r, y / r]));
            total += w * r;
        }
    }
    if !(total > 0.0) {
        return None;
    }
    let mut power: Vec<[f64; 2]> = vec![[1.0, 0.0]; unit.len()];
    for m in 1..=SYMMETRIC_PLANE_MAX_HARMONIC {
        let (mut re, mut im) = (0.0, 0.0);
        for ((w, e), p) in unit.iter().zip(power.iter_mut()) {
            *p = [p[0] * e[0] - p[1] * e[1], p[0] * e[1] + p[1] * e[0]];
            re += w * p[0];
            im += w * p[1];
        }
        // rounding leaves about 1e-15 of the total in a vanishing harmonic,
        // a float file about 1e-8, six-digit text about 1e-6
        if re.hypot(im) > 1e-4 * total {
            let phi = im.atan2(re) / m as f64;
            let (cs, sn) = (phi.cos(), phi.sin());
            let a2 = [0, 1, 2].map(|k| cs * a[k] + sn * b[k]);
            let mut out = axes;
            out[i] = a2;
            out[j] = cross(u, a2);
            return Some((out, j));
        }
    }
    None
}

/// Of the frames that flip the signs of some of the axes `flips` (rows of
/// `axes`), the one whose canonical mesh comes first: its vertices' grouped
/// coordinates ([`coordinate_groups`], so that rounding noise does not
/// decide), sorted, then (among frames whose vertices tie) its triangles
/// in that numbering, sorted. A choice made by the shape itself: two flips
/// that give the same mesh are, to rounding, a symmetry of the mesh, and
/// either serves. Inputs: the mesh (V #V by 3, F #F by 3), the centre and
/// scale of the frame.
pub(crate) fn least_of_flips(
    mesh: &Mesh,
    c: [f64; 3],
    rms: f64,
    axes: [[f64; 3]; 3],
    flips: &[usize],
) -> [[f64; 3]; 3] {
    let q: Vec<[f64; 3]> = mesh
        .vertices
        .iter()
        .map(|p| {
            let d = sub(*p, c);
            [0, 1, 2].map(|k| dot(d, axes[k]) / rms)
        })
        .collect();
    // each axis's grouped coordinate in grid units, once: a flip negates
    // it (the snapping rounds half away from zero, so -x snaps to minus
    // what x snaps to)
    let diag = diagonal(&q);
    let grid = group_grid(diag);
    let units = [0, 1, 2].map(|k| {
        let (rank, values) = coordinate_groups(&q, k, diag);
        rank.into_iter()
            .map(|g| {
                if grid > 0.0 {
                    (values[g as usize] / grid).round() as i64
                } else {
                    g as i64
                }
            })
            .collect::<Vec<i64>>()
    });
    drop(q);
    let n = mesh.vertices.len();
    let candidates: Vec<[[f64; 3]; 3]> = (0u32..(1 << flips.len()))
        .map(|mask| {
            let mut a = axes;
            for (bit, &k) in flips.iter().enumerate() {
                if mask >> bit & 1 == 1 {
                    a[k] = a[k].map(|x| -x);
                }
            }
            a
        })
        .collect();
    let sign = |a: &[[f64; 3]; 3], k: usize| if dot(a[k], axes[k]) < 0.0 { -1 } else { 1 };
    let keyed = |a: &[[f64; 3]; 3]| -> Vec<([i64; 3], u32)> {
        let s = [0, 1, 2].map(|k| sign(a, k));
        let mut keyed: Vec<([i64; 3], u32)> = (0..n)
            .map(|i| ([0, 1, 2].map(|k| s[k] * units[k][i]), i as u32))
            .collect();
        keyed.sort_unstable();
        keyed
    };
    let keys_of = |k: &[([i64; 3], u32)]| k.iter().map(|e| e.0).collect::<Vec<[i64; 3]>>();
    // the least vertex keys first; triangles only where vertices tie (a
    // symmetric vertex set: a capsule's mirror, whose diagonals differ)
    let mut best: Vec<usize> = Vec::new();
    let mut best_keys: Option<Vec<[i64; 3]>> = None;
    for (ci, a) in candidates.iter().enumerate() {
        let keys = keys_of(&keyed(a));
        match best_keys.as_ref().map(|b| keys.cmp(b)) {
            None | Some(std::cmp::Ordering::Less) => {
                best = vec![ci];
                best_keys = Some(keys);
            }
            Some(std::cmp::Ordering::Equal) => best.push(ci),
            Some(std::cmp::Ordering::Greater) => {}
        }
    }
    if best.len() == 1 {
        return candidates[best[0]];
    }
    best.into_iter()
        .map(|ci| {
            let a = &candidates[ci];
            let mut rank = vec![0u32; n];
            for (r, &(_, i)) in keyed(a).iter().enumerate() {
                rank[i as usize] = r as u32;
            }
            (canonical_triangles(&mesh.faces, &rank, det3(*a) < 0.0), ci)
        })
        .min()
        .map_or(axes, |(_, ci)| candidates[ci])
}

/// The triangles renumbered by `rank`, each rotated to start at its least
/// vertex (winding reversed when `mirrored`, as [`canonical_frame`] stores
/// a mirroring frame's mesh), sorted.
pub(crate) fn canonical_triangles(
    faces: &[[u32; 3]],
    rank: &[u32],
    mirrored: bool,
) -> Vec<[u32; 3]> {
    let mut out: Vec<[u32; 3]> = faces
        .iter()
        .map(|f| {
            let g = if mirrored { [f[0], f[2], f[1]] } else { *f }.map(|i| rank[i as usize]);
            let m = (0..3).min_by_key(|&k| g[k]).unwrap_or(0);
            [g[m], g[(m + 1) % 3], g[(m + 2) % 3]]
        })
        .collect();
    out.sort_unstable();
    out
}

/// The canonical frame of a model: canonical q = axes · (p − centre) / scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub centre: [f64; 3],
    /// rows: the unit principal axes
    pub axes: [[f64; 3]; 3],
    pub scale: f64,
}

impl Frame {
    /// A canonical position back in the model's coordinates.
    pub fn to_model(&self, q: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|k| {
            self.centre[k]
                + self.scale
                    * (self.axes[0][k] * q[0] + self.axes[1][k] * q[1] + self.axes[2][k] * q[2])
        })
    }
}

/// Vertices sorted by their coordinates, faces by their sorted vertex
/// triples (each face rotated to start at its smallest index, keeping its
/// orientation).
///
/// Each coordinate is compared by its [`coordinate_groups`] rank, not by
/// its value: a ring of a body of revolution has one height, but read from
/// a float file or rotated its vertices' heights differ in the last bits,
/// and sorting by those bits would scramble the ring's order (and with it
/// the simplification) differently in every copy.
pub(crate) fn canonical_order(mesh: Mesh) -> Mesh {
    let n = mesh.vertices.len();
    let diag = diagonal(&mesh.vertices);
    let groups = [0, 1, 2].map(|k| coordinate_groups(&mesh.vertices, k, diag).0);
    // the keys sit in the sorted array (not behind an index), so the sort
    // walks memory in order; exact coordinates only break rare key ties
    let mut keyed: Vec<([u32; 3], u32)> = (0..n)
        .map(|i| ([groups[0][i], groups[1][i], groups[2][i]], i as u32))
        .collect();
    drop(groups);
    keyed.sort_unstable_by(|a, b| {
        a.0.cmp(&b.0)
            .then_with(|| {
                let (pa, pb) = (&mesh.vertices[a.1 as usize], &mesh.vertices[b.1 as usize]);
                pa.iter()
                    .zip(pb)
                    .fold(std::cmp::Ordering::Equal, |o, (x, y)| {
                        o.then(x.total_cmp(y))
                    })
            })
            .then(a.1.cmp(&b.1))
    });
    let order: Vec<u32> = keyed.into_iter().map(|(_, i)| i).collect();
    let mut rank = vec![0u32; n];
    for (r, &i) in order.iter().enumerate() {
        rank[i as usize] = r as u32;
    }
    let vertices = order.iter().map(|&i| mesh.vertices[i as usize]).collect();
    let mut faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| {
            let g = f.map(|i| rank[i as usize]);
            let m = (0..3).min_by_key(|&k| g[k]).unwrap_or(0);
            [g[m], g[(m + 1) % 3], g[(m + 2) % 3]]
        })
        .collect();
    crate::topology::sort_by_leading_vertex(&mut faces, n, |f| f[0]);
    Mesh { vertices, faces }
}
