//! Writes the large models of the large-model figures (docs/studies/2026-12-17-large-models.md): a torus of
//! about N vertices (nu = nv = ⌊√N⌋, R = 1, r = 0.3), as binary little-endian
//! float PLY or ASCII OFF by the file's extension:
//! `cargo run --release -p heatseek-mesh --example big_torus -- N OUT.ply`
//! (4,999,696 vertices: `N = 5000000`).

use heatseek_mesh::shapes::torus;
use heatseek_mesh::write::{self, PlyEncoding};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: f64 = args[0].parse().expect("N: a vertex count");
    let out = &args[1];
    let nv = n.sqrt().floor() as usize;
    let m = torus(1.0, 0.3, nv, nv);
    let bytes = if out.ends_with(".off") {
        write::off(&m)
    } else {
        write::ply(&m, PlyEncoding::BinaryLittleEndian, false)
    };
    std::fs::write(out, bytes).expect("write OUT");
    println!(
        "{out}: {} vertices, {} faces",
        m.vertices.len(),
        m.faces.len()
    );
}
