//! Simplification above the band: quadric-error edge collapse
//! (meshoptimizer), vertex clustering where collapses cannot reach the
//! target.

// `!(x > 0.0)` is also true for NaN, which these guards must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use std::collections::HashMap;

use super::gaps::compact;
use super::groups::{coordinate_groups, group_grid};
use super::pose::canonical_order;
use crate::vector::{bounding_box, diagonal};
use crate::Mesh;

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
/// and how it was done: above [`CLUSTER_ABOVE`] × the target a
/// [`cluster_coarse`] pass first, then [`collapse`].
///
/// Quadric-error edge collapse keeps the original positions of the vertices
/// it keeps (f64, untouched); meshoptimizer sees them as f32 relative to the
/// bounding-box centre, so models far from the origin lose nothing. Vertex
/// clustering (meshoptimizer's sloppy simplifier) also keeps original
/// vertices, one per cell. The working resolution calls the two passes
/// itself, with the split, the gaps and the holes between them.
pub fn simplify(mesh: &Mesh, max_vertices: usize) -> (Mesh, Simplified) {
    let n = mesh.vertices.len();
    if n <= max_vertices || mesh.faces.is_empty() {
        return (mesh.clone(), Simplified::Unchanged);
    }
    if n > CLUSTER_ABOVE * max_vertices {
        if let Some(coarse) = cluster_coarse(mesh, max_vertices) {
            let (m, how) = collapse(&canonical_order(coarse), max_vertices);
            return (m, clustered_then(how));
        }
    }
    collapse(mesh, max_vertices)
}

/// How a mesh that was first clustered ([`cluster_coarse`]) and then
/// brought into the band was simplified.
pub(crate) fn clustered_then(how: Simplified) -> Simplified {
    match how {
        Simplified::Collapsed | Simplified::Unchanged => Simplified::ClusteredThenCollapsed,
        other => other,
    }
}

/// Vertex clustering of a mesh of more than [`CLUSTER_ABOVE`] × the target
/// to about [`CLUSTER_TO`] × the target (cells in the mesh's own frame;
/// original vertices, one per cell). `None` when clustering leaves fewer
/// than 4 faces. Not in canonical order.
pub(crate) fn cluster_coarse(mesh: &Mesh, max_vertices: usize) -> Option<Mesh> {
    let n = mesh.vertices.len();
    let positions = grouped_f32_positions(&mesh.vertices, false);
    let indices: &[u32] = mesh.faces.as_flattened();
    let faces_per_vertex = mesh.faces.len() as f64 / n.max(1) as f64;
    // meshoptimizer's asserts (whole triangles, indices in range, target ≤
    // count) hold by construction
    let target = ((faces_per_vertex * (CLUSTER_TO * max_vertices) as f64) as usize * 3)
        .clamp(12, indices.len());
    let clustered = meshopt::simplify_sloppy_decoder(indices, &positions, target, f32::MAX, None);
    let faces = distinct_faces(&clustered);
    (faces.len() >= 4).then(|| compact(&mesh.vertices, faces))
}

/// Positions as meshoptimizer reads them: f32, relative to the bounding
/// box's centre (so that models far from the origin lose no precision),
/// each coordinate its [`coordinate_groups`] value. The simplification
/// breaks ties between equal collapse errors by vertex order; rounding
/// noise in the positions would break them instead, differently in each
/// copy of a symmetric model. Only its choices of collapses read these:
/// the working mesh keeps the exact vertices.
pub(crate) fn f32_positions(vertices: &[[f64; 3]]) -> Vec<[f32; 3]> {
    grouped_f32_positions(vertices, true)
}

