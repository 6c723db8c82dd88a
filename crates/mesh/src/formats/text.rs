//! What the format parsers share: the load limits checked before
//! allocating, lines and tokens of text formats, numbers, indices, and how
//! a bad token is shown in an error.

use crate::{LoadOptions, MeshError, RawMesh};

/// Refuses a declared vertex count above the limit, before anything is
/// allocated for it (each parser also bounds its capacity by what the rest of
/// the input could hold: [`bounded_capacity`]).
pub(crate) fn check_vertex_count(count: u64, opts: &LoadOptions) -> Result<usize, MeshError> {
    if count > opts.max_vertices as u64 {
        return Err(MeshError::TooManyVertices {
            count,
            limit: opts.max_vertices,
        });
    }
    Ok(count as usize)
}

/// Refuses a declared face count above the limit.
pub(crate) fn check_face_count(count: u64, opts: &LoadOptions) -> Result<usize, MeshError> {
    if count > opts.max_faces as u64 {
        return Err(MeshError::TooManyFaces {
            count,
            limit: opts.max_faces,
        });
    }
    Ok(count as usize)
}

pub(crate) fn check_limits(raw: &RawMesh, opts: &LoadOptions) -> Result<(), MeshError> {
    check_vertex_count(raw.vertices.len() as u64, opts)?;
    check_face_count(raw.faces.len() as u64, opts)?;
    Ok(())
}

/// Capacity to reserve for `declared` records when at least `min_record`
/// bytes of the `remaining` input are needed per record: never more than the
/// input could hold, so a lying header cannot make us allocate.
pub(crate) fn bounded_capacity(declared: usize, remaining: usize, min_record: usize) -> usize {
    declared.min(remaining / min_record.max(1))
}

/// Splits text into lines with 1-based numbers, comments (`#`…) removed.
pub(crate) struct Lines<'a> {
    rest: &'a [u8],
    line: usize,
}

impl<'a> Lines<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Lines {
            rest: bytes,
            line: 0,
        }
    }

    /// The 1-based number of the line returned last.
    pub(crate) fn line(&self) -> usize {
        self.line
    }

    /// Bytes not yet consumed.
    pub(crate) fn remaining(&self) -> usize {
        self.rest.len()
    }

    /// The next line that holds anything but whitespace and comments, split
    /// into whitespace-separated tokens.
    pub(crate) fn next_tokens(&mut self) -> Option<Vec<&'a [u8]>> {
        let mut tokens = Vec::new();
        self.next_tokens_into(&mut tokens).then_some(tokens)
    }

    /// [`Lines::next_tokens`] into a buffer the caller reuses (`out` is
    /// cleared first): no allocation per line on files of millions of
    /// lines. Returns false at the end of the input.
    pub(crate) fn next_tokens_into(&mut self, out: &mut Vec<&'a [u8]>) -> bool {
        out.clear();
        while !self.rest.is_empty() {
            let (mut line, taken) = split_line(self.rest);
            self.rest = &self.rest[taken..];
            self.line += 1;
            if let Some(hash) = line.iter().position(|&c| c == b'#') {
                line = &line[..hash];
            }
            out.extend(
                line.split(|c| c.is_ascii_whitespace())
                    .filter(|t| !t.is_empty()),
            );
            if !out.is_empty() {
                return true;
            }
        }
        false
    }
}

/// The first line of `rest` (without its ending) and how many bytes it
/// takes with its ending. Lines end in `\n`, `\r\n`, or a lone `\r` (old
/// Mac and Rhino exports); the last may have no ending, and then the two
/// lengths are equal.
pub(crate) fn split_line(rest: &[u8]) -> (&[u8], usize) {
    match rest.iter().position(|&c| c == b'\n' || c == b'\r') {
        None => (rest, rest.len()),
        Some(end) if rest[end..].starts_with(b"\r\n") => (&rest[..end], end + 2),
        Some(end) => (&rest[..end], end + 1),
    }
}

/// Line breaks in `b` (as [`split_line`] counts them).
pub(crate) fn line_breaks(mut b: &[u8]) -> usize {
    let mut n = 0;
    while !b.is_empty() {
        let (line, taken) = split_line(b);
        n += usize::from(taken > line.len());
        b = &b[taken..];
    }
    n
}

pub(crate) fn parse_f64(token: &[u8]) -> Option<f64> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

/// Parses a single-precision number and widens it, for formats whose
/// coordinates are f32 by definition.
pub(crate) fn parse_f32(token: &[u8]) -> Option<f64> {
    std::str::from_utf8(token)
        .ok()?
        .parse::<f32>()
        .ok()
        .map(f64::from)
}

pub(crate) fn parse_u64(token: &[u8]) -> Option<u64> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

pub(crate) fn parse_i64(token: &[u8]) -> Option<i64> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

/// Checks a 0-based index read from a file against the vertex count.
pub(crate) fn check_index(index: i64, vertex_count: usize, face: usize) -> Result<u32, MeshError> {
    if index < 0 || index as u64 >= vertex_count as u64 {
        return Err(MeshError::IndexOutOfRange {
            face,
            index,
            vertex_count,
        });
    }
    Ok(index as u32)
}

pub(crate) fn show(token: &[u8]) -> String {
    let s = String::from_utf8_lossy(&token[..token.len().min(40)]).into_owned();
    if token.len() > 40 {
        format!("{s}…")
    } else {
        s
    }
}
