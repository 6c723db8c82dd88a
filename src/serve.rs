//! `heatseek serve [--config FILE] [--data DIR] [--bind ADDR:PORT]`: the
//! HTTP query service and the ingest worker, over the store in `--data`.
//! Prints `heatseek listening on http://ADDR` on stdout once it accepts
//! connections; stops gracefully on SIGINT or SIGTERM (requests in flight
//! finish, the task being processed finishes, queued tasks stay queued in
//! the store and run at the next start).

use std::io::Write as _;
use std::process::ExitCode;
use std::sync::Arc;

use heatseek_ingest::Worker;
use heatseek_server::{serve, shutdown_signal, Metrics, Service};

use crate::ingest::{open_library_serving, StoreArgs};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    store: StoreArgs,
    /// Address and port to listen on (default 127.0.0.1:7878; port 0 picks a
    /// free one).
    #[arg(long)]
    bind: Option<String>,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let mut config = args.store.config()?;
    if let Some(b) = &args.bind {
        config.server.bind = b.clone();
    }
    let library = open_library_serving(&config)?;
    let stats = library.stats();
    tracing::info!(
        data = %config.data.display(),
        shapes = stats.shapes,
        vocabulary = ?stats.vocabulary,
        load_ms = format!("{:.1}", stats.load_ms),
        "library loaded"
    );
    if config.worker.threads == 0 {
        tracing::info!(
            shared = library.store().shared(),
            "worker.threads = 0: a query node; uploads are queued for other processes' workers"
        );
    }
    // Shapes stored before heatseek computed extrinsic descriptors get them
    // from their kept uploads while searches answer.
    heatseek_ingest::spawn_describer(&library, config.mesh.clone())?;
    let metrics = Arc::new(Metrics::new());
    let listener = {
        let m = metrics.clone();
        Arc::new(move |t: &heatseek_store::Task| m.observe_task(t)) as heatseek_ingest::Listener
    };
    let memory = heatseek_ingest::MemoryBudget::new(config.server.budget_bytes());
    tracing::info!(
        memory_budget_mib = memory.total() >> 20,
        "memory budget of model-loading jobs"
    );
    let worker = Arc::new(Worker::start_with_budget(
        library.clone(),
        config.mesh.clone(),
        config.worker.clone(),
        Some(listener),
        Some(memory.clone()),
    )?);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let service = Service {
        config: config.server.clone(),
        library: library.clone(),
        worker: worker.clone(),
        mesh: config.mesh.clone(),
        metrics,
        auto_train_after: config.worker.auto_train_after,
        memory,
    };
    runtime.block_on(serve(
        service,
        |addr| {
            println!("heatseek listening on http://{addr}");
            let _ = std::io::stdout().flush();
            tracing::info!(%addr, "listening");
        },
        shutdown_signal(),
    ))?;
    worker.shutdown();
    // A later start takes the radii instead of computing them.
    if let Err(e) = library.checkpoint_radii() {
        tracing::warn!(error = %e, "the radii could not be checkpointed");
    }
    library.store().flush()?;
    tracing::info!("stopped");
    Ok(ExitCode::SUCCESS)
}
