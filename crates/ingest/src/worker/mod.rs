//! The worker loop over the persisted task queue.
//!
//! Tasks live in the store from the moment they are acknowledged; the worker
//! keeps only their ids in memory. At start it re-queues every unfinished
//! task (one found `processing` was interrupted by a crash and runs again:
//! ingestion is idempotent because the shape id was fixed at enqueue time).
//!
//! On a store that several processes share (PostgreSQL, [`Store::shared`])
//! the queue is the store's: each thread leases the oldest waiting task
//! ([`Store::lease_task`]), a thread of its own renews the leases this
//! process holds every third of `lease_s` (nothing else runs on it, and the
//! store gives it a connection of its own), and a task whose worker died
//! goes to another worker once its lease lapses; a task leased
//! `max_attempts` times ends `failed`. A housekeeping thread keeps the
//! library current with the other processes' writes ([`Library::follow`],
//! every `follow_ms`), reads the queue depth, tells the store how far this
//! process has followed the feed, and prunes old tasks and changes.
//!
//! A store that is away (restarting, crashed, frozen) never loses an
//! acknowledged upload: every store call of a task (reading its upload,
//! the duplicate check, the commit, recording a failure) is tried again,
//! with pauses up to 5 s, for as long as it fails
//! [`StoreError::Unavailable`](heatseek_store::StoreError::Unavailable) —
//! the computation is not repeated. Meanwhile the lease is renewed once the
//! store is back; if it lapsed and another worker took the task, this
//! result is discarded (the store refuses it) and the other worker's
//! stands. A commit whose answer was lost is recognised by the store and
//! not made twice. Only a stop gives up, leaving the task to be leased
//! again.

mod housekeeping;
mod leases;
mod retrain;
mod run;

pub use leases::LeaseRenewer;
pub use retrain::{retrain_as_task, Retrained};
pub use run::error_of;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use heatseek_mesh::LoadOptions;
use heatseek_store::{Task, TaskId, TaskKind, TaskStatus};
use serde::{Deserialize, Serialize};

use crate::admission::{AdmittedModels, MemoryBudget};
use crate::library::{Library, LibraryError};

/// Settings of the worker (`[worker]` in the configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorkerConfig {
    /// Tasks processed at once (each eigen solve uses the pipeline's threads).
    pub threads: usize,
    /// Train the first vocabulary by itself once the library holds this many
    /// shapes (0: never).
    pub auto_train_after: usize,
    /// Shared store: how long a lease on a task lasts without renewal, in
    /// seconds (a killed worker's task moves on after at most this long).
    pub lease_s: u64,
    /// Shared store: leases a task may take before it ends `failed` (a task
    /// that keeps killing its workers).
    pub max_attempts: u32,
    /// Shared store: how often an idle thread asks for a task, in ms.
    pub poll_ms: u64,
    /// Shared store: how often the other processes' writes are applied to
    /// the in-memory indexes, in ms.
    pub follow_ms: u64,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        WorkerConfig {
            threads: 1,
            auto_train_after: 20,
            lease_s: 30,
            max_attempts: 3,
            poll_ms: 500,
            follow_ms: 200,
        }
    }
}

/// Called with every task the worker finishes.
pub type Listener = Arc<dyn Fn(&Task) + Send + Sync>;

struct Inner {
    library: Arc<Library>,
    mesh: LoadOptions,
    config: WorkerConfig,
    queue: Mutex<VecDeque<TaskId>>,
    ready: Condvar,
    /// Bumped (under `queue`) whenever a task finishes or the queue drains.
    progress: Condvar,
    busy: AtomicUsize,
    stop: AtomicBool,
    retrain_pending: AtomicBool,
    finished: AtomicUsize,
    listener: Option<Listener>,
    /// The process's memory budget (see [`crate::admission`]): each ingest
    /// task reserves its estimate before it loads the model.
    budget: Option<Arc<MemoryBudget>>,
    /// The store is shared: tasks are leased from it.
    shared: bool,
    /// Shared store: tasks waiting, as last read.
    depth: AtomicUsize,
    /// Models the server admitted for tasks this worker may run.
    admitted: AdmittedModels,
}

