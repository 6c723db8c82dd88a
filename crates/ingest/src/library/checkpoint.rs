//! Checkpoints of a library's neighbourhood radii in the store.
//!
//! Complete radii are checkpointed into the store per vocabulary version
//! ([`Library::checkpoint_radii`]: once computed, after a switch, at a
//! graceful stop), with the ids of each shape's nearest, so that a start
//! takes them instead of computing them: a list is kept unless a shape
//! deleted since is in it, shapes added since are offered to the kept lists,
//! and only the lists left are computed ([`restore`]).

use std::time::Instant;

use heatseek_index::{Index, Near, NeighbourhoodCheckpoint};
use heatseek_store::{Store, VocabularyVersion};

use super::types::LibraryError;
use super::Library;
use crate::ranking::RankingParams;

/// The first bytes of an encoded checkpoint (and its layout's version).
const MAGIC: &[u8; 8] = b"HSRADII2";
/// The layout before each index's checkpoint said whether it is
/// approximate (read as exact).
const MAGIC_1: &[u8; 8] = b"HSRADII1";

impl Library {
    /// Writes the complete radii of the current vocabulary to the store (a
    /// later start takes them, see the module); returns whether there were
    /// complete radii to write.
    pub fn checkpoint_radii(&self) -> Result<bool, LibraryError> {
        let (version, data) = {
            let s = self.read();
            let (Some(v), Some(bof), Some(ssbof)) = (&s.vocabulary, &s.bof, &s.ssbof) else {
                return Ok(false);
            };
            let (Some(b), Some(ss)) = (
                bof.neighbourhood_checkpoint(),
                ssbof.neighbourhood_checkpoint(),
            ) else {
                return Ok(false);
            };
            (v.version, encode(&self.ranking, &b, &ss))
        };
        let started = Instant::now();
        self.store.put_radii(version, &data)?;
        tracing::info!(
            vocabulary = version,
            mib = format!("{:.1}", data.len() as f64 / (1 << 20) as f64),
            ms = format!("{:.1}", started.elapsed().as_secs_f64() * 1e3),
            "neighbourhood radii checkpointed"
        );
        Ok(true)
    }
}

/// Takes the store's checkpoint of `version` into freshly filled `bof` and
/// `ssbof` (see the module); false, and nothing taken, when there is none
/// or it was made under other `[ranking]` settings.
pub(super) fn restore(
    store: &dyn Store,
    version: VocabularyVersion,
    ranking: &RankingParams,
    bof: &mut Index,
    ssbof: &mut Index,
) -> Result<bool, LibraryError> {
    if ranking.neighbourhood == 0 {
        return Ok(false);
    }
    let Some(data) = store.radii(version)? else {
        return Ok(false);
    };
    let Some((b, ss)) = decode(ranking, &data) else {
        tracing::info!(
            vocabulary = version,
            "the stored radii checkpoint is of other [ranking] settings (or unreadable): \
             the radii are computed"
        );
        return Ok(false);
    };
    if ranking.radii == crate::RadiiBuild::Exact && (b.approximate || ss.approximate) {
        tracing::info!(
            vocabulary = version,
            "the stored radii checkpoint is of a partitioned build and [ranking] radii = \"exact\": \
             the radii are computed"
        );
        return Ok(false);
    }
    let started = Instant::now();
    bof.set_neighbourhood_build(ranking.radii.neighbourhood_build());
    ssbof.set_neighbourhood_build(ranking.radii.neighbourhood_build());
    let rb = bof.restore_neighbourhoods(b);
    let rs = ssbof.restore_neighbourhoods(ss);
    tracing::info!(
        vocabulary = version,
        kept = rs.kept,
        pending = rs.pending + rb.pending,
        added_since = rs.added,
        ms = format!("{:.1}", started.elapsed().as_secs_f64() * 1e3),
        "neighbourhood radii taken from the store's checkpoint"
    );
    Ok(true)
}

/// What a checkpoint's lists belong to: the bag normalization (it changes
/// every distance) and k.
fn settings_tag(ranking: &RankingParams) -> String {
    format!("{:?}/{}", ranking.bag_normalization, ranking.neighbourhood)
}

