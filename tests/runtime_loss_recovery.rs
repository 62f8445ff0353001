//! Losses between the camera and the decoder, injected in the emulated DAVIS346 and checked
//! against the emulator's ground truth: every lost transfer is counted, and after each loss the
//! decoder resynchronises so that every event it emits has exactly the time, address and
//! polarity the camera produced.

#[path = "common/tee.rs"]
mod tee;

use std::collections::HashSet;
use std::time::Duration;

use fastslow::davis346::emulated::{EmulatorConfig, Faults, Pacing, ResubmitStall, emulate};
use fastslow::davis346::usb::{Driver, DriverOptions, StartSleeps};
use fastslow::davis346::wire::Sideband;
use fastslow::events::Event;
use fastslow::runtime::report::{RunContext, summary_markdown};
use fastslow::runtime::{Pipeline, Placements};

use tee::tee;

/// Receives match results for `duration`; returns how many arrived and how many of them were
/// marked incomplete.
fn receive_matches(p: &mut Pipeline, duration: Duration) -> (u64, u64) {
    let (mut results, mut incomplete) = (0, 0);
    let t0 = std::time::Instant::now();
    while t0.elapsed() < duration {
        if let Some(m) = p.recv_match_timeout(Duration::from_millis(100)) {
            results += 1;
            incomplete += m.incomplete as u64;
        }
    }
    (results, incomplete)
}

fn lossy(every: u64) -> EmulatorConfig {
    EmulatorConfig {
        pacing: Pacing::AsFastAsPossible,
        faults: Faults {
            drop_transfer_every: Some(every),
            ..Faults::default()
        },
        ..EmulatorConfig::default()
    }
}

#[test]
fn injected_host_losses_are_counted_and_time_matches_ground_truth_after_resync() {
    // 300 k events/s: an 8 KiB transfer spans a few ms, so over 2 s of camera time many of the
    // lost transfers hold a timestamp wrap.
    let (source, truth) = tee(300_000);
    let (transport, _handle) = emulate(lossy(7), source);
    let options = DriverOptions {
        sleeps: StartSleeps::NONE,
        ..DriverOptions::default()
    };
    let mut driver = Driver::open(transport, options).unwrap();
    driver.send_default_config().unwrap();
    driver.start().unwrap();
    let (mut events, mut side) = (Vec::new(), Sideband::default());
    let (mut gaps, mut gap_transfers) = (0u64, 0u64);
    while driver.device_time_us() < 2_000_000 {
        let Some(t) = driver.next_transfer(Duration::from_secs(5)).unwrap() else {
            panic!("no transfer within 5 s");
        };
        if let Some(g) = t.gap() {
            gaps += 1;
            gap_transfers += g.transfers;
            assert!(g.elapsed_us.is_some());
        }
        t.decode(&mut events, &mut side);
    }
    let host = driver.bulk_stats().unwrap();
    driver.stop().unwrap();
    let stats = *driver.decode_stats();
    assert!(gaps > 50, "{gaps} gaps");
    assert_eq!(stats.gaps, gaps);
    assert_eq!(stats.lost_transfers, gap_transfers);
    // Every lost transfer was counted by the host ring (more than were reported: the camera
    // ran on ahead of the reader, into the ring, and lost some of those transfers too).
    assert!(host.dropped_transfers >= gap_transfers, "{host:?}");
    let ratio =
        host.dropped_transfers as f64 / (host.dropped_transfers + host.delivered_transfers) as f64;
    assert!((ratio - 1.0 / 7.0).abs() < 0.01, "{host:?}");
    assert_eq!(stats.resync_uncertain, 0, "{stats}");
    let truth: HashSet<Event> = truth.lock().unwrap().iter().copied().collect();
    let off = events.iter().filter(|e| !truth.contains(e)).count();
    assert_eq!(off, 0, "{off} of {} events off ground truth", events.len());
    assert!(events.windows(2).all(|w| w[0].t_us <= w[1].t_us));
    // The wraps lost with the transfers did not pull time back: the last event is near the end.
    let last = events.last().unwrap().t_us;
    assert!(last > 1_990_000, "last event at {last} µs");
    // About one in seven transfers lost, a little more discarded while resynchronising.
    let decoded = stats.events as f64;
    let produced = truth.len() as f64;
    assert!(
        decoded > 0.75 * produced && decoded < 0.9 * produced,
        "{decoded} of {produced}"
    );
}

