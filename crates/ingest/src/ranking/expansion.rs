//! Average query expansion.

/// Average query expansion: (q + Σ neighbours) / (1 + #neighbours).
pub fn expand_query<'a>(
    query: &[f32],
    neighbours: impl IntoIterator<Item = &'a [f32]>,
) -> Vec<f32> {
    let mut sum: Vec<f64> = query.iter().map(|&v| v as f64).collect();
    let mut count = 1usize;
    for n in neighbours {
        for (s, &v) in sum.iter_mut().zip(n) {
            *s += v as f64;
        }
        count += 1;
    }
    sum.iter().map(|&s| (s / count as f64) as f32).collect()
}