/// `MAGIC`, the settings tag (u16 length + bytes), then BoF's and SS-BoF's
/// checkpoints: k u32, approximate u8 (0 or 1), rows u64, each row id u64,
/// entries u16, entries × (distance f32, id u64); little-endian. (Layout 1,
/// `MAGIC_1`, had no approximate byte.)
fn encode(
    ranking: &RankingParams,
    bof: &NeighbourhoodCheckpoint,
    ssbof: &NeighbourhoodCheckpoint,
) -> Vec<u8> {
    let tag = settings_tag(ranking);
    let entries: usize = bof
        .rows
        .iter()
        .chain(&ssbof.rows)
        .map(|(_, l)| l.len())
        .sum();
    let mut out = Vec::with_capacity(
        32 + tag.len() + 10 * (bof.rows.len() + ssbof.rows.len()) + 12 * entries,
    );
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(tag.len() as u16).to_le_bytes());
    out.extend_from_slice(tag.as_bytes());
    for c in [bof, ssbof] {
        out.extend_from_slice(&(c.k as u32).to_le_bytes());
        out.push(c.approximate as u8);
        out.extend_from_slice(&(c.rows.len() as u64).to_le_bytes());
        for (id, list) in &c.rows {
            out.extend_from_slice(&id.to_le_bytes());
            out.extend_from_slice(&(list.len() as u16).to_le_bytes());
            for e in list {
                out.extend_from_slice(&e.distance.to_le_bytes());
                out.extend_from_slice(&e.id.to_le_bytes());
            }
        }
    }
    out
}

/// The two checkpoints of [`encode`]d `data`, if it is whole and of
/// `ranking`'s settings.
fn decode(
    ranking: &RankingParams,
    data: &[u8],
) -> Option<(NeighbourhoodCheckpoint, NeighbourhoodCheckpoint)> {
    struct Reader<'a>(&'a [u8]);
    impl Reader<'_> {
        fn take(&mut self, n: usize) -> Option<&[u8]> {
            if self.0.len() < n {
                return None;
            }
            let (a, b) = self.0.split_at(n);
            self.0 = b;
            Some(a)
        }
        fn u16(&mut self) -> Option<u16> {
            Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
        }
        fn u32(&mut self) -> Option<u32> {
            Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
        }
        fn u64(&mut self) -> Option<u64> {
            Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
        }
        fn f32(&mut self) -> Option<f32> {
            Some(f32::from_le_bytes(self.take(4)?.try_into().ok()?))
        }
    }
    let mut r = Reader(data);
    let layout = match r.take(MAGIC.len())? {
        m if m == MAGIC => 2,
        m if m == MAGIC_1 => 1,
        _ => return None,
    };
    let tag_len = r.u16()? as usize;
    if r.take(tag_len)? != settings_tag(ranking).as_bytes() {
        return None;
    }
    let mut one = || -> Option<NeighbourhoodCheckpoint> {
        let k = r.u32()? as usize;
        let approximate = match layout {
            1 => false,
            _ => match r.take(1)?[0] {
                0 => false,
                1 => true,
                _ => return None,
            },
        };
        let rows = r.u64()? as usize;
        // (each row takes at least 10 bytes: a corrupt count cannot make
        // it allocate beyond the data)
        if rows > r.0.len() / 10 {
            return None;
        }
        let mut out = Vec::with_capacity(rows);
        for _ in 0..rows {
            let id = r.u64()?;
            let n = r.u16()? as usize;
            let mut list = Vec::with_capacity(n.min(k));
            for _ in 0..n {
                let distance = r.f32()?;
                let id = r.u64()?;
                list.push(Near { distance, id });
            }
            out.push((id, list));
        }
        Some(NeighbourhoodCheckpoint {
            k,
            approximate,
            rows: out,
        })
    };
    let bof = one()?;
    let ssbof = one()?;
    (r.0.is_empty() && bof.k == ranking.neighbourhood && ssbof.k == ranking.neighbourhood)
        .then_some((bof, ssbof))
}
