//! The depth-buffer descriptor (Vranić 2004, "3D model retrieval", ch. 4):
//! the model in its principal frame, six depth images along the frame's
//! axes ([`heatseek_render::depth_views`]), and of each image the
//! magnitudes of its low-frequency 2D Fourier coefficients, compared by L1.
//!
//! The frame gives invariance to rotation, translation and scale; Fourier
//! magnitudes are unchanged by a circular shift of the image, which absorbs
//! small errors of the centring. The frame's axes are signed by third
//! moments and the frame is kept right-handed, so a mirror image of a model
//! is seen mirrored: with `mirror_invariant` the coefficient pair (u, v),
//! (u, −v), which a mirror of the image swaps, enters as its sum, and each
//! pair of opposite views (which a mirror of the model along that axis
//! swaps) as the sum and the absolute difference of the two images'
//! features, so that a mirrored model gives the same descriptor.

use heatseek_render::depth_views;

use crate::ExtrinsicError;

/// Parameters of [`depth_buffer_descriptor`].
#[derive(Debug, Clone, PartialEq)]
pub struct DepthBufferParams {
    /// Side of each depth image in pixels.
    pub side: usize,
    /// Coefficients (u, v) with |u| + |v| ≤ `order` are kept (Vranić: 8,
    /// 73 a view).
    pub order: usize,
    /// See the module.
    pub mirror_invariant: bool,
}

impl Default for DepthBufferParams {
    fn default() -> Self {
        DepthBufferParams {
            side: 64,
            order: 8,
            mirror_invariant: true,
        }
    }
}

/// The depth-buffer descriptor of a mesh.
///
/// - `vertices`  #V by 3
/// - `faces`     #F by 3
///
/// Returns 6·73 values (`order` 8, plain) or 6·45 (mirror invariant), the
/// coefficient magnitudes divided by the pixel count.
pub fn depth_buffer_descriptor(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    params: &DepthBufferParams,
) -> Result<Vec<f32>, ExtrinsicError> {
    let views = depth_views(vertices, faces, params.side).ok_or(ExtrinsicError::NoSurface)?;
    let k = params.order.min(views.side / 2);
    let features: Vec<Vec<f32>> = views
        .images
        .iter()
        .map(|img| image_feature(img, views.side, k, params.mirror_invariant))
        .collect();
    let mut out = Vec::new();
    if params.mirror_invariant {
        for pair in features.chunks(2) {
            out.extend(pair[0].iter().zip(&pair[1]).map(|(a, b)| a + b));
            out.extend(pair[0].iter().zip(&pair[1]).map(|(a, b)| (a - b).abs()));
        }
    } else {
        for f in features {
            out.extend(f);
        }
    }
    Ok(out)
}

/// |F(u, v)| / n² of the `n`×`n` image over the half plane of |u| + |v| ≤ k
/// (the other half is the conjugate), or the mirror-symmetric sums over
/// u, v ≥ 0 (see the module).
fn image_feature(img: &[f32], n: usize, k: usize, mirror_invariant: bool) -> Vec<f32> {
    let tau = std::f64::consts::TAU;
    let (cos, sin): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|i| {
            let a = tau * i as f64 / n as f64;
            (a.cos(), a.sin())
        })
        .unzip();
    // Row transforms G(u, y) = Σ_x f(x, y) e^{−2πiux/n}, u = 0..=k.
    let mut g = vec![(0.0f64, 0.0f64); (k + 1) * n];
    for y in 0..n {
        let row = &img[y * n..(y + 1) * n];
        for u in 0..=k {
            let (mut re, mut im) = (0.0, 0.0);
            for (x, &f) in row.iter().enumerate() {
                if f != 0.0 {
                    let at = (u * x) % n;
                    re += f as f64 * cos[at];
                    im -= f as f64 * sin[at];
                }
            }
            g[u * n + y] = (re, im);
        }
    }
    let scale = 1.0 / (n * n) as f64;
    let coefficient = |u: usize, v: i64| {
        let (mut re, mut im) = (0.0, 0.0);
        for y in 0..n {
            let at = ((v.rem_euclid(n as i64) as usize) * y) % n;
            let (gr, gi) = g[u * n + y];
            // (gr + i·gi)(cos − i·sin)
            re += gr * cos[at] + gi * sin[at];
            im += gi * cos[at] - gr * sin[at];
        }
        ((re * re + im * im).sqrt() * scale) as f32
    };
    let mut out = Vec::new();
    for u in 0..=k {
        for v in 0..=(k - u) as i64 {
            if mirror_invariant {
                out.push(coefficient(u, v) + coefficient(u, -v));
            } else {
                out.push(coefficient(u, v));
                if u > 0 && v > 0 {
                    out.push(coefficient(u, -v));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use heatseek_mesh::shapes::{capsule, ellipsoid, rotation, torus, transformed};
    use heatseek_mesh::Mesh;

    fn l1(a: &[f32], b: &[f32]) -> f32 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
    }

    fn mirrored(m: &Mesh) -> Mesh {
        Mesh {
            vertices: m.vertices.iter().map(|p| [-p[0], p[1], p[2]]).collect(),
            faces: m.faces.iter().map(|f| [f[0], f[2], f[1]]).collect(),
        }
    }

    #[test]
    fn lengths_follow_the_order() {
        let m = ellipsoid(3.0, 2.0, 1.0, 3);
        let plain = DepthBufferParams {
            mirror_invariant: false,
            ..Default::default()
        };
        assert_eq!(
            depth_buffer_descriptor(&m.vertices, &m.faces, &plain)
                .unwrap()
                .len(),
            6 * 73
        );
        let d = depth_buffer_descriptor(&m.vertices, &m.faces, &Default::default()).unwrap();
        assert_eq!(d.len(), 6 * 45);
    }

    #[test]
    fn a_moved_scaled_mirrored_copy_is_nearer_than_another_shape() {
        let p = DepthBufferParams::default();
        // An asymmetric model: a capsule with a torus off to one side.
        let mut m = capsule(0.5, 3.0, 3);
        let t = transformed(
            &torus(0.8, 0.25, 24, 12),
            rotation([1.0, 0.0, 0.0], 0.4),
            1.0,
            [0.3, 0.9, 1.1],
        );
        let base = m.vertices.len() as u32;
        m.vertices.extend(t.vertices);
        m.faces.extend(t.faces.iter().map(|f| f.map(|i| i + base)));
        let copy = transformed(
            &mirrored(&m),
            rotation([0.2, 1.0, -0.4], 2.1),
            7.0,
            [5.0, 1.0, -3.0],
        );
        let other = ellipsoid(2.0, 1.5, 1.0, 3);
        let a = depth_buffer_descriptor(&m.vertices, &m.faces, &p).unwrap();
        let b = depth_buffer_descriptor(&copy.vertices, &copy.faces, &p).unwrap();
        let c = depth_buffer_descriptor(&other.vertices, &other.faces, &p).unwrap();
        assert!(
            l1(&a, &b) < 0.2 * l1(&a, &c),
            "{} {}",
            l1(&a, &b),
            l1(&a, &c)
        );
    }
}
