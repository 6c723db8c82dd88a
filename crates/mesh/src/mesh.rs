//! The two mesh types: the soup a parser produces and the clean mesh the rest
//! of heatseek consumes.

/// A clean indexed triangle mesh.
///
/// - `vertices`  #V by 3 vertex positions
/// - `faces`     #F by 3 indices into `vertices`
///
/// After [`crate::load`]: every vertex is referenced, no face repeats an index,
/// has zero area or duplicates another face, and coordinates are finite.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
}

/// What a format parser produces: a triangle soup exactly as the file stated
/// it (possibly duplicated vertices, degenerate faces, unreferenced vertices),
/// polygons already fan-triangulated.
///
/// - `vertices`  #V by 3 positions as read
/// - `faces`     #T by 3 indices, each checked to be `< vertices.len()`
#[derive(Debug, Clone, Default)]
pub struct RawMesh {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<[u32; 3]>,
    /// Faces in the file (polygons count once).
    pub polygons: usize,
    /// Polygons with more than three corners that were fan-triangulated.
    pub polygons_triangulated: usize,
    /// Faces with fewer than three corners (points, lines) that were skipped.
    pub faces_skipped: usize,
}

impl RawMesh {
    /// Adds one polygon (corner indices into `vertices`) as a triangle fan.
    /// `corners` must already be range-checked.
    pub(crate) fn push_polygon(&mut self, corners: &[u32]) {
        self.polygons += 1;
        match corners.len() {
            0..=2 => self.faces_skipped += 1,
            3 => self.faces.push([corners[0], corners[1], corners[2]]),
            n => {
                self.polygons_triangulated += 1;
                for i in 1..n - 1 {
                    self.faces.push([corners[0], corners[i], corners[i + 1]]);
                }
            }
        }
    }
}

impl Mesh {
    /// Area of triangle `f`.
    pub fn face_area(&self, f: usize) -> f64 {
        let [a, b, c] = self.faces[f].map(|i| self.vertices[i as usize]);
        triangle_area(a, b, c)
    }

    /// Total surface area (sum of triangle areas).
    pub fn total_area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.face_area(f)).sum()
    }

    /// The signed volume Σ a·(b × c)/6 over the faces: the enclosed volume
    /// of a closed surface oriented outwards, negative when it is inside
    /// out.
    pub fn signed_volume(&self) -> f64 {
        self.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| self.vertices[i as usize]);
                let [x, y, z] = cross(b, c);
                (a[0] * x + a[1] * y + a[2] * z) / 6.0
            })
            .sum()
    }

    /// Axis-aligned bounding box `(min, max)`; `None` for a mesh without vertices.
    pub fn bounding_box(&self) -> Option<([f64; 3], [f64; 3])> {
        bounding_box(&self.vertices)
    }
}

use crate::vector::{bounding_box, cross, triangle_area};
