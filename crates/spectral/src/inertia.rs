//! Sylvester inertia: the number of eigenvalues of L φ = λ M φ below τ
//! equals the number of negative pivots of an LDLᵀ factorization of
//! L − τM (M positive definite, A = L − τM congruent to D).
//!
//! faer's sparse LDLᵀ is *unpivoted* (static pivots, no Bunch–Kaufman
//! swaps), so on an indefinite matrix it is not backward stable in the worst
//! case. For shifted mesh Laplacians (symmetric, diagonally dominant up to
//! the shift) this is the standard spectrum-slicing practice and the tests
//! cross-check the counts against dense eigenvalues; a zero pivot is
//! reported as `None` and the caller moves τ slightly.

use crate::factor::Pencil;
use faer::sparse::linalg::cholesky::supernodal::SupernodalLdltRef;
use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;
use faer::Par;

/// Result of an inertia computation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    /// the shift τ actually used
    pub tau: f64,
    /// number of negative pivots = number of eigenvalues below τ
    pub negative: usize,
    /// smallest |pivot| relative to the largest (a small value warns that τ
    /// is very close to an eigenvalue)
    pub min_rel_pivot: f64,
}

/// Counts the eigenvalues below τ.
///
/// Inputs: the pencil (with its symbolic analysis), τ, parallelism.
/// Output: the inertia, moving τ by relative steps of 1e-10 (up to 8 tries)
/// when a pivot is exactly zero; `None` if that never succeeds.
pub fn count_below(pencil: &Pencil, tau: f64, par: Par) -> Option<Inertia> {
    let mut t = tau;
    for attempt in 0..8 {
        if let Ok(Some(values)) = pencil.ldlt_values(t, par) {
            let (neg, minp, maxp) = pivots(pencil, &values);
            if minp > 0.0 {
                return Some(Inertia {
                    tau: t,
                    negative: neg,
                    min_rel_pivot: minp / maxp,
                });
            }
        }
        let step = 1e-10 * t.abs().max(f64::MIN_POSITIVE) * (1 << attempt) as f64;
        t += step;
    }
    None
}

/// (negative pivot count, min |pivot|, max |pivot|) of LDLᵀ values.
fn pivots(pencil: &Pencil, values: &[f64]) -> (usize, f64, f64) {
    let mut neg = 0;
    let mut minp = f64::INFINITY;
    let mut maxp = 0.0f64;
    let mut visit = |d: f64| {
        if d < 0.0 {
            neg += 1;
        }
        let a = d.abs();
        if a.is_nan() {
            minp = 0.0;
        } else {
            minp = minp.min(a);
            maxp = maxp.max(a);
        }
    };
    match pencil.symbolic().raw() {
        SymbolicCholeskyRaw::Supernodal(s) => {
            let f = SupernodalLdltRef::new(s, values);
            for k in 0..s.n_supernodes() {
                let block = f.supernode(k).val();
                for j in 0..block.ncols() {
                    visit(block[(j, j)]);
                }
            }
        }
        SymbolicCholeskyRaw::Simplicial(s) => {
            // simplicial factor: column j holds D_j at its diagonal row
            let sym = s.factor();
            let cp = sym.col_ptr();
            let ri = sym.row_idx();
            for j in 0..s.nrows() {
                for p in cp[j]..cp[j + 1] {
                    if ri[p] == j {
                        visit(values[p]);
                    }
                }
            }
        }
    }
    (neg, minp, maxp)
}