#[test]
fn host_losses_reach_the_embedder_mark_windows_undercounted_and_frames_incomplete() {
    // Real-time pacing: every 7th 1 ms transfer is lost, so every 300 ms window and every 66 ms
    // frame loses some of its events.
    let config = EmulatorConfig {
        pacing: Pacing::RealTime,
        ..lossy(7)
    };
    let mut p = Pipeline::builder()
        .emulated(config, tee(1_000_000).0)
        .placements(Placements::unpinned())
        .start()
        .unwrap();
    let (results, incomplete) = receive_matches(&mut p, Duration::from_millis(1500));
    let live = p.stats();
    assert!(live.host_dropped_transfers > 0, "readable live: {live:?}");
    let report = p.shutdown().unwrap();
    let s = report.stats;
    let summary = summary_markdown(&report, &RunContext::default());
    let line = format!(
        "host USB ring {} transfers ({} bytes)",
        s.host_dropped_transfers, s.host_dropped_bytes
    );
    assert!(summary.contains(&line), "{summary}");
    let line = format!("{} undercounted windows of {}", s.windows, s.windows);
    assert!(summary.contains(&line), "{summary}");
    assert!(s.lost_any());
    assert!(
        s.host_dropped_transfers > 50 && s.host_dropped_bytes > 0,
        "{s:?}"
    );
    assert!(s.decoder_resyncs > 50, "{s:?}");
    assert_eq!(s.decoder_uncertain_resyncs, 0, "{s:?}");
    assert!(s.windows >= 3, "{s:?}");
    assert_eq!(s.undercounted_windows, s.windows, "{s:?}");
    assert!(
        s.incomplete_frames > 0 && s.incomplete_frames <= s.frames,
        "{s:?}"
    );
    assert!(
        results > 0 && incomplete == results,
        "{incomplete} of {results} flagged"
    );
    assert_eq!(
        s.controller_dropped_events + s.matcher_dropped_events,
        0,
        "{s:?}"
    );
}

#[test]
fn a_lossless_run_reports_no_loss() {
    // Lossless pacing (the camera waits for the host), so that a loaded test machine cannot
    // cause real losses.
    let config = EmulatorConfig {
        pacing: Pacing::AsFastAsPossible,
        ..EmulatorConfig::default()
    };
    let mut p = Pipeline::builder()
        .emulated(config, tee(1_000_000).0)
        .placements(Placements::unpinned())
        .start()
        .unwrap();
    let (_, flagged) = receive_matches(&mut p, Duration::from_millis(1000));
    let s = p.shutdown().unwrap().stats;
    assert!(!s.lost_any(), "{s:?}");
    assert!(s.device_stats_reads >= 2, "{s:?}");
    assert_eq!(
        (s.undercounted_windows, s.incomplete_frames, flagged),
        (0, 0, 0),
        "{s:?}"
    );
}

/// Real-time pacing with the host resubmitting no transfer for 200 ms of camera time from
/// 300 ms: the 16 transfers in flight take 16 ms of data, then the camera's 64 KiB FIFO fills
/// and overflows.
fn resubmit_stall() -> EmulatorConfig {
    EmulatorConfig {
        faults: Faults {
            resubmit_stall: Some(ResubmitStall {
                start_us: 300_000,
                duration_us: 200_000,
            }),
            ..Faults::default()
        },
        ..EmulatorConfig::default()
    }
}

