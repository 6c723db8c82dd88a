//! What searches read ([`Snapshot`]), and loading it from the store.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::time::Instant;

use heatseek_index::{Index, Metric};
use heatseek_store::{
    Encoding, ExtrinsicDescriptor, ShapeId, ShapeRecord, Store, VocabularyRecord,
};

use super::types::{LibraryError, Method};
use crate::pipeline::{reencode, PipelineParams};
use crate::ranking::{normalize_bag, BagNormalization, RankingParams};

pub(super) struct Entry {
    pub(super) name: Arc<str>,
    pub(super) tag: u32,
    /// The digest key (see [`Library::digests`]), to forget it on delete.
    pub(super) digest: Option<[u64; 3]>,
}

/// What searches read: one consistent version of everything.
pub(super) struct Snapshot {
    pub(super) vocabulary: Option<Arc<VocabularyRecord>>,
    pub(super) bof: Option<Index>,
    pub(super) ssbof: Option<Index>,
    pub(super) dna: Index,
    /// The extrinsic descriptors of [`crate::EXTRINSIC_KIND`] (shapes stored
    /// before heatseek computed them are absent until recomputed).
    pub(super) extrinsic: Index,
    pub(super) shapes: HashMap<ShapeId, Entry>,
    /// Collection name → index tag (0 = no collection).
    pub(super) collections: HashMap<String, u32>,
}

/// Libraries this large get the SS-BoF index's 8-bit codes (exact
/// pre-filter); below it the plain scan is already fast.
pub(super) const CODES_FROM: usize = 20_000;

impl Snapshot {
    pub(super) fn tag_for(&mut self, collection: Option<&str>) -> u32 {
        match collection {
            None => 0,
            Some(c) => {
                let next = self.collections.len() as u32 + 1;
                *self.collections.entry(c.to_string()).or_insert(next)
            }
        }
    }

    /// Adds a stored encoding as the indexes hold it (`normalization`:
    /// `[ranking] bag_normalization`).
    pub(super) fn insert_encoding(
        &mut self,
        id: ShapeId,
        tag: u32,
        e: &Encoding,
        normalization: BagNormalization,
    ) -> Result<(), LibraryError> {
        if let (Some(bof), Some(ssbof)) = (&mut self.bof, &mut self.ssbof) {
            bof.insert_tagged(id, tag, &normalize_bag(&e.bof, normalization))?;
            ssbof.insert_tagged(id, tag, &normalize_bag(&e.ssbof, normalization))?;
        }
        Ok(())
    }

    /// Adds a stored extrinsic descriptor if it is of the kind this build
    /// computes (another kind would not compare: it waits for a recompute).
    pub(super) fn insert_extrinsic(
        &mut self,
        id: ShapeId,
        tag: u32,
        d: &ExtrinsicDescriptor,
    ) -> Result<(), heatseek_store::StoreError> {
        if d.kind == crate::EXTRINSIC_KIND && d.values.len() == crate::EXTRINSIC_VALUES {
            self.extrinsic
                .insert_tagged(id, tag, &d.values)
                .map_err(|e| {
                    heatseek_store::StoreError::Corrupt(format!(
                        "extrinsic descriptor of shape {id}: {e}"
                    ))
                })?;
        }
        Ok(())
    }

    /// The index a method searches (`None`: a bag method before any
    /// vocabulary).
    pub(super) fn index(&self, method: Method) -> Option<&Index> {
        match method {
            Method::Shapedna => Some(&self.dna),
            Method::Extrinsic => Some(&self.extrinsic),
            // (its bag side; the extrinsic side is `extrinsic`)
            Method::Fused => self.ssbof.as_ref(),
            Method::Bof => self.bof.as_ref(),
            Method::Ssbof => self.ssbof.as_ref(),
        }
    }
}

/// A signature with its parameters, for messages.
pub(super) fn signature_name(s: &heatseek_descriptor::SignatureParams) -> String {
    format!("{s:?}")
}

/// The index of the extrinsic descriptors (L1, as compared in the study).
pub(super) fn extrinsic_index(capacity: usize) -> Result<Index, LibraryError> {
    Ok(Index::with_capacity(
        Metric::L1,
        crate::EXTRINSIC_VALUES,
        capacity,
    )?)
}

