//! Tests of the repair pass.

use super::*;

fn opts() -> RepairOptions {
    RepairOptions {
        weld_tolerance: 1e-7,
        reorient: true,
    }
}

fn soup(vertices: Vec<[f64; 3]>, faces: Vec<[u32; 3]>) -> RawMesh {
    RawMesh {
        polygons: faces.len(),
        vertices,
        faces,
        ..RawMesh::default()
    }
}

/// Compaction keeps the referenced vertices in their order and
/// renumbers the faces, whether every vertex is used or not.
#[test]
fn compact_owned_is_compact() {
    let v: Vec<[f64; 3]> = (0..8).map(|i| [i as f64, 0.5 * i as f64, 1.0]).collect();
    for faces in [
        vec![[0, 1, 2], [2, 3, 0], [4, 5, 6], [7, 6, 5]],
        vec![[1, 3, 5], [5, 3, 7]],
        vec![[7, 2, 4]],
    ] {
        let mut used: Vec<u32> = faces.iter().flatten().copied().collect();
        used.sort_unstable();
        used.dedup();
        let rank = |i: u32| used.binary_search(&i).unwrap() as u32;
        let want = (
            used.iter().map(|&i| v[i as usize]).collect::<Vec<_>>(),
            faces.iter().map(|f| f.map(rank)).collect::<Vec<_>>(),
            v.len() - used.len(),
        );
        assert_eq!(compact(&v, faces.clone()), want);
        assert_eq!(compact_owned(v.clone(), faces), want);
    }
    let (kept, faces, dropped) = compact_owned(v.clone(), vec![[1, 3, 5], [5, 3, 7]]);
    assert_eq!(dropped, 4);
    assert_eq!(kept, vec![v[1], v[3], v[5], v[7]]);
    assert_eq!(faces, vec![[0, 1, 2], [2, 1, 3]]);
}

#[test]
fn welds_stl_style_soup_of_a_square() {
    // Two triangles with their own corners, as STL stores them.
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 1e-9], // within 1e-7 of the diagonal: welded
    ];
    let (mesh, report) = repair(soup(v, vec![[0, 1, 2], [3, 4, 5]]), &opts()).unwrap();
    assert_eq!(mesh.vertices.len(), 4);
    assert_eq!(report.welded_vertices, 2);
    assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn a_lone_doubled_triangle_is_found_in_either_orientation() {
    // its edges are manifold, each between the two copies: the case in
    // which edges alone do not show the duplicate
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [5.0, 0.0, 0.0],
        [6.0, 0.0, 0.0],
        [5.0, 1.0, 0.0],
        [6.0, 1.0, 0.0],
    ];
    for twin in [[1, 2, 0], [0, 2, 1]] {
        let f = vec![[0, 1, 2], [3, 4, 5], [4, 6, 5], twin];
        let (mesh, report) = repair(soup(v.clone(), f), &opts()).unwrap();
        assert_eq!(report.duplicate_faces, 1, "{twin:?}");
        assert_eq!(mesh.faces.len(), 3);
        assert_eq!(mesh.faces[0], [0, 1, 2]);
    }
    // without a duplicate nothing is removed and the quad stays whole
    let f = vec![[0, 1, 2], [3, 4, 5], [4, 6, 5]];
    let (mesh, report) = repair(soup(v, f.clone()), &opts()).unwrap();
    assert_eq!(report.duplicate_faces, 0);
    assert_eq!(mesh.faces, f);
}

#[test]
fn orientation_is_mended_after_removed_faces_renumber_the_vertices() {
    // vertex 0 is used only by a degenerate face, so the others move
    // down by one; the quad's second triangle is wound the wrong way
    let v = vec![
        [9.0, 9.0, 9.0],
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let f = vec![[0, 0, 1], [1, 2, 3], [1, 4, 3]];
    let (mesh, report) = repair(soup(v, f), &opts()).unwrap();
    assert_eq!(report.degenerate_faces, 1);
    assert_eq!(report.unreferenced_vertices, 1);
    assert_eq!(report.flipped_faces, 1);
    assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn removes_degenerate_zero_area_duplicate_and_unreferenced() {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],      // collinear with 0 and 1
        [f64::NAN, 0.0, 0.0], // unreferenced: harmless
        [0.0, 0.0, 1.0],
    ];
    let f = vec![[0, 1, 2], [0, 1, 1], [0, 1, 3], [2, 1, 0], [0, 1, 5]];
    let (mesh, report) = repair(soup(v, f), &opts()).unwrap();
    assert_eq!(report.degenerate_faces, 1);
    assert_eq!(report.zero_area_faces, 1);
    assert_eq!(report.duplicate_faces, 1);
    // the NaN vertex, then vertex 3 used only by the zero-area face
    assert_eq!(report.unreferenced_vertices, 2);
    assert_eq!(mesh.vertices.len(), 4);
    assert_eq!(mesh.faces.len(), 2);
}

