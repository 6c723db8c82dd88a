//! A table of broken inputs across the formats, each with the error code the
//! loader must give: used by this crate's tests and by the server's tests,
//! which send every one of them over HTTP.

use base64::Engine as _;
use serde_json::{json, Value};

use crate::shapes::icosphere;
use crate::write::{self, GltfGeometry, GltfOptions, PlyEncoding};
use crate::Location;

/// One broken input.
pub struct Case {
    pub what: &'static str,
    pub name: Option<&'static str>,
    pub bytes: Vec<u8>,
    pub code: &'static str,
    /// Where parsing must say it stopped, when it can know.
    pub at: Option<Location>,
}

fn case(
    what: &'static str,
    name: &'static str,
    bytes: impl Into<Vec<u8>>,
    code: &'static str,
) -> Case {
    Case {
        what,
        name: Some(name),
        bytes: bytes.into(),
        code,
        at: None,
    }
}

fn at(mut c: Case, loc: Location) -> Case {
    c.at = Some(loc);
    c
}

/// A `.gltf` (buffers embedded) of `geometry`, edited by `edit`.
fn edited_gltf(geometry: GltfGeometry, edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let sphere = icosphere(1.0, 1);
    let bytes = write::gltf_embedded(
        &sphere,
        &GltfOptions {
            geometry,
            ..GltfOptions::default()
        },
    );
    let mut doc: Value = serde_json::from_slice(&bytes).expect("the writer writes JSON");
    edit(&mut doc);
    serde_json::to_vec_pretty(&doc).expect("JSON")
}

fn set(doc: &mut Value, pointer: &str, value: Value) {
    *doc.pointer_mut(pointer)
        .unwrap_or_else(|| panic!("{pointer} is in the written document")) = value;
}

fn json_at(path: &str, line: Option<usize>, column: Option<usize>) -> Location {
    Location::Json {
        path: path.into(),
        line,
        column,
    }
}

fn ply_header(format: &str, nv: u64, nf: u64) -> String {
    format!("ply\nformat {format} 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\nelement face {nf}\nproperty list uchar int vertex_indices\nend_header\n")
}

