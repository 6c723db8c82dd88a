//! The SHREC'10-style transformations and the benchmark builder, on generated
//! meshes.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use heatseek_eval::benchmark::{
    build_benchmark, file_seed, parse_labels, BenchmarkError, BenchmarkSpec, LABELS_HEADER,
};
use heatseek_eval::transform::{
    self, cut_holes, mean_edge_length, noise_sigma, normal_noise, remesh, scale_about_centroid,
    scale_factor, weld_close_pairs, PartialityParams, RemeshParams, Transformation, WeldParams,
};
use heatseek_mesh::topology::{connected_components, edge_faces};
use heatseek_mesh::{shapes, Mesh, MeshStats};

/// A closed tube along z: a cylinder of `radius` and `length` with
/// hemispherical caps, evenly sampled (`segments` around, rings about as far
/// apart as the segments; `shapes::capsule` has no vertices along its
/// cylinder, so bending it would not bend the surface).
fn tube(radius: f64, length: f64, segments: usize) -> Mesh {
    use std::f64::consts::PI;
    let step = 2.0 * PI * radius / segments as f64;
    let cap_rings = ((PI / 2.0 * radius) / step).ceil().max(2.0) as usize;
    let body_rings = (length / step).ceil().max(1.0) as usize;
    // (ring radius, z) from bottom to top, poles excluded.
    let mut rings = Vec::new();
    for i in 1..=cap_rings {
        let phi = -PI / 2.0 + PI / 2.0 * i as f64 / cap_rings as f64;
        rings.push((radius * phi.cos(), -length / 2.0 + radius * phi.sin()));
    }
    for i in 1..body_rings {
        rings.push((
            radius,
            -length / 2.0 + length * i as f64 / body_rings as f64,
        ));
    }
    for i in 0..cap_rings {
        let phi = PI / 2.0 * i as f64 / cap_rings as f64;
        rings.push((radius * phi.cos(), length / 2.0 + radius * phi.sin()));
    }
    let mut vertices = vec![[0.0, 0.0, -length / 2.0 - radius]];
    for &(r, z) in &rings {
        for j in 0..segments {
            let t = 2.0 * PI * j as f64 / segments as f64;
            vertices.push([r * t.cos(), r * t.sin(), z]);
        }
    }
    let top = vertices.len() as u32;
    vertices.push([0.0, 0.0, length / 2.0 + radius]);
    let id = |k: usize, j: usize| (1 + k * segments + j % segments) as u32;
    let mut faces = Vec::new();
    for j in 0..segments {
        faces.push([0, id(0, j + 1), id(0, j)]);
        let last = rings.len() - 1;
        faces.push([top, id(last, j), id(last, j + 1)]);
        for k in 0..last {
            let (a, b, c, d) = (id(k, j), id(k, j + 1), id(k + 1, j + 1), id(k + 1, j));
            faces.push([a, b, c]);
            faces.push([a, c, d]);
        }
    }
    Mesh { vertices, faces }
}

/// The tube bent almost into a ring: its two caps face each other across a
/// gap of 0.025 (0.7% of the diagonal) but are the whole tube apart
/// along the surface.
fn bent_tube() -> Mesh {
    let radius = 0.2;
    let gap_angle = 0.025;
    let half_length = std::f64::consts::PI - gap_angle / 2.0 - radius;
    shapes::bent(&tube(radius, 2.0 * half_length, 24), 1.0)
}

fn euler_characteristic(mesh: &Mesh) -> i64 {
    mesh.vertices.len() as i64 - edge_faces(&mesh.faces).len() as i64 + mesh.faces.len() as i64
}

fn components(mesh: &Mesh) -> usize {
    connected_components(mesh.vertices.len(), &mesh.faces).1
}

/// Faces as sets of corner positions (bit patterns), to compare meshes with
/// different vertex numbering.
fn face_keys(mesh: &Mesh) -> HashSet<[[u64; 3]; 3]> {
    mesh.faces
        .iter()
        .map(|f| {
            let mut k = f.map(|i| mesh.vertices[i as usize].map(f64::to_bits));
            k.sort_unstable();
            k
        })
        .collect()
}

