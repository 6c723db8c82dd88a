//! The verified eigensolver: shift-invert block Krylov–Schur on a sparse
//! Cholesky factorization, Sylvester-inertia check with recovery, residual
//! and orthonormality checks.

use crate::dense::sym_eig;
use crate::error::SpectralError;
use crate::factor::{par_of, Pencil};
use crate::inertia::count_below;
use crate::lanczos::{block_krylov_schur, KrylovOptions};
use crate::laplacian::LaplaceBeltrami;
use crate::verify::check;
use faer::prelude::ReborrowMut;
use faer::{Mat, MatMut, MatRef};
use std::time::Instant;

/// How many eigenpairs to compute.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EigenCount {
    /// exactly k (the k smallest)
    Fixed(usize),
    /// every eigenpair that the heat kernel needs at the smallest diffusion
    /// time: all λ with e^(−λ t_min) ≥ tol (counted exactly by inertia
    /// before the solve), at most `k_max`. `t_min` is in the units of the
    /// eigenvalues (the mesh's own units; for area-normalized times pass
    /// t · A / A0).
    Adaptive {
        /// smallest diffusion time
        t_min: f64,
        /// largest dropped weight e^(−λ t_min) allowed
        tol: f64,
        /// upper limit on the count
        k_max: usize,
    },
}

/// The shift σ < 0 of the shift-invert operator (L − σM)⁻¹M.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shift {
    /// σ = −2π / A (A the active area): about half of Weyl's estimate of the
    /// first nonzero eigenvalue 4π/A, so that the zero eigenvalues map to
    /// θ = 1/|σ| only a few hundred times the wanted θ's (keeps the small
    /// projected eigenproblem well scaled). Default.
    Auto,
    /// the reference's σ = −1e-8 · mean(L_ii / M_ii)
    Reference,
    /// a given negative value
    Fixed(f64),
}

/// Eigensolver algorithm.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Method {
    /// dense for tiny problems, Krylov otherwise (default)
    #[default]
    Auto,
    /// shift-invert block Krylov–Schur
    Krylov,
    /// dense symmetric eigen-decomposition of M^{-1/2} L M^{-1/2}
    /// (O(n³): small meshes and cross-checks only)
    Dense,
}

/// Options of [`solve_eigen`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EigenOptions {
    /// number of eigenpairs (default Fixed(200))
    pub count: EigenCount,
    /// threads (1 = single-threaded, faer `Par::Seq`)
    pub threads: usize,
    /// Krylov block size (0 = automatic)
    pub block: usize,
    /// maximum Krylov basis size (0 = automatic)
    pub max_basis: usize,
    /// Ritz convergence tolerance ‖S y − θ y‖ ≤ tol θ (default 1e-11).
    /// The residual of the original pencil can be larger by up to
    /// λ_max/λ (the inverse operator amplifies the high-frequency part of
    /// the Ritz residual): on the Sumner elephant, k = 200, tol 1e-9 gave a
    /// relative residual of 7.6e-8, 1e-10 gave 2.3e-9, 1e-11 gave 2.8e-10.
    pub tol: f64,
    /// shift strategy
    pub shift: Shift,
    /// algorithm
    pub method: Method,
    /// restarts allowed per Krylov run
    pub max_restarts: usize,
    /// seed of the (deterministic) start block
    pub seed: u64,
    /// spectrum slices (0 = automatic: one shift, see `solve_eigen`). With
    /// S > 1 the interval [0, c]
    /// holding the k smallest eigenvalues is cut into S parts (cuts and
    /// exact counts from LDLᵀ inertia), each part is found by its own
    /// shift-invert Krylov run (interior shifts factor L − σM by unpivoted
    /// LDLᵀ) and one Rayleigh–Ritz step on the union makes the result
    /// M-orthonormal; with threads > 1 the slices run concurrently.
    /// Measured on 10k-vertex meshes: interior slices converge about twice
    /// slower per wanted pair (both ends of their spectrum are wanted), so
    /// on one thread 2–3 slices are not faster than one shift; with two
    /// threads two concurrent slices are.
    pub slices: usize,
    /// extra pairs computed beyond k (0 = automatic: max(block, 8)): they
    /// place the inertia shift in a gap and keep the k-th pair away from
    /// the convergence frontier
    pub guard: usize,
    /// subspace-iteration steps at most, with the single shift's factor,
    /// when pairs miss the residual tolerance after the Krylov run (default
    /// 2; see `solve_eigen`)
    pub max_refinements: usize,
    /// testing hook: discard this many converged pairs (from index 1 on)
    /// after the first Krylov run, to exercise the inertia-driven recovery
    #[doc(hidden)]
    pub debug_drop_pairs: usize,
}

