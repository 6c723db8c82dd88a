//! Migration 2 → 3: mesh digests and duplicate bookkeeping.
//!
//! Schema 3 lets the library recognise an upload whose mesh is already
//! stored in other bytes (the same mesh as OBJ and as PLY):
//!
//! - shape records (layout 2 → 3) gain the clean mesh's content digest
//!   (`heatseek_mesh::MeshDigest`), computed here from the kept upload with
//!   the default load options; a shape whose upload was not kept, or no
//!   longer loads, gets none and is never reported as repeated;
//! - tasks (layout 1 → 2) gain the upload's duplicate policy (`keep`, what
//!   every earlier task did) and the shape they repeat (none).
//!
//! Resumable: values already in the new layouts are skipped, and each value
//! is converted by one write.

use heatseek_mesh::{Input, LoadOptions, MeshDigest, MeshStats, RepairReport};
use serde::{Deserialize, Serialize};

use crate::codec::{decode, encode};
use crate::codec::{SHAPE_LAYOUT, TASK_LAYOUT};
use crate::{
    DuplicatePolicy, IngestTask, RetrainTask, ShapeRecord, SpectrumInfo, Stage, Task, TaskError,
    TaskStatus,
};

/// Layout byte of a schema-2 shape record.
pub(crate) const V2_SHAPE_LAYOUT: u8 = 2;
/// Layout byte of a schema-1 and schema-2 task.
pub(crate) const V1_TASK_LAYOUT: u8 = 1;

/// A shape record as schema 2 stored it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct V2ShapeRecord {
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
}

impl V2ShapeRecord {
    fn upgrade(self, digest: Option<MeshDigest>) -> ShapeRecord {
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
            digest,
            // fields of later schemas: what 0003 gives a schema-3 record
            resolution: None,
            eigen_attempts: 0,
        }
    }
}

#[cfg(test)]
impl From<ShapeRecord> for V2ShapeRecord {
    fn from(r: ShapeRecord) -> Self {
        V2ShapeRecord {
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
        }
    }
}

/// An ingest task as schemas 1 and 2 stored it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct V1IngestTask {
    pub shape: u64,
    pub name: String,
    pub file_name: Option<String>,
    pub format: Option<String>,
    pub upload: String,
    pub upload_bytes: u64,
    pub keep_upload: bool,
    pub collection: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum V1TaskKind {
    Ingest(V1IngestTask),
    Retrain(RetrainTask),
}

/// A task as schemas 1 and 2 stored it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct V1Task {
    pub id: u64,
    pub kind: V1TaskKind,
    pub status: TaskStatus,
    pub error: Option<TaskError>,
    pub enqueued_ms: u64,
    pub started_ms: Option<u64>,
    pub finished_ms: Option<u64>,
    pub stages: Vec<Stage>,
    pub attempts: u32,
    pub vocabulary: Option<u32>,
}

impl V1Task {
    fn upgrade(self) -> Task {
        Task {
            id: self.id,
            kind: match self.kind {
                V1TaskKind::Ingest(i) => crate::TaskKind::Ingest(IngestTask {
                    shape: i.shape,
                    name: i.name,
                    file_name: i.file_name,
                    format: i.format,
                    upload: i.upload,
                    upload_bytes: i.upload_bytes,
                    keep_upload: i.keep_upload,
                    collection: i.collection,
                    on_duplicate: DuplicatePolicy::Keep,
                }),
                V1TaskKind::Retrain(r) => crate::TaskKind::Retrain(r),
            },
            status: self.status,
            error: self.error,
            enqueued_ms: self.enqueued_ms,
            started_ms: self.started_ms,
            finished_ms: self.finished_ms,
            stages: self.stages,
            attempts: self.attempts,
            vocabulary: self.vocabulary,
            duplicate_of: None,
        }
    }
}

/// The digest of a kept upload, if it loads with the default options.
fn digest_of_upload(
    uploads: &sled::Tree,
    record: &V2ShapeRecord,
) -> Result<Option<MeshDigest>, String> {
    if !record.upload_kept {
        return Ok(None);
    }
    let Some(bytes) = uploads
        .get(record.content_hash.as_bytes())
        .map_err(|e| e.to_string())?
    else {
        return Ok(None);
    };
    let input = Input {
        bytes: &bytes,
        name: record.file_name.as_deref().or(Some(record.name.as_str())),
        format: record.format.parse().ok(),
        folder: None,
    };
    Ok(heatseek_mesh::load(&input, &LoadOptions::default())
        .ok()
        .map(|m| MeshDigest::of(&m.mesh)))
}

