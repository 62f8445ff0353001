//! The pipeline's contract with its embedder: backpressure is counted (and marks windows as
//! undercounted) instead of blocking, a stage error reaches the embedder as a typed error, and a
//! controller can be swapped at run time.

use std::time::{Duration, Instant};

use fastslow::control::ControllerKind;
use fastslow::davis346::emulated::{
    EmulatorConfig, Faults, SyntheticConfig, SyntheticSource, Unplug,
};
use fastslow::runtime::{Pipeline, PipelineError, Placements, Stage};

fn synthetic(rate_hz: u64) -> Box<SyntheticSource> {
    Box::new(SyntheticSource::new(SyntheticConfig {
        rate_hz,
        ..SyntheticConfig::default()
    }))
}

#[test]
fn a_slow_consumer_costs_counted_drops_and_undercounted_windows() {
    // Two batches of 64 events per consumer cannot hold 4 M events/s between the consumers'
    // 50–100 µs naps: the ingest thread must drop, count, and keep going.
    let p = Pipeline::builder()
        .emulated(EmulatorConfig::default(), synthetic(4_000_000))
        .controller(ControllerKind::FastSlow)
        .placements(Placements::unpinned())
        .queues(64, 2)
        .start()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let live = p.stats();
    let r = p.shutdown().unwrap();
    let s = r.stats;
    assert!(live.events > 0);
    assert!(s.controller_dropped_events > 0, "{s:?}");
    assert!(s.matcher_dropped_events > 0, "{s:?}");
    assert!(s.undercounted_windows > 0, "{s:?}");
    assert!(s.windows > 0, "{s:?}");
}

#[test]
fn an_unplugged_camera_reaches_the_embedder_as_a_typed_error() {
    let config = EmulatorConfig {
        faults: Faults {
            unplug: Unplug::AtCameraTimeUs(300_000),
            ..Faults::default()
        },
        ..EmulatorConfig::default()
    };
    let p = Pipeline::builder()
        .emulated(config, synthetic(500_000))
        .placements(Placements::unpinned())
        .start()
        .unwrap();
    let t0 = Instant::now();
    while !p.is_stopped() && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(p.is_stopped(), "the pipeline noticed the unplug");
    match p.shutdown() {
        Err(PipelineError::Driver {
            stage: Stage::Ingest,
            ..
        }) => {}
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("an unplug must be reported"),
    }
}

#[test]
fn a_controller_swapped_at_run_time_takes_over() {
    let mut p = Pipeline::builder()
        .emulated(EmulatorConfig::default(), synthetic(3_000_000))
        .controller(ControllerKind::Constant)
        .placements(Placements::unpinned())
        .start()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    let before = p.stats().bias_commands;
    assert!(
        p.swap_controller(ControllerKind::FastSlow.build(None).unwrap())
            .is_ok()
    );
    std::thread::sleep(Duration::from_millis(1300));
    let r = p.shutdown().unwrap();
    assert_eq!(r.controller.name(), "fast-slow");
    // Above its band, the fast-and-slow controller writes RefrBp every window; the constant
    // controller never writes after its start.
    assert!(
        r.stats.bias_writes_acked >= before + 3,
        "{before} → {:?}",
        r.stats
    );
}

#[test]
fn a_recording_replays_through_the_pipeline() {
    let dir = std::env::temp_dir().join(format!("fastslow-runtime-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bar.fsrec");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args([
            "record",
            "--emulated",
            "--seconds",
            "0.5",
            "--rate-hz",
            "200000",
            "--out",
        ])
        .arg(&path)
        .status()
        .unwrap();
    assert!(status.success());
    let p = Pipeline::builder()
        .recording(&path)
        .placements(Placements::unpinned())
        .start()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1200));
    let r = p.shutdown().unwrap();
    // 0.5 s at 200 k events/s, replayed once in real time (the camera then falls silent).
    assert!(
        (80_000..=110_000).contains(&r.stats.events),
        "{:?}",
        r.stats
    );
    assert!(r.stats.frames > 3, "{:?}", r.stats);
    let _ = std::fs::remove_dir_all(&dir);
}
