//! Thumbnails of generated meshes: the PNG decodes to the announced image, a
//! sphere is a centred shaded disc, the canonical view makes the picture
//! independent of the model's pose, scale and position, elongated models lie
//! horizontally, adjacent triangles leave no gaps, broken input gives a
//! picture instead of a panic, and the output is deterministic.

use std::f64::consts::PI;
use std::io::Cursor;

use heatseek_mesh::shapes::{ellipsoid, icosphere, rectangle, rotation, torus, transformed};
use heatseek_mesh::Mesh;
use heatseek_render::{rasterize, render_thumbnail, ThumbnailOptions, FILL};

/// Decodes a PNG, checking it is 8-bit RGBA; returns (width, height, pixels).
fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(Cursor::new(bytes));
    let mut reader = decoder.read_info().expect("PNG header");
    let mut pixels = vec![0; reader.output_buffer_size().expect("buffer size")];
    let info = reader.next_frame(&mut pixels).expect("PNG data");
    assert_eq!(info.color_type, png::ColorType::Rgba);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    pixels.truncate(info.buffer_size());
    (info.width, info.height, pixels)
}

fn render(mesh: &Mesh, opts: &ThumbnailOptions) -> Vec<u8> {
    render_thumbnail(&mesh.vertices, &mesh.faces, opts)
}

fn pixel(pixels: &[u8], size: u32, x: u32, y: u32) -> [u8; 4] {
    let at = ((y * size + x) * 4) as usize;
    pixels[at..at + 4].try_into().unwrap()
}

/// Covered area in pixels: the sum of alpha (over a transparent background).
fn coverage(pixels: &[u8]) -> f64 {
    pixels.chunks(4).map(|p| p[3] as f64 / 255.0).sum()
}

/// Bounding box `(width, height)` of the pixels with any coverage.
fn covered_extent(pixels: &[u8], size: u32) -> (u32, u32) {
    let (mut lo, mut hi) = ([u32::MAX; 2], [0u32; 2]);
    for y in 0..size {
        for x in 0..size {
            if pixel(pixels, size, x, y)[3] > 0 {
                lo = [lo[0].min(x), lo[1].min(y)];
                hi = [hi[0].max(x), hi[1].max(y)];
            }
        }
    }
    assert!(lo[0] <= hi[0], "nothing drawn");
    (hi[0] - lo[0] + 1, hi[1] - lo[1] + 1)
}

/// Fraction of pixels whose four channels all differ by at most `tolerance`.
fn agreement(a: &[u8], b: &[u8], tolerance: u8) -> f64 {
    assert_eq!(a.len(), b.len());
    let close = a
        .chunks(4)
        .zip(b.chunks(4))
        .filter(|(p, q)| {
            p.iter()
                .zip(q.iter())
                .all(|(x, y)| x.abs_diff(*y) <= tolerance)
        })
        .count();
    close as f64 / (a.len() / 4) as f64
}

#[test]
fn sphere_is_a_centred_disc() {
    let opts = ThumbnailOptions::default();
    let size = opts.size;
    let sphere = icosphere(1.0, 4);
    let png = render(&sphere, &opts);
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let (w, h, pixels) = decode(&png);
    assert_eq!((w, h), (size, size));
    assert_eq!(pixels.len(), (size * size * 4) as usize);
    // The decoded picture is exactly what `rasterize` returns.
    assert_eq!(pixels, rasterize(&sphere.vertices, &sphere.faces, &opts));

    let background = opts.background;
    assert_ne!(pixel(&pixels, size, size / 2, size / 2), background);
    assert_eq!(pixel(&pixels, size, size / 2, size / 2)[3], 255);
    for (x, y) in [(0, 0), (size - 1, 0), (0, size - 1), (size - 1, size - 1)] {
        assert_eq!(pixel(&pixels, size, x, y), background, "corner ({x}, {y})");
    }
    // The disc's diameter is FILL of the side: it covers π/4·FILL² of the
    // image (a bit less, the icosphere being inscribed in the sphere).
    let fraction = coverage(&pixels) / (size * size) as f64;
    let expected = PI / 4.0 * FILL * FILL;
    assert!(
        (fraction / expected - 1.0).abs() < 0.05,
        "covered {fraction}, expected about {expected}"
    );
    let (width, height) = covered_extent(&pixels, size);
    let diameter = FILL * size as f64;
    for extent in [width, height] {
        assert!(
            (extent as f64 - diameter).abs() <= 3.0,
            "{width} × {height}"
        );
    }
}

