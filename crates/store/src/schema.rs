//! The schema version in `meta` and the numbered migrations of the
//! workspace's `migrations/` folder: migration N takes schema N to N+1.
//!
//! Each migration must be resumable: it runs again from the start when the
//! process died before the version was bumped, so it converts only values
//! still in the old layout (the `codec` layout byte tells them apart).

use std::path::Path;

use crate::codec::{read_version, write_version};
use crate::StoreError;

#[path = "../../../migrations/0001_split_shape_records.rs"]
pub(crate) mod m0001_split_shape_records;
#[path = "../../../migrations/0002_mesh_digests.rs"]
pub(crate) mod m0002_mesh_digests;
#[path = "../../../migrations/0003_working_resolution.rs"]
pub(crate) mod m0003_working_resolution;

/// The schema this build writes.
pub const SCHEMA_VERSION: u32 = 4;

type Migration = fn(&sled::Db) -> Result<(), String>;

/// `MIGRATIONS[i]` takes schema `i + 1` to `i + 2`.
const MIGRATIONS: [Migration; (SCHEMA_VERSION - 1) as usize] = [
    m0001_split_shape_records::run,
    m0002_mesh_digests::run,
    m0003_working_resolution::run,
];

/// Stamps a new store, migrates an older one, refuses a newer one.
pub(crate) fn prepare(db: &sled::Db, path: &Path) -> Result<(), StoreError> {
    let found = match read_version(db)? {
        Some(v) => v,
        None => {
            let empty = db
                .tree_names()
                .iter()
                .all(|name| db.open_tree(name).map(|t| t.is_empty()).unwrap_or(false));
            if !empty {
                return Err(StoreError::Corrupt(format!(
                    "{} holds data but no schema version: not a heatseek store",
                    path.display()
                )));
            }
            write_version(db, SCHEMA_VERSION)?;
            return Ok(());
        }
    };
    if found > SCHEMA_VERSION {
        return Err(StoreError::NewerSchema {
            path: path.display().to_string(),
            found,
            supported: SCHEMA_VERSION,
        });
    }
    if found == 0 {
        return Err(StoreError::Corrupt("schema version 0".into()));
    }
    for from in found..SCHEMA_VERSION {
        MIGRATIONS[(from - 1) as usize](db).map_err(|message| StoreError::Migration {
            from,
            to: from + 1,
            message,
        })?;
        write_version(db, from + 1)?;
    }
    Ok(())
}
