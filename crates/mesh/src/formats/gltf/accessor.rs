//! Reading one accessor: its dense part (strided elements in a buffer view,
//! or zeros when it has no view) and its sparse substitutions, every
//! component widened to f64.
//!
//! Integer components are kept as integers unless the accessor is
//! `normalized`, which maps them to [0, 1] (unsigned) or [-1, 1] (signed) as
//! the spec defines; `KHR_mesh_quantization` uses both for positions, and
//! the node transform carries the dequantization scale.

use super::document::Accessor;
use crate::{Format, Location, MeshError};

/// The components of one accessor.
///
/// - `values`  count × `dims` components, element-major
#[derive(Debug, Clone)]
pub(super) struct Values {
    pub dims: usize,
    pub values: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Component {
    I8,
    U8,
    I16,
    U16,
    U32,
    F32,
}

impl Component {
    fn of(code: u64) -> Option<Component> {
        Some(match code {
            5120 => Component::I8,
            5121 => Component::U8,
            5122 => Component::I16,
            5123 => Component::U16,
            5125 => Component::U32,
            5126 => Component::F32,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Component::I8 | Component::U8 => 1,
            Component::I16 | Component::U16 => 2,
            Component::U32 | Component::F32 => 4,
        }
    }

    fn read(self, b: &[u8], normalized: bool) -> f64 {
        match self {
            Component::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Component::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Component::U16 => {
                let v = u16::from_le_bytes([b[0], b[1]]) as f64;
                if normalized {
                    v / 65535.0
                } else {
                    v
                }
            }
            Component::I16 => {
                let v = i16::from_le_bytes([b[0], b[1]]) as f64;
                if normalized {
                    (v / 32767.0).max(-1.0)
                } else {
                    v
                }
            }
            Component::U8 => {
                let v = b[0] as f64;
                if normalized {
                    v / 255.0
                } else {
                    v
                }
            }
            Component::I8 => {
                let v = b[0] as i8 as f64;
                if normalized {
                    (v / 127.0).max(-1.0)
                } else {
                    v
                }
            }
        }
    }
}

fn dims_of(kind: &str) -> Option<usize> {
    Some(match kind {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" | "MAT2" => 4,
        "MAT3" => 9,
        "MAT4" => 16,
        _ => return None,
    })
}

/// Reads accessor `a`. `view(v)` gives the bytes of buffer view `v` (made
/// readable by the caller) and its `byteStride`. The caller has bounded
/// `acc.count`.
pub(super) fn read_accessor<'v>(
    format: Format,
    a: u64,
    acc: &Accessor,
    view: &dyn Fn(u64) -> (&'v [u8], Option<u64>),
) -> Result<Values, MeshError> {
    let path = format!("accessors[{a}]");
    let malformed = |field: &str, msg: String| {
        MeshError::malformed(format, Location::json(format!("{path}.{field}")), msg)
    };
    let truncated = |field: &str, msg: String| {
        MeshError::truncated(format, Location::json(format!("{path}{field}")), msg)
    };
    let comp = Component::of(acc.component_type).ok_or_else(|| {
        malformed(
            "componentType",
            format!("unknown component type {}", acc.component_type),
        )
    })?;
    let dims = dims_of(&acc.kind)
        .ok_or_else(|| malformed("type", format!("unknown accessor type {:?}", acc.kind)))?;
    let elem = comp.size() * dims;
    let count = acc.count as usize;
    let normalized = acc.normalized;
    let mut values = Vec::with_capacity(count * dims);
    match acc.buffer_view {
        Some(v) => {
            let (data, stride) = view(v);
            let stride = match stride {
                Some(s) if s > 0 => s as usize,
                _ => elem,
            };
            if stride < elem {
                return Err(MeshError::malformed(
                    format,
                    Location::json(format!("bufferViews[{v}].byteStride")),
                    format!("a stride of {stride} bytes is smaller than the {elem}-byte element of accessor {a}"),
                ));
            }
            let start = acc.byte_offset as usize;
            if count > 0 {
                let end = (count - 1)
                    .checked_mul(stride)
                    .and_then(|x| x.checked_add(start))
                    .and_then(|x| x.checked_add(elem));
                if end.is_none_or(|e| e > data.len()) {
                    return Err(truncated(
                        "",
                        format!(
                            "{count} elements of {elem} bytes (stride {stride}) from offset {start} reach past the end of buffer view {v} ({} bytes)",
                            data.len()
                        ),
                    ));
                }
            }
            for i in 0..count {
                let at = start + i * stride;
                for k in 0..dims {
                    let b = &data[at + k * comp.size()..at + (k + 1) * comp.size()];
                    values.push(comp.read(b, normalized));
                }
            }
        }
        None => values.resize(count * dims, 0.0),
    }
    if let Some(sparse) = &acc.sparse {
        let n = sparse.count as usize;
        if sparse.count > acc.count {
            return Err(malformed(
                "sparse.count",
                format!("{n} substitutions in an accessor of {count} elements"),
            ));
        }
        let icomp = match Component::of(sparse.indices.component_type) {
            Some(c @ (Component::U8 | Component::U16 | Component::U32)) => c,
            _ => {
                return Err(malformed(
                    "sparse.indices.componentType",
                    "sparse indices must be unsigned integers".into(),
                ))
            }
        };
        let (idata, _) = view(sparse.indices.buffer_view);
        let (vdata, _) = view(sparse.values.buffer_view);
        let istart = sparse.indices.byte_offset as usize;
        let vstart = sparse.values.byte_offset as usize;
        let ifits = n
            .checked_mul(icomp.size())
            .and_then(|x| x.checked_add(istart))
            .is_some_and(|e| e <= idata.len());
        let vfits = n
            .checked_mul(elem)
            .and_then(|x| x.checked_add(vstart))
            .is_some_and(|e| e <= vdata.len());
        if !ifits {
            return Err(truncated(
                ".sparse.indices",
                "the sparse indices reach past the end of their buffer view".into(),
            ));
        }
        if !vfits {
            return Err(truncated(
                ".sparse.values",
                "the sparse values reach past the end of their buffer view".into(),
            ));
        }
        for k in 0..n {
            let at = istart + k * icomp.size();
            let target = icomp.read(&idata[at..at + icomp.size()], false) as usize;
            if target >= count {
                return Err(malformed(
                    "sparse.indices",
                    format!("sparse index {target} is past the {count} elements"),
                ));
            }
            for d in 0..dims {
                let at = vstart + k * elem + d * comp.size();
                values[target * dims + d] = comp.read(&vdata[at..at + comp.size()], normalized);
            }
        }
    }
    Ok(Values { dims, values })
}
