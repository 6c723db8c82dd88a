//! A SHREC'10-style robustness benchmark from folders of poses (Bronstein et
//! al., "SHREC 2010: robust large-scale shape retrieval benchmark", the
//! benchmark of the paper's Section 4).
//!
//! Input: `base/<class>/<pose files>` (any format the loader reads), and
//! optionally a folder of unrelated shapes ("negatives"). Output:
//!
//! ```text
//! out/<class>/<pose>.off                      null (the first pose) and isometry (the others)
//! out/<class>/<pose>.<transformation>.<s>.off  transformed null shape (isometry+topology: another pose)
//! out/neg_<stem>/<stem>.off                    each negative, its own class, untransformed
//! out/labels.tsv                               file  class  transformation  instance  strength
//! ```
//!
//! The transformations and what their strengths mean are in
//! [`crate::transform`]. Each file's random stream is derived from
//! (seed, class, file name, transformation, strength), so the same inputs and
//! seed give byte-identical output, and adding a class or a strength does not
//! change the other files.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};

use heatseek_mesh::{load_path, LoadOptions, Mesh};

use crate::transform::{mix64, Transformation};

/// File name extensions read as meshes (compared case-insensitively).
pub const MESH_EXTENSIONS: [&str; 6] = ["obj", "off", "ply", "stl", "glb", "gltf"];

/// What to generate.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BenchmarkSpec {
    /// Seed of every random choice.
    pub seed: u64,
    /// Strengths to generate for each transformation, each in 1..=5.
    pub strengths: Vec<u32>,
    /// Transformations by their [`Transformation::name`]; `isometry` adds
    /// nothing (the other poses are always written).
    pub transformations: Vec<String>,
}

impl Default for BenchmarkSpec {
    /// Seed 0, strengths 1, 3 and 5, and topology, triangulation, partiality,
    /// noise, scale and isometry+topology.
    fn default() -> Self {
        BenchmarkSpec {
            seed: 0,
            strengths: vec![1, 3, 5],
            transformations: [
                Transformation::Topology,
                Transformation::Triangulation,
                Transformation::Partiality,
                Transformation::Noise,
                Transformation::Scale,
                Transformation::IsometryTopology,
            ]
            .iter()
            .map(|t| t.name().to_string())
            .collect(),
        }
    }
}

/// What [`build_benchmark`] wrote.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct BenchmarkSummary {
    /// Classes with at least one file (pose classes and negatives).
    pub classes: usize,
    /// Mesh files written (rows of `labels.tsv`).
    pub files: usize,
    /// Files per transformation label (`null`, `isometry`, `topology`, …).
    pub by_transformation: BTreeMap<String, usize>,
    /// Inputs that were skipped and why (unreadable files, a class with one
    /// pose and no other pose for isometry+topology, empty results).
    pub warnings: Vec<String>,
}

/// Why a benchmark could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum BenchmarkError {
    /// A folder could not be listed or a file not written.
    Io { path: PathBuf, message: String },
    /// The spec names an unknown transformation or a strength outside 1..=5.
    InvalidSpec(String),
    /// Two classes would write to the same output folder.
    DuplicateClass(String),
    /// The output folder lies inside the base folder (a rerun would read it
    /// as a class).
    OutputInsideBase(PathBuf),
}

impl BenchmarkError {
    /// A stable snake_case code for scripts.
    pub fn code(&self) -> &'static str {
        match self {
            BenchmarkError::Io { .. } => "io_error",
            BenchmarkError::InvalidSpec(_) => "invalid_spec",
            BenchmarkError::DuplicateClass(_) => "duplicate_class",
            BenchmarkError::OutputInsideBase(_) => "output_inside_base",
        }
    }
}

impl fmt::Display for BenchmarkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BenchmarkError::Io { path, message } => {
                write!(f, "cannot access {}: {message}", path.display())
            }
            BenchmarkError::InvalidSpec(m) => write!(f, "invalid benchmark spec: {m}"),
            BenchmarkError::DuplicateClass(c) => {
                write!(f, "two inputs would both make class {c:?}")
            }
            BenchmarkError::OutputInsideBase(p) => write!(
                f,
                "the output folder {} lies inside the base folder",
                p.display()
            ),
        }
    }
}