#[test]
fn topology_welds_close_but_distant_vertices() {
    let mesh = bent_tube();
    let before = MeshStats::of(&mesh);
    assert_eq!(before.components, 1);
    assert_eq!(before.boundary_edges, 0);
    let params = WeldParams::for_strength(3, mesh.vertices.len());
    let welded = weld_close_pairs(&mesh, &params, 7);
    eprintln!(
        "{} vertices, {} pairs of at most {}, {} faces removed",
        mesh.vertices.len(),
        welded.pairs,
        params.pairs,
        welded.faces_removed
    );
    assert!(welded.pairs >= 4, "only {} pairs welded", welded.pairs);
    assert!(welded.pairs <= params.pairs);
    let after = MeshStats::of(&welded.mesh);
    // Each pair becomes one vertex; a vertex used only by glued (removed)
    // duplicate faces may go as well.
    let removed = before.vertices - after.vertices;
    assert!(
        removed >= welded.pairs && removed <= welded.pairs + 2 * welded.faces_removed,
        "removed {removed} vertices for {} pairs",
        welded.pairs
    );
    // The sphere-like capsule (χ = 2) now has shortcuts between its caps.
    assert!(
        euler_characteristic(&welded.mesh) != 2 || after.non_manifold_edges > 0,
        "welding left the topology of a sphere"
    );
    assert_eq!(after.components, 1);
    // The welded vertices join the two caps: near the gap (x > 1.5), some
    // vertex now has neighbours on both caps (z > 0 and z < 0).
    let v = &welded.mesh.vertices;
    let mut sides = vec![(false, false); v.len()];
    for f in &welded.mesh.faces {
        for &i in f {
            for &j in f {
                let q = v[j as usize];
                if q[0] > 1.5 && q[2] > 0.005 {
                    sides[i as usize].0 = true;
                }
                if q[0] > 1.5 && q[2] < -0.005 {
                    sides[i as usize].1 = true;
                }
            }
        }
    }
    let bridges = sides.iter().filter(|(a, b)| *a && *b).count();
    assert!(bridges > 0, "no vertex bridges the gap");

    // The high-level function and its strengths.
    let mild = transform::topology(&mesh, 1, 7);
    let strong = transform::topology(&mesh, 5, 7);
    assert!(mild.vertices.len() < mesh.vertices.len());
    assert!(strong.vertices.len() < mild.vertices.len());
    // Deterministic.
    assert_eq!(transform::topology(&mesh, 3, 7), welded.mesh);
}

#[test]
fn topology_leaves_a_convex_shape_alone() {
    // On a straight capsule nothing close in space is far along the surface.
    let mesh = shapes::capsule(0.25, 3.0, 2);
    let welded = weld_close_pairs(&mesh, &WeldParams::for_strength(5, mesh.vertices.len()), 1);
    assert_eq!(welded.pairs, 0);
    assert_eq!(welded.mesh, mesh);
}

