//! [`Store`] on sled.

use std::path::{Path, PathBuf};

use sled::transaction::{ConflictableTransactionError, TransactionError, TransactionalTree};
use sled::Transactional;

use crate::codec::{
    decode, encode, encoding_key, id_key, key_id, ENCODING_LAYOUT, EXTRINSIC_LAYOUT,
    META_CURRENT_VOCABULARY, SHAPE_LAYOUT, SUMMARY_LAYOUT, TASK_LAYOUT, VOCABULARY_LAYOUT,
};
use crate::record::{content_hash, now_ms};
use crate::{
    Encoding, ExtrinsicDescriptor, IngestTask, IngestedShape, NewUpload, Result, RetrainTask,
    ShapeId, ShapeRecord, ShapeSummary, Store, StoreError, StoreOptions, Task, TaskId, TaskKind,
    TaskStatus, VocabularyRecord, VocabularyVersion,
};

const META_NEXT_SHAPE: &[u8] = b"next_shape_id";
const META_NEXT_TASK: &[u8] = b"next_task_id";
const META_NEXT_VOCABULARY: &[u8] = b"next_vocabulary_version";
const META_PIPELINE_SETTINGS: &[u8] = b"pipeline_settings";

/// The sled store.
pub struct SledStore {
    path: PathBuf,
    options: StoreOptions,
    db: sled::Db,
    meta: sled::Tree,
    shapes: sled::Tree,
    summaries: sled::Tree,
    encodings: sled::Tree,
    vocabularies: sled::Tree,
    uploads: sled::Tree,
    upload_refs: sled::Tree,
    tasks: sled::Tree,
    thumbnails: sled::Tree,
    extrinsic: sled::Tree,
    /// Radii checkpoints: (version, piece) → bytes.
    radii: sled::Tree,
}

/// Encoded sizes of one shape's values, in bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordSize {
    pub record: usize,
    pub summary: usize,
    pub encoding: usize,
}

impl RecordSize {
    pub fn total(&self) -> usize {
        self.record + self.summary + self.encoding
    }
}

type TxResult<T> = std::result::Result<T, ConflictableTransactionError<StoreError>>;

fn tx_error(e: TransactionError<StoreError>) -> StoreError {
    match e {
        TransactionError::Abort(e) => e,
        TransactionError::Storage(e) => e.into(),
    }
}

fn abort<T>(e: StoreError) -> TxResult<T> {
    Err(ConflictableTransactionError::Abort(e))
}

/// A batch removing every key of `tree` (keyed by a big-endian vocabulary
/// version first) whose version is not `keep`, and how many.
fn other_versions(
    tree: &sled::Tree,
    keep: Option<VocabularyVersion>,
) -> Result<(sled::Batch, usize)> {
    let mut b = sled::Batch::default();
    let mut n = 0;
    for key in tree.iter().keys() {
        let key = key?;
        let version = key
            .get(..4)
            .and_then(|v| <[u8; 4]>::try_from(v).ok())
            .map(u32::from_be_bytes);
        if version != keep {
            b.remove(key);
            n += 1;
        }
    }
    Ok((b, n))
}

fn read_u64(v: Option<sled::IVec>) -> u64 {
    v.and_then(|v| <[u8; 8]>::try_from(v.as_ref()).ok())
        .map(u64::from_be_bytes)
        .unwrap_or(0)
}

/// Takes `n` consecutive ids from the counter `name` (ids start at 1).
fn take_ids(meta: &TransactionalTree, name: &[u8], n: u64) -> TxResult<u64> {
    let last = read_u64(meta.get(name)?);
    meta.insert(name, &(last + n).to_be_bytes())?;
    Ok(last + 1)
}

/// Adds `delta` to an upload's reference count; at zero the upload itself
/// is removed.
fn add_ref(
    uploads: &TransactionalTree,
    refs: &TransactionalTree,
    hash: &str,
    delta: i64,
) -> TxResult<()> {
    let count = read_u64(refs.get(hash.as_bytes())?) as i64 + delta;
    if count <= 0 {
        refs.remove(hash.as_bytes())?;
        uploads.remove(hash.as_bytes())?;
    } else {
        refs.insert(hash.as_bytes(), &(count as u64).to_be_bytes())?;
    }
    Ok(())
}

