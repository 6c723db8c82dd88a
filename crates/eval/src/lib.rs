#![doc = include_str!("../README.md")]
//!
//! ---
//!
//! # heatseek-eval
//!
//! The measures of the paper's Section 4 and of the SHREC benchmarks, on a
//! table of distances between queries and a database:
//!
//! - [`Roc`]: every (query, database) pair is a match when its distance is at
//!   most a threshold; relevant pairs (same class) are positives. From the
//!   curve: the equal error rate ([`Roc::eer`]) and the false positive rate at
//!   a given false negative rate ([`Roc::fpr_at_fnr`], the paper reports
//!   FNR = 1% and 0.1%).
//! - [`RankingScores`]: per query, from its ranked list: average precision
//!   (mean: mAP), nearest neighbour, first tier and second tier.
//!
//! The functions take plain distances and a relevance predicate, so the
//! numbers come from whatever ranking code produced the distances (for
//! heatseek, the same index `/search` uses).

pub mod benchmark;
pub mod plot;
pub mod protocol;
mod ranking;
mod roc;
pub mod transform;

pub use ranking::{query_scores, ranking_scores, QueryScores, RankingScores};
pub use roc::{Roc, RocPoint};
