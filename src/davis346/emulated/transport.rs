//! The emulated camera's side of the [`Transport`] seam: validates and logs every request,
//! keeps the register file, and drives the device thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Sender};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle};
use std::time::Duration;

use super::device::{Command, Device, run_flags};
use super::log::{LoggedRequest, RequestOutcome};
use super::registers::{Refusal, RegisterFile};
use super::{EmulatorConfig, EmulatorHandle, Pacing, Shared};
use crate::davis346::bias::BiasAddress;
use crate::davis346::config::{
    self, ControlSetup, MAX_MULTI_RECORDS, REQUEST_TYPE_VENDOR_IN, REQUEST_TYPE_VENDOR_OUT,
    VR_FPGA_CONFIG, VR_FPGA_CONFIG_MULTIPLE, aps, dvs, imu, module, mux, usb,
};
use crate::davis346::usb::{
    BulkConfig, BulkReceiver, DeviceIdentity, Transport, UsbError, bulk_channel, clear_halt_setup,
};
use crate::source::EventSource;

/// The emulated DAVIS346 as a [`Transport`]. Made by [`super::emulate`].
pub struct EmulatedTransport {
    config: EmulatorConfig,
    registers: RegisterFile,
    shared: Arc<Shared>,
    commands: Option<Sender<Command>>,
    device: Option<JoinHandle<()>>,
    streaming: bool,
}

impl EmulatedTransport {
    /// Powers up the camera: builds the register file and starts the device thread.
    pub fn new(config: EmulatorConfig, source: Box<dyn EventSource>) -> Self {
        let registers = RegisterFile::davis346(&config.sysinfo);
        let shared = Arc::new(Shared {
            run_flags: AtomicU64::new(0),
            early_packet_us: AtomicU64::new(1000),
            camera_us: AtomicU64::new(0),
            unplugged: AtomicBool::new(false),
            unplugged_at: Mutex::new(None),
            dvs_dropped: AtomicU64::new(0),
            dvs_events: AtomicU64::new(0),
            log: Mutex::new(Vec::with_capacity(1024)),
        });
        let (tx, rx) = mpsc::channel();
        let device = Device::new(
            Arc::clone(&shared),
            source,
            rx,
            config.pacing,
            config.faults,
            (config.aps_frame_interval, config.imu_sample_interval),
            config.device_fifo_bytes,
        );
        let handle = thread::Builder::new()
            .name("davis346-emulated".into())
            .spawn(move || device.run())
            .ok();
        let mut this = Self {
            config,
            registers,
            shared,
            commands: Some(tx),
            device: handle,
            streaming: false,
        };
        this.update_derived_state();
        this
    }

    /// A handle for observing this camera.
    pub fn handle(&self) -> EmulatorHandle {
        EmulatorHandle {
            shared: Arc::clone(&self.shared),
        }
    }

    fn send(&self, c: Command) {
        if let Some(tx) = &self.commands {
            // The device thread only ends when this sender is dropped.
            let _ = tx.send(c);
        }
    }

    fn log(&self, setup: [u8; 8], data: &[u8], outcome: RequestOutcome) {
        if let Ok(mut log) = self.shared.log.lock() {
            log.push(LoggedRequest {
                setup,
                data: data.to_vec(),
                outcome,
            });
        }
    }

    /// Index the next request will have in the log.
    fn next_index(&self) -> usize {
        self.shared.log.lock().map(|l| l.len()).unwrap_or(0)
    }

    /// Refusal that precedes any validation: unplugged, or a stall injected at this index.
    fn pre_check(&self) -> Result<(), RequestOutcome> {
        if self.shared.unplugged.load(Ordering::Acquire) {
            return Err(RequestOutcome::NoDevice);
        }
        if self.config.faults.stall_request == Some(self.next_index()) {
            return Err(RequestOutcome::Stalled(Refusal::Injected.reason()));
        }
        Ok(())
    }

    fn finish(&self, setup: [u8; 8], data: &[u8], outcome: RequestOutcome) -> Result<(), UsbError> {
        self.log(setup, data, outcome);
        if self.config.pacing == Pacing::RealTime && !self.config.control_latency.is_zero() {
            thread::sleep(self.config.control_latency);
        }
        outcome.error().map_or(Ok(()), Err)
    }

