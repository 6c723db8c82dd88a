//! Why an index operation was refused.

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
    /// The file the rows are kept in ([`crate::Index::keep_rows_in`]) could
    /// not grow or be mapped (a full disk): the index is unchanged.
    #[error("the index's rows file: {message}")]
    RowsFile { message: String },
}

impl From<std::io::Error> for IndexError {
    fn from(e: std::io::Error) -> IndexError {
        IndexError::RowsFile {
            message: e.to_string(),
        }
    }
}

impl IndexError {
    /// A stable machine-readable code for the error.
    pub fn code(&self) -> &'static str {
        match self {
            IndexError::ZeroDimension => "index.zero_dimension",
            IndexError::DimensionTooLarge { .. } => "index.dimension_too_large",
            IndexError::DimensionMismatch { .. } => "index.dimension_mismatch",
            IndexError::NonFinite { .. } => "index.non_finite",
            IndexError::RowsFile { .. } => "index.rows_file",
        }
    }
}
