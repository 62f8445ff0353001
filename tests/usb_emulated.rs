//! The driver against the emulated DAVIS346: the request log equals the protocol reference's
//! §6 sequences byte for byte, events decode back exactly, bias writes land in order, an unplug
//! ends the stream with a typed error, and the version gate refuses old firmware/logic.
//!
//! The expected requests are written out here from the reference tables (§1.6, §4.6, §6.2–§6.4),
//! not produced by the driver's own sequence code.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fastslow::davis346::bias::{BiasAddress, BiasSet};
use fastslow::davis346::emulated::{
    EmulatorConfig, Faults, Pacing, RequestOutcome, ResubmitStall, SyntheticConfig,
    SyntheticSource, Unplug, emulate,
};
use fastslow::davis346::usb::{
    BulkConfig, Driver, DriverError, DriverOptions, StartSleeps, Transport, UsbError,
};
use fastslow::davis346::wire::{Sideband, SpecialKind};
use fastslow::events::Event;
use fastslow::source::EventSource;

/// Wraps a source and records everything it produced and every bias it was told about.
struct Tee {
    inner: SyntheticSource,
    events: Arc<Mutex<Vec<Event>>>,
    biases: Arc<Mutex<Vec<(u64, BiasAddress, u16)>>>,
}

impl EventSource for Tee {
    fn produce(&mut self, until_us: u64, out: &mut Vec<Event>) -> bool {
        let start = out.len();
        let more = self.inner.produce(until_us, out);
        self.events.lock().unwrap().extend_from_slice(&out[start..]);
        more
    }
    fn apply_bias(&mut self, t_us: u64, bias: BiasAddress, word: u16) {
        self.biases.lock().unwrap().push((t_us, bias, word));
        self.inner.apply_bias(t_us, bias, word);
    }
}

type Captured = (
    Arc<Mutex<Vec<Event>>>,
    Arc<Mutex<Vec<(u64, BiasAddress, u16)>>>,
);

fn tee(rate_hz: u64) -> (Box<Tee>, Captured) {
    let events = Arc::new(Mutex::new(Vec::new()));
    let biases = Arc::new(Mutex::new(Vec::new()));
    let src = Tee {
        inner: SyntheticSource::new(SyntheticConfig {
            rate_hz,
            ..Default::default()
        }),
        events: Arc::clone(&events),
        biases: Arc::clone(&biases),
    };
    (Box::new(src), (events, biases))
}

fn fast_config() -> EmulatorConfig {
    EmulatorConfig {
        pacing: Pacing::AsFastAsPossible,
        ..Default::default()
    }
}

// ---- the expected request sequences, from the reference tables ----

/// One expected request: setup bytes and (for OUT) payload.
type Req = ([u8; 8], Vec<u8>);

fn read(m: u8, p: u8) -> Req {
    ([0xC0, 0xBF, m, 0, p, 0, 4, 0], Vec::new())
}

fn write(m: u8, p: u8, v: u32) -> Req {
    ([0x40, 0xBF, m, 0, p, 0, 4, 0], v.to_be_bytes().to_vec())
}

/// §6.1 step 5–6: version gate (6/0, 6/7), then the §1.6 table in order.
fn expected_open() -> Vec<Req> {
    let mut r = vec![read(6, 0), read(6, 7)];
    for p in 1..=6 {
        r.push(read(6, p));
    }
    for p in [10, 30, 40, 50, 60, 80, 0, 1, 2] {
        r.push(read(1, p));
    }
    for p in [3, 6, 0, 1, 2] {
        r.push(read(2, p));
    }
    r.extend([read(3, 0), read(3, 1), read(4, 10), read(0, 80)]);
    r
}

/// §4.6 libcaer words in §6.2 address order.
const LIBCAER_BIASES: [(u8, u32); 28] = [
    (0, 0x019B),
    (1, 0x0195),
    (2, 0x01E0),
    (3, 0x01C1),
    (4, 0x01D5),
    (8, 0x5A4F),
    (9, 0x7D7E),
    (10, 0x427F),
    (11, 0x5FFF),
    (12, 0x401F),
    (13, 0x690F),
    (14, 0x23AD),
    (15, 0x110D),
    (16, 0x419D),
    (17, 0x614D),
    (18, 0x6DBF),
    (19, 0x514D),
    (20, 0x001F),
    (21, 0x63CD),
    (22, 0x531F),
    (23, 0x65BF),
    (24, 0x450D),
    (25, 0x798D),
    (26, 0x5FFF),
    (27, 0x5FFF),
    (34, 0x5FEF),
    (35, 0x8410),
    (36, 0x8410),
];