#[test]
fn a_collinear_t_junction_filler_goes_and_its_neighbour_is_split() {
    // a 2 × 2 square, and a zero-width filler (0, 4, 1) along its bottom
    // edge, whose middle corner 4 lies on that edge up to f32 rounding
    let v = vec![
        [0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [2.0, 2.0, 0.0],
        [0.0, 2.0, 0.0],
        [1.0, 1e-7, 0.0],
    ];
    let (m, r) = repair(soup(v, vec![[0, 1, 2], [0, 2, 3], [0, 4, 1]]), &opts()).unwrap();
    assert_eq!(r.zero_area_faces, 1);
    assert_eq!(m.vertices.len(), 5, "the T-junction's corner stays");
    assert_eq!(
        m.faces.len(),
        3,
        "the face across the filler is split in two"
    );
    let area = m.total_area();
    assert!((area - 4.0).abs() < 1e-6, "area {area}");
    // every face keeps the square's orientation (+z normals)
    for f in &m.faces {
        let (a, b, c) = (
            m.vertices[f[0] as usize],
            m.vertices[f[1] as usize],
            m.vertices[f[2] as usize],
        );
        let z = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        assert!(z > 0.0, "{f:?} flipped");
    }
    // no crack: the bottom edge is now 0–4–1, each piece used once
    let edges = crate::topology::edge_faces(&m.faces);
    assert!(edges.iter().all(|e| !matches!(e, EdgeUse::NonManifold)));
}

#[test]
fn referenced_nan_and_all_degenerate_are_errors() {
    let v = vec![[0.0, 0.0, 0.0], [1.0, f64::INFINITY, 0.0], [0.0, 1.0, 0.0]];
    let err = repair(soup(v, vec![[0, 1, 2]]), &opts()).unwrap_err();
    assert_eq!(err, MeshError::NonFinite { vertex: 1 });
    let v = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
    let err = repair(soup(v, vec![[0, 1, 2], [0, 0, 1]]), &opts()).unwrap_err();
    assert_eq!(err, MeshError::AllDegenerate { faces: 2 });
    assert_eq!(
        repair(soup(vec![], vec![]), &opts()).unwrap_err(),
        MeshError::NoTriangles
    );
}

#[test]
fn sweep_and_grid_weld_alike_and_crowds_go_to_the_grid() {
    // Points on an axis-aligned grid (a CAD part) with jittered copies
    // within and beyond the welding distance.
    let mut v = Vec::new();
    let mut state = 12345u64;
    let mut rand = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for x in 0..12 {
        for y in 0..12 {
            for z in 0..3 {
                let p = [x as f64, y as f64, z as f64];
                v.push(p);
                let j = 2e-3 * rand();
                v.push([p[0] + j, p[1], p[2] - j]);
            }
        }
    }
    let dist = 1.5e-3;
    let sweep = weld_by_sweep(&v, [0.0; 3], dist).expect("small windows");
    assert_eq!(sweep, weld_by_grid(&v, [0.0; 3], dist));
    assert!(
        sweep.iter().enumerate().any(|(i, &m)| m as usize != i),
        "some welds"
    );
    assert!(
        sweep
            .iter()
            .enumerate()
            .any(|(i, &m)| i % 2 == 1 && m as usize == i),
        "some not"
    );
    // 100 copies of one point: too crowded a window for the sweep.
    let crowd = vec![[1.0, 2.0, 3.0]; 100];
    assert!(weld_by_sweep(&crowd, [0.0; 3], dist).is_none());
    assert_eq!(weld_map(&crowd, [0.0; 3], dist), vec![0; 100]);
}

#[test]
fn reorients_the_minority() {
    // A strip of three triangles, the middle one wound the wrong way.
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],
    ];
    let f = vec![[0, 1, 2], [1, 2, 3], [1, 4, 3]];
    let (mesh, report) = repair(soup(v, f), &opts()).unwrap();
    assert_eq!(report.flipped_faces, 1);
    assert_eq!(report.orientation_conflicts, 0);
    assert_eq!(mesh.faces[1], [1, 3, 2]);
}
