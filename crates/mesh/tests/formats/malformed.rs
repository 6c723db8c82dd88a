//! Broken inputs across the formats: each gives its typed error (and none
//! panics, hangs or allocates what its header claims).

use heatseek_mesh::shapes::icosphere;
use heatseek_mesh::testdata::broken_inputs as cases;
use heatseek_mesh::write::{self, GltfOptions, PlyEncoding};
use heatseek_mesh::{load, Input, LoadOptions, MeshError};

#[test]
fn every_broken_input_gives_its_typed_error() {
    let cases = cases();
    assert!(cases.len() >= 50);
    let mut wrong = Vec::new();
    for c in &cases {
        let mut input = Input::bytes(&c.bytes);
        input.name = c.name;
        let err = match load(&input, &LoadOptions::default()) {
            Ok(m) => {
                wrong.push(format!(
                    "{}: loaded {} faces instead of failing",
                    c.what,
                    m.mesh.faces.len()
                ));
                continue;
            }
            Err(e) => e,
        };
        assert!(!err.to_string().is_empty());
        if err.code() != c.code {
            wrong.push(format!(
                "{}: {} instead of {} ({err})",
                c.what,
                err.code(),
                c.code
            ));
        }
        if let Some(loc) = &c.at {
            match &err {
                MeshError::Malformed { at, .. } | MeshError::Truncated { at, .. } if at == loc => {}
                other => wrong.push(format!("{}: at {loc} expected, got {other}", c.what)),
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn a_wrong_guess_says_what_the_content_looks_like() {
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let err = load(
        &Input::bytes(obj.as_bytes()).named("x.ply"),
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("looks like OBJ"), "{err}");
}

#[test]
fn a_glb_sent_as_base64_text_is_named_so() {
    use base64::Engine;
    let glb = write::glb(&icosphere(1.0, 1), &GltfOptions::default());
    let text = base64::engine::general_purpose::STANDARD.encode(&glb);
    let load_glb = |bytes: &[u8]| {
        load(&Input::bytes(bytes).named("x.glb"), &LoadOptions::default()).unwrap_err()
    };
    for bytes in [
        text.clone(),
        format!("data:model/gltf-binary;base64,{text}"),
        format!("\n{text}\n"),
    ] {
        let err = load_glb(bytes.as_bytes());
        assert_eq!(err.code(), "malformed_file");
        assert!(err.to_string().contains("base64"), "{err}");
    }
    // Without a name, the content is recognized as such.
    let err = load(&Input::bytes(text.as_bytes()), &LoadOptions::default()).unwrap_err();
    assert!(err.to_string().contains("base64"), "{err}");
    // Other text that is not a GLB gets the plain message.
    let err = load_glb(b"Z2xVRg not quite");
    assert!(!err.to_string().contains("base64"), "{err}");
    // The decoded bytes load.
    let decoded = base64::engine::general_purpose::STANDARD
        .decode(text.as_bytes())
        .unwrap();
    assert!(load(
        &Input::bytes(&decoded).named("x.glb"),
        &LoadOptions::default()
    )
    .is_ok());
}

#[test]
fn configured_limits_are_enforced_in_every_format() {
    let sphere = icosphere(1.0, 2);
    let tight = LoadOptions {
        max_vertices: 100,
        max_faces: 10_000,
        ..LoadOptions::default()
    };
    for (name, bytes) in [
        ("x.obj", write::obj(&sphere)),
        ("x.off", write::off(&sphere)),
        (
            "x.ply",
            write::ply(&sphere, PlyEncoding::BinaryLittleEndian, true),
        ),
        ("x.stl", write::stl_binary(&sphere)),
        ("x.stl", write::stl_ascii(&sphere)),
        ("x.glb", write::glb(&sphere, &GltfOptions::default())),
    ] {
        let err = load(&Input::bytes(&bytes).named(name), &tight).unwrap_err();
        assert_eq!(err.code(), "too_many_vertices", "{name}: {err}");
    }
    let few_faces = LoadOptions {
        max_faces: 10,
        ..LoadOptions::default()
    };
    for (name, bytes) in [
        ("x.obj", write::obj(&sphere)),
        ("x.off", write::off(&sphere)),
        ("x.ply", write::ply(&sphere, PlyEncoding::Ascii, false)),
        ("x.stl", write::stl_binary(&sphere)),
        ("x.glb", write::glb(&sphere, &GltfOptions::default())),
    ] {
        let err = load(&Input::bytes(&bytes).named(name), &few_faces).unwrap_err();
        assert!(
            matches!(err.code(), "too_many_faces" | "too_many_vertices"),
            "{name}: {err}"
        );
    }
}
