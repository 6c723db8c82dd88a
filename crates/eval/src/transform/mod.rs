//! The mesh transformations of the SHREC'10 robustness benchmark (Bronstein
//! et al. 2010, the benchmark "Shape Google" reports on): each one turns a
//! "null" shape into a transformed query, deterministically from a seed, at a
//! strength from 1 (mild) to 5 (strong).
//!
//! | transformation | what it does | strength s = 1 … 5 |
//! |---|---|---|
//! | [`topology`] | welds pairs of vertices that are close in space but many edges apart (glued fingers, a hand fused to a hip) | up to `max(2^s, 0.0005·2^(s-1)·#V)` pairs within `(0.5 + 0.5·s)%` of the bounding-box diagonal |
//! | [`triangulation`] | 1→3 splits, edge flips and edge collapses: new connectivity, new vertices on the surface | `6·s %` of the faces split, `10·s %` of the flippable edges flipped, vertex count ending at `1 ± 0.04·s` times the input's |
//! | [`partiality`] | holes grown from random faces, and a planar cut | `s` holes of 3% of the area each; from s = 4 a cut removing 10% (s = 4) or 20% (s = 5) |
//! | [`noise`] | Gaussian displacement along the vertex normals | σ = `0.1·s` × the mean edge length |
//! | [`scale`] | uniform scaling about the area centroid | factor `5^(s/5)` or its inverse (1.38, 1.90, 2.63, 3.62, 5.0) |
//!
//! Strengths outside 1..=5 are clamped. No function here does I/O, and none
//! panics on a [`Mesh`] whose faces index its vertices; a mesh that does not
//! (or has non-finite coordinates) comes back unchanged.
//!
//! Every step is O(#F log #F): sorted half-edge tables instead of hash-ordered
//! iteration (so the output is bit-identical for a seed), a uniform grid for
//! spatial proximity, and breadth-first searches limited in depth.

mod edges;
mod geometry;
mod noise;
mod partiality;
mod rng;
mod scale;
mod topology;
mod triangulation;

pub use geometry::{mean_edge_length, vertex_normals};
pub use noise::{noise, noise_sigma, normal_noise};
pub use partiality::{cut_holes, partiality, PartialityParams};
pub(crate) use rng::mix64;
pub use scale::{scale, scale_about_centroid, scale_factor};
pub use topology::{topology, weld_close_pairs, WeldParams, Welded};
pub use triangulation::{remesh, triangulation, RemeshParams};

use heatseek_mesh::Mesh;

/// The transformations a benchmark can apply, by their label names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Transformation {
    /// Vertices welded across gaps: [`topology`].
    Topology,
    /// Remeshing: [`triangulation`].
    Triangulation,
    /// Holes and cuts: [`partiality`].
    Partiality,
    /// Normal noise: [`noise`].
    Noise,
    /// Uniform rescaling: [`scale`].
    Scale,
    /// Another pose of the same class; nothing to compute.
    Isometry,
    /// [`topology`] applied to another pose (not the null shape).
    IsometryTopology,
}

impl Transformation {
    /// Every transformation, in label order.
    pub const ALL: [Transformation; 7] = [
        Transformation::Topology,
        Transformation::Triangulation,
        Transformation::Partiality,
        Transformation::Noise,
        Transformation::Scale,
        Transformation::Isometry,
        Transformation::IsometryTopology,
    ];

    /// The name used in `labels.tsv`: `topology`, `triangulation`,
    /// `partiality`, `noise`, `scale`, `isometry`, `isometry+topology`.
    pub fn name(self) -> &'static str {
        match self {
            Transformation::Topology => "topology",
            Transformation::Triangulation => "triangulation",
            Transformation::Partiality => "partiality",
            Transformation::Noise => "noise",
            Transformation::Scale => "scale",
            Transformation::Isometry => "isometry",
            Transformation::IsometryTopology => "isometry+topology",
        }
    }

    /// The transformation called `name` (as [`Transformation::name`] spells it).
    pub fn parse(name: &str) -> Option<Transformation> {
        Transformation::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Applies the transformation to `mesh` at `strength` (clamped to 1..=5)
    /// with the random stream `seed`. [`Transformation::Isometry`] returns
    /// the mesh unchanged (its "transformation" is the choice of another pose).
    pub fn apply(self, mesh: &Mesh, strength: u32, seed: u64) -> Mesh {
        match self {
            Transformation::Topology | Transformation::IsometryTopology => {
                topology(mesh, strength, seed)
            }
            Transformation::Triangulation => triangulation(mesh, strength, seed),
            Transformation::Partiality => partiality(mesh, strength, seed),
            Transformation::Noise => noise(mesh, strength, seed),
            Transformation::Scale => scale(mesh, strength, seed),
            Transformation::Isometry => mesh.clone(),
        }
    }
}
