//! Configuration: the built-in `config/default.toml`, then a file given with
//! `--config`, then `HEATSEEK_…` environment variables, each overriding the
//! one before key by key (command-line flags come last, in each command).
//!
//! An environment variable names a key by its path with `__` between
//! levels: `HEATSEEK_DATA=/srv/shapes`, `HEATSEEK_PIPELINE__EIGENPAIRS=150`,
//! `HEATSEEK_VOCABULARY__SIGMA_RULE=hard`. Its value is read as a TOML value
//! when it is one (numbers, booleans, arrays) and as a string otherwise.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use heatseek_descriptor::VocabularyParams;
use heatseek_ingest::{PipelineParams, RankingParams, WorkerConfig};
use heatseek_mesh::LoadOptions;
use heatseek_store::StoreOptions;

/// The defaults, compiled into the binary so it runs from any folder.
pub const DEFAULT_TOML: &str = include_str!("../config/default.toml");

#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The store's directory.
    pub data: PathBuf,
    /// Loader limits and repair settings.
    pub mesh: LoadOptions,
    pub store: StoreOptions,
    pub pipeline: PipelineParams,
    pub vocabulary: VocabularyParams,
    /// How bags are compared at search time.
    pub ranking: RankingParams,
    pub worker: WorkerConfig,
    pub server: heatseek_server::ServerConfig,
}

impl Config {
    /// The defaults overlaid with `file`, if given.
    pub fn load(file: Option<&Path>) -> anyhow::Result<Config> {
        Self::load_with_env(file, std::env::vars())
    }

    /// [`Config::load`] with the environment given.
    pub fn load_with_env(
        file: Option<&Path>,
        env: impl IntoIterator<Item = (String, String)>,
    ) -> anyhow::Result<Config> {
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
        for (name, value) in env {
            let Some(path) = name.strip_prefix("HEATSEEK_") else {
                continue;
            };
            // Variables that are not keys: the log filter, and the fault
            // points of the crash tests (`heatseek_ingest::fault`).
            if path.is_empty() || path == "LOG" || path == "TEST_FAULT" {
                continue;
            }
            let keys: Vec<String> = path.split("__").map(|k| k.to_ascii_lowercase()).collect();
            let mut over = toml::Table::new();
            let mut cursor = &mut over;
            for k in &keys[..keys.len() - 1] {
                cursor = cursor
                    .entry(k.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .expect("fresh table");
            }
            cursor.insert(keys[keys.len() - 1].clone(), env_value(&value));
            merge(&mut table, over);
        }
        table.try_into().context("invalid configuration")
    }
}

/// `value` as a TOML value if it parses as one, else as a string.
fn env_value(value: &str) -> toml::Value {
    format!("v = {value}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()))
}

/// Deep merge: tables merge key by key, other values are replaced.
fn merge(base: &mut toml::Table, over: toml::Table) {
    merge_at(base, over, "")
}

/// Tables that hold a choice (an enum: one key naming the variant) are
/// replaced, not merged: `[pipeline.signature.wks]` in a file must replace
/// the default `[pipeline.signature.hks]`, not sit beside it.
const CHOICES: [&str; 1] = ["pipeline.signature"];

fn merge_at(base: &mut toml::Table, over: toml::Table, path: &str) {
    for (k, v) in over {
        let here = if path.is_empty() {
            k.clone()
        } else {
            format!("{path}.{k}")
        };
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o))
                if !CHOICES.contains(&here.as_str()) || o.keys().all(|key| b.contains_key(key)) =>
            {
                merge_at(b, o, &here)
            }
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
        assert_eq!(c.pipeline, PipelineParams::default());
        assert_eq!(c.vocabulary, VocabularyParams::default());
        assert_eq!(c.ranking, RankingParams::default());
        assert_eq!(c.worker, WorkerConfig::default());
        assert_eq!(c.store, StoreOptions::default());
        assert_eq!(c.server, heatseek_server::ServerConfig::default());
        assert_eq!(c.data, PathBuf::from("heatseek-data"));
    }

