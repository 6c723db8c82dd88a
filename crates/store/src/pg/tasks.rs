//! The task queue on PostgreSQL: enqueueing, leases, finishing.

use std::time::Duration;

use postgres::Transaction;

use super::feed::feed;
use super::pool::commit;
use super::store::{id, PgStore, LOCK_RETRAIN};
use crate::codec::{
    decode, encode, ENCODING_LAYOUT, EXTRINSIC_LAYOUT, SHAPE_LAYOUT, SUMMARY_LAYOUT, TASK_LAYOUT,
};
use crate::record::{content_hash, now_ms};
use crate::{
    IngestTask, IngestedShape, Leased, NewUpload, Result, RetrainTask, StoreError, Task, TaskError,
    TaskId, TaskKind, TaskStatus,
};

fn task_value(task: &Task) -> Result<Vec<u8>> {
    encode(TASK_LAYOUT, task)
}

fn decode_task(v: &[u8]) -> Result<Task> {
    decode(TASK_LAYOUT, "task", v)
}

/// Inserts an enqueued retrain task with a fresh id.
fn insert_retrain(tx: &mut Transaction<'_>, retrain: RetrainTask) -> Result<Task> {
    let task_id: i64 = tx.query_one("SELECT nextval('task_ids')", &[])?.get(0);
    let task = Task::enqueued(task_id as u64, TaskKind::Retrain(retrain), now_ms());
    tx.execute(
        "INSERT INTO tasks (id, kind, status, value) VALUES ($1, 'retrain', 'enqueued', $2)",
        &[&task_id, &task_value(&task)?],
    )?;
    Ok(task)
}

/// Adds `delta` to an upload's reference count; at zero the upload goes.
pub(super) fn add_ref(tx: &mut Transaction<'_>, hash: &str, delta: i64) -> Result<()> {
    let row = tx.query_opt(
        "UPDATE uploads SET refs = refs + $2 WHERE hash = $1 AND refs + $2 > 0 RETURNING refs",
        &[&hash, &delta],
    )?;
    if row.is_none() {
        tx.execute("DELETE FROM uploads WHERE hash = $1", &[&hash])?;
    }
    Ok(())
}

fn status_of(s: &str) -> Result<TaskStatus> {
    s.parse()
        .map_err(|e: String| StoreError::Corrupt(format!("task status: {e}")))
}

pub(super) fn enqueue_ingest(store: &PgStore, uploads: Vec<NewUpload>) -> Result<Vec<Task>> {
    for u in &uploads {
        if u.bytes.len() as u64 > store.options.max_upload_bytes {
            return Err(StoreError::UploadTooLarge {
                size: u.bytes.len() as u64,
                limit: store.options.max_upload_bytes,
            });
        }
    }
    let keep = store.options.keep_uploads;
    store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        let now = now_ms();
        let mut out = Vec::with_capacity(uploads.len());
        for u in &uploads {
            let hash = content_hash(&u.bytes);
            tx.execute(
                "INSERT INTO uploads (hash, bytes, refs) VALUES ($1, $2, 1) \
                 ON CONFLICT (hash) DO UPDATE SET refs = uploads.refs + 1",
                &[&hash, &u.bytes],
            )?;
            let ids = tx.query_one("SELECT nextval('shape_ids'), nextval('task_ids')", &[])?;
            let (shape, task_id): (i64, i64) = (ids.get(0), ids.get(1));
            let ingest = IngestTask::of_upload(shape as u64, u, hash, keep);
            let task = Task::enqueued(task_id as u64, TaskKind::Ingest(ingest), now);
            tx.execute(
                "INSERT INTO tasks (id, kind, status, value) VALUES ($1, 'ingest', 'enqueued', $2)",
                &[&task_id, &task_value(&task)?],
            )?;
            out.push(task);
        }
        commit(tx)?;
        Ok(out)
    })
}

pub(super) fn enqueue_retrain(store: &PgStore, retrain: RetrainTask) -> Result<Task> {
    store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        let task = insert_retrain(&mut tx, retrain)?;
        commit(tx)?;
        Ok(task)
    })
}