impl std::error::Error for BenchmarkError {}

fn io_error(path: &Path, e: std::io::Error) -> BenchmarkError {
    BenchmarkError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// One row of `labels.tsv` (the evaluation protocol's type).
pub use crate::protocol::Label;

/// The header line of `labels.tsv` (without the newline).
pub const LABELS_HEADER: &str = "file\tclass\ttransformation\tinstance\tstrength";

/// Builds the benchmark.
///
/// - `base`       one folder per class, each holding the poses of one shape
///   (`.obj .off .ply .stl .glb .gltf`; other files are ignored). Sorted by
///   file name, the first pose that loads is the class's null shape.
/// - `negatives`  optional folder of files; each becomes class
///   `neg_<file stem>` with one untransformed (`null`) file.
/// - `out`        created if missing; files of this build are overwritten,
///   other files in it are left alone (`labels.tsv` lists exactly this
///   build's files).
/// - `spec`       seed, strengths and transformations.
///
/// Returns the counts and the warnings (a file that does not load is skipped
/// with a warning; a build never panics on its inputs). Errors: a folder that
/// cannot be listed, a file that cannot be written, an invalid spec, class
/// name clashes, and `out` inside `base`.
pub fn build_benchmark(
    base: &Path,
    negatives: Option<&Path>,
    out: &Path,
    spec: &BenchmarkSpec,
) -> Result<BenchmarkSummary, BenchmarkError> {
    let transformations = parse_spec(spec)?;
    if let (Ok(b), Ok(o)) = (base.canonicalize(), absolute_of(out)) {
        if o.starts_with(&b) {
            return Err(BenchmarkError::OutputInsideBase(out.to_path_buf()));
        }
    }
    let opts = LoadOptions {
        // Local benchmark folders are trusted: a `.gltf` may use its `.bin`.
        allow_external_buffers: true,
        ..LoadOptions::default()
    };
    let mut summary = BenchmarkSummary::default();
    let mut labels: Vec<Label> = Vec::new();
    let mut classes_seen: BTreeSet<String> = BTreeSet::new();
    std::fs::create_dir_all(out).map_err(|e| io_error(out, e))?;

    // Pose classes.
    for class_dir in sorted_entries(base)?.into_iter().filter(|p| p.is_dir()) {
        let class = clean_name(&file_name(&class_dir));
        if !classes_seen.insert(class.clone()) {
            return Err(BenchmarkError::DuplicateClass(class));
        }
        let mut poses: Vec<(String, Mesh)> = Vec::new();
        let mut names = NameSet::default();
        for file in mesh_files(&class_dir)? {
            match load_path(&file, &opts) {
                Ok(loaded) => {
                    let name = names.claim(&stem(&file), &extension(&file));
                    poses.push((name, loaded.mesh));
                }
                Err(e) => summary
                    .warnings
                    .push(format!("skipped {}: {e}", file.display())),
            }
        }
        if poses.is_empty() {
            summary.warnings.push(format!(
                "skipped class {class:?}: no pose file could be loaded"
            ));
            continue;
        }
        let class_out = out.join(&class);
        std::fs::create_dir_all(&class_out).map_err(|e| io_error(&class_out, e))?;
        let mut write = |name: &str, mesh: &Mesh, label: Label| -> Result<(), BenchmarkError> {
            let path = class_out.join(format!("{name}.off"));
            std::fs::write(&path, heatseek_mesh::write::off(mesh))
                .map_err(|e| io_error(&path, e))?;
            labels.push(label);
            Ok(())
        };
        for (k, (name, mesh)) in poses.iter().enumerate() {
            let transformation = if k == 0 { "null" } else { "isometry" };
            write(
                name,
                mesh,
                Label {
                    file: format!("{class}/{name}.off"),
                    class: class.clone(),
                    transformation: transformation.into(),
                    instance: name.clone(),
                    strength: 0,
                },
            )?;
        }
        for &t in &transformations {
            for (i, &s) in spec.strengths.iter().enumerate() {
                let (source, mesh) = if t == Transformation::IsometryTopology {
                    if poses.len() < 2 {
                        summary.warnings.push(format!(
                            "class {class:?}: no pose besides the null shape, so no {} files",
                            t.name()
                        ));
                        break;
                    }
                    let (n, m) = &poses[1 + i % (poses.len() - 1)];
                    (n, m)
                } else {
                    let (n, m) = &poses[0];
                    (n, m)
                };
                let seed = file_seed(spec.seed, &class, source, t.name(), s);
                let transformed = t.apply(mesh, s, seed);
                if transformed.faces.is_empty() {
                    summary.warnings.push(format!(
                        "class {class:?}: {} at strength {s} left no faces of {source}",
                        t.name()
                    ));
                    continue;
                }
                let name = names.claim(
                    &format!("{source}.{}.{s}", t.name().replace('+', "-")),
                    "off",
                );
                write(
                    &name,
                    &transformed,
                    Label {
                        file: format!("{class}/{name}.off"),
                        class: class.clone(),
                        transformation: t.name().into(),
                        instance: source.clone(),
                        strength: s,
                    },
                )?;
            }
        }
        summary.classes += 1;
    }

    // Negatives: each its own class, untransformed.
    if let Some(neg) = negatives {
        for file in mesh_files(neg)? {
            let loaded = match load_path(&file, &opts) {
                Ok(l) => l,
                Err(e) => {
                    summary
                        .warnings
                        .push(format!("skipped {}: {e}", file.display()));
                    continue;
                }
            };
            let name = clean_name(&stem(&file));
            let mut class = format!("neg_{name}");
            if classes_seen.contains(&class) {
                // bunny.off and bunny.obj: the second is neg_bunny_obj.
                class = format!("{class}_{}", clean_name(&extension(&file)));
            }
            if !classes_seen.insert(class.clone()) {
                return Err(BenchmarkError::DuplicateClass(class));
            }
            let class_out = out.join(&class);
            std::fs::create_dir_all(&class_out).map_err(|e| io_error(&class_out, e))?;
            let path = class_out.join(format!("{name}.off"));
            std::fs::write(&path, heatseek_mesh::write::off(&loaded.mesh))
                .map_err(|e| io_error(&path, e))?;
            labels.push(Label {
                file: format!("{class}/{name}.off"),
                class,
                transformation: "null".into(),
                instance: name,
                strength: 0,
            });
            summary.classes += 1;
        }
    }

    let tsv = labels_tsv(&labels);
    let path = out.join("labels.tsv");
    std::fs::write(&path, tsv).map_err(|e| io_error(&path, e))?;
    summary.files = labels.len();
    for l in &labels {
        *summary
            .by_transformation
            .entry(l.transformation.clone())
            .or_insert(0) += 1;
    }
    Ok(summary)
}

/// `labels.tsv` text: [`LABELS_HEADER`], then one line per label.
pub fn labels_tsv(labels: &[Label]) -> String {
    let mut s = String::from(LABELS_HEADER);
    s.push('\n');
    for l in labels {
        s.push_str(&format!(
            "{}\t{}\t{}\t{}\t{}\n",
            l.file, l.class, l.transformation, l.instance, l.strength
        ));
    }
    s
}

/// Parses `labels.tsv` text (as [`labels_tsv`] writes it); `None` when the
/// header or a row is malformed. (The evaluation reads labels with
/// [`crate::protocol::read_labels`], which also takes files without a
/// strength column.)
pub fn parse_labels(text: &str) -> Option<Vec<Label>> {
    if text.lines().next()? != LABELS_HEADER {
        return None;
    }
    crate::protocol::read_labels(text).ok()
}

/// The random seed of one output file: SplitMix64's mixer folded over
/// (seed, class, file, transformation, strength), each string length-prefixed
/// so that no two different tuples give the same byte stream.
pub fn file_seed(seed: u64, class: &str, file: &str, transformation: &str, strength: u32) -> u64 {
    let mut h = mix64(seed ^ 0x0053_4852_4543_3130); // "SHREC10"
    let mut feed = |x: u64| h = mix64(h ^ x).wrapping_add(0x9E37_79B9_7F4A_7C15);
    for part in [class, file, transformation] {
        feed(part.len() as u64);
        for chunk in part.as_bytes().chunks(8) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            feed(u64::from_le_bytes(b));
        }
    }
    feed(u64::from(strength));
    h
}

