//! Solves A X = B with a simplicial Cholesky factor (A = Pᵀ L Lᵀ P) in
//! blocks of eight right-hand sides stored row by row.
//!
//! The shift-invert operator of the Krylov run solves with one factor a few
//! hundred times, eight columns at a time. faer's simplicial solve walks the
//! factor once per group of four columns, and each update touches four
//! separate columns. Here the eight columns of a block are interleaved
//! (row i holds the eight values x[i, 0..8] next to each other), so the
//! factor is read once per block and every nonzero L[i, j] updates eight
//! contiguous values: one or two vector operations.
//!
//! Measured on the working mesh of TOSCA cat0 (3,997 unknowns, factor of
//! 69k entries, the 544 solves of k = 130): 0.054 s against 0.094 s with
//! faer's simplicial solve and 0.175 s with its supernodal one. On the
//! original meshes (k = 200, one thread) the solves of the 10k-vertex rocker
//! arm went from 0.44–0.52 s to 0.19–0.22 s, those of the 28k-vertex cat0
//! from 1.32–1.43 s to 0.64–0.68 s.

/// Right-hand sides per pass.
pub const LANES: usize = 8;

/// A lower-triangular factor L in CSC form whose first entry in each column
/// is the diagonal, with the fill-reducing permutation P of A = Pᵀ L Lᵀ P
/// (faer's convention: (P x)[i] = x[fwd[i]]).
pub struct SimplicialFactor<'a> {
    /// n + 1 column pointers of L
    pub col_ptr: &'a [usize],
    /// row index of each stored entry (the diagonal first in each column)
    pub row_idx: &'a [usize],
    /// value of each stored entry
    pub values: &'a [f64],
    /// `fwd[i]`: the original index of permuted row i (`None`: identity)
    pub fwd: Option<&'a [usize]>,
}

/// Solves A X = B in place for an n by b column-major block B (b ≤
/// [`LANES`]; fewer lanes are padded with zeros).
///
/// Inputs: the factor, `rhs` n by b, `scratch` at least n rows of
/// [`LANES`] values. Output: `rhs` overwritten by X.
pub fn solve_block(
    f: &SimplicialFactor<'_>,
    rhs: faer::MatMut<'_, f64>,
    scratch: &mut [[f64; LANES]],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { solve_block_avx2(f, rhs, scratch) };
            return;
        }
    }
    solve_block_generic(f, rhs, scratch);
}

// The AVX2 copy is a function of its own over the `#[inline(always)]`
// body (as in `verify::sym_spmm`): a shared helper taking a closure does not
// work, because the closure is compiled outside the `target_feature` frame
// (checked in the disassembly: the helper only jumped to SSE2 code).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn solve_block_avx2(
    f: &SimplicialFactor<'_>,
    rhs: faer::MatMut<'_, f64>,
    scratch: &mut [[f64; LANES]],
) {
    solve_block_generic(f, rhs, scratch);
}

#[inline(always)]
fn solve_block_generic(
    f: &SimplicialFactor<'_>,
    mut rhs: faer::MatMut<'_, f64>,
    scratch: &mut [[f64; LANES]],
) {
    let n = rhs.nrows();
    let b = rhs.ncols();
    assert!(b <= LANES && scratch.len() >= n && f.col_ptr.len() == n + 1);
    let x = &mut scratch[..n];
    // gather: x = P B, interleaved
    for (i, xi) in x.iter_mut().enumerate() {
        let src = f.fwd.map_or(i, |p| p[i]);
        *xi = [0.0; LANES];
        for c in 0..b {
            xi[c] = rhs[(src, c)];
        }
    }
    let (cp, ri, lv) = (f.col_ptr, f.row_idx, f.values);
    // forward: L y = P B, column by column (y_j final once column j is
    // reached, then scattered into the rows below)
    for j in 0..n {
        let (p0, p1) = (cp[j], cp[j + 1]);
        let d = 1.0 / lv[p0];
        let mut xj = x[j];
        for v in xj.iter_mut() {
            *v *= d;
        }
        x[j] = xj;
        for p in p0 + 1..p1 {
            let l = lv[p];
            let xi = &mut x[ri[p]];
            for c in 0..LANES {
                xi[c] -= l * xj[c];
            }
        }
    }
    // backward: Lᵀ z = y, column j of L is row j of Lᵀ (a dot product with
    // the rows below, already final)
    for j in (0..n).rev() {
        let (p0, p1) = (cp[j], cp[j + 1]);
        let mut s = x[j];
        for p in p0 + 1..p1 {
            let l = lv[p];
            let xi = &x[ri[p]];
            for c in 0..LANES {
                s[c] -= l * xi[c];
            }
        }
        let d = 1.0 / lv[p0];
        for v in s.iter_mut() {
            *v *= d;
        }
        x[j] = s;
    }
    // scatter: X = Pᵀ z
    for (i, xi) in x.iter().enumerate() {
        let dst = f.fwd.map_or(i, |p| p[i]);
        for c in 0..b {
            rhs[(dst, c)] = xi[c];
        }
    }
}