pub(super) fn enqueue_retrain_unless_pending(
    store: &PgStore,
    retrain: RetrainTask,
) -> Result<Option<Task>> {
    store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        // Serializes the check and the insert across processes.
        tx.execute("SELECT pg_advisory_xact_lock($1)", &[&LOCK_RETRAIN])?;
        if tx
            .query_opt(
                "SELECT 1 FROM tasks WHERE kind = 'retrain' \
                 AND status IN ('enqueued', 'processing') LIMIT 1",
                &[],
            )?
            .is_some()
        {
            return Ok(None);
        }
        let task = insert_retrain(&mut tx, retrain)?;
        commit(tx)?;
        Ok(Some(task))
    })
}

pub(super) fn task(store: &PgStore, task: TaskId) -> Result<Option<Task>> {
    store.pool.run(move |c| {
        c.query_opt("SELECT value FROM tasks WHERE id = $1", &[&id(task)])?
            .map(|r| decode_task(r.get(0)))
            .transpose()
    })
}

pub(super) fn tasks(
    store: &PgStore,
    status: Option<TaskStatus>,
    from: Option<TaskId>,
    limit: usize,
) -> Result<Vec<Task>> {
    let from = from.map_or(i64::MAX, |f| f.min(i64::MAX as u64) as i64);
    let limit = limit.min(i64::MAX as usize) as i64;
    store.pool.run(move |c| {
        let rows = match status {
            Some(s) => c.query(
                "SELECT value FROM tasks WHERE id <= $1 AND status = $2 ORDER BY id DESC LIMIT $3",
                &[&from, &s.name(), &limit],
            )?,
            None => c.query(
                "SELECT value FROM tasks WHERE id <= $1 ORDER BY id DESC LIMIT $2",
                &[&from, &limit],
            )?,
        };
        rows.iter().map(|r| decode_task(r.get(0))).collect()
    })
}

pub(super) fn unfinished_tasks(store: &PgStore) -> Result<Vec<Task>> {
    store.pool.run(|c| {
        c.query(
            "SELECT value FROM tasks WHERE status IN ('enqueued', 'processing') ORDER BY id",
            &[],
        )?
        .iter()
        .map(|r| decode_task(r.get(0)))
        .collect()
    })
}

pub(super) fn task_counts(store: &PgStore) -> Result<[usize; 4]> {
    store.pool.run(|c| {
        let mut counts = [0; 4];
        for r in c.query("SELECT status, count(*) FROM tasks GROUP BY status", &[])? {
            let s = status_of(r.get(0))?;
            let n: i64 = r.get(1);
            counts[s as usize] = n as usize;
        }
        Ok(counts)
    })
}

pub(super) fn queue_depth(store: &PgStore) -> Result<usize> {
    store.pool.run(|c| {
        let n: i64 = c
            .query_one("SELECT count(*) FROM tasks WHERE status = 'enqueued'", &[])?
            .get(0);
        Ok(n as usize)
    })
}

/// Replaces a task. A finished task keeps the token of the lease that
/// finished it, so that repeating the call (its answer was lost) matches
/// again and changes nothing.
pub(super) fn put_task(store: &PgStore, task: &Task) -> Result<()> {
    let value = task_value(task)?;
    let (tid, status, finished) = (id(task.id), task.status.name(), task.status.is_finished());
    let token = store.held_token(task.id);
    let changed = store.pool.run(move |c| {
        let n = match token {
            Some(token) => c.execute(
                "UPDATE tasks SET status = $2, value = $3, \
                 lease_owner = CASE WHEN $4 THEN NULL ELSE lease_owner END, \
                 lease_until = CASE WHEN $4 THEN NULL ELSE lease_until END, \
                 finished_at = CASE WHEN $4 THEN coalesce(finished_at, now()) ELSE NULL END \
                 WHERE id = $1 AND lease_token = $5",
                &[&tid, &status, &value, &finished, &token],
            )?,
            None => c.execute(
                "UPDATE tasks SET status = $2, value = $3, \
                 finished_at = CASE WHEN $4 THEN coalesce(finished_at, now()) ELSE NULL END \
                 WHERE id = $1",
                &[&tid, &status, &value, &finished],
            )?,
        };
        Ok(n)
    })?;
    if token.is_some() && finished {
        store.forget(task.id);
    }
    match (changed, token) {
        (0, Some(_)) => {
            store.forget(task.id);
            Err(StoreError::LeaseLost(task.id))
        }
        (0, None) => Err(StoreError::NotFound(format!("task {}", task.id))),
        _ => Ok(()),
    }
}

