//! # heatseek-extrinsic
//!
//! Descriptors of a model's overall form in space, beside the intrinsic
//! signatures of `heatseek-descriptor`: what makes a chair look like a chair
//! rather than what stays the same when a body bends. Each takes the model's
//! triangles and returns a vector compared by a fixed distance; each is
//! invariant to rotation, translation, uniform scale and mirroring.
//!
//! - [`depth_buffer_descriptor`]: Fourier magnitudes of six depth images in
//!   the principal frame (Vranić 2004), drawn by `heatseek-render`; L1.
//! - [`spherical_harmonic_descriptor`]: rotation-invariant energies of the
//!   surface on concentric spheres (Kazhdan et al. 2003); L2.
//! - [`d2`]: the distribution of distances between surface points (Osada et
//!   al. 2002); L1.
//!
//! Pure computation: no I/O, no global state, no random numbers.

mod d2;
mod depth_buffer;
mod harmonics;
mod samples;

pub use d2::{d2, D2Params};
pub use depth_buffer::{depth_buffer_descriptor, DepthBufferParams};
pub use harmonics::{spherical_harmonic_descriptor, HarmonicParams};

/// Why a descriptor could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExtrinsicError {
    /// No triangle of positive area and finite corners.
    #[error("the model has no surface to describe (no triangle of positive area)")]
    NoSurface,
}

/// Σ |a_i − b_i|.
pub fn l1(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

/// √Σ (a_i − b_i)².
pub fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f32>()
        .sqrt()
}
