//! Coordinate groups: values of one coordinate equal within rounding,
//! gathered and ranked, so that orders and snapped positions do not depend
//! on the last bits of a file's floats (the canonical order and the
//! simplification's positions both stand on them).

/// Coordinates within this fraction of the bounding-box diagonal of a
/// group's least value are one group: far above the rounding of a float
/// file (6e-8 of a coordinate) and far below the spacing of distinct
/// vertices.
pub(crate) const GROUP_TOLERANCE: f64 = 1e-6;

/// Group values are snapped to multiples of 2^-17 of the power of two
/// next above the diagonal: a power of two, so that the snapped values,
/// less a centre on the same grid, are exact in f32 and rounding noise in
/// the diagonal cannot move them.
pub(crate) const GROUP_GRID_BITS: i32 = 17;

pub(crate) fn group_grid(diag: f64) -> f64 {
    if diag > 0.0 && diag.is_finite() {
        2f64.powi(diag.log2().ceil() as i32 - GROUP_GRID_BITS)
    } else {
        0.0
    }
}

/// The coordinate `k` of every vertex, grouped: values sorted, a new group
/// at the first value more than [`GROUP_TOLERANCE`] × `diag` above the
/// group's least one (a group is never wider, however dense the mesh). Output: each vertex's group rank (#V), and each group's
/// value (its mean snapped to the grid of [`group_grid`]), the same
/// for every vertex of the group. Coordinates that agree in exact
/// arithmetic (a ring's height, a mirror pair's distance from the plane)
/// get one group and one value even after rounding, so that they stay tied
/// where the simplification compares them.
pub(crate) fn coordinate_groups(
    vertices: &[[f64; 3]],
    k: usize,
    diag: f64,
) -> (Vec<u32>, Vec<f64>) {
    let n = vertices.len();
    let mut order: Vec<(f64, u32)> = (0..n).map(|i| (vertices[i][k], i as u32)).collect();
    order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let tol = GROUP_TOLERANCE * diag;
    let grid = group_grid(diag);
    let mut rank = vec![0u32; n];
    let mut values = Vec::new();
    let (mut start, mut g) = (0usize, 0u32);
    for i in 0..n {
        if i > 0 && !(order[i].0 - order[start].0 <= tol) {
            values.push(group_value(&order[start..i], grid));
            start = i;
            g += 1;
        }
        rank[order[i].1 as usize] = g;
    }
    if n > 0 {
        values.push(group_value(&order[start..], grid));
    }
    (rank, values)
}

pub(crate) fn group_value(members: &[(f64, u32)], grid: f64) -> f64 {
    let mean = members.iter().map(|m| m.0).sum::<f64>() / members.len() as f64;
    if grid > 0.0 {
        (mean / grid).round() * grid
    } else {
        mean
    }
}
