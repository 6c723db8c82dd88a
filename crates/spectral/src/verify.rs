//! A-posteriori checks of computed eigenpairs: residuals, M-orthonormality
//! and Rayleigh quotients, on the active problem.

use faer::linalg::matmul::matmul;
use faer::prelude::ReborrowMut;
use faer::sparse::SparseColMat;
use faer::{Accum, Mat, MatMut, MatRef};

/// Measures of the quality of computed eigenpairs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Quality {
    /// Rayleigh quotients φᵀLφ / φᵀMφ of the pairs (the reported
    /// eigenvalues: their error is quadratic in the eigenvector error)
    pub rayleigh: Vec<f64>,
    /// per pair ‖Lφ − λMφ‖ / (|λ|‖Mφ‖ + ‖Lφ‖), the denominator floored at
    /// 1e-6·‖L‖₁‖φ‖ so that a numerically zero eigenvalue (whose Lφ is pure
    /// rounding noise) does not divide noise by noise
    pub residuals: Vec<f64>,
    /// per pair normwise backward error ‖Lφ − λMφ‖ / ((‖L‖₁ + |λ| max M)‖φ‖)
    /// (the reference implementation's measure)
    pub backward_errors: Vec<f64>,
    /// max |ΦᵀMΦ − I|
    pub orthonormality: f64,
}

/// Y = L X for the symmetric L given by its lower triangle.
///
/// Inputs: `lower` n by n lower-triangular CSC, `x` n by k (column-major).
/// Output n by k. Columns are split over `threads` scoped threads.
pub fn sym_spmm(lower: &SparseColMat<usize, f64>, x: MatRef<'_, f64>, threads: usize) -> Mat<f64> {
    let n = x.nrows();
    let k = x.ncols();
    let mut y = Mat::<f64>::zeros(n, k);
    let a = lower.as_ref();
    let cp = a.symbolic().col_ptr();
    let ri = a.symbolic().row_idx();
    let av = a.val();
    let kernel = |c: usize, yc: &mut [f64]| {
        let xc_owned;
        let xc: &[f64] = match x.col(c).try_as_col_major() {
            Some(col) => col.as_slice(),
            None => {
                xc_owned = (0..n).map(|i| x[(i, c)]).collect::<Vec<f64>>();
                &xc_owned
            }
        };
        for j in 0..n {
            let xj = xc[j];
            let mut acc = 0.0;
            for p in cp[j]..cp[j + 1] {
                let i = ri[p];
                let v = av[p];
                if i == j {
                    acc += v * xj;
                } else {
                    yc[i] += v * xj;
                    acc += v * xc[i];
                }
            }
            yc[j] += acc;
        }
    };
    let t = threads.max(1).min(k.max(1));
    let mut groups: Vec<(usize, MatMut<'_, f64>)> = Vec::with_capacity(t);
    let mut rest = y.as_mut();
    let mut start = 0;
    for g in 0..t {
        let w = k * (g + 1) / t - k * g / t;
        let (head, tail) = rest.split_at_col_mut(w);
        groups.push((start, head));
        start += w;
        rest = tail;
    }
    rayon::scope(|s| {
        for (c0, mut block) in groups {
            let kernel = &kernel;
            s.spawn(move |_| {
                for j in 0..block.ncols() {
                    let col = block
                        .rb_mut()
                        .col_mut(j)
                        .try_as_col_major_mut()
                        .expect("column-major");
                    kernel(c0 + j, col.as_slice_mut());
                }
            });
        }
    });
    y
}

/// ‖L‖₁ (max absolute column sum) of the symmetric matrix stored as its
/// lower triangle.
pub fn norm1_sym(lower: &SparseColMat<usize, f64>) -> f64 {
    let a = lower.as_ref();
    let n = a.ncols();
    let cp = a.symbolic().col_ptr();
    let ri = a.symbolic().row_idx();
    let av = a.val();
    let mut s = vec![0.0f64; n];
    for j in 0..n {
        for p in cp[j]..cp[j + 1] {
            let i = ri[p];
            s[j] += av[p].abs();
            if i != j {
                s[i] += av[p].abs();
            }
        }
    }
    s.into_iter().fold(0.0, f64::max)
}

/// Checks eigenpairs of L φ = λ M φ.
///
/// Inputs: `lower` n by n lower triangle of L, `mass` n masses, `phi` n by
/// k eigenvectors, `threads`. Output: Rayleigh quotients, residuals and
/// orthonormality error (see [`Quality`]).
pub fn check(
    lower: &SparseColMat<usize, f64>,
    mass: &[f64],
    phi: MatRef<'_, f64>,
    threads: usize,
) -> Quality {
    let n = phi.nrows();
    let k = phi.ncols();
    let par = crate::factor::par_of(threads);
    let lphi = sym_spmm(lower, phi, threads);
    let nl1 = norm1_sym(lower);
    let mmax = mass.iter().cloned().fold(0.0, f64::max);
    let mut q = Quality::default();
    for c in 0..k {
        let (mut ptlp, mut ptmp, mut nlp, mut nmp, mut np) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..n {
            let p = phi[(i, c)];
            let lp = lphi[(i, c)];
            let mp = mass[i] * p;
            ptlp += p * lp;
            ptmp += p * mp;
            nlp += lp * lp;
            nmp += mp * mp;
            np += p * p;
        }
        let lam = ptlp / ptmp;
        let mut r2 = 0.0;
        for i in 0..n {
            let r = lphi[(i, c)] - lam * mass[i] * phi[(i, c)];
            r2 += r * r;
        }
        let (r, nlp, nmp, np) = (r2.sqrt(), nlp.sqrt(), nmp.sqrt(), np.sqrt());
        let denom = (lam.abs() * nmp + nlp).max(1e-6 * nl1 * np);
        q.rayleigh.push(lam);
        q.residuals.push(r / denom);
        q.backward_errors.push(r / ((nl1 + lam.abs() * mmax) * np));
    }
    drop(lphi);
    let mphi = Mat::<f64>::from_fn(n, k, |i, c| mass[i] * phi[(i, c)]);
    let mut g = Mat::<f64>::zeros(k, k);
    matmul(
        g.as_mut(),
        Accum::Replace,
        phi.transpose(),
        mphi.as_ref(),
        1.0,
        par,
    );
    let mut e = 0.0f64;
    for j in 0..k {
        for i in 0..k {
            let d = g[(i, j)] - if i == j { 1.0 } else { 0.0 };
            e = e.max(d.abs());
        }
    }
    q.orthonormality = e;
    q
}
