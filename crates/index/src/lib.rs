//! # heatseek-index
//!
//! An in-memory exact top-k index over fixed-length f32 vectors, one
//! [`Index`] per method: L1 for BoF / SS-BoF (the paper's eq. 7 and 9), L2
//! (Euclidean) for Shape DNA.
//!
//! * Storage: one contiguous row-major `Vec<f32>` of N by D, caller-given
//!   `u64` ids and a `u32` tag (collection) per row; insert replaces an
//!   existing id, remove is an O(1) swap-remove.
//! * [`Index::search`]: exact scan in blocks of rows with a vectorized kernel,
//!   a bounded max-heap per block run, parallel over blocks with rayon for
//!   large N, merged per thread. Results are nearest first, ties broken by the
//!   smaller id, and identical whatever the thread count.
//! * Optional 8-bit codes ([`Index::build_codes`]): the search scans the codes
//!   (a quarter of the bytes) for a lower bound on each distance, re-ranks
//!   the best candidates in f32, and then every row whose lower bound does not
//!   exclude it, so the result is provably the exact scan's.
//!
//! * Optional neighbourhood scales ([`Index::keep_neighbourhoods`]): each
//!   row's distances to its k nearest other rows, kept exact under inserts
//!   and removals, for the contextual dissimilarity measure the library
//!   ranks by.
//!
//! The index depends on no other heatseek crate and does no I/O.

mod codes;
mod index;
mod kernel;
mod neighbourhood;
mod topk;

pub use index::{Filter, Hit, Index, Parallel, SearchParams, SearchStats};

/// The distance an [`Index`] ranks by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Metric {
    /// Σ_d |a_d − b_d| (BoF, SS-BoF).
    L1,
    /// Euclidean distance √(Σ_d (a_d − b_d)²) (Shape DNA).
    L2,
}

impl Metric {
    /// The distance between a, b  #D each exactly as the index computes it
    /// (same kernel, same rounding). Errors if the lengths differ.
    pub fn distance(self, a: &[f32], b: &[f32]) -> Result<f32, IndexError> {
        if a.len() != b.len() {
            return Err(IndexError::DimensionMismatch {
                expected: a.len(),
                got: b.len(),
            });
        }
        Ok(kernel::distance(self, a, b))
    }
}

/// Why an index operation was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IndexError {
    #[error("an index needs a vector dimension of at least 1")]
    ZeroDimension,
    #[error("vector dimension {dim} exceeds the supported maximum {max}")]
    DimensionTooLarge { dim: usize, max: usize },
    #[error("vector has {got} entries, the index holds vectors of {expected}")]
    DimensionMismatch { expected: usize, got: usize },
    #[error("vector entry {position} is not a finite number")]
    NonFinite { position: usize },
}

impl IndexError {
    /// A stable machine-readable code for the error.
    pub fn code(&self) -> &'static str {
        match self {
            IndexError::ZeroDimension => "index.zero_dimension",
            IndexError::DimensionTooLarge { .. } => "index.dimension_too_large",
            IndexError::DimensionMismatch { .. } => "index.dimension_mismatch",
            IndexError::NonFinite { .. } => "index.non_finite",
        }
    }
}