/// §6.2 for the emulated DAVIS346B: 346 × 260, all DVS filters, global shutter, MPU-6050,
/// generator, clocks logic 104 / ADC 104 / USB 80 MHz, deviation 1000.
fn expected_default_config() -> Vec<Req> {
    let mut r: Vec<Req> = LIBCAER_BIASES
        .iter()
        .map(|&(a, v)| write(5, a, v))
        .collect();
    for p in 128..=135 {
        r.push(write(5, p, 0));
    }
    r.extend([
        write(5, 136, 1),
        write(5, 137, 0),
        write(5, 138, 1),
        write(5, 140, 0),
        write(5, 141, 0),
        write(5, 143, 1),
        write(5, 144, 0),
    ]);
    r.extend([
        write(0, 4, 1),
        write(0, 5, 1),
        write(1, 4, 0),
        write(1, 5, 0),
    ]);
    for n in 0..8u8 {
        r.push(write(1, 11 + 2 * n, 260));
        r.push(write(1, 12 + 2 * n, 346));
    }
    r.extend([
        write(1, 31, 1),
        write(1, 32, 8),
        write(1, 33, 0),
        write(1, 34, 1),
    ]);
    r.extend([
        write(1, 41, 0),
        write(1, 42, 0),
        write(1, 43, 345),
        write(1, 44, 259),
    ]);
    r.extend([write(1, 51, 0), write(1, 52, 5)]);
    r.extend([write(1, 61, 0), write(1, 62, 0), write(1, 63, 0)]);
    r.extend([write(2, 5, 1), write(5, 142, 1), write(2, 7, 1)]);
    r.extend([
        write(2, 8, 0),
        write(2, 9, 0),
        write(2, 10, 345),
        write(2, 11, 259),
    ]);
    r.extend([write(2, 12, 4000 * 104), write(2, 13, 40_000 * 104)]);
    r.extend([
        write(3, 5, 0),
        write(3, 6, 1),
        write(3, 7, 1),
        write(3, 10, 1),
    ]);
    r.extend([
        write(4, 1, 0),
        write(4, 2, 0),
        write(4, 3, 1),
        write(4, 4, 1),
        write(4, 5, 10 * 104),
    ]);
    r.extend([
        write(4, 11, 0),
        write(4, 12, 1),
        write(4, 13, 10 * 104),
        write(4, 14, 5 * 104),
        write(4, 15, 0),
        write(4, 16, 0),
    ]);
    r.push(write(9, 1, 8 * 125 * 80));
    r
}

/// §6.3 step 1 / §6.4 steps 1–2.
fn expected_shutdown() -> Vec<Req> {
    vec![
        write(1, 3, 0),
        write(2, 4, 0),
        write(3, 2, 0),
        write(3, 3, 0),
        write(3, 4, 0),
        write(4, 0, 0),
        write(0, 0, 0),
        write(0, 1, 0),
        write(9, 0, 0),
        write(0, 3, 0),
    ]
}

/// §6.3 steps 1–7 (the bulk submission and sleeps leave no request).
fn expected_start() -> Vec<Req> {
    let mut r = expected_shutdown();
    r.push(([0x02, 0x01, 0x00, 0x00, 0x82, 0x00, 0x00, 0x00], Vec::new()));
    r.push(write(0, 3, 1));
    r.extend([write(9, 0, 1), write(0, 1, 1), write(0, 0, 1)]);
    r.extend([
        write(1, 3, 1),
        write(2, 4, 1),
        write(3, 2, 1),
        write(3, 3, 1),
        write(3, 4, 1),
        write(4, 0, 1),
    ]);
    r
}

fn logged(handle: &fastslow::davis346::emulated::EmulatorHandle) -> Vec<Req> {
    handle
        .requests()
        .into_iter()
        .map(|r| {
            assert_eq!(
                r.outcome,
                RequestOutcome::Ok,
                "request {:02x?} refused",
                r.setup
            );
            let data = if r.is_in() { Vec::new() } else { r.data };
            (r.setup, data)
        })
        .collect()
}

fn assert_same_requests(got: &[Req], want: &[Req]) {
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(g, w, "request {i} differs");
    }
    assert_eq!(got.len(), want.len(), "request count");
}

