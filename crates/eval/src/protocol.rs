//! The evaluation protocol of the paper's Section 4 on a labelled library.
//!
//! `labels.tsv`: file, class, transformation, instance (and optionally
//! strength). A class with one member (a negative) is never relevant to
//! anything; the other shapes are positives. For each transformation T the
//! queries are the positives with transformation T; "All" queries every
//! positive against every other shape. A pair is relevant when both shapes
//! have the same class. The database of a transformation's row is
//! [`Protocol`]'s:
//!
//! - [`Protocol::Paper`] (Sec. 5 of the paper, SHREC'10's robustness
//!   protocol): every shape *not* under T, that is the other
//!   transformations' shapes, the null shapes and the negatives. A query
//!   never meets its own class under the same transformation at another
//!   strength, which would be an easy match that no user's library holds.
//! - [`Protocol::Library`] (heatseek's first rounds): every other shape.

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use crate::{query_scores, Roc, RocPoint};

/// One labelled file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Label {
    pub file: String,
    pub class: String,
    pub transformation: String,
    pub instance: String,
    /// 0 when the labels have no strength column.
    pub strength: u32,
}

/// Parses `labels.tsv` (tab-separated; a first line starting with `file` is
/// a header; `#` lines and blank lines are skipped).
pub fn read_labels(text: &str) -> Result<Vec<Label>, String> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim_end_matches('\r');
        if line.trim().is_empty() || line.starts_with('#') || (i == 0 && line.starts_with("file")) {
            continue;
        }
        let cols: Vec<&str> = line.split('\t').collect();
        if cols.len() < 3 {
            return Err(format!(
                "labels line {}: expected file, class, transformation[, instance[, strength]], got {} columns",
                i + 1,
                cols.len()
            ));
        }
        let strength = match cols.get(4) {
            Some(s) if !s.trim().is_empty() => s
                .trim()
                .parse()
                .map_err(|_| format!("labels line {}: strength `{s}` is not a number", i + 1))?,
            _ => 0,
        };
        out.push(Label {
            file: cols[0].to_string(),
            class: cols[1].to_string(),
            transformation: cols[2].to_string(),
            instance: cols.get(3).unwrap_or(&"").to_string(),
            strength,
        });
    }
    if out.is_empty() {
        return Err("the labels hold no file".into());
    }
    Ok(out)
}

/// The figures of one row of a table like the paper's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    pub transformation: String,
    pub queries: usize,
    /// Equal error rate.
    pub eer: f64,
    /// False positive rate at a false negative rate of 1% and of 0.1%.
    pub fpr_at_fnr_1: f64,
    pub fpr_at_fnr_01: f64,
    pub map: f64,
    pub nearest_neighbour: f64,
    pub first_tier: f64,
    pub second_tier: f64,
    /// The ROC curve (FPR against FNR), thinned for plotting.
    #[serde(skip)]
    pub roc: Vec<RocPoint>,
}

/// Per-query figures (the debugging CSV).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QueryRow {
    pub query: usize,
    pub transformation: String,
    pub relevant: usize,
    pub first_relevant_rank: usize,
    pub average_precision: f64,
    /// The nearest database item.
    pub nearest: usize,
    pub nearest_distance: f64,
}

/// Which shapes a transformation row's queries are ranked against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// The paper's: all shapes but those under the row's transformation.
    #[default]
    Paper,
    /// Every other shape (the whole library).
    Library,
}

impl std::str::FromStr for Protocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Protocol, String> {
        match s {
            "paper" => Ok(Protocol::Paper),
            "library" => Ok(Protocol::Library),
            other => Err(format!(
                "unknown protocol `{other}` (expected paper or library)"
            )),
        }
    }
}

/// The order rows are listed in (the paper's, then others alphabetically).
fn order(t: &str) -> usize {
    [
        "null",
        "isometry",
        "topology",
        "isometry+topology",
        "triangulation",
        "partiality",
        "noise",
        "scale",
    ]
    .iter()
    .position(|&x| x == t)
    .unwrap_or(100)
}

