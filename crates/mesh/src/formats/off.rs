//! OFF (Object File Format), with the `COFF`, `NOFF`, `CNOFF`, `STOFF` header
//! variants, `#` comments, counts on the header line or the next, extra
//! per-vertex and per-face values (colours, normals) ignored, and polygon faces
//! fan-triangulated.

use super::{bounded_capacity, check_face_count, check_index, check_vertex_count, show, Lines};
use super::{parse_f64, parse_i64, parse_u64};
use crate::{Format, LoadOptions, Location, MeshError, RawMesh};

const F: Format = Format::Off;

pub fn parse(bytes: &[u8], opts: &LoadOptions) -> Result<RawMesh, MeshError> {
    let mut lines = Lines::new(bytes);
    let header = lines
        .next_tokens()
        .ok_or_else(|| MeshError::truncated(F, Location::Line(1), "no OFF header"))?;
    let word = header[0];
    let known: [&[u8]; 6] = [b"OFF", b"COFF", b"NOFF", b"CNOFF", b"STOFF", b"STCOFF"];
    if !known.contains(&word) {
        if word.ends_with(b"OFF") {
            return Err(MeshError::Unsupported {
                format: F,
                feature: format!("header {:?} (only 3-D OFF is read)", show(word)),
            });
        }
        return Err(MeshError::malformed(
            F,
            Location::Line(lines.line()),
            format!("expected an OFF header, found {:?}", show(word)),
        ));
    }
    if header
        .get(1)
        .is_some_and(|t| t.eq_ignore_ascii_case(b"BINARY"))
    {
        return Err(MeshError::Unsupported {
            format: F,
            feature: "binary OFF".into(),
        });
    }
    // Counts: "nv nf ne" either on the header line or on the next one.
    let counts: Vec<&[u8]> = if header.len() > 1 {
        header[1..].to_vec()
    } else {
        lines.next_tokens().ok_or_else(|| {
            MeshError::truncated(F, Location::Line(lines.line() + 1), "no counts line")
        })?
    };
    if counts.len() < 2 {
        return Err(MeshError::malformed(
            F,
            Location::Line(lines.line()),
            "the counts line needs vertex and face counts",
        ));
    }
    let count = |t: &[u8], what: &str| {
        parse_u64(t).ok_or_else(|| {
            MeshError::malformed(
                F,
                Location::Line(lines.line()),
                format!("{what} count {:?} is not a non-negative integer", show(t)),
            )
        })
    };
    let nv = check_vertex_count(count(counts[0], "vertex")?, opts)?;
    let nf = check_face_count(count(counts[1], "face")?, opts)?;

    // Each vertex line is at least "0 0 0\n" (6 bytes), each face "3 0 0 0\n".
    let mut raw = RawMesh {
        vertices: Vec::with_capacity(bounded_capacity(nv, lines.remaining(), 6)),
        faces: Vec::with_capacity(bounded_capacity(nf, lines.remaining(), 8)),
        ..RawMesh::default()
    };
    for i in 0..nv {
        let t = lines.next_tokens().ok_or_else(|| {
            MeshError::truncated(
                F,
                Location::Line(lines.line() + 1),
                format!("file ends after {i} of {nv} vertices"),
            )
        })?;
        if t.len() < 3 {
            return Err(MeshError::malformed(
                F,
                Location::Line(lines.line()),
                "a vertex needs three coordinates",
            ));
        }
        let mut p = [0.0; 3];
        for k in 0..3 {
            p[k] = parse_f64(t[k]).ok_or_else(|| {
                MeshError::malformed(
                    F,
                    Location::Line(lines.line()),
                    format!("coordinate {:?} is not a number", show(t[k])),
                )
            })?;
        }
        raw.vertices.push(p);
    }
    let mut corners: Vec<u32> = Vec::new();
    for face in 0..nf {
        let t = lines.next_tokens().ok_or_else(|| {
            MeshError::truncated(
                F,
                Location::Line(lines.line() + 1),
                format!("file ends after {face} of {nf} faces"),
            )
        })?;
        let n = parse_u64(t[0]).ok_or_else(|| {
            MeshError::malformed(
                F,
                Location::Line(lines.line()),
                format!("face size {:?} is not a non-negative integer", show(t[0])),
            )
        })?;
        if n as usize >= t.len() {
            return Err(MeshError::malformed(
                F,
                Location::Line(lines.line()),
                format!("face declares {n} corners but lists {}", t.len() - 1),
            ));
        }
        corners.clear();
        for tok in &t[1..=n as usize] {
            let idx = parse_i64(tok).ok_or_else(|| {
                MeshError::malformed(
                    F,
                    Location::Line(lines.line()),
                    format!("vertex index {:?} is not an integer", show(tok)),
                )
            })?;
            corners.push(check_index(idx, nv, face)?);
        }
        raw.push_polygon(&corners);
        check_face_count(raw.faces.len() as u64, opts)?;
    }
    Ok(raw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_variants_comments_and_polygons() {
        let text = b"# a comment\nCOFF 5 2 0\n0 0 0 255 0 0 255\n1 0 0 1 1 1 1\n1 1 0 0 0 0 0\n0 1 0 # corner\n0.5 0.5 1e0\n4 0 1 2 3 10 20 30\n3 0 1 4\n";
        let raw = parse(text, &LoadOptions::default()).unwrap();
        assert_eq!(raw.vertices.len(), 5);
        assert_eq!(raw.faces, vec![[0, 1, 2], [0, 2, 3], [0, 1, 4]]);
        assert_eq!(raw.polygons, 2);
        assert_eq!(raw.polygons_triangulated, 1);
        let counts_on_next_line = b"NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 2 1 0\n";
        assert_eq!(
            parse(counts_on_next_line, &LoadOptions::default())
                .unwrap()
                .faces
                .len(),
            1
        );
    }
}
