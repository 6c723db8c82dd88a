//! PLY (Stanford polygon format): ascii, binary little endian and binary big
//! endian; vertex coordinates of any scalar type (float, double, or integers);
//! faces from a `vertex_indices` or `vertex_index` list with any integer count
//! and index types; other elements and properties are skipped.

use super::text::{check_face_count, check_index, check_vertex_count, show};
use crate::{Format, LoadOptions, Location, MeshError, RawMesh};

const F: Format = Format::Ply;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &[u8]) -> Option<Scalar> {
        Some(match name {
            b"char" | b"int8" => Scalar::I8,
            b"uchar" | b"uint8" => Scalar::U8,
            b"short" | b"int16" => Scalar::I16,
            b"ushort" | b"uint16" => Scalar::U16,
            b"int" | b"int32" => Scalar::I32,
            b"uint" | b"uint32" => Scalar::U32,
            b"float" | b"float32" => Scalar::F32,
            b"double" | b"float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// The value at the start of `b` (at least `self.size()` bytes), binary.
    #[inline(always)]
    fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().unwrap();
                if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16, 2) as f64,
            Scalar::U16 => get!(u16, 2) as f64,
            Scalar::I32 => get!(i32, 4) as f64,
            Scalar::U32 => get!(u32, 4) as f64,
            Scalar::F32 => get!(f32, 4) as f64,
            Scalar::F64 => get!(f64, 8),
        }
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar {
        ty: Scalar,
        name: Vec<u8>,
    },
    List {
        count: Scalar,
        item: Scalar,
        name: Vec<u8>,
    },
}

impl Property {
    fn name(&self) -> &[u8] {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
    /// Fewest bytes one value of this property takes in a binary file.
    fn min_binary_size(&self) -> usize {
        match self {
            Property::Scalar { ty, .. } => ty.size(),
            Property::List { count, .. } => count.size(),
        }
    }
}

#[derive(Debug, Clone)]
struct Element {
    name: Vec<u8>,
    count: u64,
    props: Vec<Property>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Offset of the first body byte.
    body: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, MeshError> {
    if !bytes.starts_with(b"ply") {
        return Err(MeshError::malformed(
            F,
            Location::Line(1),
            "the first line must be `ply`",
        ));
    }
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        // Any line ending (Rhino writes lone `\r`); a header line must have one.
        let (line, taken) = super::text::split_line(&bytes[pos..]);
        if taken == line.len() {
            return Err(MeshError::truncated(
                F,
                Location::Line(line_no + 1),
                "the header has no `end_header` line",
            ));
        }
        pos += taken;
        line_no += 1;
        let t: Vec<&[u8]> = line
            .split(|c| c.is_ascii_whitespace())
            .filter(|t| !t.is_empty())
            .collect();
        let err = |msg: String| MeshError::malformed(F, Location::Line(line_no), msg);
        if line_no == 1 {
            if t.first() != Some(&&b"ply"[..]) {
                return Err(err("the first line must be `ply`".into()));
            }
            continue;
        }
        match t.first().copied() {
            None | Some(b"comment") | Some(b"obj_info") => {}
            Some(b"format") => {
                encoding = Some(match t.get(1).copied() {
                    Some(b"ascii") => Encoding::Ascii,
                    Some(b"binary_little_endian") => Encoding::Little,
                    Some(b"binary_big_endian") => Encoding::Big,
                    other => {
                        return Err(err(format!(
                            "unknown format {:?}",
                            show(other.unwrap_or(b""))
                        )))
                    }
                });
            }
            Some(b"element") => {
                if t.len() < 3 {
                    return Err(err("`element` needs a name and a count".into()));
                }
                let count = super::text::parse_u64(t[2]).ok_or_else(|| {
                    err(format!("element count {:?} is not an integer", show(t[2])))
                })?;
                elements.push(Element {
                    name: t[1].to_vec(),
                    count,
                    props: Vec::new(),
                });
            }
            Some(b"property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| err("`property` before any `element`".into()))?;
                let ty = |name: &[u8]| {
                    Scalar::parse(name).ok_or_else(|| err(format!("unknown type {:?}", show(name))))
                };
                let prop = if t.get(1) == Some(&&b"list"[..]) {
                    if t.len() < 5 {
                        return Err(err("`property list` needs two types and a name".into()));
                    }
                    let count = ty(t[2])?;
                    if !count.is_integer() {
                        return Err(err("a list count must have an integer type".into()));
                    }
                    Property::List {
                        count,
                        item: ty(t[3])?,
                        name: t[4].to_vec(),
                    }
                } else {
                    if t.len() < 3 {
                        return Err(err("`property` needs a type and a name".into()));
                    }
                    Property::Scalar {
                        ty: ty(t[1])?,
                        name: t[2].to_vec(),
                    }
                };
                el.props.push(prop);
            }
            Some(b"end_header") => break,
            // Exporters write stray lines (Blender 2.4: "Created by
            // Blender3D …"); nothing but the lines above has meaning.
            Some(_) => {}
        }
    }
    let encoding = encoding.ok_or_else(|| {
        MeshError::malformed(
            F,
            Location::Line(line_no),
            "the header has no `format` line",
        )
    })?;
    Ok(Header {
        encoding,
        elements,
        body: pos,
    })
}

/// Reads scalar values from the body, whatever the encoding.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
    encoding: Encoding,
}

