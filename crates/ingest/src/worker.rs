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

use std::collections::VecDeque;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use heatseek_mesh::{Format, Input, LoadOptions};
use heatseek_store::{
    now_ms, DuplicatePolicy, RetrainTask, Stage, Store, Task, TaskError, TaskId, TaskKind,
    TaskStatus,
};
use serde::{Deserialize, Serialize};

use crate::admission::{job_estimate_of, MemoryBudget};
use crate::library::{Committed, Library, LibraryError};
use crate::pipeline::{load_model, process_loaded, Processed};

/// How far an ingest task got before its commit.
enum Outcome {
    Processed(Box<Processed>),
    /// Loaded, found to repeat a stored shape, and asked to skip: stopped
    /// before the eigen solve.
    Duplicate {
        of: u64,
        stages: Vec<Stage>,
    },
}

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

/// How often finished tasks and applied changes are pruned (`[store]
/// tasks_retention_s`, `changes_retention_s`); the first time a minute
/// after start.
const PRUNE_EVERY: Duration = Duration::from_secs(60);

thread_local! {
    /// Milliseconds the current task's lease took (shared store), for its log line.
    static LEASE_MS: std::cell::Cell<f64> = const { std::cell::Cell::new(0.0) };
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
}

/// Background threads processing the task queue.
pub struct Worker {
    inner: Arc<Inner>,
    threads: Mutex<Vec<JoinHandle<()>>>,
    /// The lease renewal and housekeeping threads.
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
        if shared {
            let (inner, stop) = (inner.clone(), stop_background.clone());
            background.push(
                std::thread::Builder::new()
                    .name("heatseek-leases".into())
                    .spawn(move || inner.renew_leases(&stop))
                    .expect("spawn lease thread"),
            );
        }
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
    fn lock_queue(&self) -> std::sync::MutexGuard<'_, VecDeque<TaskId>> {
        self.queue.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn run(&self) {
        loop {
            let id = {
                let mut q = self.lock_queue();
                loop {
                    if self.stop.load(Ordering::SeqCst) {
                        return;
                    }
                    if let Some(id) = q.pop_front() {
                        self.busy.fetch_add(1, Ordering::SeqCst);
                        break id;
                    }
                    q = self.ready.wait(q).unwrap_or_else(|e| e.into_inner());
                }
            };
            let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| self.run_task(id)));
            self.report(id, outcome);
        }
    }

    /// What a finished task tells the log and the listener; the task
    /// no longer counts as busy.
    fn report(&self, id: TaskId, outcome: std::thread::Result<Result<Option<Task>, LibraryError>>) {
        match outcome {
            Ok(Ok(Some(task))) => {
                if let Some(l) = &self.listener {
                    l(&task);
                }
            }
            Ok(Ok(None)) => {}
            Ok(Err(LibraryError::Store(heatseek_store::StoreError::LeaseLost(_)))) => {
                tracing::warn!(
                    task = id,
                    "the task's lease lapsed before it finished (another worker took it): \
                     this result is discarded"
                )
            }
            Ok(Err(e)) if e.is_transient() => tracing::warn!(
                task = id,
                error = %e,
                "stopping while the store is unavailable: the task is left unfinished, to be \
                 taken again (its lease lapses, or the next start re-queues it)"
            ),
            Ok(Err(e)) => tracing::error!(task = id, error = %e, "task could not be recorded"),
            Err(_) => tracing::error!(task = id, "task panicked"),
        }
        self.finished.fetch_add(1, Ordering::SeqCst);
        let _q = self.lock_queue();
        self.busy.fetch_sub(1, Ordering::SeqCst);
        self.progress.notify_all();
    }

    fn lease(&self) -> Duration {
        Duration::from_secs(self.config.lease_s.max(1))
    }

    /// A thread's loop over a shared store's queue: lease, run, repeat;
    /// asks again every `poll_ms` when nothing is waiting.
    fn run_leased(&self) {
        let store = self.library.store().clone();
        let poll = Duration::from_millis(self.config.poll_ms.max(10));
        loop {
            if self.stop.load(Ordering::SeqCst) {
                return;
            }
            let leased = {
                // counted busy before the lease, so that a shutdown waits
                let _q = self.lock_queue();
                self.busy.fetch_add(1, Ordering::SeqCst);
                drop(_q);
                let t = Instant::now();
                let leased = store.lease_task(self.lease(), self.config.max_attempts.max(1));
                LEASE_MS.with(|c| c.set(t.elapsed().as_secs_f64() * 1e3));
                leased
            };
            let task = match leased {
                Ok(l) => {
                    for t in &l.abandoned {
                        tracing::error!(
                            task = t.id,
                            attempts = t.attempts,
                            error = t.error.as_ref().map(|e| e.message.as_str()).unwrap_or(""),
                            "task abandoned"
                        );
                        if let Some(listener) = &self.listener {
                            listener(t);
                        }
                    }
                    l.task
                }
                Err(e) => {
                    tracing::warn!(error = %e, "cannot lease a task; retrying");
                    None
                }
            };
            match task {
                Some(task) => {
                    let id = task.id;
                    let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| self.execute(task)));
                    self.report(id, outcome);
                }
                None => {
                    let q = self.lock_queue();
                    self.busy.fetch_sub(1, Ordering::SeqCst);
                    self.progress.notify_all();
                    if self.stop.load(Ordering::SeqCst) {
                        return;
                    }
                    let _ = self.ready.wait_timeout(q, poll);
                }
            }
        }
    }

    /// Waits `d`, or until `stop` is set; returns whether it was.
    fn pause(stop: &(Mutex<bool>, Condvar), d: Duration) -> bool {
        let (flag, cv) = stop;
        let stopped = flag.lock().unwrap_or_else(|e| e.into_inner());
        if *stopped {
            return true;
        }
        *cv.wait_timeout(stopped, d)
            .unwrap_or_else(|e| e.into_inner())
            .0
    }

    /// Renews this process's leases every third of `lease_s`, until `stop`
    /// (after the last task finished). Nothing else runs on this thread.
    fn renew_leases(&self, stop: &(Mutex<bool>, Condvar)) {
        let store = self.library.store().clone();
        let every = self.lease() / 3;
        while !Self::pause(stop, every) {
            match store.renew_leases(self.lease()) {
                Ok(lost) => {
                    for id in lost {
                        tracing::warn!(
                            task = id,
                            "lost the lease on a task being processed (it lapsed and another \
                             worker took it): this process's result will be discarded"
                        );
                    }
                }
                Err(e) => tracing::warn!(error = %e, "cannot renew leases"),
            }
        }
    }

    /// Follows the other processes' writes and reads the queue depth every
    /// `follow_ms` (shared store), tells the store how far this process has
    /// followed every 2 s, prunes old tasks and changes every minute; until
    /// `stop`.
    fn housekeeping(&self, stop: &(Mutex<bool>, Condvar)) {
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
            if Self::pause(stop, tick) {
                return;
            }
        }
    }

    /// Runs one task to its end and records it; `None` if it is gone or
    /// already finished.
    fn run_task(&self, id: TaskId) -> Result<Option<Task>, LibraryError> {
        match self.library.store().claim_task(id, self.lease())? {
            Some(task) => self.execute(task),
            None => Ok(None),
        }
    }

    /// Runs `op` until it succeeds or fails for another reason than the
    /// store being away (see the module): pauses of 0.1 s doubling to 5 s
    /// between tries. Gives up only when the worker stops.
    fn persist<T>(
        &self,
        task: TaskId,
        what: &str,
        mut op: impl FnMut() -> Result<T, LibraryError>,
    ) -> Result<T, LibraryError> {
        let started = Instant::now();
        let mut pause = Duration::from_millis(100);
        let mut tries = 0u32;
        loop {
            match op() {
                Err(e) if e.is_transient() && !self.stop.load(Ordering::SeqCst) => {
                    tries += 1;
                    if tries == 1 || tries.is_multiple_of(12) {
                        tracing::warn!(task, what, tries, error = %e,
                            "the store is unavailable; trying again");
                    }
                    let q = self.lock_queue();
                    let _ = self.ready.wait_timeout(q, pause);
                    pause = (pause * 2).min(Duration::from_secs(5));
                }
                r => {
                    if tries > 0 && r.is_ok() {
                        tracing::info!(
                            task,
                            what,
                            tries,
                            after_s = format!("{:.1}", started.elapsed().as_secs_f64()),
                            "the store answered again"
                        );
                    }
                    return r;
                }
            }
        }
    }

    /// Loads an ingest task's model and computes its record (or finds it a
    /// duplicate to skip), reading the store for its upload and the
    /// duplicate check.
    fn compute(
        &self,
        ingest: &heatseek_store::IngestTask,
        fetch_ms: &std::cell::Cell<f64>,
    ) -> Result<Outcome, LibraryError> {
        let store = self.library.store();
        let t = Instant::now();
        let bytes = store.upload(&ingest.upload);
        fetch_ms.set(t.elapsed().as_secs_f64() * 1e3);
        let bytes = bytes?.ok_or_else(|| {
            heatseek_store::StoreError::NotFound(format!("upload {}", ingest.upload))
        })?;
        let format = ingest
            .format
            .as_deref()
            .and_then(|f| f.parse::<Format>().ok());
        let input = Input {
            bytes: &bytes,
            name: ingest.file_name.as_deref().or(Some(ingest.name.as_str())),
            format,
            folder: None,
        };
        // reserve before loading: a task waits for memory as long as it
        // takes (others free it as they end)
        let want = job_estimate_of(&input, &self.mesh, self.library.params());
        let _memory = self.budget.as_ref().map(|b| b.acquire(want, Duration::MAX));
        let model = load_model(&input, &self.mesh)?;
        if ingest.on_duplicate == DuplicatePolicy::Skip {
            let of = self
                .library
                .duplicate_of(&model.loaded.mesh, &model.digest, &self.mesh)?
                .filter(|&of| of != ingest.shape);
            if let Some(of) = of {
                return Ok(Outcome::Duplicate {
                    of,
                    stages: model.stages,
                });
            }
        }
        Ok(Outcome::Processed(Box::new(process_loaded(
            model,
            self.library.params(),
        )?)))
    }

    /// Runs a task marked `processing` (and, on a shared store, leased) to
    /// its end and records it.
    fn execute(&self, mut task: Task) -> Result<Option<Task>, LibraryError> {
        let store = self.library.store().clone();
        let start = Instant::now();
        let fetch_ms = std::cell::Cell::new(0.0);
        match task.kind.clone() {
            TaskKind::Ingest(ingest) => {
                crate::fault::point("task.leased");
                // A store that is away costs only the load again, never the
                // eigen solve (the last step, which reads nothing).
                let processed = self.persist(task.id, "compute", || {
                    std::panic::catch_unwind(AssertUnwindSafe(|| self.compute(&ingest, &fetch_ms)))
                        .unwrap_or_else(|_| {
                            Err(LibraryError::Training(
                                "internal error: the pipeline panicked".into(),
                            ))
                        })
                });
                match processed {
                    Ok(Outcome::Duplicate { of, stages }) => {
                        task.stages = stages;
                        task.status = TaskStatus::Succeeded;
                        task.finished_ms = Some(now_ms());
                        task.duplicate_of = Some(of);
                        self.persist(task.id, "record", || Ok(store.finish_ingest(&task, None)?))?;
                        tracing::info!(task = task.id, name = %ingest.name, duplicate_of = of,
                            "skipped: the same mesh as a stored shape");
                    }
                    Ok(Outcome::Processed(p)) => {
                        task.stages = p.stages.clone();
                        task.status = TaskStatus::Succeeded;
                        task.finished_ms = Some(now_ms());
                        // The stored task holds the pipeline's stages; the
                        // commit (encoding under the current vocabulary and
                        // the acknowledged write) is timed in the log line.
                        let t = Instant::now();
                        let committed = self.persist(task.id, "commit", || {
                            self.library.commit(&mut task, &p, &self.mesh)
                        })?;
                        let commit_ms = t.elapsed().as_secs_f64() * 1e3;
                        match committed {
                            Committed::Skipped { duplicate_of } => tracing::info!(
                                task = task.id,
                                name = %ingest.name,
                                duplicate_of,
                                "skipped: the same mesh as a stored shape"
                            ),
                            Committed::Stored(_) => tracing::info!(
                                task = task.id,
                                shape = ingest.shape,
                                name = %ingest.name,
                                vertices = p.stats.vertices,
                                duplicate_of = task.duplicate_of,
                                stages = %stage_line(&task.stages),
                                commit_ms = format!("{commit_ms:.1}"),
                                fetch_ms = format!("{:.1}", fetch_ms.get()),
                                lease_ms = format!("{:.1}", if self.shared { LEASE_MS.with(|c| c.get()) } else { 0.0 }),
                                total_ms = format!("{:.1}", start.elapsed().as_secs_f64() * 1e3),
                                "ingested"
                            ),
                        }
                        if let Err(e) = self.maybe_auto_train(&store) {
                            tracing::warn!(error = %e, "cannot enqueue the first vocabulary's training");
                        }
                    }
                    Err(e) if e.is_transient() => return Err(e),
                    Err(e) => {
                        task.status = TaskStatus::Failed;
                        task.finished_ms = Some(now_ms());
                        task.error = Some(error_of(&e));
                        self.persist(task.id, "record", || Ok(store.finish_ingest(&task, None)?))?;
                        tracing::warn!(task = task.id, name = %ingest.name, error = %e, "ingest failed");
                    }
                }
            }
            TaskKind::Retrain(request) => {
                let result = self.persist(task.id, "retrain", || self.library.retrain(&request));
                self.retrain_pending.store(false, Ordering::SeqCst);
                task.finished_ms = Some(now_ms());
                task.stages = vec![Stage {
                    name: "retrain".into(),
                    ms: start.elapsed().as_secs_f64() * 1e3,
                }];
                match result {
                    Ok(v) => {
                        task.status = TaskStatus::Succeeded;
                        task.vocabulary = Some(v.version);
                        tracing::info!(
                            task = task.id,
                            vocabulary = v.version,
                            words = v.vocabulary.words(),
                            shapes = v.trained_on,
                            ms = format!("{:.1}", start.elapsed().as_secs_f64() * 1e3),
                            "vocabulary switched"
                        );
                    }
                    Err(e) if e.is_transient() => return Err(e),
                    Err(e) => {
                        task.status = TaskStatus::Failed;
                        task.error = Some(error_of(&e));
                        tracing::warn!(task = task.id, error = %e, "retrain failed");
                    }
                }
                self.persist(task.id, "record", || Ok(store.put_task(&task)?))?;
            }
        }
        Ok(Some(task))
    }

    fn maybe_auto_train(&self, store: &Arc<dyn Store>) -> Result<(), LibraryError> {
        let n = self.config.auto_train_after;
        if n == 0 || self.library.vocabulary().is_some() || self.library.len() < n {
            return Ok(());
        }
        if self.retrain_pending.swap(true, Ordering::SeqCst) {
            return Ok(());
        }
        // On a shared store another process may have asked already.
        let task = if self.shared {
            match store.enqueue_retrain_unless_pending(RetrainTask::default())? {
                Some(t) => t,
                None => return Ok(()),
            }
        } else {
            store.enqueue_retrain(RetrainTask::default())?
        };
        tracing::info!(
            task = task.id,
            shapes = self.library.len(),
            "training the first vocabulary"
        );
        let mut q = self.lock_queue();
        if !self.shared {
            q.push_back(task.id);
        }
        self.ready.notify_all();
        Ok(())
    }
}

fn stage_line(stages: &[Stage]) -> String {
    stages
        .iter()
        .map(|s| format!("{}={:.1}ms", s.name, s.ms))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The stable code and message of a failed task.
pub fn error_of(e: &LibraryError) -> TaskError {
    TaskError {
        code: crate::error_code(e).to_string(),
        message: e.to_string(),
    }
}
