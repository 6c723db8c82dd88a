-- heatseek's PostgreSQL schema, version 2: what a bad day for the database
-- needs (applied by heatseek-store's PgStore::open, in one transaction).

-- Deleting a shape removes its encodings of every version: served by an
-- index on the id (the primary key leads with the version).
CREATE INDEX encodings_by_id ON encodings (id);

-- When a task finished, for the retention of finished tasks ([store]
-- tasks_retention_s). Tasks finished before this migration count from now.
ALTER TABLE tasks ADD COLUMN finished_at timestamptz;
UPDATE tasks SET finished_at = now() WHERE status IN ('succeeded', 'failed');
CREATE INDEX tasks_finished_at ON tasks (finished_at) WHERE finished_at IS NOT NULL;

-- Every process that follows the change feed: how far it has applied it
-- and when it was last heard from. Changes that every live process has
-- passed are pruned ([store] changes_retention_s, node_timeout_s).
CREATE TABLE nodes (
    name text PRIMARY KEY,
    role text NOT NULL,
    position bigint NOT NULL,
    seen timestamptz NOT NULL DEFAULT now()
);

-- The last position pruned from the feed: a follower behind it has missed
-- changes and reloads its library.
ALTER TABLE library ADD COLUMN feed_floor bigint NOT NULL DEFAULT 0;
CREATE INDEX changes_at ON changes (at);
-- A change is stamped when it is written (not when its transaction began),
-- so that the feed lag in seconds is the time since the write.
ALTER TABLE changes ALTER COLUMN at SET DEFAULT clock_timestamp();
