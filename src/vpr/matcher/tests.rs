use super::*;
use crate::vpr::database::Quantizer;

struct Rng(u64);
impl Rng {
    fn f32(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % 4000) as f32 / 1000.0 - 2.0
    }
    fn vec(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.f32()).collect()
    }
}

fn naive(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from((x - y).abs()))
        .sum::<f64>()
        / a.len() as f64
}

fn db_of(rng: &mut Rng, n: usize, dim: usize) -> (Database, Vec<Vec<f32>>) {
    let rows: Vec<Vec<f32>> = (0..n).map(|_| rng.vec(dim)).collect();
    let mut db = Database::new(dim);
    for r in &rows {
        db.push(r).unwrap();
    }
    (db, rows)
}

#[test]
fn single_and_batched_distances_match_naive_on_every_kernel() {
    let mut rng = Rng(9);
    let dim = 1100; // crosses chunk boundaries, not a multiple of 64
    let (db, rows) = db_of(&mut rng, 11, dim);
    let queries: Vec<Vec<f32>> = (0..11).map(|_| rng.vec(dim)).collect();
    for k in Isa::ALL {
        let mut m = Matcher::with_isa(k);
        for nq in [1, 3, 8, 11] {
            let qs: Vec<&[f32]> = queries[..nq].iter().map(|q| &q[..]).collect();
            let mut batch = vec![0.0; nq * db.len()];
            m.distances_batch(&db, &qs, &mut batch).unwrap();
            for (qi, q) in qs.iter().enumerate() {
                let mut single = vec![0.0; db.len()];
                m.distances(&db, q, &mut single).unwrap();
                for (r, row) in rows.iter().enumerate() {
                    let want = naive(row, q);
                    assert!((f64::from(single[r]) - want).abs() < 1e-5, "{k:?}");
                    assert!(
                        (f64::from(batch[qi * db.len() + r]) - want).abs() < 1e-5,
                        "{k:?} nq={nq}"
                    );
                }
            }
        }
    }
}

/// The batched f32 pass takes Σref + Σquery − 2 Σmin, whose rounding scales with the sums, not
/// the distance: on raw-valued rows (0–255, like the seed descriptor's border) and on a query
/// equal to a reference it must still agree with the direct distance.
#[test]
fn batched_min_sum_distances_stay_accurate_on_large_values_and_exact_matches() {
    let mut rng = Rng(12);
    let dim = 5590;
    let rows: Vec<Vec<f32>> = (0..9)
        .map(|_| {
            (0..dim)
                .map(|_| (rng.f32() * 63.75 + 127.5).round())
                .collect()
        })
        .collect();
    let mut db = Database::new(dim);
    for r in &rows {
        db.push(r).unwrap();
    }
    let queries = [
        rows[4].clone(),
        rng.vec(dim),
        rows[0].iter().map(|v| v + 0.5).collect(),
    ];
    let qs: Vec<&[f32]> = queries.iter().map(|q| &q[..]).collect();
    for k in Isa::ALL {
        let mut m = Matcher::with_isa(k);
        let mut batch = vec![0.0; qs.len() * db.len()];
        m.distances_batch(&db, &qs, &mut batch).unwrap();
        for (qi, q) in qs.iter().enumerate() {
            for (r, row) in rows.iter().enumerate() {
                let (got, want) = (f64::from(batch[qi * db.len() + r]), naive(row, q));
                assert!(
                    (got - want).abs() <= 1e-5 * want.max(1.0),
                    "{k:?} q{qi} r{r}"
                );
            }
        }
        assert!(batch[4] >= 0.0 && batch[4] < 1e-5, "{k:?}: {}", batch[4]);
        assert_eq!(top1_of(&batch[..db.len()]).map(|m| m.reference), Some(4));
        assert!((f64::from(batch[2 * db.len()]) - 0.5).abs() < 1e-5, "{k:?}");
    }
}

#[test]
fn quantized_distances_are_exact_on_grid_values_and_batch_agrees() {
    // Values on the 1/16 grid quantise exactly, so the u8 distance equals the f32 one.
    let dim = 300;
    let mut db = Database::new(dim);
    let mut s = 5u64;
    let mut grid = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 33) % 161) as f32 / 16.0 - 5.0
    };
    let rows: Vec<Vec<f32>> = (0..9).map(|_| (0..dim).map(|_| grid()).collect()).collect();
    for r in &rows {
        db.push(r).unwrap();
    }
    let qdb = db.quantize(Quantizer::default());
    let queries: Vec<Vec<f32>> = (0..6).map(|_| (0..dim).map(|_| grid()).collect()).collect();
    let qs: Vec<&[f32]> = queries.iter().map(|q| &q[..]).collect();
    for k in Isa::ALL {
        let mut m = Matcher::with_isa(k);
        let mut batch = vec![0.0; qs.len() * qdb.len()];
        m.distances_batch_quantized(&qdb, &qs, &mut batch).unwrap();
        for (qi, q) in qs.iter().enumerate() {
            let mut single = vec![0.0; qdb.len()];
            m.distances_quantized(&qdb, q, &mut single).unwrap();
            for (r, row) in rows.iter().enumerate() {
                let want = naive(row, q);
                assert!((f64::from(single[r]) - want).abs() < 1e-5, "{k:?}");
                assert_eq!(single[r], batch[qi * qdb.len() + r]);
            }
        }
    }
}

