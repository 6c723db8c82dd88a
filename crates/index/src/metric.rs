//! The distances an index ranks by.

/// The distance an [`crate::Index`] ranks by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Metric {
    /// Σ_d |a_d − b_d| (BoF, SS-BoF).
    L1,
    /// Euclidean distance √(Σ_d (a_d − b_d)²) (Shape DNA).
    L2,
}
