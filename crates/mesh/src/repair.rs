//! Mesh hygiene: from the soup a parser read to a clean indexed mesh.
//!
//! Order matters: unreferenced vertices go first (so a stray far-away or NaN
//! vertex nobody uses neither fails the load nor stretches the welding
//! tolerance), then welding (STL and glTF seams duplicate every shared corner),
//! then faces that welding made degenerate, zero-area and duplicate faces, then
//! the vertices those faces alone used, and last the orientation.

use std::collections::HashMap;

// foldhash: several times faster than the standard SipHash on these small
// keys, and seeded per process, so crafted coordinates cannot aim at
// collisions.
type FastMap<K, V> = HashMap<K, V, foldhash::fast::RandomState>;

use crate::topology::{edge_faces, EdgeCounts, EdgeFaces, EdgeUse};
use crate::vector::{bounding_box, norm, sub, triangle_area};
use crate::{Mesh, MeshError, RawMesh};

/// What the repair pass did; travels with every stored shape.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RepairReport {
    /// Polygons with more than three corners split into triangle fans.
    pub polygons_triangulated: usize,
    /// Faces with fewer than three corners (points, lines) and non-triangle
    /// glTF primitives that were skipped.
    pub faces_skipped: usize,
    /// Vertices no face referred to, removed.
    pub unreferenced_vertices: usize,
    /// Vertices merged into a coincident one.
    pub welded_vertices: usize,
    /// The absolute welding distance used.
    pub weld_distance: f64,
    /// Faces with a repeated corner (before or after welding), removed.
    pub degenerate_faces: usize,
    /// Faces of (numerically) zero area, removed.
    pub zero_area_faces: usize,
    /// Faces with the same three corners as an earlier face, removed.
    pub duplicate_faces: usize,
    /// Faces whose winding was reversed to agree with their neighbours.
    pub flipped_faces: usize,
    /// Edges where two neighbours still disagree after reorientation
    /// (non-orientable surfaces such as a Möbius strip, or non-manifold fans).
    pub orientation_conflicts: usize,
}

impl RepairReport {
    /// Whether the repair changed anything at all.
    pub fn changed(&self) -> bool {
        self.polygons_triangulated
            + self.faces_skipped
            + self.unreferenced_vertices
            + self.welded_vertices
            + self.degenerate_faces
            + self.zero_area_faces
            + self.duplicate_faces
            + self.flipped_faces
            > 0
    }

    /// A short human summary such as "welded 1204 vertices, removed 3 duplicate faces".
    pub fn summary(&self) -> String {
        let parts: Vec<String> = [
            (self.polygons_triangulated, "polygons triangulated"),
            (self.faces_skipped, "point/line faces skipped"),
            (self.unreferenced_vertices, "unreferenced vertices removed"),
            (self.welded_vertices, "vertices welded"),
            (self.degenerate_faces, "degenerate faces removed"),
            (self.zero_area_faces, "zero-area faces removed"),
            (self.duplicate_faces, "duplicate faces removed"),
            (self.flipped_faces, "faces reoriented"),
        ]
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, what)| format!("{n} {what}"))
        .collect();
        if parts.is_empty() {
            "nothing to repair".into()
        } else {
            parts.join(", ")
        }
    }
}

/// Settings of [`repair`].
#[derive(Debug, Clone, Copy)]
pub struct RepairOptions {
    /// Welding distance as a fraction of the bounding-box diagonal; `0` welds
    /// exact duplicates only, negative disables welding.
    pub weld_tolerance: f64,
    pub reorient: bool,
}

/// Cleans a triangle soup. Inputs: `raw.vertices` #V by 3, `raw.faces` #T by 3
/// (indices already range-checked by the parser). Output: a [`Mesh`] whose
/// every vertex is referenced and finite, and whose faces are non-degenerate,
/// of non-zero area and unique, with the report of what changed.
pub fn repair(raw: RawMesh, opts: &RepairOptions) -> Result<(Mesh, RepairReport), MeshError> {
    repair_counting_edges(raw, opts).map(|(m, r, _)| (m, r))
}

