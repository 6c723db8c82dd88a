//! Tests of the working resolution.
use std::collections::HashMap;

use super::gaps::compact;

use super::simplify::f32_positions;
use super::*;
use crate::shapes;
use crate::vector::{bounding_box, diagonal, dist2};

fn cube() -> Mesh {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [0.0, 1.0, 1.0],
    ];
    let f = vec![
        [0, 2, 1],
        [0, 3, 2],
        [4, 5, 6],
        [4, 6, 7],
        [0, 1, 5],
        [0, 5, 4],
        [2, 3, 7],
        [2, 7, 6],
        [1, 2, 6],
        [1, 6, 5],
        [0, 4, 7],
        [0, 7, 3],
    ];
    Mesh {
        vertices: v,
        faces: f,
    }
}

fn closed_manifold(m: &Mesh) -> bool {
    let mut e: HashMap<(u32, u32), usize> = HashMap::new();
    for f in &m.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *e.entry((a, b)).or_default() += 1;
        }
    }
    // every directed edge once, and its opposite once: closed, oriented
    e.iter()
        .all(|(&(a, b), &c)| c == 1 && e.get(&(b, a)) == Some(&1))
}

#[test]
fn a_cube_is_refined_into_the_band_keeping_its_surface() {
    let cube = cube();
    let (w, r) = working_mesh(&cube, &ResolutionOptions::default());
    assert_eq!(r.action, "refined");
    assert!(w.vertices.len() >= 1000, "{} vertices", w.vertices.len());
    assert!(w.vertices.len() < 4000);
    assert!(closed_manifold(&w));
    // the same refinement in the cube's own frame
    let w = refine(&cube, 1000);
    assert!((w.total_area() - 6.0).abs() < 1e-12);
    assert!(closed_manifold(&w), "refinement broke the surface");
    // every vertex stays on the cube's surface
    assert!(w.vertices.iter().all(|p| p
        .iter()
        .any(|&x| x.abs() < 1e-12 || (x - 1.0).abs() < 1e-12)));
    assert_eq!(r.components_after, 1);
}

#[test]
fn a_dense_sphere_is_simplified_into_the_band() {
    let s = shapes::icosphere(1.0, 6); // 40,962 vertices
    let opts = ResolutionOptions {
        max_vertices: 3000,
        ..Default::default()
    };
    let (w, r) = working_mesh(&s, &opts);
    // above CLUSTER_ABOVE × the band: clustered, then collapsed
    assert_eq!(r.action, "simplified_clustered");
    assert!(
        w.vertices.len() <= 3000 && w.vertices.len() > 2000,
        "{}",
        w.vertices.len()
    );
    assert!(closed_manifold(&w), "simplification broke the surface");
    // told that it is one component (as the loader's statistics say),
    // the same working mesh without labelling the components
    let (h, rh) = working_mesh_of(&s, &opts, Some(1));
    assert_eq!((h.vertices, h.faces), (w.vertices.clone(), w.faces.clone()));
    assert_eq!(rh.components_before, r.components_before);
    let (w, how) = simplify(&s, 3000);
    assert_eq!(how, Simplified::ClusteredThenCollapsed);
    let a = w.total_area();
    assert!((a - 4.0 * std::f64::consts::PI).abs() < 0.05, "area {a}");
    assert!(w
        .vertices
        .iter()
        .all(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs() < 1e-9));
}

#[test]
fn a_very_dense_sphere_is_clustered_first_then_collapsed() {
    // 40,962 vertices against a band top of 1000: over CLUSTER_ABOVE ×
    let s = shapes::icosphere(1.0, 6);
    let opts = ResolutionOptions {
        min_vertices: 500,
        max_vertices: 1000,
        ..Default::default()
    };
    let (w, r) = working_mesh(&s, &opts);
    // (the clustered mesh is split where clustering pinched it, like any)
    assert!(r.action.starts_with("simplified_clustered"), "{}", r.action);
    assert!(!r.action.contains("refined"), "{}", r.action);
    assert!(
        w.vertices.len() <= 1000 && w.vertices.len() > 600,
        "{}",
        w.vertices.len()
    );
    assert!(closed_manifold(&w), "clustering broke the surface");
    assert_eq!(r.components_after, 1);
    let a = w.total_area();
    assert!((a - 4.0 * std::f64::consts::PI).abs() < 0.1, "area {a}");
    // the kept vertices are original ones, on the sphere
    assert!(w
        .vertices
        .iter()
        .all(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs() < 1e-9));
}