impl Body<'_> {
    fn at(&self) -> Location {
        match self.encoding {
            Encoding::Ascii => Location::Line(self.line),
            _ => Location::Byte(self.pos as u64),
        }
    }

    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn read(&mut self, ty: Scalar) -> Result<f64, MeshError> {
        match self.encoding {
            Encoding::Ascii => self.read_ascii(ty),
            _ => self.read_binary(ty),
        }
    }

    fn read_binary(&mut self, ty: Scalar) -> Result<f64, MeshError> {
        let n = ty.size();
        if self.remaining() < n {
            return Err(MeshError::truncated(
                F,
                self.at(),
                "the body ends inside a value",
            ));
        }
        let value = ty.decode(&self.bytes[self.pos..], self.encoding == Encoding::Big);
        self.pos += n;
        Ok(value)
    }

    fn read_ascii(&mut self, ty: Scalar) -> Result<f64, MeshError> {
        while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
            let c = self.bytes[self.pos];
            if c == b'\n' || (c == b'\r' && self.bytes.get(self.pos + 1) != Some(&b'\n')) {
                self.line += 1;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let token = &self.bytes[start..self.pos];
        if token.is_empty() {
            return Err(MeshError::truncated(F, self.at(), "the body ends early"));
        }
        // A `float` property is single precision: read it as f32, as a
        // binary file would store it.
        let parsed = if ty == Scalar::F32 {
            super::text::parse_f32(token)
        } else {
            super::text::parse_f64(token)
        };
        let value = parsed.ok_or_else(|| {
            MeshError::malformed(F, self.at(), format!("{:?} is not a number", show(token)))
        })?;
        if ty.is_integer() && value.fract() != 0.0 {
            return Err(MeshError::malformed(
                F,
                self.at(),
                format!("{:?} is not an integer", show(token)),
            ));
        }
        Ok(value)
    }

    /// Ends one element record. An ASCII record is one line: values left on
    /// it are dropped (VCG writes more per-face values than its header
    /// declares), so that one odd record cannot shift every later one.
    fn end_record(&mut self) {
        if self.encoding == Encoding::Ascii {
            while self.pos < self.bytes.len() && !matches!(self.bytes[self.pos], b'\n' | b'\r') {
                self.pos += 1;
            }
        }
    }

    /// Reads a list's length, refusing one the remaining input cannot hold.
    fn read_list_len(&mut self, count: Scalar, item: Scalar) -> Result<usize, MeshError> {
        let n = self.read(count)?;
        if n < 0.0 {
            return Err(MeshError::malformed(F, self.at(), "negative list length"));
        }
        // An ascii value takes at least one digit and a separator (the last
        // may end the file); a binary one its size.
        let need = match self.encoding {
            Encoding::Ascii => 2.0 * n - 1.0,
            _ => n * item.size() as f64,
        };
        if need > self.remaining() as f64 {
            return Err(MeshError::truncated(
                F,
                self.at(),
                format!("a list of {n} values does not fit in the rest of the file"),
            ));
        }
        Ok(n as usize)
    }
}

