//! glTF 2.0 (`.gltf` JSON and `.glb` binary): the geometry of the default
//! scene as one triangle soup.
//!
//! - The default scene is walked (or the first; or, for a scene without
//!   nodes or a file without scenes, every root node) with node transforms
//!   applied. A node used by several parents is placed under each, as
//!   viewers do (the spec forbids it, exporters write it); a cycle is a
//!   malformed file. `EXT_mesh_gpu_instancing` places a node's mesh once per
//!   instance.
//! - Every TRIANGLES, TRIANGLE_STRIP and TRIANGLE_FAN primitive is merged;
//!   points and lines are counted as skipped. Primitives of one mesh that
//!   share a POSITION accessor share its vertices: each accessor is read
//!   once ([`reader::Reader`]).
//! - Geometry compression is decoded: `KHR_draco_mesh_compression`
//!   ([`draco`]), `EXT_meshopt_compression` / `KHR_meshopt_compression`
//!   ([`meshopt`]) and `KHR_mesh_quantization` (integer attributes,
//!   [`accessor`]). Sparse accessors are applied.
//! - Extensions that only change appearance are accepted
//!   ([`extensions`]); only what geometry needs is validated, with the JSON
//!   path of the offending value in every error.
//!
//! Buffers: the GLB `BIN` chunk and `data:` URIs always; external files only
//! when a folder is given (local bulk ingest), only inside that folder.

use std::collections::HashMap;
use std::path::Path;

use crate::{Format, LoadOptions, Location, MeshError, RawMesh};

mod accessor;
mod declared;
mod document;
mod draco;
mod embed;
mod extensions;
mod meshopt;
mod reader;
mod transform;

pub use declared::{declared_size, DeclaredSize};
pub(crate) use document::is_base64_glb;
pub use embed::embed_external_buffers;
pub use extensions::GEOMETRY_EXTENSIONS;

use document::{Document, Node, Primitive};
use reader::Reader;
use transform::{det3, instance_matrix, local_matrix, mul, transform_point, Mat4, IDENTITY};

/// Most node placements one file may expand to (a node shared by several
/// parents is placed once per path from a root, which grows exponentially
/// with sharing depth).
pub const MAX_NODE_INSTANCES: usize = 1_000_000;

pub fn parse(
    format: Format,
    bytes: &[u8],
    folder: Option<&Path>,
    opts: &LoadOptions,
) -> Result<RawMesh, MeshError> {
    let parsed = document::parse_document(format, bytes)?;
    let doc = &parsed.doc;
    let ignored = extensions::check_required(format, doc)?;
    let reader = Reader::new(format, doc, parsed.bin, folder, opts, ignored);
    let mut walk = Walk {
        reader,
        doc,
        opts,
        raw: RawMesh::default(),
        instances: 0,
    };
    walk.scene()?;
    Ok(walk.raw)
}

struct Walk<'a> {
    reader: Reader<'a>,
    doc: &'a Document,
    opts: &'a LoadOptions,
    raw: RawMesh,
    /// Node placements so far (each an instance of its mesh).
    instances: usize,
}

/// One step of the depth-first walk: entering a node (from a parent's
/// `children`, or a scene's `nodes`) or leaving it.
enum Step {
    Enter {
        node: usize,
        parent: Mat4,
        depth: usize,
        /// Where the reference came from, for messages.
        from: String,
    },
    Leave(usize),
}

