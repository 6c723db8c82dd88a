//! Configuration: the built-in `config/default.toml`, then a file given with
//! `--config`, each key of the later overriding the earlier.

use std::path::Path;

use anyhow::Context as _;
use heatseek_mesh::LoadOptions;

/// The defaults, compiled into the binary so it runs from any folder.
pub const DEFAULT_TOML: &str = include_str!("../config/default.toml");

#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Loader limits and repair settings.
    pub mesh: LoadOptions,
}

impl Config {
    /// The defaults overlaid with `file`, if given.
    pub fn load(file: Option<&Path>) -> anyhow::Result<Config> {
        let mut table: toml::Table = DEFAULT_TOML
            .parse()
            .context("built-in config/default.toml")?;
        if let Some(path) = file {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let user: toml::Table = text
                .parse()
                .with_context(|| format!("parsing {}", path.display()))?;
            merge(&mut table, user);
        }
        table.try_into().context("invalid configuration")
    }
}

/// Deep merge: tables merge key by key, other values are replaced.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_file_matches_the_library_defaults() {
        let c = Config::load(None).unwrap();
        let d = LoadOptions::default();
        assert_eq!(c.mesh.max_vertices, d.max_vertices);
        assert_eq!(c.mesh.max_faces, d.max_faces);
        assert_eq!(c.mesh.weld_tolerance, d.weld_tolerance);
        assert_eq!(c.mesh.reorient, d.reorient);
        assert_eq!(c.mesh.max_node_depth, d.max_node_depth);
    }

    #[test]
    fn a_file_overrides_single_keys_and_typos_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, "[mesh]\nmax_vertices = 10\n").unwrap();
        let c = Config::load(Some(&path)).unwrap();
        assert_eq!(c.mesh.max_vertices, 10);
        assert_eq!(c.mesh.max_faces, LoadOptions::default().max_faces);
        std::fs::write(&path, "[mesh]\nmax_vertice = 10\n").unwrap();
        assert!(Config::load(Some(&path)).is_err());
    }
}
