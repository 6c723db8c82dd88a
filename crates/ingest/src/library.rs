//! The library: the store plus the in-memory indexes searches answer from.
//!
//! One [`Snapshot`] (vocabulary, BoF/SS-BoF/Shape DNA indexes, names) sits
//! behind a read–write lock: a search holds the read side for its whole scan,
//! so it sees one vocabulary version; writers (ingest commits, deletes, the
//! vocabulary switch) are serialized by a separate writer mutex and take the
//! write side only for the in-memory update, after the store has
//! acknowledged. A retrain trains and re-encodes without either lock, then
//! switches in one short critical section (see [`Library::retrain`]).

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

use heatseek_descriptor::{Vocabulary, VocabularyParams};
use heatseek_index::{Filter, Index, Metric, SearchParams};
use heatseek_mesh::{same_content, Input, LoadOptions, Mesh, MeshDigest};
use heatseek_store::{
    now_ms, ChangeKind, DuplicatePolicy, Encoding, IngestedShape, RetrainTask, ShapeId,
    ShapeRecord, Store, Task, TaskKind, VocabularyRecord, VocabularyVersion,
};
use serde::{Deserialize, Serialize};

use crate::pipeline::{reencode, PipelineParams, Processed};
use crate::ranking::{expand_query, normalize_bag, BagNormalization, RankingParams};
use crate::PipelineError;

/// How shapes are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Spatially-sensitive bag of features, L1 (eq. 8–9).
    #[default]
    Ssbof,
    /// Bag of features, L1 (eq. 6–7).
    Bof,
    /// The first eigenvalues, L2 (the paper's baseline).
    Shapedna,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Ssbof => "ssbof",
            Method::Bof => "bof",
            Method::Shapedna => "shapedna",
        }
    }

    pub fn needs_vocabulary(self) -> bool {
        !matches!(self, Method::Shapedna)
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Method, String> {
        match s.to_ascii_lowercase().as_str() {
            "ssbof" | "ss-bof" => Ok(Method::Ssbof),
            "bof" => Ok(Method::Bof),
            "shapedna" | "shape-dna" | "dna" => Ok(Method::Shapedna),
            other => Err(format!(
                "unknown method `{other}` (expected ssbof, bof or shapedna)"
            )),
        }
    }
}

/// One ranked result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Match {
    pub id: ShapeId,
    pub name: String,
    pub distance: f32,
    pub rank: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchResult {
    pub matches: Vec<Match>,
    pub method: Method,
    /// The vocabulary version the BoF/SS-BoF distances were computed under.
    pub vocabulary: Option<VocabularyVersion>,
}

/// Why a search or write could not be done.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    #[error(
        "no vocabulary has been trained yet, so `{0}` cannot be used: train one with \
         POST /vocabulary/retrain (or `heatseek ingest` of a library), or search with method=shapedna"
    )]
    NoVocabulary(&'static str),
    #[error("shape {0} not found")]
    ShapeNotFound(ShapeId),
    #[error("store: {0}")]
    Store(#[from] heatseek_store::StoreError),
    #[error("index: {0}")]
    Index(#[from] heatseek_index::IndexError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error("cannot train a vocabulary: {0}")]
    Training(String),
    #[error(
        "the store's current vocabulary was trained on the signature {store}, but the \
         configuration asks for {config}: new shapes would be encoded under words of another \
         signature. Set [pipeline.signature] to the store's (stores made before heatseek \
         switched its default to the log-HKS need `[pipeline.signature.hks]`, those made \
         before its t0 became 512 `[pipeline.signature.log_hks] t0 = 1024`), or ingest into \
         a new data directory"
    )]
    SignatureMismatch { store: String, config: String },
}

struct Entry {
    name: Arc<str>,
    tag: u32,
    /// The digest key (see [`Library::digests`]), to forget it on delete.
    digest: Option<[u64; 3]>,
}

/// What searches read: one consistent version of everything.
struct Snapshot {
    vocabulary: Option<Arc<VocabularyRecord>>,
    bof: Option<Index>,
    ssbof: Option<Index>,
    dna: Index,
    shapes: HashMap<ShapeId, Entry>,
    /// Collection name → index tag (0 = no collection).
    collections: HashMap<String, u32>,
}

/// Libraries this large get the SS-BoF index's 8-bit codes (exact
/// pre-filter); below it the plain scan is already fast.
const CODES_FROM: usize = 20_000;