/// Evaluates rankings by the paper's protocol ([`evaluate_with`]).
pub fn evaluate(labels: &[Label], rankings: &[Vec<(usize, f64)>]) -> (Vec<Row>, Vec<QueryRow>) {
    evaluate_with(labels, rankings, Protocol::Paper)
}

/// Evaluates rankings. `rankings[q]`: the database items for query `q` as
/// (label index, distance), nearest first, `q` itself left out; every
/// labelled shape that is a positive must have one (others may be empty).
/// A transformation's row ranks its queries against `protocol`'s database
/// (the ranking restricted to it, order kept). Returns one row per
/// transformation of the positives, then "All", and the per-query rows (of
/// "All"). The `null` row (the untransformed shapes as queries, against
/// every transformed shape and the negatives) is the baseline that the
/// other rows are read against: a transformation costs what its row loses
/// to it.
pub fn evaluate_with(
    labels: &[Label],
    rankings: &[Vec<(usize, f64)>],
    protocol: Protocol,
) -> (Vec<Row>, Vec<QueryRow>) {
    let mut size: HashMap<&str, usize> = HashMap::new();
    for l in labels {
        *size.entry(&l.class).or_default() += 1;
    }
    let positive = |i: usize| size[labels[i].class.as_str()] >= 2;
    let mut by_t: BTreeMap<(usize, String), Vec<usize>> = BTreeMap::new();
    for (i, l) in labels.iter().enumerate() {
        if positive(i) {
            by_t.entry((order(&l.transformation), l.transformation.clone()))
                .or_default()
                .push(i);
        }
    }
    let all: Vec<usize> = (0..labels.len()).filter(|&i| positive(i)).collect();
    let mut groups: Vec<(String, Vec<usize>)> =
        by_t.into_iter().map(|((_, t), q)| (t, q)).collect();
    groups.push(("All".into(), all.clone()));

    let mut per_query = Vec::new();
    for &q in &all {
        let ranked: Vec<bool> = rankings[q]
            .iter()
            .map(|&(j, _)| labels[j].class == labels[q].class)
            .collect();
        if let (Some(s), Some(&(nearest, d))) = (query_scores(&ranked), rankings[q].first()) {
            per_query.push(QueryRow {
                query: q,
                transformation: labels[q].transformation.clone(),
                relevant: s.relevant,
                first_relevant_rank: s.first_relevant_rank,
                average_precision: s.average_precision,
                nearest,
                nearest_distance: d,
            });
        }
    }
    let rows = groups
        .into_iter()
        .map(|(t, queries)| {
            let (mut pos, mut neg) = (Vec::new(), Vec::new());
            let mut lists = Vec::new();
            // The paper's database for T: no positive under T (negatives
            // stay, whatever their label says).
            let excluded = |j: usize| {
                protocol == Protocol::Paper
                    && t != "All"
                    && positive(j)
                    && labels[j].transformation == t
            };
            for &q in &queries {
                let mut rel = Vec::with_capacity(rankings[q].len());
                for &(j, d) in rankings[q].iter().filter(|&&(j, _)| !excluded(j)) {
                    let r = labels[j].class == labels[q].class;
                    if r {
                        pos.push(d);
                    } else {
                        neg.push(d);
                    }
                    rel.push(r);
                }
                lists.push(rel);
            }
            let scores = crate::ranking_scores(lists.iter().map(Vec::as_slice));
            let roc = Roc::new(pos, neg);
            let thinned = thin(&roc.points());
            Row {
                transformation: t,
                queries: queries.len(),
                eer: roc.eer(),
                fpr_at_fnr_1: roc.fpr_at_fnr(0.01),
                fpr_at_fnr_01: roc.fpr_at_fnr(0.001),
                map: scores.map,
                nearest_neighbour: scores.nearest_neighbour,
                first_tier: scores.first_tier,
                second_tier: scores.second_tier,
                roc: thinned,
            }
        })
        .collect();
    (rows, per_query)
}

