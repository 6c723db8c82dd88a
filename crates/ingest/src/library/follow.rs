//! Following a shared store's change feed: the other processes' writes
//! applied to this process's indexes.
//!
//! A change that cannot be applied stops the follower at it (applying later
//! changes first could resurrect a deleted shape or mix vocabularies); it
//! is tried again at every tick and reported as [`StuckChange`] in
//! [`Library::feed_status`] (the server's `/health` and `/metrics`) until it
//! goes through. A store that cannot be reached is not a stuck change: the
//! follower waits for it. A follower whose position lies before changes the
//! store has pruned reloads the whole library ([`Library::resync`]).

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use heatseek_mesh::MeshDigest;
use heatseek_store::{
    now_ms, Change, ChangeKind, Encoding, ShapeId, ShapeRecord, StoreError, VocabularyVersion,
};

use super::snapshot::{encoding_indexes, finish_indexes, retag, signature_name, Entry};
use super::status::{FeedStatus, Follower, StuckChange};
use super::types::LibraryError;
use super::Library;
use crate::pipeline::reencode;

fn describe(c: &Change) -> String {
    match c.what {
        ChangeKind::Stored(id) => format!("stored {id}"),
        ChangeKind::Deleted(id) => format!("deleted {id}"),
        ChangeKind::Vocabulary(v) => format!("vocabulary {v}"),
    }
}

impl Library {
    /// Applies the writes of other processes to a shared store (its change
    /// feed, [`heatseek_store::Store::changes`]) to the in-memory indexes:
    /// shapes stored and deleted, vocabulary switches. Returns the changes
    /// applied. A no-op for a store one process owns, whose writes all go
    /// through this library.
    pub fn catch_up(&self) -> Result<usize, LibraryError> {
        use std::sync::atomic::Ordering::SeqCst;
        if !self.store.shared() {
            return Ok(0);
        }
        let _f = self.follow.lock().unwrap_or_else(|e| e.into_inner());
        let mut applied = 0;
        loop {
            let position = self.cursor.load(SeqCst);
            let changes = match self.store.changes(position, 1000) {
                Ok(c) => c,
                Err(StoreError::FeedPruned { floor, .. }) => {
                    tracing::warn!(
                        position,
                        floor,
                        "this process is behind the pruned part of the change feed (it was away \
                         longer than [store] changes_retention_s): reloading the library"
                    );
                    self.resync()?;
                    continue;
                }
                Err(e) => {
                    let e = LibraryError::from(e);
                    if !e.is_transient() {
                        self.note_stuck(position + 1, "unreadable".into(), &e);
                    }
                    return Err(e);
                }
            };
            // A stuck change that is no longer first in line (an operator
            // removed it, or the feed reads again) is stuck no more.
            if changes.first().map(|c| c.seq) != self.follower().stuck.as_ref().map(|s| s.seq) {
                self.clear_stuck(u64::MAX);
            }
            if changes.is_empty() {
                return Ok(applied);
            }
            for c in changes {
                let result = match c.what {
                    ChangeKind::Stored(id) => self.apply_stored(id),
                    ChangeKind::Deleted(id) => {
                        let _w = self.lock_writer();
                        self.forget(id);
                        Ok(())
                    }
                    ChangeKind::Vocabulary(v) => self.apply_switch(v),
                };
                if let Err(e) = result {
                    if !e.is_transient() {
                        self.note_stuck(c.seq, describe(&c), &e);
                    }
                    return Err(e);
                }
                self.cursor.store(c.seq, SeqCst);
                applied += 1;
                self.clear_stuck(c.seq);
            }
        }
    }

    /// [`Library::catch_up`], then reads how far behind the feed's head the
    /// library is (for [`Library::feed_status`]).
    pub fn follow(&self) -> Result<usize, LibraryError> {
        let applied = self.catch_up();
        if self.store.shared() {
            let lag = self.store.feed_lag(self.feed_position())?;
            self.follower().lag = lag;
        }
        applied
    }