/// [`repair`], and the repaired mesh's (boundary, non-manifold) edge counts
/// when the reorientation pass computed them anyway (so that the load's
/// statistics need not group 3·#F half-edges a second time).
pub(crate) fn repair_counting_edges(
    raw: RawMesh,
    opts: &RepairOptions,
) -> Result<(Mesh, RepairReport, Option<EdgeCounts>), MeshError> {
    let mut report = RepairReport {
        polygons_triangulated: raw.polygons_triangulated,
        faces_skipped: raw.faces_skipped,
        ..Default::default()
    };
    if raw.faces.is_empty() {
        return Err(MeshError::NoTriangles);
    }
    let input_faces = raw.faces.len();

    // 1. Unreferenced vertices, then finiteness of those that remain.
    let (mut vertices, mut faces, dropped) = compact_owned(raw.vertices, raw.faces);
    report.unreferenced_vertices += dropped;
    if let Some(v) = vertices
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(MeshError::NonFinite { vertex: v });
    }

    // 2. Weld coincident vertices.
    let (lo, hi) = bounding_box(&vertices).unwrap_or(([0.0; 3], [0.0; 3]));
    let diagonal = norm(sub(hi, lo));
    if opts.weld_tolerance >= 0.0 {
        let dist = opts.weld_tolerance * diagonal;
        report.weld_distance = dist;
        let map = weld_map(&vertices, lo, dist);
        for f in faces.iter_mut() {
            *f = f.map(|i| map[i as usize]);
        }
        // most meshes weld nothing: then the faces are already compact
        if map.iter().enumerate().any(|(i, &m)| m as usize != i) {
            let before = vertices.len();
            let (v, f, _) = compact_owned(vertices, faces);
            vertices = v;
            faces = f;
            report.welded_vertices = before - vertices.len();
        }
    }

    // 3. Degenerate, zero-area and duplicate faces.
    // Zero area: below (1e-12 · diagonal)² — far under any real triangle, so
    // only numerically collinear triangles go. Merely thin triangles stay; the
    // Laplacian clamps their cotangents.
    let min_area = (1e-12 * diagonal).powi(2);
    let n_before_removal = faces.len();
    // collinear corners: a T-junction filler or a sliver far beyond what any
    // Laplacian resolves; removed, and the face across its longest edge is
    // split at its middle corner so that no crack opens (below)
    let mut collinear: Vec<[u32; 3]> = Vec::new();
    // filtered in place (in order): a second list of 10M faces would be
    // 120 MB of fresh pages
    let mut valid = faces;
    valid.retain(|&f| {
        if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            report.degenerate_faces += 1;
            return false;
        }
        let area = triangle_area(
            vertices[f[0] as usize],
            vertices[f[1] as usize],
            vertices[f[2] as usize],
        );
        if area.is_nan() || area <= min_area {
            report.zero_area_faces += 1;
            return false;
        }
        let longest = longest_edge_squared(&vertices, f);
        if area <= COLLINEAR * longest {
            report.zero_area_faces += 1;
            collinear.push(f);
            return false;
        }
        true
    });
    // Duplicates (the same three corners in any order). A duplicated face
    // makes each of its edges non-manifold, or (a lone double triangle)
    // manifold between two faces of the same corners; so when the edges the
    // reorientation needs anyway show neither, there is none, and they
    // serve the reorientation too. Otherwise the corner sets are sorted.
    let mut edges = None;
    if opts.reorient {
        let e = edge_faces(&valid);
        let scan = scan_edges(&e, Some(&valid));
        if scan.counts.1 == 0 && !scan.doubled {
            edges = Some((e, scan));
        }
    }
    let mut kept = if edges.is_some() {
        valid
    } else {
        let duplicate = duplicate_faces(&valid, vertices.len());
        let mut kept = Vec::with_capacity(valid.len());
        for (f, dup) in valid.into_iter().zip(duplicate) {
            if dup {
                report.duplicate_faces += 1;
            } else {
                kept.push(f);
            }
        }
        kept
    };
    if !collinear.is_empty() {
        close_collinear(&vertices, &collinear, &mut kept);
        edges = None;
    }
    if kept.is_empty() {
        return Err(MeshError::AllDegenerate { faces: input_faces });
    }
    // only removed faces can leave vertices unreferenced
    let (vertices, mut faces) = if kept.len() == n_before_removal && collinear.is_empty() {
        (vertices, kept)
    } else {
        let (v, f, orphaned) = compact_owned(vertices, kept);
        report.unreferenced_vertices += orphaned;
        (v, f)
    };

    // 4. Consistent orientation.
    let mut edge_counts = None;
    if opts.reorient {
        // `edges` still describe `faces`: the compaction above renumbers
        // vertices in their old order, which keeps every edge's direction
        let (flipped, conflicts, counts) = reorient(&mut faces, edges);
        report.flipped_faces = flipped;
        report.orientation_conflicts = conflicts;
        edge_counts = Some(counts);
    }
    Ok((Mesh { vertices, faces }, report, edge_counts))
}

