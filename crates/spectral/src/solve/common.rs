//! What the joint, part-by-part and sliced solves share: the shift, the
//! pairs found so far, τ for the inertia check, Rayleigh–Ritz, the
//! shift-invert operator.

use faer::prelude::ReborrowMut;
use faer::{Mat, MatMut, MatRef};

use super::options::{EigenOptions, Shift};
use crate::dense::sym_eig;
use crate::error::SpectralError;
use crate::factor::{par_of, CholeskyFactor, Pencil, PARALLEL_MIN_UNKNOWNS};
use crate::laplacian::LaplaceBeltrami;

pub(crate) fn sigma_for(
    shift: Shift,
    lower: &faer::sparse::SparseColMat<usize, f64>,
    diag: &[usize],
    m: &[f64],
) -> Result<f64, SpectralError> {
    match shift {
        Shift::Auto => {
            let area: f64 = m.iter().sum();
            Ok(-2.0 * std::f64::consts::PI / area)
        }
        Shift::Reference => {
            let v = lower.val();
            let mean = diag.iter().zip(m).map(|(&p, &mi)| v[p] / mi).sum::<f64>() / m.len() as f64;
            Ok(-1e-8 * mean)
        }
        Shift::Fixed(s) => {
            if s < 0.0 && s.is_finite() {
                Ok(s)
            } else {
                Err(SpectralError::InvalidOption(format!(
                    "shift must be negative, got {s}"
                )))
            }
        }
    }
}

/// Converged pairs gathered so far: eigenvalue estimates and the
/// Euclidean-orthonormal vectors y = M^{1/2} φ.
pub(crate) struct Found {
    pub(crate) lambda: Vec<f64>,
    pub(crate) y: Mat<f64>,
}

impl Found {
    pub(crate) fn sorted(self) -> Self {
        let mut idx: Vec<usize> = (0..self.lambda.len()).collect();
        idx.sort_by(|&a, &b| self.lambda[a].total_cmp(&self.lambda[b]));
        let lambda = idx.iter().map(|&i| self.lambda[i]).collect();
        let y = Mat::<f64>::from_fn(self.y.nrows(), idx.len(), |r, c| self.y[(r, idx[c])]);
        Self { lambda, y }
    }
}

/// Relative gap below which two computed eigenvalues count as one cluster
/// for placing τ: copies of one eigenvalue (identical parts of a model)
/// differ by rounding, and near-copies (parts joined by a bridge) by 1e-7
/// relative at the working resolution; distinct eigenvalues of a mesh are
/// 1e-4 to 1e-2 apart relative.
pub(crate) const MIN_TAU_GAP: f64 = 1e-6;

/// Picks τ for the inertia check: the largest relative gap λ[g] − λ[g−1]
/// with k ≤ g ≤ min(c − 1, k + extra); returns (g, τ, relative gap).
///
/// When every gap of that window is below [`MIN_TAU_GAP`] (the window lies
/// inside a cluster: seven identical parts give eigenvalues of
/// multiplicity 21 to 35), τ there would sit within rounding of
/// eigenvalues, where the LDLᵀ count is not reliable (counts one off the
/// computed ones by 3 to 10 were seen): τ goes to the first gap past the
/// window that is not, if the computed eigenvalues have one.
pub(crate) fn pick_tau(lambda: &[f64], k: usize, extra: usize) -> Option<(usize, f64, f64)> {
    let c = lambda.len();
    if c <= k {
        return None;
    }
    let at = |g: usize| {
        let lo = lambda[g - 1];
        let hi = lambda[g];
        let rel = (hi - lo) / hi.abs().max(lo.abs()).max(f64::MIN_POSITIVE);
        (g, 0.5 * (lo + hi), rel)
    };
    let last = (c - 1).min(k + extra);
    let mut best: Option<(usize, f64, f64)> = None;
    for g in k..=last {
        let here = at(g);
        if best.is_none_or(|b| here.2 > b.2) {
            best = Some(here);
        }
    }
    match best {
        Some(b) if b.2 < MIN_TAU_GAP => (last + 1..c)
            .map(at)
            .find(|here| here.2 >= MIN_TAU_GAP)
            .or(best),
        other => other,
    }
}