pub fn parse(bytes: &[u8], opts: &LoadOptions) -> Result<RawMesh, MeshError> {
    let header = parse_header(bytes)?;
    let mut body = Body {
        bytes,
        pos: header.body,
        line: super::text::line_breaks(&bytes[..header.body]) + 1,
        encoding: header.encoding,
    };
    let nv = header
        .elements
        .iter()
        .find(|e| e.name == b"vertex")
        .map_or(0, |e| e.count);
    let nv = check_vertex_count(nv, opts)?;
    let mut raw = RawMesh::default();
    let mut corners: Vec<u32> = Vec::new();
    for el in &header.elements {
        // Refuse a count the rest of the file cannot hold before allocating.
        let min_record = match header.encoding {
            Encoding::Ascii => 2 * el.props.len().max(1),
            _ => el
                .props
                .iter()
                .map(Property::min_binary_size)
                .sum::<usize>()
                .max(1),
        };
        if el.count.saturating_mul(min_record as u64) > body.remaining() as u64 {
            return Err(MeshError::truncated(
                F,
                body.at(),
                format!(
                    "element {:?} declares {} records, more than the rest of the file holds",
                    show(&el.name),
                    el.count
                ),
            ));
        }
        if el.name == b"vertex" {
            let xyz =
                ["x", "y", "z"].map(|c| el.props.iter().position(|p| p.name() == c.as_bytes()));
            let [Some(ix), Some(iy), Some(iz)] = xyz else {
                return Err(MeshError::malformed(
                    F,
                    Location::Line(1),
                    "the vertex element has no x, y and z properties",
                ));
            };
            raw.vertices.reserve_exact(nv);
            // Binary records of scalars only (nearly every file): fixed-size
            // records decoded straight from the bytes, when all `nv` of them
            // fit (a second `vertex` element may declare fewer records than
            // the first; the general reader below reports what is missing).
            let scalars: Option<Vec<Scalar>> = el
                .props
                .iter()
                .map(|p| match p {
                    Property::Scalar { ty, .. } => Some(*ty),
                    Property::List { .. } => None,
                })
                .collect();
            if let (Some(types), false) = (scalars, header.encoding == Encoding::Ascii) {
                let big = header.encoding == Encoding::Big;
                let offset = |k: usize| types[..k].iter().map(|t| t.size()).sum::<usize>();
                let record: usize = offset(types.len());
                let fields = [ix, iy, iz].map(|k| (offset(k), types[k]));
                let end = nv
                    .checked_mul(record)
                    .and_then(|b| b.checked_add(body.pos))
                    .filter(|&end| end <= body.bytes.len());
                if let Some(end) = end {
                    raw.vertices.extend(
                        body.bytes[body.pos..end]
                            .chunks_exact(record)
                            .map(|r| fields.map(|(o, t)| t.decode(&r[o..], big))),
                    );
                    body.pos = end;
                    continue;
                }
            }
            for _ in 0..nv {
                let mut p = [0.0; 3];
                for (k, prop) in el.props.iter().enumerate() {
                    match prop {
                        Property::Scalar { ty, .. } => {
                            let v = body.read(*ty)?;
                            if k == ix {
                                p[0] = v;
                            } else if k == iy {
                                p[1] = v;
                            } else if k == iz {
                                p[2] = v;
                            }
                        }
                        Property::List { count, item, .. } => skip_list(&mut body, *count, *item)?,
                    }
                }
                raw.vertices.push(p);
                body.end_record();
            }
        } else if el.name == b"face" || el.name == b"tristrips" {
            let strips = el.name == b"tristrips";
            let Some(list) = el
                .props
                .iter()
                .position(|p| p.name() == b"vertex_indices" || p.name() == b"vertex_index")
            else {
                return Err(MeshError::malformed(
                    F,
                    Location::Line(1),
                    format!("the {} element has no vertex_indices list", show(&el.name)),
                ));
            };
            let declared = check_face_count(el.count, opts)?;
            // the count is within the face limit and the rest of the file
            // holds that many records (checked above): reserved at once,
            // not regrown while 10M faces are pushed
            if !strips {
                raw.faces.reserve_exact(declared);
            }
            let mut first = 0;
            if let ([Property::List { count, item, .. }], false, false) =
                (&el.props[..], strips, header.encoding == Encoding::Ascii)
            {
                // One list per record, binary (nearly every file): decoded
                // straight from the bytes while whole records remain; a
                // record that does not fit is left to the general reader
                // below, which reports it.
                if !item.is_integer() {
                    return Err(MeshError::malformed(
                        F,
                        Location::Line(1),
                        "vertex indices must have an integer type",
                    ));
                }
                let big = header.encoding == Encoding::Big;
                let (cs, is) = (count.size(), item.size());
                let bytes = body.bytes;
                let mut pos = body.pos;
                while first < el.count as usize && pos + cs <= bytes.len() {
                    let n = count.decode(&bytes[pos..], big);
                    // a count that is negative, not whole (a float count
                    // type) or beyond the rest of the file: the general
                    // reader reports it
                    let fits = (n >= 0.0 && n.fract() == 0.0 && n < u32::MAX as f64)
                        .then(|| (n as usize).checked_mul(is))
                        .flatten()
                        .and_then(|b| b.checked_add(pos + cs))
                        .is_some_and(|end| end <= bytes.len());
                    if !fits {
                        break;
                    }
                    let n = n as usize;
                    pos += cs;
                    corners.clear();
                    for c in 0..n {
                        let idx = item.decode(&bytes[pos + c * is..], big) as i64;
                        corners.push(check_index(idx, nv, first)?);
                    }
                    pos += n * is;
                    raw.push_polygon(&corners);
                    if n > 3 {
                        check_face_count(raw.faces.len() as u64, opts)?;
                    }
                    first += 1;
                }
                body.pos = pos;
                check_face_count(raw.faces.len() as u64, opts)?;
            }
            for face in first..el.count as usize {
                for (k, prop) in el.props.iter().enumerate() {
                    match prop {
                        Property::List { count, item, .. } if k == list => {
                            if !item.is_integer() {
                                return Err(MeshError::malformed(
                                    F,
                                    Location::Line(1),
                                    "vertex indices must have an integer type",
                                ));
                            }
                            let n = body.read_list_len(*count, *item)?;
                            corners.clear();
                            if strips {
                                // Triangle strips, -1 ending one strip
                                // and starting the next.
                                let mut strip: Vec<u32> = Vec::new();
                                for _ in 0..n {
                                    let idx = body.read(*item)? as i64;
                                    if idx == -1 {
                                        push_strip(&mut raw, &strip);
                                        strip.clear();
                                    } else {
                                        strip.push(check_index(idx, nv, face)?);
                                    }
                                    if strip.len() > 2 {
                                        check_face_count(
                                            (raw.faces.len() + strip.len()) as u64,
                                            opts,
                                        )?;
                                    }
                                }
                                push_strip(&mut raw, &strip);
                            } else {
                                for _ in 0..n {
                                    let idx = body.read(*item)?;
                                    corners.push(check_index(idx as i64, nv, face)?);
                                }
                                raw.push_polygon(&corners);
                            }
                            check_face_count(raw.faces.len() as u64, opts)?;
                        }
                        Property::List { count, item, .. } => skip_list(&mut body, *count, *item)?,
                        Property::Scalar { ty, .. } => {
                            body.read(*ty)?;
                        }
                    }
                }
                body.end_record();
            }
        } else {
            for _ in 0..el.count {
                for prop in &el.props {
                    match prop {
                        Property::Scalar { ty, .. } => {
                            body.read(*ty)?;
                        }
                        Property::List { count, item, .. } => skip_list(&mut body, *count, *item)?,
                    }
                }
                body.end_record();
            }
        }
    }
    Ok(raw)
}

