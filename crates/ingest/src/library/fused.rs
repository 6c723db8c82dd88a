//! `method=fused`: SS-BoF and the extrinsic descriptor, switched per query
//! by how sure SS-BoF is (docs/studies/2026-12-22-extrinsic.md).
//!
//! SS-BoF is near-blind on everyday objects (a chair's nearest bags are
//! strangers at about the same relative distance as its class), while on
//! an articulated shape it finds the other poses far below every stranger.
//! Relative measures (a query's nearest against its median, the clustering
//! of its neighbours) could not tell the two apart, since the library's
//! SS-BoF ranking makes every query's nearest look tight; the plain
//! (unscaled) Hellinger L1 between bags can: it is an absolute distance, and
//! a pose of the same shape lies below [`SURE_DISTANCE`] where an unrelated
//! model seldom does. So a query's weight of SS-BoF is
//!
//!   w_q = min(1, #{its nearest [`SURE_COUNT`] bags within [`SURE_DISTANCE`]} / [`SURE_COUNT`])
//!
//! and a shape x is ranked by w_q · s(q, x) + (1 − w_q) · t(q, x) / r_q: s the
//! SS-BoF ranking distance (neighbourhood-scaled, with query expansion), t
//! the extrinsic L1, r_q the mean extrinsic distance of the query to its
//! `[ranking] neighbourhood` nearest (so that both are about 1 at a typical
//! neighbour). w_q = 1 is SS-BoF's ranking, w_q = 0 the extrinsic one. A
//! shape without an extrinsic descriptor (stored before one was computed,
//! until it is described) is ranked by s alone in a mixed query and is not
//! among a purely extrinsic one's results.

use std::collections::HashMap;

use heatseek_index::{Filter, Index};
use heatseek_store::ShapeId;

use super::search::{filter_of, matches_of};
use super::snapshot::Snapshot;
use super::types::{LibraryError, Method, SearchResult};
use super::Library;

/// The plain SS-BoF distance (Hellinger L1 of the bags of the default
/// vocabulary) below which SS-BoF is sure of a neighbour; chosen on the
/// development data (B0 and the development part of the everyday objects).
pub const SURE_DISTANCE: f32 = 2.5;

/// How many sure neighbours make SS-BoF's weight 1.
pub const SURE_COUNT: usize = 3;

/// A nearest hit this much closer than the next is the query itself (see
/// `crate::ranking::rank`).
const SELF_MATCH: f32 = 1e-3;

impl Library {
    /// The fused ranking (see the module) of a query with bag vector `bag`
    /// (as the SS-BoF index holds it; `None` before any vocabulary) and
    /// extrinsic descriptor `extrinsic`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn rank_fused(
        &self,
        s: &Snapshot,
        bag: Option<&[f32]>,
        extrinsic: Option<&[f32]>,
        k: usize,
        collection: Option<&str>,
        exclude: Option<ShapeId>,
    ) -> Result<SearchResult, LibraryError> {
        let relabel = |mut r: SearchResult| {
            r.method = Method::Fused;
            r
        };
        let (bag, ssbof) = match (bag, s.ssbof.as_ref()) {
            (Some(b), Some(i)) => (Some(b), Some(i)),
            _ => (None, None),
        };
        let Some(extrinsic) = extrinsic.filter(|_| !s.extrinsic.is_empty()) else {
            return match bag {
                Some(b) => Ok(relabel(self.rank(
                    s,
                    Method::Ssbof,
                    b,
                    k,
                    collection,
                    exclude,
                )?)),
                None => Err(LibraryError::NoExtrinsic),
            };
        };
        let vocabulary = s.vocabulary.as_ref().map(|v| v.version);
        let ranking = super::RankingInfo::of(s, Method::Ssbof, &self.ranking);
        let Some(filter) = filter_of(s, collection) else {
            return Ok(SearchResult {
                matches: Vec::new(),
                method: Method::Fused,
                vocabulary,
                ranking,
            });
        };
        let w = match (bag, ssbof) {
            (Some(b), Some(index)) => ssbof_weight(index, b, exclude)?,
            _ => 0.0,
        };
        if w >= 1.0 {
            return Ok(relabel(self.rank(
                s,
                Method::Ssbof,
                bag.unwrap_or_default(),
                k,
                collection,
                exclude,
            )?));
        }
        let n = self.ranking.neighbourhood.max(1);
        let want = k.saturating_add(exclude.is_some() as usize);
        let scored: Vec<(ShapeId, f32)> = if w <= 0.0 {
            // One scan serves r_q (over the whole library) and the answer.
            let head = s
                .extrinsic
                .search(extrinsic, want.max(n + 2), Filter::All)?;
            let r_q = extrinsic_scale(&head, n, exclude);
            let hits = if filter == Filter::All {
                head
            } else {
                s.extrinsic.search(extrinsic, want, filter)?
            };
            hits.into_iter().map(|h| (h.id, h.distance / r_q)).collect()
        } else {
            // A mixed query: both whole rankings (rare: a query with one or
            // two sure neighbours).
            let all = s.shapes.len();
            let bags = crate::ranking::rank(
                ssbof.expect("a weight above 0 has an index"),
                bag.unwrap_or_default(),
                all,
                filter,
                exclude,
                true,
                &self.ranking,
            )?;
            let forms = s.extrinsic.search(extrinsic, all, Filter::All)?;
            let r_q = extrinsic_scale(&forms, n, exclude);
            let forms: HashMap<ShapeId, f32> = forms
                .into_iter()
                .map(|h| (h.id, h.distance / r_q))
                .collect();
            let mut scored: Vec<(ShapeId, f32)> = bags
                .into_iter()
                .map(|(id, d)| match forms.get(&id) {
                    Some(&t) => (id, w * d + (1.0 - w) * t),
                    None => (id, d),
                })
                .collect();
            scored.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            scored
        };
        Ok(SearchResult {
            matches: matches_of(s, scored, k, exclude),
            method: Method::Fused,
            vocabulary,
            ranking,
        })
    }
}

