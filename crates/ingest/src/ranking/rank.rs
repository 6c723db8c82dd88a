//! One ranked list of an index for a query vector: the contextual
//! (neighbourhood-scaled) distance, query expansion, and the query's own
//! copy kept at rank 1 but out of the averages.

use heatseek_index::{Filter, Index, IndexError, SearchParams};
use heatseek_store::ShapeId;

use super::contextual::{first_pool, merged_top};
use super::expansion::expand_query;
use super::params::RankingParams;

/// A search's nearest hit closer than this fraction of the second's is the
/// query itself (a stored shape's copy: the same vector up to the rounding
/// of a moved or re-encoded file, about 1e-8 of the next distance; the
/// same-shape tests ask for 1%).
const SELF_MATCH: f32 = 1e-3;

/// The top `k` of `index` for `vector` (as the index holds vectors),
/// within `filter`, with `exclude` (the query itself, for similar-by-id)
/// left out of the averages and the result's k; `bags` says whether
/// `ranking`'s expansion and neighbourhood scaling apply (BoF and SS-BoF,
/// not Shape DNA).
///
/// Returns (id, distance) ascending, `exclude` possibly among them (the
/// caller drops it), at most k + 1 long.
pub(crate) fn rank(
    index: &Index,
    vector: &[f32],
    k: usize,
    filter: Filter,
    exclude: Option<ShapeId>,
    bags: bool,
    ranking: &RankingParams,
) -> Result<Vec<(ShapeId, f32)>, IndexError> {
    // At most a quarter of the library is averaged in: beyond that the
    // expanded query drifts toward the library's mean (a library of 9
    // shapes in classes of 3 gets 2 neighbours).
    let expansion = if bags {
        ranking
            .query_expansion
            .min(index.len().saturating_sub(1) / 4)
    } else {
        0
    };
    let want = k
        .saturating_add(exclude.is_some() as usize)
        .min(index.len());
    // Neighbourhood scaling (`[ranking] neighbourhood`) applies with a
    // vocabulary method and kept scales; r_max, the largest r_x, bounds
    // how far a scaled top k can reach into the unscaled order.
    let r_max = match (bags, index.max_neighbourhood_scale()) {
        (true, Some(r_max)) if k > 0 => Some(r_max),
        _ => None,
    };
    let r_k = index.neighbourhood_k().unwrap_or(0);
    // One scan of the query serves the first pool of the direct list,
    // the expansion's neighbours and r_q (its k nearest over the whole
    // library, its own row left out), as far as its length allows.
    let pool = first_pool(want, index.len(), r_max.is_some());
    let head_len = pool
        // (one more than the expansion: the query itself may be among
        // them, the excluded shape or a stored copy, below)
        .max(expansion.saturating_add(1))
        .max(if r_max.is_some() && filter == Filter::All {
            r_k.saturating_add(1)
        } else {
            0
        })
        .min(index.len());
    let head = if k > 0 {
        index.search_with(vector, head_len, filter, &SearchParams::default())?
    } else {
        Vec::new()
    };
    // A model searched for that is a stored shape's copy has that
    // shape's vector, to rounding (the same pipeline, the same summary):
    // its nearest hit at distance 0, or within SELF_MATCH of the next
    // one's. It stays in the answer (at rank 1), but it is the query
    // itself, not a neighbour: left out of the expansion and of r_q as
    // similar-by-id leaves the shape out, so that the copy ranks the
    // library as its shape does (measured on B0: SS-BoF "All" EER 6.48%
    // by model against 6.29% by id before, the same 6.29% now).
    let copy = match head.as_slice() {
        [first, second, ..] if first.distance <= SELF_MATCH * second.distance => Some(first.id),
        [only] if only.distance == 0.0 => Some(only.id),
        _ => None,
    };
    let itself = exclude.or(copy);
    let expanded;
    let expanded_vector = if expansion > 0 && k > 0 {
        let neighbours: Vec<&[f32]> = head
            .iter()
            .filter(|h| Some(h.id) != itself)
            .take(expansion)
            .filter_map(|h| index.get(h.id))
            .collect();
        expanded = expand_query(vector, neighbours);
        Some(&expanded[..])
    } else {
        None
    };
    let scales = match r_max {
        Some(r_max) => {
            let r_q = if filter == Filter::All {
                index.neighbourhood_scale_of_hits(&head, itself)
            } else {
                index.query_neighbourhood_scale(vector, itself)?
            };
            r_q.map(|r_q| (r_q, r_max))
        }
        None => None,
    };
    // With expansion a shape's distance is the smaller of its distances
    // to the query and to the expanded query: expansion pulls in the
    // members of the query's class that the query alone ranks low, and
    // never pushes the query's own shape (distance 0 to the query) off
    // rank 1, nor reports it at the expanded query's distance. The top k
    // of the minimum lie in the union of the two top-k lists. With
    // scaling, the pool of each list grows until no shape outside it can
    // score below the k-th: one outside both lists has an unscaled
    // distance of at least the smaller of their last ones, d_P, so a
    // scaled one of at least d_P / max(r_q, r_max).
    let hits = merged_top(
        want,
        index.len(),
        scales,
        |pool| {
            let direct = if pool <= head.len() {
                head[..pool].to_vec()
            } else {
                index.search_with(vector, pool, filter, &SearchParams::default())?
            };
            let mut lists = vec![direct];
            if let Some(v) = expanded_vector {
                lists.push(index.search_with(v, pool, filter, &SearchParams::default())?);
            }
            Ok::<_, IndexError>(lists)
        },
        |id| index.neighbourhood_scale(id),
    )?;
    Ok(hits)
}
