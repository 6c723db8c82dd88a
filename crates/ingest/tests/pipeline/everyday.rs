//! Everyday models, generated here, through the whole pipeline with the
//! defaults: the kinds that were refused at ingest on a collection of
//! everyday objects (an 8-vertex box, a low-poly house and truck of
//! separate parts, keyboards and cities of 30 to 500 parts, a shelf of thin
//! books touching face to face, a fan of needle triangles, a soup of small
//! sheets, books fanned into needles far apart) and single-sheet
//! vessels whose rims must stay open. Every one is processed, verified, and
//! has its Shape DNA and its signatures.

use heatseek_ingest::{process, PipelineParams, Processed};
use heatseek_mesh::shapes::{grid_box, revolution, sampled_profile};
use heatseek_mesh::{write, Input, LoadOptions, Mesh};

fn params() -> PipelineParams {
    PipelineParams {
        thumbnail_size: 0,
        ..PipelineParams::default()
    }
}

/// A box of `size` at `at`, one quad (two triangles) per side.
fn add_box(m: &mut Mesh, size: [f64; 3], at: [f64; 3]) {
    grid_box(size, at, 1, m);
}

/// A closed n-gon prism along z (a low-poly wheel, or a disc): two fans of
/// `n` triangles about their centres and a side of `n` quads.
fn add_prism(m: &mut Mesh, centre: [f64; 3], radius: f64, depth: f64, n: usize) {
    let base = m.vertices.len() as u32;
    for z in [0.0, depth] {
        m.vertices.push([centre[0], centre[1], centre[2] + z]);
        for i in 0..n {
            let u = std::f64::consts::TAU * i as f64 / n as f64;
            m.vertices.push([
                centre[0] + radius * u.cos(),
                centre[1] + radius * u.sin(),
                centre[2] + z,
            ]);
        }
    }
    let ring = |side: u32, i: usize| base + side * (n as u32 + 1) + 1 + (i % n) as u32;
    let top = base + n as u32 + 1;
    for i in 0..n {
        m.faces.push([base, ring(0, i + 1), ring(0, i)]);
        m.faces.push([top, ring(1, i), ring(1, i + 1)]);
        m.faces.push([ring(0, i), ring(0, i + 1), ring(1, i + 1)]);
        m.faces.push([ring(0, i), ring(1, i + 1), ring(1, i)]);
    }
}

/// `m` written as OFF and processed with the defaults; panics with the
/// pipeline's error (the refusal this test set is about).
fn processed(name: &str, m: &Mesh) -> Processed {
    let bytes = write::off(m);
    process(
        &Input::bytes(&bytes).named(&format!("{name}.off")),
        &LoadOptions::default(),
        &params(),
    )
    .unwrap_or_else(|e| panic!("{name} was refused: {e}"))
}

/// What every everyday model must get: a verified spectrum, a working mesh
/// in the band, its Shape DNA (finite, ascending) and finite signatures.
fn assert_ingested(name: &str, p: &Processed) {
    let defaults = params();
    assert!(p.spectrum_info.verified, "{name}: {:?}", p.spectrum_info);
    assert!(
        p.working.vertices.len() >= defaults.resolution.min_vertices * 9 / 10,
        "{name}: a working mesh of {} vertices ({})",
        p.working.vertices.len(),
        p.resolution.action
    );
    assert_eq!(p.shape_dna.len(), defaults.shape_dna, "{name}");
    assert!(
        p.shape_dna.iter().all(|x| x.is_finite() && *x > 0.0),
        "{name}"
    );
    assert!(p.shape_dna.windows(2).all(|w| w[0] <= w[1]), "{name}");
    assert!(!p.summary.descriptors.is_empty(), "{name}");
    assert!(
        p.summary.descriptors.iter().all(|x| x.is_finite()),
        "{name}"
    );
}

fn relative_change(a: &Processed, b: &Processed, js: std::ops::RangeInclusive<usize>) -> f64 {
    js.map(|j| {
        let (x, y) = (a.spectrum.eigenvalues[j], b.spectrum.eigenvalues[j]);
        (x - y).abs() / y
    })
    .fold(0.0, f64::max)
}