/// Background threads processing the task queue.
pub struct Worker {
    inner: Arc<Inner>,
    threads: Mutex<Vec<JoinHandle<()>>>,
    /// Lease renewal (shared store), until the last task finished.
    leases: Mutex<Option<LeaseRenewer>>,
    /// The housekeeping thread.
    background: Mutex<Vec<JoinHandle<()>>>,
    /// Stops the background threads (after the task threads).
    stop_background: Arc<(Mutex<bool>, Condvar)>,
}

impl Worker {
    /// Re-queues unfinished tasks and starts the threads.
    pub fn start(
        library: Arc<Library>,
        mesh: LoadOptions,
        config: WorkerConfig,
        listener: Option<Listener>,
    ) -> Result<Worker, LibraryError> {
        Self::start_with_budget(library, mesh, config, listener, None)
    }

    /// [`Worker::start`] with the memory budget its tasks reserve from
    /// (shared with the server's searches).
    pub fn start_with_budget(
        library: Arc<Library>,
        mesh: LoadOptions,
        config: WorkerConfig,
        listener: Option<Listener>,
        budget: Option<Arc<MemoryBudget>>,
    ) -> Result<Worker, LibraryError> {
        let store = library.store().clone();
        let shared = store.shared();
        let mut queue = VecDeque::new();
        let mut retrain_pending = false;
        // A shared store's unfinished tasks belong to whoever leases them.
        let unfinished = if shared {
            Vec::new()
        } else {
            store.unfinished_tasks()?
        };
        for mut task in unfinished {
            if task.status == TaskStatus::Processing {
                task.status = TaskStatus::Enqueued;
                store.put_task(&task)?;
            }
            retrain_pending |= matches!(task.kind, TaskKind::Retrain(_));
            queue.push_back(task.id);
        }
        let inner = Arc::new(Inner {
            library,
            mesh,
            config: config.clone(),
            queue: Mutex::new(queue),
            ready: Condvar::new(),
            progress: Condvar::new(),
            busy: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            retrain_pending: AtomicBool::new(retrain_pending),
            finished: AtomicUsize::new(0),
            listener,
            budget,
            shared,
            depth: AtomicUsize::new(0),
            admitted: AdmittedModels::default(),
        });
        if shared {
            inner.depth.store(store.queue_depth()?, Ordering::SeqCst);
        }
        // `threads = 0`: a query node, which computes nothing in the background.
        let threads = (0..config.threads)
            .map(|i| {
                let inner = inner.clone();
                std::thread::Builder::new()
                    .name(format!("heatseek-worker-{i}"))
                    .spawn(move || {
                        if inner.shared {
                            inner.run_leased()
                        } else {
                            inner.run()
                        }
                    })
                    .expect("spawn worker thread")
            })
            .collect();
        let stop_background = Arc::new((Mutex::new(false), Condvar::new()));
        let mut background = Vec::new();
        let leases = shared.then(|| LeaseRenewer::start(store.clone(), inner.lease()));
        let (inner2, stop) = (inner.clone(), stop_background.clone());
        background.push(
            std::thread::Builder::new()
                .name("heatseek-housekeeping".into())
                .spawn(move || inner2.housekeeping(&stop))
                .expect("spawn housekeeping thread"),
        );
        Ok(Worker {
            inner,
            threads: Mutex::new(threads),
            leases: Mutex::new(leases),
            background: Mutex::new(background),
            stop_background,
        })
    }

    pub fn library(&self) -> &Arc<Library> {
        &self.inner.library
    }

    /// Hands acknowledged tasks to the threads (on a shared store they are
    /// in its queue already: the threads are only woken).
    pub fn submit(&self, tasks: &[TaskId]) {
        let mut q = self.inner.lock_queue();
        if self.inner.shared {
            self.inner.depth.fetch_add(tasks.len(), Ordering::SeqCst);
        } else {
            q.extend(tasks.iter().copied());
        }
        self.inner.ready.notify_all();
    }

