//! One reference set against one query set: the paper's metrics (reference steps 7–8) and the
//! matcher extensions (sequence matching, f32 and u8-quantised matching).

use crate::vpr::SEED_DESCRIPTOR_LEN;
use crate::vpr::database::{Database, Quantizer};
use crate::vpr::matcher::{DistanceMatrix, Matcher, distance_matrix_f64, top1_of};
use crate::vpr::metrics::{
    GroundTruth, PrCurve, chance_recall_at_1, normalised_recall, pr_curve, recall_at_n,
};
use crate::vpr::sequence::sequence_distances;

use super::EvalError;
use super::traversal::Places;

/// The N of Recall@N the reference reports.
pub const RECALL_NS: [usize; 6] = [1, 5, 10, 20, 50, 100];

/// Scores of one (reference, query) pair.
#[derive(Debug, Clone, PartialEq)]
pub struct PairScore {
    /// References matched against.
    pub n_ref: usize,
    /// Queries.
    pub n_query: usize,
    /// Recall@N for each N of [`RECALL_NS`] (f64 seed descriptors, the paper's metric).
    pub recall: [f64; 6],
    /// The precision–recall curve of the top-1 matches.
    pub pr: PrCurve,
    /// Recall at 99 % precision (`None` when never reached).
    pub recall_at_99p: Option<f64>,
    /// Recall@1 with SeqSLAM-style sequence matching (extension).
    pub sequence_recall_1: f64,
    /// Recall@1 of the f32 matcher.
    pub f32_recall_1: f64,
    /// Recall@1 of the u8-quantised matcher.
    pub u8_recall_1: f64,
    /// Chance level of Recall@1 on this pair's ground truth: the expected Recall@1 of a
    /// uniformly random reference per query ([`chance_recall_at_1`]).
    pub chance_at_1: f64,
}

impl PairScore {
    /// Recall@1, the paper's table entry.
    pub fn recall_1(&self) -> f64 {
        self.recall[0]
    }

    /// Recall@1 normalised to the chance level, (R − chance) / (1 − chance); NaN when the
    /// chance level is 1.
    pub fn normalised_recall_1(&self) -> f64 {
        normalised_recall(self.recall_1(), self.chance_at_1)
    }
}

/// Matches `query` against `reference` with ground-truth tolerance `tolerance_m` (strict).
pub fn score_pair(
    reference: &Places,
    query: &Places,
    tolerance_m: f64,
    sequence_length: usize,
) -> Result<PairScore, EvalError> {
    let d = distance_matrix_f64(
        &reference.descriptors,
        &query.descriptors,
        SEED_DESCRIPTOR_LEN,
    )?;
    let gt = GroundTruth {
        references_m: &reference.positions_m,
        queries_m: &query.positions_m,
        tolerance_m,
    };
    let metrics = |e: crate::vpr::metrics::MetricsError| EvalError::Config(e.to_string());
    let recall_v = recall_at_n(&d, &gt, &RECALL_NS).map_err(metrics)?;
    let mut recall = [0.0; 6];
    recall.copy_from_slice(&recall_v);
    let pr = pr_curve(&d, &gt).map_err(metrics)?;
    let chance_at_1 = chance_recall_at_1(&gt).map_err(metrics)?;
    let recall_at_99p = pr.recall_at_precision(0.99);
    let seq = sequence_distances(&d, sequence_length);
    let sequence_recall_1 = recall_at_1(&seq, &gt);
    let (f32_recall_1, u8_recall_1) = single_precision_recalls(reference, query, &gt)?;
    Ok(PairScore {
        n_ref: d.n_ref(),
        n_query: d.n_query(),
        recall,
        pr,
        recall_at_99p,
        sequence_recall_1,
        f32_recall_1,
        u8_recall_1,
        chance_at_1,
    })
}

