//! The verified eigensolver: shift-invert block Krylov–Schur on a sparse
//! Cholesky factorization, Sylvester-inertia check with recovery, residual
//! and orthonormality checks.
//!
//! | file | what |
//! |---|---|
//! | `options.rs` | what is asked ([`EigenOptions`]) and told ([`SolveReport`]) |
//! | `joint.rs` | one problem solved as a whole: dense, or shift-invert Krylov with its recovery and refinement |
//! | `parts.rs` | a problem of several connected parts, solved part by part and merged |
//! | `slicing.rs` | spectrum slicing: several shifts, each for an interval |
//! | `common.rs` | the shift, τ for the inertia check, Rayleigh–Ritz, the shift-invert operator |

mod common;
mod joint;
mod options;
mod parts;
mod slicing;

pub use options::{EigenCount, EigenOptions, Eigenbasis, Method, Shift, SolveReport};

use std::time::Instant;

use crate::error::SpectralError;
use crate::laplacian::LaplaceBeltrami;
use common::fit_threads;

/// Computes the smallest eigenpairs of L φ = λ M φ and verifies them.
///
/// Inputs: the assembled operator and options. Output: the eigenbasis
/// (ascending eigenvalues, #V by k M-orthonormal eigenvectors) and the
/// report. Errors: invalid options, k larger than the problem, a failed
/// factorization, or a result that could not be verified after recovery.
pub fn solve_eigen(
    lb: &LaplaceBeltrami,
    opts: &EigenOptions,
) -> Result<(Eigenbasis, SolveReport), SpectralError> {
    let t_total = Instant::now();
    let (lower, diag, m) = lb.active_problem();
    let opts = &fit_threads(m.len(), opts);
    // (with the threads the cores leave, for its whole-pencil inertia)
    if let Some(solved) = parts::solve_by_components(lb, &lower, &diag, &m, opts, t_total)? {
        return Ok(solved);
    }
    joint::solve_joint(lb, lower, diag, m, opts, t_total)
}