#[test]
fn triangulation_changes_connectivity_not_the_surface() {
    for (mesh, what) in [
        (shapes::icosphere(1.0, 4), "icosphere"),
        (bent_tube(), "bent tube"),
        (shapes::torus(2.0, 0.6, 60, 24), "torus"),
    ] {
        let before = MeshStats::of(&mesh);
        for strength in [1, 3, 5] {
            let out = transform::triangulation(&mesh, strength, 11 + u64::from(strength));
            let after = MeshStats::of(&out);
            let ratio = after.vertices as f64 / before.vertices as f64;
            let params = RemeshParams::for_strength(strength, 11 + u64::from(strength));
            assert!(
                (0.7..=1.3).contains(&ratio),
                "{what} s={strength}: vertex ratio {ratio}"
            );
            assert!(
                (ratio - params.vertex_factor).abs() < 0.05,
                "{what} s={strength}: vertex ratio {ratio}, wanted {}",
                params.vertex_factor
            );
            let area = after.area / before.area;
            assert!(
                (area - 1.0).abs() < 0.03,
                "{what} s={strength}: area ratio {area}"
            );
            assert_eq!(after.components, before.components, "{what} s={strength}");
            assert_eq!(after.boundary_edges, 0, "{what} s={strength}");
            assert_eq!(after.non_manifold_edges, 0, "{what} s={strength}");
            assert_eq!(
                euler_characteristic(&out),
                euler_characteristic(&mesh),
                "{what} s={strength}"
            );
            let old = face_keys(&mesh);
            let same = face_keys(&out).intersection(&old).count() as f64 / old.len() as f64;
            let limit = match strength {
                1 => 0.8,
                3 => 0.5,
                _ => 0.3,
            };
            assert!(
                same < limit,
                "{what} s={strength}: {same} of the faces unchanged"
            );
            // Loads back: the loader's repair finds nothing to fix but nothing
            // degenerate either.
            let bytes = heatseek_mesh::write::off(&out);
            let loaded = heatseek_mesh::load(
                &heatseek_mesh::Input::bytes(&bytes).named("x.off"),
                &heatseek_mesh::LoadOptions::default(),
            )
            .unwrap();
            assert_eq!(
                loaded.mesh.faces.len(),
                out.faces.len(),
                "{what} s={strength}"
            );
        }
    }
}

#[test]
fn triangulation_of_an_open_mesh_keeps_its_boundary() {
    let mesh = shapes::rectangle(2.0, 1.0, 40, 20);
    let out = remesh(
        &mesh,
        &RemeshParams {
            split_fraction: 0.3,
            flip_fraction: 0.5,
            vertex_factor: 0.8,
        },
        3,
    );
    let (before, after) = (MeshStats::of(&mesh), MeshStats::of(&out));
    assert!((after.area - before.area).abs() < 1e-9, "{}", after.area);
    assert!(after.boundary_edges >= before.boundary_edges);
    assert_eq!(after.components, 1);
    assert_eq!(after.non_manifold_edges, 0);
    let ratio = after.vertices as f64 / before.vertices as f64;
    assert!((0.75..0.9).contains(&ratio), "{ratio}");
}

#[test]
fn partiality_cuts_holes_and_keeps_one_part() {
    let mesh = shapes::icosphere(1.0, 4);
    let area = mesh.total_area();
    for strength in 1..=5 {
        let params = PartialityParams::for_strength(strength);
        let out = transform::partiality(&mesh, strength, 5);
        let stats = MeshStats::of(&out);
        assert!(stats.boundary_edges > 0, "s={strength}");
        assert_eq!(stats.components, 1, "s={strength}");
        let removed = 1.0 - stats.area / area;
        let expected = params.removed_fraction();
        assert!(
            removed > 0.7 * expected && removed < 1.3 * expected + 0.01,
            "s={strength}: removed {removed}, expected {expected}"
        );
        assert!(out.vertices.len() < mesh.vertices.len() + 200);
    }
    // A cut alone removes about its fraction of the area.
    let capsule = tube(0.5, 4.0, 32);
    let cut = cut_holes(
        &capsule,
        &PartialityParams {
            holes: 0,
            hole_fraction: 0.0,
            cut_fraction: 0.25,
        },
        9,
    );
    let s = MeshStats::of(&cut);
    assert!(s.boundary_edges > 0);
    let removed = 1.0 - s.area / capsule.total_area();
    assert!((removed - 0.25).abs() < 0.03, "{removed}");
    assert_eq!(components(&cut), 1);
}