impl SledStore {
    /// Opens (creating if needed) the store in directory `path`, migrating
    /// an older schema and refusing a newer one.
    pub fn open(path: impl AsRef<Path>, options: StoreOptions) -> Result<SledStore> {
        let path = path.as_ref().to_path_buf();
        // sled releases its file lock from a background thread shortly after
        // the last handle of a database is dropped, so reopening at once (a
        // restart in the same process) can find it still held: retry for a
        // few seconds before reporting the store as in use.
        let started = std::time::Instant::now();
        let db = loop {
            match sled::Config::new()
                .path(&path)
                .cache_capacity(options.cache_bytes)
                .open()
            {
                Ok(db) => break db,
                Err(e) if e.to_string().contains("could not acquire lock") => {
                    if started.elapsed() > std::time::Duration::from_secs(5) {
                        return Err(StoreError::Engine(format!(
                            "the store at {} is in use by another process (a running `heatseek serve` or `heatseek ingest`?): {e}",
                            path.display()
                        )));
                    }
                    std::thread::sleep(std::time::Duration::from_millis(25));
                }
                Err(e) => {
                    return Err(StoreError::Engine(format!(
                        "cannot open {}: {e}",
                        path.display()
                    )))
                }
            }
        };
        crate::schema::prepare(&db, &path)?;
        let tree = |name: &str| db.open_tree(name);
        Ok(SledStore {
            meta: tree("meta")?,
            shapes: tree("shapes")?,
            summaries: tree("summaries")?,
            encodings: tree("encodings")?,
            vocabularies: tree("vocabularies")?,
            uploads: tree("uploads")?,
            upload_refs: tree("upload_refs")?,
            tasks: tree("tasks")?,
            // Added without a schema change: stores written before simply
            // have no thumbnails (the server renders missing ones on demand).
            thumbnails: tree("thumbnails")?,
            // Added without a schema change too: no checkpoint, radii
            // computed at start.
            radii: tree("radii")?,
            // And so is this: shapes stored before have no extrinsic
            // descriptor until a recompute task gives them one.
            extrinsic: tree("extrinsic")?,
            path,
            options,
            db,
        })
    }

    pub fn options(&self) -> &StoreOptions {
        &self.options
    }

    /// The schema version on disk (after migrations: [`crate::SCHEMA_VERSION`]).
    pub fn schema_version(&self) -> Result<u32> {
        crate::codec::read_version(&self.db).map(|v| v.unwrap_or(0))
    }

    /// Encoded sizes of one shape's record, summary and current encoding.
    pub fn record_size(&self, id: ShapeId) -> Result<Option<RecordSize>> {
        let Some(record) = self.shapes.get(id_key(id))? else {
            return Ok(None);
        };
        let summary = self.summaries.get(id_key(id))?.map_or(0, |v| v.len());
        let encoding = match self.current_vocabulary()? {
            Some(v) => self
                .encodings
                .get(encoding_key(v, id))?
                .map_or(0, |e| e.len()),
            None => 0,
        };
        Ok(Some(RecordSize {
            record: record.len(),
            summary,
            encoding,
        }))
    }

    /// Bytes sled uses on disk.
    pub fn size_on_disk(&self) -> Result<u64> {
        Ok(self.db.size_on_disk()?)
    }

    fn task_value(task: &Task) -> Result<Vec<u8>> {
        encode(TASK_LAYOUT, task)
    }
}

impl Store for SledStore {
    fn location(&self) -> String {
        self.path.display().to_string()
    }

    fn enqueue_ingest(&self, uploads: Vec<NewUpload>) -> Result<Vec<Task>> {
        for u in &uploads {
            if u.bytes.len() as u64 > self.options.max_upload_bytes {
                return Err(StoreError::UploadTooLarge {
                    size: u.bytes.len() as u64,
                    limit: self.options.max_upload_bytes,
                });
            }
        }
        let hashes: Vec<String> = uploads.iter().map(|u| content_hash(&u.bytes)).collect();
        let now = now_ms();
        let n = uploads.len() as u64;
        let tasks = (&self.meta, &self.uploads, &self.upload_refs, &self.tasks)
            .transaction(|(meta, up, refs, tasks)| {
                let first_shape = take_ids(meta, META_NEXT_SHAPE, n)?;
                let first_task = take_ids(meta, META_NEXT_TASK, n)?;
                let mut out = Vec::with_capacity(uploads.len());
                for (i, (u, hash)) in uploads.iter().zip(&hashes).enumerate() {
                    if up.get(hash.as_bytes())?.is_none() {
                        up.insert(hash.as_bytes(), u.bytes.as_slice())?;
                    }
                    add_ref(up, refs, hash, 1)?;
                    let ingest = IngestTask::of_upload(
                        first_shape + i as u64,
                        u,
                        hash.clone(),
                        self.options.keep_uploads,
                    );
                    let task = Task::enqueued(first_task + i as u64, TaskKind::Ingest(ingest), now);
                    let value = match Self::task_value(&task) {
                        Ok(v) => v,
                        Err(e) => return abort(e),
                    };
                    tasks.insert(&id_key(task.id), value)?;
                    out.push(task);
                }
                Ok(out)
            })
            .map_err(tx_error)?;
        self.flush()?;
        Ok(tasks)
    }

