//! The working resolution: the mesh the spectrum is computed on.
//!
//! A model's cost in the spectral stage grows with its vertex count, and its
//! descriptors should not depend on how finely it was tessellated. Before the
//! Laplacian is built every mesh is brought into a vertex band
//! [`ResolutionOptions::min_vertices`, `max_vertices`]:
//!
//! 1. **gaps closed** ([`close_gaps`]): boundary vertices of *different*
//!    connected components closer than `gap_tolerance` × the bounding-box
//!    diagonal are welded, so a model exported as pieces (a cut along seams,
//!    parts moved apart by rounding) gets the spectrum of one surface instead
//!    of one zero eigenvalue and one constant signature per piece;
//! 2. **simplified** above the band ([`simplify`]): quadric-error edge
//!    collapse (meshoptimizer, with its regularization for well-shaped
//!    triangles), which keeps boundaries and topology; vertex clustering only
//!    when collapses cannot reach the target;
//! 3. **refined** below it ([`refine`]): conforming red–green splits of
//!    every edge longer than the edge length of a uniform mesh of
//!    `min_vertices` vertices, so an 8-vertex cube gets a meaningful
//!    spectrum and its flat faces stay flat.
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
}

impl Default for ResolutionOptions {
    fn default() -> Self {
        ResolutionOptions {
            min_vertices: 1000,
            max_vertices: 4000,
            gap_tolerance: 1e-3,
            bridge_gap: 2.0,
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
    // the labels are only needed to close gaps between several components
    let (labels, components_before) = if components == Some(1) {
        (Vec::new(), 1)
    } else {
        connected_components(canonical.vertices.len(), &canonical.faces)
    };
    let mut report = ResolutionReport {
        vertices_before: mesh.vertices.len(),
        faces_before: mesh.faces.len(),
        components_before,
        action: "none".into(),
        ..Default::default()
    };
    let mut work = if opts.gap_tolerance > 0.0 && components_before > 1 {
        let (m, welded) = close_gaps_between(&canonical, opts.gap_tolerance, &labels);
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
    (
        sorted(Mesh {
            vertices,
            faces: mesh.faces.clone(),
        }),
        frame,
    )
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

/// Vertices sorted by their coordinates (rounded to 1e-9, so that rounding
/// noise does not reorder them), faces by their sorted vertex triples (each
/// face rotated to start at its smallest index, keeping its orientation).
fn canonical_order(mesh: Mesh) -> Mesh {
    let n = mesh.vertices.len();
    let keys: Vec<[i64; 3]> = mesh
        .vertices
        .iter()
        .map(|p| p.map(|x| (x * 1e9).round() as i64))
        .collect();
    // the keys sit in the sorted array (not behind an index), so the sort
    // walks memory in order; exact coordinates only break rare key ties
    let mut keyed: Vec<([i64; 3], u32)> = (0..n as u32).map(|i| (keys[i as usize], i)).collect();
    drop(keys);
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
    close_gaps_between(mesh, tolerance, &label)
}

/// [`close_gaps`] given the component `label` of each vertex.
fn close_gaps_between(mesh: &Mesh, tolerance: f64, label: &[u32]) -> (Mesh, usize) {
    let n = mesh.vertices.len();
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
                        if w > v && label[w] != label[v] && dist2(p, mesh.vertices[w]) <= tol2 {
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
        let positions = f32_positions(&mesh.vertices);
        let indices: Vec<u32> = mesh.faces.iter().flatten().copied().collect();
        let faces_per_vertex = mesh.faces.len() as f64 / n as f64;
        // meshoptimizer's asserts (whole triangles, indices in range,
        // target ≤ count) hold by construction
        let target = ((faces_per_vertex * (CLUSTER_TO * max_vertices) as f64) as usize * 3)
            .clamp(12, indices.len());
        let clustered =
            meshopt::simplify_sloppy_decoder(&indices, &positions, target, f32::MAX, None);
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

/// Positions as meshoptimizer reads them: f32, relative to the bounding
/// box's centre (so that models far from the origin lose no precision).
fn f32_positions(vertices: &[[f64; 3]]) -> Vec<[f32; 3]> {
    let (lo, hi) = bounding_box(vertices).unwrap_or(([0.0; 3], [0.0; 3]));
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    vertices
        .iter()
        .map(|p| [0, 1, 2].map(|k| (p[k] - c[k]) as f32))
        .collect()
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
    let indices: Vec<u32> = mesh.faces.iter().flatten().copied().collect();
    let faces_per_vertex = mesh.faces.len() as f64 / n as f64;
    let mut how = Simplified::Collapsed;
    let mut target_faces = (faces_per_vertex * max_vertices as f64) as usize;
    let mut out = mesh.clone();
    for attempt in 0..4 {
        let target = (3 * target_faces.max(4)).min(indices.len());
        let result = if attempt < 3 {
            meshopt::simplify_decoder(
                &indices,
                &positions,
                target,
                f32::MAX,
                meshopt::SimplifyOptions::Regularize,
                None,
            )
        } else {
            how = Simplified::Sloppy;
            meshopt::simplify_sloppy_decoder(&indices, &positions, target, f32::MAX, None)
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
    fn a_moved_rescaled_renumbered_copy_gets_the_same_working_mesh() {
        for sub in [3, 6] {
            // 642 vertices (refined) and 40,962 (simplified)
            let m = blob(sub);
            let r = shapes::rotation([0.3, -1.0, 0.5], 2.1);
            let mut copy = shapes::transformed(&m, r, 37.5, [1e3, -250.0, 42.0]);
            // renumber vertices (reversed) and faces (rotated corners, shuffled)
            let n = copy.vertices.len() as u32;
            copy.vertices.reverse();
            for f in copy.faces.iter_mut() {
                *f = [n - 1 - f[1], n - 1 - f[2], n - 1 - f[0]];
            }
            copy.faces.reverse();
            copy.faces.swap(0, 7);
            let opts = ResolutionOptions::default();
            let (a, ra) = working_mesh(&m, &opts);
            let (b, rb) = working_mesh(&copy, &opts);
            assert_ne!(ra.action, "none");
            assert_eq!(ra.vertices_after, rb.vertices_after);
            assert_eq!(a.faces, b.faces, "subdivision {sub}: same triangles");
            // b is a in the copy's coordinates
            let a_moved = shapes::transformed(&a, r, 37.5, [1e3, -250.0, 42.0]);
            let worst = a_moved
                .vertices
                .iter()
                .zip(&b.vertices)
                .map(|(p, q)| dist2(*p, *q).sqrt())
                .fold(0.0, f64::max);
            assert!(
                worst < 1e-9,
                "subdivision {sub}: positions differ by {worst:e}"
            );
            // and the working mesh lies on the model: its vertices are
            // original vertices or midpoints of its edges' subdivisions
            if sub == 6 {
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
