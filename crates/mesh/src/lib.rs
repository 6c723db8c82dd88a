#![doc = include_str!("../README.md")]
//!
//! ---
//!
//! # heatseek-mesh
//!
//! Turns whatever a user uploads (OBJ, glTF/GLB, OFF, PLY, STL) into one clean,
//! indexed triangle [`Mesh`], or into a typed [`MeshError`] that says what is
//! wrong and where.
//!
//! Every later stage of heatseek (the cotangent Laplacian, its eigenbasis, heat
//! kernel signatures) assumes a welded triangle mesh without degenerate or
//! repeated faces, so [`load`] always runs the parser *and* the hygiene pass:
//!
//! 1. [`detect_format`]: explicit format, then file name extension, then the
//!    content's magic bytes;
//! 2. a format parser (`formats::*`) produces a triangle soup ([`RawMesh`]),
//!    refusing declared counts above [`LoadOptions`] limits *before* allocating;
//! 3. [`repair::repair`] welds coincident vertices (tolerance relative to the
//!    bounding-box diagonal), drops degenerate, zero-area and duplicate faces and
//!    unreferenced vertices, makes orientation consistent, and writes a
//!    [`RepairReport`];
//! 4. [`topology::MeshStats`] counts components, boundary and non-manifold edges.
//!
//! ```
//! use heatseek_mesh::{load, Input, LoadOptions};
//! let off = b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
//! let loaded = load(&Input::bytes(off).named("tri.off"), &LoadOptions::default()).unwrap();
//! assert_eq!(loaded.mesh.faces.len(), 1);
//! assert!((loaded.stats.area - 0.5).abs() < 1e-12);
//! ```

mod digest;
mod error;
mod format;
pub mod formats;
pub mod frame;
pub mod holes;
mod load;
mod mesh;
pub mod nonmanifold;
pub mod repair;
pub mod resolution;
pub mod shapes;
#[doc(hidden)]
pub mod testdata;
pub mod topology;
pub mod union_find;
pub mod vector;
pub mod write;

pub use digest::{same_content, MeshDigest};
pub use error::{Location, MeshError};
pub use format::{detect_format, Format};
pub use formats::gltf::embed_external_buffers;
pub use formats::gltf::DeclaredSize;
pub use load::{declared_size, load, load_path, Input, LoadOptions, LoadedMesh};
pub use mesh::{Mesh, RawMesh};
pub use repair::RepairReport;
pub use resolution::{working_mesh, working_mesh_of, ResolutionOptions, ResolutionReport};
pub use topology::MeshStats;
