#![doc = include_str!("../README.md")]
//!
//! ---
//!
//! # heatseek-index
//!
//! An in-memory exact top-k index over fixed-length f32 vectors, one
//! [`Index`] per method: L1 for BoF / SS-BoF (the paper's eq. 7 and 9), L2
//! (Euclidean) for Shape DNA.
//!
//! * Storage: one contiguous row-major `Vec<f32>` of N by D, caller-given
//!   `u64` ids and a `u32` tag (collection) per row; insert replaces an
//!   existing id, remove is an O(1) swap-remove.
//! * [`Index::search`]: exact scan in blocks of rows with a vectorized kernel,
//!   a bounded max-heap per block run, parallel over blocks with rayon for
//!   large N, merged per thread. Results are nearest first, ties broken by the
//!   smaller id, and identical whatever the thread count.
//! * Optional 8-bit codes ([`Index::build_codes`]): the search scans the codes
//!   (a quarter of the bytes) for a lower bound on each distance, re-ranks
//!   the best candidates in f32, and then every row whose lower bound does not
//!   exclude it, so the result is provably the exact scan's.
//!
//! * Optional neighbourhood scales ([`Index::keep_neighbourhoods`]): each
//!   row's distances to its k nearest other rows, kept exact under inserts
//!   and removals, for the contextual dissimilarity measure the library
//!   ranks by.
//!
//! * Optional rows in a file ([`Index::keep_rows_in`]): the f32 rows mapped
//!   from a file the caller gives, so that with codes the process holds
//!   about a quarter of the bytes and the operating system the rest.
//!
//! The index depends on no other heatseek crate and does no I/O beyond the
//! rows file it may be given.

mod codes;
mod error;
mod index;
mod kernel;
mod metric;
mod nearest;
mod neighbourhood;
mod partition;
mod rows;
mod topk;

pub use error::IndexError;
pub use index::{
    Filter, Hit, Index, NeighbourhoodBuild, NeighbourhoodCheckpoint, NeighbourhoodLists,
    NeighbourhoodStep, Parallel, Restored, SearchParams, SearchStats, DEFAULT_PROBES,
    EXACT_BUILD_TERMS,
};
pub use metric::Metric;
pub use nearest::Near;
