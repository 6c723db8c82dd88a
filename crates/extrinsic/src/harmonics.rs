//! The spherical harmonic descriptor (Kazhdan, Funkhouser, Rusinkiewicz
//! 2003, "Rotation invariant spherical harmonic representation of 3D shape
//! descriptors"): the surface as a smoothed function on a grid, restricted
//! to concentric spheres about its centroid; of each sphere's function the
//! energy in each spherical harmonic frequency l, which no rotation changes
//! (rotations mix the coefficients of one l among themselves, eq. 1 of the
//! paper), nor a mirror. Compared by L2.
//!
//! Scale: the grid is scaled so that the mean distance of the surface from
//! its centroid is a quarter of the grid side (the paper: the model scaled
//! by its mean radius); the spheres reach twice the mean radius.

use crate::samples::{centroid, surface_samples};
use crate::ExtrinsicError;

/// Parameters of [`spherical_harmonic_descriptor`].
#[derive(Debug, Clone, PartialEq)]
pub struct HarmonicParams {
    /// Grid side (the paper: 64).
    pub grid: usize,
    /// Concentric spheres, radii 1..=`spheres` grid units (the paper: 32).
    pub spheres: usize,
    /// Frequencies l = 0..`bands` (the paper: 16).
    pub bands: usize,
    /// Width (σ, grid units) of the Gaussian that smooths the surface.
    pub blur: f64,
    /// Samples along a sphere's equator (half as many from pole to pole).
    pub ring_samples: usize,
    /// The surface as a 0/1 occupancy of the grid's cells before the blur
    /// (the paper's rasterization), rather than its area per cell.
    pub occupancy: bool,
}

impl Default for HarmonicParams {
    fn default() -> Self {
        HarmonicParams {
            grid: 64,
            spheres: 32,
            bands: 16,
            blur: 1.0,
            ring_samples: 64,
            occupancy: true,
        }
    }
}

