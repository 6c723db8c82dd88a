//! Deterministic assembly of sparse symmetric matrices in compressed sparse
//! column form (faer's `SparseColMat<usize, f64>`).
//!
//! Triplets are bucketed by column with a stable counting sort, then each
//! column is stably sorted by row and duplicates are summed in input order,
//! so the floating-point result is a pure function of the input order.

use faer::sparse::{SparseColMat, SymbolicSparseColMat};

/// Builds an `n` by `n` CSC matrix from triplets `(row, col, value)`.
///
/// Inputs: `n` dimension, `rows`/`cols`/`vals` triplet arrays of equal
/// length (indices < n). Every column gets an explicit diagonal entry (0 if
/// absent) so that a shift can later be added in place.
pub fn assemble_csc(
    n: usize,
    rows: &[usize],
    cols: &[usize],
    vals: &[f64],
) -> SparseColMat<usize, f64> {
    debug_assert!(rows.len() == cols.len() && cols.len() == vals.len());
    // counting sort by column (+ one diagonal slot per column)
    let mut count = vec![0usize; n + 1];
    for &c in cols {
        count[c + 1] += 1;
    }
    for c in 0..n {
        count[c + 1] += 1; // diagonal placeholder
    }
    for c in 0..n {
        count[c + 1] += count[c];
    }
    let total = count[n];
    let mut next = count.clone();
    let mut tmp_r = vec![0usize; total];
    let mut tmp_v = vec![0.0f64; total];
    // diagonal placeholder first so that it precedes real diagonal entries
    // (adding 0.0 first does not change any sum)
    for c in 0..n {
        tmp_r[next[c]] = c;
        tmp_v[next[c]] = 0.0;
        next[c] += 1;
    }
    for t in 0..cols.len() {
        let c = cols[t];
        tmp_r[next[c]] = rows[t];
        tmp_v[next[c]] = vals[t];
        next[c] += 1;
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(total);
    let mut values = Vec::with_capacity(total);
    col_ptr.push(0usize);
    let mut perm: Vec<usize> = Vec::new();
    for c in 0..n {
        let (a, b) = (count[c], count[c + 1]);
        perm.clear();
        perm.extend(a..b);
        perm.sort_by_key(|&p| tmp_r[p]); // stable: keeps input order of duplicates
        let mut last = usize::MAX;
        for &p in &perm {
            if tmp_r[p] == last {
                *values.last_mut().expect("nonempty") += tmp_v[p];
            } else {
                last = tmp_r[p];
                row_idx.push(last);
                values.push(tmp_v[p]);
            }
        }
        col_ptr.push(row_idx.len());
    }
    let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    SparseColMat::new(symbolic, values)
}

/// Lower triangle (row ≥ col) of the principal submatrix of `a` on the
/// `active` indices, renumbered `0..active.len()`, plus the position of each
/// column's diagonal entry in the value array.
///
/// Inputs: `a` n by n CSC with sorted columns and explicit diagonal,
/// `active_index[v]` = new index of vertex v or `usize::MAX` if removed.
pub fn lower_principal_submatrix(
    a: &SparseColMat<usize, f64>,
    active: &[usize],
    active_index: &[usize],
) -> (SparseColMat<usize, f64>, Vec<usize>) {
    let m = active.len();
    let a = a.as_ref();
    let cp = a.symbolic().col_ptr();
    let ri = a.symbolic().row_idx();
    let av = a.val();
    let mut col_ptr = Vec::with_capacity(m + 1);
    let mut row_idx = Vec::new();
    let mut values = Vec::new();
    let mut diag = Vec::with_capacity(m);
    col_ptr.push(0usize);
    for (jn, &j) in active.iter().enumerate() {
        // rows are sorted in the old numbering; the renumbering is monotone,
        // so the new rows stay sorted
        let mut has_diag = false;
        for p in cp[j]..cp[j + 1] {
            let i = ri[p];
            let inew = active_index[i];
            if inew == usize::MAX || inew < jn {
                continue;
            }
            if inew == jn {
                has_diag = true;
                diag.push(row_idx.len());
            }
            row_idx.push(inew);
            values.push(av[p]);
        }
        if !has_diag {
            // keep the invariant "diagonal present" (cannot happen for
            // matrices from `assemble_csc`, kept for safety)
            let pos = col_ptr[jn];
            row_idx.insert(pos, jn);
            values.insert(pos, 0.0);
            diag.push(pos);
        }
        col_ptr.push(row_idx.len());
    }
    let symbolic = SymbolicSparseColMat::new_checked(m, m, col_ptr, None, row_idx);
    (SparseColMat::new(symbolic, values), diag)
}
