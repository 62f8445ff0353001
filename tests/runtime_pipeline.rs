//! The pipeline's contract with its embedder: backpressure is counted (and marks windows as
//! undercounted) instead of blocking, a stage error reaches the embedder as a typed error, a
//! controller can be swapped at run time, the `on_match` callback sees every result, the
//! matcher switches from building references to querying them on request, and the default
//! pinned `SCHED_FIFO` placement is applied (or its documented fallback reported).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fastslow::control::ControllerKind;
use fastslow::davis346::emulated::{
    EmulatorConfig, Faults, SyntheticConfig, SyntheticSource, Unplug,
};
use fastslow::davis346::usb::Producers;
use fastslow::runtime::{
    MatchResult, MatcherMode, MatcherSettings, Pipeline, PipelineError, Placements, Stage,
};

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
        .replay_file(&path)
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

/// What the `on_match` callback saw of one result.
#[derive(Debug, Clone, PartialEq)]
struct Seen {
    frame_start_us: u64,
    stored_as: Option<usize>,
    matches: Vec<(usize, f32)>,
}

impl Seen {
    fn of(r: &MatchResult) -> Self {
        Self {
            frame_start_us: r.frame_start_us,
            stored_as: r.stored_as,
            matches: r
                .matches()
                .iter()
                .map(|m| (m.reference, m.distance))
                .collect(),
        }
    }
}