/// The spherical harmonic descriptor of a surface.
///
/// - `vertices`  #V by 3
/// - `faces`     #F by 3
///
/// Returns `spheres`·`bands` values, sphere-major: ‖f_l‖ of each sphere's
/// function, divided by the total over the descriptor so that it does not
/// depend on how densely the surface was sampled.
pub fn spherical_harmonic_descriptor(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    params: &HarmonicParams,
) -> Result<Vec<f32>, ExtrinsicError> {
    let g = params.grid.clamp(8, 256);
    let (points, weights) =
        surface_samples(vertices, faces, 60_000).ok_or(ExtrinsicError::NoSurface)?;
    let c = centroid(&points, &weights);
    let total: f64 = weights.iter().sum();
    let mean_radius = points
        .iter()
        .zip(&weights)
        .map(|(p, w)| {
            w * ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt()
        })
        .sum::<f64>()
        / total;
    if !(mean_radius > 0.0 && mean_radius.is_finite()) {
        return Err(ExtrinsicError::NoSurface);
    }
    let unit = g as f64 / 4.0 / mean_radius;
    let half = g as f64 / 2.0;

    // Surface area splatted into the grid (trilinear), then blurred: a
    // smooth function of the surface (the paper uses exp(−d²) of the
    // distance transform to the same end).
    let mut grid = vec![0.0f64; g * g * g];
    for (p, &w) in points.iter().zip(&weights) {
        let q: [f64; 3] = std::array::from_fn(|k| (p[k] - c[k]) * unit + half - 0.5);
        for (cell, wt) in trilinear(q, g) {
            grid[cell] += w * wt;
        }
    }
    if params.occupancy {
        grid.iter_mut()
            .for_each(|v| *v = if *v > 0.0 { 1.0 } else { 0.0 });
    }
    blur(&mut grid, g, params.blur.clamp(0.25, 8.0));

    let sample = |p: [f64; 3]| -> f64 {
        trilinear(p.map(|x| x + half - 0.5), g)
            .map(|(cell, wt)| wt * grid[cell])
            .sum()
    };

    let bands = params.bands.clamp(1, 64);
    let n_phi = params.ring_samples.clamp(4 * bands, 1024) / 2 * 2;
    let n_theta = n_phi / 2;
    let thetas: Vec<f64> = (0..n_theta)
        .map(|j| std::f64::consts::PI * (j as f64 + 0.5) / n_theta as f64)
        .collect();
    let phis: Vec<f64> = (0..n_phi)
        .map(|k| std::f64::consts::TAU * k as f64 / n_phi as f64)
        .collect();
    // Normalized associated Legendre functions N_lm P_l^m(cos θ_j) sin θ_j.
    let legendre: Vec<Vec<f64>> = thetas
        .iter()
        .map(|&t| {
            let mut row = normalized_legendre(bands, t.cos());
            row.iter_mut().for_each(|v| *v *= t.sin());
            row
        })
        .collect();
    let d_area = std::f64::consts::PI / n_theta as f64 * std::f64::consts::TAU / n_phi as f64;

    let mut out = Vec::with_capacity(params.spheres * bands);
    for s in 1..=params.spheres {
        let r = s as f64;
        // Fourier sums over φ of each θ ring: C_m(j), S_m(j).
        let mut cm = vec![0.0f64; n_theta * bands];
        let mut sm = vec![0.0f64; n_theta * bands];
        for (j, &t) in thetas.iter().enumerate() {
            let (st, ct) = t.sin_cos();
            for &ph in &phis {
                let (sp, cp) = ph.sin_cos();
                let f = sample([r * st * cp, r * st * sp, r * ct]);
                if f == 0.0 {
                    continue;
                }
                for m in 0..bands {
                    let (s_m, c_m) = (m as f64 * ph).sin_cos();
                    cm[j * bands + m] += f * c_m;
                    sm[j * bands + m] += f * s_m;
                }
            }
        }
        for l in 0..bands {
            let mut energy = 0.0;
            for m in 0..=l {
                let (mut re, mut im) = (0.0, 0.0);
                for j in 0..n_theta {
                    let p = legendre[j][index(l, m)];
                    re += p * cm[j * bands + m];
                    im += p * sm[j * bands + m];
                }
                let e = (re * re + im * im) * d_area * d_area;
                // f_{l,−m} has the magnitude of f_{lm} for a real function.
                energy += if m == 0 { e } else { 2.0 * e };
            }
            // ×r: the L2 norm of the 3D function is ∫ ‖f(r)‖² r² dr, so that
            // the descriptor's L2 distance bounds the distance of the two
            // functions under the best rotation from below (Kazhdan et al.,
            // Sec. 4); without it the outer spheres, where a surface crosses
            // a smaller solid angle, count for little.
            out.push(energy.sqrt() * r);
        }
    }
    let sum: f64 = out.iter().sum();
    if sum.is_nan() || sum <= 0.0 {
        return Err(ExtrinsicError::NoSurface);
    }
    Ok(out.iter().map(|&v| (v / sum) as f32).collect())
}

/// Where (l, m), 0 ≤ m ≤ l, is in a triangle of rows.
fn index(l: usize, m: usize) -> usize {
    l * (l + 1) / 2 + m
}

/// N_lm P_l^m(x) for 0 ≤ m ≤ l < `bands`, N_lm = √((2l+1)/4π · (l−m)!/(l+m)!),
/// by the recurrences of the normalized functions (stable at any l).
fn normalized_legendre(bands: usize, x: f64) -> Vec<f64> {
    let mut p = vec![0.0; index(bands, 0)];
    let s = (1.0 - x * x).max(0.0).sqrt();
    // P̄_mm = (−1)^m √((2m+1)/4π · (2m−1)!!/(2m)!!) sᵐ; the sign does not
    // matter for energies.
    let mut pmm = (1.0 / (4.0 * std::f64::consts::PI)).sqrt();
    for m in 0..bands {
        if m > 0 {
            pmm *= s * ((2 * m + 1) as f64 / (2 * m) as f64).sqrt();
        }
        p[index(m, m)] = pmm;
        if m + 1 < bands {
            p[index(m + 1, m)] = x * ((2 * m + 3) as f64).sqrt() * pmm;
        }
        for l in m + 2..bands {
            let (lf, mf) = (l as f64, m as f64);
            let a = ((4.0 * lf * lf - 1.0) / (lf * lf - mf * mf)).sqrt();
            let b = (((lf - 1.0).powi(2) - mf * mf) / (4.0 * (lf - 1.0).powi(2) - 1.0)).sqrt();
            p[index(l, m)] = a * (x * p[index(l - 1, m)] - b * p[index(l - 2, m)]);
        }
    }
    p
}

