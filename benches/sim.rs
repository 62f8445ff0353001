//! Simulator speed: simulated seconds per second for the full 346 × 260 array at high
//! brightness, 1 m/s, jAER default biases, one thread. Criterion reports the time per 200 ms of
//! camera time; simulated-s per s = 0.2 / that time. The 2 ms step is the simulator's default
//! ([`SimConfig::step_us`]); the 1 ms step is kept for comparison. Each name ends in the pixel
//! pass's kernel (the best the CPU has: `avx512` or `avx2`, see `fastslow::sim::lanes`); the
//! `_avx2` row runs the AVX2 pass with the scalar event path, the `_portable` row the `wide`
//! pass (SSE2 in a default build), both on the same CPU.
//!
//! Every timed chunk ends before the route's end ([`Simulator::route_end_us`]): a chunk that
//! would pass it starts over on a fresh simulator, untimed, so no sample times a camera that has
//! stopped.
//!
//! Group `sim` measures wall-clock time; group `sim_cpu` measures the CPU time of the simulating
//! thread (`CLOCK_THREAD_CPUTIME_ID`), i.e. the cost on one core, which stays meaningful when
//! other processes share the machine's cores (wall time then also counts time the thread waits
//! for a core).
//!
//! `cargo bench --bench sim`

use std::cell::RefCell;
use std::sync::Arc;
use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use fastslow::sim::traversal::SpeedProfile;
use fastslow::sim::{Brightness, SimConfig, Simulator};
use fastslow::simd::Isa;

#[path = "common/isa.rs"]
mod isa;

const CHUNK_US: u64 = 200_000;

/// CPU time of the calling thread, ns.
fn thread_cpu_ns() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
}

/// Criterion measurement: CPU time of the benchmarking thread, ns.
struct ThreadCpuTime;

/// Formats nanoseconds like criterion's wall-clock measurement.
static WALL: WallTime = WallTime;

impl Measurement for ThreadCpuTime {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        thread_cpu_ns()
    }
    fn end(&self, start: f64) -> f64 {
        thread_cpu_ns() - start
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

fn run<M: Measurement>(c: &mut Criterion<M>, group_name: &str) {
    let base = SimConfig {
        brightness: Brightness::High,
        speed_mps: 1.0,
        speed_profile: SpeedProfile::Constant,
        start_m: 5.0,
        ..SimConfig::default()
    };
    let world = Simulator::build_world(&base).unwrap();
    let mut group = c.benchmark_group(group_name);
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    // Elements = simulated µs, so criterion's throughput is simulated µs per second.
    group.throughput(Throughput::Elements(CHUNK_US));
    // With FASTSLOW_ISA set, only its (capped) choice runs, under the first two names.
    let best = Isa::detect();
    let mut rows = vec![
        ("high_1mps_step2ms", 2000u32, best),
        ("high_1mps_step1ms", 1000, best),
    ];
    if !isa::chosen() {
        rows.push(("high_1mps_step2ms_avx2", 2000, Isa::Avx2));
        rows.push(("high_1mps_step2ms_portable", 2000, Isa::Portable));
    }
    for (name, step_us, kernel) in rows {
        let cfg = SimConfig {
            step_us,
            ..base.clone()
        };
        let fresh = || {
            let mut sim = Simulator::with_world(cfg.clone(), Arc::clone(&world)).unwrap();
            sim.set_isa(kernel);
            sim
        };
        let mut sim = fresh();
        // The camera must move for the whole of every sample: a chunk that would pass the
        // route's end starts over on a fresh simulator instead (outside the timed part), since
        // past the end the camera stands still and simulates faster.
        let end_us = sim.route_end_us();
        assert!(
            end_us >= 2 * CHUNK_US,
            "route too short for one warm-up and one timed chunk"
        );
        let name = format!("{name}/{}", kernel.name());
        let mut events = Vec::with_capacity(1 << 20);
        // Warm up past the start so every sample simulates a moving, settled camera.
        sim.run_until(CHUNK_US, &mut events);
        let state = RefCell::new((sim, CHUNK_US, events));
        group.bench_function(&name, |b| {
            b.iter_batched(
                || {
                    let (sim, until, events) = &mut *state.borrow_mut();
                    if *until + CHUNK_US > end_us {
                        *sim = fresh();
                        events.clear();
                        sim.run_until(CHUNK_US, events);
                        *until = CHUNK_US;
                    }
                },
                |()| {
                    let (sim, until, events) = &mut *state.borrow_mut();
                    events.clear();
                    *until += CHUNK_US;
                    sim.run_until(*until, events);
                    assert!(*until <= sim.route_end_us());
                    events.len()
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

fn wall(c: &mut Criterion) {
    run(c, "sim");
}

fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    run(c, "sim_cpu");
}

// No plots: criterion's plotters backend panics when the machine has no fonts.
criterion_group! {
    name = wall_benches;
    config = Criterion::default().without_plots();
    targets = wall
}
criterion_group! {
    name = cpu_benches;
    config = Criterion::default().without_plots().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_main!(wall_benches, cpu_benches);
