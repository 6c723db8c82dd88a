//! The loader entry points: bytes (or a path) in, a clean mesh and its
//! statistics out.

use std::path::{Path, PathBuf};

use crate::formats;
use crate::repair::{RepairOptions, RepairReport};
use crate::topology::MeshStats;
use crate::{detect_format, Format, Mesh, MeshError};

/// Limits and repair settings. The defaults suit an upload to the server.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadOptions {
    /// Most vertices a file may declare or contain.
    pub max_vertices: usize,
    /// Most faces (after fan triangulation) a file may declare or contain.
    pub max_faces: usize,
    /// Vertices closer than this fraction of the bounding-box diagonal are
    /// welded into one; `0` welds exact duplicates only, a negative value
    /// disables welding.
    pub weld_tolerance: f64,
    /// Make the orientation of each component consistent (flip faces).
    pub reorient: bool,
    /// Deepest glTF node hierarchy that is followed.
    pub max_node_depth: usize,
    /// Allow a `.gltf` to read external buffer files, and only from the model's
    /// own folder ([`Input::folder`]). Never set for uploads.
    pub allow_external_buffers: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            max_vertices: 5_000_000,
            max_faces: 10_000_000,
            weld_tolerance: 1e-7,
            reorient: true,
            max_node_depth: 64,
            allow_external_buffers: false,
        }
    }
}

/// One input to [`load`]: the bytes and what is known about them.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    pub bytes: &'a [u8],
    /// The file name, used for the extension.
    pub name: Option<&'a str>,
    /// An explicit format, which overrides the name and the content.
    pub format: Option<Format>,
    /// The folder external glTF buffers are resolved in (bulk ingest only).
    pub folder: Option<&'a Path>,
}

impl<'a> Input<'a> {
    pub fn bytes(bytes: &'a [u8]) -> Self {
        Input {
            bytes,
            name: None,
            format: None,
            folder: None,
        }
    }
    pub fn named(mut self, name: &'a str) -> Self {
        self.name = Some(name);
        self
    }
    pub fn with_format(mut self, format: Option<Format>) -> Self {
        self.format = format;
        self
    }
    pub fn in_folder(mut self, folder: &'a Path) -> Self {
        self.folder = Some(folder);
        self
    }
}

/// A loaded, repaired mesh with what was learned on the way.
#[derive(Debug, Clone)]
pub struct LoadedMesh {
    pub mesh: Mesh,
    pub format: Format,
    /// Vertices as the file stored them.
    pub input_vertices: usize,
    /// Faces as the file stored them (a polygon counts once).
    pub input_faces: usize,
    /// Triangles after fan triangulation, before repair.
    pub input_triangles: usize,
    pub report: RepairReport,
    pub stats: MeshStats,
}

/// Parses and repairs one input. Never panics on any input.
pub fn load(input: &Input<'_>, opts: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    if input.bytes.is_empty() {
        return Err(MeshError::Empty);
    }
    let format = detect_format(input.format, input.name, input.bytes)?;
    let folder = if opts.allow_external_buffers {
        input.folder
    } else {
        None
    };
    let raw = formats::parse(format, input.bytes, folder, opts).map_err(|e| {
        // A guess that turned out wrong says what the content looks like.
        match (input.format, crate::format::sniff(input.bytes)) {
            (None, Some(seen)) if seen != format && is_parse_error(&e) => MeshError::Malformed {
                format,
                at: location_of(&e),
                message: format!("{e}; the content looks like {seen} instead"),
            },
            _ => e,
        }
    })?;
    let input_vertices = raw.vertices.len();
    let input_faces = raw.polygons;
    let input_triangles = raw.faces.len();
    let (mesh, report, edge_counts) = crate::repair::repair_counting_edges(
        raw,
        &RepairOptions {
            weld_tolerance: opts.weld_tolerance,
            reorient: opts.reorient,
        },
    )?;
    let stats = match edge_counts {
        Some((boundary, non_manifold)) => {
            MeshStats::with_edge_counts(&mesh, boundary, non_manifold)
        }
        None => MeshStats::of(&mesh),
    };
    Ok(LoadedMesh {
        mesh,
        format,
        input_vertices,
        input_faces,
        input_triangles,
        report,
        stats,
    })
}

/// The geometry a glTF or GLB input declares (its accessor counts, once per
/// placement), read from its JSON without decoding anything; None for the
/// other formats, whose bytes bound their vertices, and for a document that
/// does not parse. What an admission estimate needs before loading: a
/// compressed or instanced glTF of a few MB can decode to millions of
/// vertices.
pub fn declared_size(input: &Input<'_>) -> Option<formats::gltf::DeclaredSize> {
    match detect_format(input.format, input.name, input.bytes).ok()? {
        f @ (Format::Gltf | Format::Glb) => formats::gltf::declared_size(f, input.bytes),
        _ => None,
    }
}

/// Reads a file and loads it. External glTF buffers are resolved in the file's
/// own folder when `opts.allow_external_buffers` is set.
pub fn load_path(path: &Path, opts: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    let bytes = std::fs::read(path).map_err(|e| MeshError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let name = path.file_name().and_then(|n| n.to_str());
    let folder: PathBuf = path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let mut input = Input::bytes(&bytes).in_folder(&folder);
    input.name = name;
    load(&input, opts)
}

fn is_parse_error(e: &MeshError) -> bool {
    matches!(e, MeshError::Malformed { .. } | MeshError::Truncated { .. })
}

fn location_of(e: &MeshError) -> crate::Location {
    match e {
        MeshError::Malformed { at, .. } | MeshError::Truncated { at, .. } => at.clone(),
        _ => crate::Location::Byte(0),
    }
}