/// Empty BoF and SS-BoF indexes for a vocabulary of `words`, with room for
/// `capacity` shapes; the SS-BoF rows in a file under `[ranking]
/// ssbof_rows_dir` when it names one.
pub(super) fn encoding_indexes(
    words: usize,
    capacity: usize,
    ranking: &RankingParams,
) -> Result<(Index, Index), LibraryError> {
    let bof = Index::with_capacity(Metric::L1, words, capacity)?;
    let ssbof = if ranking.ssbof_rows_dir.is_empty() {
        Index::with_capacity(Metric::L1, words * (words + 1) / 2, capacity)?
    } else {
        // (the room reserved in the file, not in memory: the rows go to the
        // file as they come, never all in memory at once)
        let mut ssbof = Index::new(Metric::L1, words * (words + 1) / 2)?;
        let file = tempfile::tempfile_in(&ranking.ssbof_rows_dir).map_err(|e| {
            heatseek_index::IndexError::RowsFile {
                message: format!("[ranking] ssbof_rows_dir {}: {e}", ranking.ssbof_rows_dir),
            }
        })?;
        ssbof.keep_rows_in(file)?;
        ssbof.reserve(capacity)?;
        ssbof
    };
    Ok((bof, ssbof))
}

/// Readies freshly filled encoding indexes for searching: the SS-BoF codes
/// of a large library, and the neighbourhood lists of `[ranking]
/// neighbourhood`, computed now (`now`) or planned, for
/// [`super::Library::build_neighbourhoods_step`] to compute while searches
/// rank without them.
pub(super) fn finish_indexes(
    bof: &mut Index,
    ssbof: &mut Index,
    ranking: &RankingParams,
    now: bool,
) {
    if ssbof.len() >= CODES_FROM {
        ssbof.build_codes();
    }
    let k = ranking.neighbourhood;
    bof.set_neighbourhood_build(ranking.radii.neighbourhood_build());
    ssbof.set_neighbourhood_build(ranking.radii.neighbourhood_build());
    if now {
        let started = Instant::now();
        bof.keep_neighbourhoods(k);
        ssbof.keep_neighbourhoods(k);
        if k > 0 {
            tracing::debug!(
                shapes = bof.len(),
                ms = started.elapsed().as_secs_f64() * 1e3,
                "neighbourhood scales built"
            );
        }
    } else {
        bof.plan_neighbourhoods(k);
        ssbof.plan_neighbourhoods(k);
    }
}

/// What [`load`] read: the snapshot, the digests' candidates, and the
/// feed position they are current to.
pub(super) struct Loaded {
    pub(super) snapshot: Snapshot,
    pub(super) digests: HashMap<[u64; 3], Vec<ShapeId>>,
    pub(super) cursor: u64,
}

