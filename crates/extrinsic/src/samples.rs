//! Points spread over a surface in proportion to area: what D2 and the
//! spherical harmonic descriptor integrate over.

use heatseek_mesh::vector::{sub, triangle_area};

/// Points on the triangles `faces` over `vertices` (#V by 3; faces with an
/// index out of range or a non-finite corner are skipped), about `count` of
/// them, each with the area it stands for (their weights sum to the total
/// area). Each triangle gets points in proportion to its area, at fixed
/// positions of a low-discrepancy pattern inside it (no random numbers: the
/// same mesh gives the same points); the fractions of points left over by
/// small triangles carry on to the next, so a coarse and a fine mesh of one
/// surface spread their points alike.
///
/// Returns (points, weights), or `None` where the total area is not
/// positive.
pub(crate) fn surface_samples(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    count: usize,
) -> Option<(Vec<[f64; 3]>, Vec<f64>)> {
    let corner = |i: u32| {
        vertices
            .get(i as usize)
            .filter(|p| p.iter().all(|c| c.is_finite()))
            .copied()
    };
    let triangles: Vec<([[f64; 3]; 3], f64)> = faces
        .iter()
        .filter_map(|f| {
            let [a, b, c] = [corner(f[0])?, corner(f[1])?, corner(f[2])?];
            let w = triangle_area(a, b, c);
            (w > 0.0 && w.is_finite()).then_some(([a, b, c], w))
        })
        .collect();
    let total: f64 = triangles.iter().map(|t| t.1).sum();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let density = count as f64 / total;
    let mut points = Vec::with_capacity(count + triangles.len());
    let mut weights = Vec::with_capacity(count + triangles.len());
    // Carried fractions of points, so that many tiny triangles together get
    // their share instead of one point each.
    let mut carry = 0.0;
    for ([a, b, c], w) in triangles {
        let want = w * density + carry;
        let n = want.floor() as usize;
        carry = want - n as f64;
        if n == 0 {
            continue;
        }
        let (u, v) = (sub(b, a), sub(c, a));
        for j in 0..n {
            // The R2 sequence (plastic-number Kronecker), folded into the
            // triangle.
            let (mut s, mut t) = (
                (0.5 + 0.754_877_666_246_692_7 * (j + 1) as f64).fract(),
                (0.5 + 0.569_840_290_998_053_3 * (j + 1) as f64).fract(),
            );
            if s + t > 1.0 {
                (s, t) = (1.0 - s, 1.0 - t);
            }
            points.push(std::array::from_fn(|k| a[k] + s * u[k] + t * v[k]));
            weights.push(w / n as f64);
        }
    }
    if points.is_empty() {
        return None;
    }
    // Renormalize: the carry may leave a last fraction unspent.
    let sum: f64 = weights.iter().sum();
    for w in &mut weights {
        *w *= total / sum;
    }
    Some((points, weights))
}

/// The weighted centroid of `points`.
pub(crate) fn centroid(points: &[[f64; 3]], weights: &[f64]) -> [f64; 3] {
    let total: f64 = weights.iter().sum();
    let mut c = [0.0; 3];
    for (p, &w) in points.iter().zip(weights) {
        for k in 0..3 {
            c[k] += w * p[k];
        }
    }
    c.map(|x| x / total)
}
