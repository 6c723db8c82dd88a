//! Needle triangles and rows of next to no mass (CAD exports): the dense
//! solve's shift-invert against the Krylov solve.

use crate::common::{assert_basis, assert_quality, rectangle, solve_by};
use heatseek_spectral::{LaplaceBeltrami, LaplacianOptions, Method};

#[test]
fn needle_triangles_and_tiny_masses_are_solved_densely_to_the_tolerance() {
    // A 14 × 14 plate (the dense solve) with strips of needle triangles
    // 1e-9 wide: vertex masses over eight orders of magnitude, as on CAD
    // exports. The eigen-decomposition of M^{-½} L M^{-½}
    // gave the low pairs residuals of 1e-3 to 1e-1 on such CAD meshes;
    // the shift-inverted one must pass the tolerance and agree with Krylov.
    let (mut v, f) = rectangle(1.0, 1.0, 14, 14);
    // the two columns (and rows) beside the middle one moved to within
    // 1e-9 of it: its vertices keep only needle triangles around them
    for d in 0..2 {
        let mut xs: Vec<f64> = v.iter().map(|p| p[d]).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        let m = xs.len() / 2;
        let (before, mid, after) = (xs[m - 1], xs[m], xs[m + 1]);
        for p in v.iter_mut() {
            if (p[d] - before).abs() < 1e-12 {
                p[d] = mid - 1e-9;
            } else if (p[d] - after).abs() < 1e-12 {
                p[d] = mid + 1e-9;
            }
        }
    }
    let lopts = LaplacianOptions::default();
    let lb = LaplaceBeltrami::assemble(&v, &f, &lopts).unwrap();
    let (lo, hi) = lb
        .mass
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &m| (a.min(m), b.max(m)));
    assert!(hi / lo > 1e6, "mass ratio {:e}", hi / lo);
    let k = 40;
    let (_, d, rd) = solve_by(&v, &f, &lopts, k, Method::Dense);
    assert_eq!(rd.method, "dense");
    assert_quality(&rd);
    assert_basis(&d);
    let (_, kr, rk) = solve_by(&v, &f, &lopts, k, Method::Krylov);
    assert_quality(&rk);
    for i in 0..k {
        assert!(
            // (the zero eigenvalue is rounding of L's 1e9 weights: 1e-9)
            (d.eigenvalues[i] - kr.eigenvalues[i]).abs() <= 1e-8 * kr.eigenvalues[i].abs().max(1.0),
            "λ_{i}: dense {} against Krylov {}",
            d.eigenvalues[i],
            kr.eigenvalues[i]
        );
    }
}
