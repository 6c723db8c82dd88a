//! The neighbourhood radii of a library opened to serve, and which ranking
//! answered a search.
//!
//! r_x, the mean distance of shape x to its k nearest shapes, divides every
//! BoF and SS-BoF distance (the contextual distance, [`crate::ranking`]).
//! Computing every r_x costs O(N²·D), so a server does not wait for it
//! before it listens ([`super::Library::open_serving`]): the lists are
//! planned, and [`spawn_radii_builder`]'s thread computes them a few shapes
//! at a time while searches rank with plain distances and say so
//! ([`RankingInfo`]); ingest and deletes keep the computed lists exact
//! meanwhile. A vocabulary switch computes the new version's radii before it
//! switches, outside the writer lock, so that the old version keeps ranking
//! scaled until then.
//!
//! Complete radii are checkpointed into the store ([`super::checkpoint`]).

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::snapshot::Snapshot;
use super::types::Method;
use super::Library;
use crate::ranking::RankingParams;

/// Which ranking answered a search: `scaled` when distances were divided by
/// the neighbourhood radii of `k` shapes under vocabulary `vocabulary`, else
/// the reason.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RankingInfo {
    pub scaled: bool,
    /// `[ranking] neighbourhood`.
    pub k: usize,
    pub vocabulary: Option<u32>,
    /// How the radii that scaled the distances were computed (absent when
    /// not scaled).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radii: Option<Radii>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// How the radii were computed ([`crate::RadiiBuild`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Radii {
    /// Each shape's k nearest among every shape.
    Exact,
    /// Some shapes' k nearest among the shapes of the clusters nearest to
    /// them (a partitioned build); the radius is then at most a little
    /// larger than the exact one (docs/scaling.md measures by how much).
    Approximate,
}

/// Distance terms (targets × rows × dimension) of one step of the build:
/// about 0.1–0.2 s on two cores, so that a writer waits at most that long
/// for a step. Targets go in tiles of 16 (one pass over the rows each), at
/// least two tiles a step (one per core).
const STEP_WORK: usize = 1_000_000_000;

impl RankingInfo {
    /// What ranking `method` gets from snapshot `s` under `ranking`: the
    /// same test [`crate::ranking::rank`] applies (complete radii).
    pub(super) fn of(s: &Snapshot, method: Method, ranking: &RankingParams) -> RankingInfo {
        let vocabulary = s.vocabulary.as_ref().map(|v| v.version);
        let k = ranking.neighbourhood;
        let plain = |reason: String| RankingInfo {
            scaled: false,
            k,
            vocabulary,
            radii: None,
            reason: Some(reason),
        };
        match method {
            Method::Shapedna => {
                return plain(
                    "Shape DNA is ranked by its plain L2 distance (the paper's baseline)".into(),
                )
            }
            Method::Extrinsic => {
                return plain("the extrinsic descriptor is ranked by its plain L1 distance".into())
            }
            // (SS-BoF's ranking where SS-BoF is sure, see library/fused.rs)
            Method::Fused => return RankingInfo::of(s, Method::Ssbof, ranking),
            Method::Ssbof | Method::Bof => {}
        }
        if k == 0 {
            return plain("[ranking] neighbourhood = 0: plain L1 distances (the paper's)".into());
        }
        let Some(index) = s.index(method) else {
            return plain("no vocabulary yet".into());
        };
        match index.neighbourhood_progress() {
            Some((_, 0)) => RankingInfo {
                scaled: true,
                k,
                vocabulary,
                radii: Some(if index.neighbourhoods_approximate() == Some(true) {
                    Radii::Approximate
                } else {
                    Radii::Exact
                }),
                reason: None,
            },
            Some((_, pending)) => plain(format!(
                "the neighbourhood radii are being computed ({} of {} shapes done); \
                 plain L1 distances until then",
                index.len() - pending,
                index.len()
            )),
            None => plain("the neighbourhood radii are not kept".into()),
        }
    }
}

impl Library {
    /// Which ranking a search by `method` gets now.
    pub fn ranking_info(&self, method: Method) -> RankingInfo {
        RankingInfo::of(&self.read(), method, &self.ranking)
    }

