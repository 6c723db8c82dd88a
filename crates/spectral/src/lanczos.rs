//! Block Krylov–Schur (thick-restart block Lanczos) for the largest-magnitude
//! eigenvalues of a symmetric operator S (here the shift-invert operator
//! M^{1/2} (L − σM)^{-1} M^{1/2}, whose largest eigenvalues θ are the
//! smallest λ = σ + 1/θ of the pencil).
//!
//! Everything that touches the n-length basis is a matrix–matrix product
//! (BLAS-3 shape):
//! * expansion: W = S V_j for a block of b columns (one multi-RHS solve);
//! * full re-orthogonalization by block classical Gram–Schmidt, twice
//!   ("twice is enough"): C = Vᵀ W, W −= V C, with faer's matmul;
//! * the new block is orthonormalized by a thin Householder QR (n by b);
//! * the projected matrix H = Vᵀ S V (dense, symmetric) is assembled from
//!   the Gram–Schmidt coefficients, and its eigen-decomposition gives the
//!   Ritz pairs;
//! * a restart keeps the best p Ritz vectors, V ← V Y_p (one product,
//!   applied in row chunks so that no second n by m array is needed), plus
//!   the residual block, so the Krylov relation S V = V H + V₊ E stays exact.
//!
//! Start vectors come from a fixed-seed generator, so results are bitwise
//! reproducible for a fixed thread count.

use crate::dense::{sym_eig, thin_qr};
use crate::error::SpectralError;
use crate::rng::SplitMix64;
use crate::simd::matmul;
use faer::prelude::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, MatMut, MatRef, Par};

/// Rows per chunk of the restart product (bounds its scratch).
const RESTART_CHUNK: usize = 4096;

/// Parameters of [`block_krylov_schur`].
#[derive(Clone, Copy, Debug)]
pub struct KrylovOptions {
    /// number of wanted (largest) eigenpairs
    pub nev: usize,
    /// block size b
    pub block: usize,
    /// maximum basis size before a restart (≥ nev + 2b)
    pub max_basis: usize,
    /// convergence: Ritz residual ‖S y − θ y‖ ≤ tol · |θ|
    pub tol: f64,
    /// maximum number of restarts
    pub max_restarts: usize,
    /// seed of the start block
    pub seed: u64,
    /// parallelism of the dense products
    pub par: Par,
}

/// Output of [`block_krylov_schur`].
#[derive(Clone, Debug)]
pub struct KrylovResult {
    /// converged Ritz values in descending order (at least `nev` when
    /// `converged`)
    pub theta: Vec<f64>,
    /// n by theta.len() orthonormal Ritz vectors
    pub vectors: Mat<f64>,
    /// Ritz residual estimates ‖S y − θ y‖ of the returned pairs
    pub residuals: Vec<f64>,
    /// restarts performed
    pub restarts: usize,
    /// operator applications, counted in columns (= single-RHS solves)
    pub applications: usize,
    /// whether `nev` pairs converged
    pub converged: bool,
    /// seconds spent in operator applications (the sparse solves)
    pub op_s: f64,
    /// seconds in block Gram–Schmidt against the basis
    pub orth_s: f64,
    /// seconds in block QR (incl. re-projections of ill-conditioned blocks)
    pub qr_s: f64,
    /// number of blocks that needed a re-projection after QR
    pub reprojections: usize,
    /// seconds in Rayleigh–Ritz (dense eigen-decompositions)
    pub rr_s: f64,
    /// seconds in restarts and forming Ritz vectors
    pub restart_s: f64,
}

