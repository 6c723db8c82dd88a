//! Sparse factorizations of the shifted pencil L − s·M with one symbolic
//! analysis (AMD ordering, supernodal structure) reused for every shift.
//!
//! * Cholesky LLᵀ for s = σ < 0 (positive definite even with one zero
//!   eigenvalue per connected component): the shift-invert operator. Its
//!   solves use a simplicial factor through the blocked kernel of
//!   [`crate::trisolve`] when faer's flop ratio prefers simplicial.
//! * Unpivoted LDLᵀ for s = τ inside the spectrum: its inertia (count of
//!   negative pivots) is the number of eigenvalues below τ (see
//!   [`crate::inertia`]).

use crate::error::SpectralError;
use crate::trisolve::{solve_block, SimplicialFactor, LANES};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::prelude::ReborrowMut;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LdltRef, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, SparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

/// The pencil (L, M) on the active unknowns with its symbolic factorization.
pub struct Pencil {
    /// lower triangle of L, n by n CSC (sorted, explicit diagonal)
    pub lower: SparseColMat<usize, f64>,
    /// position of each column's diagonal entry in `lower`'s values
    pub diag_pos: Vec<usize>,
    /// n diagonal entries of M (all > 0)
    pub mass: Vec<f64>,
    /// supernodal analysis: LDLᵀ (inertia, interior shifts)
    symbolic: SymbolicCholesky<usize>,
    /// analysis of the Cholesky factor used by the shift-invert solves:
    /// the same ordering, simplicial or supernodal as faer's flop ratio
    /// says
    llt_symbolic: SymbolicCholesky<usize>,
}

/// A numeric factor of L − σM: Cholesky LLᵀ (σ below the spectrum) or
/// unpivoted LDLᵀ (σ inside it, for spectrum slicing).
pub struct CholeskyFactor<'a> {
    pencil: &'a Pencil,
    values: Vec<f64>,
    ldlt: bool,
    /// the shift σ that was factored
    pub shift: f64,
}

/// Unknowns below which a solve runs on one thread whatever it asks for
/// (the dense products of `lanczos` use the same bound). Measured (k = 130,
/// quiet): at 4k two threads save nothing; from 8k to 16k they gave 0.87–1.12
/// × the one-thread time, and 1.30 × (median of 3) on one CAD part of 10,746
/// vertices; above 16k 0.74–1.07 × over 55 meshes of the real-file corpus
/// and `../shared/data`.
pub const PARALLEL_MIN_UNKNOWNS: usize = 16384;

/// Converts a thread count into faer's parallelism setting.
pub fn par_of(threads: usize) -> Par {
    if threads <= 1 {
        Par::Seq
    } else {
        Par::rayon(threads)
    }
}

impl Pencil {
    /// Symbolic analysis of the pattern of L (the pattern of L − sM for
    /// every s, since M is diagonal and the diagonal is explicit).
    ///
    /// Inputs: `lower` n by n lower-triangular CSC of L, `diag_pos` n
    /// positions of the diagonal entries, `mass` n masses.
    pub fn new(
        lower: SparseColMat<usize, f64>,
        diag_pos: Vec<usize>,
        mass: Vec<f64>,
    ) -> Result<Self, SpectralError> {
        // supernodal always: it is the fast variant for mesh Laplacians
        // beyond a few thousand unknowns and it gives direct access to the
        // D factor of LDLᵀ (the diagonal of each supernode's block)
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        let symbolic = factorize_symbolic_cholesky(
            lower.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            params,
        )
        .map_err(|e| SpectralError::Factorization(format!("symbolic analysis: {e:?}")))?;
        // The shift-invert solves run a few hundred times per factor, so
        // their variant is chosen apart from the LDLᵀ one. On a
        // working-resolution mesh (4,000 unknowns) the supernodal solve
        // spends its time in per-supernode overhead: for the 544 solves of
        // TOSCA cat0's working mesh faer's simplicial solve took 0.094 s
        // against 0.175 s (medians of 5 alternating runs), and the blocked
        // simplicial kernel of `trisolve` 0.054 s. faer's flop-ratio rule
        // picks the variant (simplicial up to at least 28k unknowns); the
        // ordering is reused.
        let llt_params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::AUTO,
            ..Default::default()
        };
        let ordering = match symbolic.perm() {
            Some(p) => SymmetricOrdering::Custom(p),
            None => SymmetricOrdering::Identity,
        };
        let llt_symbolic =
            factorize_symbolic_cholesky(lower.symbolic(), Side::Lower, ordering, llt_params)
                .map_err(|e| SpectralError::Factorization(format!("symbolic analysis: {e:?}")))?;
        Ok(Self {
            lower,
            diag_pos,
            mass,
            symbolic,
            llt_symbolic,
        })
    }

    /// Dimension n.
    pub fn n(&self) -> usize {
        self.mass.len()
    }

    /// Number of stored entries of the Cholesky factor of the shift-invert
    /// solves (a measure of its memory).
    pub fn factor_nnz(&self) -> usize {
        self.llt_symbolic.len_val()
    }

    /// Whether the shift-invert solves use a supernodal factor.
    pub fn llt_supernodal(&self) -> bool {
        matches!(self.llt_symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_))
    }

    /// The symbolic factorization (for inertia computations).
    pub fn symbolic(&self) -> &SymbolicCholesky<usize> {
        &self.symbolic
    }

    /// Values of L − s·M on the pattern of `lower`.
    pub fn shifted_values(&self, s: f64) -> Vec<f64> {
        let mut v = self.lower.val().to_vec();
        for (j, &p) in self.diag_pos.iter().enumerate() {
            v[p] -= s * self.mass[j];
        }
        v
    }

    /// Cholesky factorization of L − σM (σ must make it positive definite).
    pub fn cholesky(&self, sigma: f64, par: Par) -> Result<CholeskyFactor<'_>, SpectralError> {
        let a_vals = self.shifted_values(sigma);
        let a = SparseColMatRef::new(self.lower.symbolic(), &a_vals);
        let mut values = vec![0.0f64; self.llt_symbolic.len_val()];
        let mut mem = MemBuffer::try_new(
            self.llt_symbolic
                .factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|_| SpectralError::Factorization("out of memory".into()))?;
        let r = self
            .llt_symbolic
            .factorize_numeric_llt(
                &mut values,
                a,
                Side::Lower,
                LltRegularization::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| {
                SpectralError::Factorization(format!(
                    "L - sigma M is not positive definite for sigma = {sigma:e}: {e:?}"
                ))
            });
        crate::simd::clear_upper_state();
        r?;
        Ok(CholeskyFactor {
            pencil: self,
            values,
            ldlt: false,
            shift: sigma,
        })
    }

    /// Unpivoted LDLᵀ factor of L − σM for solves at an interior shift;
    /// `None` on an exactly zero pivot.
    pub fn ldlt_factor(
        &self,
        sigma: f64,
        par: Par,
    ) -> Result<Option<CholeskyFactor<'_>>, SpectralError> {
        Ok(self.ldlt_values(sigma, par)?.map(|values| CholeskyFactor {
            pencil: self,
            values,
            ldlt: true,
            shift: sigma,
        }))
    }

    /// Unpivoted LDLᵀ factorization values of L − τM, or `None` if a pivot
    /// was exactly zero (τ hit an eigenvalue or a structural zero).
    pub fn ldlt_values(&self, tau: f64, par: Par) -> Result<Option<Vec<f64>>, SpectralError> {
        let a_vals = self.shifted_values(tau);
        let a = SparseColMatRef::new(self.lower.symbolic(), &a_vals);
        let mut values = vec![0.0f64; self.symbolic.len_val()];
        let mut mem = MemBuffer::try_new(
            self.symbolic
                .factorize_numeric_ldlt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|_| SpectralError::Factorization("out of memory".into()))?;
        let r = self.symbolic.factorize_numeric_ldlt(
            &mut values,
            a,
            Side::Lower,
            LdltRegularization::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        );
        crate::simd::clear_upper_state();
        match r {
            Ok(_) => Ok(Some(values)),
            Err(_) => Ok(None),
        }
    }
}

