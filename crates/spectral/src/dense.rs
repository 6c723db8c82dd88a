//! Small dense kernels on faer with explicit parallelism (faer's high-level
//! `Mat::qr()` / `self_adjoint_eigen()` use the *global* parallelism setting,
//! which would silently make a "single-threaded" solve multi-threaded).

use crate::error::SpectralError;
use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
use faer::linalg::householder::{
    apply_block_householder_sequence_on_the_left_in_place_scratch,
    apply_block_householder_sequence_on_the_left_in_place_with_conj,
};
use faer::linalg::qr::no_pivoting::factor::{
    qr_in_place, qr_in_place_scratch, recommended_block_size,
};
use faer::{Conj, Mat, MatRef, Par};

/// Eigen-decomposition of a symmetric matrix (lower triangle read).
///
/// Input: `a` m by m. Output: m eigenvalues in ascending order and the m by
/// m orthonormal eigenvector matrix (column i belongs to eigenvalue i).
pub fn sym_eig(a: MatRef<'_, f64>, par: Par) -> Result<(Vec<f64>, Mat<f64>), SpectralError> {
    let m = a.nrows();
    let mut s = Diag::<f64>::zeros(m);
    let mut u = Mat::<f64>::zeros(m, m);
    let mut mem = MemBuffer::new(self_adjoint_evd_scratch::<f64>(
        m,
        ComputeEigenvectors::Yes,
        par,
        Default::default(),
    ));
    let r = self_adjoint_evd(
        a,
        s.as_mut(),
        Some(u.as_mut()),
        par,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .map_err(|e| SpectralError::NoConvergence(format!("dense symmetric eigensolver: {e:?}")));
    crate::simd::clear_upper_state();
    r?;
    let vals = (0..m).map(|i| s.column_vector()[i]).collect();
    Ok((vals, u))
}

/// Thin Householder QR of an n by b matrix (n ≥ b).
///
/// Output: Q n by b with orthonormal columns and R b by b upper triangular,
/// W = Q R.
pub fn thin_qr(w: MatRef<'_, f64>, par: Par) -> (Mat<f64>, Mat<f64>) {
    let (n, b) = (w.nrows(), w.ncols());
    let mut qr = w.to_owned();
    let bs = recommended_block_size::<f64>(n, b);
    let mut coeff = Mat::<f64>::zeros(bs, b);
    {
        let mut mem = MemBuffer::new(qr_in_place_scratch::<f64>(
            n,
            b,
            bs,
            par,
            Default::default(),
        ));
        qr_in_place(
            qr.as_mut(),
            coeff.as_mut(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        );
    }
    let mut r = Mat::<f64>::zeros(b, b);
    for j in 0..b {
        for i in 0..=j {
            r[(i, j)] = qr[(i, j)];
        }
    }
    // Householder basis: unit lower trapezoid
    for j in 0..b {
        for i in 0..j {
            qr[(i, j)] = 0.0;
        }
        qr[(j, j)] = 1.0;
    }
    let mut q = Mat::<f64>::zeros(n, b);
    for j in 0..b {
        q[(j, j)] = 1.0;
    }
    let mut mem = MemBuffer::new(
        apply_block_householder_sequence_on_the_left_in_place_scratch::<f64>(n, bs, b),
    );
    apply_block_householder_sequence_on_the_left_in_place_with_conj(
        qr.as_ref(),
        coeff.as_ref(),
        Conj::No,
        q.as_mut(),
        par,
        MemStack::new(&mut mem),
    );
    crate::simd::clear_upper_state();
    (q, r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qr_and_eig() {
        let w = Mat::<f64>::from_fn(50, 4, |i, j| {
            ((i * 7 + j * 13) % 11) as f64 - 5.0 + (i == j) as u8 as f64
        });
        let (q, r) = thin_qr(w.as_ref(), Par::Seq);
        let qtq = q.transpose() * &q;
        let back = &q * &r;
        for i in 0..4 {
            for j in 0..4 {
                assert!((qtq[(i, j)] - (i == j) as u8 as f64).abs() < 1e-13);
            }
        }
        assert!((&back - &w).norm_max() < 1e-12);
        let a = Mat::<f64>::from_fn(5, 5, |i, j| 1.0 / (1.0 + i as f64 + j as f64));
        let (vals, u) = sym_eig(a.as_ref(), Par::Seq).unwrap();
        for i in 1..5 {
            assert!(vals[i] >= vals[i - 1]);
        }
        let res =
            &a * &u - &u * Mat::<f64>::from_fn(5, 5, |i, j| if i == j { vals[i] } else { 0.0 });
        assert!(res.norm_max() < 1e-13);
    }
}
