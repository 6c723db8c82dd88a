//! The view's frame: the surface's principal axes (from the mesh crate's
//! area moments), their signs fixed by the third moment along each axis,
//! then by which side reaches farther, then by a fixed rule, kept
//! right-handed.

use heatseek_mesh::frame::{area_moments, symmetric_eigen3};
use heatseek_mesh::vector::{cross, dot, normalize, sub};

/// Centroid and principal axes of a surface.
pub(crate) struct Frame {
    pub(crate) centre: [f64; 3],
    /// Unit axes by decreasing variance, signs fixed, right-handed.
    pub(crate) axes: [[f64; 3]; 3],
}

/// The area-weighted principal frame of the triangles `faces` over
/// `points` (#V by 3, only entries flagged in `used` are read); `None` where
/// the total area is zero (nothing would be drawn anyway).
///
/// Moments are exact integrals over each triangle (not vertex sums), so the
/// frame does not depend on how finely or evenly the surface is meshed.
pub(crate) fn principal_frame(
    points: &[[f64; 3]],
    faces: &[[u32; 3]],
    used: &[bool],
) -> Option<Frame> {
    let corners = |f: &[u32; 3]| f.map(|i| points[i as usize]);
    // Centroid and second moment of the surface (the mesh crate's, the
    // same as the canonical pose's).
    let moments = area_moments(points, faces)?;
    if !moments.area.is_finite() {
        return None;
    }
    let (areas, total, centre) = (&moments.areas, moments.area, moments.centre);
    // Axes by decreasing variance (the solver's order among equal ones).
    let (values, vectors) = symmetric_eigen3(moments.second);
    let mut axes: [[f64; 3]; 3] = vectors.map(normalize);
    let variances = values.map(|v| (v / total).max(0.0));

    // Third moment along each axis. For u linear over a triangle with corner
    // values u₀, u₁, u₂, ∫ u³ dA = A/10 · h₃(u₀, u₁, u₂), h₃ the sum of all
    // ten monomials of degree 3.
    let mut third = [0.0; 3];
    for (f, &w) in faces.iter().zip(areas) {
        let d = corners(f).map(|p| sub(p, centre));
        for k in 0..3 {
            let [u0, u1, u2] = d.map(|p| dot(p, axes[k]));
            let h3 = u0 * u0 * u0
                + u1 * u1 * u1
                + u2 * u2 * u2
                + u0 * u0 * (u1 + u2)
                + u1 * u1 * (u0 + u2)
                + u2 * u2 * (u0 + u1)
                + u0 * u1 * u2;
            third[k] += w / 10.0 * h3;
        }
    }
    let third = third.map(|m| m / total);

    // Farthest reach on either side of the centroid along each axis.
    let mut reach_lo = [0.0f64; 3];
    let mut reach_hi = [0.0f64; 3];
    for (p, _) in points.iter().zip(used).filter(|(_, &u)| u) {
        let d = sub(*p, centre);
        for k in 0..3 {
            let u = dot(d, axes[k]);
            reach_lo[k] = reach_lo[k].min(u);
            reach_hi[k] = reach_hi[k].max(u);
        }
    }

    let largest = variances[0];
    let confidence: [Confidence; 3] = std::array::from_fn(|k| {
        sign_evidence(
            third[k],
            variances[k],
            largest,
            reach_lo[k],
            reach_hi[k],
            axes[k],
        )
    });
    for k in 0..3 {
        if confidence[k].flip {
            axes[k] = axes[k].map(|c| -c);
        }
    }

    // The three signs were chosen independently; if they make a mirrored
    // frame, give up the least certain one. Where all signs come from
    // moments this never triggers for a rotated copy of the model (moments
    // rotate with it), so the chosen view is the same.
    if dot(cross(axes[0], axes[1]), axes[2]) < 0.0 {
        let mut weakest = 2;
        for k in (0..2).rev() {
            if confidence[k].rank() < confidence[weakest].rank() {
                weakest = k;
            }
        }
        axes[weakest] = axes[weakest].map(|c| -c);
    }
    Some(Frame { centre, axes })
}

/// How an axis's sign was decided.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Confidence {
    /// Whether the solver's axis is to be negated.
    flip: bool,
    /// 2: by the third moment, 1: by the reach, 0: by the fixed rule.
    level: u8,
    /// Strength of the evidence at that level (dimensionless).
    strength: f64,
}

impl Confidence {
    pub(crate) fn rank(&self) -> (u8, f64) {
        (self.level, self.strength)
    }
}

/// Decides the sign of one principal axis. The positive side is the side of
/// the longer tail: positive third moment (skewness); where the surface is
/// symmetric along the axis (skewness zero up to rounding), the side that
/// reaches farther from the centroid; where that is even too, the fixed rule
/// "the largest component of the axis is positive" (not rotation invariant,
/// but then the model is near-symmetric along that axis and both signs give
/// nearly the same picture).
pub(crate) fn sign_evidence(
    third: f64,
    variance: f64,
    largest: f64,
    reach_lo: f64,
    reach_hi: f64,
    axis: [f64; 3],
) -> Confidence {
    // Rounding leaves relative noise around 1e-14 in a symmetric model's
    // moments; well above that, the evidence is real.
    const THRESHOLD: f64 = 1e-8;
    if variance > 1e-12 * largest {
        let skew = third / variance.powf(1.5);
        if skew.abs() > THRESHOLD {
            return Confidence {
                flip: skew < 0.0,
                level: 2,
                strength: skew.abs(),
            };
        }
    }
    let span = reach_hi - reach_lo;
    if span > 0.0 {
        let lean = (reach_hi + reach_lo) / span;
        if lean.abs() > THRESHOLD {
            return Confidence {
                flip: lean < 0.0,
                level: 1,
                strength: lean.abs(),
            };
        }
    }
    let mut big = 0;
    for k in 1..3 {
        if axis[k].abs() > axis[big].abs() {
            big = k;
        }
    }
    Confidence {
        flip: axis[big] < 0.0,
        level: 0,
        strength: 0.0,
    }
}
