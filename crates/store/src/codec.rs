//! The compact, versioned binary encoding of every stored value: one byte
//! naming the layout version of the value's type, then postcard (serde, varint
//! integers, little-endian floats, no field names).
//!
//! The version byte lets a migration tell an old value from a new one in the
//! same tree, so that a migration interrupted half-way can resume.

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::StoreError;

/// Layout bytes of each value type (the first byte of its encoding). `ShapeRecord` starts at 2:
/// layout 1 is schema 1's record, which also held the summary and encoding;
/// layout 3 (schema 3) adds the mesh digest, layout 4 (schema 4) the working
/// resolution and the eigen solve count.
pub(crate) const SHAPE_LAYOUT: u8 = 4;
pub(crate) const SUMMARY_LAYOUT: u8 = 1;
pub(crate) const ENCODING_LAYOUT: u8 = 1;
pub(crate) const VOCABULARY_LAYOUT: u8 = 1;
pub(crate) const EXTRINSIC_LAYOUT: u8 = 1;
/// Layout 2 (schema 3) adds the duplicate policy and `duplicate_of`.
pub(crate) const TASK_LAYOUT: u8 = 2;

/// The `meta` keys of the sled store that the schema check and the
/// migrations read too.
pub(crate) const META_SCHEMA: &[u8] = b"schema_version";
pub(crate) const META_CURRENT_VOCABULARY: &[u8] = b"current_vocabulary";

pub(crate) fn encode<T: Serialize>(layout: u8, value: &T) -> Result<Vec<u8>, StoreError> {
    postcard::to_extend(value, vec![layout]).map_err(|e| StoreError::Encode(e.to_string()))
}

pub(crate) fn decode<T: DeserializeOwned>(
    layout: u8,
    what: &'static str,
    bytes: &[u8],
) -> Result<T, StoreError> {
    match bytes.first() {
        Some(&l) if l == layout => postcard::from_bytes(&bytes[1..]).map_err(|e| {
            StoreError::Corrupt(format!("{what} (layout {layout}) does not decode: {e}"))
        }),
        Some(&l) => Err(StoreError::Corrupt(format!(
            "{what} has layout {l}, expected {layout}"
        ))),
        None => Err(StoreError::Corrupt(format!("{what} is empty"))),
    }
}

pub(crate) fn id_key(id: u64) -> [u8; 8] {
    id.to_be_bytes()
}

pub(crate) fn key_id(key: &[u8]) -> Result<u64, StoreError> {
    key.try_into()
        .map(u64::from_be_bytes)
        .map_err(|_| StoreError::Corrupt(format!("key of {} bytes, expected 8", key.len())))
}

/// Encodings are keyed by (vocabulary version, shape id), both big-endian so
/// that one version's encodings are one contiguous range in id order.
pub(crate) fn encoding_key(version: u32, id: u64) -> [u8; 12] {
    let mut k = [0u8; 12];
    k[..4].copy_from_slice(&version.to_be_bytes());
    k[4..].copy_from_slice(&id.to_be_bytes());
    k
}

/// The sled store's schema version (in `meta`), if stamped.
pub(crate) fn read_version(db: &sled::Db) -> Result<Option<u32>, StoreError> {
    let meta = db.open_tree("meta")?;
    meta.get(META_SCHEMA)?
        .map(|v| {
            <[u8; 4]>::try_from(v.as_ref())
                .map(u32::from_be_bytes)
                .map_err(|_| StoreError::Corrupt("schema version".into()))
        })
        .transpose()
}

/// Stamps the sled store with schema `version` (flushed).
pub(crate) fn write_version(db: &sled::Db, version: u32) -> Result<(), StoreError> {
    db.open_tree("meta")?
        .insert(META_SCHEMA, &version.to_be_bytes())?;
    db.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use heatseek_descriptor::{HksParams, SignatureParams};

    #[test]
    fn a_stored_log_hks_signature_keeps_its_layout() {
        // Vocabularies and summaries store their signature. The log HKS's
        // parameters are read with defaults of their own in configuration
        // files; the stored bytes must stay the variant tag (3), t0, α (two
        // little-endian f64) and the number of scales (varint), as stores
        // written by earlier builds hold them.
        let sig = SignatureParams::LogHks(HksParams {
            t0: 1024.0,
            alpha: 1.32,
            scales: 6,
        });
        let mut want = vec![7u8, 3];
        want.extend_from_slice(&1024.0f64.to_le_bytes());
        want.extend_from_slice(&1.32f64.to_le_bytes());
        want.push(6);
        assert_eq!(encode(7, &sig).unwrap(), want);
        let back: SignatureParams = decode(7, "signature", &want).unwrap();
        assert_eq!(back, sig);
    }
}
