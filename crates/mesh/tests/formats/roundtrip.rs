//! Every format: write a generated mesh out, read it back, compare.

use heatseek_mesh::shapes::{icosphere, rotation, torus, transformed};
use heatseek_mesh::write::{self, GltfOptions, PlyEncoding};
use heatseek_mesh::{load, Format, Input, LoadOptions, LoadedMesh, Mesh};

/// A torus, turned so no coordinate is special, with every coordinate exactly
/// representable in f32 (STL and glTF store f32), so all formats carry the
/// very same numbers.
fn test_shape() -> Mesh {
    let t = transformed(
        &torus(2.0, 0.7, 24, 12),
        rotation([1.0, 2.0, 3.0], 0.7),
        1.5,
        [0.25, -3.0, 10.0],
    );
    Mesh {
        vertices: t
            .vertices
            .iter()
            .map(|v| v.map(|c| c as f32 as f64))
            .collect(),
        faces: t.faces,
    }
}

fn read(bytes: &[u8], name: &str) -> LoadedMesh {
    load(&Input::bytes(bytes).named(name), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn sorted_vertices(m: &Mesh) -> Vec<[u64; 3]> {
    let mut v: Vec<[u64; 3]> = m.vertices.iter().map(|p| p.map(f64::to_bits)).collect();
    v.sort_unstable();
    v
}

#[test]
fn same_shape_in_every_format_loads_to_the_same_clean_mesh() {
    let shape = test_shape();
    let area = shape.total_area();
    let files: Vec<(&str, Vec<u8>)> = vec![
        ("t.obj", write::obj(&shape)),
        ("t.off", write::off(&shape)),
        ("t.ply", write::ply(&shape, PlyEncoding::Ascii, false)),
        ("t.ply", write::ply(&shape, PlyEncoding::Ascii, true)),
        (
            "t.ply",
            write::ply(&shape, PlyEncoding::BinaryLittleEndian, false),
        ),
        (
            "t.ply",
            write::ply(&shape, PlyEncoding::BinaryLittleEndian, true),
        ),
        (
            "t.ply",
            write::ply(&shape, PlyEncoding::BinaryBigEndian, false),
        ),
        (
            "t.ply",
            write::ply(&shape, PlyEncoding::BinaryBigEndian, true),
        ),
        ("t.stl", write::stl_ascii(&shape)),
        ("t.stl", write::stl_binary(&shape)),
        ("t.glb", write::glb(&shape, &GltfOptions::default())),
        (
            "t.glb",
            write::glb(
                &shape,
                &GltfOptions {
                    indexed: false,
                    ..Default::default()
                },
            ),
        ),
        (
            "t.gltf",
            write::gltf_embedded(&shape, &GltfOptions::default()),
        ),
    ];
    for (i, (name, bytes)) in files.iter().enumerate() {
        let m = read(bytes, name);
        assert_eq!(
            m.mesh.vertices.len(),
            shape.vertices.len(),
            "file {i} ({name})"
        );
        assert_eq!(m.mesh.faces.len(), shape.faces.len(), "file {i} ({name})");
        assert!(
            sorted_vertices(&m.mesh) == sorted_vertices(&shape),
            "file {i} ({name}): other vertices"
        );
        let rel = (m.stats.area - area).abs() / area;
        assert!(
            rel < 1e-9,
            "file {i} ({name}): area {} vs {area}",
            m.stats.area
        );
        assert_eq!(m.stats.components, 1);
        assert_eq!(m.stats.boundary_edges, 0);
        assert_eq!(m.stats.non_manifold_edges, 0);
        assert_eq!(
            m.report.flipped_faces, 0,
            "file {i} ({name}) kept its orientation"
        );
    }
    // STL and non-indexed glTF store each corner on its own: welding is what
    // makes them one mesh again.
    let stl = read(&write::stl_binary(&shape), "t.stl");
    assert_eq!(stl.input_vertices, 3 * shape.faces.len());
    assert_eq!(
        stl.report.welded_vertices,
        3 * shape.faces.len() - shape.vertices.len()
    );
    // OFF and PLY keep the file's vertex order: the very same mesh, vertex for
    // vertex (tobj renumbers OBJ vertices in order of first use).
    for (name, bytes) in [
        ("t.off", write::off(&shape)),
        (
            "t.ply",
            write::ply(&shape, PlyEncoding::BinaryBigEndian, true),
        ),
    ] {
        let m = read(&bytes, name);
        assert!(m.mesh == shape, "{name}: not the same mesh");
        assert!(!m.report.changed(), "{name}: {}", m.report.summary());
    }
    assert!(!read(&write::obj(&shape), "t.obj").report.changed());
}

#[test]
fn format_is_detected_from_content_without_a_name() {
    let shape = test_shape();
    for (bytes, format) in [
        (write::obj(&shape), Format::Obj),
        (write::off(&shape), Format::Off),
        (
            write::ply(&shape, PlyEncoding::BinaryBigEndian, false),
            Format::Ply,
        ),
        (write::stl_binary(&shape), Format::Stl),
        (write::stl_ascii(&shape), Format::Stl),
        (write::glb(&shape, &GltfOptions::default()), Format::Glb),
        (
            write::gltf_embedded(&shape, &GltfOptions::default()),
            Format::Gltf,
        ),
    ] {
        let m = load(&Input::bytes(&bytes), &LoadOptions::default()).unwrap();
        assert_eq!(m.format, format);
        assert_eq!(m.mesh.faces.len(), shape.faces.len());
    }
}

#[test]
fn obj_with_quads_negative_indices_and_groups() {
    // A unit cube of six quads, written with relative (negative) indices, in
    // two groups that share vertices.
    let obj = b"# cube\nmtllib missing.mtl\no cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nvn 0 0 1\ng bottom_and_top\nusemtl red\nf -8 -5 -6 -7\nf -4//1 -3//1 -2//1 -1//1\ng sides\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";
    let m = read(obj, "cube.obj");
    assert_eq!(m.input_faces, 6);
    assert_eq!(m.report.polygons_triangulated, 6);
    assert_eq!(m.mesh.faces.len(), 12);
    assert_eq!(m.mesh.vertices.len(), 8, "{}", m.report.summary());
    assert!((m.stats.area - 6.0).abs() < 1e-12);
    assert_eq!(m.stats.boundary_edges, 0);
    assert_eq!(m.stats.components, 1);
}

#[test]
fn gltf_node_transform_is_applied_and_mirroring_keeps_orientation() {
    let sphere = icosphere(1.0, 2);
    let area = sphere.total_area();
    // Column-major: scale 2 (mirrored in x), rotate, translate.
    let r = rotation([0.0, 0.0, 1.0], 0.5);
    let s = [-2.0, 2.0, 2.0];
    let mut m = [0.0; 16];
    for c in 0..3 {
        for row in 0..3 {
            m[4 * c + row] = r[row][c] * s[c];
        }
    }
    m[12] = 5.0;
    m[13] = -1.0;
    m[14] = 0.5;
    m[15] = 1.0;
    // The writer stores M⁻¹·p, the loader applies M: the sphere comes back
    // where it was (up to f32 storage).
    let bytes = write::glb(
        &sphere,
        &GltfOptions {
            matrix: Some(m),
            indexed: true,
            parents: 3,
            ..Default::default()
        },
    );
    let loaded = read(&bytes, "s.glb");
    assert_eq!(loaded.mesh.vertices.len(), sphere.vertices.len());
    for (p, q) in loaded.mesh.vertices.iter().zip(&sphere.vertices) {
        for k in 0..3 {
            assert!((p[k] - q[k]).abs() < 1e-5, "{p:?} vs {q:?}");
        }
    }
    assert!((loaded.stats.area - area).abs() / area < 1e-5);
    // Orientation: the mirror would turn the sphere inside out unless the
    // loader reverses the winding, which it must.
    assert!(loaded.mesh.signed_volume() > 0.0);
    assert!(sphere.signed_volume() > 0.0);
}

#[test]
fn gltf_triangle_strips_and_fans() {
    use serde_json::json;
    // Positions: a row of 6 vertices for a strip (a 2×… ribbon) then a hexagon
    // fan centre + 7 rim points (the last closing the fan).
    let mut pos: Vec<[f32; 3]> = vec![];
    for i in 0..3 {
        pos.push([i as f32, 0.0, 0.0]);
        pos.push([i as f32, 1.0, 0.0]);
    }
    let strip_count = pos.len();
    pos.push([0.0, 0.0, 5.0]);
    for k in 0..=6 {
        let a = std::f32::consts::PI * 2.0 * k as f32 / 6.0;
        pos.push([a.cos(), a.sin(), 5.0]);
    }
    let mut bin = Vec::new();
    for p in &pos {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let fan_first = strip_count * 12;
    let doc = json!({
        "asset": {"version": "2.0"},
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [
            {"attributes": {"POSITION": 0}, "mode": 5},
            {"attributes": {"POSITION": 1}, "mode": 6},
            {"attributes": {"POSITION": 0}, "mode": 1}
        ]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": strip_count, "type": "VEC3", "min": [0,0,0], "max": [2,1,0]},
            {"bufferView": 0, "byteOffset": fan_first, "componentType": 5126, "count": 8, "type": "VEC3", "min": [-1,-1,5], "max": [1,1,5]}
        ],
        "bufferViews": [{"buffer": 0, "byteLength": bin.len()}],
        "buffers": [{"byteLength": bin.len()}]
    });
    let glb = write::glb_container(&doc, &bin);
    let m = read(&glb, "strip.glb");
    // Strip: 6 vertices → 4 triangles, a 2×1 ribbon; fan: 6 triangles of a
    // hexagon (the 7th rim point coincides with the 1st and is welded).
    assert_eq!(m.mesh.faces.len(), 4 + 6);
    assert_eq!(m.report.faces_skipped, 1, "the LINES primitive is skipped");
    let hexagon = 1.5 * 3f64.sqrt();
    assert!(
        (m.stats.area - (2.0 + hexagon)).abs() < 1e-6,
        "{}",
        m.stats.area
    );
    assert_eq!(m.stats.components, 2);
    // Strip triangles alternate winding on file; after loading they agree.
    assert_eq!(m.report.flipped_faces, 0);
    assert_eq!(m.report.orientation_conflicts, 0);
}

#[test]
fn gltf_external_buffer_only_inside_the_model_folder_for_local_ingest() {
    let shape = test_shape();
    let dir = tempfile::tempdir().unwrap();
    let (json, bin) = write::gltf_external(&shape, &GltfOptions::default(), "buffers/t.bin");
    std::fs::create_dir(dir.path().join("buffers")).unwrap();
    std::fs::write(dir.path().join("buffers/t.bin"), &bin).unwrap();
    let path = dir.path().join("t.gltf");
    std::fs::write(&path, &json).unwrap();

    let local = LoadOptions {
        allow_external_buffers: true,
        ..LoadOptions::default()
    };
    let m = heatseek_mesh::load_path(&path, &local).unwrap();
    assert_eq!(m.mesh.faces.len(), shape.faces.len());
    // Uploads never read the disk, even when handed a folder.
    let err = load(
        &Input::bytes(&json).named("t.gltf").in_folder(dir.path()),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert_eq!(err.code(), "external_reference");
    // A local file may not escape its folder.
    let (json, _) = write::gltf_external(&shape, &GltfOptions::default(), "../t.bin");
    std::fs::write(&path, &json).unwrap();
    let err = heatseek_mesh::load_path(&path, &local).unwrap_err();
    assert_eq!(err.code(), "external_reference", "{err}");
    let (json, _) = write::gltf_external(&shape, &GltfOptions::default(), "/etc/passwd");
    std::fs::write(&path, &json).unwrap();
    let err = heatseek_mesh::load_path(&path, &local).unwrap_err();
    assert_eq!(err.code(), "external_reference", "{err}");
}

#[test]
fn messy_soup_is_repaired_and_reported() {
    // Two copies of every face of a sphere (one reversed), a degenerate face,
    // STL-style unshared corners, and a far-away unreferenced vertex.
    let sphere = icosphere(1.0, 1);
    let mut v = vec![];
    let mut f = vec![];
    for (k, tri) in sphere.faces.iter().enumerate() {
        let base = v.len() as u32;
        for &i in tri {
            v.push(sphere.vertices[i as usize]);
        }
        // Alternate faces wound the other way.
        if k % 2 == 0 {
            f.push([base, base + 1, base + 2]);
        } else {
            f.push([base, base + 2, base + 1]);
        }
    }
    f.push(f[0]);
    f.push([0, 0, 1]);
    v.push([1e9, 1e9, 1e9]);
    let mesh = Mesh {
        vertices: v,
        faces: f,
    };
    let m = read(&write::off(&mesh), "messy.off");
    assert_eq!(m.mesh.vertices.len(), sphere.vertices.len());
    assert_eq!(m.mesh.faces.len(), sphere.faces.len());
    assert_eq!(m.report.unreferenced_vertices, 1);
    assert_eq!(m.report.duplicate_faces, 1);
    assert_eq!(m.report.degenerate_faces, 1);
    assert_eq!(m.report.flipped_faces, sphere.faces.len() / 2);
    assert!(m.mesh.signed_volume().abs() > 1.0, "consistently oriented");
    assert_eq!(m.stats.boundary_edges, 0);
}

#[test]
fn external_gltf_buffers_are_embedded_for_later_loading_without_the_folder() {
    use heatseek_mesh::embed_external_buffers;
    let dir = tempfile::tempdir().unwrap();
    let mesh = heatseek_mesh::shapes::torus(2.0, 0.5, 12, 6);
    let (json, bin) = heatseek_mesh::write::gltf_external(
        &mesh,
        &heatseek_mesh::write::GltfOptions::default(),
        "mesh.bin",
    );
    std::fs::write(dir.path().join("mesh.bin"), &bin).unwrap();
    let opts = LoadOptions {
        allow_external_buffers: true,
        ..LoadOptions::default()
    };
    let with_folder = load(
        &Input::bytes(&json).named("m.gltf").in_folder(dir.path()),
        &opts,
    )
    .unwrap();
    // Without its folder the original cannot be loaded…
    let refused = load(
        &Input::bytes(&json).named("m.gltf"),
        &LoadOptions::default(),
    );
    assert_eq!(refused.unwrap_err().code(), "external_reference");
    // …the embedded one can, and it is the same mesh.
    let embedded = embed_external_buffers(&json, dir.path()).unwrap();
    let alone = load(
        &Input::bytes(&embedded).named("m.gltf"),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(alone.mesh, with_folder.mesh);
    // The same rules as loading: nothing outside the folder is read.
    let escaping = String::from_utf8(json.clone())
        .unwrap()
        .replace("mesh.bin", "../mesh.bin");
    let err = embed_external_buffers(escaping.as_bytes(), dir.path()).unwrap_err();
    assert_eq!(err.code(), "external_reference");
    // A document without external buffers is unchanged.
    let plain = heatseek_mesh::write::gltf_embedded(&mesh, &Default::default());
    assert_eq!(embed_external_buffers(&plain, dir.path()).unwrap(), plain);
}

/// Text files as real exporters write them (each quirk seen in a corpus of
/// third-party files) load to the same mesh as the plain file.
#[test]
fn what_exporters_write_in_the_text_formats() {
    let shape = test_shape();
    let plain_off = String::from_utf8(write::off(&shape)).unwrap();
    let plain_obj = String::from_utf8(write::obj(&shape)).unwrap();
    let plain_ply = String::from_utf8(write::ply(&shape, PlyEncoding::Ascii, true)).unwrap();
    let stl = String::from_utf8(write::stl_ascii(&shape)).unwrap();
    let ply_binary = write::ply(&shape, PlyEncoding::BinaryLittleEndian, false);
    let mut cases: Vec<(&str, &str, Vec<u8>)> = vec![
        // ModelNet: counts glued to the header word.
        (
            "t.off",
            "OFF with counts glued to OFF",
            plain_off.replacen("OFF\n", "OFF", 1).into_bytes(),
        ),
        // geomview: the header word is optional.
        (
            "t.off",
            "OFF without its header word",
            plain_off.replacen("OFF\n", "", 1).into_bytes(),
        ),
        // libigl: one long face over several lines.
        ("t.off", "OFF face over several lines", {
            let mut lines: Vec<String> = plain_off.lines().map(String::from).collect();
            let last = lines.len() - 1;
            lines[last] = lines[last].replace(' ', "\n");
            (lines.join("\n") + "\n").into_bytes()
        }),
        (
            "t.off",
            "OFF with CR line endings",
            plain_off.replace('\n', "\r").into_bytes(),
        ),
        // Rhino: CR-only line endings in the header of a binary PLY.
        ("t.ply", "binary PLY with a CR-only header", {
            let end = ply_binary
                .windows(11)
                .position(|w| w == b"end_header\n")
                .unwrap()
                + 11;
            let mut b: Vec<u8> = ply_binary[..end]
                .iter()
                .map(|&c| if c == b'\n' { b'\r' } else { c })
                .collect();
            b.extend_from_slice(&ply_binary[end..]);
            b
        }),
        (
            "t.ply",
            "ASCII PLY with CR line endings",
            plain_ply.replace('\n', "\r").into_bytes(),
        ),
        // MeshLab: a texture-coordinate list and a texture number on each
        // face, and (VCG) more values on a line than the header declares;
        // Blender 2.4: a stray header line.
        (
            "t.ply",
            "PLY faces with texcoord lists, surplus values and a stray header line",
            {
                let (head, body) = plain_ply.split_once("end_header\n").unwrap();
                let head = head
                .replace("format ascii 1.0\n", "format ascii 1.0\nCreated by Blender3D 247\n")
                .replace(
                    "property list uchar int vertex_indices\n",
                    "property list uchar int vertex_indices\nproperty list uchar float texcoord\nproperty int texnumber\n",
                );
                let nv = shape.vertices.len();
                let body: Vec<String> = body
                    .lines()
                    .enumerate()
                    .map(|(i, l)| {
                        if i < nv {
                            l.to_string()
                        } else {
                            format!("{l} 6 0 0.5 1 0 0.5 1 0 9 9 9")
                        }
                    })
                    .collect();
                format!("{head}end_header\n{}\n", body.join("\n")).into_bytes()
            },
        ),
        // Old Stanford scans (MeshLab's samples): one triangle strip
        // element with -1 separators.
        ("t.ply", "PLY triangle strips", {
            let (head, body) = plain_ply.split_once("end_header\n").unwrap();
            let nv = shape.vertices.len();
            let head = head
                .replace(
                    &format!("element face {}\n", shape.faces.len()),
                    "element tristrips 1\n",
                )
                .replace(
                    "property list uchar int vertex_indices",
                    "property list int int vertex_indices",
                );
            let verts: Vec<&str> = body.lines().take(nv).collect();
            // Each triangle as its own 3-strip, the last followed by a
            // strip of two (no triangle) to test both separators.
            let mut strip: Vec<String> = Vec::new();
            for f in &shape.faces {
                strip.extend(f.iter().map(|i| i.to_string()));
                strip.push("-1".into());
            }
            strip.extend(["0".to_string(), "1".to_string()]);
            format!(
                "{head}end_header\n{}\n{} {}\n",
                verts.join("\n"),
                strip.len(),
                strip.join(" ")
            )
            .into_bytes()
        }),
        (
            "t.obj",
            "OBJ with line continuations",
            plain_obj.replacen("f ", "f \\\n", 5).into_bytes(),
        ),
        (
            "t.obj",
            "OBJ with vertex colours on some vertices, materials and a short face",
            {
                let mut s = String::from("mtllib missing.mtl\nusemtl \nf 1 2\n");
                for (i, l) in plain_obj.lines().enumerate() {
                    s.push_str(l);
                    if i % 2 == 0 && l.starts_with("v ") {
                        s.push_str(" 0.5 0.25 1");
                    }
                    s.push('\n');
                }
                s.into_bytes()
            },
        ),
        ("t.obj", "OBJ in UTF-16 with a byte-order mark", {
            let mut b = vec![0xFE, 0xFF];
            for u in plain_obj.encode_utf16() {
                b.extend(u.to_be_bytes());
            }
            b
        }),
        (
            "t.obj",
            "OBJ with Latin-1 in a group name",
            [
                b"g Terraind\xe6k\n".to_vec(),
                plain_obj.clone().into_bytes(),
            ]
            .concat(),
        ),
        (
            "t.stl",
            "ASCII STL with CR line endings",
            stl.replace('\n', "\r").into_bytes(),
        ),
    ];
    // Binary OFF: pmp writes it little-endian without per-face colour
    // counts, geomview big-endian with them.
    for big in [false, true] {
        let mut b = b"OFF BINARY\n".to_vec();
        let int = |v: i32| {
            if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        };
        for v in [shape.vertices.len() as i32, shape.faces.len() as i32, 0] {
            b.extend(int(v));
        }
        for p in &shape.vertices {
            for &c in p {
                b.extend(if big {
                    (c as f32).to_be_bytes()
                } else {
                    (c as f32).to_le_bytes()
                });
            }
        }
        for f in &shape.faces {
            b.extend(int(3));
            for &i in f {
                b.extend(int(i as i32));
            }
            if big {
                b.extend(int(0));
            }
        }
        cases.push((
            "t.off",
            if big {
                "binary OFF, geomview"
            } else {
                "binary OFF, pmp"
            },
            b,
        ));
    }
    for (name, what, bytes) in cases {
        let m = read(&bytes, name);
        assert_eq!(m.mesh.vertices.len(), shape.vertices.len(), "{what}");
        assert_eq!(m.mesh.faces.len(), shape.faces.len(), "{what}");
        assert!(
            sorted_vertices(&m.mesh) == sorted_vertices(&shape),
            "{what}: other vertices"
        );
        assert_eq!(m.report.flipped_faces, 0, "{what}: {}", m.report.summary());
    }
}
