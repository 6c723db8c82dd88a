//! Shape DNA (Reuter, Wolter, Peinecke 2006): the baseline of the paper's
//! Table 3.

use crate::{DescriptorError, Spectrum};

/// The first `count` non-zero eigenvalues times the total area (λ·A does not
/// depend on scale), after dropping one zero eigenvalue per component.
pub fn shape_dna(spectrum: &Spectrum, count: usize) -> Result<Vec<f64>, DescriptorError> {
    let skip = spectrum.zero_eigenvalues();
    let area = spectrum.area();
    let have = spectrum.eigenvalues.len().saturating_sub(skip);
    if have < count {
        return Err(DescriptorError::TooFewEigenvalues {
            have: spectrum.eigenvalues.len(),
            need: count + skip,
        });
    }
    Ok(spectrum.eigenvalues[skip..skip + count]
        .iter()
        .map(|l| l * area)
        .collect())
}

/// Euclidean distance between two Shape DNA vectors.
pub fn shape_dna_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}