fn parse_spec(spec: &BenchmarkSpec) -> Result<Vec<Transformation>, BenchmarkError> {
    if let Some(s) = spec.strengths.iter().find(|s| !(1..=5).contains(*s)) {
        return Err(BenchmarkError::InvalidSpec(format!(
            "strength {s} is outside 1..=5"
        )));
    }
    let mut seen = BTreeSet::new();
    if let Some(s) = spec.strengths.iter().find(|s| !seen.insert(**s)) {
        return Err(BenchmarkError::InvalidSpec(format!(
            "strength {s} is listed twice"
        )));
    }
    let mut out = Vec::new();
    for name in &spec.transformations {
        let t = Transformation::parse(name).ok_or_else(|| {
            let known: Vec<&str> = Transformation::ALL.iter().map(|t| t.name()).collect();
            BenchmarkError::InvalidSpec(format!(
                "unknown transformation {name:?} (known: {})",
                known.join(", ")
            ))
        })?;
        if out.contains(&t) {
            return Err(BenchmarkError::InvalidSpec(format!(
                "transformation {name:?} is listed twice"
            )));
        }
        // The other poses are always written; isometry adds nothing more.
        if t != Transformation::Isometry {
            out.push(t);
        }
    }
    Ok(out)
}

/// `out` as an absolute path, resolving its nearest existing ancestor (it
/// may not exist yet).
fn absolute_of(out: &Path) -> std::io::Result<PathBuf> {
    let abs = std::path::absolute(out)?;
    let mut existing = abs.as_path();
    let mut rest = Vec::new();
    while !existing.exists() {
        match (existing.parent(), existing.file_name()) {
            (Some(p), Some(n)) => {
                rest.push(n.to_owned());
                existing = p;
            }
            _ => break,
        }
    }
    let mut p = existing.canonicalize()?;
    for n in rest.into_iter().rev() {
        p.push(n);
    }
    Ok(p)
}

