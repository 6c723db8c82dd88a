//! A-posteriori checks of computed eigenpairs: residuals, M-orthonormality
//! and Rayleigh quotients, on the active problem.

use crate::simd::matmul;
use crate::trisolve::LANES;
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
    /// per pair componentwise backward error
    /// max_i |Lφ − λMφ|_i / (|L||φ| + |λ|M|φ|)_i (Arioli, Demmel and Duff
    /// 1989): the smallest ω such that (λ, φ) is an exact eigenpair of a
    /// pencil whose every entry (each cotangent weight, each vertex area)
    /// is within ω of the assembled one, relative to itself
    pub componentwise_backward_errors: Vec<f64>,
    /// max |ΦᵀMΦ − I|
    pub orthonormality: f64,
}

/// A pair passes when its residual is small relative to |λ|‖Mφ‖ + ‖Lφ‖,
/// or, where rounding alone prevents that, when it is exact for the
/// pencil with every entry perturbed by at most this much (relative).
///
/// On meshes with needle triangles (CAD exports) the lumped masses span
/// 12+ orders of magnitude; evaluating Lφ − λMφ in floating point then
/// leaves a residual of eps·‖|L||φ|‖, which relative to ‖Lφ‖ of a smooth
/// low mode is far above 1e-8 for every solver (the dense one included).
/// A componentwise backward error of 1e-12 is ~4500 units of rounding per
/// entry: far below the precision of the geometry the entries come from
/// (f64 cotangents of coordinates that are often f32 in the file).
pub const COMPONENTWISE_BACKWARD_TOLERANCE: f64 = 1e-12;
/// See [`COMPONENTWISE_BACKWARD_TOLERANCE`].
pub const RESIDUAL_TOLERANCE: f64 = 1e-8;

impl Quality {
    /// Whether pair `c` passes (see [`COMPONENTWISE_BACKWARD_TOLERANCE`]).
    pub fn pair_passes(&self, c: usize) -> bool {
        self.residuals[c] <= RESIDUAL_TOLERANCE
            || self.componentwise_backward_errors[c] <= COMPONENTWISE_BACKWARD_TOLERANCE
    }
}

/// Y = L X for the symmetric L given by its lower triangle.
///
/// Inputs: `lower` n by n lower-triangular CSC, `x` n by k (column-major).
/// Output n by k. The columns are taken [`LANES`] at a time, interleaved
/// row by row, so that L is read once per group and every entry updates
/// eight contiguous values (as in [`crate::trisolve`]; one column at a time
/// this product was 6% of a working-resolution solve). Groups are split over
/// `threads` scoped threads.
pub fn sym_spmm(lower: &SparseColMat<usize, f64>, x: MatRef<'_, f64>, threads: usize) -> Mat<f64> {
    let n = x.nrows();
    let k = x.ncols();
    let mut y = Mat::<f64>::zeros(n, k);
    let a = lower.as_ref();
    let (cp, ri, av) = (a.symbolic().col_ptr(), a.symbolic().row_idx(), a.val());
    let ngroups = k.div_ceil(LANES);
    let t = threads.max(1).min(ngroups.max(1));
    let mut parts: Vec<(usize, MatMut<'_, f64>)> = Vec::with_capacity(t);
    let mut rest = y.as_mut();
    let mut start = 0;
    for g in 0..t {
        let w = (ngroups * (g + 1) / t - ngroups * g / t) * LANES;
        let w = w.min(k - start);
        let (head, tail) = rest.split_at_col_mut(w);
        parts.push((start, head));
        start += w;
        rest = tail;
    }
    let run = |c0: usize, mut part: MatMut<'_, f64>| {
        let mut xr = vec![[0.0f64; LANES]; n];
        let mut yr = vec![[0.0f64; LANES]; n];
        let mut g0 = 0;
        while g0 < part.ncols() {
            let w = LANES.min(part.ncols() - g0);
            let xg = x.subcols(c0 + g0, w);
            spmm_lanes(
                cp,
                ri,
                av,
                xg,
                part.rb_mut().subcols_mut(g0, w),
                &mut xr,
                &mut yr,
            );
            g0 += w;
        }
    };
    if t == 1 {
        for (c0, part) in parts {
            run(c0, part);
        }
    } else {
        rayon::scope(|s| {
            for (c0, part) in parts {
                let run = &run;
                s.spawn(move |_| run(c0, part));
            }
        });
    }
    y
}

