//! Helpers shared by the integration tests.
#![allow(dead_code)]

use heatseek_mesh::shapes;

/// A mesh as plain arrays (#V by 3 positions, #F by 3 indices).
pub type MeshArrays = (Vec<[f64; 3]>, Vec<[u32; 3]>);

/// Unit icosphere, 10·4^s + 2 vertices (s = 5: 10,242).
pub fn icosphere(subdivisions: u32) -> MeshArrays {
    let m = shapes::icosphere(1.0, subdivisions);
    (m.vertices, m.faces)
}

/// Flat a × b rectangle, nx × ny cells (alternating diagonals).
pub fn rectangle(a: f64, b: f64, nx: usize, ny: usize) -> MeshArrays {
    let m = shapes::rectangle(a, b, nx, ny);
    (m.vertices, m.faces)
}

/// Torus of major radius `big_r` and minor radius `r` on an nu × nv grid.
pub fn torus(nu: usize, nv: usize, big_r: f64, r: f64) -> MeshArrays {
    let m = shapes::torus(big_r, r, nu, nv);
    (m.vertices, m.faces)
}

/// Disjoint union of two meshes (the second translated by `offset`).
pub fn union(a: &MeshArrays, b: &MeshArrays, offset: [f64; 3]) -> MeshArrays {
    let mut v = a.0.clone();
    let base = v.len() as u32;
    v.extend(
        b.0.iter()
            .map(|p| [p[0] + offset[0], p[1] + offset[1], p[2] + offset[2]]),
    );
    let mut f = a.1.clone();
    f.extend(b.1.iter().map(|t| t.map(|i| i + base)));
    (v, f)
}

use heatseek_spectral::{
    solve_eigen, EigenCount, EigenOptions, Eigenbasis, LaplaceBeltrami, LaplacianOptions,
    SolveReport,
};

pub fn solve(
    v: &[[f64; 3]],
    f: &[[u32; 3]],
    lopts: &LaplacianOptions,
    k: usize,
    eopts: EigenOptions,
) -> (LaplaceBeltrami, Eigenbasis, SolveReport) {
    let lb = LaplaceBeltrami::assemble(v, f, lopts).expect("assemble");
    let (b, r) = solve_eigen(
        &lb,
        &EigenOptions {
            count: EigenCount::Fixed(k),
            ..eopts
        },
    )
    .expect("solve");
    (lb, b, r)
}

/// [`solve`] by `method`, the other options their defaults.
pub fn solve_by(
    v: &[[f64; 3]],
    f: &[[u32; 3]],
    lopts: &LaplacianOptions,
    k: usize,
    method: heatseek_spectral::Method,
) -> (LaplaceBeltrami, Eigenbasis, SolveReport) {
    solve(
        v,
        f,
        lopts,
        k,
        EigenOptions {
            method,
            ..Default::default()
        },
    )
}

/// The acceptance checks every solve must pass.
pub fn assert_quality(r: &SolveReport) {
    assert!(r.residual <= 1e-8, "residual {:e}", r.residual);
    assert!(
        r.orthonormality <= 1e-10,
        "orthonormality {:e}",
        r.orthonormality
    );
    assert_eq!(r.inertia_below, r.computed_below, "inertia count");
    assert!(r.inertia_below >= r.k);
    assert!(r.verified);
}

/// Independent check of M-orthonormality and ascending order on the
/// returned (padded) basis.
pub fn assert_basis(b: &Eigenbasis) {
    let k = b.eigenvalues.len();
    for i in 1..k {
        assert!(b.eigenvalues[i] >= b.eigenvalues[i - 1]);
    }
    let n = b.eigenvectors.nrows();
    let mut worst = 0.0f64;
    for i in 0..k.min(12) {
        for j in 0..k.min(12) {
            let mut s = 0.0;
            for v in 0..n {
                s += b.eigenvectors[(v, i)] * b.mass[v] * b.eigenvectors[(v, j)];
            }
            worst = worst.max((s - if i == j { 1.0 } else { 0.0 }).abs());
        }
    }
    assert!(worst < 1e-10, "M-orthonormality {worst:e}");
    for c in 0..k {
        let col: Vec<f64> = (0..n).map(|i| b.eigenvectors[(i, c)]).collect();
        assert!(col.iter().all(|x| x.is_finite()));
        let (mut best, mut bv) = (0, -1.0);
        for (i, x) in col.iter().enumerate() {
            if x.abs() > bv {
                bv = x.abs();
                best = i;
            }
        }
        assert!(col[best] > 0.0, "sign convention");
    }
}