#[test]
fn start_sleeps_default_to_the_specification() {
    let s = DriverOptions::default().sleeps;
    assert_eq!(s.drain, Duration::from_millis(10));
    assert_eq!(s.chip_settle, Duration::from_millis(200));
    assert_eq!(s.run_settle, Duration::from_millis(50));
    assert_eq!(s, StartSleeps::SPEC);
}

#[test]
fn full_session_matches_the_specification() {
    let (source, (produced, applied)) = tee(10_000_000);
    let (transport, handle) = emulate(fast_config(), source);
    let mut driver = Driver::open(transport, DriverOptions::default()).unwrap();
    assert_eq!(driver.info().chip_id, 5);
    assert_eq!(
        (driver.info().dvs_columns, driver.info().dvs_rows),
        (346, 260)
    );
    driver.send_default_config().unwrap();
    assert_eq!(driver.biases(), Some(BiasSet::libcaer_defaults()));

    let t0 = Instant::now();
    driver.start().unwrap();
    assert!(
        t0.elapsed() >= Duration::from_millis(260),
        "spec sleeps were skipped"
    );

    let (refr, on, off) = (0x41ED_u16, 0x62DF_u16, 0x2E1F_u16);
    let mut events = Vec::with_capacity(1 << 21);
    let mut side = Sideband::default();
    let (mut wrote_one, mut wrote_batch) = (false, false);
    while events.len() < 1_200_000 {
        driver
            .next_events(Duration::from_secs(5), &mut events, &mut side)
            .unwrap()
            .expect("a transfer within 5 s");
        if !wrote_one && events.len() >= 300_000 {
            driver.write_bias(BiasAddress::RefrBp, refr).unwrap();
            wrote_one = true;
        }
        if !wrote_batch && events.len() >= 600_000 {
            driver
                .write_biases(&[(BiasAddress::OnBn, on), (BiasAddress::OffBn, off)])
                .unwrap();
            wrote_batch = true;
        }
    }
    driver.stop().unwrap();

    // Requests, byte for byte.
    let mut want = expected_open();
    want.extend(expected_default_config());
    want.extend(expected_start());
    want.push(write(5, 16, refr as u32));
    let mut multi = vec![5, 11];
    multi.extend((on as u32).to_be_bytes());
    multi.extend([5, 12]);
    multi.extend((off as u32).to_be_bytes());
    want.push(([0x40, 0xC2, 0x02, 0x00, 0x00, 0x00, 0x0C, 0x00], multi));
    want.extend(expected_shutdown());
    assert_same_requests(&logged(&handle), &want);

    // Events decode back exactly: what arrived is a prefix of what the source produced.
    let produced = produced.lock().unwrap();
    assert!(events.len() >= 1_000_000);
    assert_eq!(events[..], produced[..events.len()]);
    assert!(
        driver.decode_stats().wraps >= 3,
        "stream crossed timestamp wraps"
    );
    assert_eq!(driver.decode_stats().dropped_total(), 0);
    assert_eq!(driver.bulk_stats(), None);

    // Bias writes reach the source in order, the batch at one landing time.
    let applied = applied.lock().unwrap();
    let words: Vec<(BiasAddress, u16)> = applied.iter().map(|&(_, b, w)| (b, w)).collect();
    let mut want_words: Vec<(BiasAddress, u16)> = BiasSet::libcaer_defaults().iter().collect();
    want_words.extend([
        (BiasAddress::RefrBp, refr),
        (BiasAddress::OnBn, on),
        (BiasAddress::OffBn, off),
    ]);
    assert_eq!(words, want_words);
    let n = applied.len();
    assert!(applied.windows(2).all(|w| w[0].0 <= w[1].0));
    assert_eq!(applied[n - 1].0, applied[n - 2].0);
    assert!(
        applied[n - 3].0 > 0,
        "mid-stream writes land at stream time"
    );

    let tracked = driver.biases().unwrap();
    assert_eq!(tracked.word(BiasAddress::RefrBp), refr);
    assert_eq!(tracked.word(BiasAddress::OnBn), on);
    assert_eq!(tracked.word(BiasAddress::OffBn), off);
}

fn no_sleep_options() -> DriverOptions {
    DriverOptions {
        sleeps: StartSleeps::NONE,
        ..Default::default()
    }
}

