//! Searching: query vectors, ranking a snapshot, similar-by-id.

use heatseek_descriptor::Vocabulary;
use heatseek_index::{Filter, SearchParams};
use heatseek_store::{Encoding, ShapeId, VocabularyVersion};

use super::snapshot::Snapshot;
use super::{Library, LibraryError, Match, Method, SearchResult};
use crate::pipeline::Processed;
use crate::ranking::expand_query;

/// What a query model is compared by.
#[derive(Debug, Clone)]
pub struct QueryVectors {
    pub vocabulary: Option<VocabularyVersion>,
    pub encoding: Option<Encoding>,
    pub shape_dna: Vec<f32>,
}

/// A search's nearest hit closer than this fraction of the second's is the
/// query itself (a stored shape's copy: the same vector up to the rounding
/// of a moved or re-encoded file, about 1e-8 of the next distance; the
/// same-shape tests ask for 1%).
pub(super) const SELF_MATCH: f32 = 1e-3;

impl Library {
    /// The query vectors of a processed model under the current vocabulary.
    pub fn query_vectors(&self, processed: &Processed) -> Result<QueryVectors, LibraryError> {
        let vocabulary = self.vocabulary();
        let encoding = match &vocabulary {
            Some(v) => Some(processed.encode(&v.vocabulary, v.ssbof_time)?),
            None => None,
        };
        Ok(QueryVectors {
            vocabulary: vocabulary.map(|v| v.version),
            encoding,
            shape_dna: processed.shape_dna.clone(),
        })
    }

    /// Top-`k` of the library for a query; `collection` restricts it to one
    /// collection. If the vocabulary switched since `query` was encoded,
    /// `reencode` is asked for vectors under the new one.
    pub fn search(
        &self,
        query: &QueryVectors,
        method: Method,
        k: usize,
        collection: Option<&str>,
        exclude: Option<ShapeId>,
        reencode_query: &dyn Fn(&Vocabulary, f64) -> Result<Encoding, LibraryError>,
    ) -> Result<SearchResult, LibraryError> {
        let s = self.read();
        let fresh;
        let encoding = if method.needs_vocabulary() {
            let Some(v) = &s.vocabulary else {
                return Err(LibraryError::NoVocabulary(method.name()));
            };
            match (&query.encoding, query.vocabulary) {
                (Some(e), Some(qv)) if qv == v.version => Some(e),
                _ => {
                    fresh = reencode_query(&v.vocabulary, v.ssbof_time)?;
                    Some(&fresh)
                }
            }
        } else {
            None
        };
        let vector = match method {
            Method::Shapedna => query.shape_dna.clone(),
            Method::Bof => self.ranked(&encoding.unwrap().bof),
            Method::Ssbof => self.ranked(&encoding.unwrap().ssbof),
        };
        self.rank(&s, method, &vector, k, collection, exclude)
    }

    /// Ranks the library (snapshot `s`) by the distance to `vector`, a vector
    /// as the method's index holds it; with `[ranking] query_expansion` > 0
    /// (BoF, SS-BoF) the second pass ranks by the distance to the average of
    /// `vector` and its nearest shapes' vectors (Total Recall's average query
    /// expansion). `exclude` (the query itself, for similar-by-id) is never
    /// returned nor averaged in.
    pub(super) fn rank(
        &self,
        s: &Snapshot,
        method: Method,
        vector: &[f32],
        k: usize,
        collection: Option<&str>,
        exclude: Option<ShapeId>,
    ) -> Result<SearchResult, LibraryError> {
        let version = s.vocabulary.as_ref().map(|v| v.version);
        let Some(index) = s.index(method) else {
            return Err(LibraryError::NoVocabulary(method.name()));
        };
        let filter = match collection {
            None => Filter::All,
            Some(c) => match s.collections.get(c) {
                Some(&t) => Filter::Tag(t),
                None => {
                    return Ok(SearchResult {
                        matches: Vec::new(),
                        method,
                        vocabulary: version,
                    })
                }
            },
        };
        // At most a quarter of the library is averaged in: beyond that the
        // expanded query drifts toward the library's mean (a library of 9
        // shapes in classes of 3 gets 2 neighbours).
        let expansion = if method.needs_vocabulary() {
            self.ranking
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
        let r_max = match (method.needs_vocabulary(), index.max_neighbourhood_scale()) {
            (true, Some(r_max)) if k > 0 => Some(r_max),
            _ => None,
        };
        let r_k = index.neighbourhood_k().unwrap_or(0);
        // One scan of the query serves the first pool of the direct list,
        // the expansion's neighbours and r_q (its k nearest over the whole
        // library, its own row left out), as far as its length allows.
        let pool = crate::ranking::first_pool(want, index.len(), r_max.is_some());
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
        let hits = crate::ranking::merged_top(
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
                Ok::<_, LibraryError>(lists)
            },
            |id| index.neighbourhood_scale(id),
        )?;
        let hits: Vec<heatseek_index::Hit> = hits
            .into_iter()
            .enumerate()
            .map(|(i, (id, distance))| heatseek_index::Hit {
                id,
                distance,
                rank: i + 1,
            })
            .collect();
        let mut matches = Vec::with_capacity(hits.len());
        for h in hits {
            if Some(h.id) == exclude {
                continue;
            }
            if matches.len() == k {
                break;
            }
            matches.push(Match {
                id: h.id,
                name: s
                    .shapes
                    .get(&h.id)
                    .map_or_else(String::new, |e| e.name.to_string()),
                distance: h.distance,
                rank: matches.len() + 1,
            });
        }
        Ok(SearchResult {
            matches,
            method,
            vocabulary: version,
        })
    }

    /// Shapes similar to stored shape `id` (itself excluded).
    pub fn similar(
        &self,
        id: ShapeId,
        method: Method,
        k: usize,
        collection: Option<&str>,
    ) -> Result<SearchResult, LibraryError> {
        // The stored vector and the scan under one read lock, so that a
        // vocabulary switch cannot come between them.
        let s = self.read();
        if !s.shapes.contains_key(&id) {
            return Err(LibraryError::ShapeNotFound(id));
        }
        let Some(index) = s.index(method) else {
            return Err(LibraryError::NoVocabulary(method.name()));
        };
        let vector = index
            .get(id)
            .ok_or(LibraryError::ShapeNotFound(id))?
            .to_vec();
        self.rank(&s, method, &vector, k, collection, Some(id))
    }
}
