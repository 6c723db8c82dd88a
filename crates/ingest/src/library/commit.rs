//! Committing an ingest task's shape, duplicate checks, deletes.

use heatseek_mesh::{same_content, Input, LoadOptions, Mesh, MeshDigest};
use heatseek_store::{
    now_ms, DuplicatePolicy, IngestedShape, ShapeId, ShapeRecord, Task, TaskKind, VocabularyRecord,
};

use super::types::{Committed, LibraryError, DUPLICATE_TOLERANCE};
use super::Library;
use crate::pipeline::Processed;

/// An ingest task's commit, prepared under the library's writer lock (see
/// [`Library::prepare_commit`]): the shape to store with the task (`None`:
/// skipped as a duplicate), and what the commit will be.
pub struct PreparedCommit<'a> {
    library: &'a Library,
    _writer: std::sync::MutexGuard<'a, ()>,
    pub shape: Option<IngestedShape>,
    pub outcome: Committed,
}

impl PreparedCommit<'_> {
    /// After the store finished the task: the stored shape goes into the
    /// indexes (unless it is there already: a commit repeated after its
    /// answer was lost, whose first try the feed brought), and the writer
    /// lock is released.
    pub fn apply(self) -> Result<Committed, LibraryError> {
        if let Some(shape) = &self.shape {
            if !self.library.contains(shape.record.id) {
                self.library.insert_stored(
                    &shape.record,
                    shape.encoding.as_ref().map(|(_, e)| e),
                    shape.extrinsic.as_ref(),
                )?;
            }
        }
        Ok(self.outcome)
    }
}

impl Library {
    /// The stored shape whose mesh is the same content as `mesh` (digest
    /// `digest`), if any: candidates by the digest's exact key and tolerant
    /// measures, then decided vertex by vertex against the stored shape's
    /// upload, loaded with `load` (a shape whose upload was not kept is
    /// decided by its digest alone). The lowest such id.
    pub fn duplicate_of(
        &self,
        mesh: &Mesh,
        digest: &MeshDigest,
        load: &LoadOptions,
    ) -> Result<Option<ShapeId>, LibraryError> {
        Ok(self.duplicate_among(mesh, digest, load, &[])?.0)
    }

