//! The library: the store plus the in-memory indexes searches answer from.
//!
//! One [`Snapshot`] (vocabulary, BoF/SS-BoF/Shape DNA indexes, names) sits
//! behind a read–write lock: a search holds the read side for its whole scan,
//! so it sees one vocabulary version; writers (ingest commits, deletes, the
//! vocabulary switch) are serialized by a separate writer mutex and take the
//! write side only for the in-memory update, after the store has
//! acknowledged. A retrain trains and re-encodes without either lock, then
//! switches in one short critical section (see [`Library::retrain`]).

//!
//! | file | what |
//! |---|---|
//! | `snapshot.rs` | the [`Snapshot`] and loading it from the store |
//! | `search.rs` | query vectors, ranking, similar-by-id |
//! | `commit.rs` | an ingest task's commit, duplicate checks, deletes |
//! | `follow.rs` | the change feed of a shared store, reloading |
//! | `retrain.rs` | a new vocabulary and the atomic switch |
//! | `radii.rs` | the neighbourhood radii built in steps, which ranking answered |

mod checkpoint;
mod commit;
mod describe;
mod follow;
mod fused;
mod radii;
mod retrain;
mod search;
mod snapshot;
mod status;
mod types;

use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

use heatseek_descriptor::VocabularyParams;
use heatseek_index::Index;
use heatseek_store::{ShapeId, Store, VocabularyRecord};

pub use commit::PreparedCommit;
pub(super) use describe::Undescribable;
pub use describe::{spawn_describer, DescribeProgress};
pub use fused::{SURE_COUNT, SURE_DISTANCE};
pub use radii::{spawn_radii_builder, Radii, RankingInfo};
pub use status::{FeedStatus, StuckChange};
pub use types::{
    Committed, LibraryError, LibraryStats, Match, Method, QueryVectors, SearchResult,
    DUPLICATE_TOLERANCE,
};

use crate::pipeline::PipelineParams;
use crate::ranking::{normalize_bag, RankingParams};
use snapshot::{Loaded, Snapshot};
use status::Follower;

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
    /// What following has met ([`Library::feed_status`]).
    follower: Mutex<Follower>,
    /// Whether the search indexes are kept ([`Library::open_for_ingest`]).
    indexes: bool,
    /// Shapes whose extrinsic descriptor cannot be recomputed.
    undescribable: Undescribable,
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
        Self::open_inner(store, params, vocabulary_params, ranking, true, true)
    }

    /// [`Library::open_with`] for a server: the neighbourhood radii are not
    /// computed before it returns but planned, for
    /// [`spawn_radii_builder`]'s thread to compute while searches answer
    /// (ranked without them, and saying so, until they are complete).
    pub fn open_serving(
        store: Arc<dyn Store>,
        params: PipelineParams,
        vocabulary_params: VocabularyParams,
        ranking: RankingParams,
    ) -> Result<Library, LibraryError> {
        Self::open_inner(store, params, vocabulary_params, ranking, true, false)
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
        Self::open_inner(store, params, vocabulary_params, ranking, false, true)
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
        radii_now: bool,
    ) -> Result<Library, LibraryError> {
        let start = Instant::now();
        if let Some(max) = ranking.neighbourhood_max_shapes {
            tracing::warn!(
                max,
                "[ranking] neighbourhood_max_shapes is no longer used: libraries of any size \
                 rank with neighbourhood scaling; remove it from the configuration"
            );
        }
        if !store.shared() {
            // Encodings of a retrain that crashed before its switch. In a
            // shared store they may be another process's retrain at work:
            // the next switch removes them.
            store.retain_encodings(store.current_vocabulary()?)?;
        }
        let Loaded {
            snapshot,
            digests,
            cursor,
        } = snapshot::load(&store, &params, &ranking, indexes, radii_now)?;
        let shapes = snapshot.shapes.len();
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
            state: RwLock::new(snapshot),
            writer: Mutex::new(()),
            load_ms: start.elapsed().as_secs_f64() * 1e3,
            cursor: std::sync::atomic::AtomicU64::new(cursor),
            follow: Mutex::new(()),
            follower: Mutex::new(Follower::default()),
            indexes,
            undescribable: Default::default(),
        })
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
                + s.extrinsic.memory_bytes()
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
}
