-- heatseek's PostgreSQL schema, version 3: checkpoints of the
-- neighbourhood radii (applied by heatseek-store's PgStore::open, in one
-- transaction).

-- A query node writes the radii of the current vocabulary here once it has
-- them (and at a graceful stop), so that a node starting later takes them
-- instead of computing them (O(N^2) in the library's size). The bytes are
-- the library's own encoding, in pieces of 4 MiB; a checkpoint is replaced
-- whole, in one transaction.
CREATE TABLE radii (
    version integer NOT NULL,
    piece integer NOT NULL,
    data bytea NOT NULL,
    PRIMARY KEY (version, piece)
);
