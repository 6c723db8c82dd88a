//! End-to-end: the real `heatseek serve` binary on an ephemeral loopback
//! port, over HTTP. A library of 30 generated shapes in four classes and six
//! formats is uploaded, a vocabulary trained, and searches by deformed,
//! remeshed copies must find their class at the top; then similar-by-id,
//! the original file, delete, metrics, the OpenAPI document, and a restart
//! that gives identical answers (bad input: `bad_input.rs`).

use std::time::{Duration, Instant};

use crate::common::{call, get, multipart, Server};
use heatseek_mesh::shapes::{bent, capsule, ellipsoid, icosphere, rotation, torus, transformed};
use heatseek_mesh::write::{self, GltfOptions, PlyEncoding};
use heatseek_mesh::Mesh;
use serde_json::Value;

fn class(name: &str) -> &str {
    name.split('-').next().unwrap()
}

/// 30 shapes: capsules bent into different poses, tori and ellipsoids in
/// different rigid poses and sizes (some mildly bent), spheres of several
/// sizes and resolutions.
fn library() -> Vec<(String, Mesh)> {
    let mut out = Vec::new();
    let c = capsule(0.3, 1.6, 2);
    for (i, r) in [f64::INFINITY, 4.0, 2.5, 1.8, 1.4, 3.0, 2.0, 6.0]
        .iter()
        .enumerate()
    {
        let m = transformed(
            &bent(&c, *r),
            rotation([1.0, i as f64, 0.5], i as f64),
            1.0 + 0.3 * i as f64,
            [i as f64, 0.0, 0.0],
        );
        out.push((format!("capsule-{i}"), m));
    }
    let t = torus(1.0, 0.3, 40, 12);
    for i in 0..8 {
        let f = i as f64;
        let base = if i % 3 == 2 {
            bent(&t, 6.0 + f)
        } else {
            t.clone()
        };
        out.push((
            format!("torus-{i}"),
            transformed(
                &base,
                rotation([0.3, 1.0, f], 0.7 * f),
                0.5 + 0.4 * f,
                [0.0, f, 0.0],
            ),
        ));
    }
    let e = ellipsoid(1.0, 0.6, 0.35, 3);
    for i in 0..7 {
        let f = i as f64;
        out.push((
            format!("ellipsoid-{i}"),
            transformed(&e, rotation([f, 1.0, 0.2], 1.1 * f), 0.3 + 0.5 * f, [f; 3]),
        ));
    }
    for i in 0..7 {
        let f = i as f64;
        let s = icosphere(1.0, if i % 2 == 0 { 3 } else { 2 });
        out.push((
            format!("sphere-{i}"),
            transformed(&s, rotation([1.0, 0.0, 0.0], f), 0.2 + f, [0.0; 3]),
        ));
    }
    out
}

/// (file name, content type, bytes) in one of six formats.
fn encode(name: &str, m: &Mesh, i: usize) -> (String, &'static str, Vec<u8>) {
    match i % 6 {
        0 => (format!("{name}.obj"), "model/obj", write::obj(m)),
        1 => (
            format!("{name}.off"),
            "application/octet-stream",
            write::off(m),
        ),
        2 => (
            format!("{name}.ply"),
            "application/octet-stream",
            write::ply(m, PlyEncoding::BinaryLittleEndian, false),
        ),
        3 => (format!("{name}.stl"), "model/stl", write::stl_binary(m)),
        4 => (
            format!("{name}.glb"),
            "model/gltf-binary",
            write::glb(m, &GltfOptions::default()),
        ),
        _ => (
            format!("{name}.gltf"),
            "model/gltf+json",
            write::gltf_embedded(m, &GltfOptions::default()),
        ),
    }
}

fn names(matches: &Value) -> Vec<String> {
    matches
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap().to_string())
        .collect()
}

fn post_json(url: &str, bytes: &[u8], ct: &str) -> (u16, Value) {
    let a = call("POST", url, Some((bytes, ct)), &[]);
    (a.status, a.json())
}

