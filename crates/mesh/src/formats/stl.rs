//! STL, binary and ASCII. STL stores every triangle with its own three
//! corners, so every STL needs welding (done later by the repair pass).
//!
//! Binary or ASCII: a file whose size is exactly 84 + 50·n for the count n in
//! its header is binary even if its header starts with `solid` (many exporters
//! write that); otherwise a file starting with `solid`, without NUL bytes and
//! with a `facet` early on, is ASCII.

use super::text::{check_face_count, show, Lines};
use crate::{Format, LoadOptions, Location, MeshError, RawMesh};

const F: Format = Format::Stl;

pub fn parse(bytes: &[u8], opts: &LoadOptions) -> Result<RawMesh, MeshError> {
    let exact_binary = bytes.len() >= 84 && {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        84 + 50 * n == bytes.len() as u64
    };
    let trimmed = bytes
        .iter()
        .position(|c| !c.is_ascii_whitespace())
        .map_or(&bytes[..0], |s| &bytes[s..]);
    // Exporters that write "solid" into a binary header are common; a
    // truncated one must still read as binary. ASCII STL has no NUL bytes and
    // its first facet comes early.
    let head = &bytes[..bytes.len().min(1024)];
    let looks_ascii = trimmed.starts_with(b"solid")
        && !head.contains(&0)
        && (contains(head, b"facet") || contains(head, b"endsolid"));
    if !exact_binary && looks_ascii {
        parse_ascii(bytes, opts)
    } else {
        parse_binary(bytes, opts)
    }
}

fn contains(haystack: &[u8], needle: &[u8]) -> bool {
    haystack.windows(needle.len()).any(|w| w == needle)
}

fn parse_binary(bytes: &[u8], opts: &LoadOptions) -> Result<RawMesh, MeshError> {
    if bytes.len() < 84 {
        return Err(MeshError::truncated(
            F,
            Location::Byte(bytes.len() as u64),
            "a binary STL needs an 80-byte header and a triangle count",
        ));
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
    let nf = check_face_count(n, opts)?;
    super::text::check_vertex_count(3 * n, opts)?;
    let need = 84 + 50 * n;
    if (bytes.len() as u64) < need {
        let whole = (bytes.len() as u64 - 84) / 50;
        return Err(MeshError::truncated(
            F,
            Location::Byte(84 + 50 * whole),
            format!("header declares {n} triangles, the file holds {whole}"),
        ));
    }
    let mut raw = RawMesh {
        vertices: Vec::with_capacity(3 * nf),
        faces: Vec::with_capacity(nf),
        ..RawMesh::default()
    };
    for t in 0..nf {
        let rec = &bytes[84 + 50 * t..84 + 50 * (t + 1)];
        // 12 bytes of normal (ignored: recomputed from the corners), then three
        // corners of three little-endian f32, then a 2-byte attribute.
        let base = raw.vertices.len() as u32;
        for c in 0..3 {
            let mut p = [0.0; 3];
            for (k, pk) in p.iter_mut().enumerate() {
                let o = 12 + 12 * c + 4 * k;
                *pk = f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]) as f64;
            }
            raw.vertices.push(p);
        }
        raw.push_polygon(&[base, base + 1, base + 2]);
    }
    Ok(raw)
}

fn parse_ascii(bytes: &[u8], opts: &LoadOptions) -> Result<RawMesh, MeshError> {
    let mut lines = Lines::new(bytes);
    let mut raw = RawMesh::default();
    let mut in_solid = false;
    let mut in_loop = false;
    let mut corners: Vec<u32> = Vec::new();
    let err = |line: usize, msg: String| MeshError::malformed(F, Location::Line(line), msg);
    let mut t: Vec<&[u8]> = Vec::new();
    while lines.next_tokens_into(&mut t) {
        let line = lines.line();
        match t[0] {
            b"solid" => {
                if in_solid {
                    return Err(err(line, "`solid` inside a solid".into()));
                }
                in_solid = true;
            }
            b"endsolid" => {
                if !in_solid || in_loop {
                    return Err(err(line, "unexpected `endsolid`".into()));
                }
                in_solid = false;
            }
            b"facet" | b"endfacet" if in_solid && !in_loop => {}
            b"outer" if in_solid && !in_loop => {
                in_loop = true;
                corners.clear();
            }
            b"vertex" if in_loop => {
                if t.len() < 4 {
                    return Err(err(line, "a vertex needs three coordinates".into()));
                }
                let mut p = [0.0; 3];
                for k in 0..3 {
                    // STL is single precision by definition.
                    p[k] = super::text::parse_f32(t[k + 1]).ok_or_else(|| {
                        err(
                            line,
                            format!("coordinate {:?} is not a number", show(t[k + 1])),
                        )
                    })?;
                }
                super::text::check_vertex_count(raw.vertices.len() as u64 + 1, opts)?;
                corners.push(raw.vertices.len() as u32);
                raw.vertices.push(p);
            }
            b"endloop" if in_loop => {
                if corners.len() < 3 {
                    return Err(err(line, format!("a facet with {} corners", corners.len())));
                }
                raw.push_polygon(&corners);
                check_face_count(raw.faces.len() as u64, opts)?;
                in_loop = false;
            }
            other => {
                return Err(err(line, format!("unexpected {:?}", show(other))));
            }
        }
    }
    if in_solid || in_loop {
        return Err(MeshError::truncated(
            F,
            Location::Line(lines.line()),
            "file ends inside a solid (no `endsolid`)",
        ));
    }
    Ok(raw)
}