/// The broken inputs, each with the error code it must give.
pub fn broken_inputs() -> Vec<Case> {
    let sphere = icosphere(1.0, 1);
    let glb = write::glb(&sphere, &GltfOptions::default());
    let stl = write::stl_binary(&sphere);
    let ply_be = write::ply(&sphere, PlyEncoding::BinaryBigEndian, false);
    let gltf = String::from_utf8(write::gltf_embedded(&sphere, &GltfOptions::default())).unwrap();
    let (external, _) = write::gltf_external(&sphere, &GltfOptions::default(), "mesh.bin");
    let deep = write::glb(
        &sphere,
        &GltfOptions {
            parents: 200,
            ..Default::default()
        },
    );
    // A node that is its own grandchild.
    let cycle = gltf.replacen(
        "\"nodes\": [\n    {\n      \"mesh\": 0\n    }\n  ]",
        "\"nodes\": [{\"mesh\": 0, \"children\": [1]}, {\"children\": [0]}]",
        1,
    );
    assert_ne!(cycle, gltf, "the cycle was spliced in");
    let short_accessor = gltf.replacen("\"count\": 42", "\"count\": 4200", 1);
    assert_ne!(short_accessor, gltf);
    let bad_base64 = gltf.replacen("base64,", "base64,@@@", 1);
    // Found by fuzzing: gltf-json's validation itself panicked on this.
    let missing_accessor = gltf.replacen("\"POSITION\": 0", "\"POSITION\": 5", 1);
    assert_ne!(missing_accessor, gltf);

    let draco = GltfGeometry::Draco {
        bits: 14,
        edgebreaker: true,
    };
    let meshopt = GltfGeometry::Meshopt { exponential: false };
    let meshopt_ext = "/bufferViews/0/extensions/EXT_meshopt_compression";
    // A node graph where each level names the next one twice: 2^30 paths
    // (the mesh is on the root, so that no vertex limit stops it first).
    let mut dag_nodes: Vec<Value> = (0..30)
        .map(|k| json!({"children": [k + 1, k + 1]}))
        .collect();
    dag_nodes[0]["mesh"] = json!(0);
    dag_nodes.push(json!({}));
    let dag = edited_gltf(GltfGeometry::Plain, |d| set(d, "/nodes", json!(dag_nodes)));

    vec![
        case("empty input", "x.obj", b"".to_vec(), "empty_input"),
        at(case("OFF truncated in the vertices", "x.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n", "truncated_file"), Location::Line(5)),
        at(case("OFF garbage coordinate", "x.off", "OFF\n3 1 0\n0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n", "malformed_file"), Location::Line(4)),
        case("OFF header claims 2^40 vertices", "x.off", "OFF\n1099511627776 1 0\n0 0 0\n", "too_many_vertices"),
        case("OFF face index out of range", "x.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "index_out_of_range"),
        case("OFF NaN coordinate", "x.off", "OFF\n3 1 0\n0 0 0\nNaN 0 0\n0 1 0\n3 0 1 2\n", "non_finite_coordinate"),
        case("OFF infinite coordinate", "x.off", "OFF\n3 1 0\n0 0 0\ninf 0 0\n0 1 0\n3 0 1 2\n", "non_finite_coordinate"),
        case("OFF all faces degenerate", "x.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n3 0 0 1\n", "all_faces_degenerate"),
        case("OFF without faces (a point cloud)", "x.off", "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", "no_triangles"),
        case("OFF face lists fewer corners than it declares", "x.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", "malformed_file"),
        case("not an OFF header", "x.off", "FOO\n", "malformed_file"),
        case("binary OFF without a body", "x.off", "OFF BINARY\n", "truncated_file"),
        case("binary OFF with more faces than bytes", "x.off", {
            let mut b = b"OFF BINARY\n".to_vec();
            for v in [3i32, 1000, 0] {
                b.extend(v.to_be_bytes());
            }
            b.extend([0u8; 36]);
            b
        }, "truncated_file"),
        case("OFF inside a geomview appearance block", "x.off", "appearance { shading flat }\nOFF\n3 1 0\n", "unsupported_feature"),
        at(case("binary PLY truncated body", "x.ply", ply_be[..ply_be.len() - 7].to_vec(), "truncated_file"), Location::Byte(ply_be.len() as u64 - 12)),
        case("PLY header claims 2^40 vertices", "x.ply", ply_header("binary_little_endian", 1 << 40, 1), "too_many_vertices"),
        case("PLY header claims more records than the body holds", "x.ply", ply_header("binary_little_endian", 1_000_000, 1) + "abc", "truncated_file"),
        case("PLY without end_header", "x.ply", "ply\nformat ascii 1.0\nelement vertex 3\n", "truncated_file"),
        case("PLY unknown property type", "x.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty quaternion x\nend_header\n", "malformed_file"),
        case("PLY face index out of range", "x.ply", ply_header("ascii", 3, 1) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "index_out_of_range"),
        case("PLY list length larger than the file", "x.ply", {
            let mut b = ply_header("binary_little_endian", 3, 1).into_bytes();
            b.extend(std::iter::repeat_n(0u8, 36));
            b.push(255);
            b.extend([0u8; 8]);
            b
        }, "truncated_file"),
        case("PLY garbage", "x.ply", b"\x00\xff\x13garbage".to_vec(), "malformed_file"),
        at(case("binary STL truncated", "x.stl", stl[..stl.len() - 60].to_vec(), "truncated_file"), Location::Byte(84 + 50 * (sphere.faces.len() as u64 - 2))),
        case("binary STL claims 4 billion triangles", "x.stl", {
            let mut b = vec![0u8; 80];
            b.extend(u32::MAX.to_le_bytes());
            b
        }, "too_many_faces"),
        case("ASCII STL without endsolid", "x.stl", "solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n", "truncated_file"),
        at(case("ASCII STL garbage in a facet", "x.stl", "solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 x 0\n", "malformed_file"), Location::Line(5)),
        at(case("OBJ garbage coordinate", "x.obj", "v 0 0 0\nv 1 0 0\nv 0 one 0\nf 1 2 3\n", "malformed_file"), Location::Line(3)),
        case("OBJ index out of range", "x.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "index_out_of_range"),
        case("OBJ negative index before any vertex", "x.obj", "f -1 -2 -3\nv 0 0 0\n", "index_out_of_range"),
        case("OBJ that is not text", "x.obj", b"v 0 0 0\n\xff\xfe\x00\x01".to_vec(), "malformed_file"),
        case("OBJ with vertices only", "x.obj", "v 0 0 0\nv 1 0 0\n", "no_triangles"),
        case("GLB garbage after the magic (a length it does not have)", "x.glb", b"glTF\x02\x00\x00\x00garbage-garbage-garbage".to_vec(), "truncated_file"),
        case("GLB header declares a length under 12 bytes", "x.glb", b"glTF\x02\x00\x00\x00\x05\x00\x00\x00{}".to_vec(), "malformed_file"),
        case("GLB truncated", "x.glb", glb[..glb.len() / 2].to_vec(), "truncated_file"),
        case("GLB written out as base64 text", "x.glb", base64::engine::general_purpose::STANDARD.encode(&glb), "malformed_file"),
        case("glTF JSON truncated", "x.gltf", gltf[..gltf.len() / 2].to_string(), "truncated_file"),
        case("glTF external buffer in an upload", "x.gltf", external, "external_reference"),
        case("glTF deeply nested nodes", "x.glb", deep, "nesting_too_deep"),
        at(case("glTF node cycle", "x.gltf", cycle, "malformed_file"), Location::json("nodes[1].children[0]")),
        case("glTF node graph of 2^30 placements", "x.gltf", dag, "too_many_instances"),
        case("glTF 1.0", "x.gltf", r#"{"asset": {"version": "1.0"}, "meshes": {"box": {}}}"#, "unsupported_feature"),
        case("GLB version 1 (binary glTF 1.0)", "x.glb", b"glTF\x01\x00\x00\x00\x14\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00".to_vec(), "unsupported_feature"),
        at(case("glTF JSON syntax error", "x.gltf", "{\"asset\": {\"version\": \"2.0\"},\n  \"meshes\": [}\n", "malformed_file"), json_at("", Some(2), Some(14))),
        at(case("glTF value of the wrong type", "x.gltf", "{\"asset\": {\"version\": \"2.0\"},\n\"accessors\": [{\"count\": \"many\"}]}", "malformed_file"), json_at("accessors[0].count", Some(2), Some(30))),
        case("glTF requires Gaussian splats", "x.gltf", edited_gltf(GltfGeometry::Plain, |d| d["extensionsRequired"] = json!(["KHR_gaussian_splatting"])), "unsupported_feature"),
        case("glTF geometry in an unknown required extension", "x.gltf", edited_gltf(GltfGeometry::Plain, |d| {
            d["extensionsRequired"] = json!(["VENDOR_mesh_compression"]);
            d["accessors"][0].as_object_mut().map(|a| a.remove("bufferView"));
        }), "unsupported_feature"),
        at(case("glTF sparse count over the accessor's", "x.gltf", edited_gltf(GltfGeometry::Sparse, |d| set(d, "/accessors/0/sparse/count", json!(100_000))), "malformed_file"), Location::json("accessors[0].sparse.count")),
        case("glTF sparse values past their view", "x.gltf", edited_gltf(GltfGeometry::Sparse, |d| d["accessors"][0]["sparse"]["values"]["byteOffset"] = json!(4096)), "truncated_file"),
        case("glTF Draco stream cut short", "x.gltf", edited_gltf(draco, |d| set(d, "/bufferViews/0/byteLength", json!(24))), "malformed_file"),
        case("glTF Draco stream that starts mid-way", "x.gltf", edited_gltf(draco, |d| {
            let len = d["bufferViews"][0]["byteLength"].as_u64().unwrap_or(16);
            set(d, "/bufferViews/0/byteOffset", json!(8));
            set(d, "/bufferViews/0/byteLength", json!(len - 8));
        }), "malformed_file"),
        at(case("glTF Draco POSITION id missing", "x.gltf", edited_gltf(draco, |d| set(d, "/meshes/0/primitives/0/extensions/KHR_draco_mesh_compression/attributes/POSITION", json!(7))), "malformed_file"), Location::json("meshes[0].primitives[0].extensions.KHR_draco_mesh_compression")),
        at(case("glTF meshopt stride the decoder refuses", "x.gltf", edited_gltf(meshopt, |d| set(d, &format!("{meshopt_ext}/byteStride"), json!(6))), "malformed_file"), Location::json("bufferViews[0].extensions.EXT_meshopt_compression")),
        case("glTF meshopt stream cut short", "x.gltf", edited_gltf(meshopt, |d| set(d, &format!("{meshopt_ext}/byteLength"), json!(16))), "malformed_file"),
        case("glTF meshopt stream past its buffer", "x.gltf", edited_gltf(meshopt, |d| set(d, &format!("{meshopt_ext}/byteOffset"), json!(1 << 20))), "truncated_file"),
        at(case("glTF meshopt view read without its extension", "x.gltf", edited_gltf(meshopt, |d| {
            d["bufferViews"][0].as_object_mut().map(|v| v.remove("extensions"));
        }), "malformed_file"), Location::json("buffers[1]")),
        case("PLY triangle strip index out of range", "x.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2 9\n", "index_out_of_range"),
        case("glTF accessor beyond its buffer", "x.gltf", short_accessor, "truncated_file"),
        case("glTF data URI that is not base64", "x.gltf", bad_base64, "malformed_file"),
        case("glTF POSITION names a missing accessor", "x.gltf", missing_accessor, "malformed_file"),
        Case { what: "no name, unknown content", name: None, bytes: b"\x89PNG\r\n\x1a\n....".to_vec(), code: "unknown_format", at: None },
        case("wrong extension: OBJ text named .ply", "x.ply", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "malformed_file"),
    ]
}
