//! The working resolution: the mesh the spectrum is computed on.
//!
//! A model's cost in the spectral stage grows with its vertex count, and its
//! descriptors should not depend on how finely it was tessellated. Before the
//! Laplacian is built every mesh is brought into a vertex band
//! [`ResolutionOptions::min_vertices`, `max_vertices`]:
//!
//! 1. **split** at non-manifold vertices and edges
//!    ([`crate::nonmanifold::split_nonmanifold`], with `split_nonmanifold`),
//!    so that sheets touching in a point or along an edge of three or more
//!    faces exchange no heat there (the coarser the working mesh, the wider
//!    such a shortcut would be);
//! 2. **gaps closed** ([`close_gaps`]): boundary vertices of *different*
//!    connected components closer than `gap_tolerance` × the bounding-box
//!    diagonal are welded, so a model exported as pieces (a cut along seams,
//!    parts moved apart by rounding) gets the spectrum of one surface instead
//!    of one zero eigenvalue and one constant signature per piece;
//! 3. **holes capped** ([`crate::holes::fill_holes`], with `fill_holes`):
//!    boundary loops short against their part's size get a fan, so that a
//!    hole's rim (where heat piles up under the Neumann condition) does not
//!    describe the shape; borders, and slits of no area, stay open;
//! 4. **simplified** above the band ([`simplify`]): quadric-error edge
//!    collapse (meshoptimizer, with its regularization for well-shaped
//!    triangles), which keeps boundaries and topology; vertex clustering only
//!    when collapses cannot reach the target;
//! 5. **refined** below it ([`refine`]): conforming red–green splits of
//!    every edge longer than the edge length of a uniform mesh of
//!    `min_vertices` vertices, so an 8-vertex cube gets a meaningful
//!    spectrum and its flat faces stay flat;
//! 6. **bridged** ([`bridge_parts`]): parts still separate and close to
//!    each other are joined by two triangles.
//!
//! Only the spectral stage sees this mesh: the stored model, its digest and
//! its thumbnail stay the original.

// `!(x > 0.0)` is also true for NaN, which these guards must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use std::collections::HashMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::mesh::{bounding_box, sub, triangle_area};
use crate::topology::connected_components;
use crate::Mesh;

/// `[pipeline.resolution]`: the vertex band of the spectral stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResolutionOptions {
    /// Meshes with fewer vertices are refined up to about this many
    /// (0: never refined).
    pub min_vertices: usize,
    /// Meshes with more vertices are simplified down to at most this many
    /// (0: never simplified).
    pub max_vertices: usize,
    /// Boundary vertices of different components closer than this fraction
    /// of the bounding-box diagonal are welded (0: no gap closing).
    pub gap_tolerance: f64,
    /// Parts of the working mesh still separate after gap closing and
    /// within this many working edge lengths of each other are joined by
    /// two bridge triangles at their closest vertices (0: never), so that
    /// heat flows between them as across any edge of that length (a
    /// car's wheels and body, a handle that touches its mug).
    pub bridge_gap: f64,
    /// Split the mesh at non-manifold vertices and edges before anything
    /// else, so that faces stay joined only across manifold edges (not on
    /// meshes simplified by vertex clustering, which rejoins what it
    /// likes).
    pub split_nonmanifold: bool,
    /// After gap closing, boundary loops of at most this × √(area of
    /// their part) are capped ([`crate::holes::fill_holes`]; 0: never), so
    /// that holes do not describe the shape; longer borders stay open.
    pub fill_holes: f64,
}

impl Default for ResolutionOptions {
    fn default() -> Self {
        ResolutionOptions {
            min_vertices: 1000,
            max_vertices: 4000,
            gap_tolerance: 1e-3,
            bridge_gap: 2.0,
            split_nonmanifold: true,
            fill_holes: 2.0,
        }
    }
}

/// What [`working_mesh`] did; stored with every shape.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ResolutionReport {
    pub vertices_before: usize,
    pub vertices_after: usize,
    pub faces_before: usize,
    pub faces_after: usize,
    pub components_before: usize,
    pub components_after: usize,
    /// Vertices welded into another by gap closing.
    pub gap_vertices_welded: usize,
    /// With "+bridged" appended when separate parts were joined by bridge
    /// triangles ([`ResolutionOptions::bridge_gap`]; `components_after`
    /// counts the parts after that):
    /// "+split" when non-manifold vertices were split
    /// ([`ResolutionOptions::split_nonmanifold`]) and "+filled" when holes
    /// were capped ([`ResolutionOptions::fill_holes`]):
    /// "none", "simplified", "simplified_clustered" (vertex clustering to
    /// [`CLUSTER_TO`] × the band's top, then edge collapse), "simplified_sloppy"
    /// (vertex clustering only) or "refined".
    pub action: String,
    pub ms: f64,
}

/// Brings `mesh` into the band of `opts`.
///
/// Inputs: a clean mesh (V #V by 3, F #F by 3), the band. Output: the
/// working mesh (new vertex numbering) and what was done.
pub fn working_mesh(mesh: &Mesh, opts: &ResolutionOptions) -> (Mesh, ResolutionReport) {
    working_mesh_of(mesh, opts, None)
}

