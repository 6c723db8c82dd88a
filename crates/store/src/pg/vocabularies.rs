//! Vocabularies, the atomic switch, and the library's settings on PostgreSQL.

use super::feed::feed;
use super::pool::commit;
use super::store::PgStore;
use crate::codec::{decode, encode, VOCABULARY_LAYOUT};
use crate::{Result, ShapeId, StoreError, VocabularyRecord, VocabularyVersion};

pub(super) fn next_vocabulary_version(store: &PgStore) -> Result<VocabularyVersion> {
    store.pool.run(|c| {
        let v: i64 = c
            .query_one("SELECT nextval('vocabulary_versions')", &[])?
            .get(0);
        u32::try_from(v).map_err(|_| StoreError::Corrupt(format!("vocabulary version {v}")))
    })
}

pub(super) fn put_vocabulary(store: &PgStore, record: &VocabularyRecord) -> Result<()> {
    let (v, value) = (record.version as i32, encode(VOCABULARY_LAYOUT, record)?);
    store.pool.run(move |c| {
        c.execute(
            "INSERT INTO vocabularies (version, record) VALUES ($1, $2) \
             ON CONFLICT (version) DO UPDATE SET record = EXCLUDED.record",
            &[&v, &value],
        )?;
        Ok(())
    })
}

pub(super) fn vocabulary(
    store: &PgStore,
    version: VocabularyVersion,
) -> Result<Option<VocabularyRecord>> {
    store.pool.run(move |c| {
        c.query_opt(
            "SELECT record FROM vocabularies WHERE version = $1",
            &[&(version as i32)],
        )?
        .map(|r| decode(VOCABULARY_LAYOUT, "vocabulary", r.get(0)))
        .transpose()
    })
}

pub(super) fn vocabulary_versions(store: &PgStore) -> Result<Vec<VocabularyVersion>> {
    store.pool.run(|c| {
        Ok(
            c.query("SELECT version FROM vocabularies ORDER BY version", &[])?
                .iter()
                .map(|r| r.get::<_, i32>(0) as u32)
                .collect(),
        )
    })
}

pub(super) fn current_vocabulary(store: &PgStore) -> Result<Option<VocabularyVersion>> {
    store.pool.run(|c| {
        let v: Option<i32> = c
            .query_one("SELECT current_vocabulary FROM library", &[])?
            .get(0);
        Ok(v.map(|v| v as u32))
    })
}

pub(super) fn set_current_vocabulary(store: &PgStore, version: VocabularyVersion) -> Result<()> {
    store.pool.run(move |c| {
        let mut tx = c.transaction()?;
        let v = version as i32;
        tx.query_one("SELECT current_vocabulary FROM library FOR UPDATE", &[])?;
        if tx
            .query_opt("SELECT 1 FROM vocabularies WHERE version = $1", &[&v])?
            .is_none()
        {
            return Err(StoreError::NotFound(format!("vocabulary {version}")));
        }
        // Shapes committed by other processes since the retrain's scan:
        // the caller encodes them and switches again.
        let missing: Vec<ShapeId> = tx
            .query(
                "SELECT s.id FROM shapes s WHERE NOT EXISTS \
                 (SELECT 1 FROM encodings e WHERE e.version = $1 AND e.id = s.id) \
                 ORDER BY s.id LIMIT 10000",
                &[&v],
            )?
            .iter()
            .map(|r| r.get::<_, i64>(0) as u64)
            .collect();
        if !missing.is_empty() {
            return Err(StoreError::MissingEncodings {
                version,
                shapes: missing,
            });
        }
        tx.execute("UPDATE library SET current_vocabulary = $1", &[&v])?;
        feed(&mut tx, "vocabulary", None, Some(version))?;
        commit(tx)?;
        Ok(())
    })
}

pub(super) fn pipeline_settings(store: &PgStore) -> Result<Option<String>> {
    store.pool.run(|c| {
        Ok(c.query_one("SELECT pipeline_settings FROM library", &[])?
            .get(0))
    })
}

pub(super) fn set_pipeline_settings(store: &PgStore, settings: &str) -> Result<()> {
    let settings = settings.to_string();
    store.pool.run(move |c| {
        c.execute("UPDATE library SET pipeline_settings = $1", &[&settings])?;
        Ok(())
    })
}
