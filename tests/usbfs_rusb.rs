//! The real USB backend (`open_camera`, `RusbTransport`, libusb's asynchronous transfers and
//! event thread) against an emulated DAVIS346 at the kernel's usbfs boundary (umockdev): see
//! `tests/usbfs/mod.rs`. Each test runs in a child process under the umockdev preload and
//! prints one line saying so, or `SKIPPED: <reason>` where umockdev is missing.

mod usbfs;

#[path = "common/tee.rs"]
mod tee;

use std::time::{Duration, Instant};

use fastslow::davis346::bias::{BiasAddress, BiasSet};
use fastslow::davis346::emulated::{
    EmulatorConfig, LoggedRequest, Pacing, RequestOutcome, emulate,
};
use fastslow::davis346::usb::{
    CANCEL_TIMEOUT, CameraFilter, Driver, DriverError, DriverOptions, RusbOptions, StartSleeps,
    Transport, UsbError, list_cameras, open_camera,
};
use fastslow::davis346::wire::Sideband;
use fastslow::events::Event;
use fastslow::runtime::{Priority, ThreadPlacement};

use tee::tee;

fn fast() -> EmulatorConfig {
    EmulatorConfig {
        pacing: Pacing::AsFastAsPossible,
        ..Default::default()
    }
}

fn no_sleeps() -> DriverOptions {
    DriverOptions {
        sleeps: StartSleeps::NONE,
        ..Default::default()
    }
}

fn open() -> Driver<fastslow::davis346::usb::RusbTransport> {
    open_with(no_sleeps())
}

fn open_with(options: DriverOptions) -> Driver<fastslow::davis346::usb::RusbTransport> {
    let t = open_camera(&CameraFilter::default(), RusbOptions::default()).expect("open_camera");
    Driver::open(t, options).expect("Driver::open")
}

/// Options for a lossless session: the emulated device waits for the host, but libusb
/// resubmits whether or not the consumer keeps up, so the host ring must hold what arrives
/// while `start` is still sending its last requests (1,024 × 8 KiB).
fn lossless() -> DriverOptions {
    let mut o = no_sleeps();
    o.bulk.ring_buffers = 1024;
    o
}

fn wire(log: &[LoggedRequest]) -> Vec<([u8; 8], Vec<u8>, RequestOutcome)> {
    log.iter()
        .map(|r| (r.setup, r.data.clone(), r.outcome))
        .collect()
}

fn print_ioctls(cam: &usbfs::Camera) {
    let c = cam.counters();
    let list: Vec<String> = c.ioctls.iter().map(|(k, v)| format!("{k} ×{v}")).collect();
    println!(
        "usbfs: usbfs ioctls issued by the backend: {}",
        list.join(", ")
    );
}

/// Open, default configuration, start, 1.2 M events with two bias writes, stop: run on the
/// plain emulated transport and on the usbfs testbed, the request logs are equal byte for byte.
fn session<T: Transport>(driver: &mut Driver<T>) -> Vec<Event> {
    // The reader runs as the pipeline's ingest thread would: SCHED_FIFO (where permitted)
    // above the machine's other work, unpinned. Lossless pacing only makes the camera wait for
    // the testbed, and libusb's event thread (itself SCHED_FIFO 70) completes every URB into
    // the host ring whether or not the reader keeps up: a reader starved by other processes
    // overran the ring (122 of 1,285 transfers under two busy loops).
    let placement = fastslow::runtime::apply_to_current_thread(ThreadPlacement {
        core: None,
        priority: Priority::RealtimeFifo(50),
    });
    if !placement.realtime {
        println!(
            "usbfs: the reader runs at normal priority: {:?}",
            placement.warnings
        );
    }
    driver.send_default_config().unwrap();
    driver.start().unwrap();
    let mut events = Vec::with_capacity(1 << 21);
    let mut side = Sideband::default();
    let (mut one, mut batch) = (false, false);
    while events.len() < 1_200_000 {
        driver
            .next_events(Duration::from_secs(5), &mut events, &mut side)
            .unwrap()
            .expect("a transfer within 5 s");
        if !one && events.len() >= 300_000 {
            driver.write_bias(BiasAddress::RefrBp, 0x41ED).unwrap();
            one = true;
        }
        if !batch && events.len() >= 600_000 {
            driver
                .write_biases(&[(BiasAddress::OnBn, 0x62DF), (BiasAddress::OffBn, 0x2E1F)])
                .unwrap();
            batch = true;
        }
    }
    let stats = driver.bulk_stats().expect("streaming");
    assert_eq!(stats.dropped_transfers, 0, "host-side overrun: {stats:?}");
    driver.stop().unwrap();
    assert!(
        driver.decode_stats().wraps >= 3,
        "stream crossed 3 timestamp wraps"
    );
    assert_eq!(driver.decode_stats().dropped_total(), 0);
    events
}

