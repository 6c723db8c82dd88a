//! The rasterizer: z-buffered triangles with integer edge functions and the
//! top-left rule (watertight: a sample on an edge shared by two triangles
//! belongs to exactly one of them), supersampled and box-filtered down,
//! flat two-sided Lambert shading.

use heatseek_mesh::vector::{cross, dot, norm, sub};

use crate::view::View;

/// Intensity of a surface that faces away from the light (ambient term);
/// one facing it gets `AMBIENT + DIFFUSE = 1`.
pub const AMBIENT: f64 = 0.25;

/// Weight of the Lambert term.
pub const DIFFUSE: f64 = 1.0 - AMBIENT;

/// Sub-sample precision of the snapped vertex positions: 8 bits, as GPUs do,
/// so that the edge functions are exact integers.
pub(crate) const SUBPIXEL_BITS: u32 = 8;

pub(crate) const SUBPIXEL: i64 = 1 << SUBPIXEL_BITS;

/// The supersampled frame: `side`² samples, row-major from the top.
pub(crate) struct Samples {
    pub(crate) side: usize,
    /// Depth of the nearest surface so far (larger is nearer), −∞ where
    /// nothing was drawn.
    pub(crate) depth: Vec<f32>,
    /// Light intensity of that surface, in [AMBIENT, 1].
    pub(crate) shade: Vec<f32>,
}

impl Samples {
    pub(crate) fn new(side: usize) -> Samples {
        Samples {
            side,
            depth: vec![f32::NEG_INFINITY; side * side],
            shade: vec![0.0; side * side],
        }
    }
}

pub(crate) fn draw(view: &View, buffer: &mut Samples) {
    // Snap to fixed point in sub-samples of this buffer: every triangle
    // sharing a vertex sees the same integer position, and the edge
    // functions below are then exact.
    let n = buffer.side;
    let scale = n as f64;
    let snap = |x: f64| (x * scale * SUBPIXEL as f64).round() as i64;
    let points: Vec<[i64; 2]> = view
        .screen
        .iter()
        .map(|p| [snap(p[0]), snap(p[1])])
        .collect();
    for f in &view.faces {
        let [i0, i1, i2] = f.map(|i| i as usize);
        let (mut p1, mut p2) = (points[i1], points[i2]);
        let p0 = points[i0];
        let (z0, mut z1, mut z2) = (view.screen[i0][2], view.screen[i1][2], view.screen[i2][2]);
        let mut area = cross2(p0, p1, p2);
        if area == 0 {
            // Edge-on or degenerate: covers no sample.
            continue;
        }
        if area < 0 {
            // Either winding: the same (clockwise on screen) orientation for
            // every triangle lets one inside test and one tie rule serve all.
            std::mem::swap(&mut p1, &mut p2);
            std::mem::swap(&mut z1, &mut z2);
            area = -area;
        }
        let intensity = face_intensity(view, f) as f32;
        fill_triangle(buffer, [p0, p1, p2], [z0, z1, z2], area, intensity);
    }
}

/// Flat Lambert shading of one face, two-sided.
pub(crate) fn face_intensity(view: &View, f: &[u32; 3]) -> f64 {
    let [a, b, c] = f.map(|i| view.camera[i as usize]);
    let normal = cross(sub(b, a), sub(c, a));
    let len = norm(normal);
    let cos = if len > 0.0 && len.is_finite() {
        dot(normal, view.light).abs() / len
    } else {
        // A sliver whose 3D normal vanished in rounding but whose snapped
        // projection did not: shade it as if it faced the camera.
        view.light[2].abs()
    };
    AMBIENT + DIFFUSE * cos.min(1.0)
}