#[test]
fn an_eight_vertex_box_is_refined_into_the_band_and_has_the_spectrum_of_a_fine_box() {
    let mut coarse = Mesh::default();
    add_box(&mut coarse, [1.0, 0.7, 0.4], [0.0; 3]);
    let p = processed("box8", &coarse);
    assert_eq!(
        p.mesh.vertices.len(),
        8,
        "the loader welds the quads' corners"
    );
    assert!(
        p.resolution.action.starts_with("refined"),
        "{}",
        p.resolution.action
    );
    assert_ingested("box8", &p);
    // the same box at 2,700 vertices, inside the band: the refined
    // 8-vertex box has its spectrum (measured: 1.1% at most)
    let mut fine = Mesh::default();
    grid_box([1.0, 0.7, 0.4], [0.0; 3], 25, &mut fine);
    let q = processed("box-fine", &fine);
    let change = relative_change(&p, &q, 1..=10);
    assert!(
        change < 0.03,
        "λ1..λ10 of the 8-vertex box differ by {change}"
    );
}

#[test]
fn a_low_poly_house_and_truck_of_separate_parts_are_ingested() {
    // a house: walls, a roof slab resting on them, a chimney through the
    // roof and a door slab against a wall (24 vertices in four parts)
    let mut house = Mesh::default();
    add_box(&mut house, [1.0, 0.8, 0.6], [0.0, 0.0, 0.0]);
    add_box(&mut house, [1.1, 0.9, 0.08], [-0.05, -0.05, 0.6]);
    add_box(&mut house, [0.12, 0.12, 0.3], [0.7, 0.5, 0.55]);
    let p = processed("house", &house);
    assert!(p.mesh.vertices.len() <= 24, "{}", p.mesh.vertices.len());
    assert_ingested("house", &p);
    // a truck: cab, cargo box, bumper and four octagonal wheels beside
    // them (100 vertices, seven parts)
    let mut truck = Mesh::default();
    add_box(&mut truck, [0.8, 1.0, 0.8], [0.0, 0.0, 0.25]);
    add_box(&mut truck, [2.0, 1.0, 1.0], [0.85, 0.0, 0.25]);
    add_box(&mut truck, [0.06, 1.0, 0.15], [-0.06, 0.0, 0.3]);
    for (x, y) in [(0.4, -0.2), (0.4, 1.0), (2.3, -0.2), (2.3, 1.0)] {
        let mut wheel = Mesh::default();
        add_prism(&mut wheel, [0.0, 0.0, 0.0], 0.25, 0.2, 8);
        // upright: the prism's axis along y
        for v in wheel.vertices.iter_mut() {
            *v = [v[0] + x, v[2] + y, v[1] + 0.25];
        }
        let base = truck.vertices.len() as u32;
        truck.vertices.extend(wheel.vertices);
        truck.faces.extend(
            wheel
                .faces
                .iter()
                .map(|f| [f[0] + base, f[2] + base, f[1] + base]),
        );
    }
    let p = processed("truck", &truck);
    assert!(p.mesh.vertices.len() <= 100, "{}", p.mesh.vertices.len());
    assert_ingested("truck", &p);
}

/// A keyboard: a base plate and `keys` separate key caps floating above it
/// (a gap of a fifth of a key's width, inside the bridging distance of a
/// working mesh of this size, or not).
fn keyboard(keys: usize, gap: f64) -> Mesh {
    let mut m = Mesh::default();
    let per_row = 15;
    let rows = keys.div_ceil(per_row);
    add_box(
        &mut m,
        [per_row as f64 * 0.2 + 0.05, rows as f64 * 0.2 + 0.05, 0.05],
        [0.0; 3],
    );
    for k in 0..keys {
        let (i, j) = ((k % per_row) as f64, (k / per_row) as f64);
        add_box(
            &mut m,
            [0.15, 0.15, 0.06],
            [0.05 + 0.2 * i, 0.05 + 0.2 * j, 0.05 + gap],
        );
    }
    m
}

