//! Research tool: how much of the working mesh survives rounding the
//! model's coordinates to float32 (a binary PLY or STL copy):
//! `cargo run --release -p heatseek-mesh --example stability -- FILE…`
//! prints, per file, the working vertex count and how many working
//! vertices of the float32 copy lie where one of the original's does
//! (within 1e-6 of the diagonal).
use heatseek_mesh::resolution::{working_mesh, ResolutionOptions};
use heatseek_mesh::{load_path, LoadOptions};

fn main() {
    let opts = ResolutionOptions::default();
    for path in std::env::args().skip(1) {
        let loaded = load_path(std::path::Path::new(&path), &LoadOptions::default()).unwrap();
        let mesh = loaded.mesh;
        let mut copy = mesh.clone();
        for p in &mut copy.vertices {
            *p = p.map(|x| x as f32 as f64);
        }
        let t = std::time::Instant::now();
        let (a, ra) = working_mesh(&mesh, &opts);
        let dt = t.elapsed().as_secs_f64();
        let (b, _) = working_mesh(&copy, &opts);
        let diag = {
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for p in &mesh.vertices {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt()
        };
        let cell = 1e-4 * diag;
        let key = |p: &[f64; 3]| p.map(|x| (x / cell).floor() as i64);
        let mut grid: std::collections::HashMap<[i64; 3], Vec<[f64; 3]>> = Default::default();
        for p in &a.vertices {
            grid.entry(key(p)).or_default().push(*p);
        }
        let common = b
            .vertices
            .iter()
            .filter(|p| {
                let k = key(p);
                (0..27).any(|i| {
                    let c = [k[0] + i % 3 - 1, k[1] + (i / 3) % 3 - 1, k[2] + i / 9 - 1];
                    grid.get(&c).is_some_and(|v| {
                        v.iter().any(|q| {
                            (0..3).map(|j| (p[j] - q[j]).powi(2)).sum::<f64>().sqrt() < 1e-6 * diag
                        })
                    })
                })
            })
            .count();
        println!(
            "{path}: {} -> {} ({}) {:.3}s; f32 copy {} vertices, {} in common",
            mesh.vertices.len(),
            a.vertices.len(),
            ra.action,
            dt,
            b.vertices.len(),
            common
        );
    }
}