    /// The feed position the indexes are current to.
    pub fn feed_position(&self) -> u64 {
        self.cursor.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Where following the feed stands (all zero for a store one process
    /// owns).
    pub fn feed_status(&self) -> FeedStatus {
        let position = self.feed_position();
        let f = self.follower();
        // The lag was read after the last catch-up; changes applied since
        // count as applied.
        let lag_changes = f.lag.head.saturating_sub(position).min(f.lag.changes);
        FeedStatus {
            position,
            head: f.lag.head.max(position),
            lag_changes,
            lag_seconds: if lag_changes == 0 { 0.0 } else { f.lag.seconds },
            stuck: f.stuck.clone(),
            apply_errors: f.apply_errors,
            resyncs: f.resyncs,
        }
    }

    fn follower(&self) -> std::sync::MutexGuard<'_, Follower> {
        self.follower.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn note_stuck(&self, seq: u64, change: String, e: &LibraryError) {
        let position = self.feed_position();
        let mut f = self.follower();
        f.apply_errors += 1;
        // The stuck change exists: the lag counts it at once, not only
        // after the next read of the feed's head (a /health between the
        // two said "stuck" with a lag of 0).
        f.lag.head = f.lag.head.max(seq);
        f.lag.changes = f.lag.changes.max(seq.saturating_sub(position));
        match &mut f.stuck {
            Some(s) if s.seq == seq => {
                s.attempts += 1;
                s.error = e.to_string();
                // Reported at the first failure, then every 100 tries.
                if s.attempts.is_multiple_of(100) {
                    tracing::error!(seq, change = %s.change, attempts = s.attempts, error = %e,
                        "a change of the feed still cannot be applied: this process's library \
                         stays behind it");
                }
            }
            _ => {
                tracing::error!(seq, change = %change, error = %e,
                    "a change of the feed cannot be applied: this process's library stays \
                     behind it (tried again at every follow tick)");
                f.stuck = Some(StuckChange {
                    seq,
                    change,
                    error: e.to_string(),
                    since_ms: now_ms(),
                    attempts: 1,
                });
            }
        }
    }

    /// Forgets a stuck change at or before `seq` (applied, or gone).
    fn clear_stuck(&self, seq: u64) {
        let mut f = self.follower();
        if f.stuck.as_ref().is_some_and(|s| s.seq <= seq) {
            let s = f.stuck.take().expect("stuck");
            tracing::info!(
                seq = s.seq,
                attempts = s.attempts,
                "the follower is past the change it was stopped at"
            );
        }
    }

    /// Reloads the whole library from the store and swaps it in (the
    /// follower fell behind the pruned feed). Changes written meanwhile lie
    /// after the reloaded position and are applied next.
    pub(super) fn resync(&self) -> Result<(), LibraryError> {
        use std::sync::atomic::Ordering::SeqCst;
        let started = Instant::now();
        let loaded =
            super::snapshot::load(&self.store, &self.params, &self.ranking, self.indexes, true)?;
        let _w = self.lock_writer();
        let shapes = loaded.snapshot.shapes.len();
        *self.digests.lock().unwrap_or_else(|e| e.into_inner()) = loaded.digests;
        *self.write() = loaded.snapshot;
        self.count.store(shapes, SeqCst);
        self.cursor.store(loaded.cursor, SeqCst);
        self.follower().resyncs += 1;
        tracing::info!(
            shapes,
            position = loaded.cursor,
            ms = format!("{:.1}", started.elapsed().as_secs_f64() * 1e3),
            "library reloaded from the store"
        );
        Ok(())
    }

    /// A shape another process stored: into the indexes, with its encoding
    /// under the current vocabulary (from the store, or from its summary if
    /// it was committed under an older version just before a switch).
    pub(super) fn apply_stored(&self, id: ShapeId) -> Result<(), LibraryError> {
        if self.contains(id) {
            // Announced again: its extrinsic descriptor was recomputed.
            return self.refresh_extrinsic(id);
        }
        let Some(record) = self.store.shape(id)? else {
            return Ok(()); // deleted since; its delete follows in the feed
        };
        let _w = self.lock_writer();
        if self.contains(id) {
            return Ok(());
        }
        let encoding = match self.vocabulary() {
            // an ingest-only library keeps no bags
            Some(_) if !self.indexes => None,
            None => None,
            Some(v) => match self.store.encoding(v.version, id)? {
                Some(e) => Some(e),
                None => match self.store.summary(id)? {
                    Some(s) => Some(reencode(&s, &v.vocabulary, v.ssbof_time)?),
                    None => None,
                },
            },
        };
        let extrinsic = if self.indexes {
            self.store.extrinsic(id)?
        } else {
            None
        };
        self.insert_stored(&record, encoding.as_ref(), extrinsic.as_ref())
    }

    /// Takes a held shape's extrinsic descriptor from the store again.
    pub(super) fn refresh_extrinsic(&self, id: ShapeId) -> Result<(), LibraryError> {
        if !self.indexes {
            return Ok(());
        }
        let d = self.store.extrinsic(id)?;
        let _w = self.lock_writer();
        let mut s = self.write();
        let Some(tag) = s.shapes.get(&id).map(|e| e.tag) else {
            return Ok(()); // deleted meanwhile
        };
        s.extrinsic.remove(id);
        if let Some(d) = d {
            s.insert_extrinsic(id, tag, &d)?;
        }
        Ok(())
    }

    /// Adds a stored shape to the digests and indexes (writer lock held).
    pub(super) fn insert_stored(
        &self,
        record: &ShapeRecord,
        encoding: Option<&Encoding>,
        extrinsic: Option<&heatseek_store::ExtrinsicDescriptor>,
    ) -> Result<(), LibraryError> {
        let digest = record.digest.as_ref().map(MeshDigest::key);
        if let Some(d) = digest {
            self.digests
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .entry(d)
                .or_default()
                .push(record.id);
        }
        let mut s = self.write();
        let tag = s.tag_for(record.collection.as_deref());
        if self.indexes {
            s.dna.insert_tagged(record.id, tag, &record.shape_dna)?;
            // A recomputed descriptor replaces the one held.
            s.extrinsic.remove(record.id);
            if let Some(d) = extrinsic {
                s.insert_extrinsic(record.id, tag, d)?;
            }
        }
        if let Some(e) = encoding {
            s.insert_encoding(record.id, tag, e, self.ranking.bag_normalization)?;
        }
        s.shapes.insert(
            record.id,
            Entry {
                name: record.name.as_str().into(),
                tag,
                digest,
            },
        );
        self.count
            .store(s.shapes.len(), std::sync::atomic::Ordering::SeqCst);
        Ok(())
    }

    /// Removes a shape from the digests and indexes (writer lock held).
    pub(super) fn forget(&self, id: ShapeId) {
        let mut s = self.write();
        let Some(entry) = s.shapes.remove(&id) else {
            return;
        };
        if let Some(d) = entry.digest {
            let mut digests = self.digests.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(ids) = digests.get_mut(&d) {
                ids.retain(|&i| i != id);
                if ids.is_empty() {
                    digests.remove(&d);
                }
            }
        }
        self.count
            .store(s.shapes.len(), std::sync::atomic::Ordering::SeqCst);
        s.dna.remove(id);
        s.extrinsic.remove(id);
        if let Some(i) = &mut s.bof {
            i.remove(id);
        }
        if let Some(i) = &mut s.ssbof {
            i.remove(id);
        }
    }

    /// Another process switched the vocabulary to `version`: the indexes
    /// are rebuilt from its stored encodings (without the writer lock; the
    /// shapes applied meanwhile are caught up under it) and swapped in one
    /// step, so that no search sees two versions.
    pub(super) fn apply_switch(&self, version: VocabularyVersion) -> Result<(), LibraryError> {
        if self.vocabulary().is_some_and(|v| v.version >= version) {
            return Ok(());
        }
        let record = Arc::new(self.store.vocabulary(version)?.ok_or_else(|| {
            heatseek_store::StoreError::Corrupt(format!("vocabulary {version} is missing"))
        })?);
        if record.vocabulary.signature != self.params.signature {
            return Err(LibraryError::SignatureMismatch {
                store: signature_name(&record.vocabulary.signature),
                config: signature_name(&self.params.signature),
            });
        }
        if !self.indexes {
            let _w = self.lock_writer();
            self.write().vocabulary = Some(record);
            return Ok(());
        }
        let started = Instant::now();
        let (mut bof, mut ssbof) =
            encoding_indexes(record.vocabulary.words(), self.len(), &self.ranking)?;
        self.store.scan_encodings(version, &mut |id, e| {
            bof.insert(id, &self.ranked(&e.bof))
                .and_then(|_| ssbof.insert(id, &self.ranked(&e.ssbof)))
                .map_err(|e| heatseek_store::StoreError::Encode(e.to_string()))
        })?;
        // The radii of the new version are computed before the switch,
        // outside the writer lock: the old version keeps ranking (scaled)
        // meanwhile, and the shapes applied since are added under the lock
        // below, keeping them exact.
        finish_indexes(&mut bof, &mut ssbof, &self.ranking, true);
        let _w = self.lock_writer();
        let tags: HashMap<ShapeId, u32> = self
            .read()
            .shapes
            .iter()
            .map(|(&id, e)| (id, e.tag))
            .collect();
        for &id in tags.keys() {
            if !bof.contains(id) {
                let e = match self.store.encoding(version, id)? {
                    Some(e) => Some(e),
                    None => match self.store.summary(id)? {
                        Some(s) => Some(reencode(&s, &record.vocabulary, record.ssbof_time)?),
                        None => None,
                    },
                };
                if let Some(e) = e {
                    bof.insert(id, &self.ranked(&e.bof))?;
                    ssbof.insert(id, &self.ranked(&e.ssbof))?;
                }
            }
        }
        retag(&mut bof, &mut ssbof, &tags)?;
        {
            let mut s = self.write();
            s.vocabulary = Some(record.clone());
            s.bof = Some(bof);
            s.ssbof = Some(ssbof);
        }
        tracing::info!(
            vocabulary = version,
            shapes = tags.len(),
            ms = format!("{:.1}", started.elapsed().as_secs_f64() * 1e3),
            "followed a vocabulary switch made by another process"
        );
        // (the process that switched may hold no index: a worker)
        if let Err(e) = self.checkpoint_radii() {
            tracing::warn!(error = %e, "the new vocabulary's radii could not be checkpointed");
        }
        Ok(())
    }
}