impl Default for EigenOptions {
    fn default() -> Self {
        Self {
            count: EigenCount::Fixed(200),
            threads: 1,
            block: 0,
            max_basis: 0,
            tol: 1e-11,
            shift: Shift::Auto,
            method: Method::Auto,
            max_restarts: 200,
            seed: 0x005e_ed0f_4ea7,
            slices: 0,
            guard: 0,
            max_refinements: 2,
            debug_drop_pairs: 0,
        }
    }
}

/// Eigenpairs of L φ = λ M φ.
#[derive(Clone, Debug)]
pub struct Eigenbasis {
    /// k eigenvalues, ascending
    pub eigenvalues: Vec<f64>,
    /// #V by k eigenvectors, M-orthonormal (ΦᵀMΦ = I), the entry of largest
    /// magnitude of each column positive; zero rows at removed Dirichlet
    /// boundary vertices
    pub eigenvectors: Mat<f64>,
    /// #V mass diagonal M (the full mesh's, boundary vertices included)
    pub mass: Vec<f64>,
}

/// Everything measured about a solve (times in wall seconds).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SolveReport {
    /// unknowns of the eigenproblem (active vertices)
    pub n: usize,
    /// vertices of the mesh
    pub n_vertices: usize,
    /// eigenpairs returned
    pub k: usize,
    /// "krylov" or "dense"
    pub method: &'static str,
    /// threads used (the request, less the cores other runnable work held)
    pub threads: usize,
    /// the shift σ
    pub sigma: f64,
    /// assembly of L and M (from the LaplaceBeltrami report)
    pub assembly_s: f64,
    /// symbolic analysis + numeric Cholesky of L − σM (+ the adaptive count)
    pub factor_s: f64,
    /// the Krylov iteration (including its sparse solves) or dense solve
    pub solve_s: f64,
    /// of which in the sparse triangular solves
    pub solve_op_s: f64,
    /// of which in block Gram–Schmidt
    pub solve_orth_s: f64,
    /// of which in block QR
    pub solve_qr_s: f64,
    /// of which in Rayleigh–Ritz
    pub solve_rr_s: f64,
    /// of which in restarts / Ritz vector formation
    pub solve_restart_s: f64,
    /// blocks re-projected after an ill-conditioned QR
    pub reprojections: usize,
    /// inertia factorization(s), residuals, orthonormality
    pub verify_s: f64,
    /// everything after the mesh was loaded (assembly included)
    pub total_s: f64,
    /// max over pairs of ‖Lφ − λMφ‖ / (|λ|‖Mφ‖ + ‖Lφ‖) (see
    /// [`crate::verify::Quality::residuals`])
    pub residual: f64,
    /// max normwise backward error (the reference's measure)
    pub backward_error: f64,
    /// max componentwise backward error (see
    /// [`crate::verify::COMPONENTWISE_BACKWARD_TOLERANCE`])
    pub componentwise_backward_error: f64,
    /// per returned pair (ascending λ): the residual measure of `residual`
    pub pair_residuals: Vec<f64>,
    /// max |ΦᵀMΦ − I|
    pub orthonormality: f64,
    /// the inertia shift τ (between λ_k … and the next eigenvalue)
    pub tau: f64,
    /// eigenvalues below τ by Sylvester inertia
    pub inertia_below: usize,
    /// computed eigenvalues below τ (equal to `inertia_below` when verified)
    pub computed_below: usize,
    /// true when the inertia count matches, orthonormality ≤ 1e-10, and every
    /// pair has residual ≤ 1e-8 or componentwise backward error ≤ 1e-12
    /// ([`crate::verify::Quality::pair_passes`])
    pub verified: bool,
    /// Krylov restarts, summed over runs
    pub iterations: usize,
    /// Krylov runs (slices + recoveries)
    pub krylov_runs: usize,
    /// spectrum slices used (1 = a single shift)
    pub slices: usize,
    /// recoveries after an inertia mismatch
    pub recoveries: usize,
    /// subspace-iteration refinements after pairs missed the residual
    /// tolerance (see `solve_eigen`)
    pub refinements: usize,
    /// sparse solves, counted per right-hand side column
    pub solves: usize,
    /// block size used
    pub block: usize,
    /// maximum basis size used
    pub max_basis: usize,
    /// stored entries of the Cholesky factor
    pub factor_nnz: usize,
    /// whether the shift-invert solves used a supernodal factor (else the
    /// blocked simplicial kernel)
    pub supernodal_solve: bool,
    /// clamped cotangents (from assembly)
    pub clamped_cotangents: usize,
    /// degenerate faces (from assembly)
    pub degenerate_faces: usize,
    /// adaptive mode: the bound e^(−λ_{k+1} t_min) on every dropped term
    pub truncation_bound: Option<f64>,
    /// adaptive mode: the count was limited by k_max
    pub truncated_by_k_max: bool,
}