/// Clears the upper vector state when it goes out of scope (after faer's
/// supernodal solves, which run its product kernels; see [`crate::simd`]).
struct ClearOnDrop;

impl Drop for ClearOnDrop {
    fn drop(&mut self) {
        crate::simd::clear_upper_state();
    }
}

impl CholeskyFactor<'_> {
    /// Solves (L − σM) X = B in place for a block of right-hand sides.
    ///
    /// Inputs: `rhs` n by b. With `threads > 1` the columns are split into
    /// `threads` groups solved concurrently (the supernodal solve itself is
    /// sequential over supernodes, so column splitting is what scales).
    pub fn solve_in_place(&self, rhs: MatMut<'_, f64>, threads: usize) {
        let b = rhs.ncols();
        if b == 0 {
            return;
        }
        let sym = if self.ldlt {
            &self.pencil.symbolic
        } else {
            &self.pencil.llt_symbolic
        };
        let simplicial = match (self.ldlt, sym.raw()) {
            (false, SymbolicCholeskyRaw::Simplicial(s)) => Some(SimplicialFactor {
                col_ptr: s.col_ptr(),
                row_idx: s.row_idx(),
                values: &self.values,
                fwd: sym.perm().map(|p| p.arrays().0),
            }),
            _ => None,
        };
        let solve_one = |mut part: MatMut<'_, f64>| {
            let w = part.ncols();
            if let Some(f) = &simplicial {
                let mut scratch = vec![[0.0f64; LANES]; part.nrows()];
                let mut c0 = 0;
                while c0 < w {
                    let c = LANES.min(w - c0);
                    solve_block(f, part.rb_mut().subcols_mut(c0, c), &mut scratch);
                    c0 += c;
                }
                return;
            }
            let mut mem = MemBuffer::new(sym.solve_in_place_scratch::<f64>(w, Par::Seq));
            let _clear = ClearOnDrop;
            if self.ldlt {
                LdltRef::new(sym, &self.values).solve_in_place_with_conj(
                    Conj::No,
                    part,
                    Par::Seq,
                    MemStack::new(&mut mem),
                );
            } else {
                LltRef::new(sym, &self.values).solve_in_place_with_conj(
                    Conj::No,
                    part,
                    Par::Seq,
                    MemStack::new(&mut mem),
                );
            }
        };
        // a simplicial block solve reads the factor once per LANES columns:
        // split into groups of at least that width only
        let groups = if simplicial.is_some() {
            b.div_ceil(LANES)
        } else {
            b
        };
        let t = threads.max(1).min(groups);
        if t == 1 {
            solve_one(rhs);
            return;
        }
        // split into t contiguous column groups
        let mut parts: Vec<MatMut<'_, f64>> = Vec::with_capacity(t);
        let mut rest = rhs;
        for g in 0..t {
            let width = b * (g + 1) / t - b * g / t;
            let (head, tail) = rest.split_at_col_mut(width);
            parts.push(head);
            rest = tail;
        }
        rayon::scope(|s| {
            for part in parts {
                let solve_one = &solve_one;
                s.spawn(move |_| solve_one(part));
            }
        });
    }
}
