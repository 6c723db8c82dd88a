//! Depth images of a mesh seen along the six directions of its principal
//! frame (±first, ±second, ±third axis), all in one bounding cube: the input
//! of view-based descriptors (the depth-buffer descriptor of Vranić, 2004).
//!
//! The frame is the thumbnails' ([`crate::thumbnail`]): area-weighted
//! principal axes, signs fixed by the third moments, right-handed. The cube
//! is centred at the surface's centroid, its half side the largest distance
//! of a vertex from the centroid along any axis, so that every image shares
//! one scale and the model fills the cube in its longest direction.

use crate::raster::{draw, Samples};
use crate::view::View;

/// Largest image side of [`depth_views`] (a larger one is a mistake that
/// should not allocate gigabytes).
pub const MAX_DEPTH_SIDE: usize = 1024;

/// Six depth images of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthViews {
    /// Side of each square image in pixels.
    pub side: usize,
    /// `side`² nearness values per view, rows from the top: 1 at the cube's
    /// face towards the camera, 0 at the opposite face and where no surface
    /// is seen. Views in the order +x, −x, +y, −y, +z, −z of the frame (x
    /// the axis of largest variance); each pair looks at the model from
    /// opposite sides.
    pub images: [Vec<f32>; 6],
}

/// Renders the six depth images (see the module).
///
/// - `vertices`  #V by 3 vertex positions
/// - `faces`     #F by 3 indices into `vertices`; faces with an index out of
///   range or a non-finite corner are skipped
/// - `side`      image side in pixels, clamped to `1..=`[`MAX_DEPTH_SIDE`]
///
/// Returns `None` where nothing can be drawn (no valid face, zero area, all
/// vertices at one point). One sample per pixel, at its centre.
pub fn depth_views(vertices: &[[f64; 3]], faces: &[[u32; 3]], side: usize) -> Option<DepthViews> {
    let side = side.clamp(1, MAX_DEPTH_SIDE);
    let mut view = View::new(vertices, faces)?;
    let mut used = vec![false; view.camera.len()];
    for f in &view.faces {
        for &i in f {
            used[i as usize] = true;
        }
    }
    let half = view
        .camera
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .flat_map(|(p, _)| p.iter().map(|c| c.abs()))
        .fold(0.0f64, f64::max);
    if half <= 0.0 || !half.is_finite() {
        return None;
    }
    // A little margin, so that the extreme vertices fall inside the image.
    let half = half * 1.02;
    // (towards the viewer, up); right = up × towards.
    const DIRECTIONS: [([f64; 3], [f64; 3]); 6] = [
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, -1.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
        ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0]),
    ];
    // (the shading reads `view.camera`: the screen positions are made from a copy)
    let camera = view.camera.clone();
    let images = DIRECTIONS.map(|(back, up)| {
        let right = heatseek_mesh::vector::cross(up, back);
        let d = |p: &[f64; 3], a: [f64; 3]| p[0] * a[0] + p[1] * a[1] + p[2] * a[2];
        view.screen = camera
            .iter()
            .map(|p| {
                [
                    0.5 + d(p, right) / (2.0 * half),
                    0.5 - d(p, up) / (2.0 * half),
                    d(p, back),
                ]
            })
            .collect();
        let mut buffer = Samples::new(side);
        draw(&view, &mut buffer);
        buffer
            .depth
            .iter()
            .map(|&z| {
                if z.is_finite() {
                    ((z as f64 + half) / (2.0 * half)).clamp(0.0, 1.0) as f32
                } else {
                    0.0
                }
            })
            .collect()
    });
    Some(DepthViews { side, images })
}

#[cfg(test)]
mod tests {
    use super::*;
    use heatseek_mesh::shapes::{ellipsoid, rotation, transformed};

    #[test]
    fn an_ellipsoid_seen_along_its_axes_shows_ellipses_of_its_semi_axes() {
        let m = ellipsoid(3.0, 2.0, 1.0, 5);
        let views = depth_views(&m.vertices, &m.faces, 64).unwrap();
        // Seen along +z (the third axis) the outline is an ellipse of
        // semi-axes 3 and 2 in a cube of half side 3·1.02: its area is
        // π·3·2/(2·3.06)² of the image.
        let covered = |img: &[f32]| img.iter().filter(|&&z| z > 0.0).count() as f64 / 4096.0;
        let expected = std::f64::consts::PI * 6.0 / (6.12 * 6.12);
        assert!((covered(&views.images[4]) - expected).abs() < 0.02);
        // Seen along +x: semi-axes 2 and 1.
        let expected = std::f64::consts::PI * 2.0 / (6.12 * 6.12);
        assert!((covered(&views.images[0]) - expected).abs() < 0.02);
        // The centre pixel along +z is the nearest point: nearness
        // (1 + 3.06)/6.12.
        let centre = views.images[4][32 * 64 + 32];
        assert!((centre as f64 - 4.06 / 6.12).abs() < 0.01, "{centre}");
        // Opposite views of a symmetric model are mirror images.
        let a: f32 = views.images[4].iter().sum();
        let b: f32 = views.images[5].iter().sum();
        assert!((a - b).abs() < 0.01 * a);
    }

    #[test]
    fn a_rigid_motion_and_scale_give_the_same_images() {
        let m = ellipsoid(3.0, 2.0, 1.0, 4);
        let moved = transformed(&m, rotation([0.3, -1.2, 0.7], 1.1), 5.0, [4.0, -2.0, 9.0]);
        let a = depth_views(&m.vertices, &m.faces, 32).unwrap();
        let b = depth_views(&moved.vertices, &moved.faces, 32).unwrap();
        for (x, y) in a.images.iter().zip(&b.images) {
            let differ = x
                .iter()
                .zip(y)
                .filter(|(p, q)| (*p - *q).abs() > 0.02)
                .count();
            // (pixels on the outline may flip)
            assert!(differ < 40, "{differ}");
        }
    }

    #[test]
    fn nothing_to_draw_is_none() {
        assert!(depth_views(&[[0.0; 3]; 3], &[[0, 1, 2]], 16).is_none());
        assert!(depth_views(&[], &[], 16).is_none());
    }
}