/// A face whose area is at most this times its longest edge squared has
/// collinear corners: its height is under 2e-6 of that edge, the rounding
/// of f32 coordinates (STL, most glTF) of a design-collinear triple. Kept,
/// such faces give vertex areas 10⁻⁷ of their neighbours' and cotangents
/// of 10⁶, and refinement multiplies them; they made most of the solves
/// on real CAD files unverifiable.
pub const COLLINEAR: f64 = 1e-6;

fn longest_edge_squared(v: &[[f64; 3]], f: [u32; 3]) -> f64 {
    (0..3)
        .map(|k| {
            let d = sub(v[f[k] as usize], v[f[(k + 1) % 3] as usize]);
            d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        })
        .fold(0.0, f64::max)
}

/// A face's corners in ascending order: equal for faces with the same
/// corners in any order.
fn corner_set(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

/// Which faces repeat an earlier face's corner set (in any order). Sorting
/// the corner sets keeps the first of each in file order, sequentially in
/// memory (a hash set of millions of faces is a cache miss per face).
fn duplicate_faces(faces: &[[u32; 3]], n_vertices: usize) -> Vec<bool> {
    let mut keys: Vec<([u32; 3], u32)> = faces
        .iter()
        .enumerate()
        .map(|(i, &f)| (corner_set(f), i as u32))
        .collect();
    crate::topology::sort_by_leading_vertex(&mut keys, n_vertices, |k| k.0[0]);
    let mut duplicate = vec![false; faces.len()];
    for w in keys.windows(2) {
        if w[0].0 == w[1].0 {
            duplicate[w[1].1 as usize] = true;
        }
    }
    duplicate
}

/// For each collinear face (a, c, b) with longest edge ab, splits the one
/// kept face across ab at c, so that the surface stays closed where the
/// collinear face filled a T-junction (c lies on ab up to rounding: the
/// foot of the height on the longest edge is inside it). A face is split
/// at most once; collinear faces with no single partner are just dropped.
fn close_collinear(vertices: &[[f64; 3]], collinear: &[[u32; 3]], kept: &mut Vec<[u32; 3]>) {
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    let mut wanted: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    let mut splits: Vec<((u32, u32), u32)> = Vec::with_capacity(collinear.len());
    for &f in collinear {
        let k = (0..3)
            .max_by(|&i, &j| {
                let li = sub(vertices[f[i] as usize], vertices[f[(i + 1) % 3] as usize]);
                let lj = sub(vertices[f[j] as usize], vertices[f[(j + 1) % 3] as usize]);
                let n2 = |d: [f64; 3]| d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                n2(li).total_cmp(&n2(lj))
            })
            .unwrap_or(0);
        let e = key(f[k], f[(k + 1) % 3]);
        wanted.entry(e).or_default();
        splits.push((e, f[(k + 2) % 3]));
    }
    for (i, f) in kept.iter().enumerate() {
        for k in 0..3 {
            if let Some(list) = wanted.get_mut(&key(f[k], f[(k + 1) % 3])) {
                list.push(i);
            }
        }
    }
    let mut used = vec![false; kept.len()];
    let mut added = Vec::new();
    for (e, c) in splits {
        let list = &wanted[&e];
        if list.len() != 1 || used[list[0]] {
            continue;
        }
        let i = list[0];
        let f = kept[i];
        if f.contains(&c) {
            continue;
        }
        // f's directed edge on {a, b}: u → v, with w the third corner
        let k = (0..3)
            .find(|&k| key(f[k], f[(k + 1) % 3]) == e)
            .unwrap_or(0);
        let (u, v, w) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
        used[i] = true;
        kept[i] = [u, c, w];
        added.push([c, v, w]);
    }
    kept.extend(added);
}

/// [`compact`] of vertices the caller owns, in place: when every vertex is
/// referenced (nearly every file) nothing is copied (a new list of 5M
/// vertices and faces was 240 MB of fresh pages), otherwise the kept
/// vertices move down in their order.
pub(crate) fn compact_owned(
    mut vertices: Vec<[f64; 3]>,
    mut faces: Vec<[u32; 3]>,
) -> (Vec<[f64; 3]>, Vec<[u32; 3]>, usize) {
    let mut new_index = referenced(vertices.len(), &faces);
    // a parser's lists may hold up to twice their length (pushed without
    // a known count): release that, as the copy used to (a shrinking
    // realloc of a large block is a remap, not a copy)
    vertices.shrink_to_fit();
    faces.shrink_to_fit();
    if !new_index.contains(&UNUSED) {
        return (vertices, faces, 0);
    }
    let mut next = 0;
    for i in 0..vertices.len() {
        if new_index[i] != UNUSED {
            new_index[i] = next as u32;
            vertices[next] = vertices[i];
            next += 1;
        }
    }
    let dropped = vertices.len() - next;
    vertices.truncate(next);
    vertices.shrink_to_fit();
    for f in faces.iter_mut() {
        *f = f.map(|i| new_index[i as usize]);
    }
    (vertices, faces, dropped)
}

/// Drops vertices no face uses and renumbers the rest in their old order.
/// Returns the new vertices, the renumbered faces and how many were dropped.
///
/// (Not `compact_owned` of a copy: the working resolution compacts a few
/// thousand faces of a mesh of millions of vertices, where copying them
/// all would touch 120 MB for a result of a few hundred kB.)
pub(crate) fn compact(
    vertices: &[[f64; 3]],
    faces: Vec<[u32; 3]>,
) -> (Vec<[f64; 3]>, Vec<[u32; 3]>, usize) {
    let mut new_index = referenced(vertices.len(), &faces);
    let mut kept = Vec::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        if new_index[i] != UNUSED {
            new_index[i] = kept.len() as u32;
            kept.push(*v);
        }
    }
    let dropped = vertices.len() - kept.len();
    let faces = faces
        .into_iter()
        .map(|f| f.map(|i| new_index[i as usize]))
        .collect();
    (kept, faces, dropped)
}