#[test]
fn enumeration_lists_the_camera_and_the_gate_reads_its_versions() {
    usbfs::run(
        "enumeration_lists_the_camera_and_the_gate_reads_its_versions",
        || {
            let (source, _) = tee(0);
            let cam = usbfs::plug(fast(), source);
            let cams = list_cameras().expect("list_cameras");
            assert_eq!(cams.len(), 1, "{cams:?}");
            let id = &cams[0].identity;
            assert_eq!((id.vendor_id, id.product_id), (0x152A, 0x841A));
            assert_eq!(id.serial, "EMU00001");
            assert_eq!((id.bus, id.address), (1, 2));
            assert_eq!(id.firmware_version, 6);
            assert_eq!(cams[0].logic_version, Some(18), "{:?}", cams[0].problem);

            let driver = open();
            assert_eq!(driver.identity().serial, "EMU00001");
            assert_eq!(driver.info().chip_id, 5);
            assert_eq!(
                (driver.info().dvs_columns, driver.info().dvs_rows),
                (346, 260)
            );
            drop(driver);
            let c = cam.counters();
            assert_eq!(c.claimed, 0, "interface claimed and released once");
            assert_eq!(c.control_submitted, c.control_reaped);
            print_ioctls(&cam);
        },
    );
}

#[test]
fn old_firmware_is_refused_through_the_descriptors() {
    usbfs::run("old_firmware_is_refused_through_the_descriptors", || {
        let mut config = fast();
        config.identity.firmware_version = 5;
        let (source, _) = tee(0);
        let _cam = usbfs::plug(config, source);
        let t = open_camera(&CameraFilter::default(), RusbOptions::default()).unwrap();
        let err = Driver::open(t, no_sleeps()).map(|_| ()).unwrap_err();
        assert!(
            err.to_string()
                .contains("firmware version 5 found, 6 or newer"),
            "{err}"
        );
    });
}

#[test]
fn streaming_session_matches_the_emulated_transport_byte_for_byte() {
    usbfs::run(
        "streaming_session_matches_the_emulated_transport_byte_for_byte",
        || {
            // Reference: the same session on the emulated transport directly.
            let (source, _) = tee(10_000_000);
            let (transport, reference) = emulate(fast(), source);
            let mut d = Driver::open(transport, lossless()).unwrap();
            let _ = session(&mut d);
            drop(d);
            let want = wire(&reference.requests());

            let (source, produced) = tee(10_000_000);
            let cam = usbfs::plug(fast(), source);
            let mut driver = open_with(lossless());
            let t0 = Instant::now();
            let events = session(&mut driver);
            let took = t0.elapsed();
            let got = wire(&cam.emulator().requests());
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g, w, "request {i} differs");
            }
            assert_eq!(got.len(), want.len(), "request count");
            assert!(got.iter().all(|r| r.2 == RequestOutcome::Ok));

            let produced = produced.lock().unwrap();
            assert!(events.len() >= 1_000_000);
            if let Some(i) = (0..events.len()).find(|&i| events[i] != produced[i]) {
                panic!(
                    "decoded event {i} of {} differs: {:?} against produced {:?} (next produced {:?})",
                    events.len(),
                    &events[i..(i + 3).min(events.len())],
                    &produced[i..i + 3],
                    produced.iter().skip(i).position(|e| *e == events[i]),
                );
            }
            let tracked = driver.biases().unwrap();
            assert_eq!(tracked.word(BiasAddress::RefrBp), 0x41ED);
            assert_ne!(tracked, BiasSet::libcaer_defaults());

            // Every bulk URB submitted came back (completed or cancelled) at stop.
            let c = cam.counters();
            assert!(c.bulk_submitted > 100, "{c:?}");
            assert_eq!(c.bulk_outstanding(), 0, "{c:?}");
            assert_eq!(c.bulk_failed, 0, "{c:?}");
            assert!(
                c.bulk_cancelled > 0,
                "stop discards the transfers in flight: {c:?}"
            );
            println!(
                "usbfs: {} events in {took:?} through usbfs; bulk URBs submitted {}, reaped {} completed + {} cancelled",
                events.len(),
                c.bulk_submitted,
                c.bulk_completed,
                c.bulk_cancelled
            );
            print_ioctls(&cam);
        },
    );
}