    fn enqueue_retrain(&self, retrain: RetrainTask) -> Result<Task> {
        let task = (&self.meta, &self.tasks)
            .transaction(|(meta, tasks)| {
                let id = take_ids(meta, META_NEXT_TASK, 1)?;
                let task = Task::enqueued(id, TaskKind::Retrain(retrain.clone()), now_ms());
                match Self::task_value(&task) {
                    Ok(v) => tasks.insert(&id_key(id), v)?,
                    Err(e) => return abort(e),
                };
                Ok(task)
            })
            .map_err(tx_error)?;
        self.flush()?;
        Ok(task)
    }

    fn task(&self, id: TaskId) -> Result<Option<Task>> {
        self.tasks
            .get(id_key(id))?
            .map(|v| decode(TASK_LAYOUT, "task", &v))
            .transpose()
    }

    fn tasks(
        &self,
        status: Option<TaskStatus>,
        from: Option<TaskId>,
        limit: usize,
    ) -> Result<Vec<Task>> {
        let mut out = Vec::new();
        let upper = id_key(from.unwrap_or(u64::MAX));
        for item in self.tasks.range(..=upper).rev() {
            if out.len() >= limit {
                break;
            }
            let (_, v) = item?;
            let task: Task = decode(TASK_LAYOUT, "task", &v)?;
            if status.is_none_or(|s| s == task.status) {
                out.push(task);
            }
        }
        Ok(out)
    }

    fn unfinished_tasks(&self) -> Result<Vec<Task>> {
        let mut out = Vec::new();
        for item in self.tasks.iter() {
            let (_, v) = item?;
            let task: Task = decode(TASK_LAYOUT, "task", &v)?;
            if !task.status.is_finished() {
                out.push(task);
            }
        }
        Ok(out)
    }

    fn task_counts(&self) -> Result<[usize; 4]> {
        let mut counts = [0; 4];
        for item in self.tasks.iter() {
            let (_, v) = item?;
            let task: Task = decode(TASK_LAYOUT, "task", &v)?;
            counts[task.status as usize] += 1;
        }
        Ok(counts)
    }

    fn put_task(&self, task: &Task) -> Result<()> {
        self.tasks
            .insert(id_key(task.id), Self::task_value(task)?)?;
        self.flush()
    }

    fn upload(&self, hash: &str) -> Result<Option<Vec<u8>>> {
        Ok(self.uploads.get(hash.as_bytes())?.map(|v| v.to_vec()))
    }

    fn finish_ingest(&self, task: &Task, outcome: Option<&IngestedShape>) -> Result<()> {
        let TaskKind::Ingest(ingest) = &task.kind else {
            return Err(StoreError::Corrupt(format!(
                "task {} is not an ingest task",
                task.id
            )));
        };
        let task_value = Self::task_value(task)?;
        let thumbnail = outcome.and_then(|s| s.thumbnail.clone());
        let extrinsic = match outcome.and_then(|s| s.extrinsic.as_ref()) {
            Some(d) => Some(encode(EXTRINSIC_LAYOUT, d)?),
            None => None,
        };
        let values = match outcome {
            Some(s) => Some((
                encode(SHAPE_LAYOUT, &s.record)?,
                encode(SUMMARY_LAYOUT, &s.summary)?,
                match &s.encoding {
                    Some((v, e)) => Some((*v, encode(ENCODING_LAYOUT, e)?)),
                    None => None,
                },
            )),
            None => None,
        };
        // The task holds one reference to its upload; a stored shape that
        // keeps its upload takes it over, otherwise it is released.
        let keep = outcome.is_some_and(|s| s.record.upload_kept);
        let previous_status = self
            .task(task.id)?
            .map(|t| t.status)
            .unwrap_or(TaskStatus::Enqueued);
        (
            &self.shapes,
            &self.summaries,
            &self.encodings,
            &self.tasks,
            &self.uploads,
            &self.upload_refs,
            &self.thumbnails,
            &self.extrinsic,
        )
            .transaction(
                |(shapes, summaries, encodings, tasks, up, refs, thumbs, ext)| {
                    let key = id_key(ingest.shape);
                    if let Some((record, summary, encoding)) = &values {
                        if let Some(png) = &thumbnail {
                            thumbs.insert(&key, png.as_slice())?;
                        }
                        if let Some(d) = &extrinsic {
                            ext.insert(&key, d.as_slice())?;
                        }
                        shapes.insert(&key, record.as_slice())?;
                        summaries.insert(&key, summary.as_slice())?;
                        if let Some((v, e)) = encoding {
                            encodings.insert(&encoding_key(*v, ingest.shape), e.as_slice())?;
                        }
                    }
                    // A task finished twice (possible only by a caller's bug)
                    // must not release its reference twice.
                    if !previous_status.is_finished() && !keep {
                        add_ref(up, refs, &ingest.upload, -1)?;
                    }
                    tasks.insert(&id_key(task.id), task_value.as_slice())?;
                    Ok(())
                },
            )
            .map_err(tx_error)?;
        self.flush()
    }