    /// Camera time at which a write made now lands, µs.
    fn landing_time_us(&self) -> u64 {
        self.shared.camera_us.load(Ordering::Acquire)
            + self.config.control_latency.as_micros() as u64
    }

    /// Side effects of an accepted write on the device thread.
    fn effects(&mut self, m: u8, p: u8, value: u32, landing_us: u64) {
        if m == module::BIAS
            && let Some(bias) = BiasAddress::from_addr(p)
        {
            self.send(Command::Bias {
                t_us: landing_us,
                bias,
                word: value as u16,
            });
        }
        if (m, p) == (module::MUX, mux::TIMESTAMP_RESET) && value != 0 {
            self.send(Command::TimestampReset);
        }
    }

    /// Recomputes what the device thread reads from atomics: run flags, early-packet interval.
    fn update_derived_state(&mut self) {
        let on = |m, p| self.registers.read(m, p).unwrap_or(0) != 0;
        let mut flags = 0;
        for (bit, m, p) in [
            (run_flags::MUX_RUN, module::MUX, mux::RUN),
            (run_flags::TIMESTAMP_RUN, module::MUX, mux::TIMESTAMP_RUN),
            (run_flags::USB_RUN, module::USB, usb::RUN),
            (run_flags::CHIP_RUN, module::MUX, mux::RUN_CHIP),
            (run_flags::DVS_RUN, module::DVS, dvs::RUN),
            (run_flags::APS_RUN, module::APS, aps::RUN),
            (run_flags::IMU_RUN, module::IMU, imu::RUN_ACCELEROMETER),
        ] {
            if on(m, p) {
                flags |= bit;
            }
        }
        self.shared.run_flags.store(flags, Ordering::Release);
        let cycles = self
            .registers
            .read(module::USB, usb::EARLY_PACKET_DELAY)
            .unwrap_or(0) as u64;
        let s = &self.config.sysinfo;
        let cycles_per_ms = (s.usb_clock_mhz as u64 * s.clock_deviation as u64).max(1);
        // µs = cycles / (MHz × dev/1000); clamped to one µs-slice … 100 ms.
        let us = (cycles * 1000 / cycles_per_ms).clamp(125, 100_000);
        self.shared.early_packet_us.store(us, Ordering::Release);
    }

    fn refresh_statistics(&mut self) {
        let dropped = self.shared.dvs_dropped.load(Ordering::Acquire);
        let events = self.shared.dvs_events.load(Ordering::Acquire);
        // The emulated device loses events only where the USB FIFO is full, which the MUX
        // counts; the DVS module's own FIFO never overflows here.
        for (m, p, v) in [
            (module::MUX, mux::STATISTICS_DVS_DROPPED, dropped),
            (module::DVS, dvs::STATISTICS_EVENTS_DROPPED, 0),
            (module::DVS, dvs::STATISTICS_EVENTS_COLUMN, events),
        ] {
            self.registers.set_statistic(m, p, (v >> 32) as u32);
            self.registers.set_statistic(m, p + 1, v as u32);
        }
    }

    fn single_write(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), Refusal> {
        let value = u32::from_be_bytes(data.try_into().map_err(|_| Refusal::BadLength)?);
        let (m, p) = module_param(setup)?;
        self.registers.write(m, p, value)?;
        let landing = self.landing_time_us();
        self.effects(m, p, value, landing);
        Ok(())
    }

    fn multi_write(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), Refusal> {
        let records = setup.value as usize;
        if setup.index != 0 || records == 0 || records > MAX_MULTI_RECORDS {
            return Err(Refusal::BadMultiWrite);
        }
        if data.len() != records * config::MULTI_RECORD_BYTES {
            return Err(Refusal::BadLength);
        }
        let writes = config::parse_multi_write(data).ok_or(Refusal::BadLength)?;
        // All or nothing: validate every record before applying any.
        for w in writes {
            self.registers.check_write(w.module, w.param, w.value)?;
        }
        let landing = self.landing_time_us();
        for w in config::parse_multi_write(data).into_iter().flatten() {
            self.registers.write(w.module, w.param, w.value)?;
            self.effects(w.module, w.param, w.value, landing);
        }
        Ok(())
    }
}