#[test]
fn shading_varies_over_the_surface() {
    let opts = ThumbnailOptions::default();
    let pixels = rasterize(&icosphere(1.0, 4).vertices, &icosphere(1.0, 4).faces, &opts);
    // Brightness of the fully covered pixels, in units of the base colour.
    let base: f64 = opts.color.iter().map(|&c| c as f64).sum();
    let levels: Vec<f64> = pixels
        .chunks(4)
        .filter(|p| p[3] == 255)
        .map(|p| p[..3].iter().map(|&c| c as f64).sum::<f64>() / base)
        .collect();
    assert!(levels.len() > 10_000);
    let lo = levels.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = levels.iter().copied().fold(0.0, f64::max);
    let mean = levels.iter().sum::<f64>() / levels.len() as f64;
    let sd = (levels.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / levels.len() as f64).sqrt();
    // The lit side near full brightness, the rim towards the ambient term.
    assert!(hi > 0.95 && lo < 0.5, "levels in [{lo}, {hi}]");
    assert!(sd > 0.08, "standard deviation {sd}");

    // The light comes from the upper left: that quadrant is brighter.
    let size = opts.size;
    let at = |x: u32, y: u32| pixel(&pixels, size, x, y)[0];
    let q = size / 4;
    assert!(at(q + 10, q + 10) > at(size - q - 10, size - q - 10));
}

#[test]
fn pose_scale_and_position_do_not_change_the_picture() {
    let opts = ThumbnailOptions::default();
    let ring = torus(2.0, 0.6, 96, 48);
    let moved = transformed(
        &ring,
        rotation([0.3, -1.0, 0.7], 2.1),
        37.5,
        [1200.0, -40.0, 3.0],
    );
    let a = rasterize(&ring.vertices, &ring.faces, &opts);
    let b = rasterize(&moved.vertices, &moved.faces, &opts);
    let same = agreement(&a, &b, 12);
    assert!(same >= 0.97, "only {same} of the pixels agree");
    // Seen along its axis: a ring, with the hole showing the background.
    let size = opts.size;
    assert_eq!(pixel(&a, size, size / 2, size / 2), opts.background);
    assert_eq!(pixel(&b, size, size / 2, size / 2), opts.background);
}

/// A model without symmetries, so that every axis's sign comes from its
/// third moment and a wrong sign or handedness would show.
fn lopsided() -> Mesh {
    let mut m = ellipsoid(3.0, 1.2, 0.5, 4);
    for p in &mut m.vertices {
        let [x, y, z] = *p;
        let fat = 1.0 + 0.25 * x / 3.0;
        *p = [x, y * fat + 0.12 * x * x, z * fat + 0.3 * y * y];
    }
    m
}

#[test]
fn asymmetric_model_in_any_pose_gives_the_same_picture() {
    let opts = ThumbnailOptions::default();
    let model = lopsided();
    let a = rasterize(&model.vertices, &model.faces, &opts);
    for (axis, angle, scale) in [
        ([0.0, 0.0, 1.0], PI, 1.0),
        ([1.0, 0.0, 0.0], PI, 0.01),
        ([1.0, 2.0, -0.5], 1.3, 250.0),
        ([-0.2, 0.4, 1.0], 4.0, 3.0),
    ] {
        let moved = transformed(&model, rotation(axis, angle), scale, [5.0, 6.0, -7.0]);
        let b = rasterize(&moved.vertices, &moved.faces, &opts);
        let same = agreement(&a, &b, 12);
        assert!(same >= 0.97, "{axis:?} {angle}: only {same} agree");
    }
    // Its mirror image is another model; the picture is mirrored too, so it
    // differs from the original.
    let mirrored = Mesh {
        vertices: model.vertices.iter().map(|&[x, y, z]| [x, y, -z]).collect(),
        faces: model.faces.clone(),
    };
    let m = rasterize(&mirrored.vertices, &mirrored.faces, &opts);
    assert!(agreement(&a, &m, 12) < 0.97);
}

#[test]
fn elongated_model_lies_horizontally() {
    let opts = ThumbnailOptions::default();
    let size = opts.size;
    let long = transformed(
        &ellipsoid(3.0, 1.0, 0.5, 4),
        rotation([1.0, 1.0, 0.2], 1.1),
        2.0,
        [0.0, 3.0, 0.0],
    );
    let (_, _, pixels) = decode(&render(&long, &opts));
    let (width, height) = covered_extent(&pixels, size);
    assert!(
        (width as f64 - FILL * size as f64).abs() <= 3.0,
        "{width} × {height}"
    );
    assert!(width as f64 > 2.6 * height as f64, "{width} × {height}");
}

#[test]
fn adjacent_triangles_leave_no_gaps() {
    // A flat grid seen face on, at one sample per pixel: every pixel inside
    // the rectangle must be fully covered (a gap along a shared edge would
    // show as a transparent or partly transparent pixel).
    for (nx, ny) in [(37, 23), (100, 50), (7, 3)] {
        let grid = rectangle(2.0, 1.0, nx, ny);
        for supersample in [1, 2, 3] {
            let opts = ThumbnailOptions {
                size: 151,
                supersample,
                ..ThumbnailOptions::default()
            };
            let size = opts.size;
            let pixels = rasterize(&grid.vertices, &grid.faces, &opts);
            let s = size as f64;
            let (x0, x1) = (s * (1.0 - FILL) / 2.0, s * (1.0 + FILL) / 2.0);
            let (y0, y1) = (s / 2.0 - s * FILL / 4.0, s / 2.0 + s * FILL / 4.0);
            let mut inside = 0;
            for y in (y0.ceil() as u32 + 1)..(y1.floor() as u32 - 1) {
                for x in (x0.ceil() as u32 + 1)..(x1.floor() as u32 - 1) {
                    let p = pixel(&pixels, size, x, y);
                    assert_eq!(p[3], 255, "gap at ({x}, {y}), grid {nx}×{ny}");
                    inside += 1;
                }
            }
            assert!(inside > 5000);
            // And nothing outside it.
            assert_eq!(pixel(&pixels, size, size / 2, 2)[3], 0);
        }
    }
}

