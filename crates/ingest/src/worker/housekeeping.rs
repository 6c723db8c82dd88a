//! A worker's housekeeping thread: following the feed, the queue depth,
//! heartbeats, pruning.

use std::sync::atomic::Ordering;
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use super::leases::pause;
use super::Inner;

/// How often finished tasks and applied changes are pruned (`[store]
/// tasks_retention_s`, `changes_retention_s`); the first time a minute
/// after start.
const PRUNE_EVERY: Duration = Duration::from_secs(60);

impl Inner {
    /// Follows the other processes' writes and reads the queue depth every
    /// `follow_ms` (shared store), tells the store how far this process has
    /// followed every 2 s, prunes old tasks and changes every minute; until
    /// `stop`.
    pub(super) fn housekeeping(&self, stop: &(Mutex<bool>, Condvar)) {
        let store = self.library.store().clone();
        let tick = Duration::from_millis(self.config.follow_ms.clamp(10, 5000));
        let node = store.node_name();
        let role = if self.library.has_indexes() {
            "query"
        } else {
            "worker"
        };
        let (mut beat, mut pruned) = (None::<Instant>, Instant::now());
        // Failures are logged when they start, every 30 s while they last,
        // and when they end.
        let mut failing: Option<(Instant, Instant)> = None;
        loop {
            if self.shared {
                let followed = self.library.follow().map(|_| ()).and_then(|()| {
                    let n = store.queue_depth()?;
                    if self.depth.swap(n, Ordering::SeqCst) != n {
                        let _q = self.lock_queue();
                        self.progress.notify_all();
                    }
                    if beat.is_none_or(|b| b.elapsed() >= Duration::from_secs(2)) {
                        store.heartbeat(&node, role, self.library.feed_position())?;
                        beat = Some(Instant::now());
                    }
                    Ok(())
                });
                match (followed, &mut failing) {
                    (Ok(()), Some((since, _))) => {
                        tracing::info!(
                            after_s = format!("{:.1}", since.elapsed().as_secs_f64()),
                            "following the store's change feed again"
                        );
                        failing = None;
                    }
                    (Ok(()), None) => {}
                    (Err(e), None) => {
                        tracing::warn!(error = %e, "cannot follow the store's change feed");
                        failing = Some((Instant::now(), Instant::now()));
                    }
                    (Err(e), Some((since, logged))) => {
                        if logged.elapsed() >= Duration::from_secs(30) {
                            *logged = Instant::now();
                            tracing::warn!(error = %e, for_s = since.elapsed().as_secs(),
                                "still cannot follow the store's change feed");
                        }
                    }
                }
            }
            if pruned.elapsed() >= PRUNE_EVERY {
                pruned = Instant::now();
                match store.prune() {
                    Ok(p) if p.tasks + p.changes + p.nodes > 0 => tracing::info!(
                        tasks = p.tasks,
                        changes = p.changes,
                        nodes = p.nodes,
                        "pruned the store"
                    ),
                    Ok(_) => {}
                    Err(e) => tracing::warn!(error = %e, "cannot prune the store"),
                }
            }
            if pause(stop, tick) {
                return;
            }
        }
    }
}