/// [`working_mesh`] of a mesh whose number of connected components is
/// already known (the loader's statistics count them): a single component
/// needs no labelling (0.3 s of a 5M-vertex model).
pub fn working_mesh_of(
    mesh: &Mesh,
    opts: &ResolutionOptions,
    components: Option<usize>,
) -> (Mesh, ResolutionReport) {
    let t = Instant::now();
    // a mesh that will be clustered first is put in canonical order only
    // after clustering (`simplify`): sorting millions of vertices and faces
    // took a fifth of the working resolution of a 5M-vertex model
    let clustered =
        opts.max_vertices > 0 && mesh.vertices.len() > CLUSTER_ABOVE * opts.max_vertices;
    let (canonical, frame) = canonical_frame(mesh, !clustered);
    // copies are appended and faces keep their order, so a canonical input
    // stays a deterministic one
    let (canonical, copies) = if opts.split_nonmanifold && !clustered {
        crate::nonmanifold::split_nonmanifold(canonical)
    } else {
        (canonical, Vec::new())
    };
    let split = copies.len();
    // the labels are only needed to close gaps between several components
    let (labels, components_split) = if components == Some(1) && split == 0 {
        (Vec::new(), 1)
    } else {
        connected_components(canonical.vertices.len(), &canonical.faces)
    };
    // the report counts the input's components, which a split can raise
    let components_before = match components {
        _ if split == 0 => components_split,
        Some(c) => c,
        None => connected_components(mesh.vertices.len(), &mesh.faces).1,
    };
    let mut report = ResolutionReport {
        vertices_before: mesh.vertices.len(),
        faces_before: mesh.faces.len(),
        components_before,
        action: "none".into(),
        ..Default::default()
    };
    let mut work = if opts.gap_tolerance > 0.0 && components_split > 1 {
        // copies of one vertex stay apart: welding them back would undo
        // the split (a few faces between adjacent welded vertices can come
        // off as a part of their own)
        let (m, welded) = close_gaps_between(&canonical, opts.gap_tolerance, &labels, &copies);
        report.gap_vertices_welded = welded;
        // welded faces point at their representatives: sort them again
        if clustered {
            m
        } else {
            canonical_order(m)
        }
    } else {
        canonical
    };
    let mut holes = 0;
    if opts.fill_holes > 0.0 && !clustered {
        let (m, filled) = crate::holes::fill_holes(work, opts.fill_holes);
        work = m;
        holes = filled;
    }
    // gap closing can take a mesh back under the clustering threshold;
    // `simplify` then collapses it directly, and it needs the order
    if clustered && work.vertices.len() <= CLUSTER_ABOVE * opts.max_vertices {
        work = canonical_order(work);
    }
    let n = work.vertices.len();
    if opts.max_vertices > 0 && n > opts.max_vertices {
        let (m, how) = simplify(&work, opts.max_vertices);
        work = m;
        report.action = how.as_str().into();
    } else if opts.min_vertices > 0 && n < opts.min_vertices {
        work = refine(&work, opts.min_vertices);
        report.action = "refined".into();
    }
    if split > 0 {
        report.action.push_str("+split");
    }
    if holes > 0 {
        report.action.push_str("+filled");
    }
    if opts.bridge_gap > 0.0 {
        let (m, bridges) = bridge_parts(&work, opts.bridge_gap);
        if bridges > 0 {
            work = m;
            report.action.push_str("+bridged");
        }
    }
    // back to the model's own frame (every working vertex is an original
    // vertex or a midpoint, so this only undoes a rigid motion and a scale)
    for p in work.vertices.iter_mut() {
        *p = frame.to_model(*p);
    }
    if det3(frame.axes) < 0.0 {
        for f in work.faces.iter_mut() {
            f.swap(1, 2);
        }
    }
    report.vertices_after = work.vertices.len();
    report.faces_after = work.faces.len();
    report.components_after = connected_components(work.vertices.len(), &work.faces).1;
    report.ms = t.elapsed().as_secs_f64() * 1e3;
    (work, report)
}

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
fn canonical_frame(mesh: &Mesh, order: bool) -> (Mesh, Frame) {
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
    let mut areas: Vec<f64> = Vec::with_capacity(mesh.faces.len());
    let mut area = 0.0;
    let mut c = [0.0f64; 3];
    for f in &mesh.faces {
        let (a, b, d) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
        let w = triangle_area(a, b, d);
        areas.push(w);
        area += w;
        for k in 0..3 {
            c[k] += w * (a[k] + b[k] + d[k]) / 3.0;
        }
    }
    if !(area > 0.0) {
        return (sorted(mesh.clone()), identity);
    }
    for x in c.iter_mut() {
        *x /= area;
    }
    let mut cov = [[0.0f64; 3]; 3];
    for (f, &w) in mesh.faces.iter().zip(&areas) {
        let p = [v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]].map(|q| sub(q, c));
        // exact second moment of a triangle: (Σ p_i p_iᵀ + (Σ p_i)(Σ p_i)ᵀ)/12
        let s = [0, 1, 2].map(|k| p[0][k] + p[1][k] + p[2][k]);
        for i in 0..3 {
            for j in 0..3 {
                let pp: f64 = p.iter().map(|q| q[i] * q[j]).sum();
                cov[i][j] += w * (pp + s[i] * s[j]) / 12.0;
            }
        }
    }
    let (vals, axes) = symmetric_eigen3(cov);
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
const SYMMETRIC_FRAME_MAX_FACES: usize = 400_000;

/// Highest angular harmonic searched: regular n-gons up to 256 sides.
const SYMMETRIC_PLANE_MAX_HARMONIC: usize = 256;

