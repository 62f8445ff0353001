//! Place-recognition metrics as the reference computes them (§3 step 8): Recall@N, the
//! precision–recall curve over its thresholds, and recall at 99 % precision — without its
//! crashes (no threshold reaching the precision; d_max == d_min).
//!
//! Section numbers (§) are those of the VPR reference, `docs/reference/vpr-pipeline.md`.

use crate::vpr::matcher::DistanceMatrix;

/// The N of the reference's Recall@N table.
pub const RECALL_NS: [usize; 6] = [1, 5, 10, 20, 50, 100];

/// Inputs that do not fit together.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetricsError {
    /// Position lists do not match the matrix.
    #[error(
        "distance matrix is {n_ref} × {n_query} but {ref_positions} reference and {query_positions} query positions were given"
    )]
    Shape {
        /// Matrix rows.
        n_ref: usize,
        /// Matrix columns.
        n_query: usize,
        /// Reference positions given.
        ref_positions: usize,
        /// Query positions given.
        query_positions: usize,
    },
    /// There is no query or no reference to evaluate.
    #[error("nothing to evaluate: {n_ref} references, {n_query} queries")]
    Empty {
        /// References.
        n_ref: usize,
        /// Queries.
        n_query: usize,
    },
}

/// Robot positions (x, y) in metres of references and queries, and the match tolerance.
#[derive(Debug, Clone, Copy)]
pub struct GroundTruth<'a> {
    /// Position of every reference, metres.
    pub references_m: &'a [[f64; 2]],
    /// Position of every query, metres.
    pub queries_m: &'a [[f64; 2]],
    /// A reference matches a query when closer than this (strict `<`), metres; 5 m in the
    /// reference.
    pub tolerance_m: f64,
}

impl GroundTruth<'_> {
    /// True when reference `r` is a true match of query `q`.
    pub fn is_match(&self, r: usize, q: usize) -> bool {
        match (self.references_m.get(r), self.queries_m.get(q)) {
            (Some(a), Some(b)) => (a[0] - b[0]).hypot(a[1] - b[1]) < self.tolerance_m,
            _ => false,
        }
    }

    fn check(&self, d: &DistanceMatrix) -> Result<(), MetricsError> {
        if d.n_ref() != self.references_m.len() || d.n_query() != self.queries_m.len() {
            return Err(MetricsError::Shape {
                n_ref: d.n_ref(),
                n_query: d.n_query(),
                ref_positions: self.references_m.len(),
                query_positions: self.queries_m.len(),
            });
        }
        if d.n_ref() == 0 || d.n_query() == 0 {
            return Err(MetricsError::Empty {
                n_ref: d.n_ref(),
                n_query: d.n_query(),
            });
        }
        Ok(())
    }
}

/// Recall@N for each N in `ns`: the fraction of **all** queries (those without any true match
/// included) with a true match among their N closest references (ascending distance, earlier
/// index first on ties).
pub fn recall_at_n(
    d: &DistanceMatrix,
    gt: &GroundTruth<'_>,
    ns: &[usize],
) -> Result<Vec<f64>, MetricsError> {
    gt.check(d)?;
    let mut hits = vec![0usize; ns.len()];
    for q in 0..d.n_query() {
        // Rank of the best true match = references strictly before it in the sorted order.
        let best = (0..d.n_ref())
            .filter(|&r| gt.is_match(r, q))
            .min_by(|&a, &b| d.get(a, q).total_cmp(&d.get(b, q)).then(a.cmp(&b)));
        let Some(best) = best else { continue };
        let bd = d.get(best, q);
        let rank = (0..d.n_ref())
            .filter(|&r| d.get(r, q).total_cmp(&bd).then(r.cmp(&best)).is_lt())
            .count();
        for (h, &n) in hits.iter_mut().zip(ns) {
            *h += usize::from(rank < n);
        }
    }
    Ok(hits
        .iter()
        .map(|&h| h as f64 / d.n_query() as f64)
        .collect())
}