impl Snapshot {
    fn tag_for(&mut self, collection: Option<&str>) -> u32 {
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
    fn insert_encoding(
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

    /// Drops the neighbourhood scales once the library has outgrown
    /// `[ranking] neighbourhood_max_shapes` (see [`finish_indexes`]).
    fn bound_neighbourhoods(&mut self, ranking: &RankingParams) {
        if let (Some(bof), Some(ssbof)) = (&mut self.bof, &mut self.ssbof) {
            if bof.neighbourhood_k().is_some() && neighbourhood_k(ranking, bof.len()) == 0 {
                bof.keep_neighbourhoods(0);
                ssbof.keep_neighbourhoods(0);
                tracing::warn!(
                    shapes = bof.len(),
                    max = ranking.neighbourhood_max_shapes,
                    "the library outgrew [ranking] neighbourhood_max_shapes: BoF and SS-BoF \
                     rank without neighbourhood scaling from now on"
                );
            }
        }
    }

    /// The index a method searches (`None`: a bag method before any
    /// vocabulary).
    fn index(&self, method: Method) -> Option<&Index> {
        match method {
            Method::Shapedna => Some(&self.dna),
            Method::Bof => self.bof.as_ref(),
            Method::Ssbof => self.ssbof.as_ref(),
        }
    }
}

/// A signature with its parameters, for messages.
fn signature_name(s: &heatseek_descriptor::SignatureParams) -> String {
    format!("{s:?}")
}

fn encoding_indexes(words: usize, capacity: usize) -> Result<(Index, Index), LibraryError> {
    Ok((
        Index::with_capacity(Metric::L1, words, capacity)?,
        Index::with_capacity(Metric::L1, words * (words + 1) / 2, capacity)?,
    ))
}

/// Readies freshly filled encoding indexes for searching: the SS-BoF codes
/// of a large library, and the neighbourhood scales of `[ranking]
/// neighbourhood` while the library is within `neighbourhood_max_shapes`.
fn finish_indexes(bof: &mut Index, ssbof: &mut Index, ranking: &RankingParams) {
    if ssbof.len() >= CODES_FROM {
        ssbof.build_codes();
    }
    let k = neighbourhood_k(ranking, bof.len());
    if k > 0 {
        let started = Instant::now();
        bof.keep_neighbourhoods(k);
        ssbof.keep_neighbourhoods(k);
        tracing::debug!(
            shapes = bof.len(),
            ms = started.elapsed().as_secs_f64() * 1e3,
            "neighbourhood scales built"
        );
    } else {
        bof.keep_neighbourhoods(0);
        ssbof.keep_neighbourhoods(0);
    }
}

/// The neighbourhood k for a library of `shapes` (0: no scaling).
fn neighbourhood_k(ranking: &RankingParams, shapes: usize) -> usize {
    if shapes > ranking.neighbourhood_max_shapes {
        0
    } else {
        ranking.neighbourhood
    }
}

/// What a query model is compared by.
#[derive(Debug, Clone)]
pub struct QueryVectors {
    pub vocabulary: Option<VocabularyVersion>,
    pub encoding: Option<Encoding>,
    pub shape_dna: Vec<f32>,
}

/// A search's nearest hit closer than this fraction of the second's is the
/// query itself (a stored shape's copy: the same vector up to the rounding
/// of a moved or re-encoded file, about 1e-8 of the next distance; the
/// same-shape tests ask for 1%).
const SELF_MATCH: f32 = 1e-3;

/// Figures of the loaded library.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LibraryStats {
    pub shapes: usize,
    pub vocabulary: Option<VocabularyVersion>,
    pub index_bytes: usize,
    pub load_ms: f64,
}

/// Where two meshes count as the same content: every vertex within this
/// fraction of the bounding-box diagonal of its counterpart (a million times
/// single-precision rounding, a millionth of the size).
pub const DUPLICATE_TOLERANCE: f64 = 1e-6;

/// What [`Library::commit`] did with an ingest task's shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Committed {
    /// Stored (`task.duplicate_of` says if it repeats a stored shape).
    Stored(Box<ShapeRecord>),
    /// Not stored: it repeats `duplicate_of`, and the task asked to skip.
    Skipped { duplicate_of: ShapeId },
}

pub struct Library {
    store: Arc<dyn Store>,
    /// Digest key (vertex and face counts, connectivity hash) → the shapes
    /// with it: the candidates of a duplicate check. 40-odd bytes a shape;
    /// the digests themselves stay in the store's records.
    digests: Mutex<HashMap<[u64; 3], Vec<ShapeId>>>,
    params: PipelineParams,
    vocabulary_params: VocabularyParams,
    ranking: RankingParams,
    state: RwLock<Snapshot>,
    writer: Mutex<()>,
    load_ms: f64,
    /// The running settings against those of the stored shapes.
    settings: crate::SettingsCheck,
    /// Shapes in the indexes, readable without the lock (health checks).
    count: std::sync::atomic::AtomicUsize,
    /// A shared store's change feed position up to which the indexes are
    /// current ([`Library::catch_up`]).
    cursor: std::sync::atomic::AtomicU64,
    /// Held while applying the feed (one follower at a time).
    follow: Mutex<()>,
    /// Whether the search indexes are kept ([`Library::open_for_ingest`]).
    indexes: bool,
}

impl Library {
    /// Loads the indexes from the store. Encodings left by a retrain that did
    /// not switch (a crash) are removed; shapes without an encoding under the
    /// current vocabulary (none, unless a crash interrupted a write) are
    /// re-encoded from their summaries.
    pub fn open(
        store: Arc<dyn Store>,
        params: PipelineParams,
        vocabulary_params: VocabularyParams,
    ) -> Result<Library, LibraryError> {
        Self::open_with(store, params, vocabulary_params, RankingParams::default())
    }

