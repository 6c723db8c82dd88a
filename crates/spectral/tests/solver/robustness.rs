//! Determinism, degenerate input, dense cross-checks of the Krylov solver
//! and of the LDLᵀ inertia, intrinsic Delaunay, adaptive k, error cases.
#![allow(clippy::needless_range_loop)] // index loops mirror the math

use crate::common::{assert_basis, assert_quality, solve, solve_by};
use crate::common::{icosphere, rectangle, torus, union};
use heatseek_spectral::factor::Pencil;
use heatseek_spectral::inertia::count_below;
use heatseek_spectral::{
    solve_eigen, EigenCount, EigenOptions, LaplaceBeltrami, LaplacianOptions, Method, SolveReport,
    SpectralError,
};

fn jitter(v: &mut [[f64; 3]], amount: f64, seed: u64) {
    let mut rng = heatseek_spectral::rng::SplitMix64::new(seed);
    for p in v.iter_mut() {
        for x in p.iter_mut() {
            *x += amount * rng.uniform_pm1();
        }
    }
}

#[test]
fn two_solves_are_bit_identical() {
    let (v, f) = torus(60, 30, 1.0, 0.4);
    let lb = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).unwrap();
    let opts = EigenOptions {
        count: EigenCount::Fixed(40),
        method: Method::Krylov,
        ..Default::default()
    };
    let (a, _) = solve_eigen(&lb, &opts).unwrap();
    let (b, _) = solve_eigen(&lb, &opts).unwrap();
    assert_eq!(
        a.eigenvalues
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>(),
        b.eigenvalues
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    );
    for c in 0..40 {
        for i in 0..v.len() {
            assert_eq!(
                a.eigenvectors[(i, c)].to_bits(),
                b.eigenvectors[(i, c)].to_bits()
            );
        }
    }
    // two threads are not used on a problem this small: the report says one
    let opts2 = EigenOptions { threads: 2, ..opts };
    let (c, rep) = solve_eigen(&lb, &opts2).unwrap();
    assert!(v.len() < heatseek_spectral::factor::PARALLEL_MIN_UNKNOWNS);
    assert_eq!(rep.threads, 1);
    assert_eq!(a.eigenvalues, c.eigenvalues);
}

#[test]
fn two_threads_agree_with_one_above_the_parallel_bound() {
    // 260 × 64 = 16,640 vertices, above `PARALLEL_MIN_UNKNOWNS`
    let (v, f) = torus(260, 64, 1.0, 0.4);
    assert!(v.len() >= heatseek_spectral::factor::PARALLEL_MIN_UNKNOWNS);
    let lb = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).unwrap();
    let opts = EigenOptions {
        count: EigenCount::Fixed(40),
        method: Method::Krylov,
        ..Default::default()
    };
    let (a, ra) = solve_eigen(&lb, &opts).unwrap();
    assert_eq!(ra.threads, 1);
    // column-split solves and parallel products on exactly two threads,
    // however busy the cores are (the tests beside this one load them)
    let opts2 = EigenOptions {
        threads: 2,
        exact_threads: true,
        ..opts
    };
    let (c, rc) = solve_eigen(&lb, &opts2).unwrap();
    let (d, rd) = solve_eigen(&lb, &opts2).unwrap();
    assert_eq!((rc.threads, rd.threads), (2, 2));
    // bitwise reproducible for one thread count
    assert_eq!(c.eigenvalues, d.eigenvalues);
    // and the same spectrum as one thread's, to rounding
    for i in 0..40 {
        assert!(
            (a.eigenvalues[i] - c.eigenvalues[i]).abs() <= 1e-10 * a.eigenvalues[i].abs().max(1.0),
            "λ_{i}: {} against {}",
            c.eigenvalues[i],
            a.eigenvalues[i]
        );
    }
    assert!(rc.verified && ra.verified);
}

