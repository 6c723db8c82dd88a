//! glTF as real exporters write it: compressed (Draco, meshopt), quantized,
//! sparse, primitives sharing vertices, nodes shared by several parents, GPU
//! instancing, appearance extensions, application attributes, omitted
//! optional parts. Each file is made here from a generated mesh and must
//! load to the same clean mesh as the plain file, within the quantization
//! step where the encoding is lossy.

use heatseek_mesh::shapes::{icosphere, rotation, transformed};
use heatseek_mesh::write::{self, GltfGeometry, GltfOptions};
use heatseek_mesh::{load, Input, LoadOptions, LoadedMesh, Mesh};
use serde_json::{json, Value};

/// An icosphere moved off the origin and turned, so that no coordinate is
/// special (642 vertices, 1280 faces).
fn shape() -> Mesh {
    let s = transformed(
        &icosphere(1.0, 3),
        rotation([0.3, -1.0, 0.5], 0.9),
        2.5,
        [4.0, -1.5, 0.75],
    );
    Mesh {
        vertices: s
            .vertices
            .iter()
            .map(|v| v.map(|c| c as f32 as f64))
            .collect(),
        faces: s.faces,
    }
}

fn read(bytes: &[u8], name: &str) -> LoadedMesh {
    load(&Input::bytes(bytes).named(name), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn edited(mesh: &Mesh, opts: &GltfOptions, edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let mut doc: Value = serde_json::from_slice(&write::gltf_embedded(mesh, opts)).unwrap();
    edit(&mut doc);
    serde_json::to_vec(&doc).unwrap()
}

/// Checks that `got` is `want` up to vertex order: every vertex within
/// `tol` (per axis) of its counterpart, and the same oriented triangles.
fn assert_same_mesh(got: &Mesh, want: &Mesh, tol: f64, what: &str) {
    assert_eq!(
        got.vertices.len(),
        want.vertices.len(),
        "{what}: vertex count"
    );
    assert_eq!(got.faces.len(), want.faces.len(), "{what}: face count");
    // Match each wanted vertex to the nearest loaded one (brute force: the
    // meshes are small).
    let mut map = vec![u32::MAX; want.vertices.len()];
    let mut worst: f64 = 0.0;
    for (i, p) in want.vertices.iter().enumerate() {
        let (j, d) = got
            .vertices
            .iter()
            .enumerate()
            .map(|(j, q)| (j, (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0, f64::max)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        worst = worst.max(d);
        map[i] = j as u32;
    }
    assert!(
        worst <= tol,
        "{what}: a vertex moved by {worst:e} > {tol:e}"
    );
    let canonical = |f: [u32; 3]| {
        // The rotation that puts the smallest index first keeps orientation.
        let r = (0..3).min_by_key(|&k| f[k]).unwrap();
        [f[r], f[(r + 1) % 3], f[(r + 2) % 3]]
    };
    let mut a: Vec<[u32; 3]> = want
        .faces
        .iter()
        .map(|f| canonical(f.map(|i| map[i as usize])))
        .collect();
    let mut b: Vec<[u32; 3]> = got.faces.iter().map(|&f| canonical(f)).collect();
    a.sort_unstable();
    b.sort_unstable();
    assert!(a == b, "{what}: other triangles");
}

fn extent(m: &Mesh) -> [f64; 3] {
    let (lo, hi) = m.bounding_box().unwrap();
    [0, 1, 2].map(|k| hi[k] - lo[k])
}

#[test]
fn compressed_quantized_and_sparse_geometry_load_as_the_plain_mesh() {
    let mesh = shape();
    let plain = read(&write::glb(&mesh, &GltfOptions::default()), "p.glb").mesh;
    assert_same_mesh(&plain, &mesh, 0.0, "plain");
    let e = extent(&mesh);
    let max_extent = e.iter().copied().fold(0.0, f64::max);
    // Half a quantization step (the encoders round to the nearest level),
    // plus f32 rounding of the decoded value.
    let f32_slack = 1e-6 * max_extent;
    let cases: Vec<(&str, GltfGeometry, f64)> = vec![
        ("sparse", GltfGeometry::Sparse, 0.0),
        ("meshopt", GltfGeometry::Meshopt { exponential: false }, 0.0),
        (
            "meshopt, exponential filter",
            GltfGeometry::Meshopt { exponential: true },
            f32_slack,
        ),
        (
            "KHR_mesh_quantization (int16)",
            GltfGeometry::Quantized,
            0.5 * 0.5 * max_extent / 32767.0 + f32_slack,
        ),
        (
            "Draco edgebreaker, 14 bits",
            GltfGeometry::Draco {
                bits: 14,
                edgebreaker: true,
            },
            0.5 * max_extent / 16383.0 + f32_slack,
        ),
        (
            "Draco sequential, 11 bits",
            GltfGeometry::Draco {
                bits: 11,
                edgebreaker: false,
            },
            0.5 * max_extent / 2047.0 + f32_slack,
        ),
    ];
    for (what, geometry, tol) in cases {
        let opts = GltfOptions {
            geometry,
            ..GltfOptions::default()
        };
        for (name, bytes) in [
            ("c.glb", write::glb(&mesh, &opts)),
            ("c.gltf", write::gltf_embedded(&mesh, &opts)),
        ] {
            let got = read(&bytes, name);
            assert_same_mesh(&got.mesh, &plain, tol, &format!("{what} ({name})"));
            assert!(!got.report.changed(), "{what}: {}", got.report.summary());
        }
    }
    // The lossy encodings are really lossy (the tolerance is not vacuous).
    let draco = read(
        &write::glb(
            &mesh,
            &GltfOptions {
                geometry: GltfGeometry::Draco {
                    bits: 8,
                    edgebreaker: true,
                },
                ..GltfOptions::default()
            },
        ),
        "d.glb",
    );
    let moved = draco
        .mesh
        .vertices
        .iter()
        .map(|p| {
            plain
                .vertices
                .iter()
                .map(|q| (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0, f64::max))
                .fold(f64::MAX, f64::min)
        })
        .fold(0.0, f64::max);
    assert!(
        moved > 1e-4 && moved <= 0.5 * max_extent / 255.0 + f32_slack,
        "8-bit Draco moved {moved}"
    );
}

#[test]
fn primitives_sharing_one_position_accessor_read_it_once() {
    let mesh = shape();
    let bytes = write::glb(
        &mesh,
        &GltfOptions {
            primitives: 5,
            ..GltfOptions::default()
        },
    );
    let got = read(&bytes, "s.glb");
    // Five primitives over one accessor of 642 vertices: 642, not 5 · 642.
    assert_eq!(got.input_vertices, mesh.vertices.len());
    assert_eq!(got.report.welded_vertices, 0);
    assert_same_mesh(&got.mesh, &mesh, 0.0, "five primitives");
    // Under a vertex limit the file is far from (but 5 copies would pass).
    let tight = LoadOptions {
        max_vertices: mesh.vertices.len() + 10,
        ..LoadOptions::default()
    };
    load(&Input::bytes(&bytes).named("s.glb"), &tight).unwrap();
}

#[test]
fn what_exporters_write_that_the_spec_allows_or_viewers_accept() {
    let mesh = shape();
    let opts = GltfOptions::default();
    let plain = read(&write::glb(&mesh, &opts), "p.glb").mesh;
    let files: Vec<(&str, Vec<u8>)> = vec![
        (
            "appearance extensions required, with materials a strict reader refuses",
            edited(&mesh, &opts, |d| {
                let exts = json!([
                    "KHR_texture_transform",
                    "KHR_materials_pbrSpecularGlossiness",
                    "KHR_techniques_webgl",
                    "KHR_materials_clearcoat",
                    "KHR_materials_variants",
                    "KHR_texture_basisu",
                    "VENDOR_something_else"
                ]);
                d["extensionsUsed"] = exts.clone();
                d["extensionsRequired"] = exts;
                d["materials"] = json!([{"extensions": {
                    "KHR_materials_pbrSpecularGlossiness": {"diffuseFactor": [1, 1, 1, 1]},
                    "KHR_techniques_webgl": {"technique": 0, "values": {"u_light": [1, 2]}}},
                    "pbrMetallicRoughness": {"baseColorTexture": {"index": 7,
                        "extensions": {"KHR_texture_transform": {"scale": [2, 2]}}}}}]);
                d["meshes"][0]["primitives"][0]["material"] = json!(0);
                d["textures"] = json!([{"source": 99}]);
                d["animations"] = json!([{"channels": "not even an array"}]);
            }),
        ),
        (
            "application attributes (_FEATURE_ID_0, _DIRECTION)",
            edited(&mesh, &opts, |d| {
                d["meshes"][0]["primitives"][0]["attributes"]["_FEATURE_ID_0"] = json!(0);
                d["meshes"][0]["primitives"][0]["attributes"]["_DIRECTION"] = json!(0);
            }),
        ),
        (
            "POSITION without min and max",
            write::gltf_embedded(
                &mesh,
                &GltfOptions {
                    position_bounds: false,
                    ..opts.clone()
                },
            ),
        ),
        (
            "a scene without nodes",
            edited(&mesh, &opts, |d| d["scenes"] = json!([{}])),
        ),
        (
            "a default scene that does not exist",
            edited(&mesh, &opts, |d| {
                d["scene"] = json!(3);
                d.as_object_mut().unwrap().remove("scenes");
            }),
        ),
        (
            "an unknown primitive mode beside the triangles",
            edited(&mesh, &opts, |d| {
                let p = d["meshes"][0]["primitives"][0].clone();
                let mut odd = p.clone();
                odd["mode"] = json!(2147483647);
                d["meshes"][0]["primitives"] = json!([p, odd]);
            }),
        ),
        (
            "a UTF-8 byte-order mark",
            [b"\xEF\xBB\xBF".to_vec(), write::gltf_embedded(&mesh, &opts)].concat(),
        ),
    ];
    for (what, bytes) in files {
        let got = read(&bytes, "x.gltf");
        assert_same_mesh(&got.mesh, &plain, 0.0, what);
    }
}

#[test]
fn a_node_used_by_two_parents_is_placed_under_each() {
    let mesh = shape();
    let bytes = edited(&mesh, &GltfOptions::default(), |d| {
        d["nodes"] = json!([
            {"children": [2]},
            {"children": [2], "translation": [10.0, 0.0, 0.0]},
            {"mesh": 0}
        ]);
        d["scenes"] = json!([{"nodes": [0, 1]}]);
    });
    let got = read(&bytes, "two.gltf");
    assert_eq!(got.mesh.vertices.len(), 2 * mesh.vertices.len());
    assert_eq!(got.stats.components, 2);
    let (lo, hi) = got.mesh.bounding_box().unwrap();
    let (mlo, mhi) = mesh.bounding_box().unwrap();
    assert!((lo[0] - mlo[0]).abs() < 1e-9 && (hi[0] - (mhi[0] + 10.0)).abs() < 1e-5);
    // A real cycle is still refused, and says where.
    let cycle = edited(&mesh, &GltfOptions::default(), |d| {
        d["nodes"] = json!([{"children": [1], "mesh": 0}, {"children": [0]}]);
    });
    let err = load(
        &Input::bytes(&cycle).named("c.gltf"),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert_eq!(err.code(), "malformed_file");
    assert!(err.to_string().contains("nodes[1].children[0]"), "{err}");
}

#[test]
fn gpu_instancing_places_the_mesh_once_per_instance() {
    let mesh = shape();
    let bytes = edited(&mesh, &GltfOptions::default(), |d| {
        // Three translations (f32) in a second buffer.
        let t: Vec<u8> = [0.0f32, 0.0, 0.0, 20.0, 0.0, 0.0, 0.0, 0.0, -20.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        use base64::Engine as _;
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&t)
        );
        d["buffers"]
            .as_array_mut()
            .unwrap()
            .push(json!({"byteLength": 36, "uri": uri}));
        let view = d["bufferViews"].as_array().unwrap().len();
        d["bufferViews"]
            .as_array_mut()
            .unwrap()
            .push(json!({"buffer": 1, "byteLength": 36}));
        let acc = d["accessors"].as_array().unwrap().len();
        d["accessors"]
            .as_array_mut()
            .unwrap()
            .push(json!({"bufferView": view, "componentType": 5126, "count": 3, "type": "VEC3"}));
        d["nodes"][0]["extensions"] =
            json!({"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": acc}}});
        d["extensionsUsed"] = json!(["EXT_mesh_gpu_instancing"]);
        d["extensionsRequired"] = json!(["EXT_mesh_gpu_instancing"]);
    });
    let got = read(&bytes, "inst.gltf");
    assert_eq!(got.mesh.vertices.len(), 3 * mesh.vertices.len());
    assert_eq!(got.stats.components, 3);
    let (lo, hi) = got.mesh.bounding_box().unwrap();
    let (mlo, mhi) = mesh.bounding_box().unwrap();
    assert!((hi[0] - (mhi[0] + 20.0)).abs() < 1e-4, "{hi:?}");
    assert!((lo[2] - (mlo[2] - 20.0)).abs() < 1e-4, "{lo:?}");
}

#[test]
fn compressed_files_obey_the_load_limits() {
    let mesh = shape();
    let tight = LoadOptions {
        max_vertices: 100,
        ..LoadOptions::default()
    };
    for geometry in [
        GltfGeometry::Meshopt { exponential: false },
        GltfGeometry::Draco {
            bits: 14,
            edgebreaker: true,
        },
        GltfGeometry::Quantized,
        GltfGeometry::Sparse,
    ] {
        let bytes = write::glb(
            &mesh,
            &GltfOptions {
                geometry,
                ..GltfOptions::default()
            },
        );
        let err = load(&Input::bytes(&bytes).named("x.glb"), &tight).unwrap_err();
        assert_eq!(err.code(), "too_many_vertices", "{geometry:?}: {err}");
    }
}
