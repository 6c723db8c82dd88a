//! Analytic spectra: sphere, flat rectangle (Neumann and Dirichlet), two
//! disjoint spheres, torus.
#![allow(clippy::needless_range_loop)] // index loops mirror the math

use crate::common::{assert_basis, assert_quality, solve};
use crate::common::{icosphere, rectangle, torus, union};
use heatseek_spectral::{BoundaryCondition, EigenOptions, LaplacianOptions, MassKind, Method};
use std::f64::consts::PI;

/// Unit icosphere with 10,242 vertices: eigenvalues l(l+1) with
/// multiplicity 2l+1. Observed relative discretization error (lumped mass):
/// grows like l²h²; printed by the test.
#[test]
fn icosphere_spherical_harmonics() {
    let (v, f) = icosphere(5);
    assert!(v.len() >= 10_000);
    let k = 100; // l = 0..9 fill 100 eigenvalues exactly
    let (_, b, r) = solve(
        &v,
        &f,
        &LaplacianOptions::default(),
        k,
        EigenOptions::default(),
    );
    assert_quality(&r);
    assert_basis(&b);
    assert!(b.eigenvalues[0].abs() < 1e-9);
    let mut idx = 0;
    let mut worst = 0.0f64;
    for l in 0..10usize {
        let exact = (l * (l + 1)) as f64;
        for _ in 0..(2 * l + 1) {
            let lam = b.eigenvalues[idx];
            if l > 0 {
                let rel = (lam - exact).abs() / exact;
                worst = worst.max(rel);
                // the error grows like l(l+1) h^2; the eigenvalue also lies
                // in its own multiplicity group (closer to l(l+1) than to
                // the neighbouring levels)
                assert!(
                    rel < 1.5e-4 * exact,
                    "l = {l}: {lam} vs {exact} (rel {rel:e})"
                );
                let below = ((l - 1) * l) as f64;
                let above = ((l + 1) * (l + 2)) as f64;
                assert!(lam > 0.5 * (below + exact) && lam < 0.5 * (exact + above));
            }
            idx += 1;
        }
        println!("l = {l}: {:?}", &b.eigenvalues[idx - (2 * l + 1)..idx]);
    }
    println!("icosphere(5) max relative error over l = 1..9: {worst:e}");
}

fn rect_exact(a: f64, bb: f64, dirichlet: bool, count: usize) -> Vec<f64> {
    let start = if dirichlet { 1 } else { 0 };
    let mut e = Vec::new();
    for m in start..40 {
        for n in start..40 {
            e.push(PI * PI * ((m * m) as f64 / (a * a) + (n * n) as f64 / (bb * bb)));
        }
    }
    e.sort_by(|x, y| x.total_cmp(y));
    e.truncate(count);
    e
}

#[test]
fn rectangle_neumann_and_dirichlet() {
    let (a, bb) = (2.0, 1.0);
    let (v, f) = rectangle(a, bb, 120, 60);
    for (bc, dirichlet) in [
        (BoundaryCondition::Neumann, false),
        (BoundaryCondition::Dirichlet, true),
    ] {
        let k = 30;
        let lopts = LaplacianOptions {
            boundary: bc,
            ..Default::default()
        };
        let (lb, b, r) = solve(&v, &f, &lopts, k, EigenOptions::default());
        assert_quality(&r);
        assert_basis(&b);
        let exact = rect_exact(a, bb, dirichlet, k);
        let mut worst = 0.0f64;
        for i in 0..k {
            if exact[i] == 0.0 {
                assert!(b.eigenvalues[i].abs() < 1e-9);
                continue;
            }
            let rel = (b.eigenvalues[i] - exact[i]).abs() / exact[i];
            worst = worst.max(rel);
        }
        println!("rectangle {a}x{bb} 120x60 {bc:?}: max rel error over {k}: {worst:e}");
        assert!(worst < 8e-3, "{bc:?}: {worst:e}");
        if dirichlet {
            // boundary rows are zero
            for (vi, &isb) in lb.boundary.iter().enumerate() {
                if isb {
                    assert!((0..k).all(|c| b.eigenvectors[(vi, c)] == 0.0));
                }
            }
            assert_eq!(r.n, v.len() - lb.report.boundary_vertices);
        }
    }
}

#[test]
fn two_disjoint_spheres_have_two_zero_eigenvalues() {
    let s = icosphere(3);
    let (v, f) = union(&s, &s, [3.0, 0.0, 0.0]);
    let (_, b, r) = solve(
        &v,
        &f,
        &LaplacianOptions::default(),
        20,
        EigenOptions {
            method: Method::Krylov,
            ..Default::default()
        },
    );
    assert_quality(&r);
    assert_basis(&b);
    let zeros = b.eigenvalues.iter().filter(|l| l.abs() < 1e-8).count();
    assert_eq!(zeros, 2, "{:?}", &b.eigenvalues[..4]);
    // then the l = 1 eigenvalue of both spheres: multiplicity 6
    for i in 2..8 {
        assert!(
            (b.eigenvalues[i] - 2.0).abs() < 2e-2,
            "{}",
            b.eigenvalues[i]
        );
    }
    assert!(b.eigenvalues[8] > 5.0);
}

#[test]
fn torus_and_voronoi_mass() {
    let (v, f) = torus(120, 40, 1.0, 0.35);
    for mass in [MassKind::Lumped, MassKind::Voronoi] {
        let lopts = LaplacianOptions {
            mass,
            ..Default::default()
        };
        let (_, b, r) = solve(&v, &f, &lopts, 60, EigenOptions::default());
        assert_quality(&r);
        assert_basis(&b);
        // the flat-torus-like lowest mode along the big circle: lambda ~ 1/R_eff^2
        assert!(
            b.eigenvalues[1] > 0.3 && b.eigenvalues[1] < 1.5,
            "{}",
            b.eigenvalues[1]
        );
    }
}