#[test]
fn unplug_mid_stream_ends_the_stream_with_a_typed_error() {
    let (source, _) = tee(1_000_000);
    let config = EmulatorConfig {
        faults: Faults {
            unplug: Unplug::AtCameraTimeUs(150_000),
            ..Default::default()
        },
        ..Default::default() // real-time pacing
    };
    let (transport, handle) = emulate(config, source);
    let mut driver = Driver::open(transport, no_sleep_options()).unwrap();
    driver.send_default_config().unwrap();
    driver.start().unwrap();
    let mut events = Vec::new();
    let mut side = Sideband::default();
    let err = loop {
        match driver.next_events(Duration::from_secs(2), &mut events, &mut side) {
            Ok(Some(_)) => {}
            Ok(None) => panic!("stream neither delivered nor ended within 2 s"),
            Err(e) => break e,
        }
    };
    let seen = Instant::now();
    assert_eq!(err, DriverError::StreamEnded(UsbError::NoDevice));
    let latency = seen - handle.unplugged_at().expect("unplugged");
    // One early-packet period is 1 ms; allow for scheduling on a loaded machine.
    assert!(
        latency < Duration::from_millis(20),
        "error after {latency:?}"
    );
    assert!(!events.is_empty());
    assert!(events.last().unwrap().t_us < 150_000);
    // The camera is gone for control requests too, and stop still tears down.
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
    assert!(driver.stop().is_err());
    assert!(!driver.is_streaming());
}

fn open_with(config: EmulatorConfig) -> Result<(), DriverError> {
    let (source, _) = tee(0);
    let (transport, _) = emulate(config, source);
    Driver::open(transport, no_sleep_options()).map(|_| ())
}

#[test]
fn version_gate_refuses_old_firmware_and_logic() {
    let mut old_fw = EmulatorConfig::default();
    old_fw.identity.firmware_version = 5;
    assert_eq!(
        open_with(old_fw).unwrap_err().to_string(),
        "camera EMU00001: firmware version 5 found, 6 or newer (FX3) required; \
         update the camera with iniVation's Flashy tool"
    );
    let mut old_logic = EmulatorConfig::default();
    old_logic.sysinfo.logic_version = 17;
    assert_eq!(
        open_with(old_logic).unwrap_err().to_string(),
        "camera EMU00001: logic (FPGA) version 17 found, exactly 18 required; \
         update the camera with iniVation's Flashy tool"
    );
    let mut no_patch = EmulatorConfig::default();
    no_patch.sysinfo.logic_patch = 0;
    assert_eq!(
        open_with(no_patch).unwrap_err().to_string(),
        "camera EMU00001: logic patch level 0 found, 1 or newer required; \
         update the camera with iniVation's Flashy tool"
    );
    let mut newer_fw = EmulatorConfig::default();
    newer_fw.identity.firmware_version = 7;
    assert!(open_with(newer_fw).is_ok());
}

#[test]
fn failed_bias_write_keeps_the_tracked_words() {
    let stall_at = expected_open().len() + expected_default_config().len();
    let config = EmulatorConfig {
        faults: Faults {
            stall_request: Some(stall_at),
            ..Default::default()
        },
        ..fast_config()
    };
    let (source, (_, applied)) = tee(0);
    let (transport, handle) = emulate(config, source);
    let mut driver = Driver::open(transport, no_sleep_options()).unwrap();
    driver.send_default_config().unwrap();
    let before = driver.biases().unwrap();
    let e = driver.write_bias(BiasAddress::RefrBp, 0x41ED).unwrap_err();
    assert!(matches!(
        e,
        DriverError::Control {
            source: UsbError::Stall,
            module: 5,
            param: 16,
            ..
        }
    ));
    assert_eq!(driver.biases(), Some(before));
    // A word of the wrong sex is refused before it is sent.
    assert!(matches!(
        driver.write_bias(BiasAddress::RefrBp, 0x41EF),
        Err(DriverError::Bias(_))
    ));
    assert_eq!(handle.requests().len(), stall_at + 1);
    // The next write goes through and is tracked; the device holds it.
    driver.write_bias(BiasAddress::RefrBp, 0x41ED).unwrap();
    assert_eq!(driver.biases().unwrap().word(BiasAddress::RefrBp), 0x41ED);
    assert_eq!(
        driver.read_biases().unwrap().word(BiasAddress::RefrBp),
        0x41ED
    );
    // Nothing is streaming, so no camera time passes: the write is pending at the device
    // until its landing time (250 µs of camera time) is reached.
    assert_eq!(applied.lock().unwrap().len(), 0);
}

