//! The driver's bounded retries: a device whose 64-bit counter's high word changes on every read
//! gives a typed error after `MAX_U64_READ_ATTEMPTS` reads, not an endless loop.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};

use fastslow::davis346::config::{ControlSetup, module, mux};
use fastslow::davis346::emulated::{EmulatorConfig, SyntheticConfig, SyntheticSource, emulate};
use fastslow::davis346::usb::{
    BulkConfig, BulkReceiver, DeviceIdentity, Driver, DriverError, DriverOptions,
    MAX_U64_READ_ATTEMPTS, StartSleeps, Transport, UsbError,
};

/// The emulated camera, except that the high word of the MUX DVS-drop counter changes on every
/// read once `flaky` is set.
struct FlakyCounter<T> {
    inner: T,
    flaky: Arc<AtomicBool>,
    high_reads: Arc<AtomicU32>,
}

impl<T: Transport> Transport for FlakyCounter<T> {
    fn identity(&self) -> &DeviceIdentity {
        self.inner.identity()
    }
    fn control_out(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), UsbError> {
        self.inner.control_out(setup, data)
    }
    fn control_in(&mut self, setup: &ControlSetup, buf: &mut [u8]) -> Result<usize, UsbError> {
        let n = self.inner.control_in(setup, buf)?;
        if self.flaky.load(Ordering::Relaxed)
            && setup.value == u16::from(module::MUX)
            && setup.index == u16::from(mux::STATISTICS_DVS_DROPPED)
        {
            let reads = self.high_reads.fetch_add(1, Ordering::Relaxed) + 1;
            buf[..4].copy_from_slice(&reads.to_be_bytes());
        }
        Ok(n)
    }
    fn clear_halt(&mut self, endpoint: u8) -> Result<(), UsbError> {
        self.inner.clear_halt(endpoint)
    }
    fn start_bulk(&mut self, config: &BulkConfig) -> Result<BulkReceiver, UsbError> {
        self.inner.start_bulk(config)
    }
    fn stop_bulk(&mut self) -> Result<(), UsbError> {
        self.inner.stop_bulk()
    }
}

#[test]
fn a_high_word_that_never_settles_is_a_typed_error() {
    let source = SyntheticSource::new(SyntheticConfig::default());
    let (transport, _handle) = emulate(EmulatorConfig::default(), Box::new(source));
    let (flaky, high_reads) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU32::new(0)),
    );
    let transport = FlakyCounter {
        inner: transport,
        flaky: flaky.clone(),
        high_reads: high_reads.clone(),
    };
    let options = DriverOptions {
        sleeps: StartSleeps::NONE,
        ..Default::default()
    };
    let mut driver = Driver::open(transport, options).unwrap();
    assert_eq!(
        driver
            .read_config_u64(module::MUX, mux::STATISTICS_DVS_DROPPED)
            .unwrap(),
        0
    );
    flaky.store(true, Ordering::Relaxed);
    let e = driver
        .read_config_u64(module::MUX, mux::STATISTICS_DVS_DROPPED)
        .unwrap_err();
    assert_eq!(
        e,
        DriverError::UnstableCounter {
            module: module::MUX,
            param: mux::STATISTICS_DVS_DROPPED,
            attempts: MAX_U64_READ_ATTEMPTS,
        }
    );
    assert_eq!(high_reads.load(Ordering::Relaxed), MAX_U64_READ_ATTEMPTS);
    assert_eq!(
        e.to_string(),
        "module 0 param 83: the high word of the 64-bit value did not settle within 8 reads \
         (limit 8)"
    );
}
