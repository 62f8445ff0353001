//! Simulator speed: simulated seconds per wall-clock second for the full 346 × 260 array at high
//! brightness, 1 m/s, jAER default biases, one thread. Criterion reports the time per 200 ms of
//! camera time; simulated-s per wall-s = 0.2 / that time. The 2 ms step is the simulator's
//! default ([`SimConfig::step_us`]); the 1 ms step is kept for comparison.
//!
//! `cargo bench --bench sim`

use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fastslow::sim::traversal::SpeedProfile;
use fastslow::sim::{Brightness, SimConfig, Simulator};

const CHUNK_US: u64 = 200_000;

fn bench(c: &mut Criterion) {
    let base = SimConfig {
        brightness: Brightness::High,
        speed_mps: 1.0,
        speed_profile: SpeedProfile::Constant,
        start_m: 5.0,
        ..SimConfig::default()
    };
    let world = Simulator::build_world(&base).unwrap();
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    // Elements = simulated µs, so criterion's throughput is simulated µs per wall second.
    group.throughput(Throughput::Elements(CHUNK_US));
    for (name, step_us) in [("high_1mps_step1ms", 1000u32), ("high_1mps_step2ms", 2000)] {
        let cfg = SimConfig {
            step_us,
            ..base.clone()
        };
        let mut sim = Simulator::with_world(cfg, Arc::clone(&world)).unwrap();
        let mut events = Vec::with_capacity(1 << 20);
        // Warm up past the start so every sample simulates a moving, settled camera.
        sim.run_until(CHUNK_US, &mut events);
        let mut until = CHUNK_US;
        group.bench_function(name, |b| {
            b.iter(|| {
                events.clear();
                until += CHUNK_US;
                sim.run_until(until, &mut events);
                events.len()
            })
        });
    }
    group.finish();
}

// No plots: criterion's plotters backend panics when the machine has no fonts.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