#[test]
fn noise_moves_vertices_along_normals_by_sigma() {
    let mesh = shapes::icosphere(1.0, 5);
    let h = mean_edge_length(&mesh);
    for strength in [1, 3, 5] {
        let sigma = noise_sigma(strength, h);
        assert!((sigma - 0.1 * f64::from(strength) * h).abs() < 1e-15);
        let out = transform::noise(&mesh, strength, 42);
        assert_eq!(out.vertices.len(), mesh.vertices.len());
        assert_eq!(out.faces, mesh.faces);
        let d: Vec<f64> = mesh
            .vertices
            .iter()
            .zip(&out.vertices)
            .map(|(p, q)| {
                let r = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()
            })
            .collect();
        let n = d.len() as f64;
        let rms = (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
        let mean = d.iter().sum::<f64>() / n;
        assert!((rms / sigma - 1.0).abs() < 0.05, "rms {rms} vs σ {sigma}");
        let expected_mean = sigma * (2.0 / std::f64::consts::PI).sqrt();
        assert!((mean / expected_mean - 1.0).abs() < 0.05, "mean {mean}");
        // Along the normal: on the unit sphere the normal is radial, so each
        // displacement is the change of the radius.
        for (p, q) in mesh.vertices.iter().zip(&out.vertices) {
            let radial = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt() - 1.0;
            let moved =
                ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt();
            assert!((radial.abs() - moved).abs() < 1e-3 * h + 1e-12);
        }
    }
    // Zero noise is the identity.
    assert_eq!(normal_noise(&mesh, 0.0, 1), mesh);
}

#[test]
fn scale_multiplies_area_by_factor_squared() {
    let mesh = shapes::torus(2.0, 0.5, 40, 20);
    let area = mesh.total_area();
    let mut seen = Vec::new();
    for strength in 1..=5 {
        for seed in [1, 2, 3, 4] {
            let f = scale_factor(strength, seed);
            assert!((0.2 - 1e-12..=5.0 + 1e-12).contains(&f), "{f}");
            let m = 5f64.powf(f64::from(strength) / 5.0);
            assert!((f - m).abs() < 1e-12 || (f - 1.0 / m).abs() < 1e-12);
            let out = transform::scale(&mesh, strength, seed);
            assert!((out.total_area() / area - f * f).abs() < 1e-9 * f * f);
            seen.push(f > 1.0);
        }
    }
    assert!(seen.contains(&true) && seen.contains(&false));
    // About the centroid: a centred torus stays centred.
    let out = scale_about_centroid(
        &shapes::transformed(
            &mesh,
            shapes::rotation([0.0, 0.0, 1.0], 0.0),
            1.0,
            [1.0, 2.0, 3.0],
        ),
        3.0,
    );
    let (lo, hi) = out.bounding_box().unwrap();
    for k in 0..3 {
        assert!(((lo[k] + hi[k]) / 2.0 - [1.0, 2.0, 3.0][k]).abs() < 1e-9);
    }
}

#[test]
fn transformations_of_degenerate_input_are_valid_meshes_or_the_input_unchanged() {
    let tiny = Mesh {
        vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        faces: vec![[0, 1, 2]],
    };
    // faces that do not index the vertices, and a non-finite coordinate:
    // documented to come back unchanged
    let broken = Mesh {
        vertices: vec![[0.0, 0.0, 0.0]],
        faces: vec![[0, 1, 2]],
    };
    let nan = Mesh {
        vertices: vec![[0.0, 0.0, 0.0], [f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]],
        faces: vec![[0, 1, 2]],
    };
    let empty = Mesh::default();
    let valid = |m: &Mesh| {
        m.faces
            .iter()
            .all(|f| f.iter().all(|&i| (i as usize) < m.vertices.len()))
            && m.vertices.iter().all(|p| p.iter().all(|c| c.is_finite()))
    };
    for t in Transformation::ALL {
        for s in [0, 1, 5, 9] {
            for invalid in [&broken, &nan] {
                // (NaN is not equal to itself: compared by their bits)
                let bits = |m: &Mesh| format!("{m:?}");
                assert_eq!(
                    bits(&t.apply(invalid, s, 3)),
                    bits(invalid),
                    "{} {s}",
                    t.name()
                );
            }
            assert_eq!(t.apply(&empty, s, 3), empty, "{} {s}", t.name());
            let out = t.apply(&tiny, s, 3);
            assert!(valid(&out), "{} {s}: {out:?}", t.name());
            assert!(
                out.faces.len() <= 3 * tiny.faces.len() + 8,
                "{} {s}",
                t.name()
            );
        }
    }
    for t in Transformation::ALL {
        assert_eq!(Transformation::parse(t.name()), Some(t));
    }
}

/// Writes a tiny benchmark input: two classes of three poses (OFF and OBJ),
/// one negative, and a file that does not load.
fn write_inputs(root: &Path) {
    let poses = root.join("poses");
    let tube = root.join("poses/tube");
    let ring = root.join("poses/ring");
    std::fs::create_dir_all(&tube).unwrap();
    std::fs::create_dir_all(&ring).unwrap();
    let capsule = shapes::capsule(0.25, 5.0, 1);
    for (k, radius) in [f64::INFINITY, 3.0, 1.2].into_iter().enumerate() {
        let pose = shapes::bent(&capsule, radius);
        std::fs::write(
            tube.join(format!("tube{k}.off")),
            heatseek_mesh::write::off(&pose),
        )
        .unwrap();
    }
    let torus = shapes::torus(1.0, 0.35, 36, 14);
    for k in 0..3 {
        let pose = shapes::transformed(
            &torus,
            shapes::rotation([1.0, 0.5, 0.0], 0.4 * k as f64),
            1.0,
            [0.0, 0.0, k as f64],
        );
        std::fs::write(
            ring.join(format!("ring{k}.obj")),
            heatseek_mesh::write::obj(&pose),
        )
        .unwrap();
    }
    std::fs::write(ring.join("notes.txt"), "not a mesh").unwrap();
    std::fs::write(ring.join("ring9.off"), "OFF\n3 1 0\n0 0 0\n").unwrap();
    let neg = root.join("negatives");
    std::fs::create_dir_all(&neg).unwrap();
    std::fs::write(
        neg.join("blob.off"),
        heatseek_mesh::write::off(&shapes::ellipsoid(1.0, 0.6, 0.4, 3)),
    )
    .unwrap();
    assert!(poses.is_dir());
}

fn read_tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn benchmark_is_deterministic_and_labelled() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path());
    let base = dir.path().join("poses");
    let neg = dir.path().join("negatives");
    let spec = BenchmarkSpec::default();
    let a = dir.path().join("out_a");
    let b = dir.path().join("out_b");
    let sa = build_benchmark(&base, Some(&neg), &a, &spec).unwrap();
    let sb = build_benchmark(&base, Some(&neg), &b, &spec).unwrap();
    assert_eq!(sa, sb);
    let (ta, tb) = (read_tree(&a), read_tree(&b));
    assert_eq!(ta.keys().collect::<Vec<_>>(), tb.keys().collect::<Vec<_>>());
    for (k, v) in &ta {
        assert!(tb[k] == *v, "{k} differs between two builds");
    }

    // 2 classes × (3 poses + 6 transformations × 3 strengths) + 1 negative.
    assert_eq!(sa.classes, 3);
    assert_eq!(sa.files, 2 * (3 + 6 * 3) + 1);
    assert_eq!(ta.len(), sa.files + 1);
    let expected: BTreeMap<String, usize> = [
        ("null", 3),
        ("isometry", 4),
        ("topology", 6),
        ("triangulation", 6),
        ("partiality", 6),
        ("noise", 6),
        ("scale", 6),
        ("isometry+topology", 6),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    assert_eq!(sa.by_transformation, expected);
    // The broken file is reported, the text file ignored.
    assert_eq!(sa.warnings.len(), 1, "{:?}", sa.warnings);
    assert!(sa.warnings[0].contains("ring9.off"));

    let text = String::from_utf8(ta["labels.tsv"].clone()).unwrap();
    assert_eq!(text.lines().next(), Some(LABELS_HEADER));
    let labels = parse_labels(&text).unwrap();
    assert_eq!(labels.len(), sa.files);
    for l in &labels {
        assert!(
            ta.contains_key(&l.file),
            "{} listed but not written",
            l.file
        );
        assert!(l.file.starts_with(&format!("{}/", l.class)));
        let expect_zero = l.transformation == "null" || l.transformation == "isometry";
        assert_eq!(l.strength == 0, expect_zero, "{l:?}");
        // Every written mesh loads.
        let loaded = heatseek_mesh::load_path(&a.join(&l.file), &Default::default()).unwrap();
        assert!(!loaded.mesh.faces.is_empty());
    }
    let row = |file: &str| labels.iter().find(|l| l.file == file).unwrap();
    assert_eq!(row("tube/tube0.off").transformation, "null");
    assert_eq!(row("tube/tube1.off").transformation, "isometry");
    assert_eq!(row("ring/ring0.off").transformation, "null");
    assert_eq!(row("ring/ring0.off").instance, "ring0");
    let neg_row = row("neg_blob/blob.off");
    assert_eq!(
        (
            neg_row.class.as_str(),
            neg_row.transformation.as_str(),
            neg_row.strength
        ),
        ("neg_blob", "null", 0)
    );
    for s in [1, 3, 5] {
        let t = row(&format!("tube/tube0.noise.{s}.off"));
        assert_eq!((t.instance.as_str(), t.strength), ("tube0", s));
    }
    // isometry+topology cycles through the non-null poses.
    let instances: Vec<&str> = labels
        .iter()
        .filter(|l| l.class == "ring" && l.transformation == "isometry+topology")
        .map(|l| l.instance.as_str())
        .collect();
    assert_eq!(instances, ["ring1", "ring2", "ring1"]);
    // The scaled file really is scaled.
    let null = heatseek_mesh::load_path(&a.join("tube/tube0.off"), &Default::default()).unwrap();
    let scaled =
        heatseek_mesh::load_path(&a.join("tube/tube0.scale.5.off"), &Default::default()).unwrap();
    let f = scale_factor(5, file_seed(spec.seed, "tube", "tube0", "scale", 5));
    assert!((scaled.stats.area / null.stats.area - f * f).abs() < 1e-6 * f * f);

    // Another seed changes the transformed files but not the copies.
    let c = dir.path().join("out_c");
    let spec_c = BenchmarkSpec {
        seed: 99,
        ..spec.clone()
    };
    build_benchmark(&base, Some(&neg), &c, &spec_c).unwrap();
    let tc = read_tree(&c);
    assert_eq!(tc["tube/tube1.off"], ta["tube/tube1.off"]);
    assert_ne!(tc["tube/tube0.noise.3.off"], ta["tube/tube0.noise.3.off"]);
}