/// Marks vertices no face uses.
const UNUSED: u32 = u32::MAX;

/// One entry per vertex: [`UNUSED`], or 0 for a vertex some face uses.
fn referenced(n: usize, faces: &[[u32; 3]]) -> Vec<u32> {
    let mut index = vec![UNUSED; n];
    for f in faces {
        for &i in f {
            index[i as usize] = 0;
        }
    }
    index
}

/// For each vertex, the index of the vertex it is welded to: the first vertex
/// (in file order) within `dist` of it that is not itself welded.
///
/// Vertices are sorted by their projection on a fixed oblique direction;
/// a neighbour within `dist` projects within `dist`, and at a welding
/// distance of 1e-7 of the size that window holds one or two vertices, so
/// the search is a sort and a sequential sweep. A window that holds many
/// (points crafted to project alike, or a mesh that is mostly coincident
/// points) switches to a hash grid, which is O(#V) whatever the layout.
pub(crate) fn weld_map(vertices: &[[f64; 3]], lo: [f64; 3], dist: f64) -> Vec<u32> {
    if dist <= 0.0 || !dist.is_finite() {
        let mut map = Vec::with_capacity(vertices.len());
        let mut exact: FastMap<[u64; 3], u32> =
            FastMap::with_capacity_and_hasher(vertices.len(), Default::default());
        for (i, v) in vertices.iter().enumerate() {
            // +0.0 and -0.0 are the same point.
            let key = v.map(|c| (c + 0.0).to_bits());
            map.push(*exact.entry(key).or_insert(i as u32));
        }
        return map;
    }
    weld_by_sweep(vertices, lo, dist).unwrap_or_else(|| weld_by_grid(vertices, lo, dist))
}

/// Most vertices one sweep window may hold before the grid takes over.
const SWEEP_WINDOW: usize = 64;