fn module_param(setup: &ControlSetup) -> Result<(u8, u8), Refusal> {
    let m = u8::try_from(setup.value).map_err(|_| Refusal::UnknownModule)?;
    let p = u8::try_from(setup.index).map_err(|_| Refusal::UnknownParam)?;
    Ok((m, p))
}

fn outcome_of(r: Result<(), Refusal>) -> RequestOutcome {
    match r {
        Ok(()) => RequestOutcome::Ok,
        Err(refusal) => RequestOutcome::Stalled(refusal.reason()),
    }
}

impl Transport for EmulatedTransport {
    fn identity(&self) -> &DeviceIdentity {
        &self.config.identity
    }

    fn control_out(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), UsbError> {
        let bytes = setup.to_bytes(data.len().min(u16::MAX as usize) as u16);
        if let Err(outcome) = self.pre_check() {
            return self.finish(bytes, data, outcome);
        }
        let result = match (setup.request_type, setup.request) {
            (REQUEST_TYPE_VENDOR_OUT, VR_FPGA_CONFIG) => self.single_write(setup, data),
            (REQUEST_TYPE_VENDOR_OUT, VR_FPGA_CONFIG_MULTIPLE) => self.multi_write(setup, data),
            _ => Err(Refusal::UnknownRequest),
        };
        self.update_derived_state();
        self.finish(bytes, data, outcome_of(result))
    }

    fn control_in(&mut self, setup: &ControlSetup, buf: &mut [u8]) -> Result<usize, UsbError> {
        let bytes = setup.to_bytes(buf.len().min(u16::MAX as usize) as u16);
        if let Err(outcome) = self.pre_check() {
            return self.finish(bytes, &[], outcome).map(|_| 0);
        }
        self.refresh_statistics();
        let answer = match (setup.request_type, setup.request, buf.len()) {
            (REQUEST_TYPE_VENDOR_IN, VR_FPGA_CONFIG, 4) => {
                module_param(setup).and_then(|(m, p)| self.registers.read(m, p))
            }
            (REQUEST_TYPE_VENDOR_IN, VR_FPGA_CONFIG, _) => Err(Refusal::BadLength),
            _ => Err(Refusal::UnknownRequest),
        };
        match answer {
            Ok(value) => {
                let be = value.to_be_bytes();
                buf.copy_from_slice(&be);
                self.finish(bytes, &be, RequestOutcome::Ok).map(|_| 4)
            }
            Err(r) => self
                .finish(bytes, &[], RequestOutcome::Stalled(r.reason()))
                .map(|_| 0),
        }
    }

    fn clear_halt(&mut self, endpoint: u8) -> Result<(), UsbError> {
        let bytes = clear_halt_setup(endpoint);
        if let Err(outcome) = self.pre_check() {
            return self.finish(bytes, &[], outcome);
        }
        let outcome = if endpoint == 0x82 {
            RequestOutcome::Ok
        } else {
            RequestOutcome::Stalled("no such endpoint")
        };
        self.finish(bytes, &[], outcome)
    }

    fn start_bulk(&mut self, config: &BulkConfig) -> Result<BulkReceiver, UsbError> {
        config.validate()?;
        if self.shared.unplugged.load(Ordering::Acquire) {
            return Err(UsbError::NoDevice);
        }
        if self.streaming {
            return Err(UsbError::AlreadyStreaming);
        }
        let (sender, receiver) = bulk_channel(config.ring_buffers, config.transfer_bytes);
        self.send(Command::Attach {
            sender,
            transfer_bytes: config.transfer_bytes,
            transfers: config.transfers,
        });
        self.streaming = true;
        Ok(receiver)
    }

    fn stop_bulk(&mut self) -> Result<(), UsbError> {
        if !self.streaming {
            return Ok(());
        }
        self.streaming = false;
        let (ack_tx, ack_rx) = mpsc::sync_channel(1);
        self.send(Command::Detach(ack_tx));
        // The device thread answers within one early-packet step; bound the wait anyway.
        ack_rx
            .recv_timeout(Duration::from_secs(2))
            .map_err(|_| UsbError::Other("emulated device did not release its transfers".into()))
    }
}

impl Drop for EmulatedTransport {
    fn drop(&mut self) {
        let _ = self.stop_bulk();
        self.commands.take();
        if let Some(d) = self.device.take() {
            let _ = d.join();
        }
    }
}
