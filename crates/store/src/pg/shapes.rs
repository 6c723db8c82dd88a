//! Shapes, summaries, thumbnails and encodings on PostgreSQL.

use super::feed::feed;
use super::pool::commit;
use super::store::{id, PgStore, PAGE_SMALL, PAGE_SUMMARIES};
use super::tasks::add_ref;
use crate::codec::{
    decode, encode, ENCODING_LAYOUT, EXTRINSIC_LAYOUT, SHAPE_LAYOUT, SUMMARY_LAYOUT,
};
use crate::{
    Encoding, ExtrinsicDescriptor, Result, ShapeId, ShapeRecord, ShapeSummary, StoreError,
    VocabularyVersion,
};

pub(super) fn shape(store: &PgStore, shape: ShapeId) -> Result<Option<ShapeRecord>> {
    store.pool.run(move |c| {
        c.query_opt("SELECT record FROM shapes WHERE id = $1", &[&id(shape)])?
            .map(|r| decode(SHAPE_LAYOUT, "shape record", r.get(0)))
            .transpose()
    })
}

pub(super) fn summary(store: &PgStore, shape: ShapeId) -> Result<Option<ShapeSummary>> {
    store.pool.run(move |c| {
        c.query_opt("SELECT summary FROM summaries WHERE id = $1", &[&id(shape)])?
            .map(|r| decode(SUMMARY_LAYOUT, "shape summary", r.get(0)))
            .transpose()
    })
}

pub(super) fn shapes(
    store: &PgStore,
    after: Option<ShapeId>,
    limit: usize,
) -> Result<Vec<ShapeRecord>> {
    let after = match after {
        Some(a) if a >= i64::MAX as u64 => return Ok(Vec::new()),
        Some(a) => a as i64,
        None => -1,
    };
    let limit = limit.min(i64::MAX as usize) as i64;
    store.pool.run(move |c| {
        c.query(
            "SELECT record FROM shapes WHERE id > $1 ORDER BY id LIMIT $2",
            &[&after, &limit],
        )?
        .iter()
        .map(|r| decode(SHAPE_LAYOUT, "shape record", r.get(0)))
        .collect()
    })
}

pub(super) fn shape_count(store: &PgStore) -> Result<usize> {
    store.pool.run(|c| {
        let n: i64 = c.query_one("SELECT count(*) FROM shapes", &[])?.get(0);
        Ok(n as usize)
    })
}

pub(super) fn scan_shapes(
    store: &PgStore,
    f: &mut dyn FnMut(ShapeRecord) -> Result<()>,
) -> Result<()> {
    store.scan(
        "SELECT id, record FROM shapes WHERE id > $1 ORDER BY id LIMIT $2",
        None,
        PAGE_SMALL,
        &mut |_, v| f(decode(SHAPE_LAYOUT, "shape record", &v)?),
    )
}

pub(super) fn scan_summaries(
    store: &PgStore,
    f: &mut dyn FnMut(ShapeId, ShapeSummary) -> Result<()>,
) -> Result<()> {
    store.scan(
        "SELECT id, summary FROM summaries WHERE id > $1 ORDER BY id LIMIT $2",
        None,
        PAGE_SUMMARIES,
        &mut |k, v| f(k, decode(SUMMARY_LAYOUT, "shape summary", &v)?),
    )
}

pub(super) fn delete_shape(store: &PgStore, shape: ShapeId) -> Result<Option<ShapeRecord>> {
    store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        let Some(row) = tx.query_opt(
            "DELETE FROM shapes WHERE id = $1 RETURNING record",
            &[&id(shape)],
        )?
        else {
            return Ok(None);
        };
        let record: ShapeRecord = decode(SHAPE_LAYOUT, "shape record", row.get(0))?;
        tx.execute("DELETE FROM encodings WHERE id = $1", &[&id(shape)])?;
        if record.upload_kept {
            add_ref(&mut tx, &record.content_hash, -1)?;
        }
        feed(&mut tx, "deleted", Some(shape), None)?;
        commit(tx)?;
        Ok(Some(record))
    })
}

pub(super) fn extrinsic(store: &PgStore, shape: ShapeId) -> Result<Option<ExtrinsicDescriptor>> {
    store.pool.run(move |c| {
        c.query_opt(
            "SELECT descriptor FROM extrinsic WHERE id = $1",
            &[&id(shape)],
        )?
        .map(|r| decode(EXTRINSIC_LAYOUT, "extrinsic descriptor", r.get(0)))
        .transpose()
    })
}