    /// Finished tasks past `tasks_retention_s`. Tasks are kept in id
    /// order, which is the order of enqueueing, and none finishes before it
    /// was enqueued: the scan stops at the first task enqueued after the
    /// cut.
    fn prune(&self) -> Result<crate::Pruned> {
        let mut pruned = crate::Pruned::default();
        if self.options.tasks_retention_s == 0 {
            return Ok(pruned);
        }
        let cut = now_ms().saturating_sub(self.options.tasks_retention_s.saturating_mul(1000));
        for item in self.tasks.iter() {
            let (k, v) = item?;
            let task: Task = decode(TASK_LAYOUT, "task", &v)?;
            if task.enqueued_ms >= cut {
                break;
            }
            if task.status.is_finished() && task.finished_ms.is_some_and(|f| f < cut) {
                self.tasks.remove(k)?;
                pruned.tasks += 1;
            }
        }
        if pruned.tasks > 0 {
            self.flush()?;
        }
        Ok(pruned)
    }

    fn shape(&self, id: ShapeId) -> Result<Option<ShapeRecord>> {
        self.shapes
            .get(id_key(id))?
            .map(|v| decode(SHAPE_LAYOUT, "shape record", &v))
            .transpose()
    }

    fn summary(&self, id: ShapeId) -> Result<Option<ShapeSummary>> {
        self.summaries
            .get(id_key(id))?
            .map(|v| decode(SUMMARY_LAYOUT, "shape summary", &v))
            .transpose()
    }

    fn shapes(&self, after: Option<ShapeId>, limit: usize) -> Result<Vec<ShapeRecord>> {
        let range = match after {
            Some(a) if a == u64::MAX => return Ok(Vec::new()),
            Some(a) => self.shapes.range(id_key(a + 1)..),
            None => self.shapes.range::<&[u8], _>(..),
        };
        range
            .take(limit)
            .map(|item| {
                let (_, v) = item?;
                decode(SHAPE_LAYOUT, "shape record", &v)
            })
            .collect()
    }

    fn shape_count(&self) -> Result<usize> {
        Ok(self.shapes.len())
    }

    fn scan_shapes(&self, f: &mut dyn FnMut(ShapeRecord) -> Result<()>) -> Result<()> {
        for item in self.shapes.iter() {
            let (_, v) = item?;
            f(decode(SHAPE_LAYOUT, "shape record", &v)?)?;
        }
        Ok(())
    }

    fn scan_summaries(&self, f: &mut dyn FnMut(ShapeId, ShapeSummary) -> Result<()>) -> Result<()> {
        for item in self.summaries.iter() {
            let (k, v) = item?;
            f(key_id(&k)?, decode(SUMMARY_LAYOUT, "shape summary", &v)?)?;
        }
        Ok(())
    }

    fn delete_shape(&self, id: ShapeId) -> Result<Option<ShapeRecord>> {
        let Some(record) = self.shape(id)? else {
            return Ok(None);
        };
        let versions = self.vocabulary_versions()?;
        (
            &self.shapes,
            &self.summaries,
            &self.encodings,
            &self.uploads,
            &self.upload_refs,
            &self.thumbnails,
            &self.extrinsic,
        )
            .transaction(|(shapes, summaries, encodings, up, refs, thumbs, ext)| {
                if shapes.remove(&id_key(id))?.is_none() {
                    return Ok(());
                }
                summaries.remove(&id_key(id))?;
                thumbs.remove(&id_key(id))?;
                ext.remove(&id_key(id))?;
                for &v in &versions {
                    encodings.remove(&encoding_key(v, id))?;
                }
                if record.upload_kept {
                    add_ref(up, refs, &record.content_hash, -1)?;
                }
                Ok(())
            })
            .map_err(tx_error)?;
        self.flush()?;
        Ok(Some(record))
    }