    /// [`Library::open`] with the search-time comparison `ranking`.
    pub fn open_with(
        store: Arc<dyn Store>,
        params: PipelineParams,
        vocabulary_params: VocabularyParams,
        ranking: RankingParams,
    ) -> Result<Library, LibraryError> {
        Self::open_inner(store, params, vocabulary_params, ranking, true)
    }

    /// A library that ingests and retrains but does not search: it keeps
    /// the vocabulary, the shapes' ids and digests (what commits and
    /// duplicate checks need), not the BoF, SS-BoF and Shape DNA indexes
    /// (6.6 KB a shape). For `heatseek worker` on a shared store, where the
    /// query nodes hold the indexes.
    pub fn open_for_ingest(
        store: Arc<dyn Store>,
        params: PipelineParams,
        vocabulary_params: VocabularyParams,
        ranking: RankingParams,
    ) -> Result<Library, LibraryError> {
        Self::open_inner(store, params, vocabulary_params, ranking, false)
    }

    /// Whether this library holds the search indexes (see
    /// [`Library::open_for_ingest`]).
    pub fn has_indexes(&self) -> bool {
        self.indexes
    }

    fn open_inner(
        store: Arc<dyn Store>,
        params: PipelineParams,
        vocabulary_params: VocabularyParams,
        ranking: RankingParams,
        indexes: bool,
    ) -> Result<Library, LibraryError> {
        let start = Instant::now();
        // A shared store: the feed position is read before the load, so that
        // writes made during it are applied (again, harmlessly) afterwards.
        let cursor = store.change_head()?;
        let current = store.current_vocabulary()?;
        if !store.shared() {
            // Encodings of a retrain that crashed before its switch. In a
            // shared store they may be another process's retrain at work:
            // the next switch removes them.
            store.retain_encodings(current)?;
        }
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
            shapes: HashMap::with_capacity(count),
            collections: HashMap::new(),
        };
        if let (Some(v), true) = (&vocabulary, indexes) {
            let (bof, ssbof) = encoding_indexes(v.vocabulary.words(), count)?;
            snap.bof = Some(bof);
            snap.ssbof = Some(ssbof);
        }
        let mut records = Vec::new();
        let mut digests: HashMap<[u64; 3], Vec<ShapeId>> = HashMap::new();
        store.scan_shapes(&mut |r: ShapeRecord| {
            if let Some(d) = &r.digest {
                digests.entry(d.key()).or_default().push(r.id);
            }
            records.push((
                r.id,
                r.name,
                r.collection,
                r.shape_dna,
                r.digest.map(|d| d.key()),
            ));
            Ok(())
        })?;
        for (id, name, collection, dna, digest) in records {
            let tag = snap.tag_for(collection.as_deref());
            if indexes {
                snap.dna.insert_tagged(id, tag, &dna)?;
            }
            snap.shapes.insert(
                id,
                Entry {
                    name: name.into(),
                    tag,
                    digest,
                },
            );
        }
        if let (Some(v), true) = (&vocabulary, indexes) {
            let mut encoded = Vec::with_capacity(count);
            store.scan_encodings(v.version, &mut |id, e| {
                encoded.push((id, e));
                Ok(())
            })?;
            let mut seen = HashSet::with_capacity(encoded.len());
            for (id, e) in encoded {
                if let Some(tag) = snap.shapes.get(&id).map(|s| s.tag) {
                    snap.insert_encoding(id, tag, &e, ranking.bag_normalization)?;
                    seen.insert(id);
                }
            }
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
                finish_indexes(bof, ssbof, &ranking);
                if bof.neighbourhood_k().is_none() && ranking.neighbourhood > 0 {
                    tracing::warn!(
                        shapes = bof.len(),
                        max = ranking.neighbourhood_max_shapes,
                        "the library is larger than [ranking] neighbourhood_max_shapes: \
                         BoF and SS-BoF rank without neighbourhood scaling"
                    );
                }
            }
        }
        let shapes = snap.shapes.len();
        let running = crate::settings::descriptor_settings(&params);
        let settings = if shapes == 0 {
            // an empty store takes the running settings
            store.set_pipeline_settings(&running.to_string())?;
            crate::SettingsCheck::Match
        } else {
            crate::settings::compare(store.pipeline_settings()?.as_deref(), &running)
        };
        match &settings {
            crate::SettingsCheck::Match => {}
            crate::SettingsCheck::Unknown => tracing::info!(
                "the store does not record the pipeline settings of its {shapes} shapes (made \
                 before heatseek recorded them); searches by model assume they are the running ones"
            ),
            crate::SettingsCheck::Differ(d) => tracing::warn!(
                "the {shapes} stored shapes were computed with other pipeline settings than the \
                 running ones ({}): a model searched now is described differently from its stored \
                 copy. Run with the store's settings, or ingest into a new data directory",
                d.join("; ")
            ),
        }
        Ok(Library {
            settings,
            count: std::sync::atomic::AtomicUsize::new(shapes),
            digests: Mutex::new(digests),
            store,
            params,
            vocabulary_params,
            ranking,
            state: RwLock::new(snap),
            writer: Mutex::new(()),
            load_ms: start.elapsed().as_secs_f64() * 1e3,
            cursor: std::sync::atomic::AtomicU64::new(cursor),
            follow: Mutex::new(()),
            indexes,
        })
    }

    /// Applies the writes of other processes to a shared store (its change
    /// feed, [`Store::changes`]) to the in-memory indexes: shapes stored and
    /// deleted, vocabulary switches. Returns the changes read. A no-op for a
    /// store one process owns, whose writes all go through this library.
    pub fn catch_up(&self) -> Result<usize, LibraryError> {
        use std::sync::atomic::Ordering::SeqCst;
        if !self.store.shared() {
            return Ok(0);
        }
        let _f = self.follow.lock().unwrap_or_else(|e| e.into_inner());
        let mut read = 0;
        loop {
            let changes = self.store.changes(self.cursor.load(SeqCst), 1000)?;
            if changes.is_empty() {
                return Ok(read);
            }
            read += changes.len();
            for c in changes {
                match c.what {
                    ChangeKind::Stored(id) => self.apply_stored(id)?,
                    ChangeKind::Deleted(id) => {
                        let _w = self.lock_writer();
                        self.forget(id);
                    }
                    ChangeKind::Vocabulary(v) => self.apply_switch(v)?,
                }
                self.cursor.store(c.seq, SeqCst);
            }
        }
    }

    /// The feed position the indexes are current to.
    pub fn feed_position(&self) -> u64 {
        self.cursor.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// A shape another process stored: into the indexes, with its encoding
    /// under the current vocabulary (from the store, or from its summary if
    /// it was committed under an older version just before a switch).
    fn apply_stored(&self, id: ShapeId) -> Result<(), LibraryError> {
        if self.contains(id) {
            return Ok(());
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
        self.insert_stored(&record, encoding.as_ref())
    }

    /// Adds a stored shape to the digests and indexes (writer lock held).
    fn insert_stored(
        &self,
        record: &ShapeRecord,
        encoding: Option<&Encoding>,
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
        }
        if let Some(e) = encoding {
            s.insert_encoding(record.id, tag, e, self.ranking.bag_normalization)?;
            s.bound_neighbourhoods(&self.ranking);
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
    fn forget(&self, id: ShapeId) {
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
    fn apply_switch(&self, version: VocabularyVersion) -> Result<(), LibraryError> {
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
        let (mut bof, mut ssbof) = encoding_indexes(record.vocabulary.words(), self.len())?;
        self.store.scan_encodings(version, &mut |id, e| {
            bof.insert(id, &self.ranked(&e.bof))
                .and_then(|_| ssbof.insert(id, &self.ranked(&e.ssbof)))
                .map_err(|e| heatseek_store::StoreError::Encode(e.to_string()))
        })?;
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
        finish_indexes(&mut bof, &mut ssbof, &self.ranking);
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
        Ok(())
    }

    /// How the running pipeline settings compare with those the stored
    /// shapes were computed with (see [`crate::settings`]).
    pub fn settings_check(&self) -> &crate::SettingsCheck {
        &self.settings
    }

    pub fn store(&self) -> &Arc<dyn Store> {
        &self.store
    }

    pub fn params(&self) -> &PipelineParams {
        &self.params
    }

    pub fn ranking(&self) -> &RankingParams {
        &self.ranking
    }

    /// A stored bag as the indexes hold it.
    fn ranked(&self, bag: &[f32]) -> Vec<f32> {
        normalize_bag(bag, self.ranking.bag_normalization)
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, Snapshot> {
        self.state.read().unwrap_or_else(|e| e.into_inner())
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, Snapshot> {
        self.state.write().unwrap_or_else(|e| e.into_inner())
    }

    fn lock_writer(&self) -> std::sync::MutexGuard<'_, ()> {
        self.writer.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn stats(&self) -> LibraryStats {
        let s = self.read();
        LibraryStats {
            shapes: s.shapes.len(),
            vocabulary: s.vocabulary.as_ref().map(|v| v.version),
            index_bytes: s.dna.memory_bytes()
                + s.bof.as_ref().map_or(0, Index::memory_bytes)
                + s.ssbof.as_ref().map_or(0, Index::memory_bytes),
            load_ms: self.load_ms,
        }
    }

    /// Shapes in the library (lock-free).
    pub fn len(&self) -> usize {
        self.count.load(std::sync::atomic::Ordering::SeqCst)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn contains(&self, id: ShapeId) -> bool {
        self.read().shapes.contains_key(&id)
    }

    /// The current vocabulary.
    pub fn vocabulary(&self) -> Option<Arc<VocabularyRecord>> {
        self.read().vocabulary.clone()
    }

    /// The vector a method compares for a stored shape, as the index holds it
    /// (for BoF and SS-BoF: the stored bag after `[ranking]`'s normalization).
    pub fn vector(&self, id: ShapeId, method: Method) -> Option<Vec<f32>> {
        self.read().index(method)?.get(id).map(<[f32]>::to_vec)
    }

    /// Stored ids in the index (in no particular order).
    pub fn ids(&self) -> Vec<ShapeId> {
        self.read().shapes.keys().copied().collect()
    }

    /// The query vectors of a processed model under the current vocabulary.
    pub fn query_vectors(&self, processed: &Processed) -> Result<QueryVectors, LibraryError> {
        let vocabulary = self.vocabulary();
        let encoding = match &vocabulary {
            Some(v) => Some(processed.encode(&v.vocabulary, v.ssbof_time)?),
            None => None,
        };
        Ok(QueryVectors {
            vocabulary: vocabulary.map(|v| v.version),
            encoding,
            shape_dna: processed.shape_dna.clone(),
        })
    }

    /// Top-`k` of the library for a query; `collection` restricts it to one
    /// collection. If the vocabulary switched since `query` was encoded,
    /// `reencode` is asked for vectors under the new one.
    pub fn search(
        &self,
        query: &QueryVectors,
        method: Method,
        k: usize,
        collection: Option<&str>,
        exclude: Option<ShapeId>,
        reencode_query: &dyn Fn(&Vocabulary, f64) -> Result<Encoding, LibraryError>,
    ) -> Result<SearchResult, LibraryError> {
        let s = self.read();
        let fresh;
        let encoding = if method.needs_vocabulary() {
            let Some(v) = &s.vocabulary else {
                return Err(LibraryError::NoVocabulary(method.name()));
            };
            match (&query.encoding, query.vocabulary) {
                (Some(e), Some(qv)) if qv == v.version => Some(e),
                _ => {
                    fresh = reencode_query(&v.vocabulary, v.ssbof_time)?;
                    Some(&fresh)
                }
            }
        } else {
            None
        };
        let vector = match method {
            Method::Shapedna => query.shape_dna.clone(),
            Method::Bof => self.ranked(&encoding.unwrap().bof),
            Method::Ssbof => self.ranked(&encoding.unwrap().ssbof),
        };
        self.rank(&s, method, &vector, k, collection, exclude)
    }

    /// Ranks the library (snapshot `s`) by the distance to `vector`, a vector
    /// as the method's index holds it; with `[ranking] query_expansion` > 0
    /// (BoF, SS-BoF) the second pass ranks by the distance to the average of
    /// `vector` and its nearest shapes' vectors (Total Recall's average query
    /// expansion). `exclude` (the query itself, for similar-by-id) is never
    /// returned nor averaged in.
    fn rank(
        &self,
        s: &Snapshot,
        method: Method,
        vector: &[f32],
        k: usize,
        collection: Option<&str>,
        exclude: Option<ShapeId>,
    ) -> Result<SearchResult, LibraryError> {
        let version = s.vocabulary.as_ref().map(|v| v.version);
        let Some(index) = s.index(method) else {
            return Err(LibraryError::NoVocabulary(method.name()));
        };
        let filter = match collection {
            None => Filter::All,
            Some(c) => match s.collections.get(c) {
                Some(&t) => Filter::Tag(t),
                None => {
                    return Ok(SearchResult {
                        matches: Vec::new(),
                        method,
                        vocabulary: version,
                    })
                }
            },
        };
        // At most a quarter of the library is averaged in: beyond that the
        // expanded query drifts toward the library's mean (a library of 9
        // shapes in classes of 3 gets 2 neighbours).
        let expansion = if method.needs_vocabulary() {
            self.ranking
                .query_expansion
                .min(index.len().saturating_sub(1) / 4)
        } else {
            0
        };
        let want = k
            .saturating_add(exclude.is_some() as usize)
            .min(index.len());
        // Neighbourhood scaling (`[ranking] neighbourhood`) applies with a
        // vocabulary method and kept scales; r_max, the largest r_x, bounds
        // how far a scaled top k can reach into the unscaled order.
        let r_max = match (method.needs_vocabulary(), index.max_neighbourhood_scale()) {
            (true, Some(r_max)) if k > 0 => Some(r_max),
            _ => None,
        };
        let r_k = index.neighbourhood_k().unwrap_or(0);
        // One scan of the query serves the first pool of the direct list,
        // the expansion's neighbours and r_q (its k nearest over the whole
        // library, its own row left out), as far as its length allows.
        let pool = crate::ranking::first_pool(want, index.len(), r_max.is_some());
        let head_len = pool
            // (one more than the expansion: the query itself may be among
            // them, the excluded shape or a stored copy, below)
            .max(expansion.saturating_add(1))
            .max(if r_max.is_some() && filter == Filter::All {
                r_k.saturating_add(1)
            } else {
                0
            })
            .min(index.len());
        let head = if k > 0 {
            index.search_with(vector, head_len, filter, &SearchParams::default())?
        } else {
            Vec::new()
        };
        // A model searched for that is a stored shape's copy has that
        // shape's vector, to rounding (the same pipeline, the same summary):
        // its nearest hit at distance 0, or within SELF_MATCH of the next
        // one's. It stays in the answer (at rank 1), but it is the query
        // itself, not a neighbour: left out of the expansion and of r_q as
        // similar-by-id leaves the shape out, so that the copy ranks the
        // library as its shape does (measured on B0: SS-BoF "All" EER 6.48%
        // by model against 6.29% by id before, the same 6.29% now).
        let copy = match head.as_slice() {
            [first, second, ..] if first.distance <= SELF_MATCH * second.distance => Some(first.id),
            [only] if only.distance == 0.0 => Some(only.id),
            _ => None,
        };
        let itself = exclude.or(copy);
        let expanded;
        let expanded_vector = if expansion > 0 && k > 0 {
            let neighbours: Vec<&[f32]> = head
                .iter()
                .filter(|h| Some(h.id) != itself)
                .take(expansion)
                .filter_map(|h| index.get(h.id))
                .collect();
            expanded = expand_query(vector, neighbours);
            Some(&expanded[..])
        } else {
            None
        };
        let scales = match r_max {
            Some(r_max) => {
                let r_q = if filter == Filter::All {
                    index.neighbourhood_scale_of_hits(&head, itself)
                } else {
                    index.query_neighbourhood_scale(vector, itself)?
                };
                r_q.map(|r_q| (r_q, r_max))
            }
            None => None,
        };
        // With expansion a shape's distance is the smaller of its distances
        // to the query and to the expanded query: expansion pulls in the
        // members of the query's class that the query alone ranks low, and
        // never pushes the query's own shape (distance 0 to the query) off
        // rank 1, nor reports it at the expanded query's distance. The top k
        // of the minimum lie in the union of the two top-k lists. With
        // scaling, the pool of each list grows until no shape outside it can
        // score below the k-th: one outside both lists has an unscaled
        // distance of at least the smaller of their last ones, d_P, so a
        // scaled one of at least d_P / max(r_q, r_max).
        let hits = crate::ranking::merged_top(
            want,
            index.len(),
            scales,
            |pool| {
                let direct = if pool <= head.len() {
                    head[..pool].to_vec()
                } else {
                    index.search_with(vector, pool, filter, &SearchParams::default())?
                };
                let mut lists = vec![direct];
                if let Some(v) = expanded_vector {
                    lists.push(index.search_with(v, pool, filter, &SearchParams::default())?);
                }
                Ok::<_, LibraryError>(lists)
            },
            |id| index.neighbourhood_scale(id),
        )?;
        let hits: Vec<heatseek_index::Hit> = hits
            .into_iter()
            .enumerate()
            .map(|(i, (id, distance))| heatseek_index::Hit {
                id,
                distance,
                rank: i + 1,
            })
            .collect();
        let mut matches = Vec::with_capacity(hits.len());
        for h in hits {
            if Some(h.id) == exclude {
                continue;
            }
            if matches.len() == k {
                break;
            }
            matches.push(Match {
                id: h.id,
                name: s
                    .shapes
                    .get(&h.id)
                    .map_or_else(String::new, |e| e.name.to_string()),
                distance: h.distance,
                rank: matches.len() + 1,
            });
        }
        Ok(SearchResult {
            matches,
            method,
            vocabulary: version,
        })
    }

    /// Shapes similar to stored shape `id` (itself excluded).
    pub fn similar(
        &self,
        id: ShapeId,
        method: Method,
        k: usize,
        collection: Option<&str>,
    ) -> Result<SearchResult, LibraryError> {
        // The stored vector and the scan under one read lock, so that a
        // vocabulary switch cannot come between them.
        let s = self.read();
        if !s.shapes.contains_key(&id) {
            return Err(LibraryError::ShapeNotFound(id));
        }
        let Some(index) = s.index(method) else {
            return Err(LibraryError::NoVocabulary(method.name()));
        };
        let vector = index
            .get(id)
            .ok_or(LibraryError::ShapeNotFound(id))?
            .to_vec();
        self.rank(&s, method, &vector, k, collection, Some(id))
    }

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
    fn duplicate_among(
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

    /// Stores the result of an ingest task and adds it to the indexes. The
    /// encoding is made (exactly, from `processed`) under the vocabulary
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
    /// In a shared store another process may switch the vocabulary between
    /// the encoding and the commit; the store then refuses the commit, and
    /// it is made again after following the switch.
    pub fn commit(
        &self,
        task: &mut Task,
        processed: &Processed,
        load: &LoadOptions,
    ) -> Result<Committed, LibraryError> {
        let mut round = 0;
        loop {
            match self.commit_once(task, processed, load) {
                Err(LibraryError::Store(heatseek_store::StoreError::StaleVocabulary {
                    ..
                })) if round < 10 => {
                    round += 1;
                    self.catch_up()?;
                }
                r => return r,
            }
        }
    }

    fn commit_once(
        &self,
        task: &mut Task,
        processed: &Processed,
        load: &LoadOptions,
    ) -> Result<Committed, LibraryError> {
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
        self.catch_up()?;
        let early = self.vocabulary().map(|v| encode(&v)).transpose()?;
        let (mesh, digest) = (&processed.mesh, &processed.digest);
        let (found, examined) = self.duplicate_among(mesh, digest, load, &[])?;
        let _w = self.lock_writer();
        task.duplicate_of = match found {
            Some(id) if self.contains(id) => Some(id),
            // Deleted meanwhile, or none: only shapes not yet looked at.
            _ => self.duplicate_among(mesh, digest, load, &examined)?.0,
        };
        if let (Some(of), DuplicatePolicy::Skip) = (task.duplicate_of, ingest.on_duplicate) {
            self.store.finish_ingest(task, None)?;
            return Ok(Committed::Skipped { duplicate_of: of });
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
        };
        self.store.finish_ingest(task, Some(&shape))?;
        self.insert_stored(&record, shape.encoding.as_ref().map(|(_, e)| e))?;
        Ok(Committed::Stored(Box::new(record)))
    }

    /// Removes a shape from the store and the indexes.
    pub fn delete(&self, id: ShapeId) -> Result<Option<ShapeRecord>, LibraryError> {
        let _w = self.lock_writer();
        let removed = self.store.delete_shape(id)?;
        self.forget(id);
        Ok(removed)
    }

    /// Trains a new vocabulary from the stored summaries, re-encodes every
    /// shape under it and switches atomically:
    ///
    /// 1. train (no lock: searches and ingests go on under the old version);
    /// 2. write the vocabulary record and every shape's encoding under the
    ///    new version beside the old ones (no lock);
    /// 3. under the writer lock: encode shapes committed meanwhile, drop
    ///    shapes deleted meanwhile, make the version current in the store (one
    ///    acknowledged write), then swap the in-memory snapshot.
    ///
    /// A crash before step 3's store write leaves the old version current;
    /// the next [`Library::open`] removes the orphaned encodings.
    pub fn retrain(&self, request: &RetrainTask) -> Result<Arc<VocabularyRecord>, LibraryError> {
        self.retrain_with_hook(request, &mut |_| {})
    }

    /// [`Library::retrain`] with a hook called at each step ("trained",
    /// "encoded", "switched"), for tests and progress reports.
    pub fn retrain_with_hook(
        &self,
        request: &RetrainTask,
        hook: &mut dyn FnMut(&str),
    ) -> Result<Arc<VocabularyRecord>, LibraryError> {
        self.retrain_on(request, None, hook)
    }

    /// [`Library::retrain_with_hook`] with the words learned from the shapes
    /// in `train_on` only (all shapes when `None`); every shape is still
    /// re-encoded. The evaluation uses it to keep the reported half of a
    /// benchmark out of the vocabulary.
    pub fn retrain_on(
        &self,
        request: &RetrainTask,
        train_on: Option<&HashSet<ShapeId>>,
        hook: &mut dyn FnMut(&str),
    ) -> Result<Arc<VocabularyRecord>, LibraryError> {
        let start = Instant::now();
        let mut params = self.vocabulary_params.clone();
        if let Some(w) = request.words {
            params.words = w;
        }
        if let Some(n) = request.samples {
            params.max_samples = n;
        }
        if let Some(seed) = request.seed {
            params.seed = seed;
        }
        if params.words < 2 || params.words > 256 {
            return Err(LibraryError::Training(format!(
                "a vocabulary needs between 2 and 256 words, not {}",
                params.words
            )));
        }
        // 1. Pool the summaries' micro-cluster signatures; each shape's
        // weights sum to 1, so every shape counts the same however finely it
        // is meshed.
        let d = self.params.signature.dim();
        let mut pool = heatseek_descriptor::PointSet::new(d);
        let mut weights = Vec::new();
        let (mut shapes, mut other) = (0u64, 0u64);
        self.store.scan_summaries(&mut |id, summary| {
            if train_on.is_some_and(|only| !only.contains(&id)) {
                return Ok(());
            }
            if summary.signature != self.params.signature {
                other += 1;
                return Ok(());
            }
            let (points, w) = summary.training_points();
            for (i, p) in points.rows().enumerate() {
                pool.push(p);
                weights.push(w[i]);
            }
            shapes += 1;
            Ok(())
        })?;
        if shapes == 0 && other > 0 {
            return Err(LibraryError::Training(format!(
                "none of the {other} stored shapes was described with the configured signature {} \
                 (set [pipeline.signature] to the one they were ingested with)",
                signature_name(&self.params.signature)
            )));
        }
        if shapes == 0 {
            return Err(LibraryError::Training(
                "the library holds no shapes to train on".into(),
            ));
        }
        let vocabulary = Vocabulary::train(&pool, &weights, self.params.signature.clone(), &params)
            .map_err(|e| LibraryError::Training(e.to_string()))?;
        drop(pool);
        let version = self.store.next_vocabulary_version()?;
        let record = Arc::new(VocabularyRecord {
            version,
            vocabulary,
            params,
            ssbof_time: self.params.ssbof_time,
            trained_on: shapes,
            created_ms: now_ms(),
            train_ms: start.elapsed().as_secs_f64() * 1e3,
        });
        self.store.put_vocabulary(&record)?;
        hook("trained");

        // 2. Re-encode every stored shape from its summary.
        let words = record.vocabulary.words();
        let capacity = if self.indexes {
            self.store.shape_count()?
        } else {
            0
        };
        let (mut bof, mut ssbof) = encoding_indexes(words, capacity)?;
        // Without indexes (an ingest-only library) only the ids are kept.
        let mut encoded_ids: HashSet<ShapeId> = HashSet::new();
        // Chunks of summaries are re-encoded in parallel (rayon) while the
        // scan reads the next ones; each chunk's encodings are written
        // before the next is read, so memory stays bounded.
        let mut chunk: Vec<(ShapeId, heatseek_store::ShapeSummary)> = Vec::with_capacity(512);
        let flush_chunk = |chunk: &mut Vec<(ShapeId, heatseek_store::ShapeSummary)>,
                           bof: &mut Index,
                           ssbof: &mut Index,
                           ids: &mut HashSet<ShapeId>|
         -> Result<(), LibraryError> {
            use rayon::prelude::*;
            let encoded: Vec<(ShapeId, Encoding)> = chunk
                .par_iter()
                .map(|(id, s)| Ok((*id, reencode(s, &record.vocabulary, record.ssbof_time)?)))
                .collect::<Result<_, PipelineError>>()?;
            for (id, e) in &encoded {
                ids.insert(*id);
                if self.indexes {
                    bof.insert(*id, &self.ranked(&e.bof))?;
                    ssbof.insert(*id, &self.ranked(&e.ssbof))?;
                }
            }
            self.store.put_encodings(version, &encoded)?;
            chunk.clear();
            Ok(())
        };
        let mut failure = None;
        self.store
            .scan_summaries(&mut |id, summary| {
                chunk.push((id, summary));
                if chunk.len() == 512 {
                    if let Err(e) = flush_chunk(&mut chunk, &mut bof, &mut ssbof, &mut encoded_ids)
                    {
                        failure = Some(e);
                        return Err(heatseek_store::StoreError::Encode(
                            "re-encoding failed".into(),
                        ));
                    }
                }
                Ok(())
            })
            .map_err(|e| match failure.take() {
                Some(f) => f,
                None => e.into(),
            })?;
        flush_chunk(&mut chunk, &mut bof, &mut ssbof, &mut encoded_ids)?;
        hook("encoded");

        // 3. Catch up with writes made meanwhile and switch.
        let _w = self.lock_writer();
        let (present, tags): (Vec<ShapeId>, HashMap<ShapeId, u32>) = {
            let s = self.read();
            (
                s.shapes.keys().copied().collect(),
                s.shapes.iter().map(|(&id, e)| (id, e.tag)).collect(),
            )
        };
        let mut late = Vec::new();
        for &id in &present {
            if !encoded_ids.contains(&id) {
                if let Some(summary) = self.store.summary(id)? {
                    late.push((
                        id,
                        reencode(&summary, &record.vocabulary, record.ssbof_time)?,
                    ));
                }
            }
        }
        self.store.put_encodings(version, &late)?;
        if self.indexes {
            for (id, e) in &late {
                bof.insert(*id, &self.ranked(&e.bof))?;
                ssbof.insert(*id, &self.ranked(&e.ssbof))?;
            }
        }
        let gone: Vec<ShapeId> = bof
            .ids()
            .iter()
            .filter(|id| !tags.contains_key(id))
            .copied()
            .collect();
        for id in gone {
            bof.remove(id);
            ssbof.remove(id);
        }
        retag(&mut bof, &mut ssbof, &tags)?;
        if self.indexes {
            finish_indexes(&mut bof, &mut ssbof, &self.ranking);
        }
        // A shared store refuses the switch while shapes committed by other
        // processes lack an encoding of the new version: encode, retry.
        let mut round = 0;
        loop {
            round += 1;
            match self.store.set_current_vocabulary(version) {
                Err(heatseek_store::StoreError::MissingEncodings { shapes, .. }) if round < 20 => {
                    let mut late = Vec::new();
                    for id in shapes {
                        if let Some(summary) = self.store.summary(id)? {
                            late.push((
                                id,
                                reencode(&summary, &record.vocabulary, record.ssbof_time)?,
                            ));
                        }
                    }
                    self.store.put_encodings(version, &late)?;
                }
                r => break r?,
            }
        }
        {
            let mut s = self.write();
            s.vocabulary = Some(record.clone());
            if self.indexes {
                s.bof = Some(bof);
                s.ssbof = Some(ssbof);
            }
        }
        hook("switched");
        // Old versions' encodings are no longer read.
        self.store.retain_encodings(Some(version))?;
        Ok(record)
    }
}

/// Re-inserts the encodings whose index tag (collection) differs from the
/// live snapshot's `tags`, and drops those of shapes no longer in it.
fn retag(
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
                let (b, s) = (
                    bof.get(id).unwrap().to_vec(),
                    ssbof.get(id).unwrap().to_vec(),
                );
                bof.insert_tagged(id, tag, &b)?;
                ssbof.insert_tagged(id, tag, &s)?;
            }
            Some(_) => {}
        }
    }
    Ok(())
}
