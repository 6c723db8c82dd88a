//! Wavefront OBJ through `tobj`, from memory: all objects and groups merged,
//! polygons fan-triangulated, materials never loaded (an `mtllib` line must not
//! make a server open a file).
//!
//! Before `tobj` sees the file, [`geometry_text`] reduces it to the geometry
//! statements in a form every OBJ reader agrees on, so that what exporters
//! really write loads:
//!
//! - UTF-16 text (with a byte-order mark) is transcoded, and bytes that are
//!   not UTF-8 (Latin-1 group or material names) are replaced: only names
//!   and comments can hold them, and neither matters to geometry;
//! - `\` line continuations are joined (the line numbers of later lines
//!   stay those of the file);
//! - `v` keeps its three coordinates (vertex colours and weights, which
//!   `tobj` refuses when only some vertices have them, are dropped);
//! - `mtllib` and `usemtl` are dropped, as are faces of fewer than three
//!   corners (counted as skipped, like points and lines).
//!
//! `tobj` reports errors without a line number, so a cheap pre-scan of the `v`
//! and `f` statements runs first: it finds the line of a malformed coordinate
//! or an out-of-range index (negative, relative indices included), and gives
//! the vertex and face counts of the file.

use super::text::{check_face_count, check_vertex_count, show, Lines};
use crate::{Format, LoadOptions, Location, MeshError, RawMesh};

const F: Format = Format::Obj;

/// The geometry statements of an OBJ file as plain UTF-8, one per line,
/// with the file's line numbering; and the number of faces with fewer than
/// three corners that were left out.
pub(crate) fn geometry_text(bytes: &[u8]) -> Result<(Vec<u8>, usize), MeshError> {
    let text = decode_text(bytes)?;
    let mut out = Vec::with_capacity(text.len());
    let mut skipped = 0usize;
    let mut logical = String::new();
    let mut pending_breaks = 0usize;
    let mut rest = text.as_str();
    while !rest.is_empty() {
        // Split at ASCII line endings: both pieces stay valid UTF-8.
        let (line, taken) = super::text::split_line(rest.as_bytes());
        let line = &rest[..line.len()];
        rest = &rest[taken..];
        let trimmed = line.trim_end();
        if let Some(head) = trimmed.strip_suffix('\\') {
            logical.push_str(head);
            logical.push(' ');
            pending_breaks += 1;
            continue;
        }
        logical.push_str(line);
        skipped += push_statement(&mut out, &logical);
        out.push(b'\n');
        // A joined statement keeps the numbering of the lines after it.
        out.extend(std::iter::repeat_n(b'\n', pending_breaks));
        logical.clear();
        pending_breaks = 0;
    }
    if !logical.is_empty() {
        skipped += push_statement(&mut out, &logical);
        out.push(b'\n');
    }
    Ok((out, skipped))
}

/// Writes the geometry form of one statement; returns 1 if it was a face
/// of fewer than three corners (left out).
fn push_statement(out: &mut Vec<u8>, line: &str) -> usize {
    let body = line.split('#').next().unwrap_or("");
    let mut tokens = body.split_ascii_whitespace();
    match tokens.next() {
        Some("v") => {
            out.extend_from_slice(b"v");
            for t in tokens.take(3) {
                out.push(b' ');
                out.extend_from_slice(t.as_bytes());
            }
            0
        }
        Some("f") if tokens.clone().count() < 3 => 1,
        Some("mtllib" | "usemtl") | None => 0,
        Some(_) => {
            out.extend_from_slice(body.trim().as_bytes());
            0
        }
    }
}

/// The file as UTF-8 text: UTF-16 with a byte-order mark transcoded, other
/// invalid bytes replaced.
fn decode_text(bytes: &[u8]) -> Result<String, MeshError> {
    let utf16 = |big: bool| -> Result<String, MeshError> {
        let units: Vec<u16> = bytes[2..]
            .chunks_exact(2)
            .map(|c| {
                if big {
                    u16::from_be_bytes([c[0], c[1]])
                } else {
                    u16::from_le_bytes([c[0], c[1]])
                }
            })
            .collect();
        Ok(String::from_utf16_lossy(&units))
    };
    match bytes {
        [0xFE, 0xFF, ..] => utf16(true),
        [0xFF, 0xFE, ..] => utf16(false),
        _ => {
            // Text never holds a NUL byte; a file that does is binary.
            if let Some(at) = bytes.iter().position(|&c| c == 0) {
                let line = bytes[..at].iter().filter(|&&c| c == b'\n').count() + 1;
                return Err(MeshError::malformed(
                    F,
                    Location::Line(line),
                    "not text (a NUL byte)",
                ));
            }
            let b = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
            Ok(String::from_utf8_lossy(b).into_owned())
        }
    }
}

