//! What the eigensolver is asked ([`EigenOptions`]) and what it tells
//! ([`Eigenbasis`], [`SolveReport`]).

use faer::Mat;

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
    /// Use exactly `threads`, not fitted to the cores other work leaves
    /// idle nor to the problem's size (benchmarks and tests that compare
    /// thread counts).
    pub exact_threads: bool,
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
            exact_threads: false,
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
    pub(crate) fn add_part(&mut self, r: &SolveReport) {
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
    pub(crate) fn add_krylov_run(&mut self, res: &crate::lanczos::KrylovResult) {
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