impl Walk<'_> {
    fn malformed(&self, path: impl Into<String>, msg: impl Into<String>) -> MeshError {
        MeshError::malformed(self.reader.format, Location::json(path), msg)
    }

    fn scene(&mut self) -> Result<(), MeshError> {
        let doc = self.doc;
        // A default scene that does not exist (exporters write `scene: 0`
        // without scenes) falls back to the first scene, or to the roots.
        let scene_index = doc
            .scene
            .filter(|&s| (s as usize) < doc.scenes.len())
            .unwrap_or(0);
        let scene = doc.scenes.get(scene_index as usize);
        let mut roots: Vec<(usize, String)> = Vec::new();
        if let Some(scene) = scene {
            for (k, &n) in scene.nodes.iter().enumerate() {
                roots.push((n as usize, format!("scenes[{scene_index}].nodes[{k}]")));
            }
        }
        if roots.is_empty() {
            // No scene, or one without nodes (valid: an empty scene): take
            // every node nobody names as a child, so that a file whose
            // exporter forgot the scene's node list still shows its meshes.
            let mut is_child = vec![false; doc.nodes.len()];
            for n in &doc.nodes {
                for &c in &n.children {
                    if let Some(slot) = is_child.get_mut(c as usize) {
                        *slot = true;
                    }
                }
            }
            roots = (0..doc.nodes.len())
                .filter(|&i| !is_child[i])
                .map(|i| (i, format!("nodes[{i}]")))
                .collect();
        }
        if doc.nodes.is_empty() {
            // A document of bare meshes, without nodes: take them as they are.
            for (m, mesh) in doc.meshes.iter().enumerate() {
                self.place_mesh(&mesh.primitives, &[IDENTITY], &format!("meshes[{m}]"))?;
            }
            return Ok(());
        }
        let mut on_path = vec![false; doc.nodes.len()];
        let mut stack: Vec<Step> = roots
            .into_iter()
            .rev()
            .map(|(node, from)| Step::Enter {
                node,
                parent: IDENTITY,
                depth: 1,
                from,
            })
            .collect();
        while let Some(step) = stack.pop() {
            let (index, parent, depth, from) = match step {
                Step::Leave(i) => {
                    on_path[i] = false;
                    continue;
                }
                Step::Enter {
                    node,
                    parent,
                    depth,
                    from,
                } => (node, parent, depth, from),
            };
            let Some(node) = doc.nodes.get(index) else {
                return Err(self.malformed(
                    from,
                    format!(
                        "names node {index}, but there are {} nodes",
                        doc.nodes.len()
                    ),
                ));
            };
            if on_path[index] {
                return Err(self.malformed(
                    from,
                    format!("node {index} is its own ancestor: the node hierarchy has a cycle"),
                ));
            }
            if depth > self.opts.max_node_depth {
                return Err(MeshError::NestingTooDeep {
                    limit: self.opts.max_node_depth,
                });
            }
            self.count_instances(1)?;
            on_path[index] = true;
            stack.push(Step::Leave(index));
            let local =
                local_matrix(node).map_err(|m| self.malformed(format!("nodes[{index}]"), m))?;
            let world = mul(&parent, &local);
            if let Some(m) = node.mesh {
                let m = m as usize;
                if m >= doc.meshes.len() {
                    return Err(self.malformed(
                        format!("nodes[{index}].mesh"),
                        format!("names mesh {m}, but there are {} meshes", doc.meshes.len()),
                    ));
                }
                let placements = self.gpu_instances(index, node, &world)?;
                let primitives = &doc.meshes[m].primitives;
                self.place_mesh(primitives, &placements, &format!("meshes[{m}]"))?;
            }
            for (k, &child) in node.children.iter().enumerate().rev() {
                stack.push(Step::Enter {
                    node: child as usize,
                    parent: world,
                    depth: depth + 1,
                    from: format!("nodes[{index}].children[{k}]"),
                });
            }
        }
        Ok(())
    }

    fn count_instances(&mut self, n: usize) -> Result<(), MeshError> {
        self.instances = self.instances.saturating_add(n);
        if self.instances > MAX_NODE_INSTANCES {
            return Err(MeshError::TooManyInstances {
                limit: MAX_NODE_INSTANCES,
            });
        }
        Ok(())
    }

    /// The world matrices a node's mesh is placed at: the node's own, or one
    /// per `EXT_mesh_gpu_instancing` instance (the instance's TRS applied
    /// before the node's transform, as the extension defines).
    fn gpu_instances(
        &mut self,
        index: usize,
        node: &Node,
        world: &Mat4,
    ) -> Result<Vec<Mat4>, MeshError> {
        let Some(ext) = node.extensions.get("EXT_mesh_gpu_instancing") else {
            return Ok(vec![*world]);
        };
        let path = format!("nodes[{index}].extensions.EXT_mesh_gpu_instancing.attributes");
        let attributes = ext.get("attributes").and_then(|a| a.as_object());
        let Some(attributes) = attributes else {
            return Err(self.malformed(path, "an instancing extension without attributes"));
        };
        let mut read = |name: &str, dims: usize| -> Result<Option<Vec<f64>>, MeshError> {
            let Some(a) = attributes.get(name) else {
                return Ok(None);
            };
            let Some(a) = a.as_u64() else {
                return Err(self.malformed(format!("{path}.{name}"), "not an accessor index"));
            };
            let values = self.reader.accessor(a, &format!("{path}.{name}"))?;
            if values.dims != dims {
                return Err(self.malformed(
                    format!("accessors[{a}].type"),
                    format!("{name} needs {dims} components per instance"),
                ));
            }
            Ok(Some(values.values.to_vec()))
        };
        let t = read("TRANSLATION", 3)?;
        let r = read("ROTATION", 4)?;
        let s = read("SCALE", 3)?;
        let counts: Vec<usize> = [(&t, 3), (&r, 4), (&s, 3)]
            .iter()
            .filter_map(|(v, d)| v.as_ref().map(|v| v.len() / d))
            .collect();
        let Some(&n) = counts.first() else {
            return Ok(vec![*world]);
        };
        if counts.iter().any(|&c| c != n) {
            return Err(self.malformed(path, "instancing attributes have different counts"));
        }
        self.count_instances(n)?;
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let ti = t.as_ref().map(|v| [v[3 * i], v[3 * i + 1], v[3 * i + 2]]);
            let ri = r
                .as_ref()
                .map(|v| [v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3]]);
            let si = s.as_ref().map(|v| [v[3 * i], v[3 * i + 1], v[3 * i + 2]]);
            out.push(mul(world, &instance_matrix(ti, ri, si)));
        }
        Ok(out)
    }

    /// Adds the primitives of mesh `m` at every placement. Within one
    /// placement, primitives sharing a POSITION accessor share vertices.
    fn place_mesh(
        &mut self,
        primitives: &[Primitive],
        placements: &[Mat4],
        path: &str,
    ) -> Result<(), MeshError> {
        for world in placements {
            let mut bases: HashMap<u64, usize> = HashMap::new();
            for (p, prim) in primitives.iter().enumerate() {
                let ppath = format!("{path}.primitives[{p}]");
                self.add_primitive(prim, world, &ppath, &mut bases)?;
            }
        }
        Ok(())
    }

    fn add_primitive(
        &mut self,
        prim: &Primitive,
        world: &Mat4,
        path: &str,
        bases: &mut HashMap<u64, usize>,
    ) -> Result<(), MeshError> {
        let mode = prim.mode;
        match mode {
            0..=3 => {
                // POINTS, LINES, LINE_LOOP, LINE_STRIP: no surface.
                self.raw.faces_skipped += 1;
                return Ok(());
            }
            4..=6 => {}
            _ => {
                // An unknown mode (Cesium's voxel tiles write 2^31 - 1)
                // draws nothing a viewer knows: skipped like points.
                self.raw.faces_skipped += 1;
                return Ok(());
            }
        }
        let draco_ext = prim.extensions.get(draco::EXTENSION);
        // A Draco stream always decodes to a triangle list.
        let mode = if draco_ext.is_some() { 4 } else { mode };
        let (base, count, indices) = if let Some(ext) = draco_ext {
            let dpath = format!("{path}.extensions.{}", draco::EXTENSION);
            let decoded = self.reader.draco(ext, &dpath)?;
            let base = self.push_vertices(&decoded.positions, world)?;
            (
                base,
                decoded.positions.len() / 3,
                Some(decoded.indices.clone()),
            )
        } else {
            let Some(&pos) = prim.attributes.get("POSITION") else {
                return Err(self.malformed(
                    format!("{path}.attributes"),
                    "a triangle primitive has no POSITION attribute",
                ));
            };
            let positions = self
                .reader
                .accessor(pos, &format!("{path}.attributes.POSITION"))?;
            if positions.dims != 3 {
                return Err(self.malformed(
                    format!("accessors[{pos}].type"),
                    "POSITION must be a VEC3 accessor",
                ));
            }
            let count = positions.values.len() / 3;
            let base = match bases.get(&pos) {
                Some(&b) => b,
                None => {
                    let b = self.push_vertices(&positions.values, world)?;
                    bases.insert(pos, b);
                    b
                }
            };
            let indices = match prim.indices {
                Some(i) => Some(self.reader.indices(i, &format!("{path}.indices"))?),
                None => None,
            };
            (base, count, indices)
        };
        let index = |k: usize| -> u32 {
            match &indices {
                Some(ix) => ix[k],
                None => k as u32,
            }
        };
        let len = indices.as_ref().map_or(count, |ix| ix.len());
        if let Some(ix) = &indices {
            if let Some((k, &v)) = ix.iter().enumerate().find(|(_, &v)| v as usize >= count) {
                return Err(MeshError::IndexOutOfRange {
                    face: self.raw.polygons + k / 3,
                    index: v as i64,
                    vertex_count: count,
                });
            }
        }
        let triangles = match mode {
            4 => len / 3,
            _ => len.saturating_sub(2),
        };
        super::text::check_face_count((self.raw.faces.len() + triangles) as u64, self.opts)?;
        // A mirroring transform (negative determinant) flips every
        // triangle's winding; triangles of a strip alternate theirs.
        let mirror = det3(world) < 0.0;
        let b = base as u32;
        let raw = &mut self.raw;
        let mut tri = |a: u32, c: u32, d: u32| {
            let (a, c, d) = (b + a, b + c, b + d);
            if mirror {
                raw.push_polygon(&[a, d, c]);
            } else {
                raw.push_polygon(&[a, c, d]);
            }
        };
        match mode {
            4 => {
                for t in 0..len / 3 {
                    tri(index(3 * t), index(3 * t + 1), index(3 * t + 2));
                }
            }
            5 => {
                for i in 0..len.saturating_sub(2) {
                    if i % 2 == 0 {
                        tri(index(i), index(i + 1), index(i + 2));
                    } else {
                        tri(index(i + 1), index(i), index(i + 2));
                    }
                }
            }
            _ => {
                for i in 1..len.saturating_sub(1) {
                    tri(index(0), index(i), index(i + 1));
                }
            }
        }
        Ok(())
    }

    /// Appends `positions` (#P·3 values) mapped by `world`; returns the index
    /// of the first.
    fn push_vertices(&mut self, positions: &[f64], world: &Mat4) -> Result<usize, MeshError> {
        let n = positions.len() / 3;
        super::text::check_vertex_count((self.raw.vertices.len() + n) as u64, self.opts)?;
        let base = self.raw.vertices.len();
        self.raw.vertices.reserve(n);
        for p in positions.chunks_exact(3) {
            let q = transform_point(world, [p[0], p[1], p[2]]);
            if !q.iter().all(|c| c.is_finite()) && p.iter().all(|c| c.is_finite()) {
                return Err(MeshError::malformed(
                    self.reader.format,
                    Location::json("nodes"),
                    "a node transform maps a vertex to infinity",
                ));
            }
            self.raw.vertices.push(q);
        }
        Ok(base)
    }
}
