//! Wavefront OBJ through `tobj`, from memory: all objects and groups merged,
//! polygons fan-triangulated, materials never loaded (an `mtllib` line must not
//! make a server open a file).
//!
//! `tobj` reports errors without a line number, so a cheap pre-scan of the `v`
//! and `f` statements runs first: it finds the line of a malformed coordinate
//! or an out-of-range index (negative, relative indices included), and gives
//! the vertex and face counts of the file.

use super::{check_face_count, check_vertex_count, show, Lines};
use crate::{Format, LoadOptions, Location, MeshError, RawMesh};

const F: Format = Format::Obj;

pub fn parse(bytes: &[u8], opts: &LoadOptions) -> Result<RawMesh, MeshError> {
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
    if std::str::from_utf8(bytes).is_err() {
        let valid = std::str::from_utf8(bytes)
            .map_err(|e| e.valid_up_to())
            .unwrap_err();
        let line = bytes[..valid].iter().filter(|&&c| c == b'\n').count() + 1;
        return Err(MeshError::malformed(
            F,
            Location::Line(line),
            "not UTF-8 text",
        ));
    }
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
                    if super::parse_f64(tok).is_none() {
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
                    let idx = super::parse_i64(v).ok_or_else(|| {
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