#[test]
fn device_drop_counters_count_what_a_slow_consumer_lost() {
    let (source, _) = tee(2_000_000);
    let (transport, handle) = emulate(EmulatorConfig::default(), source);
    let options = DriverOptions {
        bulk: BulkConfig {
            transfers: 4,
            transfer_bytes: 4096,
            ring_buffers: 4,
            ..Default::default()
        },
        ..no_sleep_options()
    };
    let mut driver = Driver::open(transport, options).unwrap();
    driver.send_default_config().unwrap();
    driver.start().unwrap();
    std::thread::sleep(Duration::from_millis(100)); // nobody reads: the ring fills
    let host = driver.bulk_stats().unwrap();
    driver.stop().unwrap();
    let drops = driver.device_drops().unwrap();
    assert!(handle.dvs_dropped() > 0);
    assert_eq!(drops.mux_dvs_dropped, Some(handle.dvs_dropped()));
    assert_eq!(
        drops.dvs_dropped,
        Some(0),
        "the USB FIFO overflowed, not the DVS FIFO"
    );
    assert_eq!(drops.extinput_dropped, Some(0));
    // The data the ring could not take waited in the camera; nothing was lost at the host.
    assert_eq!(host.dropped_transfers, 0, "{host:?}");
}

#[test]
fn device_drop_counters_count_what_the_fifo_lost_while_nothing_was_resubmitted() {
    let (source, _) = tee(2_000_000);
    let config = EmulatorConfig {
        faults: Faults {
            resubmit_stall: Some(ResubmitStall {
                start_us: 0,
                duration_us: 10_000_000,
            }),
            ..Faults::default()
        },
        ..EmulatorConfig::default()
    };
    let (transport, handle) = emulate(config, source);
    let options = DriverOptions {
        bulk: BulkConfig {
            transfers: 4,
            transfer_bytes: 4096,
            ring_buffers: 64,
            ..Default::default()
        },
        ..no_sleep_options()
    };
    let mut driver = Driver::open(transport, options).unwrap();
    driver.send_default_config().unwrap();
    driver.start().unwrap();
    let (mut events, mut side) = (Vec::new(), Sideband::default());
    let t0 = Instant::now();
    let mut transfers = 0;
    while t0.elapsed() < Duration::from_millis(100) {
        if driver
            .next_events(Duration::from_millis(5), &mut events, &mut side)
            .unwrap()
            .is_some()
        {
            transfers += 1;
        }
    }
    driver.stop().unwrap();
    // Only the four transfers in flight reached the host; the rest overflowed the camera.
    assert_eq!(transfers, 4);
    let host = driver.bulk_stats();
    assert_eq!(host, None, "stopped");
    let drops = driver.device_drops().unwrap();
    assert!(handle.dvs_dropped() > 100_000, "{}", handle.dvs_dropped());
    assert_eq!(drops.mux_dvs_dropped, Some(handle.dvs_dropped()));
    assert_eq!(
        drops.dvs_dropped,
        Some(0),
        "the USB FIFO overflowed, not the DVS FIFO"
    );
    assert_eq!(drops.extinput_dropped, Some(0));
}

#[test]
fn reset_timestamps_sends_the_impulse_and_the_stream_reports_the_reset() {
    let (source, _) = tee(2_000_000);
    let (transport, handle) = emulate(fast_config(), source);
    let mut driver = Driver::open(transport, no_sleep_options()).unwrap();
    driver.send_default_config().unwrap();
    driver.start().unwrap();
    let (mut events, mut side) = (Vec::new(), Sideband::default());
    while events.len() < 200_000 {
        driver
            .next_events(Duration::from_secs(5), &mut events, &mut side)
            .unwrap()
            .expect("a transfer within 5 s");
    }
    assert!(
        side.specials.is_empty(),
        "no special event before the reset: {:?}",
        side.specials
    );
    let before = events.last().unwrap().t_us;
    let requests_before = logged(&handle).len();
    driver.reset_timestamps().unwrap();
    // §6.6: one 0xC2 request (wValue = 2 records, wLength = 12) of two 6-byte records
    // [module, param, value big-endian]: (MUX 0, TIMESTAMP_RESET 2) = 1, then = 0.
    let log = logged(&handle);
    assert_eq!(log.len(), requests_before + 1);
    assert_eq!(
        log[requests_before],
        (
            [0x40, 0xC2, 0x02, 0x00, 0x00, 0x00, 0x0C, 0x00],
            vec![0, 2, 0, 0, 0, 1, 0, 2, 0, 0, 0, 0]
        )
    );
    // The device resets its timer: the stream carries a timestamp-reset special event, at or
    // after the last time seen before the request, and (monotonic time base) time continues.
    let t0 = Instant::now();
    let reset = loop {
        let from = events.len();
        driver
            .next_events(Duration::from_secs(5), &mut events, &mut side)
            .unwrap()
            .expect("a transfer within 5 s");
        assert!(events[from..].iter().all(|e| e.t_us >= before));
        if let Some(s) = side
            .specials
            .iter()
            .find(|s| s.kind == SpecialKind::TimestampReset)
        {
            break *s;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "no reset event");
    };
    assert!(reset.t_us >= before, "{} < {before}", reset.t_us);
    driver.stop().unwrap();
}