/// Reads everything searches need from the store: records, the current
/// vocabulary and its encodings (indexes only if `indexes`). Shapes without
/// an encoding under the current vocabulary (none, unless a crash
/// interrupted a write) are re-encoded from their summaries and the
/// encodings written back. The neighbourhood lists are computed now if
/// `build_now`, else planned (see [`finish_indexes`]).
pub(super) fn load(
    store: &Arc<dyn Store>,
    params: &PipelineParams,
    ranking: &RankingParams,
    indexes: bool,
    build_now: bool,
) -> Result<Loaded, LibraryError> {
    // A shared store: the feed position is read before the load, so that
    // writes made during it are applied (again, harmlessly) afterwards.
    let cursor = store.change_head()?;
    let current = store.current_vocabulary()?;
    let vocabulary = match current {
        Some(v) => Some(Arc::new(store.vocabulary(v)?.ok_or_else(|| {
            heatseek_store::StoreError::Corrupt(format!("current vocabulary {v} is missing"))
        })?)),
        None => None,
    };
    if let Some(v) = &vocabulary {
        if v.vocabulary.signature != params.signature {
            return Err(LibraryError::SignatureMismatch {
                store: signature_name(&v.vocabulary.signature),
                config: signature_name(&params.signature),
            });
        }
    }
    let count = store.shape_count()?;
    let mut snap = Snapshot {
        vocabulary: vocabulary.clone(),
        bof: None,
        ssbof: None,
        dna: Index::with_capacity(
            Metric::L2,
            params.shape_dna,
            if indexes { count } else { 0 },
        )?,
        extrinsic: extrinsic_index(if indexes { count } else { 0 })?,
        shapes: HashMap::with_capacity(count),
        collections: HashMap::new(),
    };
    if let (Some(v), true) = (&vocabulary, indexes) {
        let (bof, ssbof) = encoding_indexes(v.vocabulary.words(), count, ranking)?;
        snap.bof = Some(bof);
        snap.ssbof = Some(ssbof);
    }
    let mut digests: HashMap<[u64; 3], Vec<ShapeId>> = HashMap::new();
    // Each record goes into the snapshot as it is read (see the encodings
    // below for why nothing is collected first).
    // An index's own error (a stored vector of another length) stops the
    // scan and is returned as it is, not as a store error.
    let mut failed: Option<LibraryError> = None;
    let keep = |failed: &mut Option<LibraryError>, r: Result<(), LibraryError>| {
        r.map_err(|e| {
            *failed = Some(e);
            heatseek_store::StoreError::Corrupt("stopped by an index error".into())
        })
    };
    let scanned = store.scan_shapes(&mut |r: ShapeRecord| {
        let digest = r.digest.map(|d| d.key());
        if let Some(d) = digest {
            digests.entry(d).or_default().push(r.id);
        }
        let tag = snap.tag_for(r.collection.as_deref());
        if indexes {
            keep(
                &mut failed,
                snap.dna
                    .insert_tagged(r.id, tag, &r.shape_dna)
                    .map_err(LibraryError::from),
            )?;
        }
        snap.shapes.insert(
            r.id,
            Entry {
                name: r.name.into(),
                tag,
                digest,
            },
        );
        Ok(())
    });
    stopped(scanned, &mut failed)?;
    if indexes {
        store.scan_extrinsic(&mut |id, d| {
            if let Some(tag) = snap.shapes.get(&id).map(|s| s.tag) {
                snap.insert_extrinsic(id, tag, &d)?;
            }
            Ok(())
        })?;
    }
    if let (Some(v), true) = (&vocabulary, indexes) {
        // Each encoding goes into the indexes as it is read: collecting them
        // first held a second copy of every bag (4.9 KB a shape) at the peak
        // of a start, and the allocator kept most of it after.
        let mut seen = HashSet::with_capacity(count);
        let scanned = store.scan_encodings(v.version, &mut |id, e| {
            if let Some(tag) = snap.shapes.get(&id).map(|s| s.tag) {
                keep(
                    &mut failed,
                    snap.insert_encoding(id, tag, &e, ranking.bag_normalization),
                )?;
                seen.insert(id);
            }
            Ok(())
        });
        stopped(scanned, &mut failed)?;
        let missing: Vec<ShapeId> = snap
            .shapes
            .keys()
            .filter(|id| !seen.contains(id))
            .copied()
            .collect();
        let mut batch = Vec::new();
        for id in missing {
            if let Some(summary) = store.summary(id)? {
                let e = reencode(&summary, &v.vocabulary, v.ssbof_time)?;
                let tag = snap.shapes[&id].tag;
                snap.insert_encoding(id, tag, &e, ranking.bag_normalization)?;
                batch.push((id, e));
            }
        }
        if !batch.is_empty() {
            store.put_encodings(v.version, &batch)?;
            store.flush()?;
        }
        if let (Some(bof), Some(ssbof)) = (&mut snap.bof, &mut snap.ssbof) {
            // The stored checkpoint's radii, then only what it lacks.
            super::checkpoint::restore(&**store, v.version, ranking, bof, ssbof)?;
            finish_indexes(bof, ssbof, ranking, build_now);
        }
    }
    Ok(Loaded {
        snapshot: snap,
        digests,
        cursor,
    })
}

/// The outcome of a scan whose callback may have kept an error of its own
/// in `failed` (returned first: the store's error is only its echo).
fn stopped(
    scanned: Result<(), heatseek_store::StoreError>,
    failed: &mut Option<LibraryError>,
) -> Result<(), LibraryError> {
    match (failed.take(), scanned) {
        (Some(e), _) => Err(e),
        (None, r) => Ok(r?),
    }
}

/// Re-inserts the encodings whose index tag (collection) differs from the
/// live snapshot's `tags`, and drops those of shapes no longer in it.
pub(super) fn retag(
    bof: &mut Index,
    ssbof: &mut Index,
    tags: &HashMap<ShapeId, u32>,
) -> Result<(), LibraryError> {
    let ids: Vec<ShapeId> = bof.ids().to_vec();
    for id in ids {
        match tags.get(&id) {
            None => {
                bof.remove(id);
                ssbof.remove(id);
            }
            Some(&tag) if bof.tag(id) != Some(tag) => {
                bof.set_tag(id, tag);
                ssbof.set_tag(id, tag);
            }
            Some(_) => {}
        }
    }
    Ok(())
}