#[test]
fn degenerate_triangles_give_finite_output() {
    let (mut v, mut f) = rectangle(1.0, 1.0, 30, 30);
    // a zero-area triangle (collinear) and a needle, glued to the grid
    let n = v.len() as u32;
    v.push([0.5, 1.0, 0.0]); // duplicate position of an existing vertex
    v.push([0.25, 1.0 + 1e-13, 0.0]);
    f.push([0, 1, 2]); // collinear along the bottom edge: zero area
    f.push([n, n + 1, 30 * 31 + 15]);
    f.push([5, 5, 6]); // repeated vertex
                       // a needle with resolvable but tiny angles (~2e-8 rad): |cot| ~ 5e7 is
                       // clamped to cot_max = 1e6
    let m = v.len() as u32;
    v.push([2.0, 0.0, 0.0]);
    v.push([3.0, 0.0, 0.0]);
    v.push([2.5, 1e-8, 0.0]);
    f.push([m, m + 1, m + 2]);
    let lb = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).unwrap();
    assert!(lb.report.degenerate_faces >= 2, "{:?}", lb.report);
    assert!(lb.report.clamped_cotangents >= 2, "{:?}", lb.report);
    assert!(lb.stiffness.val().iter().all(|x| x.is_finite()));
    assert!(lb.mass.iter().all(|x| x.is_finite() && *x > 0.0));
    let (b, r) = solve_eigen(
        &lb,
        &EigenOptions {
            count: EigenCount::Fixed(20),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(r.clamped_cotangents + r.degenerate_faces > 0);
    assert!(b.eigenvalues.iter().all(|x| x.is_finite()));
    assert!((0..20).all(|c| (0..v.len()).all(|i| b.eigenvectors[(i, c)].is_finite())));
    assert_eq!(r.inertia_below, r.computed_below);
}

#[test]
fn krylov_matches_dense_and_inertia_matches_dense_counts() {
    let (mut v, f) = icosphere(3); // 642 vertices
    jitter(&mut v, 0.01, 7);
    let lopts = LaplacianOptions::default();
    let k = 60;
    let (lb, kr, rk) = solve_by(&v, &f, &lopts, k, Method::Krylov);
    let (_, de, rd) = solve_by(&v, &f, &lopts, k, Method::Dense);
    assert_eq!(rk.method, "krylov");
    assert_eq!(rd.method, "dense");
    assert_quality(&rk);
    assert_quality(&rd);
    assert_basis(&kr);
    for i in 0..k {
        let rel = (kr.eigenvalues[i] - de.eigenvalues[i]).abs() / de.eigenvalues[i].abs().max(1.0);
        assert!(
            rel < 1e-10,
            "{i}: {} vs {}",
            kr.eigenvalues[i],
            de.eigenvalues[i]
        );
    }
    // eigenvectors agree up to rotations inside (near-)degenerate clusters:
    // the first 16 (l = 0..3, followed by a gap) span the same space, so each
    // Krylov vector has unit M-norm projection onto the dense subspace
    let n = v.len();
    let m = 16;
    let mut worst = 0.0f64;
    for a in 0..m {
        let mut proj = 0.0;
        for c in 0..m {
            let mut s = 0.0;
            for i in 0..n {
                s += kr.eigenvectors[(i, a)] * kr.mass[i] * de.eigenvectors[(i, c)];
            }
            proj += s * s;
        }
        worst = worst.max((proj - 1.0).abs());
    }
    assert!(worst < 1e-8, "subspace mismatch {worst:e}");

    // Sylvester inertia from the unpivoted sparse LDL^T against dense counts
    let all = {
        let (_, d, _) = solve(
            &v,
            &f,
            &lopts,
            n,
            EigenOptions {
                method: Method::Dense,
                ..Default::default()
            },
        );
        d.eigenvalues
    };
    let (lower, diag, mass) = lb.active_problem();
    let pencil = Pencil::new(lower, diag, mass).unwrap();
    let lmax = all[n - 1];
    for t in 0..40 {
        // taus across the spectrum, including near-eigenvalue ones
        let tau = if t % 2 == 0 {
            lmax * (t as f64 + 0.5) / 40.0
        } else {
            all[(t * 15) % n] * (1.0 + 1e-7)
        };
        let got = count_below(&pencil, tau, faer::Par::Seq).expect("inertia");
        let expect = all.iter().filter(|&&l| l < got.tau).count();
        assert_eq!(got.negative, expect, "tau {tau}");
    }
}

#[test]
fn intrinsic_delaunay_makes_weights_nonnegative() {
    // a badly shaped mesh: grid with strongly displaced vertices in the plane
    let (mut v, f) = rectangle(1.0, 1.0, 24, 24);
    let mut rng = heatseek_spectral::rng::SplitMix64::new(3);
    for p in v.iter_mut() {
        if p[0] > 0.0 && p[0] < 1.0 && p[1] > 0.0 && p[1] < 1.0 {
            p[0] += 0.018 * rng.uniform_pm1();
            p[1] += 0.018 * rng.uniform_pm1();
        }
    }
    let plain = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).unwrap();
    assert!(
        plain.report.negative_weights > 0,
        "test mesh should have negative weights"
    );
    let lopts = LaplacianOptions {
        intrinsic_delaunay: true,
        ..Default::default()
    };
    let idt = LaplaceBeltrami::assemble(&v, &f, &lopts).unwrap();
    assert!(idt.report.intrinsic_flips > 0);
    assert_eq!(idt.report.negative_weights, 0);
    assert!((idt.report.area - plain.report.area).abs() < 1e-12 * plain.report.area);
    let (_, b, r) = solve(&v, &f, &lopts, 20, EigenOptions::default());
    assert_quality(&r);
    // flat square Neumann: pi^2 (m^2 + n^2) -> 0, pi^2, pi^2, 2 pi^2
    let pi2 = std::f64::consts::PI.powi(2);
    assert!((b.eigenvalues[1] / pi2 - 1.0).abs() < 2e-2);
    assert!((b.eigenvalues[3] / (2.0 * pi2) - 1.0).abs() < 2e-2);
}

