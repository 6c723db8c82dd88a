//! `heatseek`: the command-line front of the heatseek shape search engine.
//!
//! A thin binary over the library crates: each subcommand parses its flags
//! and calls into them.
//!
//! ```text
//! heatseek inspect FILE… [--json]                      load meshes, print their statistics and repairs
//! heatseek bench eigen MESH… [--k 200] [--threads N]   time and verify the eigensolver
//! ```

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
mod config;
mod inspect;

#[derive(Parser)]
#[command(
    name = "heatseek",
    version,
    about = "Search engine for 3D shapes (Shape Google: heat kernel signatures, bags of geometric words)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Load mesh files and report format, size, topology and what repair changed.
    Inspect(inspect::Args),
    /// Benchmarks of the numeric core.
    #[command(subcommand)]
    Bench(bench::Bench),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect(args) => inspect::run(&args),
        Command::Bench(b) => bench::run(&b),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("heatseek: {e:#}");
            ExitCode::from(2)
        }
    }
}