#[test]
fn parts_within_the_bridge_gap_are_joined_and_farther_ones_are_not() {
    // two closed unit spheres (no boundary for gap closing to weld),
    // their surfaces a fraction of a working edge apart, then far
    let s = shapes::icosphere(1.0, 4); // 2,562 vertices each
    let pair = |gap: f64| {
        let n = s.vertices.len() as u32;
        let mut m = s.clone();
        m.vertices
            .extend(s.vertices.iter().map(|p| [p[0] + 2.0 + gap, p[1], p[2]]));
        m.faces.extend(s.faces.iter().map(|f| f.map(|i| i + n)));
        m
    };
    let opts = ResolutionOptions::default();
    // the working mesh's edge: about 0.2 on these spheres (5,124
    // vertices simplified to 4,000 over an area of 8π)
    let (w, r) = working_mesh(&pair(0.05), &opts);
    assert_eq!(r.components_before, 2);
    assert_eq!(r.components_after, 1, "{}", r.action);
    assert!(r.action.ends_with("+bridged"), "{}", r.action);
    // one bridge: two triangles more than the simplified spheres have
    let (_, plain) = working_mesh(
        &pair(0.05),
        &ResolutionOptions {
            bridge_gap: 0.0,
            ..opts
        },
    );
    assert_eq!(plain.components_after, 2);
    assert_eq!(w.faces.len(), plain.faces_after + 2);
    // a sphere's diameter apart: a scene of two objects, left alone
    let (_, r) = working_mesh(&pair(2.0), &opts);
    assert_eq!(r.components_after, 2);
    assert!(!r.action.contains("bridged"));
}

#[test]
fn pieces_moved_apart_are_welded_back_and_separate_parts_are_not() {
    // a sphere cut into its two hemispheres, seam duplicated, one half
    // moved by 1e-4 of the diagonal
    let s = shapes::icosphere(1.0, 3);
    let n = s.vertices.len() as u32;
    let mut v = s.vertices.clone();
    v.extend(s.vertices.iter().map(|p| [p[0] + 2e-4, p[1], p[2]]));
    let faces: Vec<[u32; 3]> = s
        .faces
        .iter()
        .map(|f| {
            let up = f.iter().map(|&i| s.vertices[i as usize][2]).sum::<f64>() > 0.0;
            if up {
                *f
            } else {
                f.map(|i| i + n)
            }
        })
        .collect();
    let cut = compact(&v, faces);
    assert_eq!(connected_components(cut.vertices.len(), &cut.faces).1, 2);
    let keep = ResolutionOptions {
        min_vertices: 0,
        ..Default::default()
    };
    let (w, r) = working_mesh(&cut, &keep);
    assert_eq!(r.components_before, 2);
    assert_eq!(r.components_after, 1);
    assert!(r.gap_vertices_welded > 0);
    assert_eq!(w.vertices.len(), s.vertices.len());
    assert!(closed_manifold(&w));
    // two spheres 0.5 apart stay two
    let mut two = s.clone();
    two.vertices
        .extend(s.vertices.iter().map(|p| [p[0] + 2.5, p[1], p[2]]));
    two.faces.extend(s.faces.iter().map(|f| f.map(|i| i + n)));
    let (_, r) = working_mesh(&two, &ResolutionOptions::default());

    assert_eq!((r.components_after, r.gap_vertices_welded), (2, 0));
}

#[test]
fn meshes_inside_the_band_are_left_alone() {
    let s = shapes::icosphere(1.0, 4); // 2,562 vertices
    let (w, r) = working_mesh(&s, &ResolutionOptions::default());
    assert_eq!(r.action, "none");
    assert_eq!(
        (w.vertices.len(), w.faces.len()),
        (s.vertices.len(), s.faces.len())
    );
    assert!(closed_manifold(&w));
}