#[test]
fn device_fifo_overflow_is_counted_by_the_camera_and_time_matches_ground_truth() {
    let (source, truth) = tee(1_000_000);
    let (transport, handle) = emulate(resubmit_stall(), source);
    let options = DriverOptions {
        sleeps: StartSleeps::NONE,
        ..DriverOptions::default()
    };
    let mut driver = Driver::open(transport, options).unwrap();
    driver.send_default_config().unwrap();
    driver.start().unwrap();
    let (mut events, mut side) = (Vec::new(), Sideband::default());
    let mut longest_silence = 0u64;
    let mut last_arrival = None;
    while driver.device_time_us() < 900_000 {
        let Some(t) = driver.next_transfer(Duration::from_secs(5)).unwrap() else {
            panic!("no transfer within 5 s");
        };
        assert_eq!(t.gap(), None, "no transfer is lost at the host");
        if let Some(prev) = last_arrival {
            longest_silence = longest_silence.max(t.arrival_us() - prev);
        }
        last_arrival = Some(t.arrival_us());
        t.decode(&mut events, &mut side);
    }
    let drops = driver.device_drops().unwrap();
    let host = driver.bulk_stats().unwrap();
    driver.stop().unwrap();
    // While nothing was resubmitted the camera sent nothing: once the transfers in flight were
    // used up, the stream went silent for the rest of the stall (camera time).
    assert!(
        (150_000..=200_000).contains(&longest_silence),
        "{longest_silence} µs"
    );
    assert_eq!(host.dropped_transfers, 0, "{host:?}");
    // The camera counted what its FIFO dropped, as its MUX statistic says.
    let dropped = handle.dvs_dropped();
    assert!(dropped > 50_000, "{dropped} dropped");
    assert_eq!(drops.mux_dvs_dropped, Some(dropped));
    // From the first event streamed (the camera's clock runs, unstreamed, during the start
    // sequence) up to 800 ms (well past the stall, well before the end) every produced event
    // was either decoded with its exact time, address and polarity, or counted as dropped; the
    // dropped ones all fall inside the stall.
    let (first, cut) = (events[0].t_us, 800_000);
    let truth: Vec<Event> = truth
        .lock()
        .unwrap()
        .iter()
        .copied()
        .filter(|e| e.t_us >= first && e.t_us < cut)
        .collect();
    let decoded: HashSet<Event> = events.iter().copied().filter(|e| e.t_us < cut).collect();
    let set: HashSet<Event> = truth.iter().copied().collect();
    assert_eq!(decoded.iter().filter(|e| !set.contains(e)).count(), 0);
    let missing: Vec<&Event> = truth.iter().filter(|e| !decoded.contains(e)).collect();
    assert_eq!(missing.len() as u64, dropped);
    assert!(
        missing.iter().all(|e| (300_000..500_000).contains(&e.t_us)),
        "a drop outside the stall"
    );
    assert!(events.windows(2).all(|w| w[0].t_us <= w[1].t_us));
}

#[test]
fn device_fifo_overflow_is_read_from_the_camera_and_undercounts_windows() {
    let (source, _truth) = tee(1_000_000);
    let (transport, handle) = emulate(resubmit_stall(), source);
    let options = DriverOptions {
        sleeps: StartSleeps::NONE,
        ..DriverOptions::default()
    };
    let mut p = Pipeline::builder()
        .transport(Box::new(transport), options)
        .placements(Placements::unpinned())
        .device_drops_period(Some(Duration::from_millis(50)))
        .start()
        .unwrap();
    let (results, incomplete) = receive_matches(&mut p, Duration::from_millis(1300));
    let live = p.stats();
    assert!(live.device_dropped_events > 0, "readable live: {live:?}");
    let s = p.shutdown().unwrap().stats;
    // Every event the camera dropped was read from its statistics and counted, nothing else
    // was lost on the way.
    assert_eq!(s.device_dropped_events, handle.dvs_dropped(), "{s:?}");
    assert!(s.device_dropped_events > 50_000, "{s:?}");
    assert_eq!(s.host_dropped_transfers, 0, "{s:?}");
    assert!(s.lost_any());
    // The window open when the drop was read is undercounted; windows well clear of the stall
    // are not.
    assert!(s.undercounted_windows >= 1, "{s:?}");
    assert!(s.undercounted_windows < s.windows, "{s:?}");
    assert!(s.incomplete_frames >= 1, "{s:?}");
    assert!(
        incomplete >= 1 && incomplete < results,
        "{incomplete} of {results}"
    );
}