    #[test]
    fn environment_variables_override_the_file() {
        let env = [
            ("HEATSEEK_PIPELINE__EIGENPAIRS", "150"),
            ("HEATSEEK_VOCABULARY__SIGMA_RULE", "center_distance"),
            ("HEATSEEK_RANKING__QUERY_EXPANSION", "0"),
            ("HEATSEEK_RANKING__BAG_NORMALIZATION", "none"),
            ("HEATSEEK_RANKING__NEIGHBOURHOOD", "0"),
            ("HEATSEEK_DATA", "/srv/shapes"),
            ("HEATSEEK_LOG", "debug"),
            ("PATH", "/bin"),
        ]
        .map(|(k, v)| (k.to_string(), v.to_string()));
        let c = Config::load_with_env(None, env).unwrap();
        assert_eq!(c.pipeline.eigenpairs, 150);
        assert_eq!(
            c.vocabulary.sigma_rule,
            heatseek_descriptor::SigmaRule::CenterDistance
        );
        assert_eq!(c.ranking, heatseek_ingest::RankingParams::paper());
        assert_eq!(c.data, PathBuf::from("/srv/shapes"));
        // Another signature replaces the default one; a key of the same
        // signature is merged into it.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, "[pipeline.signature.wks]\nenergies = 8\n").unwrap();
        let c = Config::load_with_env(Some(&path), []).unwrap();
        match c.pipeline.signature {
            heatseek_descriptor::SignatureParams::Wks(w) => assert_eq!(w.energies, 8),
            other => panic!("{other:?}"),
        }
        std::fs::write(&path, "[pipeline.signature.hks]\nscales = 9\n").unwrap();
        let c = Config::load_with_env(Some(&path), []).unwrap();
        match c.pipeline.signature {
            heatseek_descriptor::SignatureParams::Hks(h) => {
                assert_eq!((h.scales, h.t0), (9, 1024.0))
            }
            other => panic!("{other:?}"),
        }
        // The log signature's own time scales where its table leaves them
        // out (not the paper's, which a [pipeline.signature.hks] table gets).
        std::fs::write(&path, "[pipeline.signature.log_hks]\nscales = 8\n").unwrap();
        let c = Config::load_with_env(Some(&path), []).unwrap();
        match c.pipeline.signature {
            heatseek_descriptor::SignatureParams::LogHks(h) => {
                assert_eq!((h.scales, h.t0, h.alpha), (8, 512.0, 1.32))
            }
            other => panic!("{other:?}"),
        }
        let typo = [("HEATSEEK_PIPELINE__EIGENPAIR".to_string(), "1".to_string())];
        assert!(Config::load_with_env(None, typo).is_err());
    }

    #[test]
    fn the_papers_configuration_file_is_the_literal_pipeline() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper.toml");
        let c = Config::load_with_env(Some(&path), []).unwrap();
        assert_eq!(
            c.pipeline.signature,
            heatseek_descriptor::SignatureParams::Hks(Default::default())
        );
        assert_eq!(c.pipeline.ssbof_time, 1024.0);
        assert_eq!(
            c.vocabulary.sigma_rule,
            heatseek_descriptor::SigmaRule::CenterDistance
        );
        assert_eq!(c.vocabulary.sigma_factor, 2.0);
        assert_eq!(c.vocabulary.words, 48);
        assert_eq!(c.ranking, RankingParams::paper());
        // On the meshes as they are, with the reference's k.
        assert_eq!(c.pipeline.eigenpairs, 200);
        assert_eq!(
            (
                c.pipeline.resolution.min_vertices,
                c.pipeline.resolution.max_vertices
            ),
            (0, 0)
        );
        // Everything else stays heatseek's default.
        assert_eq!(c.pipeline.area, PipelineParams::default().area);
    }

    #[test]
    fn the_papers_best_variant_differs_from_the_literal_one_in_words_and_time_only() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
        let best = Config::load_with_env(Some(&dir.join("paper-best.toml")), []).unwrap();
        assert_eq!(
            best.vocabulary.sigma_rule,
            heatseek_descriptor::SigmaRule::Hard
        );
        assert_eq!(best.pipeline.ssbof_time, 256.0);
        assert_eq!(best.pipeline.area, 2e4);
        assert_eq!(best.ranking, RankingParams::paper());
        // The files themselves, less the keys the variant is about.
        let table = |name: &str| -> toml::Table {
            let mut t: toml::Table = std::fs::read_to_string(dir.join(name))
                .unwrap()
                .parse()
                .unwrap();
            for (section, key) in [
                ("vocabulary", "sigma_rule"),
                ("vocabulary", "sigma_factor"),
                ("pipeline", "ssbof_time"),
                ("pipeline", "area"),
            ] {
                t[section].as_table_mut().unwrap().remove(key);
            }
            t
        };
        assert_eq!(table("paper-best.toml"), table("paper.toml"));
    }

    #[test]
    fn the_si_hks_configuration_file_names_the_default_si_hks() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/si_hks.toml");
        let c = Config::load_with_env(Some(&path), []).unwrap();
        assert_eq!(
            c.pipeline.signature,
            heatseek_descriptor::SignatureParams::SiHks(Default::default())
        );
        assert_eq!(c.pipeline.ssbof_time, 1024.0);
        assert_eq!(c.ranking, RankingParams::default());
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
        // The tables of the descriptor's parameters too: a misspelt key
        // would otherwise leave its default in place without a word.
        for (table, key) in [
            ("vocabulary", "word = 64"),
            ("pipeline.summary", "point = 128"),
            ("pipeline.signature.log_hks", "scale = 8"),
            ("pipeline.signature.hks", "t = 512"),
            ("pipeline.signature.si_hks", "frequency = 8"),
            ("pipeline.signature.wks", "energy = 50"),
        ] {
            std::fs::write(&path, format!("[{table}]\n{key}\n")).unwrap();
            let e = Config::load(Some(&path)).expect_err(table);
            let field = key.split(' ').next().unwrap();
            assert!(format!("{e:#}").contains(field), "{table}: {e:#}");
        }
    }
}
