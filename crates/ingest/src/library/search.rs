//! Searching: query vectors, ranking a snapshot, similar-by-id.

use heatseek_descriptor::Vocabulary;
use heatseek_index::Filter;
use heatseek_store::{Encoding, ShapeId};

use super::snapshot::Snapshot;
use super::types::{LibraryError, Match, Method, QueryVectors, SearchResult};
use super::Library;
use crate::pipeline::Processed;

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
            extrinsic: processed.extrinsic.as_ref().map(|d| d.values.clone()),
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
        if method == Method::Fused {
            // The bag side under the current vocabulary, if there is one.
            let encoding = match (&s.vocabulary, &query.encoding, query.vocabulary) {
                (None, _, _) => None,
                (Some(v), Some(e), Some(qv)) if qv == v.version => Some(e.clone()),
                (Some(v), _, _) => Some(reencode_query(&v.vocabulary, v.ssbof_time)?),
            };
            let bag = encoding.map(|e| self.ranked(&e.ssbof));
            return self.rank_fused(
                &s,
                bag.as_deref(),
                query.extrinsic.as_deref(),
                k,
                collection,
                exclude,
            );
        }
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
            Method::Extrinsic => query.extrinsic.clone().ok_or(LibraryError::NoExtrinsic)?,
            Method::Fused => unreachable!("ranked above"),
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
        let ranking = super::RankingInfo::of(s, method, &self.ranking);
        let Some(index) = s.index(method) else {
            return Err(LibraryError::NoVocabulary(method.name()));
        };
        let Some(filter) = filter_of(s, collection) else {
            return Ok(SearchResult {
                matches: Vec::new(),
                method,
                vocabulary: version,
                ranking,
            });
        };
        let hits = crate::ranking::rank(
            index,
            vector,
            k,
            filter,
            exclude,
            method.needs_vocabulary(),
            &self.ranking,
        )?;
        Ok(SearchResult {
            matches: matches_of(s, hits, k, exclude),
            method,
            vocabulary: version,
            ranking,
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
        if method == Method::Fused {
            let bag = s
                .ssbof
                .as_ref()
                .and_then(|i| i.get(id))
                .map(<[f32]>::to_vec);
            let form = s.extrinsic.get(id).map(<[f32]>::to_vec);
            return self.rank_fused(&s, bag.as_deref(), form.as_deref(), k, collection, Some(id));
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

/// The index filter of a search within `collection` (`None`: a collection
/// no shape is in, so nothing can match).
pub(super) fn filter_of(s: &Snapshot, collection: Option<&str>) -> Option<Filter> {
    match collection {
        None => Some(Filter::All),
        Some(c) => s.collections.get(c).map(|&t| Filter::Tag(t)),
    }
}

/// The answer's matches: `hits` (id, distance) ascending, `exclude` (the
/// query itself) left out, at most `k`, named and ranked from 1.
pub(super) fn matches_of(
    s: &Snapshot,
    hits: impl IntoIterator<Item = (ShapeId, f32)>,
    k: usize,
    exclude: Option<ShapeId>,
) -> Vec<Match> {
    hits.into_iter()
        .filter(|(id, _)| Some(*id) != exclude)
        .take(k)
        .enumerate()
        .map(|(i, (id, distance))| Match {
            id,
            name: s
                .shapes
                .get(&id)
                .map_or_else(String::new, |e| e.name.to_string()),
            distance,
            rank: i + 1,
        })
        .collect()
}
