//! Typed errors of the spectral crate. Nothing in this crate panics on bad
//! input: every failure mode a caller can trigger is one of these variants.

/// Errors from assembling the Laplace–Beltrami operator or solving its
/// eigenproblem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpectralError {
    /// The mesh has no vertex or no face.
    #[error("mesh has no vertices or no faces")]
    EmptyMesh,
    /// A face references a vertex that does not exist.
    #[error("face {face} references vertex {index}, but the mesh has {n_vertices} vertices")]
    IndexOutOfRange {
        /// index of the offending face
        face: usize,
        /// the vertex index it uses
        index: u32,
        /// number of vertices of the mesh
        n_vertices: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate")]
    NonFiniteVertex {
        /// index of the offending vertex
        vertex: usize,
    },
    /// An option is out of its valid range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// More eigenpairs were requested than the problem has degrees of freedom.
    #[error("requested {k} eigenpairs but the problem has only {n} degrees of freedom")]
    TooManyEigenpairs {
        /// requested number of eigenpairs
        k: usize,
        /// number of unknowns (active vertices)
        n: usize,
    },
    /// Dirichlet boundary conditions removed every vertex.
    #[error("Dirichlet boundary conditions leave no interior vertex")]
    NoInteriorVertices,
    /// The sparse factorization failed (not positive definite, out of memory …).
    #[error("sparse factorization failed: {0}")]
    Factorization(String),
    /// The iteration did not reach the requested accuracy.
    #[error("eigensolver did not converge: {0}")]
    NoConvergence(String),
    /// The result did not pass verification (inertia count, residual or
    /// orthonormality) and could not be repaired.
    #[error("verification failed: {0}")]
    Verification(String),
}