pub(super) fn upload(store: &PgStore, hash: &str) -> Result<Option<Vec<u8>>> {
    let hash = hash.to_string();
    store.pool.run(move |c| {
        Ok(
            c.query_opt("SELECT bytes FROM uploads WHERE hash = $1", &[&hash])?
                .map(|r| r.get(0)),
        )
    })
}

pub(super) fn finish_ingest(
    store: &PgStore,
    task: &Task,
    outcome: Option<&IngestedShape>,
) -> Result<()> {
    let TaskKind::Ingest(ingest) = &task.kind else {
        return Err(StoreError::Corrupt(format!(
            "task {} is not an ingest task",
            task.id
        )));
    };
    let value = task_value(task)?;
    let values = match outcome {
        Some(s) => Some((
            encode(SHAPE_LAYOUT, &s.record)?,
            encode(SUMMARY_LAYOUT, &s.summary)?,
            match &s.encoding {
                Some((v, e)) => Some((*v, encode(ENCODING_LAYOUT, e)?)),
                None => None,
            },
            s.thumbnail.clone(),
            match &s.extrinsic {
                Some(d) => Some(encode(EXTRINSIC_LAYOUT, d)?),
                None => None,
            },
        )),
        None => None,
    };
    // The task holds one reference to its upload; a stored shape that
    // keeps its upload takes it over, otherwise it is released.
    let keep = outcome.is_some_and(|s| s.record.upload_kept);
    let token = store.held_token(task.id);
    let (tid, shape, upload, status) = (
        id(task.id),
        ingest.shape,
        ingest.upload.clone(),
        task.status.name(),
    );
    let task_id = task.id;
    let result = store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        let Some(row) = tx.query_opt(
            "SELECT status, lease_token FROM tasks WHERE id = $1 FOR UPDATE",
            &[&tid],
        )?
        else {
            return Err(StoreError::NotFound(format!("task {task_id}")));
        };
        let previous = status_of(row.get(0))?;
        let holder: Option<i64> = row.get(1);
        if token.is_some() && holder != token {
            return Err(StoreError::LeaseLost(task_id));
        }
        if previous.is_finished() && token.is_some() {
            // Finished under this very lease: the commit is being repeated
            // because its answer was lost. It is recorded already.
            return Ok(());
        }
        if let Some((record, summary, encoding, thumbnail, extrinsic)) = &values {
            let current: Option<i32> = tx
                .query_one("SELECT current_vocabulary FROM library FOR SHARE", &[])?
                .get(0);
            let current = current.map(|v| v as u32);
            if current != encoding.as_ref().map(|(v, _)| *v) {
                return Err(StoreError::StaleVocabulary { current });
            }
            let sid = id(shape);
            tx.execute(
                "INSERT INTO shapes (id, record) VALUES ($1, $2) \
                 ON CONFLICT (id) DO UPDATE SET record = EXCLUDED.record",
                &[&sid, record],
            )?;
            tx.execute(
                "INSERT INTO summaries (id, summary) VALUES ($1, $2) \
                 ON CONFLICT (id) DO UPDATE SET summary = EXCLUDED.summary",
                &[&sid, summary],
            )?;
            if let Some(png) = thumbnail {
                tx.execute(
                    "INSERT INTO thumbnails (id, png) VALUES ($1, $2) \
                     ON CONFLICT (id) DO UPDATE SET png = EXCLUDED.png",
                    &[&sid, png],
                )?;
            }
            if let Some(d) = extrinsic {
                tx.execute(
                    "INSERT INTO extrinsic (id, descriptor) VALUES ($1, $2) \
                     ON CONFLICT (id) DO UPDATE SET descriptor = EXCLUDED.descriptor",
                    &[&sid, d],
                )?;
            }
            if let Some((v, e)) = encoding {
                tx.execute(
                    "INSERT INTO encodings (version, id, encoding) VALUES ($1, $2, $3) \
                     ON CONFLICT (version, id) DO UPDATE SET encoding = EXCLUDED.encoding",
                    &[&(*v as i32), &sid, e],
                )?;
            }
        }
        // A task finished twice (possible only by a caller's bug) must
        // not release its reference twice.
        if !previous.is_finished() && !keep {
            add_ref(&mut tx, &upload, -1)?;
        }
        // The lease token stays: it makes a repeated commit recognisable.
        tx.execute(
            "UPDATE tasks SET status = $2, value = $3, lease_owner = NULL, \
             lease_until = NULL, finished_at = now() WHERE id = $1",
            &[&tid, &status, &value],
        )?;
        if values.is_some() {
            feed(&mut tx, "stored", Some(shape), None)?;
        }
        commit(tx)?;
        Ok(())
    });
    match &result {
        Ok(()) | Err(StoreError::LeaseLost(_)) => store.forget(task.id),
        Err(_) => {}
    }
    result
}

