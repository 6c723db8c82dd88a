//! The canonical view of a mesh: normalized, in its principal frame,
//! projected orthographically and fitted into the image.

use heatseek_mesh::vector::{dot, normalize, sub};

use crate::frame::principal_frame;

/// Fraction of the image side that the larger side of the model's projected
/// bounding box takes (the rest is an even margin around it).
pub const FILL: f64 = 0.9;

/// Direction towards the light in camera coordinates (x right, y up, z
/// towards the viewer), before normalization: from the upper left, in front.
pub(crate) const LIGHT: [f64; 3] = [-1.0, 1.0, 1.5];

/// The mesh in camera space: what [`draw`] needs.
pub(crate) struct View {
    /// #F' by 3 faces kept (all indices in range, all corners finite).
    pub(crate) faces: Vec<[u32; 3]>,
    /// #V by 3 positions in screen space: x to the right and y downwards as
    /// fractions of the image side (the model fitted into [0, 1]², margin
    /// included), z towards the viewer (normalized model units). Only the
    /// entries of vertices used by `faces` are meaningful.
    pub(crate) screen: Vec<[f64; 3]>,
    /// #V by 3 positions in the camera frame (x right, y up, z towards the
    /// viewer; normalized model units) for the face normals.
    pub(crate) camera: Vec<[f64; 3]>,
    /// Unit direction towards the light, camera frame.
    pub(crate) light: [f64; 3],
}

impl View {
    /// The canonical view, or `None` where nothing can be drawn (no valid
    /// face, zero total area, all vertices at one point).
    pub(crate) fn new(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Option<View> {
        let finite = |i: u32| {
            vertices
                .get(i as usize)
                .is_some_and(|p| p.iter().all(|c| c.is_finite()))
        };
        let faces: Vec<[u32; 3]> = faces
            .iter()
            .copied()
            .filter(|f| f.iter().all(|&i| finite(i)))
            .collect();
        if faces.is_empty() {
            return None;
        }
        let mut used = vec![false; vertices.len()];
        for f in &faces {
            for &i in f {
                used[i as usize] = true;
            }
        }

        // Normalize into [-0.5, 0.5]³ before any moment: squares and cubes of
        // raw coordinates (1e200, say) would overflow, and a far-away model
        // would lose its digits to the offset. Halving first keeps
        // `hi - lo` from overflowing as well.
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for (p, _) in vertices.iter().zip(&used).filter(|(_, &u)| u) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let mid: [f64; 3] = std::array::from_fn(|k| lo[k] / 2.0 + hi[k] / 2.0);
        let half = (0..3)
            .map(|k| hi[k] / 2.0 - lo[k] / 2.0)
            .fold(0.0, f64::max);
        if half <= 0.0 || half.is_nan() {
            return None;
        }
        let unit: Vec<[f64; 3]> = vertices
            .iter()
            .zip(&used)
            .map(|(p, &u)| {
                if u {
                    std::array::from_fn(|k| (p[k] / 2.0 - mid[k] / 2.0) / half)
                } else {
                    [0.0; 3]
                }
            })
            .collect();

        let frame = principal_frame(&unit, &faces, &used)?;
        let centre = frame.centre;
        let axes = frame.axes;

        // Camera frame: x = first axis, y = second, z = third (towards the
        // viewer; the frame is right-handed, so this is the usual camera).
        let camera: Vec<[f64; 3]> = unit
            .iter()
            .zip(&used)
            .map(|(p, &u)| {
                if u {
                    let d = sub(*p, centre);
                    [dot(d, axes[0]), dot(d, axes[1]), dot(d, axes[2])]
                } else {
                    [0.0; 3]
                }
            })
            .collect();

        let light = normalize(LIGHT);
        let mut view = View {
            faces,
            screen: Vec::new(),
            camera,
            light,
        };
        view.fit(&used)?;
        Some(view)
    }

    /// Fits the projected bounding box into the unit square: fills `screen`.
    /// `None` where the projection has no extent.
    pub(crate) fn fit(&mut self, used: &[bool]) -> Option<()> {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for (p, _) in self.camera.iter().zip(used).filter(|(_, &u)| u) {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
        if extent <= 0.0 || !extent.is_finite() {
            return None;
        }
        let scale = FILL / extent;
        let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
        self.screen = self
            .camera
            .iter()
            .map(|p| {
                [
                    0.5 + (p[0] - cx) * scale,
                    // Image rows grow downwards, the camera's y upwards.
                    0.5 - (p[1] - cy) * scale,
                    p[2],
                ]
            })
            .collect();
        Some(())
    }
}