fn weld_by_sweep(vertices: &[[f64; 3]], lo: [f64; 3], dist: f64) -> Option<Vec<u32>> {
    // An irrational direction, so that no axis-aligned grid of a CAD part
    // projects onto one value.
    let n3 = (1.0f64 + 2.0 + 3.0).sqrt();
    let u = [1.0 / n3, 2.0f64.sqrt() / n3, 3.0f64.sqrt() / n3];
    // (projection, vertex) pairs sorted in place, the projection by its bits:
    // it is ≥ 0 (every coordinate is at least the box's corner `lo`, and u
    // is positive), and non-negative floats order as their bits do, so the
    // sort compares integers. The sweep below walks this array in order.
    let mut order: Vec<(u64, u32)> = vertices
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let p = (v[0] - lo[0]) * u[0] + (v[1] - lo[1]) * u[1] + (v[2] - lo[2]) * u[2];
            (if p > 0.0 { p } else { 0.0 }.to_bits(), i as u32)
        })
        .collect();
    order.sort_unstable();
    // Every pair within `dist`, found in projection order: a neighbour
    // within `dist` projects within `dist`. At a welding distance of 1e-7
    // of the size most windows are empty, and most meshes have no pair.
    let d2 = dist * dist;
    let mut close: Vec<(u32, u32)> = Vec::new(); // (later vertex, earlier vertex)
    for (k, &(pk, i)) in order.iter().enumerate() {
        let reach = f64::from_bits(pk) + dist;
        for (seen, &(pj, j)) in order[k + 1..].iter().enumerate() {
            if f64::from_bits(pj) > reach {
                break;
            }
            if seen >= SWEEP_WINDOW {
                return None;
            }
            let d = sub(vertices[i as usize], vertices[j as usize]);
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= d2 {
                close.push((i.max(j), i.min(j)));
            }
        }
    }
    drop(order);
    let mut map: Vec<u32> = (0..vertices.len() as u32).collect();
    if close.is_empty() {
        return Some(map);
    }
    // In file order: a vertex goes to its first close vertex that is itself
    // kept (a representative); earlier vertices are decided first.
    close.sort_unstable();
    let mut representative = vec![true; vertices.len()];
    let mut s = 0;
    while s < close.len() {
        let i = close[s].0;
        let mut e = s;
        while e < close.len() && close[e].0 == i {
            e += 1;
        }
        if let Some(&(_, j)) = close[s..e]
            .iter()
            .find(|&&(_, j)| representative[j as usize])
        {
            map[i as usize] = j;
            representative[i as usize] = false;
        }
        s = e;
    }
    Some(map)
}

/// The same as [`weld_by_sweep`] by a hash grid: with cells of side 2·dist,
/// a neighbour can only lie in the 2×2×2 block of cells on the side of the
/// vertex's own cell half the vertex is in.
fn weld_by_grid(vertices: &[[f64; 3]], lo: [f64; 3], dist: f64) -> Vec<u32> {
    let mut map = Vec::with_capacity(vertices.len());
    let side = 2.0 * dist;
    let mut grid: FastMap<[i64; 3], Vec<u32>> =
        FastMap::with_capacity_and_hasher(vertices.len(), Default::default());
    let d2 = dist * dist;
    for (i, v) in vertices.iter().enumerate() {
        let scaled = [0, 1, 2].map(|k| (v[k] - lo[k]) / side);
        let c = scaled.map(|s| s.floor() as i64);
        // The neighbouring cell on each axis: below when the vertex is in
        // the lower half of its cell, above otherwise.
        let step = [0, 1, 2].map(|k| {
            if scaled[k] - (c[k] as f64) < 0.5 {
                -1
            } else {
                1
            }
        });
        let mut target = None;
        for dx in [0, step[0]] {
            for dy in [0, step[1]] {
                for dz in [0, step[2]] {
                    let key = [c[0] + dx, c[1] + dy, c[2] + dz];
                    if let Some(reps) = grid.get(&key) {
                        for &r in reps {
                            let d = sub(vertices[r as usize], *v);
                            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= d2
                                && target.is_none_or(|t| r < t)
                            {
                                target = Some(r);
                            }
                        }
                    }
                }
            }
        }
        match target {
            Some(r) => map.push(r),
            None => {
                grid.entry(c).or_default().push(i as u32);
                map.push(i as u32);
            }
        }
    }
    map
}

/// What one pass over the edges tells.
#[derive(Debug, Clone, Copy)]
struct EdgeScan {
    /// (boundary, non-manifold) edges
    counts: EdgeCounts,
    /// whether two faces traverse a manifold edge in the same direction
    disagree: bool,
    /// whether a manifold edge joins two faces of the same three corners
    /// (a lone doubled triangle; only looked for when `faces` is given)
    doubled: bool,
}