/// The entries of `dir`, sorted by name.
fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, BenchmarkError> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| io_error(dir, e))?
        .map(|e| e.map(|e| e.path()).map_err(|e| io_error(dir, e)))
        .collect::<Result<_, _>>()?;
    entries.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
    Ok(entries)
}

/// The mesh files directly in `dir`, sorted by name.
fn mesh_files(dir: &Path) -> Result<Vec<PathBuf>, BenchmarkError> {
    Ok(sorted_entries(dir)?
        .into_iter()
        .filter(|p| {
            p.is_file()
                && MESH_EXTENSIONS
                    .iter()
                    .any(|e| extension(p).eq_ignore_ascii_case(e))
        })
        .collect())
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn extension(p: &Path) -> String {
    p.extension()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// A name safe as a file name and a TSV field: control characters (tabs,
/// newlines), path separators and `+` become `_`; an empty name or `.`/`..`
/// becomes `_`.
fn clean_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_control() || matches!(c, '/' | '\\' | '+') {
                '_'
            } else {
                c
            }
        })
        .collect();
    if s.is_empty() || s == "." || s == ".." {
        "_".into()
    } else {
        s
    }
}

/// File names already used in one output folder.
#[derive(Default)]
struct NameSet {
    used: BTreeSet<String>,
}

impl NameSet {
    /// `wanted` (cleaned) if free, else `wanted_ext`, else `wanted_ext_2`, ….
    fn claim(&mut self, wanted: &str, ext: &str) -> String {
        let base = clean_name(wanted);
        let mut name = base.clone();
        if self.used.contains(&name) {
            name = format!("{base}_{}", clean_name(ext));
        }
        let stem = name.clone();
        let mut k = 2;
        while self.used.contains(&name) {
            name = format!("{stem}_{k}");
            k += 1;
        }
        self.used.insert(name.clone());
        name
    }
}