pub fn parse(bytes: &[u8], opts: &LoadOptions) -> Result<RawMesh, MeshError> {
    let (text, short_faces) = geometry_text(bytes)?;
    let bytes = text.as_slice();
    let (file_vertices, file_faces) = prescan(bytes, opts)?;
    let load = tobj::LoadOptions {
        triangulate: false,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = std::io::Cursor::new(bytes);
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &load, |_| Err(tobj::LoadError::OpenFileFailed)).map_err(
            |e| MeshError::malformed(F, Location::Line(0), format!("the OBJ reader says: {e}")),
        )?;
    let mut raw = RawMesh {
        vertices: Vec::with_capacity(file_vertices),
        faces: Vec::with_capacity(file_faces),
        faces_skipped: short_faces,
        polygons: short_faces,
        ..RawMesh::default()
    };
    let mut corners: Vec<u32> = Vec::new();
    for model in &models {
        let m = &model.mesh;
        let base = raw.vertices.len();
        for p in m.positions.chunks_exact(3) {
            raw.vertices.push([p[0], p[1], p[2]]);
        }
        check_vertex_count(raw.vertices.len() as u64, opts)?;
        let local = |i: u32| {
            let i = i as usize;
            if i >= m.positions.len() / 3 {
                Err(MeshError::malformed(
                    F,
                    Location::Line(0),
                    "index out of range",
                ))
            } else {
                Ok((base + i) as u32)
            }
        };
        // `face_arities` is empty when every face is a triangle.
        if m.face_arities.is_empty() {
            for tri in m.indices.chunks_exact(3) {
                corners.clear();
                for &i in tri {
                    corners.push(local(i)?);
                }
                raw.push_polygon(&corners);
            }
        } else {
            let mut start = 0usize;
            for &n in &m.face_arities {
                let end = start + n as usize;
                let Some(face) = m.indices.get(start..end) else {
                    return Err(MeshError::malformed(
                        F,
                        Location::Line(0),
                        "face arities overrun",
                    ));
                };
                corners.clear();
                for &i in face {
                    corners.push(local(i)?);
                }
                raw.push_polygon(&corners);
                start = end;
            }
        }
        check_face_count(raw.faces.len() as u64, opts)?;
    }
    Ok(raw)
}

/// Validates `v` and `f` statements with line numbers; returns the number of
/// vertices and faces in the file.
fn prescan(bytes: &[u8], opts: &LoadOptions) -> Result<(usize, usize), MeshError> {
    let mut lines = Lines::new(bytes);
    let (mut nv, mut nf, mut polygons) = (0usize, 0usize, 0usize);
    while let Some(t) = lines.next_tokens() {
        let line = lines.line();
        let err = |msg: String| MeshError::malformed(F, Location::Line(line), msg);
        match t[0] {
            b"v" => {
                if t.len() < 4 {
                    return Err(err("a vertex needs three coordinates".into()));
                }
                for tok in &t[1..4] {
                    if super::text::parse_f64(tok).is_none() {
                        return Err(err(format!("coordinate {:?} is not a number", show(tok))));
                    }
                }
                nv += 1;
                check_vertex_count(nv as u64, opts)?;
            }
            b"f" => {
                if t.len() < 4 {
                    return Err(err("a face needs at least three corners".into()));
                }
                for tok in &t[1..] {
                    let v = tok.split(|&c| c == b'/').next().unwrap_or(b"");
                    let idx = super::text::parse_i64(v).ok_or_else(|| {
                        err(format!("face corner {:?} is not an index", show(tok)))
                    })?;
                    // OBJ indices are 1-based; negative ones count back from
                    // the last vertex defined so far.
                    let zero_based = if idx > 0 { idx - 1 } else { nv as i64 + idx };
                    if idx == 0 || zero_based < 0 || zero_based >= nv as i64 {
                        return Err(MeshError::IndexOutOfRange {
                            face: polygons,
                            index: idx,
                            vertex_count: nv,
                        });
                    }
                }
                polygons += 1;
                nf += t.len() - 3;
                check_face_count(nf as u64, opts)?;
            }
            _ => {}
        }
    }
    Ok((nv, nf))
}
