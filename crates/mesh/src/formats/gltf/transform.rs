//! Node transforms: column-major 4×4 matrices (`m[col][row]`, as glTF
//! stores them), from a node's `matrix` or its translation, rotation and
//! scale (`T · R · S`).

use super::document::Node;

pub(super) type Mat4 = [[f64; 4]; 4];

pub(super) const IDENTITY: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// The node's local matrix; an error message if it is not finite.
pub(super) fn local_matrix(node: &Node) -> Result<Mat4, String> {
    let m = match node.matrix {
        Some(m) => {
            let mut out = [[0.0; 4]; 4];
            for (c, col) in out.iter_mut().enumerate() {
                col.copy_from_slice(&m[4 * c..4 * c + 4]);
            }
            out
        }
        None => instance_matrix(node.translation, node.rotation, node.scale),
    };
    if m.iter().flatten().all(|x| x.is_finite()) {
        Ok(m)
    } else {
        Err("the node's transform is not finite".into())
    }
}

/// `T · R · S` from an optional translation, unit quaternion (x, y, z, w;
/// normalized here, since exporters write them rounded) and scale.
pub(super) fn instance_matrix(
    t: Option<[f64; 3]>,
    r: Option<[f64; 4]>,
    s: Option<[f64; 3]>,
) -> Mat4 {
    let [tx, ty, tz] = t.unwrap_or([0.0; 3]);
    let [sx, sy, sz] = s.unwrap_or([1.0; 3]);
    let [mut x, mut y, mut z, mut w] = r.unwrap_or([0.0, 0.0, 0.0, 1.0]);
    let n = (x * x + y * y + z * z + w * w).sqrt();
    if n > 0.0 && n.is_finite() {
        (x, y, z, w) = (x / n, y / n, z / n, w / n);
    } else {
        (x, y, z, w) = (0.0, 0.0, 0.0, 1.0);
    }
    // Rotation matrix columns of the quaternion.
    let r0 = [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y + z * w),
        2.0 * (x * z - y * w),
    ];
    let r1 = [
        2.0 * (x * y - z * w),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z + x * w),
    ];
    let r2 = [
        2.0 * (x * z + y * w),
        2.0 * (y * z - x * w),
        1.0 - 2.0 * (x * x + y * y),
    ];
    [
        [r0[0] * sx, r0[1] * sx, r0[2] * sx, 0.0],
        [r1[0] * sy, r1[1] * sy, r1[2] * sy, 0.0],
        [r2[0] * sz, r2[1] * sz, r2[2] * sz, 0.0],
        [tx, ty, tz, 1.0],
    ]
}

/// `a · b`.
pub(super) fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut out = [[0.0; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, x) in col.iter_mut().enumerate() {
            *x = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    out
}

/// `m · (p, 1)`.
pub(super) fn transform_point(m: &Mat4, p: [f64; 3]) -> [f64; 3] {
    let mut q = [0.0; 3];
    for (r, qr) in q.iter_mut().enumerate() {
        *qr = m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r];
    }
    q
}

/// Determinant of the upper-left 3×3 block.
pub(super) fn det3(m: &Mat4) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[2][1] * m[1][2])
        - m[1][0] * (m[0][1] * m[2][2] - m[2][1] * m[0][2])
        + m[2][0] * (m[0][1] * m[1][2] - m[1][1] * m[0][2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trs_rotates_scales_and_translates() {
        // A quarter turn about z (quaternion (0, 0, sin 45°, cos 45°)).
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let m = instance_matrix(
            Some([1.0, 2.0, 3.0]),
            Some([0.0, 0.0, h, h]),
            Some([2.0; 3]),
        );
        let q = transform_point(&m, [1.0, 0.0, 0.0]);
        for (a, b) in q.iter().zip([1.0, 4.0, 3.0]) {
            assert!((a - b).abs() < 1e-12, "{q:?}");
        }
        assert!((det3(&m) - 8.0).abs() < 1e-12);
        let n = mul(&m, &IDENTITY);
        assert_eq!(n, m);
    }
}
