//! The driver split into its control side and its event stream: bias writes made from another
//! thread reach the emulated camera (request log, tracked biases) while the stream's thread
//! keeps consuming transfers, and the longest gap between consumed transfers stays below one
//! control transfer — where the same writes made on the stream's own thread ([`Driver`] used
//! from one thread) widen it to at least that. In the pipeline, the controller thread writes its
//! biases itself and ingest's longest gap is not widened by them.

use std::sync::Arc;
use std::time::{Duration, Instant};

use fastslow::control::ControllerKind;
use fastslow::davis346::bias::BiasAddress;
use fastslow::davis346::config::{
    ControlSetup, REQUEST_TYPE_VENDOR_OUT, VR_FPGA_CONFIG_MULTIPLE, module,
};
use fastslow::davis346::emulated::{
    EmulatedTransport, EmulatorConfig, EmulatorHandle, RequestLog, SyntheticConfig,
    SyntheticSource, emulate,
};
use fastslow::davis346::usb::{
    BulkConfig, BulkReceiver, DeviceIdentity, Driver, DriverOptions, StartSleeps, Transport,
    UsbError,
};
use fastslow::davis346::wire::Sideband;
use fastslow::runtime::{Pipeline, Placements};

/// How long a bias write (a batched 0xC2 request) takes in these tests: far longer than a
/// transfer period (1 ms early-packet interval), so a write on the stream's thread shows.
const CONTROL_LATENCY: Duration = Duration::from_millis(40);

/// Two valid RefrBp words (P-type coarse/fine), alternated.
const WORDS: [u16; 2] = [0x41ED, 0x419D];

/// The emulated camera with slow batched writes: every 0xC2 request holds the calling thread
/// for [`CONTROL_LATENCY`] before the camera sees it (the rest of the protocol at the
/// emulator's own 250 µs, so that opening and configuring stay quick).
struct SlowBatchedWrites<T>(T);

