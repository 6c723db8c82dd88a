//! Scores of ranked lists: average precision, nearest neighbour, first and
//! second tier, discounted cumulative gain (the SHREC and Princeton Shape
//! Benchmark measures, Shilane et al. 2004).

/// The scores of one query.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct QueryScores {
    /// Relevant items in the database (the query itself excluded).
    pub relevant: usize,
    pub average_precision: f64,
    /// 1 when the nearest item is relevant.
    pub nearest_neighbour: f64,
    /// Relevant items among the first C (C = `relevant`), divided by C.
    pub first_tier: f64,
    /// Relevant items among the first 2C, divided by C.
    pub second_tier: f64,
    /// Discounted cumulative gain (Shilane et al. 2004): Σ G_i / log₂ i over
    /// the ranks i ≥ 2 plus G_1, divided by its value for a perfect list.
    pub dcg: f64,
    /// 1-based rank of the first relevant item.
    pub first_relevant_rank: usize,
}

/// Means over the queries that have at least one relevant item.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct RankingScores {
    pub queries: usize,
    pub map: f64,
    pub nearest_neighbour: f64,
    pub first_tier: f64,
    pub second_tier: f64,
    pub dcg: f64,
}

/// Scores a ranked list. Input: the relevance of each database item in rank
/// order, nearest first (the query itself already left out). `None` when
/// nothing is relevant.
pub fn query_scores(ranked_relevance: &[bool]) -> Option<QueryScores> {
    let c = ranked_relevance.iter().filter(|&&r| r).count();
    if c == 0 {
        return None;
    }
    let mut found = 0usize;
    let mut ap = 0.0;
    let mut first = 0;
    let gain = |rank: usize| {
        if rank == 0 {
            1.0
        } else {
            1.0 / ((rank + 1) as f64).log2()
        }
    };
    let mut dcg = 0.0;
    for (rank, &r) in ranked_relevance.iter().enumerate() {
        if r {
            found += 1;
            dcg += gain(rank);
            ap += found as f64 / (rank + 1) as f64;
            if first == 0 {
                first = rank + 1;
            }
        }
    }
    let within =
        |n: usize| ranked_relevance.iter().take(n).filter(|&&r| r).count() as f64 / c as f64;
    Some(QueryScores {
        relevant: c,
        average_precision: ap / c as f64,
        nearest_neighbour: if ranked_relevance[0] { 1.0 } else { 0.0 },
        first_tier: within(c),
        second_tier: within(2 * c),
        dcg: dcg / (0..c).map(gain).sum::<f64>(),
        first_relevant_rank: first,
    })
}

/// Means of [`query_scores`] over many ranked lists.
pub fn ranking_scores<'a>(lists: impl IntoIterator<Item = &'a [bool]>) -> RankingScores {
    let mut s = RankingScores::default();
    for q in lists.into_iter().filter_map(query_scores) {
        s.queries += 1;
        s.map += q.average_precision;
        s.nearest_neighbour += q.nearest_neighbour;
        s.first_tier += q.first_tier;
        s.second_tier += q.second_tier;
        s.dcg += q.dcg;
    }
    if s.queries > 0 {
        let n = s.queries as f64;
        s.map /= n;
        s.nearest_neighbour /= n;
        s.first_tier /= n;
        s.second_tier /= n;
        s.dcg /= n;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_and_known_rankings() {
        let perfect = [true, true, false, false];
        let q = query_scores(&perfect).unwrap();
        assert_eq!(
            (
                q.average_precision,
                q.nearest_neighbour,
                q.first_tier,
                q.second_tier
            ),
            (1.0, 1.0, 1.0, 1.0)
        );
        // Relevant at ranks 2 and 4: AP = (1/2 + 2/4) / 2 = 0.5; FT = 1/2;
        // ST (first 4) = 1.
        let q = query_scores(&[false, true, false, true, false]).unwrap();
        assert!((q.average_precision - 0.5).abs() < 1e-12);
        assert_eq!(q.nearest_neighbour, 0.0);
        assert_eq!(q.first_tier, 0.5);
        assert_eq!(q.second_tier, 1.0);
        assert_eq!(q.first_relevant_rank, 2);
        // DCG = (1/log₂2 + 1/log₂4) / (1 + 1/log₂2) = 1.5 / 2.
        assert!((q.dcg - 0.75).abs() < 1e-12);
        assert_eq!(query_scores(&perfect).unwrap().dcg, 1.0);
        assert!(query_scores(&[false, false]).is_none());
        let all = ranking_scores([
            &perfect[..],
            &[false, true, false, true, false][..],
            &[false][..],
        ]);
        assert_eq!(all.queries, 2);
        assert!((all.map - 0.75).abs() < 1e-12);
        assert_eq!(all.nearest_neighbour, 0.5);
    }
}