/// Thins a ROC curve for plotting on a log FPR axis: a point is kept when
/// log10 FPR or the TPR moved enough since the last one kept (the ends are
/// always kept), so the low-FPR region keeps its detail.
fn thin(points: &[RocPoint]) -> Vec<RocPoint> {
    let mut out: Vec<RocPoint> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        let keep = match out.last() {
            None => true,
            Some(q) => {
                i + 1 == points.len()
                    || (p.fpr.max(1e-9).log10() - q.fpr.max(1e-9).log10()).abs() > 0.002
                    || (p.fnr - q.fnr).abs() > 0.001
            }
        };
        if keep {
            out.push(*p);
        }
    }
    out
}

/// A Markdown table of rows, rates in percent as in the paper.
pub fn markdown_table(method: &str, rows: &[Row]) -> String {
    let mut s = format!(
        "| {method} | queries | EER | FPR @ FNR = 1% | FPR @ FNR = 0.1% | mAP | NN | 1st tier | 2nd tier |\n|---|---|---|---|---|---|---|---|---|\n"
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {:.2}% | {:.2}% | {:.2}% | {:.3} | {:.3} | {:.3} | {:.3} |\n",
            r.transformation,
            r.queries,
            100.0 * r.eer,
            100.0 * r.fpr_at_fnr_1,
            100.0 * r.fpr_at_fnr_01,
            r.map,
            r.nearest_neighbour,
            r.first_tier,
            r.second_tier
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(rows: &[(&str, &str)]) -> Vec<Label> {
        rows.iter()
            .enumerate()
            .map(|(i, (class, t))| Label {
                file: format!("f{i}.off"),
                class: class.to_string(),
                transformation: t.to_string(),
                instance: String::new(),
                strength: 0,
            })
            .collect()
    }

    /// Rankings from a distance function, the query left out.
    fn rank(n: usize, d: impl Fn(usize, usize) -> f64) -> Vec<Vec<(usize, f64)>> {
        (0..n)
            .map(|q| {
                let mut r: Vec<(usize, f64)> =
                    (0..n).filter(|&j| j != q).map(|j| (j, d(q, j))).collect();
                r.sort_by(|a, b| a.1.total_cmp(&b.1));
                r
            })
            .collect()
    }

    #[test]
    fn perfect_separation_scores_perfectly_and_rows_follow_the_papers_order() {
        let l = labels(&[
            ("cat", "null"),
            ("cat", "noise"),
            ("cat", "isometry"),
            ("dog", "null"),
            ("dog", "isometry"),
            ("neg_knot", "null"),
        ]);
        // Same class: distance 1; different: 10 + index sum (distinct).
        let r = rank(6, |a, b| {
            if l[a].class == l[b].class {
                1.0
            } else {
                10.0 + (a + b) as f64
            }
        });
        let (rows, per_query) = evaluate(&l, &r);
        let names: Vec<&str> = rows.iter().map(|r| r.transformation.as_str()).collect();
        assert_eq!(names, ["null", "isometry", "noise", "All"]);
        let all = rows.last().unwrap();
        assert_eq!(all.queries, 5, "the negative is not a query");
        assert_eq!(all.eer, 0.0);
        assert_eq!(all.fpr_at_fnr_1, 0.0);
        assert_eq!(all.map, 1.0);
        assert_eq!(all.nearest_neighbour, 1.0);
        assert_eq!(rows[0].queries, 2, "the two null shapes");
        assert_eq!(rows[1].queries, 2);
        assert_eq!(per_query.len(), 5);
        assert!(per_query.iter().all(|q| q.first_relevant_rank == 1));
    }

    #[test]
    fn a_known_mix_up_gives_its_known_rates() {
        // Two classes of two; the pair (0, 2) of different classes is as close
        // as the relevant pairs are far.
        let l = labels(&[("a", "null"), ("a", "x"), ("b", "null"), ("b", "x")]);
        let d = |p: usize, q: usize| -> f64 {
            match (p.min(q), p.max(q)) {
                (0, 1) | (2, 3) => 2.0,
                (0, 2) => 1.0,
                _ => 3.0,
            }
        };
        let (rows, _) = evaluate(&l, &rank(4, d));
        let all = rows.iter().find(|r| r.transformation == "All").unwrap();
        // 12 ordered pairs: 4 positives at 2; 8 negatives, (0,2) and (2,0)
        // at 1, six at 3. At threshold 1: FPR 2/8, FNR 1; at 2: FPR 2/8,
        // FNR 0: the curve crosses FPR = FNR at 1/4.
        assert!((all.eer - 0.25).abs() < 1e-12, "{}", all.eer);
        assert!((all.fpr_at_fnr_1 - 0.25).abs() < 1e-12);
        // Queries 0 and 2 find the wrong shape first: AP 1/2; 1 and 3: AP 1.
        assert!((all.map - 0.75).abs() < 1e-12);
        assert!((all.nearest_neighbour - 0.5).abs() < 1e-12);
    }

    #[test]
    fn the_papers_protocol_leaves_the_rows_transformation_out_of_its_database() {
        // cat under noise at two strengths, each the other's nearest; cat's
        // null shape farther from them than dog's null shape is.
        let l = labels(&[
            ("cat", "noise"),
            ("cat", "noise"),
            ("cat", "null"),
            ("dog", "noise"),
            ("dog", "null"),
        ]);
        let d = |a: usize, b: usize| -> f64 {
            match (a.min(b), a.max(b)) {
                (0, 1) => 1.0, // the same shape at another strength: easy
                (0, 4) | (1, 4) => 2.0,
                (0, 2) | (1, 2) => 3.0,
                (3, 4) => 3.0,
                _ => 10.0,
            }
        };
        let r = rank(5, d);
        let noise = |p: Protocol| {
            evaluate_with(&l, &r, p)
                .0
                .into_iter()
                .find(|r| r.transformation == "noise")
                .unwrap()
        };
        // Whole library: the cat queries find each other first, the dog its
        // null shape: all nearest neighbours right.
        let library = noise(Protocol::Library);
        assert_eq!(library.queries, 3);
        assert_eq!(library.nearest_neighbour, 1.0);
        // The paper's: the noise shapes are out of the database, and dog's
        // null shape is nearer than cat's to the cat queries.
        let paper = noise(Protocol::Paper);
        assert_eq!(paper.queries, 3);
        assert!(
            (paper.nearest_neighbour - 1.0 / 3.0).abs() < 1e-12,
            "{}",
            paper.nearest_neighbour
        );
        assert!(paper.eer > library.eer);
        // The null row: each class's untransformed shape against the
        // transformed ones (and no other null shape). Cat's finds its noise
        // shapes first, dog's finds cat's noise shapes first.
        let null = evaluate_with(&l, &r, Protocol::Paper)
            .0
            .into_iter()
            .find(|r| r.transformation == "null")
            .unwrap();
        assert_eq!(null.queries, 2);
        assert!((null.nearest_neighbour - 0.5).abs() < 1e-12);
        // "All" is the same under both.
        let all = |p: Protocol| evaluate_with(&l, &r, p).0.pop().unwrap();
        assert_eq!(all(Protocol::Paper), all(Protocol::Library));
        assert_eq!("paper".parse::<Protocol>().unwrap(), Protocol::Paper);
        assert!("shrec".parse::<Protocol>().is_err());
    }

    #[test]
    fn labels_parse_with_or_without_header_and_strength() {
        let l = read_labels("file\tclass\ttransformation\tinstance\tstrength\na.off\tcat\tnoise\tcat0\t3\nb.off\tcat\tnull\n").unwrap();
        assert_eq!(l.len(), 2);
        assert_eq!(l[0].strength, 3);
        assert_eq!(l[1].instance, "");
        assert!(read_labels("a.off\tcat\n").is_err());
        assert!(read_labels("file\tclass\ttransformation\n").is_err());
    }
}