#[test]
fn models_of_30_to_500_separate_parts_get_shape_dna_and_signatures() {
    // keys close to their plate (bridged to it) and keys far above it
    // (parts of their own: one zero eigenvalue each), 30 and 100 keys
    for (keys, gap) in [(30, 0.03), (30, 0.6), (100, 0.6)] {
        let name = format!("keyboard of {keys} keys {gap} above");
        let p = processed(&name, &keyboard(keys, gap));
        assert_ingested(&name, &p);
        assert!(p.resolution.components_before > keys, "{name}");
    }
    // a city of 500 separate buildings of different heights on no ground,
    // too far apart for bridges: 500 zero eigenvalues, then Shape DNA's 100
    let mut city = Mesh::default();
    for b in 0..500usize {
        let h = 0.2 + 0.8 * ((b * 7919) % 97) as f64 / 97.0;
        let (i, j) = ((b % 25) as f64, (b / 25) as f64);
        add_box(&mut city, [0.3, 0.3, h], [3.0 * i, 3.0 * j, 0.0]);
    }
    let p = processed("city", &city);
    assert_eq!(p.resolution.components_after, 500, "{:?}", p.resolution);
    assert_ingested("city", &p);
    let top = p.spectrum.eigenvalues[p.spectrum.eigenvalues.len() - 1];
    let zeros = p
        .spectrum
        .eigenvalues
        .iter()
        .filter(|l| l.abs() < 1e-9 * top)
        .count();
    assert_eq!(zeros, 500);
}

#[test]
fn thin_books_touching_face_to_face_and_needle_triangles_are_verified() {
    // a shelf of 20 books 1/50 of their height thick, each touching the
    // next along a whole side (the coincident faces a CAD export leaves)
    let mut shelf = Mesh::default();
    for b in 0..20 {
        add_box(
            &mut shelf,
            [0.02, 0.25, 0.3 + 0.01 * (b % 3) as f64],
            [0.02 * b as f64, 0.0, 0.0],
        );
    }
    let p = processed("bookset", &shelf);
    assert_ingested("bookset", &p);
    // a board of fans of needle triangles (a 400-gon of 1/400 of its
    // radius thickness: triangles 60 times longer than wide) beside a
    // thick block
    let mut board = Mesh::default();
    add_prism(&mut board, [0.0; 3], 1.0, 0.0025, 400);
    add_box(&mut board, [0.4, 0.2, 0.3], [1.2, 0.0, 0.0]);
    let p = processed("board", &board);
    assert_ingested("board", &p);
}

#[test]
fn single_sheet_vessels_keep_their_rims_open() {
    // a cup twice as tall as wide, a shallow bowl and a vase with a neck:
    // one sheet each, open at the rim; capping it would make them closed
    // boxes to the spectrum
    let cup = revolution(
        &sampled_profile(&[[0.0, 0.0], [0.5, 0.0], [0.5, 2.0]], 0.05),
        48,
    );
    let bowl = revolution(
        &(0..=24)
            .map(|i| {
                let a = std::f64::consts::FRAC_PI_2 * i as f64 / 24.0;
                [a.sin(), 1.0 - a.cos()]
            })
            .collect::<Vec<_>>(),
        64,
    );
    let vase = revolution(
        &sampled_profile(
            &[[0.0, 0.0], [0.4, 0.0], [0.6, 0.6], [0.2, 1.2], [0.25, 1.5]],
            0.04,
        ),
        48,
    );
    for (name, m) in [("cup", cup), ("bowl", bowl), ("vase", vase)] {
        let p = processed(name, &m);
        assert_ingested(name, &p);
        assert!(
            !p.resolution.action.contains("+filled"),
            "{name}: {}",
            p.resolution.action
        );
    }
}