#[test]
fn adaptive_count_and_bound() {
    let (v, f) = icosphere(4); // 2562 vertices, unit sphere
    let lb = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).unwrap();
    // keep every pair with exp(-lambda t) >= 1e-3 at t = 0.1: lambda <= 69.08,
    // i.e. l = 0..7 (l(l+1) = 56; l = 8 gives 72): 64 pairs
    let t_min = 0.1;
    let tol = 1e-3;
    let (b, r) = solve_eigen(
        &lb,
        &EigenOptions {
            count: EigenCount::Adaptive {
                t_min,
                tol,
                k_max: 500,
            },
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(b.eigenvalues.len(), 64);
    assert_quality(&r);
    let bound = r.truncation_bound.expect("bound");
    assert!(bound < tol, "{bound}");
    assert!(!r.truncated_by_k_max);
    assert!((-b.eigenvalues[63] * t_min).exp() >= tol);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let o = LaplacianOptions::default();
    assert_eq!(
        LaplaceBeltrami::assemble(&[], &[], &o).unwrap_err(),
        SpectralError::EmptyMesh
    );
    let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    assert!(matches!(
        LaplaceBeltrami::assemble(&v, &[[0, 1, 3]], &o),
        Err(SpectralError::IndexOutOfRange { .. })
    ));
    let w = [[0.0, f64::NAN, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    assert!(matches!(
        LaplaceBeltrami::assemble(&w, &[[0, 1, 2]], &o),
        Err(SpectralError::NonFiniteVertex { .. })
    ));
    let lb = LaplaceBeltrami::assemble(&v, &[[0, 1, 2]], &o).unwrap();
    assert!(matches!(
        solve_eigen(
            &lb,
            &EigenOptions {
                count: EigenCount::Fixed(5),
                ..Default::default()
            }
        ),
        Err(SpectralError::TooManyEigenpairs { .. })
    ));
    // one triangle, Dirichlet: every vertex is on the boundary
    let d = LaplacianOptions {
        boundary: heatseek_spectral::BoundaryCondition::Dirichlet,
        ..Default::default()
    };
    assert_eq!(
        LaplaceBeltrami::assemble(&v, &[[0, 1, 2]], &d).unwrap_err(),
        SpectralError::NoInteriorVertices
    );
    // and the tiny problem itself solves (dense path)
    let (b, r) = solve_eigen(
        &lb,
        &EigenOptions {
            count: EigenCount::Fixed(3),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(b.eigenvalues.len(), 3);
    assert!(b.eigenvalues[0].abs() < 1e-12);
    assert_eq!(r.method, "dense");
}

#[test]
fn inertia_detects_and_recovers_missed_pairs() {
    // drop 3 converged pairs after the first Krylov run (testing hook): the
    // inertia count must notice and a deflated run must find them again
    let (mut v, f) = icosphere(3);
    jitter(&mut v, 0.005, 11);
    let k = 30;
    let lopts = LaplacianOptions::default();
    let (_, b, r) = solve(
        &v,
        &f,
        &lopts,
        k,
        EigenOptions {
            method: Method::Krylov,
            debug_drop_pairs: 3,
            ..Default::default()
        },
    );
    assert_quality(&r);
    assert!(r.recoveries >= 1, "expected a recovery, report {r:?}");
    let (_, d, _) = solve_by(&v, &f, &lopts, k, Method::Dense);
    for i in 0..k {
        assert!(
            (b.eigenvalues[i] - d.eigenvalues[i]).abs() <= 1e-10 * d.eigenvalues[i].abs().max(1.0)
        );
    }
}

#[test]
fn identical_parts_with_many_fold_eigenvalues_verify() {
    // Seven identical spheres apart (a model of repeated parts, as the
    // Khronos sample InterpolationTest is at the working resolution): every
    // eigenvalue of one sphere comes seven times over its own 3-, 4- or
    // 5-fold icosahedral multiplicity, clusters of up to 35 equal values,
    // wider than the window after the k-th where τ of the inertia check is
    // looked for. A τ placed in a rounding-size gap inside a cluster is
    // within rounding of eigenvalues, where the LDLᵀ count is not reliable.
    // One joint Krylov run (the automatic method splits the parts).
    let one = icosphere(2); // 162 vertices
    let mut mesh = one.clone();
    for i in 1..7 {
        mesh = union(&mesh, &one, [3.0 * i as f64, 0.0, 0.0]);
    }
    let (_, b) = against_dense(&mesh, &LaplacianOptions::default(), 130, Method::Krylov);
    assert_eq!(b.eigenvalues.iter().filter(|l| l.abs() < 1e-8).count(), 7);
}

/// Solves `mesh` with `method` and densely as one problem, checks the first
/// and compares the two.
fn against_dense(
    mesh: &(Vec<[f64; 3]>, Vec<[u32; 3]>),
    lopts: &LaplacianOptions,
    k: usize,
    method: Method,
) -> (SolveReport, heatseek_spectral::Eigenbasis) {
    let (v, f) = mesh;
    let (_, b, r) = solve(
        v,
        f,
        lopts,
        k,
        EigenOptions {
            method,
            ..Default::default()
        },
    );
    assert_quality(&r);
    assert_basis(&b);
    let (_, d, _) = solve(
        v,
        f,
        lopts,
        k,
        EigenOptions {
            method: Method::Dense,
            ..Default::default()
        },
    );
    for i in 0..k {
        assert!(
            (b.eigenvalues[i] - d.eigenvalues[i]).abs() <= 1e-9 * d.eigenvalues[i].abs().max(1.0),
            "λ_{i}: {} against {}",
            b.eigenvalues[i],
            d.eigenvalues[i]
        );
    }
    (r, b)
}

/// The automatic method on a model of separate parts: solved part by part
/// (the residuals checked are then the parts', which are the whole
/// pencil's), against the dense solve of the whole.
fn parts_against_dense(
    mesh: &(Vec<[f64; 3]>, Vec<[u32; 3]>),
    lopts: &LaplacianOptions,
    k: usize,
) -> SolveReport {
    let (r, _) = against_dense(mesh, lopts, k, Method::Auto);
    assert_eq!(r.method, "components");
    r
}

#[test]
fn a_model_of_separate_parts_is_solved_part_by_part() {
    let lopts = LaplacianOptions::default();
    // seven identical parts, every one small enough to be solved completely
    let one = icosphere(2);
    let mut spheres = one.clone();
    for i in 1..7 {
        spheres = union(&spheres, &one, [3.0 * i as f64, 0.0, 0.0]);
    }
    let r = parts_against_dense(&spheres, &lopts, 130);
    assert_eq!(r.krylov_runs, 0, "all parts dense: {r:?}");
    // one large part (642 unknowns, by Krylov, its count bounded by the
    // small parts' spectra) and thirty small ones of another size
    let mut mixed = icosphere(3);
    let small = icosphere(1);
    for i in 0..30 {
        let mut part = small.clone();
        let s = 0.3 + 0.02 * i as f64;
        part.0
            .iter_mut()
            .for_each(|p| p.iter_mut().for_each(|x| *x *= s));
        mixed = union(&mixed, &part, [3.0 + i as f64, 0.0, 0.0]);
    }
    let r = parts_against_dense(&mixed, &lopts, 130);
    assert!(r.krylov_runs >= 1, "the large part by Krylov: {r:?}");
    // Dirichlet: parts with their boundary vertices removed
    let dirichlet = LaplacianOptions {
        boundary: heatseek_spectral::BoundaryCondition::Dirichlet,
        ..Default::default()
    };
    let plate = rectangle(1.0, 1.0, 12, 12);
    let mut plates = plate.clone();
    for i in 1..4 {
        plates = union(&plates, &plate, [2.0 * i as f64, 0.0, 0.0]);
    }
    parts_against_dense(&plates, &dirichlet, 60);
    // ten identical parts of one unknown each under Dirichlet (a hexagon
    // fan around one interior vertex): the whole spectrum is one value,
    // so there is no gap for τ; computed completely, nothing is missing
    let fan = (
        std::iter::once([0.0, 0.0, 0.0])
            .chain((0..6).map(|i| {
                let a = i as f64 * std::f64::consts::PI / 3.0;
                [a.cos(), a.sin(), 0.0]
            }))
            .collect::<Vec<_>>(),
        (0..6u32)
            .map(|i| [0, 1 + i, 1 + (i + 1) % 6])
            .collect::<Vec<_>>(),
    );
    let mut fans = fan.clone();
    for i in 1..10 {
        fans = union(&fans, &fan, [5.0 * i as f64, 0.0, 0.0]);
    }
    for k in [5, 10] {
        let r = parts_against_dense(&fans, &dirichlet, k);
        assert_eq!((r.inertia_below, r.computed_below), (10, 10));
    }
}

#[test]
fn spectrum_slicing_matches_single_shift() {
    let (v, f) = icosphere(4); // 2562 vertices
    let lopts = LaplacianOptions::default();
    let k = 100;
    let (_, one, r1) = solve(
        &v,
        &f,
        &lopts,
        k,
        EigenOptions {
            method: Method::Krylov,
            slices: 1,
            ..Default::default()
        },
    );
    let (_, two, r2) = solve(
        &v,
        &f,
        &lopts,
        k,
        EigenOptions {
            method: Method::Krylov,
            slices: 2,
            ..Default::default()
        },
    );
    assert_quality(&r1);
    assert_quality(&r2);
    assert_eq!(r2.slices, 2, "{r2:?}");
    assert_basis(&two);
    for i in 0..k {
        assert!(
            (one.eigenvalues[i] - two.eigenvalues[i]).abs()
                <= 1e-10 * one.eigenvalues[i].abs().max(1.0)
        );
    }
}

/// The spectral stage is scale-free: the same mesh at scales 1e-4 to 1e4,
/// and far from the origin, gives the same area-normalized eigenvalues λ·A
/// to 1e-8 (a mesh a few millimetres across once stopped converging: 35 of
/// 208 Ritz pairs after 200 restarts).
#[test]
fn eigenvalues_do_not_depend_on_units_or_position() {
    let (v0, f) = torus(48, 20, 1.0, 0.35);
    // an asymmetric torus: no degenerate eigenvalues to blur the comparison
    let v0: Vec<[f64; 3]> = v0
        .iter()
        .map(|p| [p[0] * (1.0 + 0.2 * p[1]), p[1], p[2] + 0.1 * p[0] * p[0]])
        .collect();
    let opts = EigenOptions {
        count: EigenCount::Fixed(60),
        method: Method::Krylov,
        ..Default::default()
    };
    let normalized = |scale: f64, offset: f64| -> Vec<f64> {
        let v: Vec<[f64; 3]> = v0
            .iter()
            .map(|p| p.map(|x| x * scale + offset * scale))
            .collect();
        let lb = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).unwrap();
        let (basis, report) = solve_eigen(&lb, &opts).unwrap();
        assert!(
            report.verified,
            "scale {scale:e}, offset {offset}: {report:?}"
        );
        let area: f64 = basis.mass.iter().sum();
        // eigenvectors are M-orthonormal in the mesh's own units
        let phi0: f64 = (0..v.len())
            .map(|i| basis.mass[i] * basis.eigenvectors[(i, 1)].powi(2))
            .sum();
        assert!((phi0 - 1.0).abs() < 1e-9, "φ_1ᵀMφ_1 = {phi0}");
        basis.eigenvalues.iter().map(|l| l * area).collect()
    };
    let reference = normalized(1.0, 0.0);
    for (scale, offset) in [
        (1e-4, 0.0),
        (1.3e-2, 0.0),
        (1e-3, 0.0),
        (1e4, 0.0),
        (1e-4, 1e3),
        (1e4, 1e3),
    ] {
        let got = normalized(scale, offset);
        for (j, (a, b)) in got.iter().zip(&reference).enumerate().skip(1) {
            assert!(
                ((a - b) / b).abs() < 1e-8,
                "scale {scale:e}, offset {offset}: λ_{j}·A = {a} against {b}"
            );
        }
    }
}

/// The shift-invert solves of a small problem go through the blocked
/// simplicial kernel (`trisolve`): every block width, padded or split into
/// several passes, on one thread and two, solves (L − σM) X = B.
#[test]
fn blocked_simplicial_solve_solves_the_shifted_system() {
    let (mut v, f) = torus(30, 20, 1.0, 0.35); // 600 vertices
    jitter(&mut v, 0.01, 11);
    let lb = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).expect("assemble");
    let (lower, diag, mass) = lb.active_problem();
    let pencil = Pencil::new(lower, diag, mass).unwrap();
    assert!(
        !pencil.llt_supernodal(),
        "a 600-unknown factor is simplicial"
    );
    let n = pencil.n();
    let sigma = -0.05 * pencil.mass.iter().sum::<f64>().recip();
    let chol = pencil.cholesky(sigma, faer::Par::Seq).unwrap();
    // y = (L − σM) x from the stored lower triangle
    let apply = |x: faer::MatRef<'_, f64>| {
        let a = pencil.lower.as_ref();
        let (cp, ri, av) = (a.symbolic().col_ptr(), a.symbolic().row_idx(), a.val());
        let mut y = faer::Mat::<f64>::zeros(n, x.ncols());
        for c in 0..x.ncols() {
            for j in 0..n {
                y[(j, c)] -= sigma * pencil.mass[j] * x[(j, c)];
                for p in cp[j]..cp[j + 1] {
                    let i = ri[p];
                    y[(i, c)] += av[p] * x[(j, c)];
                    if i != j {
                        y[(j, c)] += av[p] * x[(i, c)];
                    }
                }
            }
        }
        y
    };
    for b in [1usize, 3, 8, 11, 16] {
        for threads in [1usize, 2] {
            let rhs = faer::Mat::<f64>::from_fn(n, b, |i, c| {
                ((i * 7919 + c * 104_729) % 1000) as f64 / 500.0 - 1.0
            });
            let mut x = rhs.clone();
            chol.solve_in_place(x.as_mut(), threads);
            let r = apply(x.as_ref()) - &rhs;
            for c in 0..b {
                let rel = r.col(c).norm_l2() / rhs.col(c).norm_l2();
                assert!(rel < 1e-12, "b {b} threads {threads} column {c}: {rel:e}");
            }
        }
    }
}

/// An icosphere with every `every`-th face split at a point `eps` (in
/// barycentric weight) from its first corner: two needles per split face,
/// edges of relative length ~eps, a huge λ_max (as a re-triangulated or CAD
/// mesh has), no T-junctions.
fn needled_sphere(eps: f64, every: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let (mut v, f) = icosphere(3);
    jitter(&mut v, 0.01, 5);
    let mut faces = Vec::new();
    for (n, t) in f.iter().enumerate() {
        if n % every != 0 {
            faces.push(*t);
            continue;
        }
        let [a, b, c] = t.map(|x| x as usize);
        let p: [f64; 3] =
            std::array::from_fn(|d| (1.0 - 2.0 * eps) * v[a][d] + eps * v[b][d] + eps * v[c][d]);
        let m = v.len() as u32;
        v.push(p);
        let [a, b, c] = *t;
        faces.extend([[a, b, m], [b, c, m], [c, a, m]]);
    }
    (v, faces)
}

#[test]
fn needle_triangles_are_verified_after_one_refinement() {
    // Needles (edges 1e-6 of the others) make λ_max huge: Ritz pairs
    // converged in the shift-invert operator miss the pencil's residual
    // tolerance by up to λ_max/λ (3.8e-5 here without refinement, as on
    // re-triangulated real models), and one subspace-iteration step with
    // the kept factor must bring every pair under it.
    let (v, f) = needled_sphere(1e-6, 1);
    let lb = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).unwrap();
    let k = 40;
    let opts = EigenOptions {
        count: EigenCount::Fixed(k),
        method: Method::Krylov,
        ..Default::default()
    };
    let (_, raw) = solve_eigen(
        &lb,
        &EigenOptions {
            max_refinements: 0,
            ..opts
        },
    )
    .unwrap();
    assert!(!raw.verified && raw.residual > 1e-7, "{raw:?}");
    let (b, r) = solve_eigen(&lb, &opts).unwrap();
    assert_eq!(r.refinements, 1, "{r:?}");
    assert_quality(&r);
    assert!(r.residual < 1e-9, "{r:?}");
    // The same eigenvalues from another start block and shift (the dense
    // solver is no reference here: with the needles' cotangent weights near
    // 1e7 its M^-1/2 L M^-1/2 loses λ_0 = 0 in rounding, giving 1.99).
    let (c, r2) = solve_eigen(
        &lb,
        &EigenOptions {
            seed: opts.seed.wrapping_add(99),
            shift: heatseek_spectral::Shift::Fixed(-5.0),
            ..opts
        },
    )
    .unwrap();
    assert!(r2.verified, "{r2:?}");
    // Rounding in L, whose needles' weights are ~1e7, limits them to about
    // 1e-9 (λ_0 = 0 comes out near 1e-9: compared on the scale of λ_1).
    for i in 0..k {
        let scale = c.eigenvalues[i].abs().max(c.eigenvalues[1]);
        assert!(
            (b.eigenvalues[i] - c.eigenvalues[i]).abs() <= 1e-8 * scale,
            "λ_{i}: {} vs {}",
            b.eigenvalues[i],
            c.eigenvalues[i]
        );
    }
    // A mesh without needles needs no refinement.
    let (mut v, f) = icosphere(3);
    jitter(&mut v, 0.01, 5);
    let lb = LaplaceBeltrami::assemble(&v, &f, &LaplacianOptions::default()).unwrap();
    let (_, r) = solve_eigen(&lb, &opts).unwrap();
    assert!(r.verified);
    assert_eq!(r.refinements, 0, "{r:?}");
}

/// The heat kernel signature Σ_j e^(−λ_j t) φ_j(x)² at vertex `x`.
fn hks_at(b: &heatseek_spectral::Eigenbasis, x: usize, t: f64) -> f64 {
    (0..b.eigenvalues.len())
        .map(|j| (-b.eigenvalues[j] * t).exp() * b.eigenvectors[(x, j)].powi(2))
        .sum()
}

#[test]
fn identical_parts_get_identical_signatures_the_cluster_kept_whole() {
    // 40 identical icosahedra of radius ½ (12 unknowns each, solved densely
    // part by part) beside a unit sphere: 41 zero eigenvalues, the
    // sphere's λ ≈ 2 (3 times) and 6 (5 times), then λ₁ of the icosahedra
    // 120 times. k = 100 falls inside that cluster; a cut at exactly k
    // kept copies of λ₁ for some icosahedra and not for others
    let mut ico = icosphere(0);
    ico.0
        .iter_mut()
        .for_each(|p| p.iter_mut().for_each(|x| *x *= 0.5));
    let mut scene = icosphere(2);
    for i in 0..40 {
        scene = union(&scene, &ico, [3.0 + 1.5 * i as f64, 0.0, 0.0]);
    }
    let (_, b, r) = solve(
        &scene.0,
        &scene.1,
        &LaplacianOptions::default(),
        100,
        EigenOptions::default(),
    );
    assert_eq!(r.method, "components");
    assert_quality(&r);
    assert_basis(&b);
    let k = b.eigenvalues.len();
    assert!(
        k >= 169,
        "the cluster straddling k = 100 is kept: {k} pairs"
    );
    let last = b.eigenvalues[k - 1];
    assert!(
        (b.eigenvalues[100] - last).abs() <= 1e-6 * last,
        "the last pair is the cluster's"
    );
    // every icosahedron's first vertex (they follow the sphere's 162)
    for t in [0.1, 1.0, 10.0] {
        let h: Vec<f64> = (0..40).map(|i| hks_at(&b, 162 + 12 * i, t)).collect();
        for (i, x) in h.iter().enumerate() {
            assert!(
                (x - h[0]).abs() <= 1e-9 * h[0].abs(),
                "t = {t}: icosahedron {i} has HKS {x}, the first {}",
                h[0]
            );
        }
    }
}
