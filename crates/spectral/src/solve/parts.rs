//! A problem of several connected parts (L and M are block diagonal),
//! solved part by part: small parts completely and densely, large ones for
//! the pairs the merged list needs, merged and checked by the inertia of the
//! whole pencil.

use std::time::Instant;

use faer::Mat;
use heatseek_mesh::union_find::UnionFind;

use super::common::{fit_threads, pick_tau, signed_and_padded, MIN_TAU_GAP};
use super::joint::solve_joint;
use super::options::{EigenCount, EigenOptions, Eigenbasis, Method, SolveReport};
use crate::error::SpectralError;
use crate::factor::{par_of, Pencil};
use crate::inertia::count_below;
use crate::laplacian::LaplaceBeltrami;

/// Components up to this many unknowns are solved completely (all their
/// eigenpairs, densely) when a problem is split into its components.
pub(crate) const DENSE_COMPONENT: usize = 400;

/// Connected components of the graph of L's off-diagonal entries.
///
/// Input: `lower` n by n lower-triangular CSC. Output: the component of each
/// unknown (numbered in order of their smallest unknown) and their count.
pub(crate) fn components_of(lower: &faer::sparse::SparseColMat<usize, f64>) -> (Vec<usize>, usize) {
    let n = lower.nrows();
    let mut sets = UnionFind::new(n);
    let cp = lower.symbolic().col_ptr();
    let ri = lower.symbolic().row_idx();
    for j in 0..n {
        for &i in &ri[cp[j]..cp[j + 1]] {
            if i != j {
                sets.union(i as u32, j as u32);
            }
        }
    }
    let (labels, count) = sets.labels();
    (labels.into_iter().map(|l| l as usize).collect(), count)
}

/// The eigenproblem of one component: the unknowns `unknowns` (active
/// numbering of `lb`) as a problem of their own, all of them active.
pub(crate) fn component_problem(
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
pub(crate) fn solve_by_components(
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
        let (basis, r) = solve_part(&sub, &sub_opts(nc, Method::Dense))?;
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
        let (basis, r) = solve_part(&sub, &sub_opts(kc, Method::Auto))?;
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
    // the count returned: k, or the nearest real gap (a cluster of copies
    // of one eigenvalue kept or dropped whole)
    let Some(kept) = cluster_cut(&lambda, k, usable == n) else {
        return Ok(None);
    };
    let tv = Instant::now();
    let par = par_of(opts.threads.max(1));
    match pick_tau(&lambda, kept, guard) {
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
    // the `kept` smallest, as columns of the whole problem
    let k = kept;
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

/// Clusters kept at most to this many times the count asked for (beyond,
/// they are dropped whole).
pub(crate) const CLUSTER_KEEP: usize = 4;

/// How many of the merged eigenvalues to return when `k` are asked for: the
/// truncation is moved to a real gap (relative gap ≥ [`MIN_TAU_GAP`]), so
/// that a cluster of copies of one eigenvalue is kept or dropped whole.
///
/// Identical parts have identical spectra up to rounding, and the merged
/// list orders their copies of an eigenvalue by that rounding: cutting at
/// exactly k kept, in a scene of 300 identical icosahedra, about 101 of
/// the 900 copies of λ₁, so identical parts got different signatures
/// depending on where they were in the file. The cluster that straddles k
/// is kept whole when it ends within the computed list and within
/// [`CLUSTER_KEEP`] × k, else dropped whole.
///
/// Inputs: the merged eigenvalues, ascending, complete below their last;
/// `k`; whether they are the whole spectrum (its end is then a gap too).
/// Output: the count, or `None` when neither a gap after nor one before k
/// is there.
pub(crate) fn cluster_cut(lambda: &[f64], k: usize, whole: bool) -> Option<usize> {
    let c = lambda.len();
    if k >= c {
        return (k == c).then_some(c);
    }
    let real_gap = |g: usize| {
        if g == c {
            return whole;
        }
        let (lo, hi) = (lambda[g - 1], lambda[g]);
        (hi - lo) >= MIN_TAU_GAP * hi.abs().max(lo.abs()).max(f64::MIN_POSITIVE)
    };
    let limit = (CLUSTER_KEEP * k).min(if whole { c } else { c - 1 });
    (k.max(1)..=limit)
        .find(|&g| real_gap(g))
        .or_else(|| (1..k).rev().find(|&g| real_gap(g)))
}

/// A part's solve, as [`super::solve_eigen`] makes it for a problem of its
/// own (a part is connected: it is not split again).
fn solve_part(
    sub: &LaplaceBeltrami,
    opts: &EigenOptions,
) -> Result<(Eigenbasis, SolveReport), SpectralError> {
    let t_total = Instant::now();
    let (lower, diag, m) = sub.active_problem();
    let opts = fit_threads(m.len(), opts);
    solve_joint(sub, lower, diag, m, &opts, t_total)
}

#[cfg(test)]
mod tests {
    use crate::solve::parts::cluster_cut;

    #[test]
    fn the_cut_moves_to_a_real_gap_keeping_or_dropping_a_cluster_whole() {
        let l = [
            0.0,
            1.0,
            1.0,
            1.0 + 1e-12,
            1.0,
            1.0,
            1.0,
            1.0,
            1.0,
            1.0,
            2.0,
        ];
        let mut l = l.to_vec();
        l.sort_by(f64::total_cmp);
        // k = 4 inside the cluster of 1s (indices 1..10): kept, ends at 10
        assert_eq!(cluster_cut(&l, 4, false), Some(10));
        // k = 2: the cluster ends past 4k = 8, dropped: cut after the 0
        assert_eq!(cluster_cut(&l, 2, false), Some(1));
        // k on a real gap stays where it is
        assert_eq!(cluster_cut(&l, 1, false), Some(1));
        assert_eq!(cluster_cut(&l, 10, false), Some(10));
        // one value throughout: no gap unless the list is the whole spectrum
        let same = vec![3.0; 6];
        assert_eq!(cluster_cut(&same, 2, false), None);
        assert_eq!(cluster_cut(&same, 2, true), Some(6));
        // asked for more than there is
        assert_eq!(cluster_cut(&l, 20, false), None);
    }
}