/// A broken input: name, vertices, faces, whether anything is drawn.
type Case = (&'static str, Vec<[f64; 3]>, Vec<[u32; 3]>, bool);

#[test]
fn broken_input_gives_a_picture() {
    let opts = ThumbnailOptions::default();
    let size = opts.size;
    let tri = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let cases: Vec<Case> = vec![
        ("empty", vec![], vec![], false),
        ("vertices, no faces", tri.clone(), vec![], false),
        ("faces, no vertices", vec![], vec![[0, 1, 2]], false),
        ("one triangle", tri.clone(), vec![[0, 1, 2]], true),
        ("one triangle, reversed", tri.clone(), vec![[0, 2, 1]], true),
        ("repeated index", tri.clone(), vec![[0, 0, 1]], false),
        ("out of range", tri.clone(), vec![[0, 1, 3]], false),
        (
            "out of range, huge",
            tri.clone(),
            vec![[0, u32::MAX, 2]],
            false,
        ),
        (
            "NaN vertex",
            vec![[0.0, 0.0, 0.0], [f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
            false,
        ),
        (
            "infinite vertex",
            vec![[0.0, 0.0, 0.0], [f64::INFINITY, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
            false,
        ),
        (
            "collinear",
            (0..10)
                .map(|i| [i as f64, 2.0 * i as f64, -(i as f64)])
                .collect(),
            (0..8).map(|i| [i, i + 1, i + 2]).collect(),
            false,
        ),
        (
            "one point",
            vec![[1.0, 2.0, 3.0]; 3],
            vec![[0, 1, 2]],
            false,
        ),
        (
            "huge coordinates",
            vec![[-1e307, 0.0, 0.0], [1e307, 0.0, 0.0], [0.0, 1e307, 0.0]],
            vec![[0, 1, 2]],
            true,
        ),
        (
            "tiny coordinates",
            vec![[0.0, 0.0, 0.0], [1e-300, 0.0, 0.0], [0.0, 1e-300, 0.0]],
            vec![[0, 1, 2]],
            true,
        ),
        (
            "far from the origin",
            vec![
                [1e12, 1e12, 1e12],
                [1e12 + 1.0, 1e12, 1e12],
                [1e12, 1e12 + 1.0, 1e12],
            ],
            vec![[0, 1, 2]],
            true,
        ),
    ];
    for (name, vertices, faces, draws) in cases {
        let (w, h, pixels) = decode(&render_thumbnail(&vertices, &faces, &opts));
        assert_eq!((w, h), (size, size), "{name}");
        let drawn = pixels.chunks(4).filter(|p| p[3] > 0).count();
        if draws {
            assert!(drawn > 1000, "{name}: {drawn} pixels drawn");
        } else {
            assert_eq!(drawn, 0, "{name}");
        }
    }

    // Skipped faces change nothing: a sphere with a face out of range and a
    // face on a NaN vertex (which is also far outside otherwise) is drawn
    // exactly like the sphere.
    let sphere = icosphere(1.0, 3);
    let mut broken = sphere.clone();
    let n = broken.vertices.len() as u32;
    broken.vertices.push([f64::NAN, 0.0, 0.0]);
    broken.vertices.push([1e9, 1e9, 1e9]);
    broken.faces.push([0, 1, n + 5]);
    broken.faces.push([0, n, n + 1]);
    broken.faces.insert(7, [2, 2, 2]);
    assert_eq!(render(&broken, &opts), render(&sphere, &opts));

    // Odd options: clamped, not refused.
    for (size, supersample, expected) in [(0, 2, 1), (1, 0, 1), (17, 100, 17), (5000, 1, 2048)] {
        let odd = ThumbnailOptions {
            size,
            supersample,
            ..ThumbnailOptions::default()
        };
        let (w, h, _) = decode(&render(&sphere, &odd));
        assert_eq!((w, h), (expected, expected));
    }
}

#[test]
fn same_input_same_bytes() {
    let model = lopsided();
    let opts = ThumbnailOptions {
        size: 96,
        supersample: 3,
        background: [240, 240, 240, 255],
        color: [200, 120, 80],
    };
    let a = render(&model, &opts);
    let b = render(&model, &opts);
    assert_eq!(a, b);
    assert_eq!(
        render(&model, &ThumbnailOptions::default()),
        render(&model, &ThumbnailOptions::default())
    );
    // An opaque background stays opaque everywhere, and the corners are it.
    let (_, _, pixels) = decode(&a);
    assert!(pixels.chunks(4).all(|p| p[3] == 255));
    assert_eq!(pixel(&pixels, 96, 0, 0), opts.background);
}