fn recall_at_1(d: &DistanceMatrix, gt: &GroundTruth<'_>) -> f64 {
    let hits = (0..d.n_query())
        .filter(|&q| d.top1(q).is_some_and(|(r, _)| gt.is_match(r, q)))
        .count();
    hits as f64 / d.n_query().max(1) as f64
}

/// Recall@1 of the live matcher's f32 database and of its u8-quantised copy.
fn single_precision_recalls(
    reference: &Places,
    query: &Places,
    gt: &GroundTruth<'_>,
) -> Result<(f64, f64), EvalError> {
    let mut db = Database::new(SEED_DESCRIPTOR_LEN);
    db.reserve(reference.len());
    for r in reference.descriptors.chunks_exact(SEED_DESCRIPTOR_LEN) {
        db.push_f64(r)
            .map_err(|e| EvalError::Config(e.to_string()))?;
    }
    let qdb = db.quantize(Quantizer::default());
    let mut matcher = Matcher::new();
    let mut scores = vec![0.0f32; db.len()];
    let mut q32 = vec![0.0f32; SEED_DESCRIPTOR_LEN];
    let (mut f32_hits, mut u8_hits) = (0usize, 0usize);
    for (qi, q) in query
        .descriptors
        .chunks_exact(SEED_DESCRIPTOR_LEN)
        .enumerate()
    {
        for (d, &s) in q32.iter_mut().zip(q) {
            *d = s as f32;
        }
        matcher.distances(&db, &q32, &mut scores)?;
        f32_hits += usize::from(top1_of(&scores).is_some_and(|m| gt.is_match(m.reference, qi)));
        matcher.distances_quantized(&qdb, &q32, &mut scores)?;
        u8_hits += usize::from(top1_of(&scores).is_some_and(|m| gt.is_match(m.reference, qi)));
    }
    let n = query.len().max(1) as f64;
    Ok((f32_hits as f64 / n, u8_hits as f64 / n))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Places whose descriptors encode their position: the distance between two places grows
    /// with their separation (0.05 per metre), so the ranking is known exactly.
    fn places(n: usize, shift_m: f64) -> Places {
        let mut p = Places::default();
        for i in 0..n {
            let x = i as f64 * 2.0 + shift_m;
            p.positions_m.push([x, 0.0]);
            p.frame_start_us.push(i as u64 * 66_000);
            p.descriptors
                .extend((0..SEED_DESCRIPTOR_LEN).map(|k| (k % 97) as f64 * 0.001 + 0.05 * x));
        }
        p
    }

    #[test]
    fn identical_sets_match_perfectly_and_shifted_ground_truth_fails() {
        let r = places(30, 0.0);
        let s = score_pair(&r, &r, 5.0, 3).unwrap();
        assert_eq!(s.recall_1(), 1.0);
        assert_eq!(s.f32_recall_1, 1.0);
        assert_eq!(s.u8_recall_1, 1.0);
        assert_eq!(s.sequence_recall_1, 1.0);
        assert_eq!(s.recall_at_99p, Some(1.0));
        // Places 2 m apart, 5 m tolerance (strict): 5 references (±4 m) match an inner query,
        // 4 the second and second-last, 3 the first and last: (26·5 + 2·4 + 2·3) / 30².
        assert!((s.chance_at_1 - 144.0 / 900.0).abs() < 1e-12);
        assert_eq!(s.normalised_recall_1(), 1.0);
        // Same appearance, but the query claims to be 20 m further on: every top-1 is wrong.
        let mut q = r.clone();
        for p in &mut q.positions_m {
            p[0] += 20.0;
        }
        let s = score_pair(&r, &q, 5.0, 3).unwrap();
        assert_eq!(s.recall_1(), 0.0);
        assert_eq!(s.f32_recall_1, 0.0);
        // Within the top 5 the true neighbours 20 m back are still not found (10 places away),
        // but the top 20 reach them.
        assert_eq!(s.recall[1], 0.0);
        assert!(s.recall[3] > 0.5, "{:?}", s.recall);
    }
}