impl SolveReport {
    /// Adds one part's solve to a part-by-part report: its counts and
    /// timings, and its checks (a pair of one part is a pair of the whole
    /// pencil with the same residual, since L and M are block diagonal,
    /// and pairs of different parts are exactly M-orthogonal, so the parts'
    /// own checks are the whole problem's).
    fn add_part(&mut self, r: &SolveReport) {
        self.verified &= r.verified;
        self.threads = self.threads.max(r.threads);
        self.factor_s += r.factor_s;
        self.solve_s += r.solve_s;
        self.solve_op_s += r.solve_op_s;
        self.solve_orth_s += r.solve_orth_s;
        self.solve_qr_s += r.solve_qr_s;
        self.solve_rr_s += r.solve_rr_s;
        self.solve_restart_s += r.solve_restart_s;
        self.reprojections += r.reprojections;
        self.verify_s += r.verify_s;
        self.iterations += r.iterations;
        self.krylov_runs += r.krylov_runs;
        self.recoveries += r.recoveries;
        self.refinements += r.refinements;
        self.solves += r.solves;
        self.block = self.block.max(r.block);
        self.max_basis = self.max_basis.max(r.max_basis);
        self.factor_nnz += r.factor_nnz;
        self.supernodal_solve |= r.supernodal_solve;
        self.backward_error = self.backward_error.max(r.backward_error);
        self.componentwise_backward_error = self
            .componentwise_backward_error
            .max(r.componentwise_backward_error);
        self.orthonormality = self.orthonormality.max(r.orthonormality);
    }

    /// Adds one Krylov run's counts and timings.
    fn add_krylov_run(&mut self, res: &crate::lanczos::KrylovResult) {
        self.iterations += res.restarts;
        self.solves += res.applications;
        self.solve_op_s += res.op_s;
        self.solve_orth_s += res.orth_s;
        self.solve_qr_s += res.qr_s;
        self.solve_rr_s += res.rr_s;
        self.solve_restart_s += res.restart_s;
        self.reprojections += res.reprojections;
        self.krylov_runs += 1;
    }
}