    /// Hands the model admitted from an upload (its
    /// [`crate::admitted_key`]) to the threads, so that its task need not
    /// parse it again; nothing when this process runs no tasks (a query
    /// node).
    pub fn offer_admitted(&self, key: String, model: crate::Loaded) {
        if self.runs_tasks() {
            self.inner.admitted.put(key, model);
        }
    }

    /// Whether this process runs tasks (`[worker] threads` > 0).
    pub fn runs_tasks(&self) -> bool {
        self.inner.config.threads > 0
    }

    /// Tasks waiting (not counting those being processed); on a shared
    /// store, the whole queue's, as last read (every `follow_ms`).
    pub fn queue_len(&self) -> usize {
        if self.inner.shared {
            return self.inner.depth.load(Ordering::SeqCst);
        }
        self.inner.lock_queue().len()
    }

    /// Whether the queue is a shared store's (leased tasks).
    pub fn is_shared(&self) -> bool {
        self.inner.shared
    }

    /// Tasks being processed now.
    pub fn busy(&self) -> usize {
        self.inner.busy.load(Ordering::SeqCst)
    }

    /// Tasks finished since start.
    pub fn finished(&self) -> usize {
        self.inner.finished.load(Ordering::SeqCst)
    }

    /// Blocks until task `id` is finished or `timeout` passes; returns the
    /// task as stored.
    pub fn wait_for(&self, id: TaskId, timeout: Duration) -> Result<Option<Task>, LibraryError> {
        let deadline = Instant::now() + timeout;
        let store = self.inner.library.store();
        let mut q = self.inner.lock_queue();
        loop {
            match store.task(id)? {
                None => return Ok(None),
                Some(t) if t.status.is_finished() => return Ok(Some(t)),
                Some(t) => {
                    let now = Instant::now();
                    if now >= deadline {
                        return Ok(Some(t));
                    }
                    // Woken by every finished task; the timeout bounds a
                    // missed wake-up.
                    let wait = (deadline - now).min(Duration::from_millis(200));
                    q = self
                        .inner
                        .progress
                        .wait_timeout(q, wait)
                        .unwrap_or_else(|e| e.into_inner())
                        .0;
                }
            }
        }
    }

    /// Blocks until the queue is empty and no task is being processed.
    pub fn wait_idle(&self) {
        let mut q = self.inner.lock_queue();
        while !(q.is_empty()
            && self.inner.busy.load(Ordering::SeqCst) == 0
            && (!self.inner.shared || self.inner.depth.load(Ordering::SeqCst) == 0))
        {
            q = self
                .inner
                .progress
                .wait_timeout(q, Duration::from_millis(200))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Stops taking tasks, lets the ones being processed finish, and joins
    /// the threads. Tasks still queued stay `enqueued` in the store and run
    /// at the next start.
    pub fn shutdown(&self) {
        self.inner.stop.store(true, Ordering::SeqCst);
        self.inner.ready.notify_all();
        let threads = std::mem::take(&mut *self.threads.lock().unwrap_or_else(|e| e.into_inner()));
        for t in threads {
            let _ = t.join();
        }
        // Leases are renewed until the last task is finished.
        self.leases.lock().unwrap_or_else(|e| e.into_inner()).take();
        let (flag, cv) = &*self.stop_background;
        *flag.lock().unwrap_or_else(|e| e.into_inner()) = true;
        cv.notify_all();
        let background =
            std::mem::take(&mut *self.background.lock().unwrap_or_else(|e| e.into_inner()));
        for h in background {
            let _ = h.join();
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl Inner {
    pub(super) fn lock_queue(&self) -> std::sync::MutexGuard<'_, VecDeque<TaskId>> {
        self.queue.lock().unwrap_or_else(|e| e.into_inner())
    }
}
