//! Writes a seed corpus for the loader fuzz target: small generated meshes in
//! every format and every glTF encoding (quantized, sparse, meshopt, Draco),
//! and every case of the broken-input table, each prefixed by the fuzz
//! target's format selector byte.
//!
//! `cargo run -p heatseek-mesh --example fuzz_corpus -- OUT_DIR`

use heatseek_mesh::shapes::{icosphere, torus};
use heatseek_mesh::write::{self, GltfGeometry, GltfOptions, PlyEncoding};
use heatseek_mesh::{testdata, Format};

fn main() -> std::io::Result<()> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "corpus".into());
    std::fs::create_dir_all(&out)?;
    let shapes = [icosphere(1.0, 0), torus(1.0, 0.3, 6, 4)];
    let selector = |f: Format| Format::ALL.iter().position(|&g| g == f).unwrap_or(6) as u8;
    for (k, shape) in shapes.iter().enumerate() {
        let files: Vec<(Format, &str, Vec<u8>)> = vec![
            (Format::Obj, "obj", write::obj(shape)),
            (Format::Off, "off", write::off(shape)),
            (
                Format::Ply,
                "ply-ascii",
                write::ply(shape, PlyEncoding::Ascii, false),
            ),
            (
                Format::Ply,
                "ply-le",
                write::ply(shape, PlyEncoding::BinaryLittleEndian, true),
            ),
            (
                Format::Ply,
                "ply-be",
                write::ply(shape, PlyEncoding::BinaryBigEndian, false),
            ),
            (Format::Stl, "stl-ascii", write::stl_ascii(shape)),
            (Format::Stl, "stl-bin", write::stl_binary(shape)),
            (
                Format::Glb,
                "glb",
                write::glb(shape, &GltfOptions::default()),
            ),
            (
                Format::Gltf,
                "gltf",
                write::gltf_embedded(
                    shape,
                    &GltfOptions {
                        indexed: false,
                        parents: 2,
                        ..Default::default()
                    },
                ),
            ),
        ];
        let mut files = files;
        for (name, geometry) in [
            ("quantized", GltfGeometry::Quantized),
            ("sparse", GltfGeometry::Sparse),
            ("meshopt", GltfGeometry::Meshopt { exponential: false }),
            ("meshopt-exp", GltfGeometry::Meshopt { exponential: true }),
            (
                "draco-eb",
                GltfGeometry::Draco {
                    bits: 11,
                    edgebreaker: true,
                },
            ),
            (
                "draco-seq",
                GltfGeometry::Draco {
                    bits: 8,
                    edgebreaker: false,
                },
            ),
        ] {
            let opts = GltfOptions {
                geometry,
                primitives: 2,
                ..Default::default()
            };
            files.push((Format::Glb, name, write::glb(shape, &opts)));
        }
        for (format, name, bytes) in files {
            let mut data = vec![selector(format)];
            data.extend_from_slice(&bytes);
            std::fs::write(format!("{out}/{k}-{name}"), data)?;
        }
    }
    for (i, case) in testdata::broken_inputs().into_iter().enumerate() {
        let format = case.name.and_then(Format::from_file_name);
        let mut data = vec![format.map_or(7, selector)];
        data.extend_from_slice(&case.bytes);
        std::fs::write(format!("{out}/broken-{i}"), data)?;
    }
    Ok(())
}