pub(super) fn scan_extrinsic(
    store: &PgStore,
    f: &mut dyn FnMut(ShapeId, ExtrinsicDescriptor) -> Result<()>,
) -> Result<()> {
    store.scan(
        "SELECT id, descriptor FROM extrinsic WHERE id > $1 ORDER BY id LIMIT $2",
        None,
        PAGE_SMALL,
        &mut |k, v| f(k, decode(EXTRINSIC_LAYOUT, "extrinsic descriptor", &v)?),
    )
}

pub(super) fn put_extrinsic(
    store: &PgStore,
    shape: ShapeId,
    descriptor: &ExtrinsicDescriptor,
) -> Result<()> {
    let value = encode(EXTRINSIC_LAYOUT, descriptor)?;
    store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        let n = tx.execute(
            "INSERT INTO extrinsic (id, descriptor) SELECT $1, $2 WHERE EXISTS \
             (SELECT 1 FROM shapes WHERE id = $1) \
             ON CONFLICT (id) DO UPDATE SET descriptor = EXCLUDED.descriptor",
            &[&id(shape), &value],
        )?;
        if n == 0 {
            return Err(StoreError::NotFound(format!("shape {shape}")));
        }
        // Query nodes read a stored shape's values again at this change.
        feed(&mut tx, "stored", Some(shape), None)?;
        commit(tx)
    })
}

pub(super) fn thumbnail(store: &PgStore, shape: ShapeId) -> Result<Option<Vec<u8>>> {
    store.pool.run(move |c| {
        Ok(
            c.query_opt("SELECT png FROM thumbnails WHERE id = $1", &[&id(shape)])?
                .map(|r| r.get(0)),
        )
    })
}

pub(super) fn put_thumbnail(store: &PgStore, shape: ShapeId, png: &[u8]) -> Result<()> {
    let png = png.to_vec();
    store.pool.run(move |c| {
        let n = c.execute(
            "INSERT INTO thumbnails (id, png) SELECT $1, $2 WHERE EXISTS \
             (SELECT 1 FROM shapes WHERE id = $1) \
             ON CONFLICT (id) DO UPDATE SET png = EXCLUDED.png",
            &[&id(shape), &png],
        )?;
        if n == 0 {
            return Err(StoreError::NotFound(format!("shape {shape}")));
        }
        Ok(())
    })
}

pub(super) fn encoding(
    store: &PgStore,
    version: VocabularyVersion,
    shape: ShapeId,
) -> Result<Option<Encoding>> {
    store.pool.run(move |c| {
        c.query_opt(
            "SELECT encoding FROM encodings WHERE version = $1 AND id = $2",
            &[&(version as i32), &id(shape)],
        )?
        .map(|r| decode(ENCODING_LAYOUT, "encoding", r.get(0)))
        .transpose()
    })
}

pub(super) fn scan_encodings(
    store: &PgStore,
    version: VocabularyVersion,
    f: &mut dyn FnMut(ShapeId, Encoding) -> Result<()>,
) -> Result<()> {
    store.scan(
        "SELECT id, encoding FROM encodings WHERE id > $1 AND version = $3 ORDER BY id LIMIT $2",
        Some(version as i32),
        PAGE_SMALL,
        &mut |k, v| f(k, decode(ENCODING_LAYOUT, "encoding", &v)?),
    )
}

pub(super) fn put_encodings(
    store: &PgStore,
    version: VocabularyVersion,
    batch: &[(ShapeId, Encoding)],
) -> Result<()> {
    if batch.is_empty() {
        return Ok(());
    }
    let rows = batch
        .iter()
        .map(|(k, e)| Ok((id(*k), encode(ENCODING_LAYOUT, e)?)))
        .collect::<Result<Vec<_>>>()?;
    store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        let put = tx.prepare(
            "INSERT INTO encodings (version, id, encoding) VALUES ($1, $2, $3) \
             ON CONFLICT (version, id) DO UPDATE SET encoding = EXCLUDED.encoding",
        )?;
        for (k, e) in &rows {
            tx.execute(&put, &[&(version as i32), k, e])?;
        }
        commit(tx)?;
        Ok(())
    })
}