/// The chance level of Recall@1: the expected Recall@1 of a matcher that picks one reference
/// uniformly at random for every query, on the same ground truth. For each query it is the
/// fraction of references within the tolerance (strict `<`, as [`GroundTruth::is_match`]),
/// averaged over **all** queries (those without a true match count 0), as [`recall_at_n`]
/// counts them. Exact and deterministic (no draws); in [0, 1].
pub fn chance_recall_at_1(gt: &GroundTruth<'_>) -> Result<f64, MetricsError> {
    let (n_ref, n_query) = (gt.references_m.len(), gt.queries_m.len());
    if n_ref == 0 || n_query == 0 {
        return Err(MetricsError::Empty { n_ref, n_query });
    }
    let total: f64 = (0..n_query)
        .map(|q| (0..n_ref).filter(|&r| gt.is_match(r, q)).count() as f64 / n_ref as f64)
        .sum();
    Ok(total / n_query as f64)
}

/// Recall@1 normalised to its chance level: (R − chance) / (1 − chance), 0 at chance and 1 at
/// perfect recall (negative below chance); NaN when the chance level is 1 (every reference
/// matches every query, so recall carries no information).
pub fn normalised_recall(recall: f64, chance: f64) -> f64 {
    if chance >= 1.0 {
        f64::NAN
    } else {
        (recall - chance) / (1.0 - chance)
    }
}

/// The reference's thresholds: numpy `arange(d_min, d_max + 0.1, (d_max − d_min)/99)`, i.e.
/// t_k = d_min + k·step for k < ⌈(d_max + 0.1 − d_min)/step⌉. When d_max ≤ d_min (zero step,
/// where numpy fails) the single threshold d_min is returned.
pub fn reference_thresholds(d_min: f64, d_max: f64) -> Vec<f64> {
    let step = (d_max - d_min) / 99.0;
    if step.is_nan() || step <= 0.0 || !step.is_finite() {
        return vec![d_min];
    }
    let n = ((d_max + 0.1 - d_min) / step).ceil() as usize;
    (0..n).map(|k| d_min + k as f64 * step).collect()
}

/// Precision and recall of the top-1 match at each threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct PrCurve {
    /// Distance thresholds, ascending.
    pub thresholds: Vec<f64>,
    /// TP / (TP + FP) at each threshold; NaN when nothing is predicted (0/0, as numpy).
    pub precision: Vec<f64>,
    /// TP / (TP + FN) at each threshold.
    pub recall: Vec<f64>,
}

impl PrCurve {
    /// Recall at the largest threshold index whose precision is ≥ `min_precision`, or `None`
    /// when no threshold reaches it (where the reference crashes).
    pub fn recall_at_precision(&self, min_precision: f64) -> Option<f64> {
        self.precision
            .iter()
            .zip(&self.recall)
            .rev()
            .find(|(p, _)| **p >= min_precision)
            .map(|(_, r)| *r)
    }
}

