//! OFF (Object File Format), with the `COFF`, `NOFF`, `CNOFF`, `STOFF` header
//! variants, `#` comments, counts on the header line or the next, extra
//! per-vertex and per-face values (colours, normals) ignored, and polygon faces
//! fan-triangulated.

use super::text::{
    bounded_capacity, check_face_count, check_index, check_vertex_count, show, Lines,
};
use super::text::{parse_f64, parse_i64, parse_u64};
use crate::{Format, LoadOptions, Location, MeshError, RawMesh};

const F: Format = Format::Off;

pub fn parse(bytes: &[u8], opts: &LoadOptions) -> Result<RawMesh, MeshError> {
    let mut lines = Lines::new(bytes);
    let header = lines
        .next_tokens()
        .ok_or_else(|| MeshError::truncated(F, Location::Line(1), "no OFF header"))?;
    let (word, glued) = split_glued_header(header[0]);
    let known: [&[u8]; 6] = [b"OFF", b"COFF", b"NOFF", b"CNOFF", b"STOFF", b"STCOFF"];
    // The header keyword is optional (geomview's OFF definition): a file may
    // start with its counts.
    let headerless = parse_u64(word).is_some();
    if matches!(word, b"appearance" | b"{" | b"LIST" | b"INST" | b"OOGL") {
        return Err(MeshError::Unsupported {
            format: F,
            feature: format!(
                "geomview OOGL container {:?} (only a plain OFF object is read)",
                show(word)
            ),
        });
    }
    if !headerless && !known.contains(&word) {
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
        // The binary body starts right after the header line.
        let start = bytes.len() - lines.remaining();
        return parse_binary(word, &bytes[start..], start, opts);
    }
    // Counts: "nv nf ne" either on the header line or on the next one; the
    // vertex count may be glued to the header word (ModelNet writes
    // `OFF3514 3546 0`).
    let counts: Vec<&[u8]> = if headerless {
        header.clone()
    } else if let Some(nv) = glued {
        std::iter::once(nv)
            .chain(header[1..].iter().copied())
            .collect()
    } else if header.len() > 1 {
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
    let mut t: Vec<&[u8]> = Vec::new();
    for i in 0..nv {
        if !lines.next_tokens_into(&mut t) {
            return Err(MeshError::truncated(
                F,
                Location::Line(lines.line() + 1),
                format!("file ends after {i} of {nv} vertices"),
            ));
        }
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
        let ends = |lines: &Lines<'_>| {
            MeshError::truncated(
                F,
                Location::Line(lines.line() + 1),
                format!("file ends after {face} of {nf} faces"),
            )
        };
        if !lines.next_tokens_into(&mut t) {
            return Err(ends(&lines));
        }
        let n = parse_u64(t[0]).ok_or_else(|| {
            MeshError::malformed(
                F,
                Location::Line(lines.line()),
                format!("face size {:?} is not a non-negative integer", show(t[0])),
            )
        })?;
        // OFF is free-form: a long face may go on over the next lines
        // (libigl writes them so). Anything after its corners on its last
        // line (a colour) is ignored.
        if n as usize >= t.len() {
            if n as usize > lines.remaining() {
                return Err(MeshError::malformed(
                    F,
                    Location::Line(lines.line()),
                    format!("face declares {n} corners but lists {}", t.len() - 1),
                ));
            }
            while n as usize >= t.len() {
                t.extend(lines.next_tokens().ok_or_else(|| ends(&lines))?);
            }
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

/// Binary OFF (`OFF BINARY`): counts, vertices and faces as 32-bit
/// integers and floats. geomview defines it big-endian with a colour count
/// (and colours) after each face's corners; pmp writes it in the machine's
/// order (little-endian) without one. Both are tried, and the layout that
/// ends exactly at the end of the file is taken.
///
/// `word` is the header keyword (`N`, `C` and `ST` add normals, colours
/// and texture coordinates to each vertex), `body` the bytes after the
/// header line, which starts at byte `offset` of the file.
fn parse_binary(
    word: &[u8],
    body: &[u8],
    offset: usize,
    opts: &LoadOptions,
) -> Result<RawMesh, MeshError> {
    let mut floats_per_vertex = 3;
    if word.starts_with(b"ST") {
        floats_per_vertex += 2;
    }
    let w = word.strip_prefix(b"ST").unwrap_or(word);
    if w.starts_with(b"C") {
        floats_per_vertex += 4;
    }
    if w.contains(&b'N') {
        floats_per_vertex += 3;
    }
    let mut first_error = None;
    for (big, colour_count) in [(true, true), (false, false), (false, true), (true, false)] {
        match binary_layout(body, big, colour_count, floats_per_vertex, offset, opts) {
            Ok(raw) => return Ok(raw),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    Err(first_error.unwrap_or(MeshError::NoTriangles))
}

fn binary_layout(
    body: &[u8],
    big: bool,
    colour_count: bool,
    floats_per_vertex: usize,
    offset: usize,
    opts: &LoadOptions,
) -> Result<RawMesh, MeshError> {
    let mut pos = 0usize;
    let word = |pos: &mut usize| -> Result<[u8; 4], MeshError> {
        let b = body.get(*pos..*pos + 4).ok_or_else(|| {
            MeshError::truncated(
                F,
                Location::Byte((offset + *pos) as u64),
                "the binary body ends early",
            )
        })?;
        *pos += 4;
        Ok([b[0], b[1], b[2], b[3]])
    };
    let int = |b: [u8; 4]| {
        if big {
            i32::from_be_bytes(b)
        } else {
            i32::from_le_bytes(b)
        }
    };
    let float = |b: [u8; 4]| {
        if big {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }
    };
    let nv = int(word(&mut pos)?);
    let nf = int(word(&mut pos)?);
    let _ne = word(&mut pos)?;
    if nv < 0 || nf < 0 {
        return Err(MeshError::malformed(
            F,
            Location::Byte(offset as u64),
            "negative counts",
        ));
    }
    let nv = check_vertex_count(nv as u64, opts)?;
    let nf = check_face_count(nf as u64, opts)?;
    if nv.saturating_mul(4 * floats_per_vertex) > body.len() {
        return Err(MeshError::truncated(
            F,
            Location::Byte((offset + body.len()) as u64),
            format!("{nv} vertices do not fit in the rest of the file"),
        ));
    }
    let mut raw = RawMesh {
        vertices: Vec::with_capacity(nv),
        faces: Vec::with_capacity(bounded_capacity(nf, body.len(), 16)),
        ..RawMesh::default()
    };
    for _ in 0..nv {
        let mut p = [0.0; 3];
        for slot in p.iter_mut() {
            *slot = float(word(&mut pos)?) as f64;
        }
        // Normals, colours, texture coordinates.
        for _ in 3..floats_per_vertex {
            word(&mut pos)?;
        }
        raw.vertices.push(p);
    }
    let mut corners: Vec<u32> = Vec::new();
    for face in 0..nf {
        let n = int(word(&mut pos)?);
        if n < 0 || n as usize > (body.len() - pos) / 4 {
            return Err(MeshError::malformed(
                F,
                Location::Byte((offset + pos - 4) as u64),
                format!("face {face} declares {n} corners"),
            ));
        }
        corners.clear();
        for _ in 0..n {
            let idx = int(word(&mut pos)?);
            corners.push(check_index(idx as i64, nv, face)?);
        }
        raw.push_polygon(&corners);
        if colour_count {
            let nc = int(word(&mut pos)?);
            if !(0..=4).contains(&nc) {
                return Err(MeshError::malformed(
                    F,
                    Location::Byte((offset + pos - 4) as u64),
                    format!("face {face} declares {nc} colour components"),
                ));
            }
            pos += 4 * nc as usize;
        }
        check_face_count(raw.faces.len() as u64, opts)?;
    }
    if body.len().saturating_sub(pos) > 3 {
        return Err(MeshError::malformed(
            F,
            Location::Byte((offset + pos) as u64),
            "bytes left after the last face",
        ));
    }
    Ok(raw)
}

/// Splits a header word such as `OFF3514` into `OFF` and `3514`; a word
/// without digits after a known header comes back whole.
pub(crate) fn split_glued_header(word: &[u8]) -> (&[u8], Option<&[u8]>) {
    let Some(at) = word.windows(3).position(|w| w == b"OFF").map(|i| i + 3) else {
        return (word, None);
    };
    let (head, rest) = word.split_at(at);
    if !rest.is_empty() && rest.iter().all(u8::is_ascii_digit) {
        (head, Some(rest))
    } else {
        (word, None)
    }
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

    #[test]
    fn modelnet_counts_glued_to_the_header() {
        let text = b"OFF4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n";
        let raw = parse(text, &LoadOptions::default()).unwrap();
        assert_eq!(raw.vertices.len(), 4);
        assert_eq!(raw.faces, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(
            split_glued_header(b"COFF12"),
            (&b"COFF"[..], Some(&b"12"[..]))
        );
        assert_eq!(split_glued_header(b"OFFX"), (&b"OFFX"[..], None));
    }
}
