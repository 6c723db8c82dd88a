//! Where following a shared store's change feed stands.

use heatseek_store::FeedLag;
use serde::Serialize;

/// A change of the feed that could not be applied.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StuckChange {
    /// Its position in the feed.
    pub seq: u64,
    /// What it is (`stored 12`, `deleted 12`, `vocabulary 3`, or
    /// `unreadable` when the feed's rows themselves do not decode).
    pub change: String,
    pub error: String,
    /// When it first failed (ms since the epoch).
    pub since_ms: u64,
    /// Tries so far.
    pub attempts: u64,
}

/// How this process follows a shared store's change feed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FeedStatus {
    /// The position the indexes are current to.
    pub position: u64,
    /// The feed's head and how far behind it the position is, as last read.
    pub head: u64,
    pub lag_changes: u64,
    pub lag_seconds: f64,
    /// The change the follower is stopped at, if one fails.
    pub stuck: Option<StuckChange>,
    /// Changes that failed to apply since start (every try counts).
    pub apply_errors: u64,
    /// Reloads after falling behind the pruned feed.
    pub resyncs: u64,
}

/// What following has met (behind [`Library::feed_status`]).
#[derive(Debug, Default)]
pub(super) struct Follower {
    pub(super) stuck: Option<StuckChange>,
    pub(super) lag: FeedLag,
    pub(super) apply_errors: u64,
    pub(super) resyncs: u64,
}
