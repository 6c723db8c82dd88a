//! The change feed, the nodes that follow it, and housekeeping.

use postgres::Transaction;

use super::pool::commit;
use super::store::{id, PgStore, LOCK_FEED};
use crate::{Change, FeedLag, Pruned, Result, ShapeId, StoreError};

/// Appends one row to the change feed. Call it last in a transaction: the
/// advisory lock it takes (held to the commit) numbers the rows in commit
/// order, so a follower reading `seq > cursor` never skips a row that
/// commits later with a smaller number.
pub(super) fn feed(
    tx: &mut Transaction<'_>,
    kind: &str,
    shape: Option<ShapeId>,
    version: Option<u32>,
) -> Result<()> {
    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&LOCK_FEED])?;
    tx.execute(
        "INSERT INTO changes (seq, kind, shape_id, version) VALUES (nextval('change_seq'), $1, $2, $3)",
        &[&kind, &shape.map(id), &version.map(|v| v as i32)],
    )?;
    Ok(())
}

/// The changes after `after`; [`StoreError::FeedPruned`] if some of them
/// were pruned. The floor is read after the rows: it only grows, in the
/// transaction that deletes, so a floor at or below `after` read then
/// proves that no row after `after` was gone when the rows were read.
pub(super) fn changes(store: &PgStore, after: u64, limit: usize) -> Result<Vec<Change>> {
    let (position, limit) = (after.min(i64::MAX as u64) as i64, limit.min(100_000) as i64);
    store.pool.run(move |c| {
        let rows = c.query(
            "SELECT seq, kind, shape_id, version FROM changes WHERE seq > $1 \
             ORDER BY seq LIMIT $2",
            &[&position, &limit],
        )?;
        let floor: i64 = c.query_one("SELECT feed_floor FROM library", &[])?.get(0);
        if floor > position {
            return Err(StoreError::FeedPruned {
                position: after,
                floor: floor as u64,
            });
        }
        rows.iter()
            .map(|r| {
                let seq = r.get::<_, i64>(0) as u64;
                let kind: &str = r.get(1);
                let shape: Option<i64> = r.get(2);
                let version: Option<i32> = r.get(3);
                let what = match (kind, shape, version) {
                    ("stored", Some(s), _) => crate::ChangeKind::Stored(s as u64),
                    ("deleted", Some(s), _) => crate::ChangeKind::Deleted(s as u64),
                    ("vocabulary", _, Some(v)) => crate::ChangeKind::Vocabulary(v as u32),
                    _ => {
                        return Err(StoreError::Corrupt(format!(
                            "change {seq} of kind `{kind}` is incomplete"
                        )))
                    }
                };
                Ok(Change { seq, what })
            })
            .collect()
    })
}

/// The last position: the newest change's, or the pruned floor when every
/// change was pruned.
pub(super) fn change_head(store: &PgStore) -> Result<u64> {
    store.pool.run(|c| {
        let n: i64 = c
            .query_one(
                "SELECT greatest(coalesce((SELECT max(seq) FROM changes), 0), \
                 (SELECT feed_floor FROM library))",
                &[],
            )?
            .get(0);
        Ok(n as u64)
    })
}

/// How far `after` is behind: changes after it, and the age of the first
/// of them by the database's clock.
pub(super) fn feed_lag(store: &PgStore, after: u64) -> Result<FeedLag> {
    let position = after.min(i64::MAX as u64) as i64;
    store.pool.run(move |c| {
        let r = c.query_one(
            "SELECT greatest(coalesce((SELECT max(seq) FROM changes), 0), \
                    (SELECT feed_floor FROM library)), \
                    (SELECT count(*) FROM changes WHERE seq > $1), \
                    coalesce((SELECT extract(epoch FROM now() - at)::float8 FROM changes \
                              WHERE seq > $1 ORDER BY seq LIMIT 1), 0)",
            &[&position],
        )?;
        let (head, changes, seconds): (i64, i64, f64) = (r.get(0), r.get(1), r.get(2));
        Ok(FeedLag {
            head: head as u64,
            changes: changes as u64,
            seconds: seconds.max(0.0),
        })
    })
}

/// Records `node`'s position and that it is alive.
pub(super) fn heartbeat(store: &PgStore, node: &str, role: &str, position: u64) -> Result<()> {
    let (node, role, position) = (node.to_string(), role.to_string(), id(position));
    store.pool.run(move |c| {
        c.execute(
            "INSERT INTO nodes (name, role, position, seen) VALUES ($1, $2, $3, now()) \
             ON CONFLICT (name) DO UPDATE SET role = EXCLUDED.role, \
             position = EXCLUDED.position, seen = now()",
            &[&node, &role, &position],
        )?;
        Ok(())
    })
}

/// Rows deleted at most per statement, so that pruning a long backlog
/// never holds locks long.
const PRUNE_BATCH: i64 = 10_000;

/// Housekeeping: finished tasks past their retention, changes past theirs
/// that every live node has applied, nodes not heard from. The feed's
/// floor moves up in the transaction that deletes changes.
pub(super) fn prune(store: &PgStore) -> Result<Pruned> {
    let o = &store.options;
    let (tasks_s, changes_s, node_s) = (
        o.tasks_retention_s as f64,
        o.changes_retention_s as f64,
        o.node_timeout_s.max(1) as f64,
    );
    let (prune_tasks, prune_changes) = (o.tasks_retention_s > 0, o.changes_retention_s > 0);
    store.pool.run(move |c| {
        let mut pruned = Pruned::default();
        if prune_tasks {
            loop {
                let n = c.execute(
                    "DELETE FROM tasks WHERE id IN (SELECT id FROM tasks WHERE finished_at < \
                     now() - $1 * interval '1 second' LIMIT $2)",
                    &[&tasks_s, &PRUNE_BATCH],
                )?;
                pruned.tasks += n;
                if (n as i64) < PRUNE_BATCH {
                    break;
                }
            }
        }
        pruned.nodes = c.execute(
            "DELETE FROM nodes WHERE seen < now() - $1 * interval '1 second'",
            &[&node_s],
        )?;
        if prune_changes {
            loop {
                let mut tx = c.transaction()?;
                // The lowest position of a live node bounds what may go; with
                // no live node, age alone decides.
                let rows = tx.query(
                    "DELETE FROM changes WHERE seq IN (SELECT seq FROM changes \
                     WHERE at < now() - $1 * interval '1 second' \
                     AND seq <= coalesce((SELECT min(position) FROM nodes \
                         WHERE seen >= now() - $2 * interval '1 second'), 9223372036854775807) \
                     ORDER BY seq LIMIT $3) RETURNING seq",
                    &[&changes_s, &node_s, &PRUNE_BATCH],
                )?;
                let top = rows.iter().map(|r| r.get::<_, i64>(0)).max();
                if let Some(top) = top {
                    tx.execute(
                        "UPDATE library SET feed_floor = greatest(feed_floor, $1)",
                        &[&top],
                    )?;
                }
                commit(tx)?;
                pruned.changes += rows.len() as u64;
                if (rows.len() as i64) < PRUNE_BATCH {
                    break;
                }
            }
        }
        Ok(pruned)
    })
}
