#![doc = include_str!("../README.md")]
//!
//! ---
//!
//! # heatseek-spectral
//!
//! The spectral core of heatseek: the cotangent Laplace–Beltrami operator of
//! a triangle mesh and a fast, *verified* solver for the smallest
//! eigenpairs of the generalized problem L φ = λ M φ.
//!
//! ## Conventions (those of the reference implementation)
//! * L is positive semidefinite: L_ij = −(cot α_ij + cot β_ij)/2 over every
//!   triangle incident to edge ij (non-manifold edges included),
//!   L_ii = −Σ_j L_ij. A zero-area face adds nothing to L; a face with a
//!   cotangent beyond ±[`LaplacianOptions::cot_max`] has its three
//!   cotangents scaled down together (which keeps L positive semidefinite),
//!   and is counted.
//! * M is diagonal: lumped (one third of incident areas, default) or mixed
//!   Voronoi (Meyer et al. 2003).
//! * Neumann boundary by default; Dirichlet removes boundary vertices (on
//!   edges with one face) and pads eigenvectors with zeros.
//! * Eigenvalues ascending, eigenvectors M-orthonormal, the entry of
//!   largest magnitude of each eigenvector positive. Everything is in the
//!   mesh's own units (no area normalization).
//!
//! ## API
//! ```no_run
//! use heatseek_spectral::{solve_eigen, EigenOptions, LaplaceBeltrami, LaplacianOptions};
//! # fn main() -> Result<(), heatseek_spectral::SpectralError> {
//! let sphere = heatseek_mesh::shapes::icosphere(1.0, 3);
//! let lb = LaplaceBeltrami::assemble(&sphere.vertices, &sphere.faces, &LaplacianOptions::default())?;
//! let (basis, report) = solve_eigen(&lb, &EigenOptions { threads: 2, ..Default::default() })?;
//! assert!(report.verified);
//! println!("{} eigenvalues, λ_1 = {}", basis.eigenvalues.len(), basis.eigenvalues[1]);
//! # Ok(()) }
//! ```
//! * [`LaplaceBeltrami::assemble`]`(vertices: &[[f64; 3]], faces: &[[u32; 3]], &LaplacianOptions)`
//!   → L (`stiffness`, #V by #V CSC), M (`mass`, #V), `boundary` flags,
//!   `active` vertex map of the eigenproblem, and an [`AssemblyReport`]
//!   (degenerate faces, clamped cotangents, massless vertices, non-manifold
//!   edges, intrinsic flips, negative weights, area, time).
//! * [`solve_eigen`]`(&LaplaceBeltrami, &EigenOptions)` → ([`Eigenbasis`],
//!   [`SolveReport`]). Options: [`EigenCount::Fixed`]`(k)` or
//!   [`EigenCount::Adaptive`] (every λ with e^(−λ t_min) ≥ tol, counted
//!   exactly by inertia first; the report gives the truncation bound),
//!   `threads`, block size, basis size, tolerance, [`Shift`], [`Method`].
//!
//! ## Solver
//! 1. One symbolic analysis (AMD, supernodal) of the pattern of L, then a
//!    numeric Cholesky of L − σM with σ < 0 (positive definite even with one
//!    zero eigenvalue per connected component).
//! 2. Block Krylov–Schur (thick-restart block Lanczos) on the symmetric
//!    operator S = M^{1/2}(L − σM)^{-1}M^{1/2}: multi-RHS solves, per block a
//!    local block-Lanczos pass and one full classical Gram–Schmidt pass
//!    against the whole basis (matrix–matrix products; a further pass only
//!    when a column loses more than half its norm), Cholesky-QR twice for
//!    the new block (Householder fallback), dense Rayleigh–Ritz with
//!    convergence checks also inside a cycle, thick restarts ([`lanczos`]).
//!    Start block from a fixed-seed generator: bitwise reproducible for a
//!    fixed thread count.
//! 3. Verification: an unpivoted LDLᵀ of L − τM (same symbolic analysis),
//!    τ in the widest gap just above λ_k; its count of negative pivots is the
//!    number of eigenvalues below τ (Sylvester). If it exceeds the number
//!    computed, a deflated Krylov run in the orthogonal complement of the
//!    found vectors recovers the missed ones. Residuals, backward errors and
//!    ΦᵀMΦ − I are measured on the original pencil; eigenvalues are the
//!    Rayleigh quotients.
//!
//! Small problems (n ≤ 400, or k close to n) use a dense eigensolver.

#![warn(missing_docs)]
// `!(x > t)` is used on purpose throughout: it is also true for NaN, which
// is exactly the case those guards must catch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod boundary;
pub mod cotangent;
pub mod csc;
pub mod dense;
pub mod error;
pub mod factor;
pub mod geometry;
pub mod inertia;
pub mod intrinsic_delaunay;
pub mod lanczos;
pub mod laplacian;
pub mod load;
pub mod mass;
pub mod rng;
pub mod simd;
pub mod solve;
pub mod trisolve;
pub mod verify;

pub use error::SpectralError;
pub use laplacian::{
    AssemblyReport, BoundaryCondition, LaplaceBeltrami, LaplacianOptions, MassKind,
};
pub use solve::{solve_eigen, EigenCount, EigenOptions, Eigenbasis, Method, Shift, SolveReport};
