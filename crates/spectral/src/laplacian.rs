//! The discrete Laplace–Beltrami operator: stiffness L, diagonal mass M,
//! boundary handling, and the repair report.

use crate::boundary::edge_incidence;
use crate::csc::lower_principal_submatrix;
use crate::error::SpectralError;
use crate::geometry::{
    triangle_from_lengths, triangle_from_positions, ClampCounts, TriangleGeometry,
};
use crate::intrinsic_delaunay::intrinsic_delaunay;
use crate::{cotangent, mass};
use faer::sparse::SparseColMat;
use std::time::Instant;

/// Which diagonal mass matrix to build.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MassKind {
    /// one third of each incident triangle's area (default, as the reference)
    #[default]
    Lumped,
    /// mixed Voronoi area (Meyer et al. 2003)
    Voronoi,
}

/// Boundary condition on mesh boundaries (edges with one incident face).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BoundaryCondition {
    /// natural (zero normal derivative): the plain cotangent matrices
    #[default]
    Neumann,
    /// zero on the boundary: boundary vertices are removed from the problem
    /// and their eigenvector entries are 0
    Dirichlet,
}

/// Options of [`LaplaceBeltrami::assemble`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaplacianOptions {
    /// mass matrix kind (default lumped)
    pub mass: MassKind,
    /// boundary condition (default Neumann)
    pub boundary: BoundaryCondition,
    /// flip to an intrinsic Delaunay triangulation before building L and M
    pub intrinsic_delaunay: bool,
    /// largest allowed |cot| of a corner angle; a triangle with a larger one
    /// (an angle below about 1/cot_max radians, or within that of π) has
    /// its three cotangents scaled down by a common factor (keeps L
    /// positive semidefinite), counted in the report
    pub cot_max: f64,
}

impl Default for LaplacianOptions {
    fn default() -> Self {
        Self {
            mass: MassKind::Lumped,
            boundary: BoundaryCondition::Neumann,
            intrinsic_delaunay: false,
            cot_max: 1e6,
        }
    }
}

/// What the assembly had to repair or noticed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AssemblyReport {
    /// number of vertices (#V)
    pub n_vertices: usize,
    /// number of faces (#F)
    pub n_faces: usize,
    /// faces of (numerically) zero area: no contribution to L
    pub degenerate_faces: usize,
    /// corner cotangents beyond ±cot_max (their triangle was scaled down)
    pub clamped_cotangents: usize,
    /// vertices whose mass was zero (isolated or only in degenerate faces)
    /// and was raised to a tiny positive floor so that M stays positive
    pub massless_vertices: usize,
    /// vertices on boundary edges
    pub boundary_vertices: usize,
    /// edges with three or more incident faces (all their faces are summed)
    pub non_manifold_edges: usize,
    /// intrinsic Delaunay flips performed (0 when not requested)
    pub intrinsic_flips: usize,
    /// off-diagonal entries of L that are positive (negative cotangent
    /// weight); 0 after intrinsic Delaunay on any mesh
    pub negative_weights: usize,
    /// total surface area (sum of M before flooring)
    pub area: f64,
    /// wall seconds of the assembly
    pub assembly_s: f64,
}

/// The cotangent Laplace–Beltrami operator of a triangle mesh.
#[derive(Clone, Debug)]
pub struct LaplaceBeltrami {
    /// #V by #V stiffness matrix L (symmetric PSD, both triangles stored,
    /// explicit diagonal)
    pub stiffness: SparseColMat<usize, f64>,
    /// #V diagonal of the mass matrix M (all > 0)
    pub mass: Vec<f64>,
    /// #V flags of boundary vertices
    pub boundary: Vec<bool>,
    /// the boundary condition the operator was built for
    pub boundary_condition: BoundaryCondition,
    /// mass kind used
    pub mass_kind: MassKind,
    /// indices of the vertices that are unknowns of the eigenproblem, in
    /// increasing order (all vertices for Neumann, interior ones for
    /// Dirichlet)
    pub active: Vec<usize>,
    /// repair counts, sizes and timing
    pub report: AssemblyReport,
}

fn validate(vertices: &[[f64; 3]], faces: &[[u32; 3]]) -> Result<(), SpectralError> {
    if vertices.is_empty() || faces.is_empty() {
        return Err(SpectralError::EmptyMesh);
    }
    if vertices.len() > u32::MAX as usize {
        return Err(SpectralError::InvalidOption(
            "more than 2^32 vertices".into(),
        ));
    }
    for (v, p) in vertices.iter().enumerate() {
        if !p.iter().all(|x| x.is_finite()) {
            return Err(SpectralError::NonFiniteVertex { vertex: v });
        }
    }
    for (fi, f) in faces.iter().enumerate() {
        for &i in f {
            if i as usize >= vertices.len() {
                return Err(SpectralError::IndexOutOfRange {
                    face: fi,
                    index: i,
                    n_vertices: vertices.len(),
                });
            }
        }
    }
    Ok(())
}

