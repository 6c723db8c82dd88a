//! Meshes generated from formulas, for tests, benchmarks and examples (the
//! real model libraries are research-only and never part of the repository).

use crate::Mesh;

/// Icosphere of `radius`: an icosahedron subdivided `subdivisions` times, every
/// vertex pushed onto the sphere. #V = 10·4^s + 2 (s = 5: 10242 vertices).
pub fn icosphere(radius: f64, subdivisions: u32) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut vertices: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut midpoint = std::collections::HashMap::new();
        let mut mid = |a: u32, b: u32, vertices: &mut Vec<[f64; 3]>| -> u32 {
            *midpoint.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (p, q) = (vertices[a as usize], vertices[b as usize]);
                vertices.push([
                    (p[0] + q[0]) / 2.0,
                    (p[1] + q[1]) / 2.0,
                    (p[2] + q[2]) / 2.0,
                ]);
                (vertices.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for &[a, b, c] in &faces {
            let ab = mid(a, b, &mut vertices);
            let bc = mid(b, c, &mut vertices);
            let ca = mid(c, a, &mut vertices);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    for v in &mut vertices {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        *v = v.map(|c| c / n * radius);
    }
    Mesh { vertices, faces }
}

/// Torus around the z axis: tube of radius `r` around a circle of radius `big_r`,
/// `nu` segments around the axis and `nv` around the tube. #V = nu·nv.
pub fn torus(big_r: f64, r: f64, nu: usize, nv: usize) -> Mesh {
    let mut vertices = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = 2.0 * std::f64::consts::PI * i as f64 / nu as f64;
        for j in 0..nv {
            let v = 2.0 * std::f64::consts::PI * j as f64 / nv as f64;
            let w = big_r + r * v.cos();
            vertices.push([w * u.cos(), w * u.sin(), r * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh { vertices, faces }
}

/// Flat `a` × `b` rectangle in the z = 0 plane, `nx` × `ny` cells, each split
/// into two triangles along alternating diagonals (so the mesh has no
/// preferred direction). #V = (nx+1)(ny+1).
pub fn rectangle(a: f64, b: f64, nx: usize, ny: usize) -> Mesh {
    let mut vertices = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        for i in 0..=nx {
            vertices.push([a * i as f64 / nx as f64, b * j as f64 / ny as f64, 0.0]);
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut faces = Vec::with_capacity(2 * nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let (p, q, r, s) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if (i + j) % 2 == 0 {
                faces.push([p, q, r]);
                faces.push([p, r, s]);
            } else {
                faces.push([p, q, s]);
                faces.push([q, r, s]);
            }
        }
    }
    Mesh { vertices, faces }
}

/// A capsule along z: a cylinder of radius `radius` and length `length`
/// closed by two hemispheres, sampled evenly (rings along the cylinder as far
/// apart as the vertices around it), so that bending it ([`bent`]) bends the
/// surface. `subdivisions` s gives 8·2^s vertices around and 2^(s+1) rings
/// per hemisphere; #V = 2 + around · (2·rings_cap + rings_cylinder − 1).
pub fn capsule(radius: f64, length: f64, subdivisions: u32) -> Mesh {
    use std::f64::consts::PI;
    let around = 8usize << subdivisions.min(8);
    let cap = 2usize << subdivisions.min(8);
    let step = 2.0 * PI * radius / around as f64;
    let cyl = ((length / step).round() as usize).max(1);
    // Rings from the bottom pole (excluded) to the top pole (excluded): each
    // ring is (z, ring radius).
    let mut rings = Vec::new();
    for k in 1..=cap {
        let phi = -PI / 2.0 + PI / 2.0 * k as f64 / cap as f64;
        rings.push((-length / 2.0 + radius * phi.sin(), radius * phi.cos()));
    }
    for k in 1..cyl {
        rings.push((-length / 2.0 + length * k as f64 / cyl as f64, radius));
    }
    for k in 0..cap {
        let phi = PI / 2.0 * k as f64 / cap as f64;
        rings.push((length / 2.0 + radius * phi.sin(), radius * phi.cos()));
    }
    let mut vertices = vec![[0.0, 0.0, -length / 2.0 - radius]];
    for &(z, r) in &rings {
        for i in 0..around {
            let u = 2.0 * PI * i as f64 / around as f64;
            vertices.push([r * u.cos(), r * u.sin(), z]);
        }
    }
    let top = vertices.len() as u32;
    vertices.push([0.0, 0.0, length / 2.0 + radius]);
    let id = |ring: usize, i: usize| (1 + ring * around + i % around) as u32;
    let mut faces = Vec::new();
    for i in 0..around {
        faces.push([0, id(0, i + 1), id(0, i)]);
    }
    for ring in 0..rings.len() - 1 {
        for i in 0..around {
            faces.push([id(ring, i), id(ring, i + 1), id(ring + 1, i + 1)]);
            faces.push([id(ring, i), id(ring + 1, i + 1), id(ring + 1, i)]);
        }
    }
    let last = rings.len() - 1;
    for i in 0..around {
        faces.push([id(last, i), id(last, i + 1), top]);
    }
    Mesh { vertices, faces }
}

/// A surface of revolution about z, open at its last ring: the profile
/// `profile` of (ring radius, z) points runs from a first point on the axis
/// (radius 0: the pole, one vertex) to the rim; `around` vertices per ring.
/// A cup is the profile (0, 0), (r, 0), (r, h) (sampled finely), a bowl a
/// quarter circle; the faces face outwards for a profile that climbs.
pub fn revolution(profile: &[[f64; 2]], around: usize) -> Mesh {
    use std::f64::consts::PI;
    let around = around.max(3);
    let mut vertices = vec![[0.0, 0.0, profile.first().map_or(0.0, |p| p[1])]];
    for p in &profile[1..] {
        for i in 0..around {
            let u = 2.0 * PI * i as f64 / around as f64;
            vertices.push([p[0] * u.cos(), p[0] * u.sin(), p[1]]);
        }
    }
    let id = |ring: usize, i: usize| (1 + ring * around + i % around) as u32;
    let mut faces = Vec::new();
    for i in 0..around {
        faces.push([0, id(0, i + 1), id(0, i)]);
    }
    for ring in 0..profile.len().saturating_sub(2) {
        for i in 0..around {
            faces.push([id(ring, i), id(ring, i + 1), id(ring + 1, i + 1)]);
            faces.push([id(ring, i), id(ring + 1, i + 1), id(ring + 1, i)]);
        }
    }
    Mesh { vertices, faces }
}

/// The profile of a polyline through `corners` ((radius, z) points), each
/// segment sampled at about `step` (for [`revolution`]).
pub fn sampled_profile(corners: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    let mut out = vec![corners[0]];
    for w in corners.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let n = ((len / step).round() as usize).max(1);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
        }
    }
    out
}

/// An ellipsoid with semi-axes `a`, `b`, `c` (a scaled icosphere).
pub fn ellipsoid(a: f64, b: f64, c: f64, subdivisions: u32) -> Mesh {
    let mut m = icosphere(1.0, subdivisions);
    for p in &mut m.vertices {
        *p = [p[0] * a, p[1] * b, p[2] * c];
    }
    m
}

/// Bends a shape that extends along z around the axis x = `radius`, y: the
/// z axis becomes an arc of that radius (lengths along it are kept; a
/// near-isometric "pose" of a slender shape). `radius` = ∞ leaves it alone.
pub fn bent(mesh: &Mesh, radius: f64) -> Mesh {
    let vertices = mesh
        .vertices
        .iter()
        .map(|&[x, y, z]| {
            if !radius.is_finite() {
                return [x, y, z];
            }
            let phi = z / radius;
            let r = radius - x;
            [radius - r * phi.cos(), y, r * phi.sin()]
        })
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}

/// Applies `p ↦ R·p·scale + t` to every vertex (`rotation` row-major).
pub fn transformed(
    mesh: &Mesh,
    rotation: [[f64; 3]; 3],
    scale: f64,
    translation: [f64; 3],
) -> Mesh {
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| {
            let mut q = [0.0; 3];
            for r in 0..3 {
                q[r] = scale
                    * (rotation[r][0] * p[0] + rotation[r][1] * p[1] + rotation[r][2] * p[2])
                    + translation[r];
            }
            q
        })
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}

/// Rotation by `angle` radians about the unit `axis` (Rodrigues).
pub fn rotation(axis: [f64; 3], angle: f64) -> [[f64; 3]; 3] {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let [x, y, z] = axis.map(|c| c / n);
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

/// A box `size` (its lower corner at `at`) as six grids of `n` cells per
/// unit length (vertices repeated along the box's edges: the loader welds
/// them), faces outward.
pub fn grid_box(size: [f64; 3], at: [f64; 3], n: usize, m: &mut Mesh) {
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let (nu, nv) = (
            ((size[u] * n as f64).round() as usize).max(1),
            ((size[v] * n as f64).round() as usize).max(1),
        );
        for side in 0..2 {
            let base = m.vertices.len() as u32;
            for j in 0..=nv {
                for i in 0..=nu {
                    let mut p = at;
                    p[axis] += side as f64 * size[axis];
                    p[u] += size[u] * i as f64 / nu as f64;
                    p[v] += size[v] * j as f64 / nv as f64;
                    m.vertices.push(p);
                }
            }
            let id = |i: usize, j: usize| base + (j * (nu + 1) + i) as u32;
            for j in 0..nv {
                for i in 0..nu {
                    let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                    if side == 1 {
                        m.faces.push([a, b, c]);
                        m.faces.push([a, c, d]);
                    } else {
                        m.faces.push([a, c, b]);
                        m.faces.push([a, d, c]);
                    }
                }
            }
        }
    }
}

/// The resolution ladder's model at `n` grid cells per unit length (about
/// 4 n² vertices): a 1 × 0.8 × 0.6 box with a square hole in its top, cut
/// in two along x = 0.5 with the pieces 1e-4 apart, and a small box
/// touching its corner in one vertex. Every `n` (a multiple of 10) gives
/// the same surface exactly: flat faces, every feature on grid lines.
pub fn ladder_model(n: usize) -> Mesh {
    let mut m = Mesh::default();
    grid_box([1.0, 0.8, 0.6], [0.0; 3], n, &mut m);
    // a square hole in the top face
    let hole = |p: [f64; 3]| {
        p[2] > 0.6 - 1e-9 && (0.2..=0.4).contains(&p[0]) && (0.2..=0.4).contains(&p[1])
    };
    m.faces.retain(|f| {
        let c = [0, 1, 2].map(|k| f.iter().map(|&v| m.vertices[v as usize][k]).sum::<f64>() / 3.0);
        !hole(c)
    });
    // a seam: the faces past x = 0.5 on their own vertices, moved 1e-4
    // along x (a model exported as two pieces)
    let n0 = m.vertices.len();
    let mut copy = vec![u32::MAX; n0];
    for f in m.faces.iter_mut() {
        let cx: f64 = f.iter().map(|&v| m.vertices[v as usize][0]).sum::<f64>() / 3.0;
        if cx > 0.5 {
            for v in f.iter_mut() {
                let i = *v as usize;
                if copy[i] == u32::MAX {
                    copy[i] = m.vertices.len() as u32;
                    let p = m.vertices[i];
                    m.vertices.push([p[0] + 1e-4, p[1], p[2]]);
                }
                *v = copy[i];
            }
        }
    }
    // a bead: a small box touching the big one's top corner at x = 0 with
    // its own corner (the loader welds the two into a non-manifold vertex)
    grid_box([0.2, 0.2, 0.2], [-0.2, -0.2, 0.6], n, &mut m);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_capsule_is_closed_evenly_sampled_and_has_the_right_area() {
        let (r, l) = (0.3, 1.6);
        let c = capsule(r, l, 3);
        let stats = crate::MeshStats::of(&c);
        assert_eq!(stats.boundary_edges, 0);
        assert_eq!(stats.non_manifold_edges, 0);
        assert_eq!(stats.components, 1);
        let exact = 2.0 * std::f64::consts::PI * r * l + 4.0 * std::f64::consts::PI * r * r;
        assert!(
            (c.total_area() - exact).abs() < 0.01 * exact,
            "{} vs {exact}",
            c.total_area()
        );
        // Vertices along the cylinder, so that bending bends the surface.
        let middle = c.vertices.iter().filter(|p| p[2].abs() < l / 4.0).count();
        assert!(
            middle > 100,
            "{middle} vertices on the middle of the cylinder"
        );
    }

    #[test]
    fn sizes_and_areas() {
        let s = icosphere(1.0, 3);
        assert_eq!(s.vertices.len(), 10 * 64 + 2);
        let a = s.total_area();
        assert!(
            a < 4.0 * std::f64::consts::PI && a > 0.99 * 4.0 * std::f64::consts::PI,
            "{a}"
        );
        let t = torus(2.0, 0.5, 40, 20);
        assert_eq!(t.vertices.len(), 800);
        assert!((t.total_area() / (4.0 * std::f64::consts::PI.powi(2)) - 1.0).abs() < 0.02);
        let r = rectangle(2.0, 1.0, 4, 3);
        assert_eq!(r.vertices.len(), 20);
        assert!((r.total_area() - 2.0).abs() < 1e-12);
    }
}
