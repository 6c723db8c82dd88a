//! The working resolution: the mesh the spectrum is computed on.
//!
//! A model's cost in the spectral stage grows with its vertex count, and its
//! descriptors should not depend on how finely it was tessellated. Before the
//! Laplacian is built every mesh is brought into a vertex band
//! [`ResolutionOptions::min_vertices`, `max_vertices`]:
//!
//! 0. faces of no area are **dropped** ([`drop_degenerate`]);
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
//! 4. **simplified** above the band ([`simplify`]): above
//!    [`CLUSTER_ABOVE`] × the band first **clustered** to [`CLUSTER_TO`] ×
//!    the band on a grid fixed in the canonical frame (local decisions, so
//!    that a float32 copy gets the same mesh), then quadric-error edge
//!    collapse (meshoptimizer, with its regularization for well-shaped
//!    triangles), which keeps boundaries and topology; meshoptimizer's
//!    vertex clustering only when collapses cannot reach the target;
//! 5. **refined** below it ([`refine`]): conforming red–green splits of
//!    every edge longer than the edge length of a uniform mesh of
//!    `min_vertices` vertices, so an 8-vertex cube gets a meaningful
//!    spectrum and its flat faces stay flat (also after a clustering that
//!    left fewer than `min_vertices`);
//! 6. **bridged** ([`bridge_parts`]): parts still separate and close to
//!    each other are joined by two triangles.
//!
//! Only the spectral stage sees this mesh: the stored model, its digest and
//! its thumbnail stay the original.

// `!(x > 0.0)` is also true for NaN, which these guards must catch; index
// loops mirror the 3 × 3 algebra.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

use std::time::Instant;

use serde::{Deserialize, Serialize};

mod bridge;
mod cells;
mod degenerate;
mod gaps;
mod grid;
mod groups;
mod pose;
mod refine;
mod simplify;
#[cfg(test)]
mod tests;

pub use bridge::bridge_parts;
pub use degenerate::drop_degenerate;
pub use gaps::close_gaps;
pub use pose::{canonical_pose, Frame};
pub use refine::refine;
pub use simplify::{simplify, Simplified, CLUSTER_ABOVE, CLUSTER_TO, SLOPPY_TO, UNSORTED_ABOVE};

use crate::topology::connected_components;
use crate::vector::det3;
use crate::Mesh;
use gaps::close_gaps_between;
use pose::{canonical_frame, canonical_order};
use simplify::{cluster_coarse, clustered_then, collapse};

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
    /// else, so that faces stay joined only across manifold edges (after
    /// the clustering of a very large mesh, which can join what it likes).
    pub split_nonmanifold: bool,
    /// After gap closing, boundary loops of at most this × √(area of
    /// their part) are capped ([`crate::holes::fill_holes`]; 0: never), so
    /// that holes do not describe the shape, unless the surface along them
    /// stands away from the cap (the rim of a cup, a vase, a bowl); longer
    /// borders stay open.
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
    /// Faces of no area dropped ([`drop_degenerate`]).
    #[serde(default)]
    pub degenerate_faces_dropped: usize,
    /// With "+bridged" appended when separate parts were joined by bridge
    /// triangles ([`ResolutionOptions::bridge_gap`]; `components_after`
    /// counts the parts after that):
    /// "+split" when non-manifold vertices were split
    /// ([`ResolutionOptions::split_nonmanifold`]) and "+filled" when holes
    /// were capped ([`ResolutionOptions::fill_holes`]):
    /// "none", "simplified", "simplified_clustered" (vertex clustering to
    /// [`CLUSTER_TO`] × the band's top, then edge collapse), "simplified_sloppy"
    /// (vertex clustering only) or "refined", with "+refined" appended when
    /// a simplification left fewer than `min_vertices`.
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

