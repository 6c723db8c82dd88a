//! A retrain run as a recorded task on the calling thread: `heatseek
//! retrain`, and `heatseek ingest` at its end. Enqueued (acknowledged),
//! claimed (leased on a shared store, and renewed while it runs), then
//! recorded succeeded or failed, as a worker records one; a crash leaves it
//! `processing`, and the next worker runs it again. While another retrain
//! runs (one at a time) the claim waits; a worker may then take this task,
//! and its result is reported.

use std::sync::Arc;
use std::time::{Duration, Instant};

use heatseek_store::{RetrainTask, TaskId, TaskStatus, VocabularyRecord, VocabularyVersion};

use super::leases::LeaseRenewer;
use super::run::record_retrain;
use crate::library::{Library, LibraryError};

/// What [`retrain_as_task`] did.
#[derive(Debug)]
pub enum Retrained {
    /// Trained and switched here.
    Here {
        task: TaskId,
        record: Arc<VocabularyRecord>,
    },
    /// Another process ran the task (it took it over while this one waited).
    ByAnother {
        task: TaskId,
        vocabulary: VocabularyVersion,
    },
}

/// Runs `request` as a task (see the module); `on_step` hears the task id
/// and each step of [`Library::retrain_with_hook`] (`trained`, `encoded`,
/// `switched`). `lease`: `[worker] lease_s`.
pub fn retrain_as_task(
    library: &Library,
    request: RetrainTask,
    lease: Duration,
    on_step: &mut dyn FnMut(TaskId, &str),
) -> Result<Retrained, LibraryError> {
    let store = library.store().clone();
    let queued = store.enqueue_retrain(request.clone())?;
    let mut waiting = false;
    let task = loop {
        if let Some(t) = store.claim_task(queued.id, lease)? {
            break t;
        }
        match store.task(queued.id)? {
            None => {
                return Err(heatseek_store::StoreError::NotFound(format!(
                    "retrain task {}",
                    queued.id
                ))
                .into())
            }
            Some(t) if t.status == TaskStatus::Succeeded => {
                library.catch_up()?;
                return Ok(Retrained::ByAnother {
                    task: t.id,
                    vocabulary: t.vocabulary.unwrap_or(0),
                });
            }
            Some(t) if t.status == TaskStatus::Failed => {
                return Err(LibraryError::Training(format!(
                    "retrain task {} failed in another process: {}",
                    t.id,
                    t.error.map(|e| e.message).unwrap_or_default()
                )))
            }
            Some(_) => {}
        }
        if !waiting {
            waiting = true;
            tracing::warn!(
                task = queued.id,
                "another retrain is running (one at a time): waiting for it"
            );
        }
        // The other retrain takes minutes; asking twice a second is plenty.
        std::thread::sleep(Duration::from_millis(500));
    };
    let renewer = store
        .shared()
        .then(|| LeaseRenewer::start(store.clone(), lease));
    let start = Instant::now();
    let result = library.retrain_with_hook(&request, &mut |step| {
        on_step(task.id, step);
        crate::fault::point(&format!("retrain.{step}"));
    });
    drop(renewer);
    let (task, result) = record_retrain(task, result, start);
    store.put_task(&task)?;
    result.map(|record| Retrained::Here {
        task: task.id,
        record,
    })
}
