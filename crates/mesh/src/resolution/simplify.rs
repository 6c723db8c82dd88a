//! Simplification above the band: quadric-error edge collapse
//! (meshoptimizer), vertex clustering where collapses cannot reach the
//! target.

// `!(x > 0.0)` is also true for NaN, which these guards must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use std::collections::HashMap;

use super::degenerate::distinct_faces;
use super::gaps::compact;
use super::groups::{coordinate_groups, group_grid, GROUP_GRID_BITS};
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

/// Above `CLUSTER_ABOVE` × the target vertex count, a vertex clustering on
/// a grid fixed in the canonical frame ([`super::cells`]) first brings the
/// mesh to at most `CLUSTER_TO` × the target. Its decisions are local, so
/// that a copy of the model rounded to float32 gets the same clustered mesh
/// and so the same edge collapse after it: a greedy collapse of the whole
/// mesh orders near-equal errors by the last bits of the positions, and
/// each changed choice changes those after it (a float32 copy of TOSCA's
/// victoria0, 45,659 vertices, kept 3,395 of its 3,997 working vertices;
/// clustered first, every one of them). Below it the collapse sees few enough
/// vertices that rounding changes none of its choices (Sumner's camel,
/// CraGL's wolf: every working vertex kept). Clustering is also linear and
/// cheap where edge collapse costs about 1.4 µs per input vertex (5.6 s on
/// a 2M-vertex torus). A cell is about a third of the final edge long, so
/// the detail it joins is far below what the working mesh resolves.
pub const CLUSTER_ABOVE: usize = 3;

/// See [`CLUSTER_ABOVE`].
pub const CLUSTER_TO: usize = 3;

/// Simplifies to at most `max_vertices` vertices (about). Returns the mesh
/// and how it was done: above [`CLUSTER_ABOVE`] × the target a
/// [`cluster_coarse`] pass first, then [`collapse`].
///
/// Quadric-error edge collapse keeps the original positions of the vertices
/// it keeps (f64, untouched); meshoptimizer sees them as f32 relative to the
/// bounding-box centre, so models far from the origin lose nothing. Vertex
/// clustering also keeps original vertices, one per cluster. The working
/// resolution calls the two passes itself, with the split, the gaps and the
/// holes between them.
pub fn simplify(mesh: &Mesh, max_vertices: usize) -> (Mesh, Simplified) {
    let n = mesh.vertices.len();
    if n <= max_vertices || mesh.faces.is_empty() {
        return (mesh.clone(), Simplified::Unchanged);
    }
    if n > CLUSTER_ABOVE * max_vertices {
        if let Some(coarse) = cluster_coarse(mesh, max_vertices) {
            let (m, how) = collapse(&coarse, max_vertices);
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

/// Above this many × the target, [`cluster_coarse`] is meshoptimizer's
/// vertex clustering to [`SLOPPY_TO`] × the target instead of the grid's,
/// and the working resolution puts the mesh in canonical order only after
/// it (sorting millions of vertices and faces took a fifth of the working
/// resolution of a 5M-vertex model). With the grid's clustering above it
/// too, the resolution ladder's 159k-vertex rung (about 13 vertices a
/// cell) moved the coarser rungs' λ2..λ10 by up to 2.2% and its bead mode
/// by 25% (tolerances 2% and 15%): meshoptimizer's choice by the least
/// quadric error alone keeps more of the features there. A float32 copy of
/// such a model does not get the same clustered mesh.
pub const UNSORTED_ABOVE: usize = 32;

/// See [`UNSORTED_ABOVE`].
pub const SLOPPY_TO: usize = 16;

/// Vertex clustering of a mesh of more than [`CLUSTER_ABOVE`] × the target
/// to at most [`CLUSTER_TO`] × the target ([`super::cells`]: cells in the
/// mesh's own frame, original vertices, one per cluster, in an order of
/// their cells), or above [`UNSORTED_ABOVE`] × to about [`SLOPPY_TO`] ×
/// (meshoptimizer's, in canonical order). `None` when clustering leaves
/// fewer than 4 faces (a soup of more separate pieces than the cells).
pub(crate) fn cluster_coarse(mesh: &Mesh, max_vertices: usize) -> Option<Mesh> {
    if mesh.vertices.len() > UNSORTED_ABOVE * max_vertices {
        return sloppy_coarse(mesh, max_vertices).map(canonical_order);
    }
    super::cells::cluster_into(mesh, mesh.total_area(), CLUSTER_TO * max_vertices)
}

/// meshoptimizer's vertex clustering to about [`SLOPPY_TO`] × the target
/// (original vertices, one per cell); not in canonical order.
fn sloppy_coarse(mesh: &Mesh, max_vertices: usize) -> Option<Mesh> {
    let n = mesh.vertices.len();
    let (lo, hi) = bounding_box(&mesh.vertices).unwrap_or(([0.0; 3], [0.0; 3]));
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let positions: Vec<[f32; 3]> = mesh
        .vertices
        .iter()
        .map(|p| [0, 1, 2].map(|k| (p[k] - c[k]) as f32))
        .collect();
    let indices: &[u32] = mesh.faces.as_flattened();
    let faces_per_vertex = mesh.faces.len() as f64 / n.max(1) as f64;
    // meshoptimizer's asserts (whole triangles, indices in range, target ≤
    // count) hold by construction
    let target = ((faces_per_vertex * (SLOPPY_TO * max_vertices) as f64) as usize * 3)
        .clamp(12, indices.len());
    let clustered = meshopt::simplify_sloppy_decoder(indices, &positions, target, f32::MAX, None);
    let faces = distinct_faces(&clustered);
    (faces.len() >= 4).then(|| compact(&mesh.vertices, faces))
}

/// The collapse reads positions snapped to multiples of 2^-12 of the power
/// of two above the diagonal, about a fortieth of the working mesh's edge:
/// as fine as its choices need, and coarse enough that the rounding of a
/// float32 copy moves few of them onto another multiple (at 2^-17, the
/// grid of [`coordinate_groups`], 52 of the 94 models of the real-file
/// corpus kept every working vertex in a float32 copy; at 2^-12, 65; at
/// 2^-10, 34, the ties of a coarser grid broken by order instead).
const COLLAPSE_GRID_BITS: i32 = 12;

/// The grid of [`COLLAPSE_GRID_BITS`] for a mesh of diagonal `diag` (0
/// for an empty or degenerate one).
pub(crate) fn collapse_grid(diag: f64) -> f64 {
    group_grid(diag) * 2f64.powi(GROUP_GRID_BITS - COLLAPSE_GRID_BITS)
}

/// Positions as meshoptimizer reads them: f32, relative to the bounding
/// box's centre (so that models far from the origin lose no precision),
/// each coordinate its [`coordinate_groups`] value snapped to
/// [`COLLAPSE_GRID_BITS`]' grid. The simplification
/// breaks ties between equal collapse errors by vertex order; rounding
/// noise in the positions would break them instead, differently in each
/// copy of a symmetric model. Only its choices of collapses read these:
/// the working mesh keeps the exact vertices.
pub(crate) fn f32_positions(vertices: &[[f64; 3]]) -> Vec<[f32; 3]> {
    let (lo, hi) = bounding_box(vertices).unwrap_or(([0.0; 3], [0.0; 3]));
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
    let step = collapse_grid(diag);
    let snapped = [0, 1, 2].map(|k| {
        let (rank, values) = coordinate_groups(vertices, k, diag);
        rank.into_iter()
            .map(|g| {
                if step > 0.0 {
                    (values[g as usize] / step).round() * step
                } else {
                    values[g as usize]
                }
            })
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