pub(super) fn retain_encodings(store: &PgStore, keep: Option<VocabularyVersion>) -> Result<usize> {
    store.pool.run(move |c| {
        let n = match keep {
            Some(v) => {
                c.execute("DELETE FROM radii WHERE version <> $1", &[&(v as i32)])?;
                c.execute("DELETE FROM encodings WHERE version <> $1", &[&(v as i32)])?
            }
            None => {
                c.execute("DELETE FROM radii", &[])?;
                c.execute("DELETE FROM encodings", &[])?
            }
        };
        Ok(n as usize)
    })
}

/// How long writing or reading a radii checkpoint may take (hundreds of
/// megabytes at a million shapes).
const RADII_WAIT: std::time::Duration = std::time::Duration::from_secs(600);

pub(super) fn put_radii(store: &PgStore, version: VocabularyVersion, data: &[u8]) -> Result<()> {
    let pieces: Vec<Vec<u8>> = data
        .chunks(crate::RADII_CHUNK)
        .map(<[u8]>::to_vec)
        .collect();
    store.pool.run_within(RADII_WAIT, move |c| {
        let mut tx = c.transaction()?;
        // Two nodes replacing the checkpoint at once: one after the other.
        tx.execute(
            "SELECT pg_advisory_xact_lock($1)",
            &[&super::store::LOCK_RADII],
        )?;
        tx.execute("DELETE FROM radii WHERE version = $1", &[&(version as i32)])?;
        let put = tx.prepare("INSERT INTO radii (version, piece, data) VALUES ($1, $2, $3)")?;
        for (i, p) in pieces.iter().enumerate() {
            tx.execute(&put, &[&(version as i32), &(i as i32), p])?;
        }
        commit(tx)?;
        Ok(())
    })
}

pub(super) fn radii(store: &PgStore, version: VocabularyVersion) -> Result<Option<Vec<u8>>> {
    store.pool.run_within(RADII_WAIT, move |c| {
        let rows = c.query(
            "SELECT data FROM radii WHERE version = $1 ORDER BY piece",
            &[&(version as i32)],
        )?;
        if rows.is_empty() {
            return Ok(None);
        }
        let mut data = Vec::new();
        for r in &rows {
            data.extend_from_slice(r.get::<_, &[u8]>(0));
        }
        Ok(Some(data))
    })
}

impl PgStore {
    /// Writes shapes directly, without tasks or uploads: for benchmarks
    /// that need a large store quickly (the twin of `SledStore::bench_import`).
    #[doc(hidden)]
    pub fn bench_import(&self, shapes: &[crate::sled_store::BenchShape]) -> Result<()> {
        let mut rows = Vec::with_capacity(shapes.len());
        for (r, s, e, x) in shapes {
            rows.push((
                id(r.id),
                encode(SHAPE_LAYOUT, r)?,
                encode(SUMMARY_LAYOUT, s)?,
                match e {
                    Some((v, e)) => Some((*v as i32, encode(ENCODING_LAYOUT, e)?)),
                    None => None,
                },
                match x {
                    Some(x) => Some(encode(EXTRINSIC_LAYOUT, x)?),
                    None => None,
                },
            ));
        }
        self.pool.run(move |c| {
            let mut tx = c.transaction()?;
            let shape = tx.prepare("INSERT INTO shapes (id, record) VALUES ($1, $2)")?;
            let summary = tx.prepare("INSERT INTO summaries (id, summary) VALUES ($1, $2)")?;
            let encoding =
                tx.prepare("INSERT INTO encodings (version, id, encoding) VALUES ($1, $2, $3)")?;
            let extrinsic = tx.prepare("INSERT INTO extrinsic (id, descriptor) VALUES ($1, $2)")?;
            for (i, r, s, e, x) in &rows {
                tx.execute(&shape, &[i, r])?;
                tx.execute(&summary, &[i, s])?;
                if let Some((v, e)) = e {
                    tx.execute(&encoding, &[v, i, e])?;
                }
                if let Some(x) = x {
                    tx.execute(&extrinsic, &[i, x])?;
                }
            }
            tx.execute(
                "SELECT setval('shape_ids', greatest((SELECT max(id) FROM shapes), 1))",
                &[],
            )?;
            commit(tx)?;
            Ok(())
        })
    }
}