/// An asymmetric blob: an ellipsoid with a bend and a bulge.
fn blob(subdivisions: u32) -> Mesh {
    let mut m = shapes::ellipsoid(1.0, 0.6, 0.35, subdivisions);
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

#[test]
fn grouped_positions_keep_ties_tied_and_distinct_vertices_distinct() {
    // a ring of one height, read with rounding noise; a near-duplicate
    // pair 3e-7 of the diagonal apart (unwelded); ordinary vertices
    let mut v: Vec<[f64; 3]> = (0..16)
        .map(|i| {
            let u = i as f64 * std::f64::consts::PI / 8.0;
            let noise = 1e-9 * ((i * 7919) % 13) as f64;
            [u.cos(), u.sin(), 0.25 + noise]
        })
        .collect();
    v.push([0.1, 0.2, -0.6]);
    v.push([0.1 + 3e-7 * 2.0, 0.2, -0.6]);
    v.push([-0.9, 0.3, 0.8]);
    let p = f32_positions(&v);
    // the ring's heights read as one value
    assert!(p[..16].iter().all(|q| q[2] == p[0][2]), "{p:?}");
    // every vertex keeps a position of its own
    let distinct: std::collections::HashSet<[u32; 3]> =
        p.iter().map(|q| q.map(f32::to_bits)).collect();
    assert_eq!(distinct.len(), v.len());
    // and each moves by at most a step of the collapse's grid (positions
    // are relative to the bounding box's centre)
    let grid = super::simplify::collapse_grid(diagonal(&v));
    let (lo, hi) = bounding_box(&v).unwrap();
    for (q, w) in p.iter().zip(&v) {
        for k in 0..3 {
            let d = w[k] - 0.5 * (lo[k] + hi[k]);
            assert!((q[k] as f64 - d).abs() <= grid, "{q:?} {w:?}");
        }
    }
}

/// The largest relative change of an edge's length from `a` (scaled by
/// `scale`) to `b`, two meshes of the same triangles.
fn edge_length_change(a: &Mesh, b: &Mesh, scale: f64) -> f64 {
    a.faces
        .iter()
        .flat_map(|f| [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])])
        .map(|(i, j)| {
            let la = dist2(a.vertices[i as usize], a.vertices[j as usize]).sqrt();
            let lb = dist2(b.vertices[i as usize], b.vertices[j as usize]).sqrt();
            (scale * la - lb).abs() / lb
        })
        .fold(0.0, f64::max)
}

#[test]
fn a_moved_rescaled_renumbered_copy_gets_the_same_working_mesh() {
    // 642 vertices (refined) and 40,962 (simplified); a capsule (5k
    // vertices, simplified), whose two equal moments leave its frame
    // to its angular harmonics, and the capsule bent, mirror-symmetric
    // (one axis's third moment zero to rounding)
    let capsule = shapes::capsule(0.35, 2.4, 3);
    let cases = [
        ("blob 3", blob(3)),
        ("blob 6", blob(6)),
        ("capsule", capsule.clone()),
        ("bent capsule", shapes::bent(&capsule, 1.6)),
    ];
    let r = shapes::rotation([0.3, -1.0, 0.5], 2.1);
    for (name, m) in cases {
        let mut moved = shapes::transformed(&m, r, 37.5, [1e3, -250.0, 42.0]);
        // renumber vertices (reversed) and faces (rotated corners, shuffled)
        let n = moved.vertices.len() as u32;
        moved.vertices.reverse();
        for f in moved.faces.iter_mut() {
            *f = [n - 1 - f[1], n - 1 - f[2], n - 1 - f[0]];
        }
        moved.faces.reverse();
        moved.faces.swap(0, 7);
        // read from a float file: every coordinate rounded to f32
        let float = Mesh {
            vertices: m
                .vertices
                .iter()
                .map(|p| p.map(|x| x as f32 as f64))
                .collect(),
            faces: m.faces.clone(),
        };
        let opts = ResolutionOptions::default();
        let (a, ra) = working_mesh(&m, &opts);
        assert_ne!(ra.action, "none");
        // the moved copy: the same triangles, every edge 37.5 times as
        // long
        let (b, rb) = working_mesh(&moved, &opts);
        assert_eq!(ra.vertices_after, rb.vertices_after, "{name}");
        let same = a.faces.iter().zip(&b.faces).filter(|(x, y)| x == y).count();
        assert_eq!(same, a.faces.len(), "{name}: same triangles");
        let worst = edge_length_change(&a, &b, 37.5);
        assert!(worst < 1e-9, "{name}: edge lengths differ by {worst:e}");
        // the float copy: rounding (6e-8 of a coordinate) may still turn
        // a few collapses of a dense asymmetric model (93% of the blob's
        // 3,800 working vertices are the same; 14% before coordinates
        // were grouped), but ties of a symmetric one stay tied
        let (b, rb) = working_mesh(&float, &opts);
        assert_eq!(ra.vertices_after, rb.vertices_after, "{name} f32");
        if name == "blob 6" {
            let d = diagonal(&a.vertices);
            let kept = b
                .vertices
                .iter()
                .filter(|q| a.vertices.iter().any(|p| dist2(*p, **q).sqrt() < 1e-6 * d))
                .count();
            assert!(
                kept as f64 >= 0.9 * b.vertices.len() as f64,
                "{name} f32: {kept} of {} working vertices kept",
                b.vertices.len()
            );
        } else {
            assert_eq!(a.faces, b.faces, "{name} f32: same triangles");
            let worst = edge_length_change(&a, &b, 1.0);
            assert!(worst < 1e-4, "{name} f32: edge lengths differ by {worst:e}");
        }
        // an asymmetric shape has one frame: the moved copy's working
        // mesh is the working mesh moved (a symmetric one's may be
        // turned by one of its symmetries)
        if name.starts_with("blob") {
            let (b, _) = working_mesh(&moved, &opts);
            let a_moved = shapes::transformed(&a, r, 37.5, [1e3, -250.0, 42.0]);
            let worst = a_moved
                .vertices
                .iter()
                .zip(&b.vertices)
                .map(|(p, q)| dist2(*p, *q).sqrt())
                .fold(0.0, f64::max);
            assert!(worst < 1e-9, "{name}: positions differ by {worst:e}");
        }
        // and the working mesh lies on the model: its vertices are
        // original vertices or midpoints of its edges' subdivisions
        if name == "blob 6" {
            let original: std::collections::HashSet<[i64; 3]> = m
                .vertices
                .iter()
                .map(|p| p.map(|x| (x * 1e6).round() as i64))
                .collect();
            assert!(a
                .vertices
                .iter()
                .all(|p| original.contains(&p.map(|x| (x * 1e6).round() as i64))));
        }
    }
}

