//! Migration 3 → 4: the working resolution.
//!
//! Schema 4 computes every spectrum on a mesh brought into a vertex band
//! (`[pipeline.resolution]`) and retries unverified eigen solves. Shape
//! records (layout 3 → 4) gain what the working resolution did (`None`: the
//! shape was computed on its full mesh) and the number of eigen solves
//! (0: not recorded). Nothing is recomputed: the stored spectra stay valid.
//!
//! Resumable: records already in layout 4 are skipped, and each record is
//! converted by one write.

use heatseek_mesh::{MeshDigest, MeshStats, RepairReport};
use serde::{Deserialize, Serialize};

use crate::codec::SHAPE_LAYOUT;
use crate::codec::{decode, encode};
use crate::{ShapeRecord, SpectrumInfo};

/// Layout byte of a schema-3 shape record.
pub(crate) const V3_SHAPE_LAYOUT: u8 = 3;

/// A shape record as schema 3 stored it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct V3ShapeRecord {
    pub id: u64,
    pub name: String,
    pub file_name: Option<String>,
    pub format: String,
    pub content_hash: String,
    pub upload_bytes: u64,
    pub upload_kept: bool,
    pub created_ms: u64,
    pub collection: Option<String>,
    pub stats: MeshStats,
    pub repair: RepairReport,
    pub spectrum: SpectrumInfo,
    pub shape_dna: Vec<f32>,
    pub digest: Option<MeshDigest>,
}

impl V3ShapeRecord {
    fn upgrade(self) -> ShapeRecord {
        ShapeRecord {
            id: self.id,
            name: self.name,
            file_name: self.file_name,
            format: self.format,
            content_hash: self.content_hash,
            upload_bytes: self.upload_bytes,
            upload_kept: self.upload_kept,
            created_ms: self.created_ms,
            collection: self.collection,
            stats: self.stats,
            repair: self.repair,
            spectrum: self.spectrum,
            shape_dna: self.shape_dna,
            digest: self.digest,
            resolution: None,
            eigen_attempts: 0,
        }
    }
}

pub(crate) fn run(db: &sled::Db) -> Result<(), String> {
    let err = |e: sled::Error| e.to_string();
    let shapes = db.open_tree("shapes").map_err(err)?;
    for item in shapes.iter() {
        let (key, value) = item.map_err(err)?;
        match value.first() {
            Some(&SHAPE_LAYOUT) => continue,
            Some(&V3_SHAPE_LAYOUT) => {}
            other => return Err(format!("shape value with layout {other:?}")),
        }
        let old: V3ShapeRecord =
            decode(V3_SHAPE_LAYOUT, "schema-3 shape record", &value).map_err(|e| e.to_string())?;
        let record = encode(SHAPE_LAYOUT, &old.upgrade()).map_err(|e| e.to_string())?;
        shapes.insert(key, record).map_err(err)?;
    }
    db.flush().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::record;
    use crate::{SledStore, Store, StoreOptions, SCHEMA_VERSION};

    fn v3(r: ShapeRecord) -> V3ShapeRecord {
        V3ShapeRecord {
            id: r.id,
            name: r.name,
            file_name: r.file_name,
            format: r.format,
            content_hash: r.content_hash,
            upload_bytes: r.upload_bytes,
            upload_kept: r.upload_kept,
            created_ms: r.created_ms,
            collection: r.collection,
            stats: r.stats,
            repair: r.repair,
            spectrum: r.spectrum,
            shape_dna: r.shape_dna,
            digest: r.digest,
        }
    }

    /// A schema-3 store with two shapes; with `converted_already`, shape 2
    /// is in layout 4 already (a migration that died half-way).
    fn fixture(path: &std::path::Path, converted_already: bool) {
        let db = sled::open(path).unwrap();
        let shapes = db.open_tree("shapes").unwrap();
        let mut r1 = record(1);
        r1.collection = Some("parts".into());
        shapes
            .insert(
                1u64.to_be_bytes(),
                encode(V3_SHAPE_LAYOUT, &v3(r1)).unwrap(),
            )
            .unwrap();
        let r2 = if converted_already {
            encode(SHAPE_LAYOUT, &v3(record(2)).upgrade()).unwrap()
        } else {
            encode(V3_SHAPE_LAYOUT, &v3(record(2))).unwrap()
        };
        shapes.insert(2u64.to_be_bytes(), r2).unwrap();
        crate::codec::write_version(&db, 3).unwrap();
        db.flush().unwrap();
    }

    fn check(store: &SledStore) {
        assert_eq!(store.schema_version().unwrap(), SCHEMA_VERSION);
        for id in [1, 2] {
            let got = store.shape(id).unwrap().unwrap();
            let mut want = record(id);
            if id == 1 {
                want.collection = Some("parts".into());
            }
            want.eigen_attempts = 0;
            assert_eq!(got, want, "shape {id}: every field as it was");
            assert_eq!(got.resolution, None);
        }
    }

    #[test]
    fn schema_3_store_is_migrated() {
        let dir = tempfile::tempdir().unwrap();
        fixture(dir.path(), false);
        check(&SledStore::open(dir.path(), StoreOptions::default()).unwrap());
    }

    #[test]
    fn interrupted_migration_resumes() {
        let dir = tempfile::tempdir().unwrap();
        fixture(dir.path(), true);
        check(&SledStore::open(dir.path(), StoreOptions::default()).unwrap());
    }
}