    /// Which ranking BoF and SS-BoF searches get now (the first of the two
    /// that is not scaled, if one is not).
    pub fn bag_ranking_info(&self) -> RankingInfo {
        let s = self.read();
        let bof = RankingInfo::of(&s, Method::Bof, &self.ranking);
        if bof.scaled {
            RankingInfo::of(&s, Method::Ssbof, &self.ranking)
        } else {
            bof
        }
    }

    /// Shapes whose radii are still to be computed (BoF and SS-BoF each
    /// counted).
    pub fn radii_pending(&self) -> usize {
        let s = self.read();
        [s.bof.as_ref(), s.ssbof.as_ref()]
            .into_iter()
            .flatten()
            .filter_map(|i| i.neighbourhood_progress())
            .map(|(_, pending)| pending)
            .sum()
    }

    /// Computes the radii of some of the shapes still pending (about 0.2 s
    /// of work); returns how many remain. Holds the writer lock (so that
    /// no shape comes or goes between computing and taking the lists) and
    /// the read side while computing, so searches go on.
    pub fn build_radii_step(&self) -> usize {
        let _w = self.lock_writer();
        let computed = {
            let s = self.read();
            [s.bof.as_ref(), s.ssbof.as_ref()]
                .into_iter()
                .enumerate()
                .filter_map(|(which, index)| {
                    let step = index?.neighbourhood_step(STEP_WORK);
                    (!step.is_empty()).then_some((which, step))
                })
                .collect::<Vec<_>>()
        };
        let mut s = self.write();
        for (which, step) in computed {
            let index = if which == 0 {
                s.bof.as_mut()
            } else {
                s.ssbof.as_mut()
            };
            if let Some(index) = index {
                // (cannot be refused: the writer lock was held throughout)
                index.apply_neighbourhood_step(step);
            }
        }
        drop(s);
        self.radii_pending()
    }
}

/// Starts the thread that computes a served library's planned radii (see
/// the module) and ends when none is pending or the library is dropped.
///
/// The build runs on a thread pool of its own whose threads the operating
/// system schedules after the searches' (nice 10 on Linux). On the shared
/// pool a search's scan queued behind the build's jobs: at 1M shapes, where
/// the exact build takes hours, `/similar` took about 1 s instead of 0.14 s
/// while it ran. An idle server still builds on every core.
pub fn spawn_radii_builder(library: &Arc<Library>) -> std::io::Result<std::thread::JoinHandle<()>> {
    let weak = Arc::downgrade(library);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(rayon::current_num_threads())
        .thread_name(|i| format!("radii-{i}"))
        .start_handler(|_| yield_to_searches())
        .build()
        .map_err(std::io::Error::other)?;
    std::thread::Builder::new()
        .name("radii".into())
        .spawn(move || {
            yield_to_searches();
            let started = Instant::now();
            let mut last_log = Instant::now();
            loop {
                let Some(library) = weak.upgrade() else {
                    return;
                };
                let pending = library.radii_pending();
                if pending == 0 {
                    tracing::info!(
                        shapes = library.len(),
                        s = format!("{:.1}", started.elapsed().as_secs_f64()),
                        "neighbourhood radii complete: BoF and SS-BoF rank scaled"
                    );
                    if let Err(e) = library.checkpoint_radii() {
                        tracing::warn!(error = %e, "the radii could not be checkpointed");
                    }
                    return;
                }
                pool.install(|| library.build_radii_step());
                if last_log.elapsed() > Duration::from_secs(10) {
                    last_log = Instant::now();
                    tracing::info!(
                        pending = library.radii_pending(),
                        shapes = library.len(),
                        "computing neighbourhood radii"
                    );
                }
            }
        })
}

/// Lowers the calling thread's scheduling priority (Linux: the nice value is
/// a thread's own), so that the radii build takes the cores searches leave.
fn yield_to_searches() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: gettid and setpriority take and return plain integers and
        // touch no memory of this process.
        let failed = unsafe {
            let tid = libc::gettid();
            libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 10) != 0
        };
        if failed {
            tracing::debug!("the radii build's threads keep their priority (setpriority failed)");
        }
    }
}