#[test]
fn upload_retrain_search_delete_and_restart() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let server = Server::start(&data, &[]);
    let shapes = library();
    let mut originals = Vec::new();
    let mut ids = std::collections::HashMap::new();

    // Uploads: raw bodies (format from the extension in ?name=, from the
    // Content-Type, or from ?format=), and one multipart body of six files.
    for (i, (name, mesh)) in shapes.iter().enumerate().take(24) {
        let (file, ct, bytes) = encode(name, mesh, i);
        let url = match i % 3 {
            0 => server.url(&format!(
                "/shapes?name={file}&wait=true&collection={}",
                class(name)
            )),
            1 => server.url(&format!(
                "/shapes?name={name}&filename={file}&wait=true&collection={}",
                class(name)
            )),
            _ => server.url(&format!(
                "/shapes?name={name}&format={}&wait=true&collection={}",
                file.rsplit('.').next().unwrap(),
                class(name)
            )),
        };
        let (status, body) = post_json(&url, &bytes, ct);
        assert_eq!(status, 200, "{name}: {body}");
        assert_eq!(body["task"]["status"], "succeeded", "{body}");
        let stages: Vec<&str> = body["task"]["stages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["name"].as_str().unwrap())
            .collect();
        assert_eq!(
            stages,
            [
                "load",
                "resolution",
                "laplacian",
                "eigen",
                "signature",
                "thumbnail",
                "extrinsic",
                "summary"
            ]
        );
        ids.insert(name.clone(), body["shape"].as_u64().unwrap());
        originals.push((name.clone(), bytes));
    }
    let rest: Vec<(String, &'static str, Vec<u8>)> = shapes[24..]
        .iter()
        .enumerate()
        .map(|(i, (n, m))| encode(n, m, i))
        .collect();
    let files: Vec<(&str, &str, &[u8])> = rest
        .iter()
        .map(|(f, _, b)| ("files", f.as_str(), b.as_slice()))
        .collect();
    let (body, ct) = multipart(&files);
    let (status, many) = post_json(&server.url("/shapes?collection=sphere"), &body, &ct);
    assert_eq!(status, 202, "{many}");
    let tasks = many["tasks"].as_array().unwrap();
    assert_eq!(tasks.len(), 6);
    for (t, (file, _, _)) in tasks.iter().zip(&rest) {
        assert_eq!(t["task"]["status"], "enqueued");
        let id = t["task"]["id"].as_u64().unwrap();
        let deadline = Instant::now() + Duration::from_secs(120);
        let task = loop {
            let task = get(&server.url(&format!("/tasks/{id}"))).json();
            if task["status"] == "succeeded" || task["status"] == "failed" {
                break task;
            }
            assert!(Instant::now() < deadline, "task {id} not done");
            std::thread::sleep(Duration::from_millis(50));
        };
        assert_eq!(task["status"], "succeeded", "{task}");
        let name = file.rsplit_once('.').unwrap().0.to_string();
        ids.insert(name, t["shape"].as_u64().unwrap());
    }
    let listing = get(&server.url("/shapes?limit=7")).json();
    assert_eq!(listing["total"], 30);
    assert_eq!(listing["results"].as_array().unwrap().len(), 7);
    let next = listing["next"].as_u64().unwrap();
    let page2 = get(&server.url(&format!("/shapes?limit=100&after={next}"))).json();
    assert_eq!(page2["results"].as_array().unwrap().len(), 23);
    assert!(page2["next"].is_null());
    let done = get(&server.url("/tasks?status=succeeded&limit=100")).json();
    assert_eq!(done["results"].as_array().unwrap().len(), 30);

    // Before a vocabulary: 409 for the bags, with how to train one; Shape
    // DNA answers.
    let capsule_id = ids["capsule-0"];
    let a = get(&server.url(&format!("/shapes/{capsule_id}/similar")));
    assert_eq!(a.status, 409);
    assert_eq!(a.error_code(), "no_vocabulary");
    assert!(a.json()["error"]["message"]
        .as_str()
        .unwrap()
        .contains("/vocabulary/retrain"));
    let dna = get(&server.url(&format!("/shapes/{capsule_id}/similar?method=shapedna&k=3"))).json();
    assert_eq!(dna["method"], "shapedna");
    assert_eq!(dna["matches"].as_array().unwrap().len(), 3);
    // The extrinsic descriptor needs no vocabulary either: the model's
    // overall form, computed at ingest.
    let ext = get(&server.url(&format!(
        "/shapes/{capsule_id}/similar?method=extrinsic&k=3"
    )))
    .json();
    assert_eq!(ext["method"], "extrinsic", "{ext}");
    assert_eq!(ext["matches"].as_array().unwrap().len(), 3);
    assert_eq!(ext["ranking"]["scaled"], false);
    // So does the fused ranking, by the extrinsic side alone until there
    // are bags, with the same order.
    let fused = get(&server.url(&format!("/shapes/{capsule_id}/similar?method=fused&k=3"))).json();
    assert_eq!(fused["method"], "fused", "{fused}");
    let ids_of = |r: &serde_json::Value| -> Vec<u64> {
        r["matches"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["id"].as_u64().unwrap())
            .collect()
    };
    assert_eq!(ids_of(&fused), ids_of(&ext));
    assert!(ext["matches"]
        .as_array()
        .unwrap()
        .iter()
        .all(|m| m["id"] != capsule_id));
    let voc = get(&server.url("/vocabulary")).json();
    assert!(voc["current"].is_null());
    assert_eq!(voc["shapes"], 30);

    let (status, trained) = post_json(
        &server.url("/vocabulary/retrain?wait=true"),
        b"{\"words\": 32}",
        "application/json",
    );
    assert_eq!(status, 200, "{trained}");
    assert_eq!(trained["task"]["status"], "succeeded", "{trained}");
    let version = trained["task"]["vocabulary"].as_u64().unwrap();
    let voc = get(&server.url("/vocabulary")).json();
    assert_eq!(voc["current"]["version"], version);
    assert_eq!(voc["current"]["words"], 32);
    assert_eq!(voc["current"]["trained_on"], 30);
    assert_eq!(voc["added_since"], 0);

    // Search by deformed, remeshed copies: their class at the top.
    let queries = [
        (
            "capsule",
            transformed(
                &bent(&capsule(0.3, 1.6, 3), 2.2),
                rotation([0.0, 1.0, 1.0], 2.0),
                7.0,
                [1.0; 3],
            ),
        ),
        (
            "torus",
            transformed(
                &bent(&torus(1.0, 0.3, 56, 18), 5.0),
                rotation([1.0, 1.0, 0.0], 0.4),
                3.0,
                [0.0; 3],
            ),
        ),
    ];
    for (want, mesh) in &queries {
        for method in ["ssbof", "bof"] {
            let (status, r) = post_json(
                &server.url(&format!("/search?k=3&method={method}&name=query.off")),
                &write::off(mesh),
                "application/octet-stream",
            );
            assert_eq!(status, 200, "{r}");
            assert_eq!(r["method"], method);
            assert_eq!(r["vocabulary"], version);
            assert!(r["took_ms"].as_f64().unwrap() > 0.0);
            assert_eq!(r["query"]["format"], "off");
            assert_eq!(r["query"]["mesh"]["vertices"], mesh.vertices.len());
            let top = names(&r["matches"]);
            assert_eq!(top.len(), 3);
            assert!(
                top.iter().all(|n| class(n) == *want),
                "{method}: {want} query → {top:?}"
            );
            let d: Vec<f64> = r["matches"]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| m["distance"].as_f64().unwrap())
                .collect();
            assert!(d.windows(2).all(|w| w[0] <= w[1]));
        }
    }
    // k as large as the library ranks all of it; a collection filter.
    let all = get(&server.url(&format!("/shapes/{capsule_id}/similar?k=1000"))).json();
    assert_eq!(all["matches"].as_array().unwrap().len(), 29);
    assert!(
        names(&all["matches"])
            .iter()
            .take(3)
            .all(|n| class(n) == "capsule"),
        "{all}"
    );
    let tori = get(&server.url(&format!(
        "/shapes/{capsule_id}/similar?k=100&collection=torus"
    )))
    .json();
    assert_eq!(tori["matches"].as_array().unwrap().len(), 8);
    assert!(names(&tori["matches"]).iter().all(|n| class(n) == "torus"));

    // The original file comes back byte for byte, with its content type.
    let (name, bytes) = &originals[4];
    let model = get(&server.url(&format!("/shapes/{}/model", ids[name])));
    assert_eq!(model.status, 200);
    assert_eq!(&model.bytes, bytes);
    assert_eq!(model.content_type, "model/gltf-binary");
    let shape = get(&server.url(&format!("/shapes/{}", ids[name]))).json();
    assert_eq!(shape["name"], *name);
    assert_eq!(shape["format"], "glb");
    assert_eq!(shape["collection"], class(name));
    assert!(shape["mesh"]["vertices"].as_u64().unwrap() > 100);

    // What the web page uses: the page, thumbnails, meshes with their HKS.
    let page = get(&server.url("/"));
    assert_eq!(page.status, 200);
    assert!(String::from_utf8_lossy(&page.bytes).contains("Drop a model here"));
    for asset in [
        "/app.js",
        "/style.css",
        "/vendor/three.module.min.js",
        "/vendor/three.core.min.js",
        "/vendor/OrbitControls.js",
    ] {
        let a = get(&server.url(asset));
        assert_eq!(a.status, 200, "{asset}");
        assert!(
            a.content_type.starts_with("text/javascript") || a.content_type.starts_with("text/css"),
            "{asset}: {}",
            a.content_type
        );
    }
    let thumb = get(&server.url(&format!("/shapes/{capsule_id}/thumbnail.png")));
    assert_eq!(thumb.status, 200);
    assert_eq!(thumb.content_type, "image/png");
    assert_eq!(&thumb.bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(all["matches"][0]["thumbnail"]
        .as_str()
        .unwrap()
        .ends_with("/thumbnail.png"));
    let m = get(&server.url(&format!("/shapes/{capsule_id}/mesh"))).json();
    let nv = m["vertices"].as_array().unwrap().len() / 3;
    assert!(nv > 100 && m["hks"].is_null());
    assert_eq!(m["faces"].as_array().unwrap().len() % 3, 0);
    let m = get(&server.url(&format!("/shapes/{capsule_id}/mesh?hks_t=1024"))).json();
    let hks: Vec<f64> = m["hks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(hks.len(), nv);
    assert!(hks.iter().all(|&v| v > 0.0));
    let (lo, hi) = hks
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(hi > 1.05 * lo, "the HKS varies over a capsule: {lo}..{hi}");
    let (status, posted) = post_json(
        &server.url("/mesh?filename=q.off&hks_t=default"),
        &write::off(&queries[0].1),
        "application/octet-stream",
    );
    assert_eq!(status, 200, "{posted}");
    // with a signature, the view is the working mesh it was computed on
    let shown = posted["vertices"].as_array().unwrap().len() / 3;
    assert_eq!(shown, posted["hks"].as_array().unwrap().len());
    let query_vertices = queries[0].1.vertices.len();
    assert!(
        query_vertices > 4000 && shown <= 4000 && shown > 3000,
        "{query_vertices} vertices shown as {shown}"
    );
    assert_eq!(posted["t"], posted["times"][0]);
    let a = get(&server.url(&format!("/shapes/{capsule_id}/mesh?hks_t=-3")));
    assert_eq!(
        (a.status, a.error_code().as_str()),
        (400, "invalid_parameter")
    );

    // Delete.
    let victim = ids["ellipsoid-6"];
    let a = call(
        "DELETE",
        &server.url(&format!("/shapes/{victim}")),
        None,
        &[],
    );
    assert_eq!(a.status, 200);
    assert_eq!(a.json()["deleted"]["id"], victim);
    assert_eq!(get(&server.url(&format!("/shapes/{victim}"))).status, 404);
    assert_eq!(
        get(&server.url(&format!("/shapes/{victim}/similar"))).status,
        404
    );
    assert_eq!(
        call(
            "DELETE",
            &server.url(&format!("/shapes/{victim}")),
            None,
            &[]
        )
        .status,
        404
    );
    let all = get(&server.url(&format!("/shapes/{}/similar?k=1000", ids["ellipsoid-0"]))).json();
    assert_eq!(all["matches"].as_array().unwrap().len(), 28);
    assert!(all["matches"]
        .as_array()
        .unwrap()
        .iter()
        .all(|m| m["id"] != victim));

    // Operations.
    let metrics = get(&server.url("/metrics"));
    let text = String::from_utf8(metrics.bytes.clone()).unwrap();
    assert!(text.contains("heatseek_http_requests_total"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.starts_with("heatseek_pipeline_stage_seconds_count")
                && l.contains("stage=\"eigen\"")
                && l.ends_with(" 30")),
        "{text}"
    );
    assert!(text.contains("heatseek_shapes 29"), "{text}");
    let api = get(&server.url("/openapi.json")).json();
    assert!(api["openapi"].as_str().unwrap().starts_with("3."));
    for path in [
        "/shapes",
        "/shapes/{id}",
        "/shapes/{id}/model",
        "/shapes/{id}/similar",
        "/search",
        "/tasks",
        "/tasks/{id}",
        "/vocabulary",
        "/vocabulary/retrain",
        "/health",
        "/ready",
        "/metrics",
        "/openapi.json",
    ] {
        assert!(
            api["paths"][path].is_object(),
            "{path} missing from the OpenAPI document"
        );
    }
    let before: Vec<Value> = ["capsule-3", "torus-5", "sphere-2"]
        .iter()
        .map(|n| {
            get(&server.url(&format!("/shapes/{}/similar?k=10", ids[*n]))).json()["matches"].clone()
        })
        .collect();
    // The searches by model again: the delete changed their distances
    // (measured in neighbourhood radii of the library as it is now).
    let mut search_answers = Vec::new();
    for (_, mesh) in &queries {
        for method in ["ssbof", "bof"] {
            let (_, r) = post_json(
                &server.url(&format!("/search?k=3&method={method}&format=off")),
                &write::off(mesh),
                "application/octet-stream",
            );
            assert!(r["matches"]
                .as_array()
                .unwrap()
                .iter()
                .all(|m| m["id"] != victim));
            search_answers.push(r["matches"].clone());
        }
    }
    server.stop();

    // Restart: identical answers from the store on disk.
    let server = Server::start(&data, &[]);
    let after: Vec<Value> = ["capsule-3", "torus-5", "sphere-2"]
        .iter()
        .map(|n| {
            get(&server.url(&format!("/shapes/{}/similar?k=10", ids[*n]))).json()["matches"].clone()
        })
        .collect();
    assert_eq!(before, after);
    let mut i = 0;
    for (_, mesh) in &queries {
        for method in ["ssbof", "bof"] {
            let (_, r) = post_json(
                &server.url(&format!("/search?k=3&method={method}&format=off")),
                &write::off(mesh),
                "application/octet-stream",
            );
            assert_eq!(r["matches"], search_answers[i]);
            i += 1;
        }
    }
    let health = get(&server.url("/health")).json();
    assert_eq!(health["shapes"], 29);
    assert_eq!(health["pipeline_settings"], "match");
    drop(server);

    // Restarted with another A0, the server says its searches by model no
    // longer describe models as the stored shapes were.
    let server = Server::start(&data, &[("HEATSEEK_PIPELINE__AREA", "10000")]);
    let health = get(&server.url("/health")).json();
    assert_eq!(health["pipeline_settings"], "differ");
    assert_eq!(
        health["settings_differences"],
        serde_json::json!(["area: 20000.0 → 10000.0"])
    );
}

#[test]
fn a_full_queue_answers_429_with_retry_after_and_stores_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(
        &dir.path().join("data"),
        &[("HEATSEEK_SERVER__MAX_QUEUE", "0")],
    );
    let body = write::obj(&icosphere(1.0, 3));
    let a = call(
        "POST",
        &server.url("/shapes?name=s.obj"),
        Some((&body, "model/obj")),
        &[],
    );
    assert_eq!((a.status, a.error_code().as_str()), (429, "queue_full"));
    assert_eq!(a.header("retry-after"), Some("1"));
    assert_eq!(get(&server.url("/shapes")).json()["total"], 0);
    assert!(get(&server.url("/tasks")).json()["results"]
        .as_array()
        .unwrap()
        .is_empty());
}

#[test]
fn the_same_mesh_uploaded_again_is_reported_and_skipped_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(&dir.path().join("data"), &[]);
    let mesh = heatseek_mesh::shapes::torus(1.0, 0.35, 30, 12);
    let post = |query: &str, body: &[u8], ct: &str| {
        let a = call(
            "POST",
            &server.url(&format!("/shapes?wait=true&{query}")),
            Some((body, ct)),
            &[],
        );
        (a.status, a.json())
    };
    let (status, first) = post("name=t.obj", &write::obj(&mesh), "model/obj");
    assert_eq!(status, 200, "{first}");
    let original = first["shape"].as_u64().unwrap();
    assert!(first["task"]["duplicate_of"].is_null());
    // The same mesh as binary PLY: other bytes, same content. Kept by
    // default, and the task names the shape it repeats.
    let ply = write::ply(&mesh, write::PlyEncoding::BinaryLittleEndian, false);
    let (status, kept) = post("name=t.ply", &ply, "model/ply");
    assert_eq!(status, 200, "{kept}");
    assert_eq!(kept["task"]["duplicate_of"], original);
    assert_eq!(kept["task"]["skipped"], false);
    assert!(kept["shape"].as_u64().is_some_and(|s| s != original));
    // on_duplicate=skip: the task succeeds, stores nothing, says why.
    let stl = write::stl_binary(&mesh);
    let (status, skipped) = post("name=t.stl&on_duplicate=skip", &stl, "model/stl");
    assert_eq!(status, 200, "{skipped}");
    assert_eq!(skipped["task"]["status"], "succeeded");
    assert_eq!(skipped["task"]["skipped"], true);
    assert_eq!(skipped["task"]["duplicate_of"], original);
    assert!(skipped["shape"].is_null() && skipped["task"]["shape"].is_null());
    assert_eq!(get(&server.url("/shapes")).json()["total"], 2);
    let task = get(&server.url(&format!("/tasks/{}", skipped["task"]["id"]))).json();
    assert_eq!(task["skipped"], true);
    // A policy that does not exist is refused before anything is stored
    // (a small body: the server answers before reading it, and a client
    // still writing a large one can see the connection closed).
    let tiny = b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    let a = call(
        "POST",
        &server.url("/shapes?on_duplicate=merge"),
        Some((tiny, "application/octet-stream")),
        &[],
    );
    assert_eq!(
        (a.status, a.error_code().as_str()),
        (400, "invalid_parameter")
    );
    assert_eq!(get(&server.url("/shapes")).json()["total"], 2);
    // Another mesh is not a duplicate, skip or not.
    let other = heatseek_mesh::shapes::torus(1.0, 0.3, 30, 12);
    let (_, fresh) = post(
        "name=o.obj&on_duplicate=skip",
        &write::obj(&other),
        "model/obj",
    );
    assert!(fresh["task"]["duplicate_of"].is_null());
    assert_eq!(fresh["task"]["skipped"], false);
    assert_eq!(get(&server.url("/shapes")).json()["total"], 3);
}