/// An egg crate: `planes` sheets across x and as many across y through a
/// unit square, a third as tall, on one grid of `steps` × (planes − 1)
/// cells a side, sharing their vertices where they cross (every crossing
/// edge has four faces). Split there, it is a soup of small open sheets,
/// the CAD soup whose borders block edge collapse.
fn egg_crate(planes: usize, steps: usize) -> Mesh {
    let s = steps * (planes - 1);
    let h = (s / 3).max(1);
    let mut m = Mesh::default();
    let mut index = std::collections::HashMap::new();
    let mut id = |m: &mut Mesh, key: [usize; 3]| {
        *index.entry(key).or_insert_with(|| {
            m.vertices.push(key.map(|k| k as f64 / s as f64));
            m.vertices.len() as u32 - 1
        })
    };
    for axis in 0..2 {
        for a in 0..planes {
            let c = a * steps;
            let at = |i: usize, j: usize| if axis == 0 { [c, i, j] } else { [i, c, j] };
            for i in 0..s {
                for j in 0..h {
                    let q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]
                        .map(|k| id(&mut m, k));
                    m.faces.push([q[0], q[1], q[2]]);
                    m.faces.push([q[0], q[2], q[3]]);
                }
            }
        }
    }
    m
}

/// Books far apart (a part each, small enough to be solved densely), one
/// side of each fanned into `needles` needle triangles from two corners,
/// the top fanned to the same points: rows of next to no mass beside
/// triangles of cotangent weight in the hundreds.
fn needle_books(books: usize, needles: usize) -> Mesh {
    let mut m = Mesh::default();
    let (w, h, d) = (0.02, 0.3, 0.25);
    for b in 0..books {
        let x0 = 0.5 * b as f64;
        let base = m.vertices.len() as u32;
        // corner (i, j, k) is base + 4i + 2j + k
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    m.vertices
                        .push([x0 + w * i as f64, h * j as f64, d * k as f64]);
                }
            }
        }
        let c = |i: u32| base + i;
        let quad = |m: &mut Mesh, a, b, cc, dd| {
            m.faces.push([c(a), c(b), c(cc)]);
            m.faces.push([c(a), c(cc), c(dd)]);
        };
        quad(&mut m, 0, 1, 3, 2);
        quad(&mut m, 4, 6, 7, 5);
        quad(&mut m, 0, 4, 5, 1);
        quad(&mut m, 0, 2, 6, 4);
        // points along the edge from corner 3 to corner 7 (y = h, z = d)
        let mut pts = vec![c(3)];
        for t in 0..needles {
            let s = (t + 1) as f64 / (needles + 1) as f64;
            pts.push(m.vertices.len() as u32);
            m.vertices.push([x0 + s * w, h, d]);
        }
        pts.push(c(7));
        let half = pts.len() / 2;
        // the side y = h, fanned from corners 2 and 6
        for i in 0..half {
            m.faces.push([c(2), pts[i + 1], pts[i]]);
        }
        m.faces.push([c(2), c(6), pts[half]]);
        for i in half..pts.len() - 1 {
            m.faces.push([c(6), pts[i + 1], pts[i]]);
        }
        // the top z = d, fanned from corners 1 and 5
        for i in 0..half {
            m.faces.push([c(1), pts[i], pts[i + 1]]);
        }
        m.faces.push([c(1), pts[half], c(5)]);
        for i in half..pts.len() - 1 {
            m.faces.push([c(5), pts[i], pts[i + 1]]);
        }
    }
    m
}

#[test]
fn a_soup_of_small_sheets_and_books_of_needles_are_ingested() {
    // (before: the soup was clustered down to 24 vertices and refused as
    // mesh_too_small; the books' solve was refused as eigen_unverified)
    let p = processed("egg crate", &egg_crate(16, 2));
    assert!(
        p.resolution.action.contains("+split"),
        "{}",
        p.resolution.action
    );
    assert_ingested("egg crate", &p);
    let p = processed("needle books", &needle_books(30, 60));
    assert_eq!(p.resolution.components_after, 30);
    assert_ingested("needle books", &p);
}
