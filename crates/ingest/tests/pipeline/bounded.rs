//! Answers that depend on the shape, not on how its file was made: through
//! the real pipeline, a real sled store and the library's search (the code
//! path of `POST /search` and `GET /shapes/{id}/similar`):
//!
//! - a rigidly moved, rescaled, renumbered or re-encoded copy of a stored
//!   shape comes back first, at a distance at most 1% of the next shape's
//!   for every method;
//! - a shape cut into 5–50 pieces along random seams, the pieces moved
//!   apart by 1e-4 of the diagonal, finds its unbroken shape among the top
//!   3, and cut shapes do not find each other by their number of pieces;
//! - a weld that pinches two sheets together in a vertex is split, and
//!   holes are capped, so that neither changes the low spectrum.

use crate::common::{self, retrain};
use std::sync::Arc;

use heatseek_descriptor::VocabularyParams;
use heatseek_ingest::{process, Library, Method, PipelineParams, Worker};
use heatseek_mesh::shapes::{bent, capsule, ellipsoid, rotation, torus, transformed};
use heatseek_mesh::{write, Input, LoadOptions, Mesh};

fn params() -> PipelineParams {
    PipelineParams {
        thumbnail_size: 0,
        ..PipelineParams::default()
    }
}

/// An asymmetric blob (no two principal moments alike).
fn blob() -> Mesh {
    let mut m = ellipsoid(1.0, 0.6, 0.35, 4);
    for p in m.vertices.iter_mut() {
        let [x, y, z] = *p;
        *p = [
            x + 0.3 * y * y,
            y + 0.15 * x * z,
            z + 0.2 * (x + 0.5).max(0.0).powi(2),
        ];
    }
    m
}

/// Six shapes of different kinds, 1.5k–10k vertices.
fn shapes() -> Vec<(&'static str, Mesh)> {
    let c = capsule(0.35, 2.4, 3);
    vec![
        ("blob", blob()),
        ("capsule", c.clone()),
        ("capsule-bent", bent(&c, 1.6)),
        ("torus", torus(1.0, 0.35, 60, 24)),
        ("thin-torus", torus(1.0, 0.15, 64, 16)),
        ("ellipsoid", ellipsoid(1.0, 0.8, 0.5, 4)),
    ]
}

fn open(path: &std::path::Path) -> (Arc<Library>, Worker) {
    let vocabulary = VocabularyParams {
        words: 16,
        restarts: 2,
        ..VocabularyParams::default()
    };
    common::open(path, params(), vocabulary)
}

fn ingest(library: &Library, worker: &Worker, meshes: &[(String, Mesh)]) -> Vec<u64> {
    let uploads = meshes
        .iter()
        .map(|(name, m)| common::upload(name, write::off(m), &format!("{name}.off"), None))
        .collect();
    common::run(library, worker, uploads)
        .iter()
        .map(|t| t.shape().unwrap())
        .collect()
}

/// `POST /search`'s computation: the model through the pipeline, encoded
/// under the current vocabulary, ranked by each method (top 3 each).
fn search(
    library: &Library,
    bytes: &[u8],
    file: &str,
    methods: &[Method],
) -> Vec<(Method, Vec<(u64, f32)>)> {
    let p = process(
        &Input::bytes(bytes).named(file),
        &LoadOptions::default(),
        library.params(),
    )
    .unwrap();
    let q = library.query_vectors(&p).unwrap();
    methods
        .iter()
        .map(|&method| {
            let top = library
                .search(&q, method, 3, None, None, &|v, t| Ok(p.encode(v, t)?))
                .unwrap()
                .matches
                .into_iter()
                .map(|m| (m.id, m.distance))
                .collect();
            (method, top)
        })
        .collect()
}

/// The copy's permutation: vertices reversed, faces reversed with their
/// corners rotated.
fn renumbered(m: &Mesh) -> Mesh {
    let n = m.vertices.len() as u32;
    let mut vertices = m.vertices.clone();
    vertices.reverse();
    let mut faces: Vec<[u32; 3]> = m
        .faces
        .iter()
        .map(|f| [n - 1 - f[1], n - 1 - f[2], n - 1 - f[0]])
        .collect();
    faces.reverse();
    Mesh { vertices, faces }
}