/// The index of the one moment that differs from the two others when two
/// of the three (sorted descending) agree to 1e-4 of the largest, so that
/// the rounding of a float file (1e-8) or of six-digit text (1e-6) would
/// turn their axes; None when all three are distinct or all three agree
/// (no axis to measure angles about).
fn degenerate_pair(vals: [f64; 3]) -> Option<usize> {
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
fn symmetric_plane_axes(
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
fn least_of_flips(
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
fn canonical_triangles(faces: &[[u32; 3]], rank: &[u32], mirrored: bool) -> Vec<[u32; 3]> {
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

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn det3(m: [[f64; 3]; 3]) -> f64 {
    dot(m[0], cross(m[1], m[2]))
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
fn canonical_order(mesh: Mesh) -> Mesh {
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

/// Eigenvalues (descending) and unit eigenvectors of a symmetric 3 × 3
/// matrix, by cyclic Jacobi rotations.
fn symmetric_eigen3(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let scale = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * scale || off == 0.0 {
            break;
        }
        for (p, r) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][r] == 0.0 {
                continue;
            }
            let theta = (a[r][r] - a[p][p]) / (2.0 * a[p][r]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let cs = 1.0 / (t * t + 1.0).sqrt();
            let sn = t * cs;
            for k in 0..3 {
                let (akp, akr) = (a[k][p], a[k][r]);
                a[k][p] = cs * akp - sn * akr;
                a[k][r] = sn * akp + cs * akr;
            }
            for k in 0..3 {
                let (apk, ark) = (a[p][k], a[r][k]);
                a[p][k] = cs * apk - sn * ark;
                a[r][k] = sn * apk + cs * ark;
            }
            for row in q.iter_mut() {
                let (qp, qr) = (row[p], row[r]);
                row[p] = cs * qp - sn * qr;
                row[r] = sn * qp + cs * qr;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| a[j][j].total_cmp(&a[i][i]));
    let vals = idx.map(|i| a[i][i]);
    let vecs = idx.map(|i| [q[0][i], q[1][i], q[2][i]]);
    (vals, vecs)
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn diagonal(v: &[[f64; 3]]) -> f64 {
    bounding_box(v).map_or(0.0, |(lo, hi)| {
        (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt()
    })
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum()
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        parent[x as usize] = parent[parent[x as usize] as usize];
        x = parent[x as usize];
    }
    x
}

/// Welds boundary vertices of different components within `tolerance` ×
/// the bounding-box diagonal. Returns the mesh (unreferenced vertices and
/// collapsed faces dropped) and the number of vertices welded away.
///
/// Only boundary vertices take part and only across components: a slit or
/// a small hole inside one surface stays as it is, and no interior detail
/// finer than the tolerance is touched.
pub fn close_gaps(mesh: &Mesh, tolerance: f64) -> (Mesh, usize) {
    let (label, _) = connected_components(mesh.vertices.len(), &mesh.faces);
    close_gaps_between(mesh, tolerance, &label, &[])
}

/// [`close_gaps`] given the component `label` of each vertex, never
/// welding two copies of one vertex: the last `copies.len()` vertices are
/// copies of the vertices `copies` names (from
/// [`crate::nonmanifold::split_nonmanifold`]).
fn close_gaps_between(mesh: &Mesh, tolerance: f64, label: &[u32], copies: &[u32]) -> (Mesh, usize) {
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
    let cell = |p: [f64; 3]| -> [i64; 3] {
        [
            (p[0] / tol).floor() as i64,
            (p[1] / tol).floor() as i64,
            (p[2] / tol).floor() as i64,
        ]
    };
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for v in 0..n {
        if on_boundary[v] {
            grid.entry(cell(mesh.vertices[v]))
                .or_default()
                .push(v as u32);
        }
    }
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let tol2 = tol * tol;
    for v in 0..n {
        if !on_boundary[v] {
            continue;
        }
        let p = mesh.vertices[v];
        let c = cell(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    for &w in list {
                        let w = w as usize;
                        if w > v
                            && label[w] != label[v]
                            && origin(w) != origin(v)
                            && dist2(p, mesh.vertices[w]) <= tol2
                        {
                            let (a, b) = (find(&mut parent, v as u32), find(&mut parent, w as u32));
                            if a != b {
                                parent[a.max(b) as usize] = a.min(b);
                            }
                        }
                    }
                }
            }
        }
    }
    let mut welded = 0;
    let mut faces = Vec::with_capacity(mesh.faces.len());
    for f in &mesh.faces {
        let g = [
            find(&mut parent, f[0]),
            find(&mut parent, f[1]),
            find(&mut parent, f[2]),
        ];
        if g[0] != g[1] && g[1] != g[2] && g[2] != g[0] {
            faces.push(g);
        }
    }
    for v in 0..n as u32 {
        if find(&mut parent, v) != v {
            welded += 1;
        }
    }
    (compact(&mesh.vertices, faces), welded)
}

/// The mesh of `faces` over the vertices they use (kept in their order, so
/// a canonically ordered mesh stays so): `repair`'s compaction.
fn compact(vertices: &[[f64; 3]], faces: Vec<[u32; 3]>) -> Mesh {
    let (vertices, faces, _) = crate::repair::compact(vertices, faces);
    Mesh { vertices, faces }
}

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
    let cell = |p: [f64; 3]| p.map(|x| (x / reach).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for (v, p) in mesh.vertices.iter().enumerate() {
        grid.entry(cell(*p)).or_default().push(v as u32);
    }
    // per vertex, its nearest vertex of another part within reach
    let reach2 = reach * reach;
    let mut candidates: Vec<(f64, u32, u32)> = Vec::new();
    for (v, p) in mesh.vertices.iter().enumerate() {
        let c = cell(*p);
        let mut best: Option<(f64, u32)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    for &w in list {
                        if label[w as usize] == label[v] {
                            continue;
                        }
                        let d = dist2(*p, mesh.vertices[w as usize]);
                        if d <= reach2 && best.is_none_or(|(bd, bw)| (d, w) < (bd, bw)) {
                            best = Some((d, w));
                        }
                    }
                }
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
    let mut parent: Vec<u32> = (0..count as u32).collect();
    let mut faces = mesh.faces.clone();
    let mut weld: Vec<u32> = (0..n as u32).collect();
    let mut bridges = 0;
    let same_point = (1e-12 * reach).powi(2);
    for (d, v, w) in candidates {
        let (a, b) = (
            find(&mut parent, label[v as usize]),
            find(&mut parent, label[w as usize]),
        );
        if a == b {
            continue;
        }
        parent[a.max(b) as usize] = a.min(b);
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

/// How [`simplify`] reached the band.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Simplified {
    /// the mesh was already within the band
    Unchanged,
    /// quadric-error edge collapse
    Collapsed,
    /// vertex clustering to [`CLUSTER_TO`] × the target, then edge collapse
    ClusteredThenCollapsed,
    /// vertex clustering alone (collapses could not reach the band)
    Sloppy,
}

impl Simplified {
    /// The name stored in [`ResolutionReport::action`].
    pub fn as_str(self) -> &'static str {
        match self {
            Simplified::Unchanged => "none",
            Simplified::Collapsed => "simplified",
            Simplified::ClusteredThenCollapsed => "simplified_clustered",
            Simplified::Sloppy => "simplified_sloppy",
        }
    }
}

/// Above `CLUSTER_ABOVE` × the target vertex count, a vertex-clustering pass
/// first brings the mesh to `CLUSTER_TO` × the target. Edge collapse costs
/// about 1.4 µs per input vertex (5.6 s on a 2M-vertex torus) while
/// clustering is linear and cheap (0.36 s there); clustering first, then
/// collapsing 64k vertices, took 1.04 s in all. Clustering merges what lies
/// within one grid cell, about 1/16 of the final edge length squared in
/// area, so the detail it can join is far below what the working mesh
/// resolves anyway; meshes of up to 32 × the band (all of the benchmark's)
/// never see it.
pub const CLUSTER_ABOVE: usize = 32;
/// See [`CLUSTER_ABOVE`].
pub const CLUSTER_TO: usize = 16;

/// Simplifies to at most `max_vertices` vertices (about). Returns the mesh
/// and how it was done.
///
/// Quadric-error edge collapse keeps the original positions of the vertices
/// it keeps (f64, untouched); meshoptimizer sees them as f32 relative to the
/// bounding-box centre, so models far from the origin lose nothing. Vertex
/// clustering (meshoptimizer's sloppy simplifier) also keeps original
/// vertices, one per cell.
pub fn simplify(mesh: &Mesh, max_vertices: usize) -> (Mesh, Simplified) {
    let n = mesh.vertices.len();
    if n <= max_vertices || mesh.faces.is_empty() {
        return (mesh.clone(), Simplified::Unchanged);
    }
    if n > CLUSTER_ABOVE * max_vertices {
        let positions = grouped_f32_positions(&mesh.vertices, false);
        let indices: &[u32] = mesh.faces.as_flattened();
        let faces_per_vertex = mesh.faces.len() as f64 / n as f64;
        // meshoptimizer's asserts (whole triangles, indices in range,
        // target ≤ count) hold by construction
        let target = ((faces_per_vertex * (CLUSTER_TO * max_vertices) as f64) as usize * 3)
            .clamp(12, indices.len());
        let clustered =
            meshopt::simplify_sloppy_decoder(indices, &positions, target, f32::MAX, None);
        let faces = distinct_faces(&clustered);
        if faces.len() >= 4 {
            // the coarse mesh in canonical order (the working mesh's
            // caller skipped it on the full one), then collapsed
            let coarse = canonical_order(compact(&mesh.vertices, faces));
            let (m, how) = collapse(&coarse, max_vertices);
            let how = match how {
                Simplified::Collapsed | Simplified::Unchanged => Simplified::ClusteredThenCollapsed,
                other => other,
            };
            return (m, how);
        }
    }
    collapse(mesh, max_vertices)
}

/// Coordinates within this fraction of the bounding-box diagonal of a
/// group's least value are one group: far above the rounding of a float
/// file (6e-8 of a coordinate) and far below the spacing of distinct
/// vertices.
const GROUP_TOLERANCE: f64 = 1e-6;

/// Group values are snapped to multiples of 2^-17 of the power of two
/// next above the diagonal: a power of two, so that the snapped values,
/// less a centre on the same grid, are exact in f32 and rounding noise in
/// the diagonal cannot move them.
const GROUP_GRID_BITS: i32 = 17;

fn group_grid(diag: f64) -> f64 {
    if diag > 0.0 && diag.is_finite() {
        2f64.powi(diag.log2().ceil() as i32 - GROUP_GRID_BITS)
    } else {
        0.0
    }
}

/// The coordinate `k` of every vertex, grouped: values sorted, a new group
/// at the first value more than [`GROUP_TOLERANCE`] × `diag` above the
/// group's least one (a group is never wider, however dense the mesh). Output: each vertex's group rank (#V), and each group's
/// value (its mean snapped to the grid of [`group_grid`]), the same
/// for every vertex of the group. Coordinates that agree in exact
/// arithmetic (a ring's height, a mirror pair's distance from the plane)
/// get one group and one value even after rounding, so that they stay tied
/// where the simplification compares them.
fn coordinate_groups(vertices: &[[f64; 3]], k: usize, diag: f64) -> (Vec<u32>, Vec<f64>) {
    let n = vertices.len();
    let mut order: Vec<(f64, u32)> = (0..n).map(|i| (vertices[i][k], i as u32)).collect();
    order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let tol = GROUP_TOLERANCE * diag;
    let grid = group_grid(diag);
    let mut rank = vec![0u32; n];
    let mut values = Vec::new();
    let (mut start, mut g) = (0usize, 0u32);
    for i in 0..n {
        if i > 0 && !(order[i].0 - order[start].0 <= tol) {
            values.push(group_value(&order[start..i], grid));
            start = i;
            g += 1;
        }
        rank[order[i].1 as usize] = g;
    }
    if n > 0 {
        values.push(group_value(&order[start..], grid));
    }
    (rank, values)
}

fn group_value(members: &[(f64, u32)], grid: f64) -> f64 {
    let mean = members.iter().map(|m| m.0).sum::<f64>() / members.len() as f64;
    if grid > 0.0 {
        (mean / grid).round() * grid
    } else {
        mean
    }
}

/// Positions as meshoptimizer reads them: f32, relative to the bounding
/// box's centre (so that models far from the origin lose no precision),
/// each coordinate its [`coordinate_groups`] value. The simplification
/// breaks ties between equal collapse errors by vertex order; rounding
/// noise in the positions would break them instead, differently in each
/// copy of a symmetric model. Only its choices of collapses read these:
/// the working mesh keeps the exact vertices.
fn f32_positions(vertices: &[[f64; 3]]) -> Vec<[f32; 3]> {
    grouped_f32_positions(vertices, true)
}

/// [`f32_positions`], or (`grouped` false) the plain positions: the vertex
/// clustering of a model of millions of vertices reads those (grouping
/// would cost three sorts and a hash of every vertex, and its cells round
/// anyway).
fn grouped_f32_positions(vertices: &[[f64; 3]], grouped: bool) -> Vec<[f32; 3]> {
    let (lo, hi) = bounding_box(vertices).unwrap_or(([0.0; 3], [0.0; 3]));
    if !grouped {
        let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
        return vertices
            .iter()
            .map(|p| [0, 1, 2].map(|k| (p[k] - c[k]) as f32))
            .collect();
    }
    let diag = diagonal(vertices);
    let grid = group_grid(diag);
    let c = [0, 1, 2].map(|k| {
        let c = 0.5 * (lo[k] + hi[k]);
        if grid > 0.0 {
            (c / grid).round() * grid
        } else {
            c
        }
    });
    let snapped = [0, 1, 2].map(|k| {
        let (rank, values) = coordinate_groups(vertices, k, diag);
        rank.into_iter()
            .map(|g| values[g as usize])
            .collect::<Vec<f64>>()
    });
    let mut out: Vec<[f32; 3]> = (0..vertices.len())
        .map(|i| [0, 1, 2].map(|k| (snapped[k][i] - c[k]) as f32))
        .collect();
    // distinct vertices snapped onto one point (an unwelded near-duplicate,
    // a feature finer than the grid) would read as an attribute seam to
    // meshoptimizer, which then locks them: those keep their own positions
    let mut first: HashMap<[u32; 3], u32> = HashMap::with_capacity(out.len());
    let mut shared = vec![false; out.len()];
    for (i, p) in out.iter().enumerate() {
        let key = p.map(f32::to_bits);
        match first.entry(key) {
            std::collections::hash_map::Entry::Occupied(e) => {
                shared[i] = true;
                shared[*e.get() as usize] = true;
            }
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(i as u32);
            }
        }
    }
    for (i, p) in out.iter_mut().enumerate() {
        if shared[i] {
            *p = [0, 1, 2].map(|k| (vertices[i][k] - c[k]) as f32);
        }
    }
    out
}

/// The triangles of a meshoptimizer index list, without degenerate ones or
/// repeats of the same three vertices (a folded pair, which the Laplacian
/// would count twice).
fn distinct_faces(indices: &[u32]) -> Vec<[u32; 3]> {
    let mut seen = std::collections::HashSet::with_capacity(indices.len() / 3);
    indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[2] != t[0])
        .filter(|f| {
            let mut k = *f;
            k.sort_unstable();
            seen.insert(k)
        })
        .collect()
}

/// Quadric-error edge collapse to at most `max_vertices` (vertex
/// clustering if collapses cannot get there).
fn collapse(mesh: &Mesh, max_vertices: usize) -> (Mesh, Simplified) {
    let n = mesh.vertices.len();
    if n <= max_vertices || mesh.faces.is_empty() {
        return (mesh.clone(), Simplified::Unchanged);
    }
    let positions = f32_positions(&mesh.vertices);
    let indices: &[u32] = mesh.faces.as_flattened();
    let faces_per_vertex = mesh.faces.len() as f64 / n as f64;
    let mut how = Simplified::Collapsed;
    // a closed surface of V vertices has 2V − 4 + 4·genus faces: asking
    // for faces_per_vertex × max_vertices would leave it a vertex or two
    // over the band and cost a second simplification (half the time of a
    // closed mesh's working resolution); eight faces fewer keep it inside
    let mut target_faces = ((faces_per_vertex * max_vertices as f64) as usize).saturating_sub(8);
    let mut out = mesh.clone();
    for attempt in 0..4 {
        let target = (3 * target_faces.max(4)).min(indices.len());
        let result = if attempt < 3 {
            meshopt::simplify_decoder(
                indices,
                &positions,
                target,
                f32::MAX,
                meshopt::SimplifyOptions::Regularize,
                None,
            )
        } else {
            how = Simplified::Sloppy;
            meshopt::simplify_sloppy_decoder(indices, &positions, target, f32::MAX, None)
        };
        let faces = distinct_faces(&result);
        if faces.is_empty() {
            break;
        }
        out = compact(&mesh.vertices, faces);
        if out.vertices.len() <= max_vertices {
            return (out, how);
        }
        // collapses blocked by topology: ask for fewer faces
        target_faces =
            (target_faces as f64 * max_vertices as f64 / out.vertices.len() as f64 * 0.95) as usize;
    }
    (out, how)
}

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
fn split_face(f: [u32; 3], m: [Option<u32>; 3], v: &[[f64; 3]], out: &mut Vec<[u32; 3]>) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;

    fn cube() -> Mesh {
        let v = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 1.0],
            [1.0, 1.0, 1.0],
            [0.0, 1.0, 1.0],
        ];
        let f = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [2, 3, 7],
            [2, 7, 6],
            [1, 2, 6],
            [1, 6, 5],
            [0, 4, 7],
            [0, 7, 3],
        ];
        Mesh {
            vertices: v,
            faces: f,
        }
    }

    fn closed_manifold(m: &Mesh) -> bool {
        let mut e: HashMap<(u32, u32), usize> = HashMap::new();
        for f in &m.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                *e.entry((a, b)).or_default() += 1;
            }
        }
        // every directed edge once, and its opposite once: closed, oriented
        e.iter()
            .all(|(&(a, b), &c)| c == 1 && e.get(&(b, a)) == Some(&1))
    }

    #[test]
    fn a_cube_is_refined_into_the_band_keeping_its_surface() {
        let cube = cube();
        let (w, r) = working_mesh(&cube, &ResolutionOptions::default());
        assert_eq!(r.action, "refined");
        assert!(w.vertices.len() >= 1000, "{} vertices", w.vertices.len());
        assert!(w.vertices.len() < 4000);
        assert!(closed_manifold(&w));
        // the same refinement in the cube's own frame
        let w = refine(&cube, 1000);
        assert!((w.total_area() - 6.0).abs() < 1e-12);
        assert!(closed_manifold(&w), "refinement broke the surface");
        // every vertex stays on the cube's surface
        assert!(w.vertices.iter().all(|p| p
            .iter()
            .any(|&x| x.abs() < 1e-12 || (x - 1.0).abs() < 1e-12)));
        assert_eq!(r.components_after, 1);
    }

    #[test]
    fn a_dense_sphere_is_simplified_into_the_band() {
        let s = shapes::icosphere(1.0, 6); // 40,962 vertices
        let opts = ResolutionOptions {
            max_vertices: 3000,
            ..Default::default()
        };
        let (w, r) = working_mesh(&s, &opts);
        assert_eq!(r.action, "simplified");
        assert!(
            w.vertices.len() <= 3000 && w.vertices.len() > 2000,
            "{}",
            w.vertices.len()
        );
        assert!(closed_manifold(&w), "simplification broke the surface");
        // told that it is one component (as the loader's statistics say),
        // the same working mesh without labelling the components
        let (h, rh) = working_mesh_of(&s, &opts, Some(1));
        assert_eq!((h.vertices, h.faces), (w.vertices.clone(), w.faces.clone()));
        assert_eq!(rh.components_before, r.components_before);
        let (w, how) = simplify(&s, 3000);
        assert_eq!(how, Simplified::Collapsed);
        let a = w.total_area();
        assert!((a - 4.0 * std::f64::consts::PI).abs() < 0.05, "area {a}");
        assert!(w
            .vertices
            .iter()
            .all(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs() < 1e-9));
    }

    #[test]
    fn a_very_dense_sphere_is_clustered_first_then_collapsed() {
        // 40,962 vertices against a band top of 1000: over CLUSTER_ABOVE ×
        let s = shapes::icosphere(1.0, 6);
        let opts = ResolutionOptions {
            max_vertices: 1000,
            ..Default::default()
        };
        let (w, r) = working_mesh(&s, &opts);
        assert_eq!(r.action, "simplified_clustered");
        assert!(
            w.vertices.len() <= 1000 && w.vertices.len() > 600,
            "{}",
            w.vertices.len()
        );
        assert!(closed_manifold(&w), "clustering broke the surface");
        assert_eq!(r.components_after, 1);
        let a = w.total_area();
        assert!((a - 4.0 * std::f64::consts::PI).abs() < 0.1, "area {a}");
        // the kept vertices are original ones, on the sphere
        assert!(w
            .vertices
            .iter()
            .all(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs() < 1e-9));
    }

    #[test]
    fn parts_within_the_bridge_gap_are_joined_and_farther_ones_are_not() {
        // two closed unit spheres (no boundary for gap closing to weld),
        // their surfaces a fraction of a working edge apart, then far
        let s = shapes::icosphere(1.0, 4); // 2,562 vertices each
        let pair = |gap: f64| {
            let n = s.vertices.len() as u32;
            let mut m = s.clone();
            m.vertices
                .extend(s.vertices.iter().map(|p| [p[0] + 2.0 + gap, p[1], p[2]]));
            m.faces.extend(s.faces.iter().map(|f| f.map(|i| i + n)));
            m
        };
        let opts = ResolutionOptions::default();
        // the working mesh's edge: about 0.2 on these spheres (5,124
        // vertices simplified to 4,000 over an area of 8π)
        let (w, r) = working_mesh(&pair(0.05), &opts);
        assert_eq!(r.components_before, 2);
        assert_eq!(r.components_after, 1, "{}", r.action);
        assert!(r.action.ends_with("+bridged"), "{}", r.action);
        // one bridge: two triangles more than the simplified spheres have
        let (_, plain) = working_mesh(
            &pair(0.05),
            &ResolutionOptions {
                bridge_gap: 0.0,
                ..opts
            },
        );
        assert_eq!(plain.components_after, 2);
        assert_eq!(w.faces.len(), plain.faces_after + 2);
        // a sphere's diameter apart: a scene of two objects, left alone
        let (_, r) = working_mesh(&pair(2.0), &opts);
        assert_eq!(r.components_after, 2);
        assert!(!r.action.contains("bridged"));
    }

    #[test]
    fn pieces_moved_apart_are_welded_back_and_separate_parts_are_not() {
        // a sphere cut into its two hemispheres, seam duplicated, one half
        // moved by 1e-4 of the diagonal
        let s = shapes::icosphere(1.0, 3);
        let n = s.vertices.len() as u32;
        let mut v = s.vertices.clone();
        v.extend(s.vertices.iter().map(|p| [p[0] + 2e-4, p[1], p[2]]));
        let faces: Vec<[u32; 3]> = s
            .faces
            .iter()
            .map(|f| {
                let up = f.iter().map(|&i| s.vertices[i as usize][2]).sum::<f64>() > 0.0;
                if up {
                    *f
                } else {
                    f.map(|i| i + n)
                }
            })
            .collect();
        let cut = compact(&v, faces);
        assert_eq!(connected_components(cut.vertices.len(), &cut.faces).1, 2);
        let keep = ResolutionOptions {
            min_vertices: 0,
            ..Default::default()
        };
        let (w, r) = working_mesh(&cut, &keep);
        assert_eq!(r.components_before, 2);
        assert_eq!(r.components_after, 1);
        assert!(r.gap_vertices_welded > 0);
        assert_eq!(w.vertices.len(), s.vertices.len());
        assert!(closed_manifold(&w));
        // two spheres 0.5 apart stay two
        let mut two = s.clone();
        two.vertices
            .extend(s.vertices.iter().map(|p| [p[0] + 2.5, p[1], p[2]]));
        two.faces.extend(s.faces.iter().map(|f| f.map(|i| i + n)));
        let (_, r) = working_mesh(&two, &ResolutionOptions::default());

        assert_eq!((r.components_after, r.gap_vertices_welded), (2, 0));
    }

    #[test]
    fn meshes_inside_the_band_are_left_alone() {
        let s = shapes::icosphere(1.0, 4); // 2,562 vertices
        let (w, r) = working_mesh(&s, &ResolutionOptions::default());
        assert_eq!(r.action, "none");
        assert_eq!(
            (w.vertices.len(), w.faces.len()),
            (s.vertices.len(), s.faces.len())
        );
        assert!(closed_manifold(&w));
    }

    /// An asymmetric blob: an ellipsoid with a bend and a bulge.
    fn blob(subdivisions: u32) -> Mesh {
        let mut m = shapes::ellipsoid(1.0, 0.6, 0.35, subdivisions);
        for p in m.vertices.iter_mut() {
            let [x, y, z] = *p;
            *p = [
                x + 0.3 * y * y,
                y + 0.15 * x * z,
                z + 0.2 * (x + 0.5).max(0.0).powi(2),
            ];
        }
        m
    }

    #[test]
    fn grouped_positions_keep_ties_tied_and_distinct_vertices_distinct() {
        // a ring of one height, read with rounding noise; a near-duplicate
        // pair 3e-7 of the diagonal apart (unwelded); ordinary vertices
        let mut v: Vec<[f64; 3]> = (0..16)
            .map(|i| {
                let u = i as f64 * std::f64::consts::PI / 8.0;
                let noise = 1e-9 * ((i * 7919) % 13) as f64;
                [u.cos(), u.sin(), 0.25 + noise]
            })
            .collect();
        v.push([0.1, 0.2, -0.6]);
        v.push([0.1 + 3e-7 * 2.0, 0.2, -0.6]);
        v.push([-0.9, 0.3, 0.8]);
        let p = f32_positions(&v);
        // the ring's heights read as one value
        assert!(p[..16].iter().all(|q| q[2] == p[0][2]), "{p:?}");
        // every vertex keeps a position of its own
        let distinct: std::collections::HashSet<[u32; 3]> =
            p.iter().map(|q| q.map(f32::to_bits)).collect();
        assert_eq!(distinct.len(), v.len());
        // and each moves by at most a grid step (positions are relative to
        // the bounding box's centre)
        let grid = group_grid(diagonal(&v));
        let (lo, hi) = bounding_box(&v).unwrap();
        for (q, w) in p.iter().zip(&v) {
            for k in 0..3 {
                let d = w[k] - 0.5 * (lo[k] + hi[k]);
                assert!((q[k] as f64 - d).abs() <= grid, "{q:?} {w:?}");
            }
        }
    }

    /// The largest relative change of an edge's length from `a` (scaled by
    /// `scale`) to `b`, two meshes of the same triangles.
    fn edge_length_change(a: &Mesh, b: &Mesh, scale: f64) -> f64 {
        a.faces
            .iter()
            .flat_map(|f| [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])])
            .map(|(i, j)| {
                let la = dist2(a.vertices[i as usize], a.vertices[j as usize]).sqrt();
                let lb = dist2(b.vertices[i as usize], b.vertices[j as usize]).sqrt();
                (scale * la - lb).abs() / lb
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_moved_rescaled_renumbered_copy_gets_the_same_working_mesh() {
        // 642 vertices (refined) and 40,962 (simplified); a capsule (5k
        // vertices, simplified), whose two equal moments leave its frame
        // to its angular harmonics, and the capsule bent, mirror-symmetric
        // (one axis's third moment zero to rounding)
        let capsule = shapes::capsule(0.35, 2.4, 3);
        let cases = [
            ("blob 3", blob(3)),
            ("blob 6", blob(6)),
            ("capsule", capsule.clone()),
            ("bent capsule", shapes::bent(&capsule, 1.6)),
        ];
        let r = shapes::rotation([0.3, -1.0, 0.5], 2.1);
        for (name, m) in cases {
            let mut moved = shapes::transformed(&m, r, 37.5, [1e3, -250.0, 42.0]);
            // renumber vertices (reversed) and faces (rotated corners, shuffled)
            let n = moved.vertices.len() as u32;
            moved.vertices.reverse();
            for f in moved.faces.iter_mut() {
                *f = [n - 1 - f[1], n - 1 - f[2], n - 1 - f[0]];
            }
            moved.faces.reverse();
            moved.faces.swap(0, 7);
            // read from a float file: every coordinate rounded to f32
            let float = Mesh {
                vertices: m
                    .vertices
                    .iter()
                    .map(|p| p.map(|x| x as f32 as f64))
                    .collect(),
                faces: m.faces.clone(),
            };
            let opts = ResolutionOptions::default();
            let (a, ra) = working_mesh(&m, &opts);
            assert_ne!(ra.action, "none");
            // the moved copy: the same triangles, every edge 37.5 times as
            // long
            let (b, rb) = working_mesh(&moved, &opts);
            assert_eq!(ra.vertices_after, rb.vertices_after, "{name}");
            let same = a.faces.iter().zip(&b.faces).filter(|(x, y)| x == y).count();
            assert_eq!(same, a.faces.len(), "{name}: same triangles");
            let worst = edge_length_change(&a, &b, 37.5);
            assert!(worst < 1e-9, "{name}: edge lengths differ by {worst:e}");
            // the float copy: rounding (6e-8 of a coordinate) may still turn
            // a few collapses of a dense asymmetric model (93% of the blob's
            // 3,800 working vertices are the same; 14% before coordinates
            // were grouped), but ties of a symmetric one stay tied
            let (b, rb) = working_mesh(&float, &opts);
            assert_eq!(ra.vertices_after, rb.vertices_after, "{name} f32");
            if name == "blob 6" {
                let d = diagonal(&a.vertices);
                let kept = b
                    .vertices
                    .iter()
                    .filter(|q| a.vertices.iter().any(|p| dist2(*p, **q).sqrt() < 1e-6 * d))
                    .count();
                assert!(
                    kept as f64 >= 0.9 * b.vertices.len() as f64,
                    "{name} f32: {kept} of {} working vertices kept",
                    b.vertices.len()
                );
            } else {
                assert_eq!(a.faces, b.faces, "{name} f32: same triangles");
                let worst = edge_length_change(&a, &b, 1.0);
                assert!(worst < 1e-4, "{name} f32: edge lengths differ by {worst:e}");
            }
            // an asymmetric shape has one frame: the moved copy's working
            // mesh is the working mesh moved (a symmetric one's may be
            // turned by one of its symmetries)
            if name.starts_with("blob") {
                let (b, _) = working_mesh(&moved, &opts);
                let a_moved = shapes::transformed(&a, r, 37.5, [1e3, -250.0, 42.0]);
                let worst = a_moved
                    .vertices
                    .iter()
                    .zip(&b.vertices)
                    .map(|(p, q)| dist2(*p, *q).sqrt())
                    .fold(0.0, f64::max);
                assert!(worst < 1e-9, "{name}: positions differ by {worst:e}");
            }
            // and the working mesh lies on the model: its vertices are
            // original vertices or midpoints of its edges' subdivisions
            if name == "blob 6" {
                let original: std::collections::HashSet<[i64; 3]> = m
                    .vertices
                    .iter()
                    .map(|p| p.map(|x| (x * 1e6).round() as i64))
                    .collect();
                assert!(a
                    .vertices
                    .iter()
                    .all(|p| original.contains(&p.map(|x| (x * 1e6).round() as i64))));
            }
        }
    }
}