/// Counts, disagreement and doubled triangles in one pass over `edges` (of
/// `faces`, when given): on 10M faces each pass over the half-edges is
/// about 0.05 s, and three were made.
fn scan_edges(edges: &EdgeFaces, faces: Option<&[[u32; 3]]>) -> EdgeScan {
    let mut scan = EdgeScan {
        counts: (0, 0),
        disagree: false,
        doubled: false,
    };
    for e in edges.iter() {
        match e {
            EdgeUse::Boundary => scan.counts.0 += 1,
            EdgeUse::NonManifold => scan.counts.1 += 1,
            EdgeUse::Manifold {
                a,
                a_forward,
                b,
                b_forward,
            } => {
                scan.disagree |= a_forward == b_forward;
                if let Some(f) = faces {
                    scan.doubled |= corner_set(f[a as usize]) == corner_set(f[b as usize]);
                }
            }
        }
    }
    scan
}

/// Makes neighbouring faces agree on orientation: two faces sharing a
/// manifold edge must traverse it in opposite directions. A breadth-first walk
/// per component flips faces to agree with the first face reached; then, if
/// more than half of a component was flipped, the whole component is flipped
/// back, so the file's majority orientation wins. Returns (faces flipped,
/// edges still in conflict).
fn reorient(
    faces: &mut [[u32; 3]],
    edges: Option<(EdgeFaces, EdgeScan)>,
) -> (usize, usize, EdgeCounts) {
    let (edges, scan) = edges.unwrap_or_else(|| {
        let e = edge_faces(faces);
        let scan = scan_edges(&e, None);
        (e, scan)
    });
    // flipping a face keeps how many faces each edge has: these counts hold
    // for the reoriented mesh
    let counts = scan.counts;
    let any_disagree = scan.disagree;
    // Already consistent (most files): the walk below would flip nothing and
    // find no conflict. Skipping it saves two passes over #F faces in
    // breadth-first order, a cache miss per face on meshes of millions.
    if !any_disagree {
        return (0, 0, counts);
    }
    // Adjacency across manifold edges: (neighbour, whether the two faces use
    // the edge in the same direction, i.e. disagree).
    // A face has three edges, so at most three manifold neighbours: a flat
    // array (one allocation, not one per face).
    let mut adj: Vec<[(u32, bool); 3]> = vec![[(u32::MAX, false); 3]; faces.len()];
    let mut degree: Vec<u8> = vec![0; faces.len()];
    for e in edges.iter() {
        if let EdgeUse::Manifold {
            a,
            a_forward,
            b,
            b_forward,
        } = e
        {
            let disagree = a_forward == b_forward;
            for (x, y) in [(a, b), (b, a)] {
                let d = &mut degree[x as usize];
                // a face repeating a vertex could list one edge twice; the
                // repair drops such faces first, but never index past 3
                if (*d as usize) < 3 {
                    adj[x as usize][*d as usize] = (y, disagree);
                    *d += 1;
                }
            }
        }
    }
    let mut flip: Vec<Option<bool>> = vec![None; faces.len()];
    let mut flipped_total = 0;
    let mut conflicts = 0;
    let mut queue = std::collections::VecDeque::new();
    for start in 0..faces.len() {
        if flip[start].is_some() {
            continue;
        }
        flip[start] = Some(false);
        queue.push_back(start);
        let mut component = vec![start];
        while let Some(f) = queue.pop_front() {
            let ff = flip[f] == Some(true);
            for &(g, disagree) in &adj[f][..degree[f] as usize] {
                let want = ff ^ disagree;
                match flip[g as usize] {
                    None => {
                        flip[g as usize] = Some(want);
                        queue.push_back(g as usize);
                        component.push(g as usize);
                    }
                    Some(have) if have != want => conflicts += 1,
                    Some(_) => {}
                }
            }
        }
        let flipped = component.iter().filter(|&&f| flip[f] == Some(true)).count();
        let invert = 2 * flipped > component.len();
        for &f in &component {
            let do_flip = (flip[f] == Some(true)) != invert;
            if do_flip {
                faces[f].swap(1, 2);
                flipped_total += 1;
            }
        }
    }
    // Each conflicting edge was seen from both sides.
    (flipped_total, conflicts / 2, counts)
}

#[cfg(test)]
mod tests;
