//! Per-triangle quantities shared by the stiffness and mass assembly:
//! corner cotangents, squared edge lengths and area.
//!
//! Two sources: extrinsic vertex positions (the default; formulas follow the
//! reference implementation exactly so that L agrees to rounding), or
//! intrinsic edge lengths (after intrinsic Delaunay flips).

use heatseek_mesh::vector::{cross, dot, sub};

/// Geometry of one triangle. Corner `c` is opposite edge `c`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TriangleGeometry {
    /// cotangent of the angle at each corner (clamped, 0 for degenerate faces)
    pub cot: [f64; 3],
    /// squared length of the edge opposite each corner
    pub l2: [f64; 3],
    /// triangle area (0 for degenerate faces)
    pub area: f64,
}

/// Counters of the numerical repairs made while computing triangle geometry.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClampCounts {
    /// faces whose area is zero (or below rounding level): they add nothing
    /// to L, like the reference, and their zero area to M
    pub degenerate_faces: usize,
    /// corner cotangents whose magnitude exceeded the clamp bound (their
    /// triangle's three cotangents were scaled down together)
    pub clamped_cotangents: usize,
}

// A face is degenerate when twice its area is below DEGENERATE_REL of its
// longest squared edge: then the cotangents are pure rounding noise
// (|cot| ~ 1/eps) and would make L numerically meaningless. The working
// resolution drops such faces by the same rule.
use heatseek_mesh::vector::DEGENERATE_REL;

/// Limits |cot| to `cot_max` by scaling all three cotangents of the
/// triangle by the same factor. Clamping each corner on its own would break
/// the identity cot a·cot b + cot b·cot c + cot c·cot a = 1 that makes the
/// element's Dirichlet energy positive semidefinite (a needle with angles
/// 2e-8, 2e-8, π − 4e-8 then made L indefinite); a common positive factor
/// keeps the element PSD with the constants as its null space.
fn clamp_cots(cot: [f64; 3], cot_max: f64, counts: &mut ClampCounts) -> [f64; 3] {
    let big = cot.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if big > cot_max {
        counts.clamped_cotangents += cot.iter().filter(|c| c.abs() > cot_max).count();
        let s = cot_max / big;
        [cot[0] * s, cot[1] * s, cot[2] * s]
    } else {
        cot
    }
}

/// Geometry of triangle (p0, p1, p2) from positions.
///
/// Inputs: the three corner positions, `cot_max` the largest allowed |cot|.
/// Output: cotangents, squared edge lengths and area; `counts` is updated.
/// Mirrors `_cotangents` of the reference: e0 = p2 − p1, e1 = p0 − p2,
/// e2 = p1 − p0, cot_c = −(e_{c+1}·e_{c+2}) / |e1 × e2|.
pub fn triangle_from_positions(
    p: [[f64; 3]; 3],
    cot_max: f64,
    counts: &mut ClampCounts,
) -> TriangleGeometry {
    let e0 = sub(p[2], p[1]);
    let e1 = sub(p[0], p[2]);
    let e2 = sub(p[1], p[0]);
    let l2 = [dot(e0, e0), dot(e1, e1), dot(e2, e2)];
    let c = cross(e1, e2);
    let dbl = dot(c, c).sqrt();
    let lmax = l2[0].max(l2[1]).max(l2[2]);
    if !(dbl > DEGENERATE_REL * lmax) || !dbl.is_finite() {
        counts.degenerate_faces += 1;
        return TriangleGeometry {
            cot: [0.0; 3],
            l2,
            area: 0.0,
        };
    }
    let inv = 1.0 / dbl;
    let cot = clamp_cots(
        [-dot(e1, e2) * inv, -dot(e2, e0) * inv, -dot(e0, e1) * inv],
        cot_max,
        counts,
    );
    TriangleGeometry {
        cot,
        l2,
        area: 0.5 * dbl,
    }
}

/// Area of a triangle with edge lengths a, b, c by Kahan's stable Heron
/// formula (accurate for needle-shaped triangles). Returns 0 when the lengths
/// violate the triangle inequality by rounding.
pub fn heron_area(a: f64, b: f64, c: f64) -> f64 {
    // sort descending: a >= b >= c
    let mut s = [a, b, c];
    s.sort_by(|x, y| y.total_cmp(x));
    let [a, b, c] = s;
    let t = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c));
    if t > 0.0 {
        0.25 * t.sqrt()
    } else {
        0.0
    }
}

/// Geometry of a triangle from its edge lengths (`len[c]` opposite corner c).
///
/// cot_c = (l_{c+1}² + l_{c+2}² − l_c²) / (4 A) with A from [`heron_area`].
pub fn triangle_from_lengths(
    len: [f64; 3],
    cot_max: f64,
    counts: &mut ClampCounts,
) -> TriangleGeometry {
    let l2 = [len[0] * len[0], len[1] * len[1], len[2] * len[2]];
    let area = heron_area(len[0], len[1], len[2]);
    let lmax = l2[0].max(l2[1]).max(l2[2]);
    if !(2.0 * area > DEGENERATE_REL * lmax) || !area.is_finite() {
        counts.degenerate_faces += 1;
        return TriangleGeometry {
            cot: [0.0; 3],
            l2,
            area: 0.0,
        };
    }
    let inv = 1.0 / (4.0 * area);
    let mut cot = [0.0; 3];
    for (c, out) in cot.iter_mut().enumerate() {
        let a = (c + 1) % 3;
        let b = (c + 2) % 3;
        *out = (l2[a] + l2[b] - l2[c]) * inv;
    }
    let cot = clamp_cots(cot, cot_max, counts);
    TriangleGeometry { cot, l2, area }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_triangle() {
        let mut c = ClampCounts::default();
        let t = triangle_from_positions(
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            1e6,
            &mut c,
        );
        assert!((t.area - 0.5).abs() < 1e-15);
        assert!(t.cot[0].abs() < 1e-15); // right angle at corner 0
        assert!((t.cot[1] - 1.0).abs() < 1e-15);
        let s = triangle_from_lengths([2f64.sqrt(), 1.0, 1.0], 1e6, &mut c);
        for i in 0..3 {
            assert!((s.cot[i] - t.cot[i]).abs() < 1e-14);
        }
        assert_eq!(c, ClampCounts::default());
    }

    #[test]
    fn clamping_keeps_the_element_psd() {
        let mut c = ClampCounts::default();
        let t = triangle_from_positions(
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1e-8, 0.0]],
            1e6,
            &mut c,
        );
        assert_eq!(c.clamped_cotangents, 3);
        // energy of every edge-difference pattern d2 = d0 + d1 stays >= 0
        for (d0, d1) in [(1.0, 1.0), (1.0, -1.0), (1.0, 0.0), (0.3, 0.7)] {
            let d2: f64 = d0 + d1;
            let e = t.cot[0] * d0 * d0 + t.cot[1] * d1 * d1 + t.cot[2] * d2 * d2;
            assert!(
                e >= -1e-9 * t.cot.iter().map(|x| x.abs()).sum::<f64>(),
                "{e}"
            );
        }
    }

    #[test]
    fn degenerate_is_finite() {
        let mut c = ClampCounts::default();
        let t = triangle_from_positions(
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            1e6,
            &mut c,
        );
        assert_eq!(t.cot, [0.0; 3]);
        assert_eq!(c.degenerate_faces, 1);
    }
}
