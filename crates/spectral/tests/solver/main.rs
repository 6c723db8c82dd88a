//! The eigensolver against analytic spectra and dense cross-checks, on
//! degenerate input, with determinism and error cases. One test binary with
//! a module per area, rather than one per file: each binary links every
//! dependency again.
#![allow(clippy::needless_range_loop)] // index loops mirror the math

mod common;

mod analytic;
mod needles;
mod robustness;