#[test]
fn batched_quantized_distances_equal_single_across_chunks_and_odd_blocks() {
    // 8,300 values cross the u8 pass's 8 KiB chunk; 7 references leave an odd row in the last
    // block (the two-row kernel's single-row path); 9 queries make a second, partial batch.
    let mut rng = Rng(21);
    let dim = 8300;
    let (db, _) = db_of(&mut rng, 7, dim);
    let qdb = db.quantize(Quantizer::default());
    let queries: Vec<Vec<f32>> = (0..9).map(|_| rng.vec(dim)).collect();
    let qs: Vec<&[f32]> = queries.iter().map(|q| &q[..]).collect();
    for k in Isa::ALL {
        let mut m = Matcher::with_isa(k);
        let mut batch = vec![0.0; qs.len() * qdb.len()];
        m.distances_batch_quantized(&qdb, &qs, &mut batch).unwrap();
        for (qi, q) in qs.iter().enumerate() {
            let mut single = vec![0.0; qdb.len()];
            m.distances_quantized(&qdb, q, &mut single).unwrap();
            assert_eq!(
                single,
                batch[qi * qdb.len()..(qi + 1) * qdb.len()],
                "{k:?} q{qi}"
            );
        }
    }
}

#[test]
fn top1_and_top_k_order_and_ties() {
    let d = [3.0, 1.0, 2.0, 1.0, f32::NAN, 0.5];
    assert_eq!(
        top1_of(&d),
        Some(Match {
            reference: 5,
            distance: 0.5
        })
    );
    let mut out = Vec::new();
    top_k_of(&d, 3, &mut out);
    assert_eq!(
        out.iter().map(|m| m.reference).collect::<Vec<_>>(),
        vec![5, 1, 3]
    );
    top_k_of(&d, 10, &mut out);
    assert_eq!(
        out.iter().map(|m| m.reference).collect::<Vec<_>>(),
        vec![5, 1, 3, 2, 0, 4]
    );
    top_k_of(&d, 0, &mut out);
    assert!(out.is_empty());
    assert_eq!(top1_of(&[]), None);

    let mut rng = Rng(3);
    let (db, rows) = db_of(&mut rng, 20, 64);
    let mut m = Matcher::new();
    assert_eq!(m.top1(&db, &rows[7]).unwrap().map(|m| m.reference), Some(7));
    m.top_k(&db, &rows[7], 4, &mut out).unwrap();
    assert_eq!(
        out[0],
        Match {
            reference: 7,
            distance: 0.0
        }
    );
    assert_eq!(out.len(), 4);
    assert!(out.windows(2).all(|w| w[0].distance <= w[1].distance));
}

#[test]
fn wrong_sizes_are_errors() {
    let mut rng = Rng(4);
    let (db, _) = db_of(&mut rng, 3, 10);
    let mut m = Matcher::with_isa(Isa::Portable);
    let mut out = vec![0.0; 3];
    assert_eq!(
        m.distances(&db, &[0.0; 9], &mut out),
        Err(MatchError::QueryLength {
            query: 0,
            got: 9,
            expected: 10
        })
    );
    assert_eq!(
        m.distances(&db, &[0.0; 10], &mut out[..2]),
        Err(MatchError::ShortOutput { got: 2, needed: 3 })
    );
    let q = [0.0f32; 10];
    assert!(
        m.distances_batch(&db, &[&q, &q[..5]], &mut [0.0; 6])
            .is_err()
    );
}

#[test]
fn f64_distance_matrix_matches_naive_and_layout() {
    let dim = 5590;
    let mut rng = Rng(8);
    let refs: Vec<f64> = (0..17 * dim).map(|_| f64::from(rng.f32())).collect();
    let queries: Vec<f64> = (0..3 * dim).map(|_| f64::from(rng.f32())).collect();
    for k in Isa::ALL {
        let d = Matcher::with_isa(k)
            .distance_matrix_f64(&refs, &queries, dim)
            .unwrap();
        assert_eq!((d.n_ref(), d.n_query()), (17, 3));
        for r in 0..17 {
            for q in 0..3 {
                let a = &refs[r * dim..(r + 1) * dim];
                let b = &queries[q * dim..(q + 1) * dim];
                let want = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>() / dim as f64;
                assert!((d.get(r, q) - want).abs() < 1e-12);
            }
        }
    }
    assert!(distance_matrix_f64(&refs[1..], &queries, dim).is_err());
    let m = DistanceMatrix::from_query_major(2, 2, &[1.0, 2.0, 3.0, 0.5]).unwrap();
    assert_eq!((m.get(1, 0), m.get(0, 1)), (2.0, 3.0));
    assert_eq!(m.top1(1), Some((1, 0.5)));
}

#[test]
fn distance_matrix_over_the_entry_limit_is_an_error() {
    // 2^14 × 2^14 one-value descriptors: 2^28 entries, twice the limit, from 256 KiB of input.
    let refs = vec![0.0f64; 1 << 14];
    let e = distance_matrix_f64(&refs, &refs, 1).unwrap_err();
    assert_eq!(
        e.to_string(),
        "16384 references × 16384 queries exceed the distance-matrix limit of 134217728 entries"
    );
}

#[test]
fn into_values_hands_over_the_row_major_matrix() {
    let refs = [0.0, 1.0, 2.0, 4.0];
    let queries = [1.0, 1.0, 0.0, 0.0, 3.0, 3.0];
    let d = distance_matrix_f64(&refs, &queries, 2).unwrap();
    let copy = d.values().to_vec();
    assert_eq!((d.n_ref(), d.n_query()), (2, 3));
    assert_eq!(d.get(1, 2), 1.0);
    let values = d.into_values();
    assert_eq!(values, copy);
    assert_eq!(values, [0.5, 0.5, 2.5, 2.0, 3.0, 1.0]);
}
