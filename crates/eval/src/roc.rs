//! The ROC curve of a distance threshold over all (query, database) pairs.

/// Distances of relevant (positive) and irrelevant (negative) pairs, sorted.
#[derive(Debug, Clone, Default)]
pub struct Roc {
    positives: Vec<f64>,
    negatives: Vec<f64>,
}

/// One operating point: at threshold `threshold` (match when d ≤ threshold),
/// the false positive and false negative rates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RocPoint {
    pub threshold: f64,
    pub fpr: f64,
    pub fnr: f64,
}

impl Roc {
    /// Inputs: distances of the positive pairs and of the negative pairs (any
    /// order; NaN counts as infinitely far).
    pub fn new(mut positives: Vec<f64>, mut negatives: Vec<f64>) -> Roc {
        for d in positives.iter_mut().chain(negatives.iter_mut()) {
            if d.is_nan() {
                *d = f64::INFINITY;
            }
        }
        positives.sort_by(f64::total_cmp);
        negatives.sort_by(f64::total_cmp);
        Roc {
            positives,
            negatives,
        }
    }

    pub fn positives(&self) -> usize {
        self.positives.len()
    }

    pub fn negatives(&self) -> usize {
        self.negatives.len()
    }

    /// The curve at every distinct distance, from "nothing matches"
    /// (FPR 0, FNR 1) to "everything matches" (FPR 1, FNR 0). Pairs at the
    /// same distance switch together, so ties never favour either class.
    pub fn points(&self) -> Vec<RocPoint> {
        let (np, nn) = (
            self.positives.len().max(1) as f64,
            self.negatives.len().max(1) as f64,
        );
        let mut out = vec![RocPoint {
            threshold: f64::NEG_INFINITY,
            fpr: 0.0,
            fnr: if self.positives.is_empty() { 0.0 } else { 1.0 },
        }];
        let (mut i, mut j) = (0, 0);
        while i < self.positives.len() || j < self.negatives.len() {
            let t = match (self.positives.get(i), self.negatives.get(j)) {
                (Some(&p), Some(&n)) => p.min(n),
                (Some(&p), None) => p,
                (None, Some(&n)) => n,
                (None, None) => break,
            };
            while i < self.positives.len() && self.positives[i] <= t {
                i += 1;
            }
            while j < self.negatives.len() && self.negatives[j] <= t {
                j += 1;
            }
            out.push(RocPoint {
                threshold: t,
                fpr: j as f64 / nn,
                fnr: 1.0 - i as f64 / np,
            });
        }
        out
    }

    /// Equal error rate: where FPR = FNR, linearly interpolated between the
    /// two operating points that bracket the crossing.
    pub fn eer(&self) -> f64 {
        let pts = self.points();
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (da, db) = (a.fnr - a.fpr, b.fnr - b.fpr);
            if da >= 0.0 && db <= 0.0 {
                if da == db {
                    return a.fpr;
                }
                // Along the segment from a to b, FNR − FPR goes from da to db.
                let s = da / (da - db);
                return a.fpr + s * (b.fpr - a.fpr);
            }
        }
        // FNR − FPR never changes sign: one of the classes is empty.
        0.0
    }

    /// The smallest FPR among operating points whose FNR is at most `fnr`
    /// (the paper's FPR at FNR = 1% and 0.1%).
    pub fn fpr_at_fnr(&self, fnr: f64) -> f64 {
        self.points()
            .iter()
            .filter(|p| p.fnr <= fnr + 1e-12)
            .map(|p| p.fpr)
            .fold(1.0, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_separation_has_zero_error() {
        let roc = Roc::new(vec![0.1, 0.2, 0.3], vec![0.5, 0.9, 2.0, 3.0]);
        assert_eq!(roc.eer(), 0.0);
        assert_eq!(roc.fpr_at_fnr(0.01), 0.0);
        assert_eq!(roc.fpr_at_fnr(0.0), 0.0);
    }

    #[test]
    fn complete_inversion_has_full_error() {
        let roc = Roc::new(vec![5.0, 6.0], vec![1.0, 2.0]);
        assert!((roc.eer() - 1.0).abs() < 1e-12);
        assert_eq!(roc.fpr_at_fnr(0.0), 1.0);
    }

    #[test]
    fn a_known_curve_gives_its_known_eer() {
        // Positives 1,2,3,4; negatives 2.5,5,6,7. Thresholds and rates:
        //   t=1: FNR 3/4, FPR 0;  t=2: FNR 1/2, FPR 0;  t=2.5: FNR 1/2, FPR 1/4;
        //   t=3: FNR 1/4, FPR 1/4 -> FNR = FPR = 0.25 exactly.
        let roc = Roc::new(vec![4.0, 1.0, 3.0, 2.0], vec![7.0, 2.5, 5.0, 6.0]);
        assert!((roc.eer() - 0.25).abs() < 1e-12, "{}", roc.eer());
        // FNR ≤ 0: all positives in, at t = 4, where FPR = 1/4.
        assert!((roc.fpr_at_fnr(0.0) - 0.25).abs() < 1e-12);
        // FNR ≤ 1/2 is first reached at t = 2 with FPR 0.
        assert_eq!(roc.fpr_at_fnr(0.5), 0.0);
    }

    #[test]
    fn crossing_between_points_is_interpolated_and_ties_switch_together() {
        // One positive and one negative at the same distance: the curve jumps
        // from (FPR 0, FNR 1) to (1, 0); they cross at 0.5.
        let roc = Roc::new(vec![1.0], vec![1.0]);
        assert!((roc.eer() - 0.5).abs() < 1e-12);
        assert_eq!(roc.points().len(), 2);
    }
}