/// W −= B (Bᵀ W); if `acc` is given, adds Bᵀ W to it.
///
/// The coefficients are formed transposed, Cᵀ = Wᵀ B (b by kd): faer's
/// product then streams B in its own column-major layout instead of packing
/// Bᵀ on every call, which made Bᵀ W 2.4 times slower than Wᵀ B at
/// n = 4,000, kd = 224, b = 8 (1.45 against 0.60 ms; the packing was 12%
/// of a whole working-resolution solve).
///
/// With a parallel `par` the rows are split into one slab per thread, each
/// a sequential product run as a rayon task (partial Wᵀ B summed in a fixed
/// order, then the update on disjoint rows). On this thin shape (b
/// columns) faer's own parallel matmul was slower than one thread.
fn project_out(
    mut w: MatMut<'_, f64>,
    basis: MatRef<'_, f64>,
    acc: Option<MatMut<'_, f64>>,
    par: Par,
) {
    let kd = basis.ncols();
    if kd == 0 {
        return;
    }
    let n = w.nrows();
    let b = w.ncols();
    let threads = par.degree().max(1);
    // ct = Cᵀ = Wᵀ B
    let mut ct = Mat::<f64>::zeros(b, kd);
    if threads == 1 || n < crate::factor::PARALLEL_MIN_UNKNOWNS {
        matmul(
            ct.as_mut(),
            Accum::Replace,
            w.rb().transpose(),
            basis,
            1.0,
            Par::Seq,
        );
        matmul(
            w.rb_mut(),
            Accum::Add,
            basis,
            ct.transpose(),
            -1.0,
            Par::Seq,
        );
    } else {
        let bounds: Vec<usize> = (0..=threads).map(|i| n * i / threads).collect();
        let wr = w.rb();
        let mut partials: Vec<Mat<f64>> = (0..threads).map(|_| Mat::<f64>::zeros(b, kd)).collect();
        rayon::scope(|sc| {
            for (t, pt) in partials.iter_mut().enumerate() {
                let (r0, r1) = (bounds[t], bounds[t + 1]);
                sc.spawn(move |_| {
                    matmul(
                        pt.as_mut(),
                        Accum::Replace,
                        wr.subrows(r0, r1 - r0).transpose(),
                        basis.subrows(r0, r1 - r0),
                        1.0,
                        Par::Seq,
                    );
                });
            }
        });
        // fixed summation order: deterministic for a given thread count
        for pt in &partials {
            for i in 0..kd {
                for j in 0..b {
                    ct[(j, i)] += pt[(j, i)];
                }
            }
        }
        let mut parts = Vec::with_capacity(threads);
        let mut rest = w.rb_mut();
        for t in 0..threads {
            let (head, tail) = rest.split_at_row_mut(bounds[t + 1] - bounds[t]);
            parts.push((bounds[t], head));
            rest = tail;
        }
        let cr = ct.transpose();
        rayon::scope(|sc| {
            for (r0, mut part) in parts {
                sc.spawn(move |_| {
                    let rows = part.nrows();
                    matmul(
                        part.rb_mut(),
                        Accum::Add,
                        basis.subrows(r0, rows),
                        cr,
                        -1.0,
                        Par::Seq,
                    );
                });
            }
        });
    }
    if let Some(mut acc) = acc {
        for j in 0..b {
            for i in 0..kd {
                acc[(i, j)] += ct[(j, i)];
            }
        }
    }
}