/// Whether a retrain other than `task` runs now (its lease alive), under
/// the advisory lock that serializes leasing retrains: one at a time
/// across all processes.
fn another_retrain_runs(tx: &mut Transaction<'_>, task: i64) -> Result<bool> {
    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&LOCK_RETRAIN])?;
    Ok(tx
        .query_opt(
            "SELECT 1 FROM tasks WHERE kind = 'retrain' AND status = 'processing' \
             AND lease_until >= now() AND id <> $1 LIMIT 1",
            &[&task],
        )?
        .is_some())
}

/// Marks `task` (row `tid`) processing under a fresh lease of `owner` for
/// `lease_ms`, counting an attempt; returns the lease's token.
fn take_lease(
    tx: &mut Transaction<'_>,
    tid: i64,
    task: &mut Task,
    owner: &str,
    lease_ms: f64,
) -> Result<i64> {
    task.status = TaskStatus::Processing;
    task.attempts += 1;
    task.started_ms = Some(now_ms());
    let token: i64 = tx.query_one("SELECT nextval('lease_tokens')", &[])?.get(0);
    tx.execute(
        "UPDATE tasks SET status = 'processing', value = $2, lease_owner = $3, \
         lease_token = $4, lease_until = now() + $5 * interval '1 millisecond' \
         WHERE id = $1",
        &[&tid, &task_value(task)?, &owner, &token, &lease_ms],
    )?;
    Ok(token)
}

/// Records that this process holds `task`'s lease `token`.
fn hold(store: &PgStore, task: Task, token: i64) -> Task {
    store
        .held
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert(task.id, token);
    task
}

pub(super) fn lease_task(store: &PgStore, lease: Duration, max_attempts: u32) -> Result<Leased> {
    let owner = store.owner.clone();
    let lease_ms = lease.as_millis().min(i64::MAX as u128) as f64;
    let leased = store.pool.run(move |c| {
        let mut abandoned = Vec::new();
        let mut without_retrain = false;
        loop {
            let mut tx = c.transaction()?;
            let row = tx.query_opt(
                "SELECT id, kind, value FROM tasks \
                 WHERE (status = 'enqueued' OR (status = 'processing' AND lease_until < now())) \
                 AND ($1 = false OR kind <> 'retrain') \
                 ORDER BY id LIMIT 1 FOR UPDATE SKIP LOCKED",
                &[&without_retrain],
            )?;
            let Some(row) = row else {
                return Ok(LeasedRows {
                    task: None,
                    abandoned,
                });
            };
            let (tid, kind): (i64, String) = (row.get(0), row.get(1));
            let mut task = decode_task(row.get(2))?;
            // leasing a retrain waits for none to be running
            if kind == "retrain" && another_retrain_runs(&mut tx, tid)? {
                drop(tx);
                without_retrain = true;
                continue;
            }
            if task.attempts >= max_attempts {
                task.status = TaskStatus::Failed;
                task.finished_ms = Some(now_ms());
                task.error = Some(TaskError {
                    code: "abandoned".into(),
                    message: format!(
                        "the task was leased {} times and each time its worker stopped \
                         before finishing it (crashed, was killed, or lost its lease); it is \
                         not tried again (worker.max_attempts = {max_attempts})",
                        task.attempts
                    ),
                });
                if let TaskKind::Ingest(ingest) = &task.kind {
                    add_ref(&mut tx, &ingest.upload, -1)?;
                }
                tx.execute(
                    "UPDATE tasks SET status = 'failed', value = $2, lease_owner = NULL, \
                     lease_token = NULL, lease_until = NULL, finished_at = now() WHERE id = $1",
                    &[&tid, &task_value(&task)?],
                )?;
                commit(tx)?;
                abandoned.push(task);
                continue;
            }
            let token = take_lease(&mut tx, tid, &mut task, &owner, lease_ms)?;
            commit(tx)?;
            return Ok(LeasedRows {
                task: Some((task, token)),
                abandoned,
            });
        }
    })?;
    let LeasedRows { task, abandoned } = leased;
    let task = task.map(|(task, token)| hold(store, task, token));
    Ok(crate::Leased { task, abandoned })
}