#[test]
fn benchmark_rejects_bad_specs_and_paths() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path());
    let base = dir.path().join("poses");
    let out = dir.path().join("out");
    let bad = BenchmarkSpec {
        strengths: vec![0, 2],
        ..Default::default()
    };
    let e = build_benchmark(&base, None, &out, &bad).unwrap_err();
    assert_eq!(e.code(), "invalid_spec");
    let bad = BenchmarkSpec {
        transformations: vec!["melting".into()],
        ..Default::default()
    };
    assert!(matches!(
        build_benchmark(&base, None, &out, &bad),
        Err(BenchmarkError::InvalidSpec(_))
    ));
    assert!(matches!(
        build_benchmark(&dir.path().join("missing"), None, &out, &Default::default()),
        Err(BenchmarkError::Io { .. })
    ));
    assert!(matches!(
        build_benchmark(&base, None, &base.join("out"), &Default::default()),
        Err(BenchmarkError::OutputInsideBase(_))
    ));
    // Only a subset of transformations and one strength.
    let small = BenchmarkSpec {
        seed: 1,
        strengths: vec![2],
        transformations: vec!["noise".into(), "isometry".into()],
    };
    let s = build_benchmark(&base, None, &out, &small).unwrap();
    assert_eq!(s.files, 2 * (3 + 1));
    assert_eq!(s.by_transformation.get("noise"), Some(&2));
    assert_eq!(s.by_transformation.get("isometry"), Some(&4));
}