#[test]
fn a_seam_finer_than_the_gap_tolerance_is_welded_vertex_to_vertex() {
    // two strips side by side 1e-4 apart, 1,000 rows along the seam: the
    // rows are 1e-3 apart, under the tolerance (1e-3 × a diagonal of 2.2),
    // so every seam vertex has three of the other side within reach
    let left = shapes::rectangle(1.0, 1.0, 4, 1000);
    let mut right = shapes::rectangle(1.0, 1.0, 4, 1000);
    for p in right.vertices.iter_mut() {
        p[0] += 1.0 + 1e-4;
    }
    let mut m = left.clone();
    let base = m.vertices.len() as u32;
    m.vertices.extend(right.vertices);
    m.faces
        .extend(right.faces.iter().map(|f| f.map(|x| x + base)));
    let (w, welded) = close_gaps(&m, 1e-3);
    assert_eq!(welded, 1001, "each seam vertex welded to its twin only");
    assert_eq!(w.faces.len(), m.faces.len(), "no face collapsed");
    assert_eq!(
        crate::topology::connected_components(w.vertices.len(), &w.faces).1,
        1
    );
}

/// Working vertices of `b` that lie where one of `a`'s does (within 1e-6 of
/// the diagonal).
fn common_vertices(a: &Mesh, b: &Mesh) -> usize {
    let diag = diagonal(&a.vertices);
    let cell = 1e-4 * diag;
    let key = |p: &[f64; 3]| p.map(|x| (x / cell).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<[f64; 3]>> = HashMap::new();
    for p in &a.vertices {
        grid.entry(key(p)).or_default().push(*p);
    }
    b.vertices
        .iter()
        .filter(|p| {
            let k = key(p);
            (0..27).any(|i| {
                let c = [k[0] + i % 3 - 1, k[1] + (i / 3) % 3 - 1, k[2] + i / 9 - 1];
                grid.get(&c)
                    .is_some_and(|near| near.iter().any(|q| dist2(**p, *q).sqrt() < 1e-6 * diag))
            })
        })
        .count()
}

/// A lumpy ellipsoid of 40,962 vertices far from the origin: every vertex
/// pushed along its radius by a hash of its index, so that no two collapse
/// errors are equal by symmetry and all are near-equal.
fn lumpy_model() -> Mesh {
    let mut m = shapes::ellipsoid(1.0, 0.7, 0.45, 6);
    for (i, p) in m.vertices.iter_mut().enumerate() {
        let h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
        let s = 1.0 + 0.01 * (h as f64 / (1u64 << 24) as f64 - 0.5);
        *p = [0, 1, 2].map(|k| 40.0 * p[k] * s + [123.4, -56.7, 89.1][k]);
    }
    m
}

#[test]
fn a_float32_copy_of_a_fine_model_gets_the_same_working_mesh() {
    // A binary file with float32 coordinates moves each coordinate by up
    // to 6e-8 of itself. Above CLUSTER_ABOVE × the band the grid clustering
    // decides locally and gives the collapse the same mesh; a collapse of
    // the whole model (before: 85% of a TOSCA model's working vertices
    // kept) would follow the rounding.
    let model = lumpy_model();
    let opts = ResolutionOptions::default();
    assert!(model.vertices.len() > CLUSTER_ABOVE * opts.max_vertices);
    let mut copy = model.clone();
    for p in &mut copy.vertices {
        *p = p.map(|x| x as f32 as f64);
    }
    assert_ne!(copy.vertices, model.vertices, "the rounding moved nothing");
    let (a, ra) = working_mesh(&model, &opts);
    let (b, rb) = working_mesh(&copy, &opts);
    assert_eq!(ra.action, "simplified_clustered");
    assert_eq!(rb.action, ra.action);
    assert_eq!(b.vertices.len(), a.vertices.len());
    assert_eq!(common_vertices(&a, &b), a.vertices.len());
}

#[test]
fn two_sheets_through_one_cell_stay_two_clusters() {
    // two parallel plates 1e-3 apart, cells of 0.05: every cell holds
    // vertices of both, joined only within each plate
    let mut m = shapes::rectangle(1.0, 1.0, 40, 40);
    let top = shapes::rectangle(1.0, 1.0, 40, 40);
    let offset = m.vertices.len() as u32;
    m.vertices
        .extend(top.vertices.iter().map(|p| [p[0], p[1], p[2] + 1e-3]));
    m.faces
        .extend(top.faces.iter().map(|f| f.map(|v| v + offset)));
    let (of, count) = super::cells::cell_clusters(&m, 0.05);
    let (lower, upper) = of.split_at(offset as usize);
    let lower: std::collections::HashSet<u32> = lower.iter().copied().collect();
    assert!(
        upper.iter().all(|c| !lower.contains(c)),
        "a cluster joined the plates"
    );
    assert_eq!(count, 2 * lower.len());
}

#[test]
fn the_grid_clustering_keeps_a_boxs_corners_and_edges() {
    // a box of 2 × 1 × 0.5 at 60 cells per unit (about 25,000 vertices,
    // above CLUSTER_ABOVE × the band), clustered then collapsed: its 8
    // corners are working vertices and its faces stay in their planes (the
    // area to 1e-6)
    let mut m = Mesh {
        vertices: Vec::new(),
        faces: Vec::new(),
    };
    shapes::grid_box([2.0, 1.0, 0.5], [0.3, -0.2, 0.1], 60, &mut m);
    // one closed surface: the six sheets' shared vertices welded
    let mut index: HashMap<[u64; 3], u32> = HashMap::new();
    let mut vertices = Vec::new();
    let map: Vec<u32> = m
        .vertices
        .iter()
        .map(|p| {
            *index.entry(p.map(f64::to_bits)).or_insert_with(|| {
                vertices.push(*p);
                vertices.len() as u32 - 1
            })
        })
        .collect();
    let faces = m.faces.iter().map(|f| f.map(|v| map[v as usize])).collect();
    let m = Mesh { vertices, faces };
    assert!(closed_manifold(&m));
    let opts = ResolutionOptions::default();
    assert!(m.vertices.len() > CLUSTER_ABOVE * opts.max_vertices);
    let (w, r) = working_mesh(&m, &opts);
    assert_eq!(r.action, "simplified_clustered");
    let (lo, hi) = bounding_box(&m.vertices).unwrap();
    for i in 0..8 {
        let corner = [0, 1, 2].map(|k| if i >> k & 1 == 0 { lo[k] } else { hi[k] });
        assert!(
            w.vertices.iter().any(|p| dist2(*p, corner) < 1e-18),
            "corner {corner:?} lost"
        );
    }
    let area = w.total_area();
    let exact = 2.0 * (2.0 * 1.0 + 2.0 * 0.5 + 1.0 * 0.5);
    assert!(
        (area - exact).abs() < 1e-6 * exact,
        "area {area} of {exact}"
    );
}
