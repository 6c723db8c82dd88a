//! Spectrum slicing: several shift-invert runs, each for an interval of
//! the spectrum.

use std::time::Instant;

use faer::{Mat, MatMut, MatRef};

use super::common::{apply_shift_invert, Found};
use super::options::{EigenOptions, SolveReport};
use crate::error::SpectralError;
use crate::factor::{par_of, Pencil};
use crate::inertia::count_below;
use crate::lanczos::{block_krylov_schur, KrylovOptions};

/// One slice's eigenvalues, Euclidean y-vectors and Krylov statistics.
pub(crate) type SliceResult = (Vec<f64>, Mat<f64>, crate::lanczos::KrylovResult);

/// Spectrum slicing: finds the eigenvalues below an upper cut c (with
/// k ≤ N(c) by inertia) in `slices` intervals, each by its own shift-invert
/// run. Returns `None` when the slicing set-up does not work out (too few
/// eigenvalues per slice, an interval count not matched, no convergence);
/// the caller then uses a single shift.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve_sliced(
    pencil: &Pencil,
    sqrt_m: &[f64],
    sigma0: f64,
    k: usize,
    block: usize,
    guard: usize,
    slices: usize,
    opts: &EigenOptions,
    rep: &mut SolveReport,
    t_factor: Instant,
) -> Result<Option<Found>, SpectralError> {
    let threads = opts.threads.max(1);
    let par = par_of(threads);
    let n = pencil.n();
    let area: f64 = pencil.mass.iter().sum();
    // upper cut: Weyl's law λ_j ≈ 4πj/A as first guess, corrected by counts
    let target = k + guard;
    let hi_ok = k + (3 * guard).max(k / 4);
    let mut c = 4.0 * std::f64::consts::PI * target as f64 / area;
    let mut top = None;
    for _ in 0..8 {
        let Some(inr) = count_below(pencil, c, par) else {
            return Ok(None);
        };
        let cnt = inr.negative;
        if cnt < k {
            c *= (target as f64 / cnt.max(1) as f64 * 1.05).clamp(1.05, 4.0);
        } else if cnt > hi_ok {
            c *= (target as f64 / cnt as f64).clamp(0.25, 0.97);
        } else {
            top = Some((inr.tau, cnt));
            break;
        }
    }
    let Some((c_top, n_top)) = top else {
        return Ok(None);
    };
    if n_top >= n {
        return Ok(None);
    }
    let mut cuts = vec![f64::NEG_INFINITY];
    let mut counts = vec![0usize];
    for sidx in 1..slices {
        let Some(inr) = count_below(pencil, c_top * sidx as f64 / slices as f64, par) else {
            return Ok(None);
        };
        cuts.push(inr.tau);
        counts.push(inr.negative);
    }
    cuts.push(c_top);
    counts.push(n_top);
    if (0..slices).any(|s| counts[s + 1] < counts[s] + guard) {
        return Ok(None);
    }
    rep.factor_s = t_factor.elapsed().as_secs_f64();
    let t_solve = Instant::now();
    let inner_threads = if threads >= slices {
        threads / slices
    } else {
        1
    };
    let run = |s: usize, thr: usize| -> Result<Option<SliceResult>, SpectralError> {
        let want = counts[s + 1] - counts[s];
        let p = par_of(thr);
        let (shift, factor) = if s == 0 {
            (sigma0, pencil.cholesky(sigma0, p)?)
        } else {
            let mid = 0.5 * (cuts[s] + cuts[s + 1]);
            match pencil.ldlt_factor(mid, p)? {
                Some(f) => (mid, f),
                None => return Ok(None),
            }
        };
        let mut op = |x: MatRef<'_, f64>, w: MatMut<'_, f64>| {
            apply_shift_invert(x, w, sqrt_m, |w| factor.solve_in_place(w, thr));
        };
        let nev = want + guard;
        let max_basis = if opts.max_basis > 0 {
            opts.max_basis
        } else {
            (2 * nev).max(nev + 4 * block)
        }
        .div_ceil(block)
            * block;
        if max_basis + 2 * block > n {
            return Ok(None);
        }
        let res = block_krylov_schur(
            n,
            &mut op,
            None,
            &KrylovOptions {
                nev,
                block,
                max_basis,
                tol: opts.tol,
                max_restarts: opts.max_restarts,
                seed: opts.seed.wrapping_add(1000 * s as u64),
                par: p,
            },
        )?;
        if !res.converged {
            return Ok(None);
        }
        let (lo, hi) = (cuts[s], cuts[s + 1]);
        let lam_all: Vec<f64> = res.theta.iter().map(|&t| shift + 1.0 / t).collect();
        let sel: Vec<usize> = (0..res.theta.len())
            .filter(|&i| lam_all[i] >= lo && lam_all[i] < hi)
            .collect();
        if sel.len() != want {
            return Ok(None);
        }
        let lam = sel.iter().map(|&i| lam_all[i]).collect();
        let y = Mat::<f64>::from_fn(n, sel.len(), |r, c| res.vectors[(r, sel[c])]);
        Ok(Some((lam, y, res)))
    };
    let results: Vec<Result<Option<_>, SpectralError>> = if threads > 1 {
        std::thread::scope(|sc| {
            let handles: Vec<_> = (0..slices)
                .map(|s| sc.spawn(move || run(s, inner_threads)))
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(SpectralError::NoConvergence("slice thread panicked".into()))
                    })
                })
                .collect()
        })
    } else {
        (0..slices).map(|s| run(s, 1)).collect()
    };
    let mut lambda = Vec::new();
    let mut ys = Vec::new();
    for r in results {
        let Some((l, y, res)) = r? else {
            return Ok(None);
        };
        rep.add_krylov_run(&res);
        lambda.extend(l);
        ys.push(y);
    }
    let total: usize = ys.iter().map(|y| y.ncols()).sum();
    let mut y = Mat::<f64>::zeros(n, total);
    let mut c0 = 0;
    for part in &ys {
        y.as_mut().subcols_mut(c0, part.ncols()).copy_from(part);
        c0 += part.ncols();
    }
    rep.solve_s = t_solve.elapsed().as_secs_f64();
    rep.slices = slices;
    rep.tau = c_top;
    rep.inertia_below = n_top;
    rep.computed_below = total;
    Ok(Some(Found { lambda, y }.sorted()))
}
