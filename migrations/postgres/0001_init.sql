-- heatseek's PostgreSQL schema, version 1 (applied by heatseek-store's
-- PgStore::open, in one transaction with the version bump).
--
-- Values are the same compact binary encoding the sled store keeps (one
-- layout byte, then postcard: crates/store/src/codec.rs); the columns beside
-- them are what queries select and lock on.

CREATE TABLE heatseek_schema (version integer NOT NULL);
INSERT INTO heatseek_schema VALUES (0);

-- One row: the library's pointers. Ingest commits lock it FOR SHARE and the
-- vocabulary switch FOR UPDATE, so a commit and a switch are serialized.
CREATE TABLE library (
    id boolean PRIMARY KEY DEFAULT true CHECK (id),
    current_vocabulary integer,
    pipeline_settings text
);
INSERT INTO library DEFAULT VALUES;

CREATE SEQUENCE shape_ids;
CREATE SEQUENCE task_ids;
CREATE SEQUENCE vocabulary_versions;
CREATE SEQUENCE lease_tokens;
CREATE SEQUENCE change_seq;

-- Uploads, once per content hash, with the count of tasks and shapes using them.
CREATE TABLE uploads (
    hash text PRIMARY KEY,
    bytes bytea NOT NULL,
    refs bigint NOT NULL CHECK (refs > 0)
);

-- The task queue. A task being processed holds a lease: its owner renews
-- lease_until while it computes; a lapsed lease makes the task leasable again.
CREATE TABLE tasks (
    id bigint PRIMARY KEY,
    kind text NOT NULL,
    status text NOT NULL,
    value bytea NOT NULL,
    lease_owner text,
    lease_token bigint,
    lease_until timestamptz
);
CREATE INDEX tasks_unfinished ON tasks (id) WHERE status IN ('enqueued', 'processing');
CREATE INDEX tasks_by_status ON tasks (status, id);

CREATE TABLE shapes (id bigint PRIMARY KEY, record bytea NOT NULL);
CREATE TABLE summaries (
    id bigint PRIMARY KEY REFERENCES shapes ON DELETE CASCADE,
    summary bytea NOT NULL
);
CREATE TABLE thumbnails (
    id bigint PRIMARY KEY REFERENCES shapes ON DELETE CASCADE,
    png bytea NOT NULL
);
CREATE TABLE vocabularies (version integer PRIMARY KEY, record bytea NOT NULL);
-- No foreign key to shapes: a retrain writes encodings while other nodes
-- may delete shapes; an orphan is never read (loads go by the shapes) and
-- goes with its version.
CREATE TABLE encodings (
    version integer NOT NULL,
    id bigint NOT NULL,
    encoding bytea NOT NULL,
    PRIMARY KEY (version, id)
);

-- The change feed every query node follows: one row per acknowledged shape
-- write, delete and vocabulary switch, numbered in commit order (writers
-- take an advisory lock just before they number their row).
CREATE TABLE changes (
    seq bigint PRIMARY KEY,
    kind text NOT NULL,
    shape_id bigint,
    version integer,
    at timestamptz NOT NULL DEFAULT now()
);
