#![doc = include_str!("../README.md")]
//!
//! ---
//!
//! # heatseek-descriptor
//!
//! The mathematics of "Shape Google" (Ovsjanikov, Bronstein, Bronstein,
//! Guibas, 2009) on top of the Laplace–Beltrami eigenbasis of
//! `heatseek-spectral`. Equation numbers are the paper's.
//!
//! 1. [`Spectrum::normalized`]: the eigenbasis rescaled to a fixed total
//!    area A0, so that the paper's diffusion times mean the same on every
//!    shape whatever its units (the heat kernel is not scale invariant).
//! 2. [`signature`]: a descriptor per vertex: the heat kernel signature
//!    ([`heat_kernel_signature`], eq. 3–4) or, as options, the scale-invariant
//!    HKS ([`scale_invariant_hks`]) and the wave kernel signature
//!    ([`wave_kernel_signature`]).
//! 3. [`Vocabulary::train`]: k-means ([`kmeans`]) on descriptors pooled from
//!    many shapes, weighted by area; σ of the soft assignment (eq. 5) by
//!    either of the paper's two rules ([`SigmaRule`]).
//! 4. [`BagOfFeatures`] (eq. 6, distance eq. 7) and [`SpatialBag`] (eq. 8,
//!    distance eq. 9), computed through the eigenbasis in O(n·V·k).
//! 5. [`ShapeSummary`]: what the store keeps per shape so that a new
//!    vocabulary can re-encode it without the mesh or a new eigen solve.
//! 6. [`shape_dna`]: the baseline the paper compares against.

mod bag;
mod kmeans;
mod points;
mod shape_dna;
mod signature;
mod spectrum;
mod summary;
mod vocabulary;

pub use bag::{encode, BagOfFeatures, SpatialBag};
pub use kmeans::{kmeans, KMeans, KMeansOptions};
pub use points::PointSet;
pub use shape_dna::{shape_dna, shape_dna_distance};
pub use signature::{
    heat_kernel_signature, log_heat_kernel_signature, scale_invariant_hks, signature,
    wave_kernel_signature, HksParams, SiHksParams, SignatureParams, WksParams,
};
pub use spectrum::Spectrum;
pub use summary::{ShapeSummary, SummaryParams};
pub use vocabulary::{SigmaRule, Vocabulary, VocabularyParams};

/// Why a descriptor could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DescriptorError {
    #[error("the eigenbasis is empty")]
    EmptySpectrum,
    #[error("shape has {have} eigenvalues, Shape DNA needs {need}")]
    TooFewEigenvalues { have: usize, need: usize },
    #[error("descriptor dimension {got} does not match the vocabulary's {expected}")]
    DimensionMismatch { expected: usize, got: usize },
    #[error("cannot train a vocabulary of {words} words from {points} descriptors")]
    TooFewPoints { words: usize, points: usize },
}
