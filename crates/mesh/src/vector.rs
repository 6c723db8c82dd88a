//! Small vector arithmetic on `[f64; 3]`: what every geometric routine of
//! heatseek uses, in one place.

pub type Vec3 = [f64; 3];

pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(u: Vec3, v: Vec3) -> Vec3 {
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

pub fn norm(u: Vec3) -> f64 {
    (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt()
}

/// `a / |a|`, or `a` itself when it is zero.
pub fn normalize(a: Vec3) -> Vec3 {
    let n = norm(a);
    if n > 0.0 {
        a.map(|c| c / n)
    } else {
        a
    }
}

/// Squared distance.
pub fn dist2(a: Vec3, b: Vec3) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum()
}

/// The determinant of the matrix of rows `m`.
pub fn det3(m: [Vec3; 3]) -> f64 {
    dot(m[0], cross(m[1], m[2]))
}

/// Area of the triangle with corners `a`, `b`, `c` (half the cross product norm).
pub fn triangle_area(a: Vec3, b: Vec3, c: Vec3) -> f64 {
    0.5 * norm(cross(sub(b, a), sub(c, a)))
}

/// A triangle is degenerate when twice its area is below this fraction of
/// its longest squared edge: its cotangents are then rounding noise
/// (|cot| ~ 1/eps), so the Laplacian gives it no weight and no area
/// (`heatseek_spectral::geometry`), and the working resolution drops it.
pub const DEGENERATE_REL: f64 = 1e-14;

/// Whether triangle (a, b, c) has no area up to rounding (see
/// [`DEGENERATE_REL`]; non-finite coordinates count as degenerate).
pub fn is_degenerate(a: Vec3, b: Vec3, c: Vec3) -> bool {
    let e1 = sub(a, c);
    let e2 = sub(b, a);
    let e0 = sub(c, b);
    let dbl = norm(cross(e1, e2));
    let lmax = dot(e0, e0).max(dot(e1, e1)).max(dot(e2, e2));
    // (a NaN anywhere makes the comparison false: degenerate)
    let has_area = dbl > DEGENERATE_REL * lmax;
    !has_area || !dbl.is_finite()
}

/// The smallest box holding `vertices` (#V by 3): (lower, upper) corners;
/// `None` when there are none.
pub fn bounding_box(vertices: &[Vec3]) -> Option<(Vec3, Vec3)> {
    let first = *vertices.first()?;
    let mut lo = first;
    let mut hi = first;
    for v in vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    Some((lo, hi))
}

/// The length of the bounding box's diagonal (0 without vertices).
pub fn diagonal(vertices: &[Vec3]) -> f64 {
    bounding_box(vertices).map_or(0.0, |(lo, hi)| {
        (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt()
    })
}
