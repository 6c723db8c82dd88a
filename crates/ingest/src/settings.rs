//! Which pipeline settings the stored shapes were computed with.
//!
//! A search by model runs the query through the pipeline with the settings
//! of the running process and compares the result with stored shapes. If
//! the library's shapes were computed with other settings (another vertex
//! band, another Laplacian, another A0) or by a build whose pipeline
//! computes something else from the same input, a model's own stored copy
//! no longer comes back at distance 0, and nothing else would say why
//! (measured: four multi-part models missed rank 1 against a store made by
//! the build before bridging). So the store keeps the settings of its
//! shapes, and the library compares them with its own when it opens.
//!
//! Only what changes the stored vectors counts: threads and the thumbnail
//! size do not. The signature is checked more strictly elsewhere (a
//! mismatch with the current vocabulary is refused).

use serde_json::{json, Value};

use crate::PipelineParams;

/// The revision of what the pipeline computes from one input with one set
/// of settings. Raised by every change to the loading, repair, working
/// resolution, Laplacian or descriptors that changes stored vectors, so
/// that stores made before it are reported as computed differently.
///
/// 2: symmetric models get a frame of their own, and the simplification
/// reads grouped coordinates (`heatseek_mesh::resolution`), so most
/// simplified working meshes changed.
/// 3: meshes are split at non-manifold vertices and edges before the
/// working resolution (`heatseek_mesh::nonmanifold`), their holes are
/// capped (`heatseek_mesh::holes`), and the simplification asks for 8
/// faces fewer (closed surfaces were simplified twice, to 3,800 vertices):
/// most working meshes changed.
pub const PIPELINE_REVISION: u32 = 3;

/// The settings that determine a shape's stored vectors, with
/// [`PIPELINE_REVISION`].
pub fn descriptor_settings(params: &PipelineParams) -> Value {
    json!({
        "revision": PIPELINE_REVISION,
        "eigenpairs": params.eigenpairs,
        "resolution": params.resolution,
        "laplacian": params.laplacian,
        "area": params.area,
        "signature": params.signature,
        "ssbof_time": params.ssbof_time,
        "shape_dna": params.shape_dna,
        "summary": params.summary,
    })
}

/// How the running settings compare with those of the stored shapes.
#[derive(Debug, Clone, PartialEq)]
pub enum SettingsCheck {
    /// The same (or the store was empty: its settings are now these).
    Match,
    /// The store holds shapes but no record of their settings (made before
    /// settings were recorded).
    Unknown,
    /// Different: each entry is `path: stored → running`.
    Differ(Vec<String>),
}

impl SettingsCheck {
    pub fn as_str(&self) -> &'static str {
        match self {
            SettingsCheck::Match => "match",
            SettingsCheck::Unknown => "unknown",
            SettingsCheck::Differ(_) => "differ",
        }
    }

    /// The differences, empty unless `Differ`.
    pub fn differences(&self) -> &[String] {
        match self {
            SettingsCheck::Differ(d) => d,
            _ => &[],
        }
    }
}

/// Compares `running` with the settings `stored` text (JSON); `None` means
/// not recorded.
pub fn compare(stored: Option<&str>, running: &Value) -> SettingsCheck {
    let Some(text) = stored else {
        return SettingsCheck::Unknown;
    };
    let old: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(_) => return SettingsCheck::Differ(vec![format!("unreadable record: {text}")]),
    };
    let mut out = Vec::new();
    differences("", &old, running, &mut out);
    if out.is_empty() {
        SettingsCheck::Match
    } else {
        SettingsCheck::Differ(out)
    }
}

/// Leaf by leaf, `path: old → new`, in key order.
fn differences(path: &str, old: &Value, new: &Value, out: &mut Vec<String>) {
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                differences(
                    &p,
                    a.get(k).unwrap_or(&Value::Null),
                    b.get(k).unwrap_or(&Value::Null),
                    out,
                );
            }
        }
        (a, b) if a != b => out.push(format!("{path}: {a} → {b}")),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_each_changed_leaf() {
        let a = descriptor_settings(&PipelineParams::default());
        assert_eq!(compare(Some(&a.to_string()), &a), SettingsCheck::Match);
        assert_eq!(compare(None, &a), SettingsCheck::Unknown);
        let mut p = PipelineParams::default();
        p.resolution.max_vertices = 8000;
        p.area = 1e4;
        p.threads = 2; // not a descriptor setting
        let b = descriptor_settings(&p);
        let d = compare(Some(&a.to_string()), &b);
        assert_eq!(
            d.differences(),
            [
                "area: 20000.0 → 10000.0".to_string(),
                "resolution.max_vertices: 4000 → 8000".to_string()
            ]
        );
    }
}