pub(crate) fn run(db: &sled::Db) -> Result<(), String> {
    let err = |e: sled::Error| e.to_string();
    let shapes = db.open_tree("shapes").map_err(err)?;
    let uploads = db.open_tree("uploads").map_err(err)?;
    let tasks = db.open_tree("tasks").map_err(err)?;
    for item in shapes.iter() {
        let (key, value) = item.map_err(err)?;
        match value.first() {
            Some(&SHAPE_LAYOUT) => continue,
            Some(&V2_SHAPE_LAYOUT) => {}
            other => return Err(format!("shape value with layout {other:?}")),
        }
        let old: V2ShapeRecord =
            decode(V2_SHAPE_LAYOUT, "schema-2 shape record", &value).map_err(|e| e.to_string())?;
        let digest = digest_of_upload(&uploads, &old)?;
        let record = encode(SHAPE_LAYOUT, &old.upgrade(digest)).map_err(|e| e.to_string())?;
        shapes.insert(key, record).map_err(err)?;
    }
    for item in tasks.iter() {
        let (key, value) = item.map_err(err)?;
        match value.first() {
            Some(&TASK_LAYOUT) => continue,
            Some(&V1_TASK_LAYOUT) => {}
            other => return Err(format!("task value with layout {other:?}")),
        }
        let old: V1Task =
            decode(V1_TASK_LAYOUT, "schema-2 task", &value).map_err(|e| e.to_string())?;
        let task = encode(TASK_LAYOUT, &old.upgrade()).map_err(|e| e.to_string())?;
        tasks.insert(key, task).map_err(err)?;
    }
    db.flush().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::record;
    use crate::{SledStore, Store, StoreOptions, TaskKind, SCHEMA_VERSION};
    use heatseek_mesh::shapes::icosphere;

    fn v1_task(id: u64, shape: u64, hash: &str) -> V1Task {
        V1Task {
            id,
            kind: V1TaskKind::Ingest(V1IngestTask {
                shape,
                name: format!("shape-{shape}"),
                file_name: Some("s.off".into()),
                format: None,
                upload: hash.into(),
                upload_bytes: 10,
                keep_upload: true,
                collection: Some("c".into()),
            }),
            status: TaskStatus::Succeeded,
            error: None,
            enqueued_ms: 1,
            started_ms: Some(2),
            finished_ms: Some(3),
            stages: vec![Stage {
                name: "load".into(),
                ms: 1.5,
            }],
            attempts: 1,
            vocabulary: None,
        }
    }

    /// A store written by schema 2: shape 1 with its upload kept (an OFF
    /// icosphere), shape 2 without, one ingest and one retrain task.
    fn fixture(path: &std::path::Path, converted_already: bool) -> Vec<u8> {
        let db = sled::open(path).unwrap();
        let off = heatseek_mesh::write::off(&icosphere(1.0, 2));
        let hash = crate::content_hash(&off);
        let shapes = db.open_tree("shapes").unwrap();
        let mut r1 = V2ShapeRecord::from(record(1));
        r1.content_hash = hash.clone();
        r1.file_name = Some("sphere.off".into());
        r1.format = "off".into();
        let mut r2 = V2ShapeRecord::from(record(2));
        r2.upload_kept = false;
        shapes
            .insert(1u64.to_be_bytes(), encode(V2_SHAPE_LAYOUT, &r1).unwrap())
            .unwrap();
        shapes
            .insert(2u64.to_be_bytes(), encode(V2_SHAPE_LAYOUT, &r2).unwrap())
            .unwrap();
        db.open_tree("uploads")
            .unwrap()
            .insert(hash.as_bytes(), off.as_slice())
            .unwrap();
        db.open_tree("upload_refs")
            .unwrap()
            .insert(hash.as_bytes(), &1u64.to_be_bytes())
            .unwrap();
        let tasks = db.open_tree("tasks").unwrap();
        tasks
            .insert(
                1u64.to_be_bytes(),
                encode(V1_TASK_LAYOUT, &v1_task(1, 1, &hash)).unwrap(),
            )
            .unwrap();
        let retrain = V1Task {
            kind: V1TaskKind::Retrain(RetrainTask::default()),
            ..v1_task(2, 0, "")
        };
        if converted_already {
            // As if a migration died after converting the retrain task.
            tasks
                .insert(
                    2u64.to_be_bytes(),
                    encode(TASK_LAYOUT, &retrain.upgrade()).unwrap(),
                )
                .unwrap();
        } else {
            tasks
                .insert(
                    2u64.to_be_bytes(),
                    encode(V1_TASK_LAYOUT, &retrain).unwrap(),
                )
                .unwrap();
        }
        crate::codec::write_version(&db, 2).unwrap();
        db.flush().unwrap();
        off
    }

    fn check_migrated(store: &SledStore, off: &[u8]) {
        assert_eq!(store.schema_version().unwrap(), SCHEMA_VERSION);
        let s1 = store.shape(1).unwrap().unwrap();
        let expected = MeshDigest::of(
            &heatseek_mesh::load(&Input::bytes(off).named("s.off"), &LoadOptions::default())
                .unwrap()
                .mesh,
        );
        assert_eq!(s1.digest, Some(expected), "digest from the kept upload");
        let mut want = record(1);
        want.content_hash = s1.content_hash.clone();
        want.file_name = Some("sphere.off".into());
        want.format = "off".into();
        want.digest = s1.digest.clone();
        want.eigen_attempts = 0;
        assert_eq!(s1, want, "every other field as it was");
        assert_eq!(
            store.shape(2).unwrap().unwrap().digest,
            None,
            "no upload, no digest"
        );
        let t1 = store.task(1).unwrap().unwrap();
        assert_eq!(t1.duplicate_of, None);
        match &t1.kind {
            TaskKind::Ingest(i) => {
                assert_eq!(i.on_duplicate, DuplicatePolicy::Keep);
                assert_eq!(i.collection.as_deref(), Some("c"));
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(t1.stages[0].ms, 1.5);
        assert!(matches!(
            store.task(2).unwrap().unwrap().kind,
            TaskKind::Retrain(_)
        ));
    }

    #[test]
    fn schema_2_store_is_migrated() {
        let dir = tempfile::tempdir().unwrap();
        let off = fixture(dir.path(), false);
        let store = SledStore::open(dir.path(), StoreOptions::default()).unwrap();
        check_migrated(&store, &off);
    }

    #[test]
    fn interrupted_migration_resumes() {
        let dir = tempfile::tempdir().unwrap();
        let off = fixture(dir.path(), true);
        let store = SledStore::open(dir.path(), StoreOptions::default()).unwrap();
        check_migrated(&store, &off);
    }
}
