//! `heatseek worker [--config FILE] [--data DIR]`: a process that only
//! ingests. It takes tasks from the store's queue with the `[worker]`
//! settings (on PostgreSQL: leased, shared with every other worker and
//! query node), logs a health line every `health_s` seconds, and stops on
//! SIGTERM or SIGINT: it takes no new task, finishes the ones it holds
//! (renewing their leases meanwhile), and exits 0. A second signal exits at
//! once; the tasks it held then go to another worker when their leases lapse.
//! It holds no search index (`Library::open_for_ingest`): under a kilobyte
//! a shape instead of 6.6 KB.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

use heatseek_ingest::{MemoryBudget, Worker};

use crate::ingest::{open_library_for_ingest, StoreArgs};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    store: StoreArgs,
    /// Seconds between health lines in the log.
    #[arg(long, default_value_t = 30)]
    health_s: u64,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let config = args.store.config()?;
    if config.worker.threads == 0 {
        anyhow::bail!("worker.threads is 0: a worker with no threads would never ingest");
    }
    // The query nodes hold the search indexes; a worker needs the
    // vocabulary and the shapes' digests only.
    let library = open_library_for_ingest(&config)?;
    let shared = library.store().shared();
    if !shared {
        tracing::warn!(
            "the store is the embedded sled store of {}: this worker is its only user (use \
             [store] url = \"postgres://…\" to share a queue between processes)",
            config.data.display()
        );
    }
    let memory = MemoryBudget::new(config.server.budget_bytes());
    let worker = Arc::new(Worker::start_with_budget(
        library.clone(),
        config.mesh.clone(),
        config.worker.clone(),
        None,
        Some(memory.clone()),
    )?);
    tracing::info!(
        store = %library.store().location(),
        shared,
        threads = config.worker.threads,
        shapes = library.len(),
        memory_budget_mib = memory.total() >> 20,
        "worker started"
    );
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let started = Instant::now();
    let every = Duration::from_secs(args.health_s.max(1));
    runtime.block_on(async {
        let signal = heatseek_server::shutdown_signal();
        tokio::pin!(signal);
        let mut tick = tokio::time::interval(every);
        tick.tick().await;
        loop {
            tokio::select! {
                _ = &mut signal => break,
                _ = tick.tick() => {
                    let store = library.store().availability();
                    let feed = library.feed_status();
                    let healthy = store.reachable && feed.stuck.is_none();
                    tracing::info!(
                        up_s = started.elapsed().as_secs(),
                        processing = worker.busy(),
                        finished = worker.finished(),
                        queue = worker.queue_len(),
                        shapes = library.len(),
                        feed = feed.position,
                        feed_lag = feed.lag_changes,
                        store_reachable = store.reachable,
                        stuck = feed.stuck.as_ref().map(|s| s.change.as_str()).unwrap_or(""),
                        "{}",
                        if healthy { "worker healthy" } else { "worker degraded" }
                    )
                }
            }
        }
    });
    tracing::info!(
        processing = worker.busy(),
        "stopping: finishing the tasks held"
    );
    // A second signal while the held tasks finish: exit now.
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        rt.block_on(heatseek_server::shutdown_signal());
        tracing::warn!("second signal: exiting without finishing");
        std::process::exit(130);
    });
    worker.shutdown();
    library.store().flush()?;
    tracing::info!(finished = worker.finished(), "worker stopped");
    Ok(ExitCode::SUCCESS)
}