/// Block size: 8 for k ≥ 100 (measured best at k = 200: larger blocks make
/// the products more efficient but need many more Krylov columns), smaller
/// for small k.
pub(crate) fn auto_block(k: usize) -> usize {
    (k / 12).clamp(4, 8)
}

/// The sign convention (the entry of largest magnitude of each column
/// positive), then the active rows padded to all vertices of `lb` (zero
/// rows at removed Dirichlet boundary vertices).
///
/// Input: `phi` #active by k. Output: #V by k.
pub(crate) fn signed_and_padded(lb: &LaplaceBeltrami, phi: MatRef<'_, f64>) -> Mat<f64> {
    let (n, k) = (phi.nrows(), phi.ncols());
    let mut full = Mat::<f64>::zeros(lb.n_vertices(), k);
    for c in 0..k {
        let mut best = 0usize;
        let mut bv = -1.0f64;
        for i in 0..n {
            let a = phi[(i, c)].abs();
            if a > bv {
                bv = a;
                best = i;
            }
        }
        let s = if phi[(best, c)] < 0.0 { -1.0 } else { 1.0 };
        for i in 0..n {
            full[(lb.active[i], c)] = s * phi[(i, c)];
        }
    }
    full
}

/// Rayleigh–Ritz on the span of given vectors: with Φ = M^{-1/2} Y, solves
/// (ΦᵀLΦ) z = μ (ΦᵀMΦ) z and returns the Ritz values (ascending) and the
/// Euclidean-orthonormal y-vectors M^{1/2} Φ Z.
///
/// Inputs: the pencil, n masses' square roots, `y` n by K (nearly
/// orthonormal), threads. Output: K Ritz pairs.
pub(crate) fn rayleigh_ritz(
    pencil: &Pencil,
    sqrt_m: &[f64],
    y: Mat<f64>,
    threads: usize,
) -> Result<Found, SpectralError> {
    let par = par_of(threads);
    let n = y.nrows();
    let kk = y.ncols();
    let phi = Mat::<f64>::from_fn(n, kk, |i, c| y[(i, c)] / sqrt_m[i]);
    let lphi = crate::verify::sym_spmm(&pencil.lower, phi.as_ref(), threads);
    let a = product(phi.transpose(), lphi.as_ref(), par);
    drop(lphi);
    drop(phi);
    let bm = product(y.transpose(), y.as_ref(), par);
    // B = RᵀR (upper R), C = R⁻ᵀ A R⁻¹
    let mut r = Mat::<f64>::zeros(kk, kk);
    for j in 0..kk {
        let mut d = bm[(j, j)];
        for q in 0..j {
            d -= r[(q, j)] * r[(q, j)];
        }
        if !(d > 0.0) {
            return Err(SpectralError::Verification(
                "Ritz basis is not linearly independent".into(),
            ));
        }
        let rjj = d.sqrt();
        r[(j, j)] = rjj;
        for i in j + 1..kk {
            let mut s = bm[(j, i)];
            for q in 0..j {
                s -= r[(q, j)] * r[(q, i)];
            }
            r[(j, i)] = s / rjj;
        }
    }
    let mut rinv = Mat::<f64>::zeros(kk, kk);
    for j in 0..kk {
        rinv[(j, j)] = 1.0 / r[(j, j)];
        for i in (0..j).rev() {
            let mut s = 0.0;
            for q in i + 1..=j {
                s += r[(i, q)] * rinv[(q, j)];
            }
            rinv[(i, j)] = -s / r[(i, i)];
        }
    }
    let tmp = product(a.as_ref(), rinv.as_ref(), par);
    let mut cmat = product(rinv.transpose(), tmp.as_ref(), par);
    for j in 0..kk {
        for i in 0..j {
            let s = 0.5 * (cmat[(i, j)] + cmat[(j, i)]);
            cmat[(i, j)] = s;
            cmat[(j, i)] = s;
        }
    }
    let (vals, z) = sym_eig(cmat.as_ref(), par)?;
    let w = product(rinv.as_ref(), z.as_ref(), par);
    let ynew = product(y.as_ref(), w.as_ref(), par);
    Ok(Found {
        lambda: vals,
        y: ynew,
    })
}