/// Adds the triangles of one strip (alternate ones reversed, so that all
/// share the first one's winding).
fn push_strip(raw: &mut RawMesh, strip: &[u32]) {
    for i in 0..strip.len().saturating_sub(2) {
        let (a, b, c) = (strip[i], strip[i + 1], strip[i + 2]);
        if i % 2 == 0 {
            raw.push_polygon(&[a, b, c]);
        } else {
            raw.push_polygon(&[b, a, c]);
        }
    }
}

fn skip_list(body: &mut Body<'_>, count: Scalar, item: Scalar) -> Result<(), MeshError> {
    let n = body.read_list_len(count, item)?;
    for _ in 0..n {
        body.read(item)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A binary body of the file below: vertices (x float, red uchar,
    /// y double, z float), faces (uchar count, int indices): a quad, a
    /// triangle, a pentagon.
    fn binary(big: bool) -> Vec<u8> {
        let name = if big { "big" } else { "little" };
        let mut b = format!(
            "ply\nformat binary_{name}_endian 1.0\nelement vertex 5\nproperty float x\nproperty uchar red\nproperty double y\nproperty float z\nelement face 3\nproperty list uchar int vertex_indices\nend_header\n"
        )
        .into_bytes();
        let pts: [[f64; 3]; 5] = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.5],
            [1.0, 1.0, 0.25],
            [0.0, 1.0, 2.0],
            [0.5, 2.0, 1.0],
        ];
        for (i, p) in pts.iter().enumerate() {
            let (x, y, z) = (p[0] as f32, p[1], p[2] as f32);
            if big {
                b.extend(x.to_be_bytes());
                b.push(i as u8);
                b.extend(y.to_be_bytes());
                b.extend(z.to_be_bytes());
            } else {
                b.extend(x.to_le_bytes());
                b.push(i as u8);
                b.extend(y.to_le_bytes());
                b.extend(z.to_le_bytes());
            }
        }
        for face in [&[0i32, 1, 2, 3][..], &[0, 2, 4], &[4, 3, 2, 1, 0]] {
            b.push(face.len() as u8);
            for &i in face {
                b.extend(if big {
                    i.to_be_bytes()
                } else {
                    i.to_le_bytes()
                });
            }
        }
        b
    }

    #[test]
    fn binary_records_decode_as_their_ascii_text() {
        let text = b"ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty uchar red\nproperty double y\nproperty float z\nelement face 3\nproperty list uchar int vertex_indices\nend_header\n0 0 0 0\n1 1 0 0.5\n1 2 1 0.25\n0 3 1 2\n0.5 4 2 1\n4 0 1 2 3\n3 0 2 4\n5 4 3 2 1 0\n";
        let ascii = parse(text, &LoadOptions::default()).unwrap();
        assert_eq!(ascii.faces.len(), 2 + 1 + 3);
        for big in [false, true] {
            let raw = parse(&binary(big), &LoadOptions::default()).unwrap();
            assert_eq!(raw.vertices, ascii.vertices, "big endian: {big}");
            assert_eq!(raw.faces, ascii.faces, "big endian: {big}");
            assert_eq!(raw.polygons_triangulated, 2);
        }
    }

    #[test]
    fn every_byte_of_a_binary_body_changed_or_cut_gives_an_answer_not_a_panic() {
        for big in [false, true] {
            let whole = binary(big);
            // 5 vertex records of 17 bytes, 3 count bytes, 12 indices
            let body = whole.len() - (5 * 17 + 3 + 4 * 12);
            for at in body..whole.len() {
                for v in [0u8, 1, 3, 0x7f, 0x80, 0xff] {
                    let mut b = whole.clone();
                    b[at] = v;
                    let _ = parse(&b, &LoadOptions::default());
                }
                let _ = parse(&whole[..at], &LoadOptions::default());
            }
        }
    }

    #[test]
    fn a_second_shorter_vertex_element_is_an_error_not_a_panic() {
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
        b.extend(std::iter::repeat_n(0u8, 4 * 3 * 4));
        assert!(parse(&b, &LoadOptions::default()).is_err());
    }

    #[test]
    fn a_binary_face_cut_short_or_out_of_range_is_reported_where_it_is() {
        let whole = binary(false);
        // inside the last face's indices, and just after its count
        for cut in [whole.len() - 3, whole.len() - 4 * 5] {
            match parse(&whole[..cut], &LoadOptions::default()) {
                Err(MeshError::Truncated { .. }) => {}
                other => panic!("cut at {cut}: {other:?}"),
            }
        }
        // a list count of 2^32 − 1 (uint count type): beyond the file
        let mut huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n".to_vec();
        huge.extend(std::iter::repeat_n(0u8, 36));
        huge.extend(u32::MAX.to_le_bytes());
        huge.extend(std::iter::repeat_n(0u8, 12));
        match parse(&huge, &LoadOptions::default()) {
            Err(MeshError::Truncated { .. }) => {}
            other => panic!("{other:?}"),
        }
        let mut bad = whole.clone();
        let n = bad.len();
        bad[n - 4..].copy_from_slice(&7i32.to_le_bytes());
        match parse(&bad, &LoadOptions::default()) {
            Err(MeshError::IndexOutOfRange {
                face: 2, index: 7, ..
            }) => {}
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn ascii_with_extra_elements_and_properties() {
        let text = b"ply\r\nformat ascii 1.0\r\ncomment made by hand\r\nelement vertex 4\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\nproperty uchar red\r\nelement face 1\r\nproperty uchar flags\r\nproperty list uchar int vertex_index\r\nelement edge 1\r\nproperty int a\r\nproperty int b\r\nend_header\r\n0 0 0 1\r\n1 0 0 2\r\n1 1 0 3\r\n0 1 0 4\r\n7 4 0 1 2 3\r\n0 1\r\n";
        let raw = parse(text, &LoadOptions::default()).unwrap();
        assert_eq!(raw.vertices[2], [1.0, 1.0, 0.0]);
        assert_eq!(raw.faces, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn huge_declared_count_is_refused_before_allocating() {
        let text = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0";
        let err = parse(text, &LoadOptions::default()).unwrap_err();
        assert_eq!(err.code(), "truncated_file", "{err}");
    }
}
