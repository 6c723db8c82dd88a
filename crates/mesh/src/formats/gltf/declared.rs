//! What a glTF document declares it will decode to, from its JSON alone:
//! the admission estimate of a job (`heatseek_ingest::admission`) needs it
//! before the model is loaded, because a glTF's bytes do not bound its
//! geometry. A Draco or meshoptimizer stream decodes to ten or more times
//! its size, and one mesh placed by many nodes (or by GPU instancing) is
//! copied once per placement.

use super::document::{self, Document, Primitive};
use crate::Format;

/// Vertices and triangles a document would place (saturating; primitives
/// that are not triangles count no triangles).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeclaredSize {
    pub vertices: u64,
    pub triangles: u64,
}

impl DeclaredSize {
    fn add(self, o: DeclaredSize) -> DeclaredSize {
        DeclaredSize {
            vertices: self.vertices.saturating_add(o.vertices),
            triangles: self.triangles.saturating_add(o.triangles),
        }
    }

    fn times(self, n: u64) -> DeclaredSize {
        DeclaredSize {
            vertices: self.vertices.saturating_mul(n),
            triangles: self.triangles.saturating_mul(n),
        }
    }
}

/// The size a `.gltf` or `.glb` declares by its accessor counts and its
/// node placements (the default scene, as the loader walks it), or None
/// when the JSON does not parse or names what does not exist (the loader
/// will refuse the file with its own reason). A node reached by several
/// paths counts once per path, as the loader places it; the count is
/// memoized per node, so sharing costs no time.
pub fn declared_size(format: Format, bytes: &[u8]) -> Option<DeclaredSize> {
    let parsed = document::parse_document(format, bytes).ok()?;
    let doc = &parsed.doc;
    let meshes: Vec<DeclaredSize> = doc
        .meshes
        .iter()
        .map(|m| {
            m.primitives
                .iter()
                .map(|p| primitive_size(doc, p))
                .fold(DeclaredSize::default(), DeclaredSize::add)
        })
        .collect();
    if doc.nodes.is_empty() {
        return Some(
            meshes
                .iter()
                .fold(DeclaredSize::default(), |a, &m| a.add(m)),
        );
    }
    let scene = doc
        .scene
        .filter(|&s| (s as usize) < doc.scenes.len())
        .unwrap_or(0);
    let mut roots: Vec<usize> = doc
        .scenes
        .get(scene as usize)
        .map(|s| s.nodes.iter().map(|&n| n as usize).collect())
        .unwrap_or_default();
    if roots.is_empty() {
        let mut is_child = vec![false; doc.nodes.len()];
        for n in &doc.nodes {
            for &c in &n.children {
                if let Some(slot) = is_child.get_mut(c as usize) {
                    *slot = true;
                }
            }
        }
        roots = (0..doc.nodes.len()).filter(|&i| !is_child[i]).collect();
    }
    let mut memo: Vec<Option<DeclaredSize>> = vec![None; doc.nodes.len()];
    let mut on_path = vec![false; doc.nodes.len()];
    let mut total = DeclaredSize::default();
    for r in roots {
        total = total.add(node_size(doc, &meshes, r, &mut memo, &mut on_path, 0)?);
    }
    Some(total)
}

/// Most nesting followed (deeper files are refused by the loader's
/// `max_node_depth`, 64 by default, or are cycles).
const MAX_DEPTH: usize = 256;

fn node_size(
    doc: &Document,
    meshes: &[DeclaredSize],
    index: usize,
    memo: &mut [Option<DeclaredSize>],
    on_path: &mut [bool],
    depth: usize,
) -> Option<DeclaredSize> {
    let node = doc.nodes.get(index)?;
    if let Some(s) = memo[index] {
        return Some(s);
    }
    if on_path[index] || depth > MAX_DEPTH {
        return None;
    }
    on_path[index] = true;
    let mut size = match node.mesh {
        Some(m) => meshes.get(m as usize)?.times(gpu_instances(doc, node)),
        None => DeclaredSize::default(),
    };
    for &c in &node.children {
        size = size.add(node_size(
            doc,
            meshes,
            c as usize,
            memo,
            on_path,
            depth + 1,
        )?);
    }
    on_path[index] = false;
    memo[index] = Some(size);
    Some(size)
}