/// The longest a teardown may take without a transfer being stuck: shutdown waits up to
/// [`CANCEL_TIMEOUT`] for each cancelled transfer in turn to come back. Whether every URB was
/// reaped is checked separately (a stuck one is leaked and stays outstanding).
fn teardown_bound() -> Duration {
    CANCEL_TIMEOUT * (fastslow::davis346::usb::BulkConfig::default().transfers as u32 + 1)
}

#[test]
fn unplug_mid_stream_ends_with_no_device_quickly() {
    usbfs::run("unplug_mid_stream_ends_with_no_device_quickly", || {
        let (source, _) = tee(1_000_000);
        let cam = usbfs::plug(EmulatorConfig::default(), source);
        let mut driver = open();
        driver.send_default_config().unwrap();
        driver.start().unwrap();
        let mut events = Vec::new();
        let mut side = Sideband::default();
        let started = Instant::now();
        let err = loop {
            if started.elapsed() > Duration::from_millis(150)
                && cam.emulator().unplugged_at().is_none()
            {
                cam.unplug();
            }
            match driver.next_events(Duration::from_secs(2), &mut events, &mut side) {
                Ok(Some(_)) => {}
                Ok(None) => panic!("stream neither delivered nor ended within 2 s"),
                Err(e) => break e,
            }
        };
        let latency = cam.emulator().unplugged_at().expect("unplugged").elapsed();
        assert_eq!(err, DriverError::StreamEnded(UsbError::NoDevice));
        assert!(
            latency < Duration::from_millis(50),
            "error after {latency:?}"
        );
        assert!(!events.is_empty());
        let e = driver.write_bias(BiasAddress::RefrBp, 0x41ED).unwrap_err();
        assert!(
            matches!(
                e,
                DriverError::Control {
                    source: UsbError::NoDevice,
                    ..
                }
            ),
            "{e}"
        );
        let t = Instant::now();
        let _ = driver.stop();
        drop(driver);
        // A hang would leave URBs outstanding (shutdown gives up after CANCEL_TIMEOUT without
        // one coming back); on a loaded machine the reaping is slow but progresses, so the
        // time bound is the no-progress one for each transfer, not a guess at speed.
        assert!(t.elapsed() < teardown_bound(), "teardown after unplug hung");
        assert_eq!(cam.counters().bulk_outstanding(), 0);
        println!("usbfs: unplug → NoDevice after {latency:?}");
        print_ioctls(&cam);
    });
}

#[test]
fn drop_with_transfers_in_flight_reaps_them_all() {
    usbfs::run("drop_with_transfers_in_flight_reaps_them_all", || {
        let (source, _) = tee(1_000_000);
        let cam = usbfs::plug(EmulatorConfig::default(), source);
        let mut driver = open();
        driver.send_default_config().unwrap();
        driver.start().unwrap();
        let mut events = Vec::new();
        let mut side = Sideband::default();
        while events.len() < 10_000 {
            driver
                .next_events(Duration::from_secs(2), &mut events, &mut side)
                .unwrap()
                .expect("data");
        }
        let t = Instant::now();
        drop(driver);
        assert!(
            t.elapsed() < teardown_bound(),
            "drop took {:?}",
            t.elapsed()
        );
        let c = cam.counters();
        assert_eq!(c.bulk_outstanding(), 0, "{c:?}");
        assert!(c.bulk_cancelled > 0, "{c:?}");
        assert_eq!(c.claimed, 0);
        print_ioctls(&cam);
    });
}

#[test]
fn stall_on_the_data_endpoint_ends_with_stall() {
    usbfs::run("stall_on_the_data_endpoint_ends_with_stall", || {
        let (source, _) = tee(1_000_000);
        let cam = usbfs::plug(fast(), source);
        let mut driver = open();
        driver.send_default_config().unwrap();
        driver.start().unwrap();
        let mut events = Vec::new();
        let mut side = Sideband::default();
        for _ in 0..20 {
            driver
                .next_events(Duration::from_secs(2), &mut events, &mut side)
                .unwrap()
                .expect("data");
        }
        cam.stall_next_bulk();
        let err = loop {
            match driver.next_events(Duration::from_secs(2), &mut events, &mut side) {
                Ok(Some(_)) => {}
                Ok(None) => panic!("stall not reported within 2 s"),
                Err(e) => break e,
            }
        };
        assert_eq!(err, DriverError::StreamEnded(UsbError::Stall));
        let _ = driver.stop();
        drop(driver);
        let c = cam.counters();
        assert_eq!(c.bulk_outstanding(), 0, "{c:?}");
        assert_eq!(c.bulk_failed, 1, "{c:?}");
        print_ioctls(&cam);
    });
}