/// Euclidean norm of a column by a plain sum of squares. The columns here
/// are (near) unit vectors, so the overflow-safe scaling of faer's
/// `norm_l2` is not needed, and it cost 14% of a working-resolution solve
/// (two norms per column and block).
fn col_norm(x: faer::ColRef<'_, f64>) -> f64 {
    let mut acc = [0.0f64; 4];
    let n = x.nrows();
    let mut i = 0;
    while i + 4 <= n {
        for (l, a) in acc.iter_mut().enumerate() {
            let v = x[i + l];
            *a += v * v;
        }
        i += 4;
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    while i < n {
        s += x[i] * x[i];
        i += 1;
    }
    s.sqrt()
}

fn fill_random(mut w: MatMut<'_, f64>, rng: &mut SplitMix64) {
    for j in 0..w.ncols() {
        for i in 0..w.nrows() {
            w[(i, j)] = rng.uniform_pm1();
        }
    }
}

/// One Cholesky-QR step: G = WᵀW = RᵀR, Q = W R⁻¹. `None` when G is not
/// numerically positive definite or R is too ill-conditioned (cond > 1e5,
/// beyond which Q would lose orthogonality) so that the caller falls back
/// to Householder QR.
fn chol_qr(w: MatRef<'_, f64>, par: Par) -> Option<(Mat<f64>, Mat<f64>)> {
    let b = w.ncols();
    let mut g = Mat::<f64>::zeros(b, b);
    matmul(g.as_mut(), Accum::Replace, w.transpose(), w, 1.0, par);
    // upper Cholesky factor R with G = RᵀR
    let mut r = Mat::<f64>::zeros(b, b);
    for j in 0..b {
        let mut d = g[(j, j)];
        for k in 0..j {
            d -= r[(k, j)] * r[(k, j)];
        }
        if !(d > 0.0) || !d.is_finite() {
            return None;
        }
        let rjj = d.sqrt();
        r[(j, j)] = rjj;
        for i in j + 1..b {
            let mut s = g[(j, i)];
            for k in 0..j {
                s -= r[(k, j)] * r[(k, i)];
            }
            r[(j, i)] = s / rjj;
        }
    }
    let dmax = (0..b).map(|i| r[(i, i)]).fold(0.0, f64::max);
    let dmin = (0..b).map(|i| r[(i, i)]).fold(f64::INFINITY, f64::min);
    if !(dmin > 1e-5 * dmax) {
        return None;
    }
    // R⁻¹ (upper triangular) by back substitution
    let mut ri = Mat::<f64>::zeros(b, b);
    for j in 0..b {
        ri[(j, j)] = 1.0 / r[(j, j)];
        for i in (0..j).rev() {
            let mut s = 0.0;
            for k in i + 1..=j {
                s += r[(i, k)] * ri[(k, j)];
            }
            ri[(i, j)] = -s / r[(i, i)];
        }
    }
    let mut q = Mat::<f64>::zeros(w.nrows(), b);
    matmul(q.as_mut(), Accum::Replace, w, ri.as_ref(), 1.0, par);
    Some((q, r))
}

/// Orthonormalizes a block that is already (twice) projected against
/// `basis` and `locked`: W = Q R with Q orthonormal and orthogonal to both.
/// Directions that W does not really have (rank deficiency, e.g. an
/// invariant subspace was found) are replaced by fresh random directions,
/// with a zero row in R so that the Krylov relation stays exact.
fn orthonormalize(
    w: MatRef<'_, f64>,
    basis: MatRef<'_, f64>,
    locked: Option<MatRef<'_, f64>>,
    rng: &mut SplitMix64,
    par: Par,
    reproj: &mut usize,
) -> (Mat<f64>, Mat<f64>) {
    let b = w.ncols();
    // fast path: Cholesky-QR twice (two n-by-b products each), accurate to
    // rounding when W is well conditioned
    // the n-by-b products here are too thin for fork-join parallelism
    if let Some((q1, r1)) = chol_qr(w, Par::Seq) {
        if let Some((q2, r2)) = chol_qr(q1.as_ref(), Par::Seq) {
            let mut rr = Mat::<f64>::zeros(b, b);
            matmul(
                rr.as_mut(),
                Accum::Replace,
                r2.as_ref(),
                r1.as_ref(),
                1.0,
                par,
            );
            return (q2, rr);
        }
    }
    let (mut q, mut r) = thin_qr(w, Par::Seq);
    let diag: Vec<f64> = (0..b).map(|i| r[(i, i)].abs()).collect();
    let rmax = diag.iter().cloned().fold(0.0, f64::max);
    let rmin = diag.iter().cloned().fold(f64::INFINITY, f64::min);
    // Q = W R⁻¹ inherits W's loss of orthogonality times cond(R): re-project
    // when R is not well conditioned
    if rmax > 0.0 && rmin > 1e-3 * rmax {
        return (q, r);
    }
    *reproj += 1;
    for _ in 0..2 {
        if let Some(x) = locked {
            project_out(q.as_mut(), x, None, par);
        }
        project_out(q.as_mut(), basis, None, par);
    }
    for j in 0..b {
        let nrm = col_norm(q.col(j));
        if nrm < 0.5 || rmax == 0.0 {
            fill_random(q.as_mut().subcols_mut(j, 1), rng);
            for _ in 0..2 {
                if let Some(x) = locked {
                    project_out(q.as_mut().subcols_mut(j, 1), x, None, par);
                }
                project_out(q.as_mut().subcols_mut(j, 1), basis, None, par);
            }
            for c in 0..b {
                r[(j, c)] = 0.0;
            }
        }
    }
    let (q2, r2) = thin_qr(q.as_ref(), Par::Seq);
    let mut rr = Mat::<f64>::zeros(b, b);
    matmul(
        rr.as_mut(),
        Accum::Replace,
        r2.as_ref(),
        r.as_ref(),
        1.0,
        par,
    );
    (q2, rr)
}

/// Rayleigh–Ritz on the active block H[lo..m, lo..m] (columns before `lo`
/// are locked) with residual coupling rows H[m..m+b, lo..m]: eigenvalues
/// (ascending), eigenvectors, the wanted order (largest |θ| first), residual
/// norms and the number of leading converged pairs.
#[allow(clippy::type_complexity)]
fn ritz(
    h: MatRef<'_, f64>,
    lo: usize,
    m: usize,
    b: usize,
    tol: f64,
    par: Par,
) -> Result<(Vec<f64>, Mat<f64>, Vec<usize>, Vec<f64>, usize), SpectralError> {
    let ma = m - lo;
    let t = h.submatrix(lo, lo, ma, ma).to_owned();
    let (vals, y) = sym_eig(t.as_ref(), par)?;
    // wanted: largest |θ| (largest θ for a definite operator; both ends
    // of the spectrum of an indefinite one, i.e. the λ nearest σ)
    let mut order: Vec<usize> = (0..ma).collect();
    order.sort_by(|&a, &c| vals[c].abs().total_cmp(&vals[a].abs()).then(c.cmp(&a)));
    let e = h.submatrix(m, lo, b, ma);
    let mut ey = Mat::<f64>::zeros(b, ma);
    matmul(ey.as_mut(), Accum::Replace, e, y.as_ref(), 1.0, par);
    let res: Vec<f64> = (0..ma).map(|i| ey.col(i).norm_l2()).collect();
    let mut nconv = 0;
    for &i in &order {
        if res[i] <= tol * vals[i].abs() {
            nconv += 1;
        } else {
            break;
        }
    }
    Ok((vals, y, order, res, nconv))
}

/// Largest eigenpairs of a symmetric operator by block Krylov–Schur.
///
/// Inputs: `n` dimension; `op(x, y)` computes y = S x for an n by b block;
/// `locked` an optional n by l orthonormal basis the search is kept
/// orthogonal to (deflation of already found eigenvectors); options.
/// Output: the converged Ritz pairs (descending θ) and counters.
pub fn block_krylov_schur(
    n: usize,
    op: &mut dyn FnMut(MatRef<'_, f64>, MatMut<'_, f64>),
    locked: Option<MatRef<'_, f64>>,
    opts: &KrylovOptions,
) -> Result<KrylovResult, SpectralError> {
    let b = opts.block.max(1);
    let nlocked = locked.map_or(0, |x| x.ncols());
    let room = n.saturating_sub(nlocked);
    let mmax = opts.max_basis.min(room.saturating_sub(b));
    if opts.nev == 0 || opts.nev + 2 * b > mmax + b || mmax < 2 * b {
        return Err(SpectralError::InvalidOption(format!(
            "Krylov basis too small: nev {} block {} basis {} (n {n}, locked {nlocked})",
            opts.nev, b, mmax
        )));
    }
    let par = opts.par;
    let cap = mmax + b;
    let mut v = Mat::<f64>::zeros(n, cap);
    let mut h = Mat::<f64>::zeros(cap, cap);
    let mut rng = SplitMix64::new(opts.seed);
    let mut op_s = 0.0;
    let (mut orth_s, mut qr_s, mut rr_s, mut restart_s) = (0.0, 0.0, 0.0, 0.0);
    let mut reprojections = 0usize;

    // start block
    {
        let mut w = Mat::<f64>::zeros(n, b);
        fill_random(w.as_mut(), &mut rng);
        for _ in 0..2 {
            if let Some(x) = locked {
                project_out(w.as_mut(), x, None, par);
            }
        }
        let empty = Mat::<f64>::zeros(n, 0);
        let (q, _) = orthonormalize(
            w.as_ref(),
            empty.as_ref(),
            locked,
            &mut rng,
            par,
            &mut reprojections,
        );
        v.as_mut().subcols_mut(0, b).copy_from(&q);
    }
    let mut cur = 0usize;
    let mut full_next = true;
    // locked (converged) Ritz pairs occupy V[:, 0..nlock]; they take part in
    // the orthogonalization but no longer in Rayleigh–Ritz or restarts
    let mut nlock = 0usize;
    let mut locked_theta: Vec<f64> = Vec::new();
    let mut locked_res: Vec<f64> = Vec::new();
    let mut restarts = 0usize;
    let mut applications = 0usize;
    let mut w = Mat::<f64>::zeros(n, b);
    // row chunk of the restart product V ← V Y (allocated once: zeroing it
    // on every restart was a visible part of a working-resolution solve)
    let mut restart_tmp = Mat::<f64>::zeros(RESTART_CHUNK.min(n), mmax);
    loop {
        let mut early = false;
        let mut blocks_since_check = 0usize;
        while cur + b <= mmax && !early {
            let kdim = cur + b;
            let t = std::time::Instant::now();
            op(v.as_ref().subcols(cur, b), w.as_mut());
            op_s += t.elapsed().as_secs_f64();
            applications += b;
            let t = std::time::Instant::now();
            let mut c = Mat::<f64>::zeros(kdim, b);
            // Pass 1, the block Lanczos recurrence: in exact arithmetic S V_j
            // only couples to V_{j-1} and V_j, except right after a (re)start
            // where it couples to every kept Ritz vector.
            let lo = if full_next { 0 } else { cur.saturating_sub(b) };
            full_next = false;
            if let Some(x) = locked {
                project_out(w.as_mut(), x, None, par);
            }
            project_out(
                w.as_mut(),
                v.as_ref().subcols(lo, kdim - lo),
                Some(c.as_mut().subrows_mut(lo, kdim - lo)),
                par,
            );
            // Pass 2 (and more while it removes a large part): full
            // re-orthogonalization against the whole basis, which removes
            // the rounding-induced loss of orthogonality.
            for _ in 0..3 {
                let before: Vec<f64> = (0..b).map(|j| col_norm(w.col(j))).collect();
                if let Some(x) = locked {
                    project_out(w.as_mut(), x, None, par);
                }
                project_out(
                    w.as_mut(),
                    v.as_ref().subcols(0, kdim),
                    Some(c.as_mut()),
                    par,
                );
                let again = (0..b).any(|j| col_norm(w.col(j)) < 0.5 * before[j]);
                if !again {
                    break;
                }
            }
            for j in 0..b {
                for i in 0..cur {
                    h[(i, cur + j)] = c[(i, j)];
                    h[(cur + j, i)] = c[(i, j)];
                }
                for i in 0..b {
                    h[(cur + i, cur + j)] = 0.5 * (c[(cur + i, j)] + c[(cur + j, i)]);
                }
            }
            orth_s += t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let (q, r) = orthonormalize(
                w.as_ref(),
                v.as_ref().subcols(0, kdim),
                locked,
                &mut rng,
                par,
                &mut reprojections,
            );
            qr_s += t.elapsed().as_secs_f64();
            v.as_mut().subcols_mut(kdim, b).copy_from(&q);
            for i in 0..b {
                for j in 0..b {
                    h[(kdim + i, cur + j)] = r[(i, j)];
                    h[(cur + j, kdim + i)] = r[(i, j)];
                }
            }
            cur = kdim;
            // Convergence tends to arrive in the middle of a cycle: check
            // every few blocks once the basis can hold the wanted pairs, as
            // often as one Rayleigh–Ritz (≈ 9 m³ flops) costs about a third
            // of the orthogonalization (≈ 8 n m b flops per block) of the
            // blocks it may save. A flop model, not timings, so that the
            // schedule (and the result) is deterministic.
            blocks_since_check += 1;
            let every = ((27.0 * (cur * cur) as f64) / (8.0 * n as f64 * b as f64))
                .ceil()
                .max(2.0) as usize;
            if restarts > 0
                && cur + b <= mmax
                && cur >= opts.nev + 2 * b
                && blocks_since_check >= every
            {
                blocks_since_check = 0;
                let t_rr = std::time::Instant::now();
                let (.., nconv) = ritz(h.as_ref(), nlock, cur, b, opts.tol, par)?;
                rr_s += t_rr.elapsed().as_secs_f64();
                early = nlock + nconv >= opts.nev;
            }
        }
        let m = cur;
        // Rayleigh–Ritz on the projected matrix (active part)
        let t_rr = std::time::Instant::now();
        let ma = m - nlock;
        let (vals, y, order, res, nconv_a) = ritz(h.as_ref(), nlock, m, b, opts.tol, par)?;
        let e = h.as_ref().submatrix(m, nlock, b, ma);
        rr_s += t_rr.elapsed().as_secs_f64();
        let t_rs = std::time::Instant::now();
        let nconv = nlock + nconv_a;
        let done = nconv >= opts.nev;
        if done || restarts >= opts.max_restarts {
            let nout_a = if done {
                nconv_a
            } else {
                nconv_a.min(opts.nev.saturating_sub(nlock))
            };
            let sel: Vec<usize> = order[..nout_a].to_vec();
            let ysel = Mat::<f64>::from_fn(ma, nout_a, |i, j| y[(i, sel[j])]);
            let mut vec = Mat::<f64>::zeros(n, nlock + nout_a);
            vec.as_mut()
                .subcols_mut(0, nlock)
                .copy_from(v.as_ref().subcols(0, nlock));
            matmul(
                vec.as_mut().subcols_mut(nlock, nout_a),
                Accum::Replace,
                v.as_ref().subcols(nlock, ma),
                ysel.as_ref(),
                1.0,
                par,
            );
            let mut theta = locked_theta.clone();
            theta.extend(sel.iter().map(|&i| vals[i]));
            let mut resid = locked_res.clone();
            resid.extend(sel.iter().map(|&i| res[i]));
            // largest |θ| first over locked and active pairs
            let mut idx: Vec<usize> = (0..theta.len()).collect();
            idx.sort_by(|&a, &c| theta[c].abs().total_cmp(&theta[a].abs()).then(a.cmp(&c)));
            let vectors = Mat::<f64>::from_fn(n, idx.len(), |r, c| vec[(r, idx[c])]);
            return Ok(KrylovResult {
                theta: idx.iter().map(|&i| theta[i]).collect(),
                vectors,
                residuals: idx.iter().map(|&i| resid[i]).collect(),
                restarts,
                applications,
                converged: done,
                op_s,
                orth_s,
                qr_s,
                reprojections,
                rr_s,
                restart_s: restart_s + t_rs.elapsed().as_secs_f64(),
            });
        }
        // thick restart: keep p Ritz vectors in all (locked included): the
        // wanted pairs plus up to half the remaining room for the converged
        // ones (ARPACK's heuristic); the rest of the basis is rebuilt in the
        // next cycle. The active converged ones become locked.
        let p = (opts.nev + nconv.min((m - opts.nev) / 2))
            .min(m - b)
            .max(nlock + nconv_a + 1);
        let pa = p - nlock;
        let sel: Vec<usize> = order[..pa].to_vec();
        let yp = Mat::<f64>::from_fn(ma, pa, |i, j| y[(i, sel[j])]);
        let mut r0 = 0;
        while r0 < n {
            let rows = RESTART_CHUNK.min(n - r0);
            let mut tv = restart_tmp.as_mut().submatrix_mut(0, 0, rows, pa);
            matmul(
                tv.rb_mut(),
                Accum::Replace,
                v.as_ref().submatrix(r0, nlock, rows, ma),
                yp.as_ref(),
                1.0,
                par,
            );
            v.as_mut()
                .submatrix_mut(r0, nlock, rows, pa)
                .copy_from(tv.rb());
            r0 += rows;
        }
        let resid_block = v.as_ref().subcols(m, b).to_owned();
        v.as_mut().subcols_mut(p, b).copy_from(&resid_block);
        let mut eyp = Mat::<f64>::zeros(b, pa);
        matmul(eyp.as_mut(), Accum::Replace, e, yp.as_ref(), 1.0, par);
        h.fill(0.0);
        for (j, &i) in sel.iter().enumerate() {
            h[(nlock + j, nlock + j)] = vals[i];
        }
        // lock the pairs converged far below the tolerance (100×): their
        // coupling to the residual block is dropped. Locking at the
        // tolerance itself froze pairs whose pencil residual (which
        // amplifies the high-frequency part of the Ritz residual by up to
        // λ_max/λ) was still 6.6e-8 on the elephant; unlocked pairs keep
        // improving in later cycles.
        let nlock_a = sel
            .iter()
            .take_while(|&&i| res[i] <= 1e-2 * opts.tol * vals[i].abs())
            .count()
            .min(nconv_a);
        for &i in &sel[..nlock_a] {
            locked_theta.push(vals[i]);
            locked_res.push(res[i]);
        }
        for i in 0..b {
            for j in nlock_a..pa {
                h[(p + i, nlock + j)] = eyp[(i, j)];
                h[(nlock + j, p + i)] = eyp[(i, j)];
            }
        }
        nlock += nlock_a;
        cur = p;
        full_next = true;
        restarts += 1;
        restart_s += t_rs.elapsed().as_secs_f64();
    }
}
