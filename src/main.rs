//! `heatseek`: the command-line front of the heatseek shape search engine.
//!
//! A thin binary over the library crates: each subcommand parses its flags
//! and calls into them.
//!
//! ```text
//! heatseek inspect FILE… [--json]                      load meshes, print their statistics and repairs
//! heatseek serve [--data DIR] [--bind ADDR:PORT]       the HTTP query service and ingest worker
//! heatseek worker [--config FILE] [--data DIR]         only ingest, from a shared (PostgreSQL) queue
//! heatseek ingest PATH… [--data DIR] [--json]         bulk ingest files and folders, train at the end
//! heatseek retrain [--data DIR] [--words V]            train a new vocabulary and switch to it
//! heatseek eval DIR [--methods ssbof,bof,shapedna] [--out REPORT]   the paper's tables and ROC curves
//! heatseek eval --make-benchmark BASE_DIR --out BENCH_DIR              a SHREC'10-style benchmark
//! heatseek search MODEL [--k 10] [--method M] [--json] (--data DIR | --server URL)
//! heatseek bench eigen MESH… [--k 200] [--threads N]   time and verify the eigensolver
//! heatseek bench store --data DIR | --synthetic N      record sizes, re-encoding rate, index load
//! ```
//!
//! Logs go to stderr, filtered by `HEATSEEK_LOG` (tracing's env-filter
//! syntax, default `warn`).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
mod bench_extrinsic;
mod bench_radii;
mod bench_store;
mod benchmark_cmd;
mod config;
mod eval;
mod ingest;
mod inspect;
mod remote;
mod search;
mod serve;
mod worker;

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
    /// Run the HTTP query service and the ingest worker.
    Serve(serve::Args),
    /// Only ingest: take tasks from the store's queue (shared with other
    /// processes when the store is PostgreSQL) until SIGTERM.
    Worker(worker::Args),
    /// Load mesh files and report format, size, topology and what repair changed.
    Inspect(inspect::Args),
    /// Bulk ingest mesh files and folders into the store (through the task
    /// queue), then train the vocabulary.
    Ingest(ingest::Args),
    /// Train a new vocabulary from the stored summaries and switch to it.
    Retrain(ingest::RetrainArgs),
    /// The library's nearest shapes to a model (offline or through a server).
    Search(search::Args),
    /// The paper's evaluation on a labelled library (or, with
    /// --make-benchmark, build a benchmark).
    Eval(eval::Args),
    /// Benchmarks of the numeric core.
    #[command(subcommand)]
    Bench(bench::Bench),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(
        if matches!(cli.command, Command::Serve(_) | Command::Worker(_)) {
            "info"
        } else {
            "warn"
        },
    );
    let result = match cli.command {
        Command::Serve(args) => serve::run(&args),
        Command::Worker(args) => worker::run(&args),
        Command::Inspect(args) => inspect::run(&args),
        Command::Ingest(args) => match &args.server {
            Some(url) => ingest::collect(&args.paths).and_then(|f| remote::ingest(&args, url, &f)),
            None => ingest::run(&args),
        },
        Command::Retrain(args) => ingest::retrain(&args),
        Command::Search(args) => search::run(&args),
        Command::Eval(args) => eval::run(&args),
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

/// Structured logs on stderr; `HEATSEEK_LOG` overrides the default level.
fn init_logging(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("HEATSEEK_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}