    /// [`Library::duplicate_of`] over the candidates not in `examined`;
    /// also returns every candidate it looked at (content never changes, so
    /// a candidate that did not match never will).
    pub(super) fn duplicate_among(
        &self,
        mesh: &Mesh,
        digest: &MeshDigest,
        load: &LoadOptions,
        examined: &[ShapeId],
    ) -> Result<(Option<ShapeId>, Vec<ShapeId>), LibraryError> {
        let mut candidates = self
            .digests
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&digest.key())
            .cloned()
            .unwrap_or_default();
        candidates.retain(|id| !examined.contains(id));
        candidates.sort_unstable();
        let mut looked = examined.to_vec();
        for id in candidates {
            looked.push(id);
            let Some(record) = self.store.shape(id)? else {
                continue;
            };
            if !record.digest.as_ref().is_some_and(|d| d.matches(digest)) {
                continue;
            }
            let upload = if record.upload_kept {
                self.store.upload(&record.content_hash)?
            } else {
                None
            };
            let Some(bytes) = upload else {
                return Ok((Some(id), looked));
            };
            let input = Input {
                bytes: &bytes,
                name: record.file_name.as_deref().or(Some(record.name.as_str())),
                format: record.format.parse().ok(),
                folder: None,
            };
            if let Ok(stored) = heatseek_mesh::load(&input, load) {
                if same_content(mesh, &stored.mesh, DUPLICATE_TOLERANCE) {
                    return Ok((Some(id), looked));
                }
            }
        }
        Ok((None, looked))
    }

    /// Prepares the commit of an ingest task's result: its record and the
    /// encoding, made (exactly, from `processed`) under the vocabulary
    /// current at commit time, so a switch during processing cannot leave
    /// the shape under an old version.
    ///
    /// The mesh is checked against the stored shapes
    /// ([`Library::duplicate_of`], with the load options `load`) before the
    /// writer lock, where a candidate's upload may be loaded, and again
    /// under it for shapes committed in between, so that two uploads of one
    /// mesh processed at once are told apart too: the task records the
    /// shape it repeats, and with [`DuplicatePolicy::Skip`] it finishes
    /// without storing a shape.
    ///
    /// The task is finished by its caller, the worker, in one store
    /// transaction ([`heatseek_store::Store::finish_ingest`] with
    /// [`PreparedCommit::shape`]) while the prepared commit holds the
    /// library's writer lock; then [`PreparedCommit::apply`] adds the shape
    /// to the indexes. In a shared store another process may switch the
    /// vocabulary between the encoding and the finish; the store then
    /// refuses it (`StaleVocabulary`), and the caller follows the switch
    /// ([`Library::catch_up`]) and prepares again.
    pub fn prepare_commit(
        &self,
        task: &mut Task,
        processed: &Processed,
        load: &LoadOptions,
    ) -> Result<PreparedCommit<'_>, LibraryError> {
        let TaskKind::Ingest(ingest) = &task.kind else {
            return Err(LibraryError::Training("not an ingest task".into()));
        };
        let ingest = ingest.clone();
        let record = ShapeRecord {
            id: ingest.shape,
            name: ingest.name.clone(),
            file_name: ingest.file_name.clone(),
            format: processed.format.name().to_string(),
            content_hash: ingest.upload.clone(),
            upload_bytes: ingest.upload_bytes,
            upload_kept: ingest.keep_upload,
            created_ms: now_ms(),
            collection: ingest.collection.clone(),
            stats: processed.stats.clone(),
            repair: processed.repair.clone(),
            spectrum: processed.spectrum_info.clone(),
            shape_dna: processed.shape_dna.clone(),
            digest: Some(processed.digest.clone()),
            resolution: Some(processed.resolution.clone()),
            eigen_attempts: processed.eigen_attempts,
        };
        // Encode outside the writer lock (it costs as much as the signature),
        // then again under it only if a switch came in between.
        let encode = |v: &VocabularyRecord| -> Result<_, LibraryError> {
            Ok((v.version, processed.encode(&v.vocabulary, v.ssbof_time)?))
        };
        // On a shared store, shapes other processes committed until now are
        // taken in first, so that the duplicate check below knows them (two
        // commits of one mesh at the same moment can still miss each other).
        // A change the follower is stuck at (reported by it) does not hold
        // up the commit; a store that is away does.
        if let Err(e) = self.catch_up() {
            if e.is_transient() {
                return Err(e);
            }
        }
        let early = self.vocabulary().map(|v| encode(&v)).transpose()?;
        let (mesh, digest) = (&processed.mesh, &processed.digest);
        // The task's own shape is never its duplicate: a commit repeated
        // after its answer was lost finds its first try in the feed.
        let (found, examined) = self.duplicate_among(mesh, digest, load, &[ingest.shape])?;
        let writer = self.lock_writer();
        task.duplicate_of = match found {
            Some(id) if self.contains(id) => Some(id),
            // Deleted meanwhile, or none: only shapes not yet looked at.
            _ => self.duplicate_among(mesh, digest, load, &examined)?.0,
        };
        if let (Some(of), DuplicatePolicy::Skip) = (task.duplicate_of, ingest.on_duplicate) {
            return Ok(PreparedCommit {
                library: self,
                _writer: writer,
                shape: None,
                outcome: Committed::Skipped { duplicate_of: of },
            });
        }
        let encoding = match (self.vocabulary(), early) {
            (None, _) => None,
            (Some(v), Some(e)) if e.0 == v.version => Some(e),
            (Some(v), _) => Some(encode(&v)?),
        };
        let shape = IngestedShape {
            record: record.clone(),
            summary: processed.summary.clone(),
            encoding,
            thumbnail: processed.thumbnail.clone(),
            extrinsic: processed.extrinsic.clone(),
        };
        Ok(PreparedCommit {
            library: self,
            _writer: writer,
            shape: Some(shape),
            outcome: Committed::Stored(Box::new(record)),
        })
    }

    /// Removes a shape from the store and the indexes.
    pub fn delete(&self, id: ShapeId) -> Result<Option<ShapeRecord>, LibraryError> {
        let _w = self.lock_writer();
        let removed = self.store.delete_shape(id)?;
        self.forget(id);
        Ok(removed)
    }
}