/// The emulated transport, except that reads of `(module, param)` pairs in the script return
/// the scripted values (in order) and every such read is logged.
struct Scripted {
    inner: Box<dyn Transport>,
    script: Vec<((u8, u8), u32)>,
    reads: Arc<Mutex<Vec<(u8, u8)>>>,
}

impl Transport for Scripted {
    fn identity(&self) -> &fastslow::davis346::usb::DeviceIdentity {
        self.inner.identity()
    }
    fn control_out(
        &mut self,
        setup: &fastslow::davis346::config::ControlSetup,
        data: &[u8],
    ) -> Result<(), UsbError> {
        self.inner.control_out(setup, data)
    }
    fn control_in(
        &mut self,
        setup: &fastslow::davis346::config::ControlSetup,
        buf: &mut [u8],
    ) -> Result<usize, UsbError> {
        let key = (setup.value as u8, setup.index as u8);
        if let Some(i) = self.script.iter().position(|(k, _)| *k == key) {
            let (_, v) = self.script.remove(i);
            self.reads.lock().unwrap().push(key);
            buf[..4].copy_from_slice(&v.to_be_bytes());
            return Ok(4);
        }
        self.inner.control_in(setup, buf)
    }
    fn clear_halt(&mut self, endpoint: u8) -> Result<(), UsbError> {
        self.inner.clear_halt(endpoint)
    }
    fn start_bulk(
        &mut self,
        config: &BulkConfig,
    ) -> Result<fastslow::davis346::usb::BulkReceiver, UsbError> {
        self.inner.start_bulk(config)
    }
    fn stop_bulk(&mut self) -> Result<(), UsbError> {
        self.inner.stop_bulk()
    }
}

#[test]
fn read_config_u64_joins_high_and_low_words_and_rereads_a_moving_high_word() {
    // Module 0 (MUX), statistics at 81 (high word) and 82 (low word).
    let (m, hi, lo) = (0u8, 81u8, 82u8);
    // The high word moves from 1 to 2 while the low word is read (the counter carried): the
    // driver must re-read the low word and return 2·2^32 + 5, not 1·2^32 + 0xFFFF_FFFF.
    let script = vec![
        ((m, hi), 1),
        ((m, lo), 0xFFFF_FFFF),
        ((m, hi), 2),
        ((m, lo), 5),
        ((m, hi), 2),
        ((m, hi), 7),
        ((m, lo), 9),
        ((m, hi), 7),
    ];
    let reads = Arc::new(Mutex::new(Vec::new()));
    let (source, _) = tee(1_000_000);
    let (transport, _handle) = emulate(fast_config(), source);
    // Opening never reads 81/82, so the script is untouched until the calls below.
    let mut driver = Driver::open(
        Box::new(Scripted {
            inner: Box::new(transport),
            script,
            reads: reads.clone(),
        }),
        no_sleep_options(),
    )
    .unwrap();
    assert!(reads.lock().unwrap().is_empty(), "opening read 81/82");
    assert_eq!(driver.read_config_u64(m, hi).unwrap(), (2 << 32) | 5);
    assert_eq!(
        *reads.lock().unwrap(),
        [(m, hi), (m, lo), (m, hi), (m, lo), (m, hi)]
    );
    reads.lock().unwrap().clear();
    // A stable high word: three reads.
    assert_eq!(driver.read_config_u64(m, hi).unwrap(), (7 << 32) | 9);
    assert_eq!(*reads.lock().unwrap(), [(m, hi), (m, lo), (m, hi)]);
    // Unscripted, on the emulator: a counter that is 0 reads as 0.
    assert_eq!(driver.read_config_u64(m, hi).unwrap(), 0);
}