/// Y = L X for at most [`LANES`] columns, through interleaved scratch rows.
fn spmm_lanes(
    cp: &[usize],
    ri: &[usize],
    av: &[f64],
    x: MatRef<'_, f64>,
    y: MatMut<'_, f64>,
    xr: &mut [[f64; LANES]],
    yr: &mut [[f64; LANES]],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { spmm_lanes_avx2(cp, ri, av, x, y, xr, yr) };
            return;
        }
    }
    spmm_lanes_generic(cp, ri, av, x, y, xr, yr);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn spmm_lanes_avx2(
    cp: &[usize],
    ri: &[usize],
    av: &[f64],
    x: MatRef<'_, f64>,
    y: MatMut<'_, f64>,
    xr: &mut [[f64; LANES]],
    yr: &mut [[f64; LANES]],
) {
    spmm_lanes_generic(cp, ri, av, x, y, xr, yr);
}

#[inline(always)]
fn spmm_lanes_generic(
    cp: &[usize],
    ri: &[usize],
    av: &[f64],
    x: MatRef<'_, f64>,
    mut y: MatMut<'_, f64>,
    xr: &mut [[f64; LANES]],
    yr: &mut [[f64; LANES]],
) {
    let n = x.nrows();
    let w = x.ncols();
    for i in 0..n {
        xr[i] = [0.0; LANES];
        yr[i] = [0.0; LANES];
        for c in 0..w {
            xr[i][c] = x[(i, c)];
        }
    }
    for j in 0..n {
        let xj = xr[j];
        let mut acc = [0.0f64; LANES];
        for p in cp[j]..cp[j + 1] {
            let i = ri[p];
            let v = av[p];
            if i == j {
                for c in 0..LANES {
                    acc[c] += v * xj[c];
                }
            } else {
                let xi = xr[i];
                let yi = &mut yr[i];
                for c in 0..LANES {
                    yi[c] += v * xj[c];
                    acc[c] += v * xi[c];
                }
            }
        }
        let yj = &mut yr[j];
        for c in 0..LANES {
            yj[c] += acc[c];
        }
    }
    for i in 0..n {
        for c in 0..w {
            y[(i, c)] = yr[i][c];
        }
    }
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
    // |L| |φ|: the scale of the rounding in each row of Lφ
    let abs_lower = {
        let mut a = lower.clone();
        for v in a.val_mut() {
            *v = v.abs();
        }
        a
    };
    let abs_phi = Mat::<f64>::from_fn(n, k, |i, c| phi[(i, c)].abs());
    let alphi = sym_spmm(&abs_lower, abs_phi.as_ref(), threads);
    drop(abs_phi);
    drop(abs_lower);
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
        let mut omega = 0.0f64;
        for i in 0..n {
            let r = lphi[(i, c)] - lam * mass[i] * phi[(i, c)];
            r2 += r * r;
            if r != 0.0 {
                let scale = alphi[(i, c)] + lam.abs() * mass[i] * phi[(i, c)].abs();
                omega = omega.max(if scale > 0.0 {
                    r.abs() / scale
                } else {
                    f64::INFINITY
                });
            }
        }
        q.componentwise_backward_errors.push(omega);
        let (r, nlp, nmp, np) = (r2.sqrt(), nlp.sqrt(), nmp.sqrt(), np.sqrt());
        let denom = (lam.abs() * nmp + nlp).max(1e-6 * nl1 * np);
        q.rayleigh.push(lam);
        q.residuals.push(r / denom);
        q.backward_errors.push(r / ((nl1 + lam.abs() * mmax) * np));
    }
    drop(lphi);
    drop(alphi);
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