/// Cuts `m` into `pieces` regions (faces assigned to the nearest of
/// `pieces` random seed faces: random seams), gives each region its own
/// copy of its vertices and moves it by `gap` × the diagonal in a random
/// direction.
fn cut(m: &Mesh, pieces: usize, gap: f64, seed: u64) -> Mesh {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let centroid = |f: &[u32; 3]| -> [f64; 3] {
        [0, 1, 2].map(|k| f.iter().map(|&i| m.vertices[i as usize][k]).sum::<f64>() / 3.0)
    };
    let seeds: Vec<[f64; 3]> = (0..pieces)
        .map(|_| centroid(&m.faces[(next() * m.faces.len() as f64) as usize]))
        .collect();
    let (lo, hi) = m
        .vertices
        .iter()
        .fold(([f64::MAX; 3], [f64::MIN; 3]), |(lo, hi), p| {
            (
                [0, 1, 2].map(|k| lo[k].min(p[k])),
                [0, 1, 2].map(|k| hi[k].max(p[k])),
            )
        });
    let diag = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt();
    let shifts: Vec<[f64; 3]> = (0..pieces)
        .map(|_| {
            let d = [next() - 0.5, next() - 0.5, next() - 0.5];
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
            d.map(|x| x / n * gap * diag)
        })
        .collect();
    let mut out = Mesh::default();
    let mut copies: std::collections::HashMap<(usize, u32), u32> = Default::default();
    for f in &m.faces {
        let c = centroid(f);
        let region = (0..pieces)
            .min_by(|&a, &b| {
                let da: f64 = (0..3).map(|k| (seeds[a][k] - c[k]).powi(2)).sum();
                let db: f64 = (0..3).map(|k| (seeds[b][k] - c[k]).powi(2)).sum();
                da.total_cmp(&db)
            })
            .unwrap();
        let g = f.map(|i| {
            *copies.entry((region, i)).or_insert_with(|| {
                let p = m.vertices[i as usize];
                out.vertices
                    .push([0, 1, 2].map(|k| p[k] + shifts[region][k]));
                out.vertices.len() as u32 - 1
            })
        });
        out.faces.push(g);
    }
    out
}

fn components(m: &Mesh) -> usize {
    heatseek_mesh::topology::connected_components(m.vertices.len(), &m.faces).1
}

