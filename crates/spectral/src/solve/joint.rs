//! One problem solved as a whole: dense below a few hundred unknowns,
//! shift-invert block Krylov–Schur otherwise, then the inertia check (and
//! the recovery of missing pairs) and the refinement of residuals.

use std::time::Instant;

use faer::{Mat, MatMut, MatRef};

use super::common::{
    apply_shift_invert, auto_block, dense_shift_invert, pick_tau, rayleigh_ritz, sigma_for,
    signed_and_padded, Found,
};
use super::options::{EigenCount, EigenOptions, Eigenbasis, Method, Shift, SolveReport};
use super::slicing::solve_sliced;
use crate::error::SpectralError;
use crate::factor::{par_of, Pencil};
use crate::inertia::count_below;
use crate::lanczos::{block_krylov_schur, KrylovOptions};
use crate::laplacian::LaplaceBeltrami;
use crate::verify::check;

/// The joint solve of `lb`'s active problem (`lower`, `diag`, `m`: its
/// lower-triangular L, the positions of its diagonal, its lumped M), with
/// `opts` whose thread count is already fitted to the idle cores
/// ([`super::solve_eigen`]); `t_total` starts the report's total time.
pub(crate) fn solve_joint(
    lb: &LaplaceBeltrami,
    lower: faer::sparse::SparseColMat<usize, f64>,
    diag: Vec<usize>,
    mut m: Vec<f64>,
    opts: &EigenOptions,
    t_total: Instant,
) -> Result<(Eigenbasis, SolveReport), SpectralError> {
    let n = m.len();
    let threads = opts.threads;
    let par = par_of(threads);
    // Scale-free: the pencil is solved with M rescaled to unit total area
    // (cotangent weights are dimensionless, so L needs nothing). Eigenvalues
    // scale as 1/area and eigenvectors as 1/√area; both are mapped back at
    // the end. Without this the Krylov run saw θ = 1/(λ − σ) of order the
    // mesh's area, and meshes a few millimetres across (area 1e-6) stopped
    // converging (35 of 208 pairs after 200 restarts).
    let area_scale = {
        let a: f64 = m.iter().sum();
        if a > 0.0 && a.is_finite() {
            a
        } else {
            1.0
        }
    };
    for x in m.iter_mut() {
        *x /= area_scale;
    }
    let mut rep = SolveReport {
        n,
        n_vertices: lb.n_vertices(),
        threads,
        assembly_s: lb.report.assembly_s,
        clamped_cotangents: lb.report.clamped_cotangents,
        degenerate_faces: lb.report.degenerate_faces,
        ..Default::default()
    };
    let t = Instant::now();
    let shift = match opts.shift {
        Shift::Fixed(s) => Shift::Fixed(s * area_scale),
        other => other,
    };
    let sigma = sigma_for(shift, &lower, &diag, &m)?;
    rep.sigma = sigma / area_scale;
    let pencil = Pencil::new(lower, diag, m)?;
    rep.factor_nnz = pencil.factor_nnz();
    rep.supernodal_solve = pencil.llt_supernodal();

    // how many pairs
    let k = match opts.count {
        EigenCount::Fixed(k) => k,
        EigenCount::Adaptive { t_min, tol, k_max } => {
            if !(t_min > 0.0 && tol > 0.0 && tol < 1.0) {
                return Err(SpectralError::InvalidOption(format!(
                    "adaptive count needs t_min > 0 and 0 < tol < 1 (t_min {t_min}, tol {tol})"
                )));
            }
            // in the unit-area units of the pencil
            let cut = -tol.ln() / t_min * area_scale;
            let c = count_below(&pencil, cut, par).ok_or_else(|| {
                SpectralError::Factorization("inertia at the adaptive cut failed".into())
            })?;
            rep.truncated_by_k_max = c.negative > k_max;
            c.negative.clamp(1, k_max.max(1))
        }
    };
    if k == 0 {
        return Err(SpectralError::InvalidOption("k must be at least 1".into()));
    }
    if k > n {
        return Err(SpectralError::TooManyEigenpairs { k, n });
    }
    let block = if opts.block > 0 {
        opts.block
    } else {
        auto_block(k)
    };
    let guard = if opts.guard > 0 {
        opts.guard
    } else {
        block.max(8)
    };
    let nev = k + guard;
    // 1.625·nev (344 at k = 200): measured 10–15% faster than 2·nev at 10k
    // and 42k vertices and equal at 28k and 100k (fewer Gram–Schmidt flops
    // per restart outweigh the extra restarts).
    let mut max_basis = if opts.max_basis > 0 {
        opts.max_basis
    } else {
        (nev + 5 * nev / 8).max(nev + 4 * block)
    };
    max_basis = max_basis.div_ceil(block) * block;
    let use_dense = match opts.method {
        Method::Dense => true,
        Method::Krylov => false,
        Method::Auto => n <= 400 || max_basis + 2 * block > n,
    };
    let sqrt_m: Vec<f64> = pencil.mass.iter().map(|x| x.sqrt()).collect();

    let mut found: Found;
    // The single shift's factor, kept for the refinement below.
    let mut factor = None;
    if use_dense {
        rep.method = "dense";
        // every pair, from the shift-inverted matrix (see
        // `dense_shift_invert`: the plain M^{-½} L M^{-½} loses the low
        // pairs on CAD meshes); the factor stays for the refinement below
        let chol = pencil.cholesky(sigma, par)?;
        rep.factor_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let all = dense_shift_invert(&chol, &sqrt_m, threads)?;
        let c = (k + guard).min(n);
        found = Found {
            lambda: all.lambda[..c].to_vec(),
            y: all.y.as_ref().subcols(0, c).to_owned(),
        };
        rep.solves += n;
        rep.solve_s = t.elapsed().as_secs_f64();
        factor = Some(chol);
    } else if let Some(f) = {
        let slices = match opts.slices {
            // Automatic is one shift. Interior slices stalled: their
            // shift-invert operator is indefinite and the slice's edge
            // eigenvalues have |θ| equal to those just outside it, so on
            // some meshes (a 10k-vertex CAD part) a slice ran its 200
            // restarts without converging before the single shift was
            // tried: 69 s against 2.5 s with one thread.
            0 => 1,
            s => s,
        };
        if slices > 1 {
            solve_sliced(
                &pencil, &sqrt_m, sigma, k, block, guard, slices, opts, &mut rep, t,
            )?
        } else {
            None
        }
    } {
        rep.method = "krylov";
        // the union of the slices' Ritz vectors: one Rayleigh–Ritz step makes
        // vectors from different slices exactly M-orthogonal
        let tv = Instant::now();
        found = rayleigh_ritz(&pencil, &sqrt_m, f.y, threads)?;
        rep.verify_s += tv.elapsed().as_secs_f64();
    } else {
        rep.method = "krylov";
        rep.slices = 1;
        let chol = pencil.cholesky(sigma, par)?;
        rep.factor_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut op = |x: MatRef<'_, f64>, w: MatMut<'_, f64>| {
            apply_shift_invert(x, w, &sqrt_m, |w| chol.solve_in_place(w, threads));
        };
        let kopts = KrylovOptions {
            nev,
            block,
            max_basis,
            tol: opts.tol,
            max_restarts: opts.max_restarts,
            seed: opts.seed,
            par,
        };
        let res = block_krylov_schur(n, &mut op, None, &kopts)?;
        rep.add_krylov_run(&res);
        if !res.converged {
            return Err(SpectralError::NoConvergence(format!(
                "{} of {} Ritz pairs converged after {} restarts",
                res.theta.len(),
                nev,
                res.restarts
            )));
        }
        found = Found {
            lambda: res.theta.iter().map(|&th| sigma + 1.0 / th).collect(),
            y: res.vectors,
        }
        .sorted();
        if opts.debug_drop_pairs > 0 {
            let d = opts
                .debug_drop_pairs
                .min(found.lambda.len().saturating_sub(2));
            let keep: Vec<usize> = (0..found.lambda.len())
                .filter(|&i| i == 0 || i > d)
                .collect();
            found = Found {
                lambda: keep.iter().map(|&i| found.lambda[i]).collect(),
                y: Mat::<f64>::from_fn(n, keep.len(), |r, c| found.y[(r, keep[c])]),
            };
        }
        rep.solve_s = t.elapsed().as_secs_f64();

        // inertia check, with recovery by deflated restarts
        let tv = Instant::now();
        let mut attempt = 0;
        loop {
            let (g, tau, _gap) = pick_tau(&found.lambda, k, guard).ok_or_else(|| {
                SpectralError::Verification("no eigenvalue gap after the k-th".into())
            })?;
            let inertia = count_below(&pencil, tau, par).ok_or_else(|| {
                SpectralError::Verification(format!("LDLᵀ at τ = {tau:e} failed"))
            })?;
            rep.tau = inertia.tau;
            rep.inertia_below = inertia.negative;
            rep.computed_below = g;
            if inertia.negative == g {
                break;
            }
            if inertia.negative < g || attempt >= 6 {
                return Err(SpectralError::Verification(format!(
                    "inertia counts {} eigenvalues below τ = {tau:e}, {g} were computed",
                    inertia.negative
                )));
            }
            // missed eigenvalues: search the M-orthogonal complement of what
            // was found, from a fresh start block
            attempt += 1;
            rep.recoveries += 1;
            let missing = inertia.negative - g;
            let tr = Instant::now();
            let room = n - found.y.ncols();
            let nev2 = missing + guard;
            let mb2 = (2 * nev2).max(nev2 + 4 * block).div_ceil(block) * block;
            if mb2 + block > room {
                return Err(SpectralError::Verification(format!(
                    "{missing} eigenvalues were missed and the problem is too small to recover"
                )));
            }
            let kopts2 = KrylovOptions {
                nev: nev2,
                max_basis: mb2,
                seed: opts.seed.wrapping_add(attempt as u64),
                ..kopts
            };
            let res2 = block_krylov_schur(n, &mut op, Some(found.y.as_ref()), &kopts2)?;
            rep.iterations += res2.restarts;
            rep.solves += res2.applications;
            rep.solve_op_s += res2.op_s;
            rep.solve_orth_s += res2.orth_s;
            rep.solve_qr_s += res2.qr_s;
            rep.solve_rr_s += res2.rr_s;
            rep.solve_restart_s += res2.restart_s;
            rep.reprojections += res2.reprojections;
            rep.krylov_runs += 1;
            let mut lambda = found.lambda.clone();
            lambda.extend(res2.theta.iter().map(|&th| sigma + 1.0 / th));
            let c0 = found.y.ncols();
            let c1 = res2.vectors.ncols();
            let y = Mat::<f64>::from_fn(n, c0 + c1, |r, c| {
                if c < c0 {
                    found.y[(r, c)]
                } else {
                    res2.vectors[(r, c - c0)]
                }
            });
            found = Found { lambda, y }.sorted();
            rep.solve_s += tr.elapsed().as_secs_f64();
        }
        rep.verify_s += tv.elapsed().as_secs_f64();
        factor = Some(chol);
    }
    if use_dense {
        let tv = Instant::now();
        if found.lambda.len() == n {
            // the whole spectrum was computed: nothing can be missing
            // below any τ (and with a cluster that fills it, as ten
            // identical one-unknown parts under Dirichlet give, there is
            // no gap to place one in)
            rep.inertia_below = n;
            rep.computed_below = n;
            rep.tau = f64::INFINITY;
        } else if let Some((g, tau, _)) = pick_tau(&found.lambda, k, guard) {
            if let Some(inertia) = count_below(&pencil, tau, par) {
                rep.tau = inertia.tau;
                rep.inertia_below = inertia.negative;
                rep.computed_below = g;
            }
        } else {
            // k = n: every eigenvalue was computed
            rep.inertia_below = n;
            rep.computed_below = n;
            rep.tau = f64::INFINITY;
        }
        rep.verify_s += tv.elapsed().as_secs_f64();
    }

    // adaptive truncation bound from the first dropped eigenvalue
    if let EigenCount::Adaptive { t_min, .. } = opts.count {
        rep.truncation_bound = found
            .lambda
            .get(k)
            .map(|&l| (-l / area_scale * t_min).exp());
    }

    // final k pairs: φ = M^{-1/2} y, verified on the original pencil
    let tv = Instant::now();
    let mut phi = Mat::<f64>::from_fn(n, k, |i, c| found.y[(i, c)] / sqrt_m[i]);
    let mut q = check(&pencil.lower, &pencil.mass, phi.as_ref(), threads);
    // Refinement. A Ritz pair converged to `tol` in the shift-invert
    // operator can miss the pencil's residual tolerance by up to λ_max/λ:
    // the operator damps exactly the high-frequency error that L amplifies,
    // and needle triangles (a re-triangulated or CAD mesh) make λ_max huge
    // (seen: 2–7e-8 against 1e-8 on re-triangulated 41-part models, after
    // every retry). One step of subspace iteration with the factor already
    // built, Y ← M^½(L − σM)⁻¹M^½ Y over all k + guard vectors, then
    // Rayleigh–Ritz, damps an error component along eigenvector j by
    // (λ_i − σ)/(λ_j − σ): the high ones vanish, the wanted pairs keep their
    // accuracy. The inertia count is re-checked on the refined values.
    // (counted in solve_s, not in verify_s)
    let mut refine_s = 0.0;
    if let Some(chol) = &factor {
        while rep.refinements < opts.max_refinements && !(0..k).all(|c| q.pair_passes(c)) {
            let tr = Instant::now();
            let mut w = Mat::<f64>::zeros(n, found.y.ncols());
            apply_shift_invert(found.y.as_ref(), w.as_mut(), &sqrt_m, |w| {
                chol.solve_in_place(w, threads)
            });
            rep.solves += w.ncols();
            found = rayleigh_ritz(&pencil, &sqrt_m, w, threads)?;
            rep.refinements += 1;
            rep.computed_below = found.lambda.iter().filter(|&&l| l < rep.tau).count();
            phi = Mat::<f64>::from_fn(n, k, |i, c| found.y[(i, c)] / sqrt_m[i]);
            q = check(&pencil.lower, &pencil.mass, phi.as_ref(), threads);
            refine_s += tr.elapsed().as_secs_f64();
        }
        rep.solve_s += refine_s;
    }
    drop(found);
    drop(factor);
    // order by Rayleigh quotient (more accurate than the Ritz values)
    let mut idx: Vec<usize> = (0..k).collect();
    idx.sort_by(|&a, &b| q.rayleigh[a].total_cmp(&q.rayleigh[b]));
    let eigenvalues: Vec<f64> = idx.iter().map(|&i| q.rayleigh[i] / area_scale).collect();
    // back to the mesh's own mass: φᵀMφ = 1 with M = area·M'
    let unscale = 1.0 / area_scale.sqrt();
    phi = Mat::<f64>::from_fn(n, k, |i, c| phi[(i, idx[c])] * unscale);
    rep.residual = q.residuals.iter().cloned().fold(0.0, f64::max);
    rep.pair_residuals = idx.iter().map(|&i| q.residuals[i]).collect();
    rep.backward_error = q.backward_errors.iter().cloned().fold(0.0, f64::max);
    rep.componentwise_backward_error = q
        .componentwise_backward_errors
        .iter()
        .cloned()
        .fold(0.0, f64::max);
    let pairs_pass = (0..k).all(|c| q.pair_passes(c));
    rep.orthonormality = q.orthonormality;
    rep.verify_s += tv.elapsed().as_secs_f64() - refine_s;
    rep.tau /= area_scale;
    rep.k = k;
    rep.block = block;
    rep.max_basis = if use_dense { n } else { max_basis };
    rep.verified =
        rep.inertia_below == rep.computed_below && pairs_pass && rep.orthonormality <= 1e-10;

    let full = signed_and_padded(lb, phi.as_ref());
    rep.total_s = rep.assembly_s + t_total.elapsed().as_secs_f64();
    Ok((
        Eigenbasis {
            eigenvalues,
            eigenvectors: full,
            mass: lb.mass.clone(),
        },
        rep,
    ))
}