/// The reference's PR curve: for each query, its top-1 reference and distance d_q; at
/// threshold t a query is FN if d_q > t, else TP if the top-1 reference is a true match, else FP.
pub fn pr_curve(d: &DistanceMatrix, gt: &GroundTruth<'_>) -> Result<PrCurve, MetricsError> {
    gt.check(d)?;
    let top: Vec<(f64, bool)> = (0..d.n_query())
        .filter_map(|q| d.top1(q).map(|(r, dq)| (dq, gt.is_match(r, q))))
        .collect();
    let d_min = top.iter().map(|t| t.0).fold(f64::INFINITY, f64::min);
    let d_max = top.iter().map(|t| t.0).fold(f64::NEG_INFINITY, f64::max);
    let thresholds = reference_thresholds(d_min, d_max);
    let (mut precision, mut recall) = (Vec::new(), Vec::new());
    for &t in &thresholds {
        let (mut tp, mut fp, mut fneg) = (0usize, 0usize, 0usize);
        for &(dq, ok) in &top {
            if dq > t {
                fneg += 1;
            } else if ok {
                tp += 1;
            } else {
                fp += 1;
            }
        }
        precision.push(tp as f64 / (tp + fp) as f64);
        recall.push(tp as f64 / (tp + fneg) as f64);
    }
    Ok(PrCurve {
        thresholds,
        precision,
        recall,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 3 references at x = 0, 10, 20 m; 4 queries at x = 1, 11, 21, 100 (the last has no match).
    fn setup() -> (DistanceMatrix, Vec<[f64; 2]>, Vec<[f64; 2]>) {
        // rows = references, columns = queries.
        let d = DistanceMatrix::new(
            3,
            4,
            vec![
                0.1, 0.5, 0.9, 0.3, //
                0.2, 0.4, 0.1, 0.6, //
                0.3, 0.6, 0.2, 0.2,
            ],
        )
        .unwrap();
        (
            d,
            vec![[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]],
            vec![[1.0, 0.0], [11.0, 0.0], [21.0, 0.0], [100.0, 0.0]],
        )
    }

    #[test]
    fn recall_at_n_hand_computed() {
        let (d, r, q) = setup();
        let gt = GroundTruth {
            references_m: &r,
            queries_m: &q,
            tolerance_m: 5.0,
        };
        // q0: best is r0 (rank 0). q1: r1 at 0.4 is best overall (rank 0). q2: r2 at 0.2, r1 0.1
        // is before it (rank 1). q3: no match. ⇒ R@1 = 2/4, R@2 = 3/4.
        assert_eq!(
            recall_at_n(&d, &gt, &[1, 2, 100]).unwrap(),
            vec![0.5, 0.75, 0.75]
        );
        // Strict tolerance: at exactly 1 m nothing matches.
        let gt = GroundTruth {
            tolerance_m: 1.0,
            ..gt
        };
        assert_eq!(recall_at_n(&d, &gt, &[100]).unwrap(), vec![0.0]);
    }

    #[test]
    fn recall_at_n_ties_go_to_the_earlier_reference() {
        // References at x = 0, 10, 20, 30 m; queries at 20, 10, 20 m (5 m tolerance: the true
        // match of q0 and q2 is r2, of q1 r1). Every true match ties with another reference:
        // q0: r0, r1, r2 at 0.2 (two earlier ones first ⇒ rank 2);
        // q1: r1 and r3 at 0.1 (r1 earlier ⇒ rank 0);
        // q2: r2 and r3 at 0.3 (r2 earlier ⇒ rank 0).
        // ⇒ R@1 = R@2 = 2/3, R@3 = 1. Later-wins would give 1/3, 1, 1; a true match that
        // always won its ties 1, 1, 1; one that always lost them 0, 0, 2/3.
        let d = DistanceMatrix::new(
            4,
            3,
            vec![
                0.2, 0.5, 0.4, //
                0.2, 0.1, 0.6, //
                0.2, 0.3, 0.3, //
                0.9, 0.1, 0.3,
            ],
        )
        .unwrap();
        let r = [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0]];
        let q = [[20.0, 0.0], [10.0, 0.0], [20.0, 0.0]];
        let gt = GroundTruth {
            references_m: &r,
            queries_m: &q,
            tolerance_m: 5.0,
        };
        assert_eq!(
            recall_at_n(&d, &gt, &[1, 2, 3]).unwrap(),
            vec![2.0 / 3.0, 2.0 / 3.0, 1.0]
        );
        // The matrix's top-1 breaks ties the same way, so R@1 counts exactly the queries whose
        // top-1 is a true match.
        let top1: Vec<usize> = (0..3).map(|q| d.top1(q).unwrap().0).collect();
        assert_eq!(top1, [0, 1, 2]);
    }

    #[test]
    fn chance_level_hand_computed() {
        let (_, r, q) = setup();
        let gt = GroundTruth {
            references_m: &r,
            queries_m: &q,
            tolerance_m: 5.0,
        };
        // Each of q0..q2 has one of the three references within 5 m; q3 has none:
        // (1/3 + 1/3 + 1/3 + 0) / 4.
        assert_eq!(chance_recall_at_1(&gt).unwrap(), 0.25);
        // 12 m: q0 (x = 1) has r0, r1 (9 m) → 2/3; q1 (11) all three (11, 1, 9 m) → 1;
        // q2 (21) r1 (11 m), r2 → 2/3; q3 none: (2/3 + 1 + 2/3 + 0) / 4 = 7/12.
        let wide = GroundTruth {
            tolerance_m: 12.0,
            ..gt
        };
        assert!((chance_recall_at_1(&wide).unwrap() - 7.0 / 12.0).abs() < 1e-15);
        // Strict: q1 is exactly 11 m from r0, so 11 m leaves it r1 and r2 only.
        let edge = GroundTruth {
            tolerance_m: 11.0,
            ..gt
        };
        let expected = (2.0 / 3.0 + 2.0 / 3.0 + 1.0 / 3.0 + 0.0) / 4.0;
        assert!((chance_recall_at_1(&edge).unwrap() - expected).abs() < 1e-15);
        let none = GroundTruth {
            queries_m: &[],
            ..gt
        };
        assert!(matches!(
            chance_recall_at_1(&none),
            Err(MetricsError::Empty { .. })
        ));
        assert_eq!(normalised_recall(0.25, 0.25), 0.0);
        assert_eq!(normalised_recall(1.0, 0.25), 1.0);
        assert_eq!(normalised_recall(0.625, 0.25), 0.5);
        assert!(normalised_recall(1.0, 1.0).is_nan());
    }

    #[test]
    fn thresholds_follow_numpy_arange() {
        let t = reference_thresholds(0.0, 0.99);
        // step 0.01, stop 1.09 ⇒ ⌈109⌉ values.
        assert_eq!(t.len(), 109);
        assert_eq!(t[0], 0.0);
        assert!((t[99] - 0.99).abs() < 1e-12);
        let t = reference_thresholds(1.0, 100.0); // step 1 > 0.1 ⇒ 100 values up to d_max
        assert_eq!(t.len(), 100);
        assert_eq!(reference_thresholds(0.5, 0.5), vec![0.5]);
    }

    #[test]
    fn pr_curve_and_recall_at_precision() {
        let (d, r, q) = setup();
        let gt = GroundTruth {
            references_m: &r,
            queries_m: &q,
            tolerance_m: 5.0,
        };
        let pr = pr_curve(&d, &gt).unwrap();
        // top-1: q0 r0 0.1 ok; q1 r1 0.4 ok; q2 r1 0.1 wrong; q3 r2 0.2 wrong.
        assert_eq!(
            pr.thresholds.len(),
            ((0.4f64 + 0.1 - 0.1) / (0.3 / 99.0)).ceil() as usize
        );
        assert!(pr.precision[0].to_bits() == 0.5f64.to_bits()); // t = 0.1: TP q0, FP q2
        assert_eq!(pr.recall[0], 1.0 / 3.0);
        assert_eq!(*pr.precision.last().unwrap(), 0.5);
        assert_eq!(*pr.recall.last().unwrap(), 1.0);
        assert_eq!(
            pr.recall_at_precision(0.99),
            None,
            "never reached: no crash"
        );
        assert_eq!(pr.recall_at_precision(0.5), Some(1.0));
    }

    #[test]
    fn pr_curve_with_equal_distances_and_perfect_matches() {
        let d = DistanceMatrix::new(2, 2, vec![0.3, 0.9, 0.9, 0.3]).unwrap();
        let pos = [[0.0, 0.0], [50.0, 0.0]];
        let gt = GroundTruth {
            references_m: &pos,
            queries_m: &pos,
            tolerance_m: 5.0,
        };
        let pr = pr_curve(&d, &gt).unwrap();
        assert_eq!(pr.thresholds, vec![0.3]);
        assert_eq!(pr.recall_at_precision(0.99), Some(1.0));
        let bad = GroundTruth {
            references_m: &pos[..1],
            ..gt
        };
        assert!(matches!(
            pr_curve(&d, &bad),
            Err(MetricsError::Shape { .. })
        ));
    }
}
