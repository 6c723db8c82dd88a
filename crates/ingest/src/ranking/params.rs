//! `[ranking]`: the settings of the comparison, and the map a stored bag
//! goes through before the L1 index.

use serde::{Deserialize, Serialize};

/// The map applied to a bag (BoF, or the upper triangle of SS-BoF) before
/// L1 comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BagNormalization {
    /// The bag as eq. 6 / eq. 8 define it (the paper).
    None,
    /// f / ‖f‖₁.
    L1,
    /// √(f / ‖f‖₁) (negative round-off entries count as 0).
    #[default]
    Hellinger,
}

/// How the neighbourhood radii are computed where no checkpoint holds them
/// (`[ranking] radii`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RadiiBuild {
    /// Exact while that costs at most about three minutes of two cores
    /// (about 58,000 shapes for SS-BoF), partitioned beyond
    /// ([`heatseek_index::NeighbourhoodBuild::Auto`]).
    #[default]
    Auto,
    /// Every shape against every shape, O(N²·D), whatever it costs (about
    /// 15 hours at 1M shapes on two cores); a checkpoint of partitioned
    /// radii is not taken.
    Exact,
    /// Partitioned whatever the size: each shape against the shapes of
    /// the clusters nearest to it (an inverted file, O(N^1.5·D)).
    Partitioned,
}

impl RadiiBuild {
    /// The index's build of this setting.
    pub fn neighbourhood_build(self) -> heatseek_index::NeighbourhoodBuild {
        use heatseek_index::NeighbourhoodBuild as B;
        match self {
            RadiiBuild::Auto => B::Auto,
            RadiiBuild::Exact => B::Exact,
            RadiiBuild::Partitioned => B::Partitioned {
                probes: heatseek_index::DEFAULT_PROBES,
            },
        }
    }
}

/// `[ranking]` in the configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RankingParams {
    pub bag_normalization: BagNormalization,
    /// Nearest shapes averaged into the query (0: no query expansion), at
    /// most a quarter of the library. Not applied to Shape DNA, the paper's
    /// baseline. 4 rather than the study's half-1 best of 8 (10.17% against
    /// 10.03% EER, within the vocabulary-seed spread): a class smaller than
    /// the expansion pulls strangers in.
    pub query_expansion: usize,
    /// k of the neighbourhood scaling (0: off, the paper): BoF and SS-BoF
    /// distances are divided by max(r_q, r_x). Reported distances are then
    /// these scaled values, about 1 at a shape's typical neighbour. 25 by the
    /// study (about one benchmark class: 15 to 40 were all better than none).
    pub neighbourhood: usize,
    /// How the radii are computed where none are kept: `auto` (exact up to
    /// about 58,000 shapes, partitioned beyond: responses then say
    /// `"radii": "approximate"`), `exact`, `partitioned`.
    pub radii: RadiiBuild,
    /// No longer used (read so that older configuration files still load):
    /// libraries of any size keep the scaling. A value set is warned about
    /// at start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub neighbourhood_max_shapes: Option<usize>,
    /// Where the SS-BoF index keeps its f32 rows: empty, in memory; a
    /// folder, in an unlinked temporary file there, mapped into memory
    /// ([`heatseek_index::Index::keep_rows_in`]). With the 8-bit codes of a
    /// large library a search reads the rows only of the candidates it
    /// re-ranks, so a node then holds 1.2 KB of codes a shape instead of
    /// 4.7 KB of rows, and the operating system the rest. Results are the
    /// same.
    pub ssbof_rows_dir: String,
}

impl Default for RankingParams {
    fn default() -> Self {
        RankingParams {
            bag_normalization: BagNormalization::Hellinger,
            query_expansion: 4,
            neighbourhood: 25,
            radii: RadiiBuild::Auto,
            neighbourhood_max_shapes: None,
            ssbof_rows_dir: String::new(),
        }
    }
}

impl RankingParams {
    /// The paper's comparison: raw bags, no expansion, no neighbourhood
    /// scaling.
    pub fn paper() -> Self {
        RankingParams {
            bag_normalization: BagNormalization::None,
            query_expansion: 0,
            neighbourhood: 0,
            ..RankingParams::default()
        }
    }
}

/// The vector the index compares for `bag` (length unchanged).
pub fn normalize_bag(bag: &[f32], normalization: BagNormalization) -> Vec<f32> {
    match normalization {
        BagNormalization::None => bag.to_vec(),
        BagNormalization::L1 | BagNormalization::Hellinger => {
            let total: f64 = bag.iter().map(|&v| v.max(0.0) as f64).sum();
            if total <= 0.0 {
                return vec![0.0; bag.len()];
            }
            bag.iter()
                .map(|&v| {
                    let p = v.max(0.0) as f64 / total;
                    if normalization == BagNormalization::Hellinger {
                        p.sqrt() as f32
                    } else {
                        p as f32
                    }
                })
                .collect()
        }
    }
}