/// CPU time (user + system) of this process's threads whose name starts with `prefix`, from
/// `/proc/self/task/*/stat` (clock ticks of 10 ms).
fn threads_cpu(prefix: &str) -> Duration {
    let tick = 1.0 / 100.0;
    let mut total = 0.0;
    for task in std::fs::read_dir("/proc/self/task")
        .into_iter()
        .flatten()
        .flatten()
    {
        let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) else {
            continue;
        };
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        if !stat[open + 1..close].starts_with(prefix) {
            continue;
        }
        let fields: Vec<&str> = stat[close + 2..].split(' ').collect();
        // utime and stime are fields 14 and 15 of stat, i.e. 11 and 12 after the name.
        let t: f64 = [11, 12]
            .iter()
            .filter_map(|&i| fields.get(i).and_then(|v| v.parse::<f64>().ok()))
            .sum();
        total += t * tick;
    }
    Duration::from_secs_f64(total)
}

/// Runs the pipeline for `run` and returns (stats, ingest CPU, USB-side CPU) where the USB side
/// is libusb's event thread (`davis346-usb`) or the emulated device thread.
fn pipeline_cost(
    builder: fastslow::runtime::PipelineBuilder,
    controller: fastslow::ControllerKind,
    usb_thread: &str,
    run: Duration,
) -> (fastslow::runtime::PipelineStats, Duration, Duration) {
    let p = builder
        .controller(controller)
        .placements(fastslow::runtime::Placements::unpinned())
        .start()
        .expect("pipeline start");
    std::thread::sleep(Duration::from_millis(500));
    let (i0, u0) = (threads_cpu("fastslow-ingest"), threads_cpu(usb_thread));
    let s0 = p.stats();
    std::thread::sleep(run);
    let (i1, u1) = (threads_cpu("fastslow-ingest"), threads_cpu(usb_thread));
    let mut s = p.stats();
    s.events -= s0.events;
    let _ = p.shutdown().expect("pipeline shutdown");
    (s, i1 - i0, u1 - u0)
}

#[test]
fn pipeline_runs_on_the_usbfs_camera_with_the_controller_writing_biases() {
    usbfs::run(
        "pipeline_runs_on_the_usbfs_camera_with_the_controller_writing_biases",
        || {
            let rate = 2_000_000;
            let run = Duration::from_secs(3);
            let (source, _) = tee(rate);
            let cam = usbfs::plug(EmulatorConfig::default(), source);
            let builder = fastslow::runtime::Pipeline::builder().camera(CameraFilter::default());
            let fast_slow = fastslow::ControllerKind::FastSlow;
            let (s, _, _) = pipeline_cost(builder, fast_slow, "davis346-usb", run);
            // The testbed carries a few hundred URBs per second on a loaded machine: the point
            // here is the closed loop, not the rate.
            assert!(s.events > 100_000, "{s:?}");
            assert!(s.windows >= 5, "{s:?}");
            assert!(
                s.bias_writes_acked > 0,
                "the controller wrote biases: {s:?}"
            );
            let log = cam.emulator().requests();
            let bias_writes = log
                .iter()
                .filter(|r| r.setup[0] == 0x40 && r.setup[2] == 5)
                .count();
            assert!(
                bias_writes > 28,
                "bias writes reached the device: {bias_writes}"
            );
            assert!(log.iter().all(|r| r.outcome == RequestOutcome::Ok));
            let c = cam.counters();
            assert_eq!(c.bulk_outstanding(), 0, "{c:?}");
            println!(
                "usbfs: pipeline with the fast-and-slow controller on the usbfs camera: {} events, \
                 {} windows, {} bias writes acknowledged, {} bias requests in the device log",
                s.events, s.windows, s.bias_writes_acked, bias_writes
            );
        },
    );
}