impl<T: Transport> Transport for SlowBatchedWrites<T> {
    fn identity(&self) -> &DeviceIdentity {
        self.0.identity()
    }
    fn control_out(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), UsbError> {
        if setup.request == VR_FPGA_CONFIG_MULTIPLE {
            std::thread::sleep(CONTROL_LATENCY);
        }
        self.0.control_out(setup, data)
    }
    fn control_in(&mut self, setup: &ControlSetup, buf: &mut [u8]) -> Result<usize, UsbError> {
        self.0.control_in(setup, buf)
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

type Slow = SlowBatchedWrites<EmulatedTransport>;

fn options() -> DriverOptions {
    DriverOptions {
        sleeps: StartSleeps::NONE,
        ..DriverOptions::default()
    }
}

fn slow_camera(rate_hz: u64) -> (Slow, EmulatorHandle) {
    let source = SyntheticSource::new(SyntheticConfig {
        rate_hz,
        ..SyntheticConfig::default()
    });
    let (transport, handle) = emulate(EmulatorConfig::default(), Box::new(source));
    (SlowBatchedWrites(transport), handle)
}

fn camera(rate_hz: u64) -> (Driver<Slow>, EmulatorHandle) {
    let (transport, handle) = slow_camera(rate_hz);
    let mut driver = Driver::open(transport, options()).unwrap();
    driver.send_default_config().unwrap();
    (driver, handle)
}

/// The RefrBp words of every 0xC2 (batched) write in `log`, in order.
fn batched_refrbp_words(log: &RequestLog) -> Vec<u16> {
    log.iter()
        .filter(|r| r.setup[0] == REQUEST_TYPE_VENDOR_OUT && r.setup[1] == VR_FPGA_CONFIG_MULTIPLE)
        .flat_map(|r| {
            r.data
                .chunks_exact(6)
                .filter(|rec| rec[0] == module::BIAS && rec[1] == BiasAddress::RefrBp.addr())
                .map(|rec| u32::from_be_bytes([rec[2], rec[3], rec[4], rec[5]]) as u16)
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn bias_writes_from_another_thread_do_not_stall_the_stream() {
    let (mut driver, handle) = camera(1_000_000);
    driver.start().unwrap();
    let (control, mut stream) = driver.split().unwrap();
    let control = Arc::new(control);
    let mut events = Vec::with_capacity(1 << 16);
    let mut side = Sideband::default();
    // Warm up: the stream is flowing.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(100) {
        events.clear();
        stream
            .next_events(Duration::from_millis(5), &mut events, &mut side)
            .unwrap();
    }
    let writes = 8;
    let writer = {
        let control = Arc::clone(&control);
        std::thread::spawn(move || {
            let mut took = Vec::new();
            for i in 0..writes {
                let t = Instant::now();
                control
                    .write_biases(&[(BiasAddress::RefrBp, WORDS[i % 2])])
                    .unwrap();
                took.push(t.elapsed());
            }
            took
        })
    };
    let mut last = Instant::now();
    let mut longest = Duration::ZERO;
    let mut transfers = 0u64;
    let mut decoded = 0usize;
    while !writer.is_finished() {
        events.clear();
        if let Some(n) = stream
            .next_events(Duration::from_millis(2), &mut events, &mut side)
            .unwrap()
        {
            let now = Instant::now();
            longest = longest.max(now - last);
            last = now;
            transfers += 1;
            decoded += n;
        }
    }
    let took = writer.join().unwrap();
    // Every write really held the control endpoint for a control transfer.
    assert!(took.iter().all(|t| *t >= CONTROL_LATENCY), "{took:?}");
    // Meanwhile the stream kept being consumed, never left for a control transfer's length.
    let writing: Duration = took.iter().sum();
    assert!(
        transfers as u128 >= writing.as_millis() / 4,
        "{transfers} transfers in {writing:?}"
    );
    assert!(decoded > 100_000, "{decoded} events while writing");
    assert!(
        longest < CONTROL_LATENCY,
        "longest gap between consumed transfers {longest:?} while writing"
    );
    // The device got every write, in order, and the tracked set is the last one.
    let expected: Vec<u16> = (0..writes).map(|i| WORDS[i % 2]).collect();
    assert_eq!(batched_refrbp_words(&handle.requests()), expected);
    let tracked = control.biases().unwrap();
    assert_eq!(tracked.word(BiasAddress::RefrBp), WORDS[(writes - 1) % 2]);
    assert_eq!(control.read_biases().unwrap(), tracked);
    control.stop().unwrap();
    // Stopping through the control side ends the stream once its tail is drained.
    let end = Instant::now();
    let err = loop {
        events.clear();
        match stream.next_events(Duration::from_millis(5), &mut events, &mut side) {
            Ok(_) => assert!(end.elapsed() < Duration::from_secs(5), "stream never ended"),
            Err(e) => break e,
        }
    };
    assert!(err.to_string().contains("event stream ended"), "{err}");
}

#[test]
fn the_same_writes_on_the_streams_thread_widen_its_gap() {
    // The control case: what the split avoids. One driver on one thread, a write between two
    // transfers, leaves the stream unserved for at least the control transfer.
    let (mut driver, _handle) = camera(1_000_000);
    driver.start().unwrap();
    let mut events = Vec::new();
    let mut side = Sideband::default();
    let mut last: Option<Instant> = None;
    let mut longest = Duration::ZERO;
    for i in 0..60 {
        events.clear();
        if driver
            .next_events(Duration::from_millis(5), &mut events, &mut side)
            .unwrap()
            .is_some()
        {
            let now = Instant::now();
            if let Some(l) = last {
                longest = longest.max(now - l);
            }
            last = Some(now);
        }
        if i == 30 {
            driver
                .write_biases(&[(BiasAddress::RefrBp, WORDS[0])])
                .unwrap();
        }
    }
    assert!(longest >= CONTROL_LATENCY, "{longest:?}");
    driver.stop().unwrap();
}

#[test]
fn split_before_start_is_refused() {
    let (driver, _handle) = camera(1_000);
    let Err(e) = driver.split() else {
        panic!("split of a driver that is not streaming")
    };
    assert!(e.to_string().contains("not streaming"), "{e}");
}

#[test]
fn the_pipeline_controller_writes_its_biases_while_ingest_streams() {
    // 3 M events/s is above the fast-and-slow band: the controller lowers RefrBp's rate every
    // window (the synthetic source ignores biases), so the bias path is busy.
    let (transport, emulator) = slow_camera(3_000_000);
    let mut pipeline = Pipeline::builder()
        .transport(Box::new(transport), options())
        .controller(ControllerKind::FastSlow)
        .placements(Placements::unpinned())
        .start()
        .unwrap();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(2000) {
        std::thread::sleep(Duration::from_millis(50));
        while pipeline.try_recv_match().is_some() {}
        while pipeline.try_recv_control().is_some() {}
    }
    let control = Arc::clone(pipeline.device_control());
    let report = pipeline.shutdown().unwrap();
    let log = emulator.requests();
    let tracked = control.biases().unwrap();
    assert!(!control.is_streaming());
    let s = report.stats;
    let c = &report.histograms.controller;
    let i = &report.histograms.ingest;
    assert!(s.windows >= 4, "{s:?}");
    assert!(s.bias_commands >= 3 && s.bias_writes_acked >= 3, "{s:?}");
    // The writes were made (and waited for) on the controller thread ...
    assert_eq!(c.control_transfer.count(), s.bias_commands);
    assert!(
        c.control_transfer.quantile_us(0.0) >= CONTROL_LATENCY.as_micros() as u64,
        "{}",
        c.control_transfer.summary_row()
    );
    assert!(c.window_close_to_ack.count() >= 2);
    // ... while ingest kept taking transfers: its longest gap is below one control transfer.
    assert!(
        i.transfer_gap.count() > 1000,
        "{}",
        i.transfer_gap.summary_row()
    );
    assert!(
        i.transfer_gap.max_us() < CONTROL_LATENCY.as_micros() as u64,
        "{}",
        i.transfer_gap.summary_row()
    );
    // Every batched write in the device's log came from the controller, in order, and the
    // tracked set holds the last one.
    let batched = log
        .iter()
        .filter(|r| r.setup[0] == REQUEST_TYPE_VENDOR_OUT && r.setup[1] == VR_FPGA_CONFIG_MULTIPLE)
        .count();
    assert_eq!(batched as u64, s.bias_commands);
    // The last word the device was sent for each bias is the one the control side tracks.
    let mut last = std::collections::BTreeMap::new();
    for r in log
        .iter()
        .filter(|r| r.setup[0] == REQUEST_TYPE_VENDOR_OUT && r.setup[1] == VR_FPGA_CONFIG_MULTIPLE)
    {
        for rec in r.data.chunks_exact(6) {
            assert_eq!(rec[0], module::BIAS, "{rec:?}");
            last.insert(
                rec[1],
                u32::from_be_bytes([rec[2], rec[3], rec[4], rec[5]]) as u16,
            );
        }
    }
    assert!(!last.is_empty());
    for (addr, word) in last {
        let bias = BiasAddress::from_addr(addr).unwrap();
        assert_eq!(tracked.word(bias), word, "{bias:?}");
    }
}