/// Polls `p` (draining its match queue into `queued`) until `done(callback log)` or 20 s.
fn wait_for(
    p: &mut Pipeline,
    seen: &Mutex<Vec<Seen>>,
    queued: &mut Vec<Seen>,
    done: impl Fn(&[Seen]) -> bool,
) {
    let t0 = Instant::now();
    loop {
        while let Some(r) = p.try_recv_match() {
            queued.push(Seen::of(&r));
        }
        if done(&seen.lock().unwrap()) || p.is_stopped() || t0.elapsed() > Duration::from_secs(20) {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn on_match_sees_every_result_and_set_matcher_mode_switches_build_to_query() {
    let seen = Arc::new(Mutex::new(Vec::<Seen>::new()));
    let log = seen.clone();
    let mut p = Pipeline::builder()
        .emulated(EmulatorConfig::default(), synthetic(500_000))
        .controller(ControllerKind::Constant)
        .matcher(MatcherSettings {
            mode: MatcherMode::Build,
            max_references: 1000,
            ..MatcherSettings::default()
        })
        .on_match(move |r| log.lock().unwrap().push(Seen::of(r)))
        .placements(Placements::unpinned())
        .start()
        .unwrap();
    let mut queued = Vec::new();
    let builds = |s: &[Seen]| s.iter().filter(|s| s.stored_as.is_some()).count();
    wait_for(&mut p, &seen, &mut queued, |s| builds(s) >= 5);
    assert!(builds(&seen.lock().unwrap()) >= 5, "{:?}", p.stats());
    assert!(p.set_matcher_mode(MatcherMode::Query));
    let queries = |s: &[Seen]| s.iter().filter(|s| s.stored_as.is_none()).count();
    wait_for(&mut p, &seen, &mut queued, |s| queries(s) >= 5);
    let r = p.shutdown().unwrap();
    let seen = seen.lock().unwrap().clone();
    assert!(queries(&seen) >= 5, "{:?}", r.stats);

    // The callback saw exactly what the queue delivered (nothing was dropped from the queue),
    // one result per described frame, in camera-time order.
    assert_eq!(queued, seen);
    assert!(
        seen.windows(2)
            .all(|w| w[0].frame_start_us < w[1].frame_start_us)
    );
    // Build mode stored references 0, 1, 2, ... and nothing else; query mode, once switched,
    // only matched (no build after the first query), the top 5 of the references stored.
    let n_built = builds(&seen);
    let first_query = seen.iter().position(|s| s.stored_as.is_none()).unwrap();
    assert_eq!(first_query, n_built);
    for (i, s) in seen[..n_built].iter().enumerate() {
        assert_eq!(s.stored_as, Some(i));
        assert!(s.matches.is_empty());
    }
    assert_eq!(r.matcher.database.len(), n_built);
    assert_eq!(r.stats.references_stored, n_built as u64);
    assert_eq!(
        r.matcher.reference_times_us,
        seen[..n_built]
            .iter()
            .map(|s| Some(s.frame_start_us))
            .collect::<Vec<_>>()
    );
    for s in &seen[n_built..] {
        assert_eq!(s.matches.len(), 5.min(n_built), "{s:?}");
        assert!(s.matches.iter().all(|&(r, _)| r < n_built), "{s:?}");
        assert!(s.matches.windows(2).all(|w| w[0].1 <= w[1].1), "{s:?}");
    }
    assert_eq!(r.stats.matches, (seen.len() - n_built) as u64);
}

/// The matcher thread's scheduling policy, SCHED_FIFO priority and allowed CPUs, from inside.
fn current_thread_scheduling() -> (i32, i32, Vec<usize>) {
    // SAFETY: plain queries of the calling thread into valid, writable locals.
    unsafe {
        let policy = libc::sched_getscheduler(0);
        let mut param: libc::sched_param = std::mem::zeroed();
        assert_eq!(libc::sched_getparam(0, &mut param), 0);
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        assert_eq!(
            libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set),
            0
        );
        let cpus = (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect();
        (policy, param.sched_priority, cpus)
    }
}

/// Set in the unprivileged child of [`sched_fifo_refused_gives_the_documented_fallback`]: the
/// placement test must then see every stage refused SCHED_FIFO.
const EXPECT_FALLBACK: &str = "FASTSLOW_TEST_EXPECT_RT_FALLBACK";

#[test]
fn default_placement_is_pinned_sched_fifo_or_says_why_not() {
    // Placements::default(): ingest core 0 FIFO 50, controller core 0 FIFO 60, matcher core 1
    // FIFO 40. A short run at a modest rate: the threads block or sleep when idle.
    let inside = Arc::new(Mutex::new(None));
    let probe = inside.clone();
    let p = Pipeline::builder()
        .emulated(EmulatorConfig::default(), synthetic(300_000))
        .controller(ControllerKind::Constant)
        .matcher(MatcherSettings {
            mode: MatcherMode::Build,
            max_references: 100,
            ..MatcherSettings::default()
        })
        .on_match(move |_| {
            let mut slot = probe.lock().unwrap();
            if slot.is_none() {
                *slot = Some(current_thread_scheduling());
            }
        })
        .start()
        .unwrap();
    let t0 = Instant::now();
    while inside.lock().unwrap().is_none() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let r = p.shutdown().unwrap();
    let cores: Vec<usize> = core_affinity::get_core_ids()
        .unwrap_or_default()
        .iter()
        .map(|c| c.id)
        .collect();
    for (outcome, (stage, core, fifo)) in
        r.placements
            .iter()
            .zip([("ingest", 0, 50), ("controller", 0, 60), ("matcher", 1, 40)])
    {
        eprintln!("{stage}: {outcome} {:?}", outcome.warnings);
        // Pinned to the requested core, or the documented warning and unpinned.
        let pin_warning = outcome
            .warnings
            .iter()
            .filter(|w| w.contains(&format!("core {core}")) && w.contains("running unpinned"))
            .count();
        if core < cores.len() {
            assert!(
                outcome.pinned_core == Some(core) && pin_warning == 0
                    || outcome.pinned_core.is_none() && pin_warning == 1,
                "{stage}: {outcome:?}"
            );
        } else {
            assert_eq!((outcome.pinned_core, pin_warning), (None, 1), "{stage}");
        }
        // SCHED_FIFO at the requested priority, or the documented refusal and normal priority.
        let fifo_warning = outcome
            .warnings
            .iter()
            .filter(|w| {
                w.starts_with(&format!("SCHED_FIFO priority {fifo} refused"))
                    && w.contains("running at normal priority")
            })
            .count();
        assert_eq!(
            fifo_warning,
            usize::from(!outcome.realtime),
            "{stage}: {outcome:?}"
        );
        if std::env::var_os(EXPECT_FALLBACK).is_some() {
            assert!(
                !outcome.realtime,
                "{stage}: SCHED_FIFO granted unprivileged"
            );
        }
        assert_eq!(
            outcome.warnings.len(),
            pin_warning + fifo_warning,
            "{stage}"
        );
    }
    // What the matcher thread really ran with agrees with its reported outcome.
    let (policy, priority, cpus) = inside
        .lock()
        .unwrap()
        .clone()
        .expect("the matcher produced a result");
    let m = &r.placements[2];
    if m.realtime {
        assert_eq!((policy, priority), (libc::SCHED_FIFO, 40));
    } else {
        assert_eq!((policy, priority), (libc::SCHED_OTHER, 0));
    }
    match m.pinned_core {
        Some(core) => assert_eq!(cpus, [cores[core]]),
        None => assert_eq!(cpus, cores),
    }
}

#[test]
fn sched_fifo_refused_gives_the_documented_fallback() {
    // Root (as in CI) is granted SCHED_FIFO, so the fallback branch would go untested: the
    // placement test runs again in a child process as user nobody (no CAP_SYS_NICE) with
    // RLIMIT_RTPRIO 0, where every stage must be refused, warn, and still run pinned.
    if std::env::var_os(EXPECT_FALLBACK).is_some() {
        return; // the child runs only the placement test
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED: starting an unprivileged child needs root (this run is unprivileged)");
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let out = std::process::Command::new("prlimit")
        .args([
            "--rtprio=0",
            "setpriv",
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
        ])
        .arg(&exe)
        .args([
            "--exact",
            "default_placement_is_pinned_sched_fifo_or_says_why_not",
            "--nocapture",
        ])
        .env(EXPECT_FALLBACK, "1")
        .output();
    let out = match out {
        Ok(out) => out,
        Err(e) => {
            eprintln!("SKIPPED: prlimit/setpriv (util-linux) not runnable: {e}");
            return;
        }
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("1 passed"), "{stdout}");
    assert_eq!(
        stderr.matches("running at normal priority").count(),
        3,
        "every stage warns: {stderr}"
    );
    eprintln!("ran the placement test unprivileged: {}", stderr.trim());
}

#[test]
fn the_pipeline_is_dvs_only_unless_aps_and_imu_are_asked_for() {
    let camera = || EmulatorConfig {
        aps_frame_interval: Some(Duration::from_millis(40)),
        imu_sample_interval: Some(Duration::from_millis(1)),
        ..EmulatorConfig::default()
    };
    let run = |builder: fastslow::runtime::PipelineBuilder| {
        let p = builder.placements(Placements::unpinned()).start().unwrap();
        std::thread::sleep(Duration::from_millis(600));
        p.shutdown().unwrap().stats
    };
    let s = run(Pipeline::builder().emulated(camera(), synthetic(500_000)));
    assert_eq!((s.aps_frames, s.imu_samples), (0, 0), "{s:?}");
    assert!(s.events > 0);
    let s = run(Pipeline::builder()
        .emulated(camera(), synthetic(500_000))
        .producers(Producers::default()));
    assert!(s.aps_frames >= 5 && s.imu_samples >= 200, "{s:?}");
}