#[test]
fn a_moved_rescaled_renumbered_or_converted_copy_is_found_first() {
    let dir = tempfile::tempdir().unwrap();
    let (library, worker) = open(&dir.path().join("db"));
    let meshes: Vec<(String, Mesh)> = shapes()
        .into_iter()
        .map(|(n, m)| (n.to_string(), m))
        .collect();
    let ids = ingest(&library, &worker, &meshes);
    retrain(&library, &worker);
    let mut failures = Vec::new();
    for (i, (name, m)) in meshes.iter().enumerate() {
        let moved = transformed(
            &renumbered(m),
            rotation([0.2, 1.0, -0.4], 2.3),
            0.013,
            [40.0, -7.0, 3.0],
        );
        let copies: Vec<(&str, Vec<u8>, &str)> = vec![
            (
                "moved, scaled by 0.013, renumbered",
                write::off(&moved),
                "q.off",
            ),
            (
                "as float PLY",
                write::ply(m, write::PlyEncoding::BinaryLittleEndian, false),
                "q.ply",
            ),
            ("as OBJ", write::obj(m), "q.obj"),
        ];
        for (what, bytes, file) in &copies {
            let all = [Method::Ssbof, Method::Bof, Method::Shapedna];
            for (method, top) in search(&library, bytes, file, &all) {
                let ratio = top[0].1 / top[1].1;
                if top[0].0 != ids[i] || ratio.is_nan() || ratio > 0.01 {
                    failures.push(format!("{name} {what} {method:?}: {top:?}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A stored shape's copy, searched for by model, ranks the rest of the
/// library exactly as similar-by-id ranks it for the shape (the copy is the
/// query itself, not its own neighbour: not averaged into the expanded
/// query, not counted in r_q), with query expansion and neighbourhood
/// scaling on.
#[test]
fn a_copy_searched_by_model_ranks_the_library_as_its_shape_by_id() {
    let dir = tempfile::tempdir().unwrap();
    let (library, worker) = open(&dir.path().join("db"));
    let mut meshes: Vec<(String, Mesh)> = shapes()
        .into_iter()
        .map(|(n, m)| (n.to_string(), m))
        .collect();
    // more shapes, so that the expansion averages neighbours in
    for (i, m) in shapes().into_iter().enumerate() {
        meshes.push((format!("{}-bent", m.0), bent(&m.1, 2.0 + i as f64)));
    }
    let ids = ingest(&library, &worker, &meshes);
    retrain(&library, &worker);
    assert!(library.ranking().query_expansion > 0 && library.ranking().neighbourhood > 0);
    let n = ids.len();
    for (i, (name, m)) in meshes.iter().enumerate() {
        let moved = transformed(
            &renumbered(m),
            rotation([0.7, -0.2, 0.4], 1.1),
            3.0,
            [5.0, 1.0, -2.0],
        );
        let bytes = write::off(&moved);
        let p = process(
            &Input::bytes(&bytes).named("q.off"),
            &LoadOptions::default(),
            library.params(),
        )
        .unwrap();
        let q = library.query_vectors(&p).unwrap();
        for method in [Method::Ssbof, Method::Bof] {
            let by_model = library
                .search(&q, method, n, None, None, &|v, t| Ok(p.encode(v, t)?))
                .unwrap()
                .matches;
            let by_id = library.similar(ids[i], method, n, None).unwrap().matches;
            assert_eq!(by_model[0].id, ids[i], "{name} {method:?}: itself first");
            assert!(by_model[0].distance < 1e-6, "{name} {method:?}");
            // the copy's vector is the shape's to rounding (about 1e-8)
            let rest: Vec<u64> = by_model[1..].iter().map(|m| m.id).collect();
            let want: Vec<u64> = by_id.iter().map(|m| m.id).collect();
            assert_eq!(rest, want, "{name} {method:?}");
            for (a, b) in by_model[1..].iter().zip(&by_id) {
                let gap = (a.distance - b.distance).abs() / b.distance;
                assert!(
                    gap < 1e-4,
                    "{name} {method:?}: {} against {}",
                    a.distance,
                    b.distance
                );
            }
        }
    }
}

#[test]
fn cut_shapes_find_their_unbroken_shape_not_each_other() {
    let dir = tempfile::tempdir().unwrap();
    let (library, worker) = open(&dir.path().join("db"));
    let mut meshes: Vec<(String, Mesh)> = shapes()
        .into_iter()
        .map(|(n, m)| (n.to_string(), m))
        .collect();
    let unbroken = meshes.len();
    // every shape also stored cut into 30 pieces: same part count for all
    for i in 0..unbroken {
        let c = cut(&meshes[i].1, 30, 1e-4, 100 + i as u64);
        assert!(components(&c) >= 25, "{} pieces", components(&c));
        meshes.push((format!("{}-cut30", meshes[i].0), c));
    }
    let ids = ingest(&library, &worker, &meshes);
    retrain(&library, &worker);
    for (i, (name, m)) in meshes.iter().take(unbroken).enumerate() {
        for (pieces, seed) in [(5, 1u64), (17, 2), (50, 3)] {
            let q = cut(m, pieces, 1e-4, seed * 31 + i as u64);
            let bags = [Method::Ssbof, Method::Bof];
            for (method, top) in search(&library, &write::off(&q), "q.off", &bags) {
                let top3: Vec<u64> = top.iter().map(|t| t.0).collect();
                assert!(
                    top3.contains(&ids[i]),
                    "{name} in {pieces} pieces, {method:?}: {top:?}"
                );
                // the best match is this shape, whole or cut, never another
                // shape's 30 pieces
                assert!(
                    top[0].0 == ids[i] || top[0].0 == ids[unbroken + i],
                    "{name} in {pieces} pieces, {method:?}: first {top:?}"
                );
            }
        }
    }
    // and a stored cut shape's nearest other shape is its unbroken self
    for i in 0..unbroken {
        let similar = library
            .similar(ids[unbroken + i], Method::Ssbof, 1, None)
            .unwrap();
        assert_eq!(similar.matches[0].id, ids[i], "{}", meshes[unbroken + i].0);
    }
}

/// A CAD-style cylinder, 1000 long and 1 wide: 128 sides as full-length
/// strips, caps as fans from one rim vertex. Refined into the band, its
/// strips stay needles (aspect about 10⁴), and neither the cotangent nor
/// the intrinsic Delaunay pencil verifies (componentwise backward error
/// near 1): the sampling itself is anisotropic, which intrinsic flips
/// cannot mend.
fn cad_cylinder() -> Mesh {
    let (len, seg) = (1000.0, 128u32);
    let mut vertices = Vec::new();
    for z in [0.0, len] {
        for i in 0..seg {
            let a = 2.0 * std::f64::consts::PI * f64::from(i) / f64::from(seg);
            vertices.push([a.cos(), a.sin(), z]);
        }
    }
    let mut faces = Vec::new();
    for i in 0..seg {
        let j = (i + 1) % seg;
        faces.push([i, j, seg + j]);
        faces.push([i, seg + j, seg + i]);
    }
    for i in 1..seg - 1 {
        faces.push([0, i + 1, i]);
        faces.push([seg, seg + i, seg + i + 1]);
    }
    Mesh { vertices, faces }
}

#[test]
fn an_unverifiable_needle_part_tries_the_intrinsic_laplacian_then_fails_clearly() {
    use std::sync::atomic::Ordering::Relaxed;
    let bytes = write::off(&cad_cylinder());
    let fallbacks = heatseek_ingest::EIGEN_INTRINSIC_FALLBACKS.load(Relaxed);
    let unverified = heatseek_ingest::EIGEN_UNVERIFIED.load(Relaxed);
    let retries = heatseek_ingest::EIGEN_RETRIES.load(Relaxed);
    let r = process(
        &Input::bytes(&bytes).named("cylinder.off"),
        &LoadOptions::default(),
        &params(),
    );
    match r {
        Err(e @ heatseek_ingest::PipelineError::Unverified(_)) => {
            assert_eq!(e.code(), "eigen_unverified");
            assert!(
                e.to_string().contains("componentwise backward error"),
                "{e}"
            );
        }
        Err(e) => panic!("another error: {e}"),
        Ok(p) => {
            // if a future solver verifies it, it must have taken the
            // fallback's or a retry's path, and say so
            assert!(p.spectrum_info.verified);
            assert!(p.eigen_attempts > 1);
            return;
        }
    }
    // tests of this binary run in parallel: counters only grow
    assert!(heatseek_ingest::EIGEN_INTRINSIC_FALLBACKS.load(Relaxed) > fallbacks);
    assert!(heatseek_ingest::EIGEN_UNVERIFIED.load(Relaxed) > unverified);
    // three cotangent solves (two retries), three intrinsic ones (retries)
    assert!(heatseek_ingest::EIGEN_RETRIES.load(Relaxed) >= retries + 5);
}

#[test]
fn touching_closed_parts_get_one_spectrum_not_two() {
    // two closed spheres 0.05 apart (no boundary, so gap closing cannot
    // weld them): bridged, the pair has one zero eigenvalue and its first
    // mode is the slow exchange of heat through the bridge
    let s = heatseek_mesh::shapes::icosphere(1.0, 4);
    let n = s.vertices.len() as u32;
    let mut m = s.clone();
    m.vertices
        .extend(s.vertices.iter().map(|p| [p[0] + 2.05, p[1], p[2]]));
    m.faces.extend(s.faces.iter().map(|f| f.map(|i| i + n)));
    let bytes = write::off(&m);
    let p = process(
        &Input::bytes(&bytes).named("pair.off"),
        &LoadOptions::default(),
        &params(),
    )
    .unwrap();
    assert_eq!(p.resolution.components_after, 1, "{:?}", p.resolution);
    let ev = &p.spectrum.eigenvalues;
    assert!(ev[0].abs() < 1e-9 * ev[2], "λ0 {}", ev[0]);
    // λ1 is small (a narrow bridge) but no longer a second zero
    assert!(
        ev[1] > 1e-4 * ev[2] && ev[1] < ev[2],
        "λ1 {} λ2 {}",
        ev[1],
        ev[2]
    );
    // unbridged, the second part shows as a second zero eigenvalue
    let mut apart = params();
    apart.resolution.bridge_gap = 0.0;
    let q = process(
        &Input::bytes(&bytes).named("pair.off"),
        &LoadOptions::default(),
        &apart,
    )
    .unwrap();
    assert_eq!(q.resolution.components_after, 2);
    assert!(q.spectrum.eigenvalues[1].abs() < 1e-9 * q.spectrum.eigenvalues[2]);
}

#[test]
fn a_scene_of_many_separate_identical_parts_is_verified() {
    // 300 icosahedra far apart (3,600 vertices, inside the band, too far
    // for bridges): 300 zero eigenvalues and every other one 300 times
    // over, the case the part-by-part solve is for
    let one = heatseek_mesh::shapes::icosphere(0.5, 0);
    let mut m = Mesh::default();
    for i in 0..300u32 {
        let base = m.vertices.len() as u32;
        let at = [(i % 20) as f64 * 4.0, (i / 20) as f64 * 4.0, 0.0];
        m.vertices.extend(
            one.vertices
                .iter()
                .map(|p| [p[0] + at[0], p[1] + at[1], p[2] + at[2]]),
        );
        m.faces
            .extend(one.faces.iter().map(|f| f.map(|x| x + base)));
    }
    let p = processed_with(&m, |_| {});
    assert_eq!(p.resolution.components_after, 300, "{:?}", p.resolution);
    assert!(p.spectrum_info.verified, "{:?}", p.spectrum_info);
    let ev = &p.spectrum.eigenvalues;
    // Shape DNA's 100 after one zero per part asked for 400 pairs; the cut
    // at 400 falls inside the 900 copies of λ1, which are kept whole (so
    // that no icosahedron's signature lacks its λ1)
    assert_eq!(ev.len(), 300 + 900, "the cluster of λ1 was cut");
    let top = ev[ev.len() - 1];
    let zeros = ev.iter().filter(|l| l.abs() < 1e-9 * top).count();
    assert_eq!(zeros, 300);
    assert!(ev[300] > 1e-3 * top);
    let spread = (ev[1199] - ev[300]) / ev[300];
    assert!(spread < 1e-9, "λ1's copies differ by {spread:e}");
}

/// `m` through the pipeline with the test parameters as `adjust` leaves
/// them.
fn processed_with(m: &Mesh, adjust: impl Fn(&mut PipelineParams)) -> heatseek_ingest::Processed {
    let mut p = params();
    adjust(&mut p);
    let bytes = write::off(m);
    process(
        &Input::bytes(&bytes).named("m.off"),
        &LoadOptions::default(),
        &p,
    )
    .unwrap()
}

/// The largest relative change of λ1..λk of `p` against `reference`.
fn largest_change(
    p: &heatseek_ingest::Processed,
    reference: &heatseek_ingest::Processed,
    k: usize,
) -> f64 {
    (1..=k)
        .map(|j| {
            let (a, b) = (p.spectrum.eigenvalues[j], reference.spectrum.eigenvalues[j]);
            (a - b).abs() / b
        })
        .fold(0.0, f64::max)
}

#[test]
fn a_welded_pinch_is_no_shortcut() {
    // a capsule bent into a ring whose ends almost meet, and a copy with
    // vertices of one end welded to the closest ones of the other at their
    // midpoints (the benchmark's "topology" transformation), no two welded
    // vertices adjacent: each weld joins two fans of faces in one vertex,
    // through which the cotangent Laplacian passes heat as across a working
    // edge, so that the open ring would ring like a closed one
    let c = capsule(0.35, 8.0, 3);
    let ring = bent(&c, 8.7 / (2.0 * std::f64::consts::PI - 0.08));
    let mut adjacent = std::collections::HashSet::new();
    for f in &c.faces {
        for k in 0..3 {
            adjacent.insert((f[k], f[(k + 1) % 3]));
            adjacent.insert((f[(k + 1) % 3], f[k]));
        }
    }
    let z = |v: u32| c.vertices[v as usize][2];
    let mut pairs: Vec<(f64, u32, u32)> = Vec::new();
    for a in (0..c.vertices.len() as u32).filter(|&v| z(v) > 3.5) {
        for b in (0..c.vertices.len() as u32).filter(|&v| z(v) < -3.5) {
            let (p, q) = (ring.vertices[a as usize], ring.vertices[b as usize]);
            let d = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>();
            pairs.push((d, a, b));
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut welded = ring.clone();
    let mut used: Vec<u32> = Vec::new();
    for &(_, a, b) in &pairs {
        if used.len() == 8 {
            break;
        }
        if used
            .iter()
            .any(|&u| u == a || u == b || adjacent.contains(&(u, a)) || adjacent.contains(&(u, b)))
        {
            continue;
        }
        used.extend([a, b]);
        let (p, q) = (ring.vertices[a as usize], ring.vertices[b as usize]);
        welded.vertices[a as usize] = [0, 1, 2].map(|k| 0.5 * (p[k] + q[k]));
        for f in welded.faces.iter_mut() {
            for v in f.iter_mut() {
                if *v == b {
                    *v = a;
                }
            }
        }
    }
    assert_eq!(used.len(), 8);
    let run = |m: &Mesh, split: bool| processed_with(m, |p| p.resolution.split_nonmanifold = split);
    let open = run(&ring, true);
    let split = run(&welded, true);
    let pinched = run(&welded, false);
    assert!(
        split.resolution.action.contains("+split"),
        "{:?}",
        split.resolution
    );
    assert!(!pinched.resolution.action.contains("+split"));
    assert!(!open.resolution.action.contains("+split"));
    assert_eq!(split.resolution.components_after, 1);
    let (c_split, c_pinched) = (
        largest_change(&split, &open, 6),
        largest_change(&pinched, &open, 6),
    );
    eprintln!("λ1..λ6 change: split {c_split:.4}, pinched {c_pinched:.4}");
    assert!(c_split < 0.05, "split: {c_split}");
    assert!(c_pinched > 0.5, "pinched: {c_pinched}");
}

#[test]
fn holes_are_capped_so_the_spectrum_is_the_whole_shapes() {
    // an ellipsoid with holes punched around six vertices (their two rings
    // of faces removed): with the Neumann condition the rims hold heat and
    // the low spectrum drops; capped, it is the whole surface's again
    let whole = ellipsoid(1.0, 0.8, 0.5, 4);
    let centres: Vec<u32> = (0..6u32).map(|k| 11 + 331 * k).collect();
    let mut ring: std::collections::HashSet<u32> = centres.iter().copied().collect();
    for _ in 0..2 {
        let touching: Vec<u32> = whole
            .faces
            .iter()
            .filter(|f| f.iter().any(|v| ring.contains(v)))
            .flatten()
            .copied()
            .collect();
        ring.extend(touching);
    }
    let mut holed = whole.clone();
    // the faces with all three corners in the rings go
    holed.faces.retain(|f| !f.iter().all(|v| ring.contains(v)));
    assert!(holed.faces.len() < whole.faces.len());
    let run = |m: &Mesh, fill: f64| processed_with(m, |p| p.resolution.fill_holes = fill);
    let reference = run(&whole, 2.0);
    let capped = run(&holed, 2.0);
    let open = run(&holed, 0.0);
    assert!(
        capped.resolution.action.contains("+filled"),
        "{:?}",
        capped.resolution
    );
    assert!(!open.resolution.action.contains("+filled"));
    let (c_capped, c_open) = (
        largest_change(&capped, &reference, 8),
        largest_change(&open, &reference, 8),
    );
    eprintln!("λ1..λ8 change: capped {c_capped:.4}, open {c_open:.4}");
    assert!(c_capped < 0.01, "capped: {c_capped}");
    assert!(c_open > 0.03, "open: {c_open}");
}