pub(super) fn claim_task(store: &PgStore, task: TaskId, lease: Duration) -> Result<Option<Task>> {
    let owner = store.owner.clone();
    let lease_ms = lease.as_millis().min(i64::MAX as u128) as f64;
    let claimed = store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        let Some(row) = tx.query_opt(
            "SELECT value FROM tasks WHERE id = $1 AND (status = 'enqueued' OR \
             (status = 'processing' AND lease_until < now())) FOR UPDATE",
            &[&id(task)],
        )?
        else {
            return Ok(None);
        };
        let mut t = decode_task(row.get(0))?;
        // one retrain at a time, as for leases
        if matches!(t.kind, TaskKind::Retrain(_)) && another_retrain_runs(&mut tx, id(task))? {
            return Ok(None);
        }
        let token = take_lease(&mut tx, id(task), &mut t, &owner, lease_ms)?;
        commit(tx)?;
        Ok(Some((t, token)))
    })?;
    Ok(claimed.map(|(t, token)| hold(store, t, token)))
}

/// Extends this process's leases, on the lease connection. A lease is lost
/// when its task is now another lease's, or gone; a task this very lease
/// finished (a commit whose answer was lost) is neither renewed nor lost:
/// the repeated commit will find it recorded.
pub(super) fn renew_leases(store: &PgStore, lease: Duration) -> Result<Vec<TaskId>> {
    let held: Vec<(TaskId, i64)> = store
        .held
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .map(|(&k, &v)| (k, v))
        .collect();
    if held.is_empty() {
        return Ok(Vec::new());
    }
    let lease_ms = lease.as_millis().min(i64::MAX as u128) as f64;
    let lost = store.leases.run(move |c| {
        let mut lost = Vec::new();
        for (task, token) in held {
            let n = c.execute(
                "UPDATE tasks SET lease_until = now() + $3 * interval '1 millisecond' \
                 WHERE id = $1 AND lease_token = $2 AND status = 'processing'",
                &[&id(task), &token, &lease_ms],
            )?;
            if n == 0
                && c.query_opt(
                    "SELECT 1 FROM tasks WHERE id = $1 AND lease_token = $2",
                    &[&id(task), &token],
                )?
                .is_none()
            {
                lost.push(task);
            }
        }
        Ok(lost)
    })?;
    for &t in &lost {
        store.forget(t);
    }
    Ok(lost)
}

/// Gives a leased task back to the queue; one this lease finished stays
/// finished.
pub(super) fn release_task(store: &PgStore, task: TaskId) -> Result<()> {
    let Some(token) = store.held_token(task) else {
        return Ok(());
    };
    store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        if let Some(row) = tx.query_opt(
            "SELECT value FROM tasks WHERE id = $1 AND lease_token = $2 \
             AND status = 'processing' FOR UPDATE",
            &[&id(task), &token],
        )? {
            let mut t = decode_task(row.get(0))?;
            t.status = TaskStatus::Enqueued;
            // Given back, not lost to a crash: the lease does not count.
            t.attempts = t.attempts.saturating_sub(1);
            tx.execute(
                "UPDATE tasks SET status = 'enqueued', value = $2, lease_owner = NULL, \
                 lease_token = NULL, lease_until = NULL WHERE id = $1",
                &[&id(task), &task_value(&t)?],
            )?;
        }
        commit(tx)?;
        Ok(())
    })?;
    store.forget(task);
    Ok(())
}

/// What [`PgStore`]'s lease query hands back before the tokens are recorded.
struct LeasedRows {
    task: Option<(Task, i64)>,
    abandoned: Vec<Task>,
}