/// Fills one triangle, clockwise on screen (`area` = twice its area in
/// squared sub-sample units, > 0), testing the centre of each sample in its
/// bounding box against the three edge functions.
pub(crate) fn fill_triangle(
    buffer: &mut Samples,
    p: [[i64; 2]; 3],
    z: [f64; 3],
    area: i64,
    intensity: f32,
) {
    let n = buffer.side as i64;
    let half = SUBPIXEL / 2;
    // Samples whose centres (i·S + S/2) fall within the bounding box.
    let lo_x = p.iter().map(|q| q[0]).min().unwrap_or(0);
    let hi_x = p.iter().map(|q| q[0]).max().unwrap_or(0);
    let lo_y = p.iter().map(|q| q[1]).min().unwrap_or(0);
    let hi_y = p.iter().map(|q| q[1]).max().unwrap_or(0);
    let first = |lo: i64| (lo - half + SUBPIXEL - 1).div_euclid(SUBPIXEL).max(0);
    let last = |hi: i64| (hi - half).div_euclid(SUBPIXEL).min(n - 1);
    let (x0, x1, y0, y1) = (first(lo_x), last(hi_x), first(lo_y), last(hi_y));
    if x0 > x1 || y0 > y1 {
        return;
    }

    // Edge k runs from p[k+1] to p[k+2] (the edge opposite corner k);
    // w_k(q) = cross(p[k+2] − p[k+1], q − p[k+1]) = a_k·qx + b_k·qy + c_k is
    // positive inside and sums to `area`, so w_k/area are barycentrics.
    let mut ea = [0i64; 3];
    let mut eb = [0i64; 3];
    let mut ec = [0i64; 3];
    let mut bias = [0i64; 3];
    for k in 0..3 {
        let (s, e) = (p[(k + 1) % 3], p[(k + 2) % 3]);
        let (dx, dy) = (e[0] - s[0], e[1] - s[1]);
        ea[k] = -dy;
        eb[k] = dx;
        ec[k] = dy * s[0] - dx * s[1];
        // Top-left rule: a sample exactly on an edge is inside only if the
        // edge is a top edge (horizontal, going right in this winding) or a
        // left edge (going up). Of two triangles sharing an edge, which
        // run it in opposite directions, exactly one takes the sample: no
        // gaps, no double hits.
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        bias[k] = if top_left { 0 } else { -1 };
    }

    // Depth as a plane over the screen: z(q) = Σ w_k(q)·z_k / area.
    let inv = 1.0 / area as f64;
    let za = (ea[0] as f64 * z[0] + ea[1] as f64 * z[1] + ea[2] as f64 * z[2]) * inv;
    let zb = (eb[0] as f64 * z[0] + eb[1] as f64 * z[1] + eb[2] as f64 * z[2]) * inv;
    let zc = (ec[0] as f64 * z[0] + ec[1] as f64 * z[1] + ec[2] as f64 * z[2]) * inv;

    let qx0 = x0 * SUBPIXEL + half;
    for y in y0..=y1 {
        let qy = y * SUBPIXEL + half;
        let mut w: [i64; 3] = std::array::from_fn(|k| ea[k] * qx0 + eb[k] * qy + ec[k] + bias[k]);
        let step: [i64; 3] = std::array::from_fn(|k| ea[k] * SUBPIXEL);
        let row = (y * n) as usize;
        let mut qx = qx0;
        for x in x0..=x1 {
            // Inside iff all three biased edge values are ≥ 0: one sign test.
            if (w[0] | w[1] | w[2]) >= 0 {
                let depth = (za * qx as f64 + zb * qy as f64 + zc) as f32;
                let at = row + x as usize;
                // Strictly nearer wins: ties keep the earlier face, which is
                // deterministic in the face order.
                if depth > buffer.depth[at] {
                    buffer.depth[at] = depth;
                    buffer.shade[at] = intensity;
                }
            }
            for k in 0..3 {
                w[k] += step[k];
            }
            qx += SUBPIXEL;
        }
    }
}

/// Box-filters the samples down to `side`² RGBA pixels: the average of the
/// `ss`² samples of each pixel, in premultiplied alpha (so a half-covered
/// pixel over a transparent background is the surface colour at half
/// alpha, not a darkened one).
pub(crate) fn resolve(
    buffer: &Samples,
    side: usize,
    ss: usize,
    background: [u8; 4],
    color: [u8; 3],
) -> Vec<u8> {
    let n = buffer.side;
    let per_pixel = (ss * ss) as f64;
    let bg = background;
    let bg_alpha = bg[3] as f64 / 255.0;
    let color = color.map(|c| c as f64);
    let mut out = vec![0u8; side * side * 4];
    for py in 0..side {
        for px in 0..side {
            let mut covered = 0usize;
            let mut light = 0.0f64;
            for sy in 0..ss {
                let row = (py * ss + sy) * n + px * ss;
                for sx in 0..ss {
                    let at = row + sx;
                    if buffer.depth[at] > f32::NEG_INFINITY {
                        covered += 1;
                        light += buffer.shade[at] as f64;
                    }
                }
            }
            let pixel = &mut out[(py * side + px) * 4..][..4];
            if covered == 0 {
                // Exactly the background, not a rounded recomputation of it.
                pixel.copy_from_slice(&bg);
                continue;
            }
            let empty = per_pixel - covered as f64;
            let alpha = (covered as f64 + empty * bg_alpha) / per_pixel;
            for k in 0..3 {
                let premultiplied =
                    (color[k] * light + empty * bg[k] as f64 * bg_alpha) / per_pixel;
                pixel[k] = (premultiplied / alpha).round().clamp(0.0, 255.0) as u8;
            }
            pixel[3] = (alpha * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// Twice the signed area of the screen triangle (positive: clockwise on
/// screen, since y points down).
pub(crate) fn cross2(a: [i64; 2], b: [i64; 2], c: [i64; 2]) -> i64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}