fn sigma_for(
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
struct Found {
    lambda: Vec<f64>,
    y: Mat<f64>,
}

impl Found {
    fn sorted(self) -> Self {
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
const MIN_TAU_GAP: f64 = 1e-6;

/// Picks τ for the inertia check: the largest relative gap λ[g] − λ[g−1]
/// with k ≤ g ≤ min(c − 1, k + extra); returns (g, τ, relative gap).
///
/// When every gap of that window is below [`MIN_TAU_GAP`] (the window lies
/// inside a cluster: seven identical parts give eigenvalues of
/// multiplicity 21 to 35), τ there would sit within rounding of
/// eigenvalues, where the LDLᵀ count is not reliable (counts one off the
/// computed ones by 3 to 10 were seen): τ goes to the first gap past the
/// window that is not, if the computed eigenvalues have one.
fn pick_tau(lambda: &[f64], k: usize, extra: usize) -> Option<(usize, f64, f64)> {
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

/// Unknowns below which a solve runs on one thread whatever it asks for
/// (the dense products of `lanczos` use the same bound). Measured (k = 130,
/// quiet): at 4k two threads save nothing; from 8k to 16k they gave 0.87–1.12
/// × the one-thread time, and 1.30 × (median of 3) on one CAD part of 10,746
/// vertices; above 16k 0.74–1.07 × over 55 meshes of the real-file corpus
/// and `../shared/data`.
pub const PARALLEL_MIN_UNKNOWNS: usize = 16384;

/// Block size: 8 for k ≥ 100 (measured best at k = 200: larger blocks make
/// the products more efficient but need many more Krylov columns), smaller
/// for small k.
fn auto_block(k: usize) -> usize {
    (k / 12).clamp(4, 8)
}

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
    let (lower, diag, mut m) = lb.active_problem();
    let n = m.len();
    // No more threads than the cores other work leaves idle (see `load`),
    // and one thread for small problems: below `PARALLEL_MIN_UNKNOWNS` the
    // two column groups of a block solve and the split products cost more
    // in waiting than they save (measured at the working resolution, 4000
    // vertices: two threads 0.87–1.31 × one).
    let threads = if n < PARALLEL_MIN_UNKNOWNS {
        1
    } else {
        crate::load::threads_available(opts.threads.max(1))
    };
    let opts = &EigenOptions { threads, ..*opts };
    // (with the threads the cores leave, for its whole-pencil inertia)
    if let Some(solved) = solve_by_components(lb, &lower, &diag, &m, opts, t_total)? {
        return Ok(solved);
    }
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
        rep.factor_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        // Ã = M^{-1/2} L M^{-1/2}, eigenvectors y = M^{1/2} φ
        let a = pencil.lower.as_ref();
        let cp = a.symbolic().col_ptr();
        let ri = a.symbolic().row_idx();
        let av = a.val();
        let mut dense = Mat::<f64>::zeros(n, n);
        for j in 0..n {
            for p in cp[j]..cp[j + 1] {
                let i = ri[p];
                let v = av[p] / (sqrt_m[i] * sqrt_m[j]);
                dense[(i, j)] = v;
                dense[(j, i)] = v;
            }
        }
        let (vals, u) = sym_eig(dense.as_ref(), par)?;
        let c = (k + guard).min(n);
        found = Found {
            lambda: vals[..c].to_vec(),
            y: u.as_ref().subcols(0, c).to_owned(),
        };
        rep.solve_s = t.elapsed().as_secs_f64();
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

/// The sign convention (the entry of largest magnitude of each column
/// positive), then the active rows padded to all vertices of `lb` (zero
/// rows at removed Dirichlet boundary vertices).
///
/// Input: `phi` #active by k. Output: #V by k.
fn signed_and_padded(lb: &LaplaceBeltrami, phi: MatRef<'_, f64>) -> Mat<f64> {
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

/// Components up to this many unknowns are solved completely (all their
/// eigenpairs, densely) when a problem is split into its components.
const DENSE_COMPONENT: usize = 400;

/// Connected components of the graph of L's off-diagonal entries.
///
/// Input: `lower` n by n lower-triangular CSC. Output: the component of each
/// unknown (numbered in order of their smallest unknown) and their count.
fn components_of(lower: &faer::sparse::SparseColMat<usize, f64>) -> (Vec<usize>, usize) {
    let n = lower.nrows();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    let cp = lower.symbolic().col_ptr();
    let ri = lower.symbolic().row_idx();
    for j in 0..n {
        for &i in &ri[cp[j]..cp[j + 1]] {
            if i != j {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    let mut id = vec![usize::MAX; n];
    let mut count = 0;
    let mut comp = vec![0usize; n];
    for (x, c) in comp.iter_mut().enumerate() {
        let r = root(&mut parent, x);
        if id[r] == usize::MAX {
            id[r] = count;
            count += 1;
        }
        *c = id[r];
    }
    (comp, count)
}

/// The eigenproblem of one component: the unknowns `unknowns` (active
/// numbering of `lb`) as a problem of their own, all of them active.
fn component_problem(
    lb: &LaplaceBeltrami,
    unknowns: &[usize],
) -> Result<LaplaceBeltrami, SpectralError> {
    let vertices: Vec<usize> = unknowns.iter().map(|&a| lb.active[a]).collect();
    let mut local = vec![usize::MAX; lb.n_vertices()];
    for (l, &v) in vertices.iter().enumerate() {
        local[v] = l;
    }
    let st = &lb.stiffness;
    let cp = st.symbolic().col_ptr();
    let ri = st.symbolic().row_idx();
    let val = st.val();
    let mut triplets = Vec::new();
    for (lj, &v) in vertices.iter().enumerate() {
        for p in cp[v]..cp[v + 1] {
            let li = local[ri[p]];
            if li != usize::MAX {
                triplets.push(faer::sparse::Triplet::new(li, lj, val[p]));
            }
        }
    }
    let nc = vertices.len();
    let stiffness = faer::sparse::SparseColMat::try_new_from_triplets(nc, nc, &triplets)
        .map_err(|e| SpectralError::Factorization(format!("component matrix: {e:?}")))?;
    Ok(LaplaceBeltrami {
        stiffness,
        mass: vertices.iter().map(|&v| lb.mass[v]).collect(),
        boundary: vertices.iter().map(|&v| lb.boundary[v]).collect(),
        boundary_condition: lb.boundary_condition,
        mass_kind: lb.mass_kind,
        active: (0..nc).collect(),
        report: Default::default(),
    })
}

/// A problem of several components (a model of separate parts) is solved
/// component by component: L and M are block diagonal, so the spectrum is
/// the union of the components' spectra, exactly. One joint Krylov run
/// would instead see every eigenvalue as often as there are identical
/// parts (a scene of 500 cubes: a 500-fold zero and 1,500-fold clusters,
/// 601 pairs wanted) and find at most a block of copies per run: 46 s and
/// 132 restarts for that scene, against milliseconds for 500 dense 8 × 8
/// problems. Components of up to [`DENSE_COMPONENT`] unknowns are solved
/// completely; a larger one for k + guard + 2 pairs less the small ones'
/// zero eigenvalues, or for as many as lie below the (k + guard)-th
/// eigenvalue of the small ones plus the guard when the small ones have
/// that many and that is fewer. Each component's solve is verified as any
/// solve is; its pairs are pairs of the whole pencil with the same
/// residuals, and pairs of different components are exactly M-orthogonal.
/// The merged list is checked by the LDLᵀ inertia of the whole pencil at a
/// τ below which every component's list is complete (not needed when every
/// component was solved completely).
///
/// Only for the automatic method with a fixed count (an explicit method,
/// the adaptive count, slices or the testing hook keep the joint solve).
/// Returns `None` for a connected problem, or when the components cannot
/// place τ after the k-th pair (the joint solve then runs).
fn solve_by_components(
    lb: &LaplaceBeltrami,
    lower: &faer::sparse::SparseColMat<usize, f64>,
    diag: &[usize],
    m: &[f64],
    opts: &EigenOptions,
    t_total: Instant,
) -> Result<Option<(Eigenbasis, SolveReport)>, SpectralError> {
    let k = match opts.count {
        EigenCount::Fixed(k) => k,
        EigenCount::Adaptive { .. } => return Ok(None),
    };
    if opts.method != Method::Auto || opts.slices > 1 || opts.debug_drop_pairs > 0 {
        return Ok(None);
    }
    let n = m.len();
    if k == 0 || k > n {
        return Ok(None);
    }
    let (comp, count) = components_of(lower);
    if count < 2 {
        return Ok(None);
    }
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); count];
    for (x, &c) in comp.iter().enumerate() {
        members[c].push(x);
    }
    let guard = if opts.guard > 0 { opts.guard } else { 8 };
    let want = (k + guard).min(n);
    let sub_opts = |kc: usize, method: Method| EigenOptions {
        count: EigenCount::Fixed(kc),
        method,
        ..*opts
    };
    // the small components first: their complete spectra bound what the
    // large ones must deliver. Per component: its basis, its report, and
    // whether its list is complete (every eigenvalue).
    let mut parts: Vec<Option<(Eigenbasis, SolveReport, bool)>> = vec![None; count];
    let (small, large): (Vec<usize>, Vec<usize>) =
        (0..count).partition(|&c| members[c].len() <= DENSE_COMPONENT);
    for &c in &small {
        let sub = component_problem(lb, &members[c])?;
        let nc = members[c].len();
        let (basis, r) = solve_eigen(&sub, &sub_opts(nc, Method::Dense))?;
        parts[c] = Some((basis, r, true));
    }
    let solved_small = || small.iter().filter_map(|&c| parts[c].as_ref());
    let bound = {
        let mut l: Vec<f64> = solved_small()
            .flat_map(|(b, _, _)| b.eigenvalues.iter().copied())
            .collect();
        l.sort_by(f64::total_cmp);
        l.get(want.saturating_sub(1)).copied()
    };
    // a small part's zero eigenvalue (a part without a Dirichlet boundary)
    // is among the smallest of the whole problem whatever the large parts
    // hold
    let zeros = solved_small()
        .filter(|(b, _, _)| {
            let l = &b.eigenvalues;
            l.first()
                .zip(l.last())
                .is_some_and(|(&a, &z)| a.abs() <= 1e-9 * z.abs())
        })
        .count();
    for &c in &large {
        let sub = component_problem(lb, &members[c])?;
        let nc = members[c].len();
        // enough that the merged list holds k + guard + 1 pairs below this
        // part's last (τ's whole window) with the small parts' zeros: a
        // part next to 3,000 specks of dust needs about k − 3,000 + guard,
        // not k
        let mut kc = (want + 2).saturating_sub(zeros).clamp(1, nc);
        if let Some(b) = bound {
            let (sl, sd, sm) = sub.active_problem();
            let pencil = Pencil::new(sl, sd, sm)?;
            if let Some(i) = count_below(&pencil, b, par_of(opts.threads.max(1))) {
                kc = kc.min((i.negative + guard).max(1));
            }
        }
        let (basis, r) = solve_eigen(&sub, &sub_opts(kc, Method::Auto))?;
        parts[c] = Some((basis, r, kc == nc));
    }
    let mut rep = SolveReport {
        n,
        n_vertices: lb.n_vertices(),
        method: "components",
        assembly_s: lb.report.assembly_s,
        clamped_cotangents: lb.report.clamped_cotangents,
        degenerate_faces: lb.report.degenerate_faces,
        verified: true,
        ..Default::default()
    };
    // (λ, component, column) of every computed pair
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    let mut complete_below = f64::INFINITY;
    for (c, part) in parts.iter().enumerate() {
        let (basis, r, complete) = part.as_ref().expect("every component was solved");
        rep.add_part(r);
        if !complete {
            // copies of its largest computed eigenvalue may be missing
            if let Some(&last) = basis.eigenvalues.last() {
                complete_below = complete_below.min(last);
            }
        }
        pairs.extend(
            basis
                .eigenvalues
                .iter()
                .enumerate()
                .map(|(j, &l)| (l, c, j)),
        );
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    // pairs below `complete_below` are all the pencil's there
    let usable = pairs.iter().take_while(|p| p.0 < complete_below).count();
    let lambda: Vec<f64> = pairs[..usable].iter().map(|p| p.0).collect();
    let tv = Instant::now();
    let par = par_of(opts.threads.max(1));
    match pick_tau(&lambda, k, guard) {
        // every part solved completely: the merged list is the spectrum
        _ if usable == n => {
            rep.tau = f64::INFINITY;
            rep.inertia_below = n;
            rep.computed_below = n;
        }
        Some((g, tau, _)) => {
            let pencil = Pencil::new(lower.clone(), diag.to_vec(), m.to_vec())?;
            let inertia = count_below(&pencil, tau, par).ok_or_else(|| {
                SpectralError::Verification(format!("LDLᵀ at τ = {tau:e} failed"))
            })?;
            if inertia.negative != g {
                // Not seen in the tests or corpora; the joint solve, with
                // its recoveries, then runs on the whole problem.
                return Ok(None);
            }
            rep.tau = inertia.tau;
            rep.inertia_below = inertia.negative;
            rep.computed_below = g;
        }
        None => return Ok(None),
    }
    // the k smallest, as columns of the whole problem
    let mut phi = Mat::<f64>::zeros(n, k);
    for (col, &(_, c, j)) in pairs[..k].iter().enumerate() {
        let b = &parts[c].as_ref().expect("every component was solved").0;
        for (l, &x) in members[c].iter().enumerate() {
            phi[(x, col)] = b.eigenvectors[(l, j)];
        }
    }
    let eigenvalues: Vec<f64> = pairs[..k].iter().map(|p| p.0).collect();
    rep.pair_residuals = pairs[..k]
        .iter()
        .map(|&(_, c, j)| parts[c].as_ref().expect("solved").1.pair_residuals[j])
        .collect();
    rep.residual = rep.pair_residuals.iter().cloned().fold(0.0, f64::max);
    rep.verify_s += tv.elapsed().as_secs_f64();
    rep.k = k;
    rep.slices = 1;
    // every part verified its own pairs (residuals or componentwise
    // backward errors, orthonormality, its own inertia count)
    rep.verified &= rep.inertia_below == rep.computed_below && rep.orthonormality <= 1e-10;
    let full = signed_and_padded(lb, phi.as_ref());
    rep.total_s = rep.assembly_s + t_total.elapsed().as_secs_f64();
    Ok(Some((
        Eigenbasis {
            eigenvalues,
            eigenvectors: full,
            mass: lb.mass.clone(),
        },
        rep,
    )))
}

/// One slice's eigenvalues, Euclidean y-vectors and Krylov statistics.
type SliceResult = (Vec<f64>, Mat<f64>, crate::lanczos::KrylovResult);

/// Spectrum slicing: finds the eigenvalues below an upper cut c (with
/// k ≤ N(c) by inertia) in `slices` intervals, each by its own shift-invert
/// run. Returns `None` when the slicing set-up does not work out (too few
/// eigenvalues per slice, an interval count not matched, no convergence);
/// the caller then uses a single shift.
#[allow(clippy::too_many_arguments)]
fn solve_sliced(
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

/// Rayleigh–Ritz on the span of given vectors: with Φ = M^{-1/2} Y, solves
/// (ΦᵀLΦ) z = μ (ΦᵀMΦ) z and returns the Ritz values (ascending) and the
/// Euclidean-orthonormal y-vectors M^{1/2} Φ Z.
///
/// Inputs: the pencil, n masses' square roots, `y` n by K (nearly
/// orthonormal), threads. Output: K Ritz pairs.
fn rayleigh_ritz(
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

/// `a · b` as a new matrix.
fn product(a: faer::MatRef<'_, f64>, b: faer::MatRef<'_, f64>, par: faer::Par) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(a.nrows(), b.ncols());
    crate::simd::matmul(out.as_mut(), faer::Accum::Replace, a, b, 1.0, par);
    out
}

/// W = M^½ (L − σM)⁻¹ M^½ X, the symmetric shift-invert operator; `solve`
/// applies (L − σM)⁻¹ in place. X and W are #active by b.
fn apply_shift_invert(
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