/// Every eigenpair of the pencil from the dense eigen-decomposition of the
/// shift-inverted W = M^½ (L − σM)⁻¹ M^½, whose eigenvalues are
/// θ = 1/(λ − σ).
///
/// Not of Ã = M^{-½} L M^{-½}: a dense symmetric eigensolver's error is
/// eps·‖matrix‖ in absolute terms, for Ã eps·λ_max. On CAD meshes (needle
/// triangles, vertex masses spread over seven orders of magnitude) λ_max
/// is 1e10 or more times λ_1, and the low pairs, the ones the descriptors
/// use, came back with residuals up to 0.9 (a bookset, a keyboard, an
/// apartment block of the everyday-objects list). For W the error is
/// eps·θ_max = eps/(λ_0 − σ): the low pairs are accurate relative to
/// themselves. The top ones (θ within rounding of zero) are not, and are
/// never asked for; a θ that rounding left at or below zero gives λ = ∞.
///
/// Inputs: the factor of L − σM, n masses' square roots, threads. Output:
/// n pairs, λ ascending, y = M^½ φ Euclidean-orthonormal (n by n).
pub(crate) fn dense_shift_invert(
    chol: &CholeskyFactor<'_>,
    sqrt_m: &[f64],
    threads: usize,
) -> Result<Found, SpectralError> {
    let n = sqrt_m.len();
    let sigma = chol.shift;
    let eye = Mat::<f64>::identity(n, n);
    let mut w = Mat::<f64>::zeros(n, n);
    apply_shift_invert(eye.as_ref(), w.as_mut(), sqrt_m, |w| {
        chol.solve_in_place(w, threads)
    });
    drop(eye);
    for j in 0..n {
        for i in 0..j {
            let s = 0.5 * (w[(i, j)] + w[(j, i)]);
            w[(i, j)] = s;
            w[(j, i)] = s;
        }
    }
    let (theta, u) = sym_eig(w.as_ref(), par_of(threads))?;
    drop(w);
    // θ descending is λ ascending
    let lambda = (0..n)
        .rev()
        .map(|c| {
            let th = theta[c];
            if th > 0.0 {
                sigma + 1.0 / th
            } else {
                f64::INFINITY
            }
        })
        .collect();
    let y = Mat::<f64>::from_fn(n, n, |r, c| u[(r, n - 1 - c)]);
    Ok(Found { lambda, y })
}

/// `a · b` as a new matrix.
pub(crate) fn product(
    a: faer::MatRef<'_, f64>,
    b: faer::MatRef<'_, f64>,
    par: faer::Par,
) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(a.nrows(), b.ncols());
    crate::simd::matmul(out.as_mut(), faer::Accum::Replace, a, b, 1.0, par);
    out
}

/// W = M^½ (L − σM)⁻¹ M^½ X, the symmetric shift-invert operator; `solve`
/// applies (L − σM)⁻¹ in place. X and W are #active by b.
pub(crate) fn apply_shift_invert(
    x: MatRef<'_, f64>,
    mut w: MatMut<'_, f64>,
    sqrt_m: &[f64],
    solve: impl FnOnce(MatMut<'_, f64>),
) {
    for j in 0..x.ncols() {
        for (i, &s) in sqrt_m.iter().enumerate() {
            w[(i, j)] = s * x[(i, j)];
        }
    }
    solve(w.rb_mut());
    for j in 0..x.ncols() {
        for (i, &s) in sqrt_m.iter().enumerate() {
            w[(i, j)] *= s;
        }
    }
}

/// `opts` with no more threads than the cores other work leaves idle (see
/// `load`), and one thread for a small problem of `n` unknowns: below
/// [`PARALLEL_MIN_UNKNOWNS`] the two column groups of a block solve and the
/// split products cost more in waiting than they save (measured at the
/// working resolution, 4000 vertices: two threads 0.87–1.31 × one).
pub(crate) fn fit_threads(n: usize, opts: &EigenOptions) -> EigenOptions {
    let threads = if opts.exact_threads {
        opts.threads.max(1)
    } else if n < PARALLEL_MIN_UNKNOWNS {
        1
    } else {
        crate::load::threads_available(opts.threads.max(1))
    };
    EigenOptions { threads, ..*opts }
}