    fn extrinsic(&self, id: ShapeId) -> Result<Option<ExtrinsicDescriptor>> {
        self.extrinsic
            .get(id_key(id))?
            .map(|v| decode(EXTRINSIC_LAYOUT, "extrinsic descriptor", &v))
            .transpose()
    }

    fn scan_extrinsic(
        &self,
        f: &mut dyn FnMut(ShapeId, ExtrinsicDescriptor) -> Result<()>,
    ) -> Result<()> {
        for item in self.extrinsic.iter() {
            let (k, v) = item?;
            f(
                key_id(&k)?,
                decode(EXTRINSIC_LAYOUT, "extrinsic descriptor", &v)?,
            )?;
        }
        Ok(())
    }

    fn put_extrinsic(&self, id: ShapeId, descriptor: &ExtrinsicDescriptor) -> Result<()> {
        let value = encode(EXTRINSIC_LAYOUT, descriptor)?;
        // With the shape's own check in one transaction, so that a delete
        // between them cannot leave an orphan.
        (&self.shapes, &self.extrinsic)
            .transaction(|(shapes, ext)| {
                if shapes.get(id_key(id))?.is_none() {
                    return abort(StoreError::NotFound(format!("shape {id}")));
                }
                ext.insert(&id_key(id), value.as_slice())?;
                Ok(())
            })
            .map_err(tx_error)?;
        self.flush()
    }

    fn thumbnail(&self, id: ShapeId) -> Result<Option<Vec<u8>>> {
        Ok(self.thumbnails.get(id_key(id))?.map(|v| v.to_vec()))
    }

    fn put_thumbnail(&self, id: ShapeId, png: &[u8]) -> Result<()> {
        if self.shapes.get(id_key(id))?.is_none() {
            return Err(StoreError::NotFound(format!("shape {id}")));
        }
        self.thumbnails.insert(id_key(id), png)?;
        self.flush()
    }

    fn encoding(&self, version: VocabularyVersion, id: ShapeId) -> Result<Option<Encoding>> {
        self.encodings
            .get(encoding_key(version, id))?
            .map(|v| decode(ENCODING_LAYOUT, "encoding", &v))
            .transpose()
    }

    fn scan_encodings(
        &self,
        version: VocabularyVersion,
        f: &mut dyn FnMut(ShapeId, Encoding) -> Result<()>,
    ) -> Result<()> {
        for item in self.encodings.scan_prefix(version.to_be_bytes()) {
            let (k, v) = item?;
            f(key_id(&k[4..])?, decode(ENCODING_LAYOUT, "encoding", &v)?)?;
        }
        Ok(())
    }

    fn put_encodings(
        &self,
        version: VocabularyVersion,
        batch: &[(ShapeId, Encoding)],
    ) -> Result<()> {
        let mut b = sled::Batch::default();
        for (id, e) in batch {
            b.insert(&encoding_key(version, *id), encode(ENCODING_LAYOUT, e)?);
        }
        self.encodings.apply_batch(b)?;
        Ok(())
    }

    fn retain_encodings(&self, keep: Option<VocabularyVersion>) -> Result<usize> {
        let (b, n) = other_versions(&self.encodings, keep)?;
        let (r, pieces) = other_versions(&self.radii, keep)?;
        if pieces > 0 {
            self.radii.apply_batch(r)?;
        }
        if n > 0 || pieces > 0 {
            self.encodings.apply_batch(b)?;
            self.flush()?;
        }
        Ok(n)
    }

    fn put_radii(&self, version: VocabularyVersion, data: &[u8]) -> Result<()> {
        // One batch: the old pieces go and the new come at once.
        let mut b = sled::Batch::default();
        for key in self.radii.scan_prefix(version.to_be_bytes()).keys() {
            b.remove(key?);
        }
        for (i, piece) in data.chunks(crate::RADII_CHUNK).enumerate() {
            let mut key = version.to_be_bytes().to_vec();
            key.extend_from_slice(&(i as u32).to_be_bytes());
            b.insert(key, piece);
        }
        self.radii.apply_batch(b)?;
        self.flush()
    }

