//! The pipeline's steady state allocates nothing: a counting global allocator counts every
//! allocation made on a stage thread while that thread has declared itself in steady state
//! (through the pipeline's steady-state hook), and the test asserts zero per stage — after
//! checking that each stage really did its work (windows closed, bias writes acknowledged by
//! the emulated camera, frames matched) during the counted period — once DVS-only, once with
//! the camera's APS frames and IMU samples on.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use fastslow::control::ControllerKind;
use fastslow::davis346::config::ControlSetup;
use fastslow::davis346::emulated::{EmulatorConfig, SyntheticConfig, SyntheticSource, emulate};
use fastslow::davis346::usb::{
    BulkConfig, BulkReceiver, DeviceIdentity, DriverOptions, Producers, StartSleeps, Transport,
    UsbError,
};
use fastslow::runtime::{Pipeline, PipelineStats, Placements, Stage};
use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::database::Database;

struct Counting;

thread_local! {
    /// Which stage this thread counts for (0 = none).
    static COUNTING: Cell<usize> = const { Cell::new(0) };
}

/// Allocations per stage while armed: ingest, controller, matcher.
static ALLOCS: [AtomicU64; 4] = [
    AtomicU64::new(0),
    AtomicU64::new(0),
    AtomicU64::new(0),
    AtomicU64::new(0),
];
/// Times each stage armed.
static ARMED: [AtomicU64; 4] = [
    AtomicU64::new(0),
    AtomicU64::new(0),
    AtomicU64::new(0),
    AtomicU64::new(0),
];

