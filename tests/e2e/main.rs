//! End-to-end tests of the real `heatseek` binary: the command line, the
//! server over HTTP on a loopback port, crash recovery, the evaluation and
//! the web page in a real browser.
//!
//! One test binary with a module per area, rather than one binary per file:
//! each binary links every dependency again (minutes of CI on two cores),
//! and the tests of one binary run side by side.

mod common;

mod bad_input;
mod browser;
mod cli;
mod crash;
mod eval;
mod faults;
mod inspect;
mod multinode;
mod server;