    fn radii(&self, version: VocabularyVersion) -> Result<Option<Vec<u8>>> {
        let mut data = Vec::new();
        let mut any = false;
        for item in self.radii.scan_prefix(version.to_be_bytes()) {
            let (_, v) = item?;
            data.extend_from_slice(&v);
            any = true;
        }
        Ok(any.then_some(data))
    }

    fn next_vocabulary_version(&self) -> Result<VocabularyVersion> {
        let v = self.meta.update_and_fetch(META_NEXT_VOCABULARY, |old| {
            Some(
                (read_u64(old.map(sled::IVec::from)) + 1)
                    .to_be_bytes()
                    .to_vec(),
            )
        })?;
        self.flush()?;
        Ok(read_u64(v) as VocabularyVersion)
    }

    fn put_vocabulary(&self, record: &VocabularyRecord) -> Result<()> {
        self.vocabularies.insert(
            record.version.to_be_bytes(),
            encode(VOCABULARY_LAYOUT, record)?,
        )?;
        self.flush()
    }

    fn vocabulary(&self, version: VocabularyVersion) -> Result<Option<VocabularyRecord>> {
        self.vocabularies
            .get(version.to_be_bytes())?
            .map(|v| decode(VOCABULARY_LAYOUT, "vocabulary", &v))
            .transpose()
    }

    fn vocabulary_versions(&self) -> Result<Vec<VocabularyVersion>> {
        self.vocabularies
            .iter()
            .keys()
            .map(|k| {
                let k = k?;
                <[u8; 4]>::try_from(k.as_ref())
                    .map(u32::from_be_bytes)
                    .map_err(|_| StoreError::Corrupt("vocabulary key".into()))
            })
            .collect()
    }

    fn current_vocabulary(&self) -> Result<Option<VocabularyVersion>> {
        Ok(self
            .meta
            .get(META_CURRENT_VOCABULARY)?
            .and_then(|v| <[u8; 4]>::try_from(v.as_ref()).ok())
            .map(u32::from_be_bytes))
    }

    fn set_current_vocabulary(&self, version: VocabularyVersion) -> Result<()> {
        if self.vocabulary(version)?.is_none() {
            return Err(StoreError::NotFound(format!("vocabulary {version}")));
        }
        self.meta
            .insert(META_CURRENT_VOCABULARY, &version.to_be_bytes())?;
        self.flush()
    }

    fn pipeline_settings(&self) -> Result<Option<String>> {
        match self.meta.get(META_PIPELINE_SETTINGS)? {
            None => Ok(None),
            Some(v) => String::from_utf8(v.to_vec())
                .map(Some)
                .map_err(|_| StoreError::Corrupt("pipeline settings are not UTF-8".into())),
        }
    }

    fn set_pipeline_settings(&self, settings: &str) -> Result<()> {
        self.meta
            .insert(META_PIPELINE_SETTINGS, settings.as_bytes())?;
        self.flush()
    }

    fn flush(&self) -> Result<()> {
        self.db.flush()?;
        Ok(())
    }
}

/// A shape as [`SledStore::bench_import`] takes it.
#[doc(hidden)]
pub type BenchShape = (
    ShapeRecord,
    ShapeSummary,
    Option<(VocabularyVersion, Encoding)>,
    Option<ExtrinsicDescriptor>,
);

impl SledStore {
    /// Writes shapes directly, without tasks, uploads or a flush per shape
    /// (one flush at the end): for benchmarks that need a large store
    /// quickly. Not for ingestion, which must go through the task queue.
    #[doc(hidden)]
    pub fn bench_import(&self, shapes: &[BenchShape]) -> Result<()> {
        let (mut a, mut b, mut c, mut d) = (
            sled::Batch::default(),
            sled::Batch::default(),
            sled::Batch::default(),
            sled::Batch::default(),
        );
        for (r, s, e, x) in shapes {
            a.insert(&id_key(r.id), encode(SHAPE_LAYOUT, r)?);
            b.insert(&id_key(r.id), encode(SUMMARY_LAYOUT, s)?);
            if let Some((v, e)) = e {
                c.insert(&encoding_key(*v, r.id), encode(ENCODING_LAYOUT, e)?);
            }
            if let Some(x) = x {
                d.insert(&id_key(r.id), encode(EXTRINSIC_LAYOUT, x)?);
            }
        }
        self.shapes.apply_batch(a)?;
        self.summaries.apply_batch(b)?;
        self.encodings.apply_batch(c)?;
        self.extrinsic.apply_batch(d)?;
        Ok(())
    }
}
