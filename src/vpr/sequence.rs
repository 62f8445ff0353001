//! SeqSLAM-style sequence matching (an extension beyond the paper): the score of (reference r,
//! query q) is the mean distance along the diagonal ending there, (r − l, q − l) for
//! l = 0..length, assuming the query traverses at the reference's speed (velocity 1).

use crate::vpr::matcher::DistanceMatrix;

/// Diagonal-averaged distances over `length` consecutive frames (causal: only past queries, so
/// usable online). Near the start, where fewer than `length` steps exist, the available ones
/// are averaged. `length` 0 or 1 returns the input.
pub fn sequence_distances(d: &DistanceMatrix, length: usize) -> DistanceMatrix {
    let (nr, nq) = (d.n_ref(), d.n_query());
    let len = length.max(1);
    let mut values = vec![0.0; nr * nq];
    for r in 0..nr {
        for q in 0..nq {
            let steps = len.min(r + 1).min(q + 1);
            let sum: f64 = (0..steps).map(|l| d.get(r - l, q - l)).sum();
            values[r * nq + q] = sum / steps as f64;
        }
    }
    DistanceMatrix::new(nr, nq, values).unwrap_or_else(|| d.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_mean_hand_computed() {
        // 3 × 3; the diagonal holds the true matches.
        let d =
            DistanceMatrix::new(3, 3, vec![1.0, 5.0, 5.0, 5.0, 4.0, 5.0, 0.0, 5.0, 1.0]).unwrap();
        let s = sequence_distances(&d, 2);
        assert_eq!(s.get(0, 0), 1.0);
        assert_eq!(s.get(1, 1), 2.5); // (4 + 1) / 2
        assert_eq!(s.get(2, 2), 2.5); // (1 + 4) / 2
        assert_eq!(s.get(2, 0), 0.0); // only one step available
        assert_eq!(s.get(2, 1), 5.0); // (d[2,1] + d[1,0]) / 2 = (5 + 5) / 2
        assert_eq!(s.get(0, 2), 5.0);
        assert_eq!(s.top1(1).map(|t| t.0), Some(1));
        assert_eq!(sequence_distances(&d, 1), d);
    }
}
