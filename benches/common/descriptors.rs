//! Synthetic seed-length descriptors and databases for the matcher benches (`vpr_matcher`,
//! `vpr_scan_fraction`): xorshift values in [−3, 3), like patch-normalised z-scores, so the
//! u8 quantiser sees a realistic code range.

#![allow(dead_code)]

use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::database::Database;

/// One 5,590-value descriptor, a pure function of `seed`.
pub fn descriptor(seed: u64) -> Vec<f32> {
    let mut s = seed | 1;
    (0..SEED_DESCRIPTOR_LEN)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s % 6000) as f32 / 1000.0 - 3.0
        })
        .collect()
}

/// A database of `n` descriptors (seeds 0..n).
pub fn database(n: usize) -> Database {
    let mut db = Database::new(SEED_DESCRIPTOR_LEN);
    db.reserve(n);
    for i in 0..n {
        let _ = db.push(&descriptor(i as u64));
    }
    db
}