fn note() {
    // `try_with`: the thread-local may be gone during thread teardown.
    let _ = COUNTING.try_with(|c| {
        let s = c.get();
        if s != 0 {
            ALLOCS[s].fetch_add(1, Ordering::Relaxed);
            c.set(0);
            if std::env::var_os("NO_ALLOC_TRACE").is_some() {
                eprintln!(
                    "stage {s} allocated:\n{}",
                    std::backtrace::Backtrace::force_capture()
                );
            }
            c.set(s);
        }
    });
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn index(stage: Stage) -> usize {
    match stage {
        Stage::Ingest => 1,
        Stage::Controller => 2,
        Stage::Matcher => 3,
    }
}

/// The emulated camera with its control requests exempt from counting: the emulated *device*
/// logs every request it receives (allocating a copy of its payload), and that bookkeeping runs
/// inside `control_out` on the ingest thread. It stands for the camera's firmware, not host code,
/// so the exemption covers exactly the device's side of the control transfer.
struct DeviceSideExempt<T>(T);

fn exempt<R>(f: impl FnOnce() -> R) -> R {
    let saved = COUNTING.with(|c| c.replace(0));
    let r = f();
    COUNTING.with(|c| c.set(saved));
    r
}

impl<T: Transport> Transport for DeviceSideExempt<T> {
    fn identity(&self) -> &DeviceIdentity {
        self.0.identity()
    }
    fn control_out(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), UsbError> {
        exempt(|| self.0.control_out(setup, data))
    }
    fn control_in(&mut self, setup: &ControlSetup, buf: &mut [u8]) -> Result<usize, UsbError> {
        exempt(|| self.0.control_in(setup, buf))
    }
    fn clear_halt(&mut self, endpoint: u8) -> Result<(), UsbError> {
        self.0.clear_halt(endpoint)
    }
    fn start_bulk(&mut self, config: &BulkConfig) -> Result<BulkReceiver, UsbError> {
        self.0.start_bulk(config)
    }
    fn stop_bulk(&mut self) -> Result<(), UsbError> {
        self.0.stop_bulk()
    }
}

/// Runs the pipeline on the emulated camera `config` with `producers` on, and checks that no
/// stage allocated in its steady state; returns the counters at the start and end of the
/// counted period.
fn run_counted(config: EmulatorConfig, producers: Producers) -> (PipelineStats, PipelineStats) {
    for i in 0..4 {
        ALLOCS[i].store(0, Ordering::Relaxed);
        ARMED[i].store(0, Ordering::Relaxed);
    }
    // References: pseudo-random descriptors (their content does not matter for allocation).
    let mut db = Database::new(SEED_DESCRIPTOR_LEN);
    for r in 0..64u32 {
        let row: Vec<f32> = (0..SEED_DESCRIPTOR_LEN as u32)
            .map(|i| {
                ((i.wrapping_mul(2_654_435_761).wrapping_add(r * 97)) % 1000) as f32 / 500.0 - 1.0
            })
            .collect();
        db.push(&row).unwrap();
    }
    // 3 M events/s is above the fast-and-slow band, so the controller writes RefrBp every
    // window (the synthetic source ignores the biases): the bias path stays busy.
    let source = SyntheticSource::new(SyntheticConfig {
        rate_hz: 3_000_000,
        ..SyntheticConfig::default()
    });
    let (transport, _device) = emulate(config, Box::new(source));
    let options = DriverOptions {
        sleeps: StartSleeps::NONE,
        producers,
        ..DriverOptions::default()
    };
    let mut pipeline = Pipeline::builder()
        .transport(Box::new(DeviceSideExempt(transport)), options)
        .controller(ControllerKind::FastSlow)
        .reference_database(db)
        .placements(Placements::unpinned())
        .steady_state_hook(Duration::from_millis(700), |stage, entering| {
            let i = index(stage);
            if entering {
                ARMED[i].fetch_add(1, Ordering::Relaxed);
            }
            COUNTING.with(|c| c.set(if entering { i } else { 0 }));
        })
        .start()
        .unwrap();
    let mut before = None;
    for _ in 0..40 {
        std::thread::sleep(Duration::from_millis(100));
        // Drain the embedder queues (as an application would); this thread is not counted.
        while pipeline.try_recv_match().is_some() {}
        while pipeline.try_recv_control().is_some() {}
        if before.is_none() && (1..4).all(|i| ARMED[i].load(Ordering::Relaxed) > 0) {
            before = Some(pipeline.stats());
        }
    }
    let report = pipeline.shutdown().unwrap();
    let before = before.expect("every stage reached its steady state");
    let after = report.stats;
    assert!(
        after.windows >= before.windows + 3,
        "{before:?} → {after:?}"
    );
    assert!(
        after.bias_writes_acked > before.bias_writes_acked + 2,
        "{before:?} → {after:?}"
    );
    assert!(
        after.matches >= before.matches + 10,
        "{before:?} → {after:?}"
    );
    assert!(
        after.events > before.events + 1_000_000,
        "{before:?} → {after:?}"
    );
    for (i, name) in [(1, "ingest"), (2, "controller"), (3, "matcher")] {
        assert_eq!(ARMED[i].load(Ordering::Relaxed), 1, "{name} armed once");
        assert_eq!(
            ALLOCS[i].load(Ordering::Relaxed),
            0,
            "{name} allocated in its steady state"
        );
    }
    (before, after)
}

#[test]
fn stage_loops_do_not_allocate_after_warm_up() {
    // One test, two runs in turn: the allocation counters are global.
    let (before, after) = run_counted(EmulatorConfig::default(), Producers::DVS_ONLY);
    assert_eq!((after.aps_frames, after.imu_samples), (0, 0), "{before:?}");
    // A camera with APS frames (25 per second, 180 k pixels each) and IMU samples (1 kHz) on:
    // the ingest thread decodes and recycles them without allocating.
    let with_aps = EmulatorConfig {
        aps_frame_interval: Some(Duration::from_millis(40)),
        imu_sample_interval: Some(Duration::from_millis(1)),
        ..EmulatorConfig::default()
    };
    let (before, after) = run_counted(with_aps, Producers::default());
    assert!(
        after.aps_frames >= before.aps_frames + 10,
        "{before:?} → {after:?}"
    );
    assert!(
        after.imu_samples >= before.imu_samples + 500,
        "{before:?} → {after:?}"
    );
}
