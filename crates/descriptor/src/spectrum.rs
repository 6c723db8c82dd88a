//! The eigenbasis as the descriptors use it: rescaled to a fixed total area.

use faer::{Mat, MatRef};

/// Eigen-data of one shape, rescaled to total area `A0`.
///
/// - `eigenvalues`   k, ascending
/// - `eigenvectors`  #V by k, M-orthonormal for the rescaled `mass`
/// - `mass`          #V vertex areas a(x), summing to A0
/// - `valid`         #V; false where the eigenvectors vanish identically
///   (vertices removed by a Dirichlet boundary condition): their heat kernel
///   signature is exactly 0 and they are kept out of vocabularies and bags
///   instead of dividing 0 by 0.
#[derive(Debug, Clone)]
pub struct Spectrum {
    pub eigenvalues: Vec<f64>,
    pub eigenvectors: Mat<f64>,
    pub mass: Vec<f64>,
    pub valid: Vec<bool>,
    /// The area ratio c = A0 / A applied (the square of the length scale).
    pub scale: f64,
}

impl Spectrum {
    /// Rescales an eigenbasis computed in the mesh's own units to total area
    /// `area_target` (`None`: keep the units).
    ///
    /// The heat kernel depends on scale: the paper's time scales assume shapes
    /// "normalized to have approximately the same scale". Scaling lengths by
    /// s scales areas by c = s², eigenvalues by 1/c and M-orthonormal
    /// eigenvectors by 1/√c; this is exact for the discrete operator, so a
    /// shape uploaded at any scale gets the same descriptors.
    ///
    /// Inputs: `eigenvalues` k, `eigenvectors` #V by k, `mass` #V.
    pub fn normalized(
        eigenvalues: &[f64],
        eigenvectors: MatRef<'_, f64>,
        mass: &[f64],
        area_target: Option<f64>,
    ) -> Spectrum {
        let area: f64 = mass.iter().sum();
        let c = match area_target {
            Some(a0) if area > 0.0 => a0 / area,
            _ => 1.0,
        };
        let inv_sqrt = 1.0 / c.sqrt();
        let n = eigenvectors.nrows();
        let k = eigenvectors.ncols();
        let eigenvectors = Mat::from_fn(n, k, |i, j| eigenvectors[(i, j)] * inv_sqrt);
        let valid = (0..n)
            .map(|i| (0..k).any(|j| eigenvectors[(i, j)] != 0.0))
            .collect();
        Spectrum {
            eigenvalues: eigenvalues.iter().map(|l| l / c).collect(),
            eigenvectors,
            mass: mass.iter().map(|m| m * c).collect(),
            valid,
            scale: c,
        }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.mass.len()
    }

    pub fn is_empty(&self) -> bool {
        self.mass.is_empty()
    }

    /// Total area (A0 after normalization).
    pub fn area(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// Eigenvalues that are zero up to round-off: one per connected component
    /// with a Neumann boundary, none with Dirichlet. The test is on λ·A, which
    /// is scale free (about 8π for the first non-zero one of a sphere).
    pub fn zero_eigenvalues(&self) -> usize {
        let area = self.area();
        self.eigenvalues
            .iter()
            .take_while(|&&l| l * area < 1e-6)
            .count()
    }

    /// How many eigenpairs carry weight at diffusion time `t`: those with
    /// e^(−λ t) ≥ `tolerance`.
    pub fn pairs_above(&self, t: f64, tolerance: f64) -> usize {
        self.eigenvalues
            .iter()
            .take_while(|&&l| (-l * t).exp() >= tolerance)
            .count()
    }
}