/// A separable Gaussian blur of the `g`³ grid, σ in grid units.
/// The eight cells of a `g`³ grid (index (z·g + y)·g + x) around the point
/// `q` in cell units, with their trilinear weights; none outside the grid.
fn trilinear(q: [f64; 3], g: usize) -> impl Iterator<Item = (usize, f64)> {
    let inside = q.iter().all(|&x| x >= 0.0 && x < (g - 1) as f64);
    let i = q.map(|x| x.floor() as usize);
    let f: [f64; 3] = std::array::from_fn(|k| q[k] - i[k] as f64);
    (0..8usize).filter(move |_| inside).map(move |corner| {
        let d = [corner & 1, (corner >> 1) & 1, corner >> 2];
        let wt: f64 = (0..3)
            .map(|k| if d[k] == 1 { f[k] } else { 1.0 - f[k] })
            .product();
        (((i[2] + d[2]) * g + i[1] + d[1]) * g + i[0] + d[0], wt)
    })
}

fn blur(grid: &mut [f64], g: usize, sigma: f64) {
    let radius = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|d| (-(d * d) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let ksum: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|k| k / ksum).collect();
    let strides = [1, g, g * g];
    let mut line = vec![0.0; g];
    for &stride in &strides {
        for start in 0..g * g * g {
            // Lines along this axis start where that coordinate is 0.
            if (start / stride) % g != 0 {
                continue;
            }
            for (i, v) in line.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (t, k) in kernel.iter().enumerate() {
                    let j = i as i64 + t as i64 - radius;
                    if (0..g as i64).contains(&j) {
                        acc += k * grid[start + j as usize * stride];
                    }
                }
                *v = acc;
            }
            for (i, v) in line.iter().enumerate() {
                grid[start + i * stride] = *v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use heatseek_mesh::shapes::{capsule, ellipsoid, icosphere, rotation, transformed};

    fn l2(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f32>()
            .sqrt()
    }

    #[test]
    fn the_legendre_functions_are_orthonormal_on_the_sphere() {
        // ∫ Y_lm Y_l'm dΩ = δ_ll' for m fixed: 2π ∫ P̄_lm P̄_l'm d(cos θ).
        let n = 400;
        let bands = 8;
        let mut gram = vec![0.0; index(bands, 0) * index(bands, 0)];
        let w = index(bands, 0);
        for j in 0..n {
            let t = std::f64::consts::PI * (j as f64 + 0.5) / n as f64;
            let p = normalized_legendre(bands, t.cos());
            let dw = std::f64::consts::TAU * t.sin() * std::f64::consts::PI / n as f64;
            for a in 0..w {
                for b in 0..w {
                    gram[a * w + b] += p[a] * p[b] * dw;
                }
            }
        }
        for l in 0..bands {
            for l2 in 0..bands {
                let m = 2.min(l).min(l2);
                let g = gram[index(l, m) * w + index(l2, m)];
                let want = if l == l2 { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 1e-3, "l {l} l' {l2} m {m}: {g}");
            }
        }
    }

    #[test]
    fn a_rotated_copy_is_nearer_than_another_shape() {
        let p = HarmonicParams {
            grid: 32,
            spheres: 16,
            bands: 8,
            ..Default::default()
        };
        let m = capsule(0.5, 3.0, 3);
        let turned = transformed(&m, rotation([0.3, 1.0, 0.2], 1.3), 4.0, [1.0, 2.0, 3.0]);
        let other = ellipsoid(2.0, 1.5, 1.0, 3);
        let a = spherical_harmonic_descriptor(&m.vertices, &m.faces, &p).unwrap();
        let b = spherical_harmonic_descriptor(&turned.vertices, &turned.faces, &p).unwrap();
        let c = spherical_harmonic_descriptor(&other.vertices, &other.faces, &p).unwrap();
        assert_eq!(a.len(), 16 * 8);
        assert!(
            l2(&a, &b) < 0.25 * l2(&a, &c),
            "{} {}",
            l2(&a, &b),
            l2(&a, &c)
        );
        // A sphere has energy in l = 0 only.
        let s = icosphere(1.0, 4);
        let d = spherical_harmonic_descriptor(&s.vertices, &s.faces, &p).unwrap();
        let l0: f32 = d.chunks(8).map(|c| c[0]).sum();
        assert!(l0 > 0.8, "{l0}");
    }
}