/// [`f32_positions`], or (`grouped` false) the plain positions: the vertex
/// clustering of a model of millions of vertices reads those (grouping
/// would cost three sorts and a hash of every vertex, and its cells round
/// anyway).
pub(crate) fn grouped_f32_positions(vertices: &[[f64; 3]], grouped: bool) -> Vec<[f32; 3]> {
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
pub(crate) fn distinct_faces(indices: &[u32]) -> Vec<[u32; 3]> {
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
pub(crate) fn collapse(mesh: &Mesh, max_vertices: usize) -> (Mesh, Simplified) {
    let n = mesh.vertices.len();
    if n <= max_vertices || mesh.faces.is_empty() {
        return (mesh.clone(), Simplified::Unchanged);
    }
    let positions = f32_positions(&mesh.vertices);
    let indices: &[u32] = mesh.faces.as_flattened();
    let faces_per_vertex = mesh.faces.len() as f64 / n as f64;
    // a closed surface of V vertices has 2V − 4 + 4·genus faces: asking
    // for faces_per_vertex × max_vertices would leave it a vertex or two
    // over the band and cost a second simplification (half the time of a
    // closed mesh's working resolution); eight faces fewer keep it inside
    let first_target = ((faces_per_vertex * max_vertices as f64) as usize).saturating_sub(8);
    let mut target_faces = first_target;
    let mut out = mesh.clone();
    for _attempt in 0..3 {
        let target = (3 * target_faces.max(4)).min(indices.len());
        let result = meshopt::simplify_decoder(
            indices,
            &positions,
            target,
            f32::MAX,
            meshopt::SimplifyOptions::Regularize,
            None,
        );
        let faces = distinct_faces(&result);
        if faces.is_empty() {
            break;
        }
        let before = out.vertices.len();
        out = compact(&mesh.vertices, faces);
        if out.vertices.len() <= max_vertices {
            return (out, Simplified::Collapsed);
        }
        // Collapses blocked by topology: ask for fewer faces, unless the
        // last ask took almost nothing off. A model of many small open
        // sheets (a CAD soup split at its non-manifold edges: 1,677 sheets
        // of 9 faces in a bus) keeps every sheet's border; shrinking the
        // target there only shrank what clustering was asked for next
        // (a bus of 5,976 vertices came out with 27).
        if out.vertices.len() as f64 > BLOCKED * before as f64 {
            break;
        }
        target_faces =
            (target_faces as f64 * max_vertices as f64 / out.vertices.len() as f64 * 0.95) as usize;
    }
    match cluster_to(mesh, &positions, max_vertices, first_target) {
        Some(m) => (m, Simplified::Sloppy),
        None => (out, Simplified::Collapsed),
    }
}

/// A round of edge collapse that keeps more than this share of the
/// vertices it was given is blocked (see [`collapse`]).
const BLOCKED: f64 = 0.95;

/// Vertex clustering (meshoptimizer's sloppy simplifier) to the largest
/// vertex count it reaches at or below `max_vertices`: its cells are asked
/// for faces, and a clustered mesh has fewer vertices per face than the
/// input (2.6 faces per vertex on the bus above), so the target is
/// searched (up to six calls, each linear in the input). `None` when no
/// target gives a mesh of at least 4 faces within the band.
fn cluster_to(
    mesh: &Mesh,
    positions: &[[f32; 3]],
    max_vertices: usize,
    first_target: usize,
) -> Option<Mesh> {
    let indices: &[u32] = mesh.faces.as_flattened();
    let mut target_faces = first_target.max(4);
    let mut best: Option<Mesh> = None;
    for _ in 0..6 {
        let target = (3 * target_faces).min(indices.len());
        let result = meshopt::simplify_sloppy_decoder(indices, positions, target, f32::MAX, None);
        let faces = distinct_faces(&result);
        if faces.len() < 4 {
            target_faces *= 2;
            continue;
        }
        let m = compact(&mesh.vertices, faces);
        let v = m.vertices.len();
        if v <= max_vertices {
            let better = best.as_ref().is_none_or(|b| v > b.vertices.len());
            if better {
                best = Some(m);
            }
            if v as f64 >= 0.8 * max_vertices as f64 || target >= indices.len() {
                break;
            }
        }
        // scale the ask by how far the count is from the band's top
        let next = (target_faces as f64 * max_vertices as f64 / v.max(1) as f64 * 0.97) as usize;
        if next == target_faces {
            break;
        }
        target_faces = next.max(4);
    }
    best
}
