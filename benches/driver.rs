//! The driver's consumer path: transfer completion → decoded batch in the consumer.
//!
//! Two measurements, both of the consumer's CPU time per event:
//!
//! - `ring_decode/*`: transfers of a synthetic 12 M events/s stream (random rows, the
//!   emulated camera's encoding, 8 KiB transfers) are pre-encoded; each iteration delivers a
//!   ring's worth through the USB side of the buffer ring (untimed: that is the USB thread's
//!   copy), then times what the consumer does — pop, decode into a reused vector, recycle.
//! - `emulated_camera/12Mevs`: the whole path through the emulated DAVIS346 and the [`Driver`],
//!   as-fast-as-possible pacing; the consumer thread's CPU time (CLOCK_THREAD_CPUTIME_ID) is
//!   measured while it receives and decodes, so waiting on the emulator is not counted but the
//!   polling it costs is.
//!
//! After criterion, a summary prints events/s per consumer core and the implied fraction of one
//! core at the DAVIS346's 12 M events/s. Run: `cargo bench --bench driver`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group};
use fastslow::davis346::emulated::{
    EmulatorConfig, Pacing, SyntheticConfig, SyntheticSource, emulate,
};
use fastslow::davis346::usb::{Driver, DriverOptions, StartSleeps, bulk_channel};
use fastslow::davis346::wire::{Decoder, Encoder, Sideband};
use fastslow::source::EventSource;

const RATE_HZ: u64 = 12_000_000;
const TRANSFER_BYTES: usize = 8192;
const RING: usize = 64;

/// Consumer CPU time of this thread.
fn thread_cpu() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer given.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// 100 ms of the synthetic 12 M events/s stream, encoded and cut into transfers.
fn pre_encoded() -> (Vec<Vec<u8>>, usize) {
    let mut src = SyntheticSource::new(SyntheticConfig {
        rate_hz: RATE_HZ,
        ..Default::default()
    });
    let mut events = Vec::new();
    src.produce(100_000, &mut events);
    let mut bytes = Vec::new();
    Encoder::default()
        .encode_events(&events, &mut bytes)
        .expect("synthetic events encode");
    let transfers = bytes.chunks(TRANSFER_BYTES).map(<[u8]>::to_vec).collect();
    (transfers, events.len())
}

/// Consumer time (CPU = wall here, single thread) for one pass over `transfers`.
fn ring_pass(transfers: &[Vec<u8>]) -> (Duration, usize) {
    let (mut tx, mut rx) = bulk_channel(RING, TRANSFER_BYTES);
    let mut decoder = Decoder::default();
    let mut events = Vec::with_capacity(TRANSFER_BYTES / 2);
    let mut side = Sideband::default();
    let (mut spent, mut total) = (Duration::ZERO, 0);
    for block in transfers.chunks(RING) {
        for t in block {
            tx.send(t);
        }
        let start = thread_cpu();
        for _ in block {
            if let Ok(Some(buf)) = rx.recv(Duration::ZERO) {
                events.clear();
                total += decoder.decode(buf.bytes(), &mut events, &mut side);
                black_box(&events);
                rx.recycle(buf);
            }
        }
        spent += thread_cpu() - start;
    }
    (spent, total)
}

/// Consumer CPU time to receive `want` events through the emulated camera and the driver.
fn emulated_pass(want: usize) -> (Duration, usize) {
    let source = SyntheticSource::new(SyntheticConfig {
        rate_hz: RATE_HZ,
        ..Default::default()
    });
    let config = EmulatorConfig {
        pacing: Pacing::AsFastAsPossible,
        ..Default::default()
    };
    let (transport, _) = emulate(config, Box::new(source));
    let options = DriverOptions {
        sleeps: StartSleeps::NONE,
        ..Default::default()
    };
    let mut driver = Driver::open(transport, options).expect("emulated camera opens");
    driver.send_default_config().expect("default config");
    driver.start().expect("start");
    let mut events = Vec::with_capacity(TRANSFER_BYTES / 2);
    let mut side = Sideband::default();
    let mut total = 0;
    let start = thread_cpu();
    while total < want {
        events.clear();
        match driver.next_events(Duration::from_secs(5), &mut events, &mut side) {
            Ok(Some(n)) => total += n,
            _ => break,
        }
        black_box(&events);
    }
    let spent = thread_cpu() - start;
    let _ = driver.stop();
    (spent, total)
}

fn benches(c: &mut Criterion) {
    let (transfers, n_events) = pre_encoded();
    let mut g = c.benchmark_group("ring_decode");
    g.throughput(Throughput::Elements(n_events as u64));
    g.bench_function("12Mevs_8KiB", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| ring_pass(&transfers).0).sum())
    });
    g.finish();

    let mut g = c.benchmark_group("emulated_camera");
    let want = 1_000_000;
    g.sample_size(10);
    g.throughput(Throughput::Elements(want as u64));
    g.bench_function("12Mevs", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| emulated_pass(want).0).sum())
    });
    g.finish();
}

fn summary(name: &str, runs: impl Iterator<Item = (Duration, usize)>) {
    let mut per_event: Vec<f64> = runs
        .map(|(t, n)| t.as_secs_f64() / n.max(1) as f64)
        .collect();
    per_event.sort_by(f64::total_cmp);
    let median = per_event[per_event.len() / 2];
    println!(
        "{name}: {:.1} ns/event consumer CPU = {:.1} M events/s per core; at 12 M events/s: {:.1} % of one core",
        median * 1e9,
        1e-6 / median,
        RATE_HZ as f64 * median * 100.0
    );
}

criterion_group!(driver_benches, benches);

fn main() {
    driver_benches();
    criterion::Criterion::default()
        .configure_from_args()
        .final_summary();
    let (transfers, _) = pre_encoded();
    summary(
        "ring_decode (pop + decode + recycle)",
        (0..11).map(|_| ring_pass(&transfers)),
    );
    summary(
        "emulated_camera (driver next_events, incl. polling)",
        (0..5).map(|_| emulated_pass(1_000_000)),
    );
}
