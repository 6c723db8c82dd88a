//! Running tasks: the local queue's loop and the shared store's leased
//! loop, one task to its end, and trying store calls again while the store
//! is away.

use std::panic::AssertUnwindSafe;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use heatseek_mesh::{Format, Input};
use heatseek_store::{
    now_ms, DuplicatePolicy, RetrainTask, Stage, Store, Task, TaskError, TaskId, TaskKind,
    TaskStatus, VocabularyRecord,
};

use super::Inner;
use crate::admission::{job_estimate, job_estimate_of};
use crate::library::{Committed, LibraryError};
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

thread_local! {
    /// Milliseconds the current task's lease took (shared store), for its log line.
    static LEASE_MS: std::cell::Cell<f64> = const { std::cell::Cell::new(0.0) };
}

impl Inner {
    pub(super) fn run(&self) {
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

    pub(super) fn lease(&self) -> Duration {
        Duration::from_secs(self.config.lease_s.max(1))
    }

    /// A thread's loop over a shared store's queue: lease, run, repeat;
    /// asks again every `poll_ms` when nothing is waiting.
    pub(super) fn run_leased(&self) {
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

    /// Commits a computed shape: the library prepares it under its writer
    /// lock, this worker finishes the task in the store (one transaction),
    /// the library takes the shape into its indexes. A vocabulary switched
    /// by another process meanwhile is followed and the commit made again.
    fn commit(&self, task: &mut Task, p: &Processed) -> Result<Committed, LibraryError> {
        let store = self.library.store();
        for round in 0.. {
            let prepared = self.library.prepare_commit(task, p, &self.mesh)?;
            crate::fault::point("commit.before");
            match store.finish_ingest(task, prepared.shape.as_ref()) {
                Err(heatseek_store::StoreError::StaleVocabulary { .. }) if round < 10 => {
                    drop(prepared);
                    self.library.catch_up()?;
                }
                Err(e) => return Err(e.into()),
                Ok(()) => {
                    crate::fault::point("commit.stored");
                    return prepared.apply();
                }
            }
        }
        unreachable!("the loop returns")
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
        let params = self.library.params();
        // reserve before loading: a task waits for memory as long as it
        // takes (others free it as they end)
        let reserve = |want: u64| self.budget.as_ref().map(|b| b.acquire(want, Duration::MAX));
        let key = crate::admitted_key(
            &ingest.upload,
            ingest.format.as_deref(),
            ingest.file_name.as_deref(),
            &ingest.name,
        );
        let (model, _memory) = match self.admitted.take(&key) {
            // admitted by this process's server: parsed already, with the
            // same options
            Some(model) => (
                model,
                reserve(job_estimate(ingest.upload_bytes as usize, params)),
            ),
            None => {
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
                let memory = reserve(job_estimate_of(&input, &self.mesh, params));
                (load_model(&input, &self.mesh)?, memory)
            }
        };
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
                        let committed =
                            self.persist(task.id, "commit", || self.commit(&mut task, &p))?;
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
                let (t, result) = record_retrain(task, result, start);
                task = t;
                match result {
                    Ok(v) => tracing::info!(
                        task = task.id,
                        vocabulary = v.version,
                        words = v.vocabulary.words(),
                        shapes = v.trained_on,
                        ms = format!("{:.1}", start.elapsed().as_secs_f64() * 1e3),
                        "vocabulary switched"
                    ),
                    Err(e) if e.is_transient() => return Err(e),
                    Err(e) => tracing::warn!(task = task.id, error = %e, "retrain failed"),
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

/// A retrain task ended with `result` (started at `start`): its status,
/// timing, and vocabulary or error; the result is handed back. A transient
/// error (the store away) leaves the task as it was.
pub(super) fn record_retrain(
    mut task: Task,
    result: Result<Arc<VocabularyRecord>, LibraryError>,
    start: Instant,
) -> (Task, Result<Arc<VocabularyRecord>, LibraryError>) {
    if matches!(&result, Err(e) if e.is_transient()) {
        return (task, result);
    }
    task.finished_ms = Some(now_ms());
    task.stages = vec![Stage {
        name: "retrain".into(),
        ms: start.elapsed().as_secs_f64() * 1e3,
    }];
    match &result {
        Ok(v) => {
            task.status = TaskStatus::Succeeded;
            task.vocabulary = Some(v.version);
        }
        Err(e) => {
            task.status = TaskStatus::Failed;
            task.error = Some(error_of(e));
        }
    }
    (task, result)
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
