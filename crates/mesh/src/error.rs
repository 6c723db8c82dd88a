//! Typed errors of the loader: every way an input can fail, each with a human
//! message and a stable machine code (the HTTP layer sends the code).

use std::fmt;

use crate::Format;

/// Where in the input parsing stopped.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Location {
    /// 1-based line of a text format.
    Line(usize),
    /// 0-based byte offset of a binary format.
    Byte(u64),
    /// A place in a glTF document: the JSON path of the offending value
    /// (`meshes[0].primitives[1].indices`, empty for the document itself),
    /// and the 1-based line and column of the JSON text where the JSON
    /// parser stopped, when it did (GLB: of the JSON chunk).
    Json {
        path: String,
        line: Option<usize>,
        column: Option<usize>,
    },
}

impl Location {
    /// A JSON path without a text position.
    pub fn json(path: impl Into<String>) -> Location {
        Location::Json {
            path: path.into(),
            line: None,
            column: None,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(l) => write!(f, "line {l}"),
            Location::Byte(b) => write!(f, "byte {b}"),
            Location::Json { path, line, column } => {
                let path = if path.is_empty() || path == "." {
                    "the document"
                } else {
                    path.as_str()
                };
                match (line, column) {
                    (Some(l), Some(c)) => write!(f, "{path}, line {l} column {c}"),
                    (Some(l), None) => write!(f, "{path}, line {l}"),
                    _ => f.write_str(path),
                }
            }
        }
    }
}

/// Why a file could not be turned into a usable triangle mesh.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("the input is empty")]
    Empty,
    #[error("cannot tell the format of {name:?}: {reason}")]
    UnknownFormat { name: String, reason: String },
    #[error("not a valid {format} file: {message} (at {at})")]
    Malformed {
        format: Format,
        at: Location,
        message: String,
    },
    #[error("{format} file is truncated: {message} (stopped at {at})")]
    Truncated {
        format: Format,
        at: Location,
        message: String,
    },
    #[error("{format} feature not supported: {feature}")]
    Unsupported { format: Format, feature: String },
    #[error("the file has no triangles")]
    NoTriangles,
    #[error("face {face} refers to vertex {index}, but there are only {vertex_count} vertices")]
    IndexOutOfRange {
        face: usize,
        index: i64,
        vertex_count: usize,
    },
    #[error("vertex {vertex} has a NaN or infinite coordinate")]
    NonFinite { vertex: usize },
    #[error("all {faces} faces are degenerate (repeated vertices or zero area)")]
    AllDegenerate { faces: usize },
    #[error("the file declares {count} vertices, more than the limit of {limit}")]
    TooManyVertices { count: u64, limit: usize },
    #[error("the file declares {count} faces, more than the limit of {limit}")]
    TooManyFaces { count: u64, limit: usize },
    #[error("glTF buffer {uri:?} is an external reference: {reason}")]
    ExternalReference { uri: String, reason: String },
    #[error("the glTF node hierarchy is deeper than {limit} levels")]
    NestingTooDeep { limit: usize },
    #[error(
        "the glTF scene places more than {limit} node instances (nodes shared by several \
         parents, or GPU instances, multiply)"
    )]
    TooManyInstances { limit: usize },
    #[error("cannot read {path}: {message}")]
    Io { path: String, message: String },
}

impl MeshError {
    /// A stable snake_case code for APIs and scripts.
    pub fn code(&self) -> &'static str {
        match self {
            MeshError::Empty => "empty_input",
            MeshError::UnknownFormat { .. } => "unknown_format",
            MeshError::Malformed { .. } => "malformed_file",
            MeshError::Truncated { .. } => "truncated_file",
            MeshError::Unsupported { .. } => "unsupported_feature",
            MeshError::NoTriangles => "no_triangles",
            MeshError::IndexOutOfRange { .. } => "index_out_of_range",
            MeshError::NonFinite { .. } => "non_finite_coordinate",
            MeshError::AllDegenerate { .. } => "all_faces_degenerate",
            MeshError::TooManyVertices { .. } => "too_many_vertices",
            MeshError::TooManyFaces { .. } => "too_many_faces",
            MeshError::ExternalReference { .. } => "external_reference",
            MeshError::NestingTooDeep { .. } => "nesting_too_deep",
            MeshError::TooManyInstances { .. } => "too_many_instances",
            MeshError::Io { .. } => "io_error",
        }
    }

    pub(crate) fn malformed(format: Format, at: Location, message: impl Into<String>) -> Self {
        MeshError::Malformed {
            format,
            at,
            message: message.into(),
        }
    }

    pub(crate) fn truncated(format: Format, at: Location, message: impl Into<String>) -> Self {
        MeshError::Truncated {
            format,
            at,
            message: message.into(),
        }
    }
}
