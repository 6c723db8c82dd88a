//! Tests of the ingest crate over real stores: the library (ingest, search,
//! retrain, delete, reopen), answers that depend on the shape rather than on
//! its file (bounded cost), and thumbnails.
//!
//! One test binary with a module per area: each binary links every
//! dependency again, which costs minutes of CI on two cores.

mod common;

mod bounded;
mod everyday;
mod extrinsic;
mod library;
mod open;
mod resolution;