/// Steps 1–3 of [`working_mesh`]: the split at non-manifold vertices and
/// edges, gap closing and hole capping, on a mesh whose faces of no area
/// are gone (`degenerate` of them). Returns the repaired mesh, the number
/// of vertex copies the split made and the number of holes capped; sets
/// `report.components_before` and `report.gap_vertices_welded`.
fn repair(
    input: &Mesh,
    mesh: Mesh,
    opts: &ResolutionOptions,
    components: Option<usize>,
    degenerate: usize,
    report: &mut ResolutionReport,
) -> (Mesh, usize, usize) {
    // copies are appended and faces keep their order, so a canonical input
    // stays a deterministic one
    let (mesh, copies) = if opts.split_nonmanifold {
        crate::nonmanifold::split_nonmanifold(mesh)
    } else {
        (mesh, Vec::new())
    };
    let split = copies.len();
    // the labels are only needed to close gaps between several components
    let unchanged = split == 0 && degenerate == 0;
    let (labels, components_split) = if components == Some(1) && unchanged {
        (Vec::new(), 1)
    } else {
        connected_components(mesh.vertices.len(), &mesh.faces)
    };
    // the report counts the input's components, which the steps above can
    // change
    report.components_before = match components {
        _ if unchanged => components_split,
        Some(c) => c,
        None => connected_components(input.vertices.len(), &input.faces).1,
    };
    let mut work = if opts.gap_tolerance > 0.0 && components_split > 1 {
        // copies of one vertex stay apart: welding them back would undo
        // the split (a few faces between adjacent welded vertices can come
        // off as a part of their own)
        let (m, welded) = close_gaps_between(&mesh, opts.gap_tolerance, &labels, &copies);
        report.gap_vertices_welded = welded;
        // welded faces point at their representatives: sort them again
        canonical_order(m)
    } else {
        mesh
    };
    let mut holes = 0;
    if opts.fill_holes > 0.0 {
        let (m, filled) = crate::holes::fill_holes(work, opts.fill_holes);
        work = m;
        holes = filled;
    }
    (work, split, holes)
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
    // A mesh of more than CLUSTER_ABOVE × the band is repaired (split,
    // gaps, holes) as it came, then clustered to CLUSTER_TO × the band;
    // repairing the clustered mesh instead cut the clustering's own folds
    // apart (a box of 239k vertices came out as 293 sheets whose borders
    // blocked the collapse). So the same scan at 20k, 100k and 200k
    // vertices gets the same split, gaps and holes, a clustering, and then
    // an edge collapse. Above UNSORTED_ABOVE × the band it is put in
    // canonical order only after the clustering (sorting millions of
    // vertices and faces took a fifth of the working resolution of a
    // 5M-vertex model; the clustering does not depend on the order).
    let n = mesh.vertices.len();
    let clustered = opts.max_vertices > 0 && n > CLUSTER_ABOVE * opts.max_vertices;
    let unsorted = opts.max_vertices > 0 && n > UNSORTED_ABOVE * opts.max_vertices;
    let (canonical, frame) = canonical_frame(mesh, !unsorted);
    let (canonical, degenerate) = drop_degenerate(canonical);
    let mut report = ResolutionReport {
        vertices_before: mesh.vertices.len(),
        faces_before: mesh.faces.len(),
        action: "none".into(),
        ..Default::default()
    };
    let (repaired, split, holes) =
        repair(mesh, canonical, opts, components, degenerate, &mut report);
    let (mut work, coarse, early) = if clustered {
        match cluster_coarse(&repaired, opts.max_vertices) {
            Some(m) => {
                // faces the clustering left without area
                let (m, d) = drop_degenerate(m);
                (m, true, d)
            }
            None if unsorted => (canonical_order(repaired), false, 0),
            None => (repaired, false, 0),
        }
    } else {
        (repaired, false, 0)
    };
    let degenerate = degenerate + early;
    let n = work.vertices.len();
    let mut how = if opts.max_vertices > 0 && n > opts.max_vertices {
        let (m, how) = collapse(&work, opts.max_vertices);
        work = m;
        how
    } else {
        Simplified::Unchanged
    };
    if coarse {
        how = clustered_then(how);
    }
    // (clustering joins what shares a cell, split sheets included; it is
    // not split again: on a soup of small sheets, as the models that need
    // clustering here are, that gave twice the band's vertices)
    report.action = how.as_str().into();
    // faces welding or clustering left without area
    let (m, late) = drop_degenerate(work);
    work = m;
    report.degenerate_faces_dropped = degenerate + late;
    // below the band (as it came, or as clustering left a model of
    // many small sheets): refined up to it
    if opts.min_vertices > 0 && work.vertices.len() < opts.min_vertices {
        work = refine(&work, opts.min_vertices);
        if how == Simplified::Unchanged {
            report.action = "refined".into();
        } else {
            report.action.push_str("+refined");
        }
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