/// Placements of a node's mesh by `EXT_mesh_gpu_instancing`: its attribute
/// accessors' largest count (1 without the extension).
fn gpu_instances(doc: &Document, node: &document::Node) -> u64 {
    node.extensions
        .get("EXT_mesh_gpu_instancing")
        .and_then(|e| e.get("attributes"))
        .and_then(|a| a.as_object())
        .map(|a| {
            a.values()
                .filter_map(|v| v.as_u64())
                .filter_map(|i| doc.accessors.get(i as usize))
                .map(|acc| acc.count)
                .max()
                .unwrap_or(1)
        })
        .unwrap_or(1)
}

/// A primitive's vertices (its POSITION accessor's count, which a Draco or
/// meshopt primitive declares too) and triangles (mode 4: indices / 3, or
/// vertices / 3 without indices; strips and fans: count − 2).
fn primitive_size(doc: &Document, p: &Primitive) -> DeclaredSize {
    let count = |a: Option<u64>| {
        a.and_then(|i| doc.accessors.get(i as usize))
            .map_or(0, |acc| acc.count)
    };
    let vertices = count(p.attributes.get("POSITION").copied());
    let corners = match p.indices {
        Some(_) => count(p.indices),
        None => vertices,
    };
    let triangles = match p.mode {
        4 => corners / 3,
        5 | 6 => corners.saturating_sub(2),
        _ => 0,
    };
    DeclaredSize {
        vertices,
        triangles,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(nodes: &str, extra_mesh: &str) -> String {
        format!(
            r#"{{"asset": {{"version": "2.0"}},
                "scene": 0, "scenes": [{{"nodes": [0]}}],
                "nodes": {nodes},
                "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}]}}{extra_mesh}],
                "accessors": [
                  {{"count": 1000, "type": "VEC3", "componentType": 5126}},
                  {{"count": 6000, "type": "SCALAR", "componentType": 5125}},
                  {{"count": 250, "type": "VEC3", "componentType": 5126}},
                  {{"count": 4000000, "type": "VEC3", "componentType": 5126}},
                  {{"count": 24000000, "type": "SCALAR", "componentType": 5125}}
                ]}}"#
        )
    }

    #[test]
    fn placements_instances_and_compressed_counts_are_declared() {
        // one node: the mesh once
        let one = doc(r#"[{"mesh": 0}]"#, "");
        assert_eq!(
            declared_size(Format::Gltf, one.as_bytes()),
            Some(DeclaredSize {
                vertices: 1000,
                triangles: 2000
            })
        );
        // a root whose two children share one child with the mesh: placed
        // once per path, as the loader walks it
        let shared = doc(
            r#"[{"children": [1, 2]}, {"children": [3]}, {"children": [3]}, {"mesh": 0}]"#,
            "",
        );
        assert_eq!(
            declared_size(Format::Gltf, shared.as_bytes())
                .unwrap()
                .vertices,
            2000
        );
        // GPU instancing: 250 placements
        let gpu = doc(
            r#"[{"mesh": 0, "extensions": {"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": 2}}}}]"#,
            "",
        );
        assert_eq!(
            declared_size(Format::Gltf, gpu.as_bytes())
                .unwrap()
                .vertices,
            250_000
        );
        // a Draco primitive declares its decoded counts in its accessors
        let draco = doc(
            r#"[{"children": [1]}, {"mesh": 1}]"#,
            r#", {"primitives": [{"attributes": {"POSITION": 3}, "indices": 4,
                 "extensions": {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}}]}"#,
        );
        assert_eq!(
            declared_size(Format::Gltf, draco.as_bytes()),
            Some(DeclaredSize {
                vertices: 4_000_000,
                triangles: 8_000_000
            })
        );
        // a cycle or a missing node: nothing declared (the loader refuses)
        let cycle = doc(r#"[{"children": [1]}, {"children": [0], "mesh": 0}]"#, "");
        assert_eq!(declared_size(Format::Gltf, cycle.as_bytes()), None);
        assert_eq!(declared_size(Format::Gltf, b"not json"), None);
    }
}