/// Host cost at a fixed rate (constant controller): ingest and the USB side's thread, on the
/// usbfs camera (libusb's event thread) and on the emulated transport (its device thread).
#[test]
fn host_cost_on_usbfs_beside_the_emulated_transport() {
    usbfs::run("host_cost_on_usbfs_beside_the_emulated_transport", || {
        let rate = 2_000_000;
        let run = Duration::from_secs(3);
        let secs = run.as_secs_f64();
        let constant = fastslow::ControllerKind::Constant;
        let (source, _) = tee(rate);
        let cam = usbfs::plug(EmulatorConfig::default(), source);
        let builder = fastslow::runtime::Pipeline::builder().camera(CameraFilter::default());
        let (s, ingest, usb) = pipeline_cost(builder, constant, "davis346-usb", run);
        // The source follows the constant controller's biases: the cost is given at the rate that came.
        assert!(s.events > 100_000, "{s:?}");
        let c = cam.counters();
        println!(
            "usbfs: usbfs camera at {:.2} M events/s: ingest {:.0} % of a core, libusb event \
                 thread {:.0} %, {} device drops, {:.0} bulk URBs/s",
            s.events as f64 / secs / 1e6,
            100.0 * ingest.as_secs_f64() / secs,
            100.0 * usb.as_secs_f64() / secs,
            cam.emulator().dvs_dropped(),
            c.bulk_completed as f64 / (secs + 0.5 + 0.3)
        );
        let (source, _) = tee(rate);
        let builder =
            fastslow::runtime::Pipeline::builder().emulated(EmulatorConfig::default(), source);
        let (s, ingest, dev) = pipeline_cost(builder, constant, "davis346-emulat", run);
        println!(
            "usbfs: the same on the emulated transport at {:.2} M events/s: ingest {:.0} % of a \
                 core, emulated device thread {:.0} %",
            s.events as f64 / secs / 1e6,
            100.0 * ingest.as_secs_f64() / secs,
            100.0 * dev.as_secs_f64() / secs
        );
    });
}

/// The `/proc/self/task/<tid>/` directory of this process's thread named `name`.
fn thread_dir(name: &str) -> std::path::PathBuf {
    std::fs::read_dir("/proc/self/task")
        .expect("/proc/self/task")
        .flatten()
        .map(|t| t.path())
        .find(|p| std::fs::read_to_string(p.join("comm")).is_ok_and(|c| c.trim_end() == name))
        .unwrap_or_else(|| panic!("no thread named {name}"))
}

#[test]
fn the_usb_event_thread_runs_where_the_pipeline_builder_places_it() {
    usbfs::run(
        "the_usb_event_thread_runs_where_the_pipeline_builder_places_it",
        || {
            use fastslow::runtime::{Pipeline, Placements};
            let (source, _) = tee(100_000);
            let _cam = usbfs::plug(EmulatorConfig::default(), source);
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let core = cores - 1;
            let placements = Placements {
                usb_event: ThreadPlacement::realtime(core, 72),
                ..Placements::unpinned()
            };
            let p = Pipeline::builder()
                .camera(CameraFilter::default())
                .placements(placements)
                .start()
                .expect("pipeline start");
            let got = p
                .usb_event_thread_placement()
                .cloned()
                .expect("a real camera");
            let dir = thread_dir("davis346-usb");
            let status = std::fs::read_to_string(dir.join("status")).unwrap();
            let allowed = status
                .lines()
                .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
                .map(str::trim)
                .unwrap_or("")
                .to_owned();
            // Scheduling policy and real-time priority: fields 41 and 40 of stat.
            let stat = std::fs::read_to_string(dir.join("stat")).unwrap();
            let fields: Vec<&str> = stat[stat.rfind(')').unwrap() + 2..].split(' ').collect();
            let (rt_priority, policy) = (fields[37], fields[38]);
            // Only the placement is checked here; the teardown has its own tests (and under
            // heavy load the testbed's emulated kernel can starve past CANCEL_TIMEOUT).
            if let Err(e) = p.shutdown() {
                println!("usbfs: shutdown: {e}");
            }
            // Pinned where asked: the report and the kernel agree.
            assert_eq!(got.pinned_core, Some(core), "{got:?}");
            assert_eq!(allowed, core.to_string(), "{status}");
            if got.realtime {
                assert_eq!((policy, rt_priority), ("1", "72"), "{stat}");
            } else {
                // The documented fallback: normal priority, and a warning that says why.
                assert_eq!(policy, "0", "{stat}");
                assert!(
                    got.warnings
                        .iter()
                        .any(|w| w.contains("SCHED_FIFO priority 72")),
                    "{got:?}"
                );
            }
            println!(
                "usbfs: the USB event thread asked for core {core}, SCHED_FIFO 72, got {got} ({})",
                got.warnings.join("; ")
            );
        },
    );
}
