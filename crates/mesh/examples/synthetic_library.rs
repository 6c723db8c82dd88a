//! Writes a library of generated models for load tests and demos:
//! `cargo run --release -p heatseek-mesh --example synthetic_library -- DIR N`
//! (N models of four families, capsules bent into poses, tori, ellipsoids and
//! spheres, in random rigid poses, sizes and resolutions, in OBJ, OFF, PLY,
//! STL and GLB).

use heatseek_mesh::shapes::{bent, capsule, ellipsoid, icosphere, rotation, torus, transformed};
use heatseek_mesh::write::{self, GltfOptions, PlyEncoding};

/// SplitMix64, so the library is the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(args.get(1).expect("DIR N"));
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).expect("DIR N");
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = Rng(42);
    for i in 0..n {
        let (family, mesh) = match i % 4 {
            0 => (
                "capsule",
                bent(
                    &capsule(
                        0.25 + 0.1 * rng.next(),
                        1.2 + rng.next(),
                        1 + (i / 4 % 2) as u32,
                    ),
                    1.2 + 6.0 * rng.next(),
                ),
            ),
            1 => (
                "torus",
                torus(
                    1.0,
                    0.2 + 0.2 * rng.next(),
                    24 + (16.0 * rng.next()) as usize,
                    8 + (6.0 * rng.next()) as usize,
                ),
            ),
            2 => (
                "ellipsoid",
                ellipsoid(
                    1.0,
                    0.4 + 0.5 * rng.next(),
                    0.2 + 0.3 * rng.next(),
                    2 + (i / 4 % 2) as u32,
                ),
            ),
            _ => ("sphere", icosphere(1.0, 2 + (i / 4 % 2) as u32)),
        };
        let axis = [rng.next() - 0.5, rng.next() - 0.5, rng.next() + 0.1];
        let mesh = transformed(
            &mesh,
            rotation(axis, 6.0 * rng.next()),
            0.1 + 10.0 * rng.next(),
            [rng.next(); 3],
        );
        let (ext, bytes) = match i % 5 {
            0 => ("obj", write::obj(&mesh)),
            1 => ("off", write::off(&mesh)),
            2 => (
                "ply",
                write::ply(&mesh, PlyEncoding::BinaryLittleEndian, false),
            ),
            3 => ("stl", write::stl_binary(&mesh)),
            _ => ("glb", write::glb(&mesh, &GltfOptions::default())),
        };
        std::fs::write(dir.join(format!("{family}-{i:05}.{ext}")), bytes).unwrap();
    }
}
