//! Writers for every input format: used by the tests (write a generated mesh
//! out, read it back), by the benchmark builder, and by anyone converting.
//!
//! Coordinates are written with Rust's shortest round-trip formatting, so a
//! text file reads back to the same `f64` bits.

use std::fmt::Write as _;

use crate::Mesh;

mod gltf;
pub use gltf::{glb, glb_container, gltf_embedded, gltf_external, GltfGeometry, GltfOptions};

/// Wavefront OBJ: `v` and `f` statements, 1-based indices.
pub fn obj(mesh: &Mesh) -> Vec<u8> {
    let mut s = String::with_capacity(32 * (mesh.vertices.len() + mesh.faces.len()));
    s.push_str("# written by heatseek\n");
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {} {} {}", v[0], v[1], v[2]);
    }
    for f in &mesh.faces {
        let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s.into_bytes()
}

/// OFF with the counts on the line after the header.
pub fn off(mesh: &Mesh) -> Vec<u8> {
    let mut s = String::with_capacity(32 * (mesh.vertices.len() + mesh.faces.len()));
    let _ = writeln!(s, "OFF\n{} {} 0", mesh.vertices.len(), mesh.faces.len());
    for v in &mesh.vertices {
        let _ = writeln!(s, "{} {} {}", v[0], v[1], v[2]);
    }
    for f in &mesh.faces {
        let _ = writeln!(s, "3 {} {} {}", f[0], f[1], f[2]);
    }
    s.into_bytes()
}

/// PLY body encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// PLY with `x y z` as float (or double with `double`) and a
/// `list uchar int vertex_indices` face property.
pub fn ply(mesh: &Mesh, encoding: PlyEncoding, double: bool) -> Vec<u8> {
    let ty = if double { "double" } else { "float" };
    let enc = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        PlyEncoding::BinaryBigEndian => "binary_big_endian",
    };
    let mut out = format!(
        "ply\nformat {enc} 1.0\ncomment written by heatseek\nelement vertex {}\nproperty {ty} x\nproperty {ty} y\nproperty {ty} z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.vertices.len(),
        mesh.faces.len()
    )
    .into_bytes();
    let big = encoding == PlyEncoding::BinaryBigEndian;
    let put = |out: &mut Vec<u8>, b: &[u8]| {
        if big {
            out.extend(b.iter().rev());
        } else {
            out.extend_from_slice(b);
        }
    };
    for v in &mesh.vertices {
        for &c in v {
            match (encoding, double) {
                (PlyEncoding::Ascii, _) => {
                    let s = if double {
                        format!("{c} ")
                    } else {
                        format!("{} ", c as f32)
                    };
                    out.extend_from_slice(s.as_bytes());
                }
                (_, true) => put(&mut out, &c.to_le_bytes()),
                (_, false) => put(&mut out, &(c as f32).to_le_bytes()),
            }
        }
        if encoding == PlyEncoding::Ascii {
            out.push(b'\n');
        }
    }
    for f in &mesh.faces {
        if encoding == PlyEncoding::Ascii {
            out.extend_from_slice(format!("3 {} {} {}\n", f[0], f[1], f[2]).as_bytes());
        } else {
            out.push(3);
            for &i in f {
                put(&mut out, &(i as i32).to_le_bytes());
            }
        }
    }
    out
}

/// Face normal of triangle `f`, unit length (zero for a degenerate triangle).
fn normal(mesh: &Mesh, f: &[u32; 3]) -> [f64; 3] {
    let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
    let n = crate::vector::cross(crate::vector::sub(b, a), crate::vector::sub(c, a));
    let l = crate::vector::norm(n);
    if l > 0.0 {
        n.map(|x| x / l)
    } else {
        [0.0; 3]
    }
}

/// ASCII STL (coordinates as written by `{}` of f32, as STL is single precision).
pub fn stl_ascii(mesh: &Mesh) -> Vec<u8> {
    let mut s = String::from("solid heatseek\n");
    for f in &mesh.faces {
        let n = normal(mesh, f);
        let _ = writeln!(
            s,
            "  facet normal {} {} {}\n    outer loop",
            n[0] as f32, n[1] as f32, n[2] as f32
        );
        for &i in f {
            let v = mesh.vertices[i as usize];
            let _ = writeln!(
                s,
                "      vertex {} {} {}",
                v[0] as f32, v[1] as f32, v[2] as f32
            );
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid heatseek\n");
    s.into_bytes()
}

/// Binary STL. The header deliberately starts with "solid", as many exporters
/// write it, so readers must decide by the file size.
pub fn stl_binary(mesh: &Mesh) -> Vec<u8> {
    let mut out = Vec::with_capacity(84 + 50 * mesh.faces.len());
    let mut header = [b' '; 80];
    header[..14].copy_from_slice(b"solid heatseek");
    out.extend_from_slice(&header);
    out.extend_from_slice(&(mesh.faces.len() as u32).to_le_bytes());
    for f in &mesh.faces {
        for c in normal(mesh, f) {
            out.extend_from_slice(&(c as f32).to_le_bytes());
        }
        for &i in f {
            for c in mesh.vertices[i as usize] {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&0u16.to_le_bytes());
    }
    out
}
