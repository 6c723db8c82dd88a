-- heatseek's PostgreSQL schema, version 4: extrinsic descriptors (applied
-- by heatseek-store's PgStore::open, in one transaction).

-- A model's overall form in space (heatseek-extrinsic), written with its
-- shape by the ingest commit, or later by a recompute task for shapes
-- stored before (which then announces the shape again in the change feed).
-- The value is the store's binary encoding of an ExtrinsicDescriptor.
CREATE TABLE extrinsic (
    id bigint PRIMARY KEY REFERENCES shapes ON DELETE CASCADE,
    descriptor bytea NOT NULL
);