impl LaplaceBeltrami {
    /// Builds L and M.
    ///
    /// Inputs: `vertices` #V by 3 positions, `faces` #F by 3 vertex indices
    /// (every vertex should be referenced; an unreferenced vertex becomes an
    /// isolated component with a floored mass and a zero eigenvalue).
    /// Output: the operator, or an error for empty meshes, out-of-range
    /// indices, non-finite coordinates or invalid options.
    pub fn assemble(
        vertices: &[[f64; 3]],
        faces: &[[u32; 3]],
        options: &LaplacianOptions,
    ) -> Result<Self, SpectralError> {
        let t0 = Instant::now();
        validate(vertices, faces)?;
        if !(options.cot_max > 0.0) || !options.cot_max.is_finite() {
            return Err(SpectralError::InvalidOption(format!(
                "cot_max must be positive and finite, got {}",
                options.cot_max
            )));
        }
        let n = vertices.len();
        let mut counts = ClampCounts::default();
        let (tri_faces, tri, flips): (std::borrow::Cow<[[u32; 3]]>, Vec<TriangleGeometry>, usize) =
            if options.intrinsic_delaunay {
                let it = intrinsic_delaunay(vertices, faces);
                let tri = it
                    .lengths
                    .iter()
                    .map(|&l| triangle_from_lengths(l, options.cot_max, &mut counts))
                    .collect();
                (it.faces.into(), tri, it.flips)
            } else {
                let tri = faces
                    .iter()
                    .map(|f| {
                        let p = [
                            vertices[f[0] as usize],
                            vertices[f[1] as usize],
                            vertices[f[2] as usize],
                        ];
                        triangle_from_positions(p, options.cot_max, &mut counts)
                    })
                    .collect();
                (faces.into(), tri, 0)
            };
        let stiffness = cotangent::stiffness(n, &tri_faces, &tri);
        let mut m = match options.mass {
            MassKind::Lumped => mass::lumped(n, &tri_faces, &tri),
            MassKind::Voronoi => mass::voronoi(n, &tri_faces, &tri),
        };
        let area: f64 = m.iter().sum();
        // A zero mass makes the pencil singular; floor it far below any real
        // vertex area so that such a vertex only adds a huge eigenvalue (or a
        // zero one if it is isolated), never a NaN.
        let mean = if area > 0.0 { area / n as f64 } else { 1.0 };
        let floor = 1e-12 * mean;
        let mut massless = 0;
        for x in m.iter_mut() {
            if !(*x > floor) {
                *x = floor;
                massless += 1;
            }
        }
        // boundary from the original faces (flips never touch the boundary)
        let inc = edge_incidence(n, faces);
        let active: Vec<usize> = match options.boundary {
            BoundaryCondition::Neumann => (0..n).collect(),
            BoundaryCondition::Dirichlet => (0..n).filter(|&v| !inc.boundary[v]).collect(),
        };
        if active.is_empty() {
            return Err(SpectralError::NoInteriorVertices);
        }
        let negative_weights = {
            let s = stiffness.as_ref();
            let cp = s.symbolic().col_ptr();
            let ri = s.symbolic().row_idx();
            let v = s.val();
            (0..n)
                .map(|j| {
                    (cp[j]..cp[j + 1])
                        .filter(|&p| ri[p] > j && v[p] > 0.0)
                        .count()
                })
                .sum()
        };
        let report = AssemblyReport {
            n_vertices: n,
            n_faces: faces.len(),
            degenerate_faces: counts.degenerate_faces,
            clamped_cotangents: counts.clamped_cotangents,
            massless_vertices: massless,
            boundary_vertices: inc.boundary.iter().filter(|&&b| b).count(),
            non_manifold_edges: inc.non_manifold_edges,
            intrinsic_flips: flips,
            negative_weights,
            area,
            assembly_s: t0.elapsed().as_secs_f64(),
        };
        Ok(Self {
            stiffness,
            mass: m,
            boundary: inc.boundary,
            boundary_condition: options.boundary,
            mass_kind: options.mass,
            active,
            report,
        })
    }

    /// Number of vertices (#V).
    pub fn n_vertices(&self) -> usize {
        self.mass.len()
    }

    /// Number of unknowns of the eigenproblem (#V for Neumann, interior
    /// vertices for Dirichlet).
    pub fn n_active(&self) -> usize {
        self.active.len()
    }

    /// The eigenproblem on the active vertices: lower triangle of L restricted
    /// to them (n_active by n_active CSC), the positions of its diagonal
    /// entries in the value array, and the restricted mass diagonal.
    pub fn active_problem(&self) -> (SparseColMat<usize, f64>, Vec<usize>, Vec<f64>) {
        let n = self.n_vertices();
        let mut index = vec![usize::MAX; n];
        for (k, &v) in self.active.iter().enumerate() {
            index[v] = k;
        }
        let (lower, diag) = lower_principal_submatrix(&self.stiffness, &self.active, &index);
        let m = self.active.iter().map(|&v| self.mass[v]).collect();
        (lower, diag, m)
    }
}