/// w_q of the module: the share of the query's nearest [`SURE_COUNT`] bags
/// (itself and a stored copy of it left out) within [`SURE_DISTANCE`].
fn ssbof_weight(index: &Index, bag: &[f32], exclude: Option<ShapeId>) -> Result<f32, LibraryError> {
    let hits = index.search(bag, SURE_COUNT + 2, Filter::All)?;
    let mut hits: Vec<_> = hits.into_iter().filter(|h| Some(h.id) != exclude).collect();
    if let [first, second, ..] = hits.as_slice() {
        if first.distance <= SELF_MATCH * second.distance {
            hits.remove(0);
        }
    }
    let sure = hits
        .iter()
        .take(SURE_COUNT)
        .filter(|h| h.distance < SURE_DISTANCE)
        .count();
    Ok(sure as f32 / SURE_COUNT as f32)
}

/// r_q of the module from the query's nearest extrinsic `hits` (of the
/// whole library, nearest first): the mean distance to its `k` nearest,
/// itself and an exact copy left out; 1 where it is 0 or there is none.
fn extrinsic_scale(hits: &[heatseek_index::Hit], k: usize, exclude: Option<ShapeId>) -> f32 {
    let near: Vec<f32> = hits
        .iter()
        .filter(|h| Some(h.id) != exclude && h.distance > 0.0)
        .take(k.max(1))
        .map(|h| h.distance)
        .collect();
    let r = near.iter().sum::<f32>() / near.len().max(1) as f32;
    if r > 0.0 && r.is_finite() {
        r
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use heatseek_index::Metric;

    fn index(points: &[(u64, f32)]) -> Index {
        let mut index = Index::new(Metric::L1, 2).unwrap();
        for &(id, x) in points {
            index.insert(id, &[x, 0.0]).unwrap();
        }
        index
    }

    #[test]
    fn the_weight_counts_the_nearest_bags_within_the_sure_distance() {
        // Neighbours at L1 1, 2 and 3 from the query at 0: two of the three
        // nearest within 2.5.
        let i = index(&[(1, 1.0), (2, 2.0), (3, 3.0), (4, 9.0)]);
        assert!((ssbof_weight(&i, &[0.0, 0.0], None).unwrap() - 2.0 / 3.0).abs() < 1e-6);
        // The query itself (similar-by-id) and a stored copy of it (a
        // search by model) are not neighbours.
        let i = index(&[(7, 0.0), (1, 1.0), (2, 2.0), (3, 3.0)]);
        assert!((ssbof_weight(&i, &[0.0, 0.0], Some(7)).unwrap() - 2.0 / 3.0).abs() < 1e-6);
        assert!((ssbof_weight(&i, &[0.0, 0.0], None).unwrap() - 2.0 / 3.0).abs() < 1e-6);
        // All three near: SS-BoF's ranking; none: the extrinsic one.
        let i = index(&[(1, 0.5), (2, 1.0), (3, 2.0)]);
        assert_eq!(ssbof_weight(&i, &[0.0, 0.0], None).unwrap(), 1.0);
        let i = index(&[(1, 4.0), (2, 5.0), (3, 6.0)]);
        assert_eq!(ssbof_weight(&i, &[0.0, 0.0], None).unwrap(), 0.0);
    }

    #[test]
    fn the_extrinsic_scale_is_the_mean_to_the_nearest_without_the_query() {
        let scale = |i: &Index, k: usize, exclude: Option<u64>| {
            let hits = i.search(&[0.0, 0.0], k + 2, Filter::All).unwrap();
            extrinsic_scale(&hits, k, exclude)
        };
        let i = index(&[(7, 0.0), (1, 1.0), (2, 3.0), (3, 8.0)]);
        assert_eq!(scale(&i, 2, Some(7)), 2.0);
        // An exact copy at 0 is left out too; nothing left: 1.
        assert_eq!(scale(&i, 2, None), 2.0);
        let lone = index(&[(7, 0.0)]);
        assert_eq!(scale(&lone, 25, Some(7)), 1.0);
    }
}
