//! An emulated DAVIS346 that speaks the real USB protocol, behind the same
//! [`Transport`](crate::davis346::usb::Transport) seam as the hardware.
//!
//! - a [`RegisterFile`] with the real module/parameter map; SYSINFO answers as a DAVIS346B;
//!   every request is validated and anything a device would not accept is refused with a
//!   [`UsbError::Stall`](crate::davis346::usb::UsbError::Stall);
//! - a [`RequestLog`] of every request (setup bytes + data, outcome);
//! - bulk data from a pluggable [`EventSource`] through the wire encoder, only while the §6.3
//!   start sequence has enabled it (MUX RUN, TIMESTAMP_RUN, USB RUN, RUN_CHIP, DVS RUN), committed
//!   as full transfers plus a short one at every early-packet interval (1 ms by default), with
//!   timestamp-wrap words also when idle;
//! - bias writes forwarded to the source with [`EventSource::apply_bias`] at the camera time the
//!   write lands: camera time at the request plus [`EmulatorConfig::control_latency`];
//! - the real camera's limits in real-time pacing: a finite device FIFO
//!   ([`EmulatorConfig::device_fifo_bytes`]) drained only into the transfers the host has in
//!   flight, overflowing (and counting in the MUX DVS-drop statistic) when they are not
//!   resubmitted;
//! - fault injection ([`Faults`]): unplug at a camera time, stall on the K-th request, lose
//!   every N-th bulk transfer at the host, a span without resubmission, and any
//!   firmware/logic version through [`EmulatorConfig`];
//! - APS frames and IMU samples on request ([`EmulatorConfig::aps_frame_interval`],
//!   [`EmulatorConfig::imu_sample_interval`]) while APS RUN / the accelerometer are on;
//! - pacing ([`Pacing`]): camera time follows the host clock, or runs as fast as the consumer
//!   takes data (lossless: the device waits for free buffers instead of dropping).
//!
//! ```no_run
//! use fastslow::davis346::emulated::{EmulatorConfig, SyntheticConfig, SyntheticSource, emulate};
//! use fastslow::davis346::usb::{Driver, DriverOptions};
//!
//! let source = SyntheticSource::new(SyntheticConfig::default());
//! let (transport, _handle) = emulate(EmulatorConfig::default(), Box::new(source));
//! let mut driver = Driver::open(transport, DriverOptions::default())?;
//! driver.send_default_config()?;
//! driver.start()?;
//! # Ok::<(), fastslow::davis346::usb::DriverError>(())
//! ```
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

mod device;
mod log;
mod registers;
mod synthetic;
mod transport;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub use log::{LoggedRequest, RequestLog, RequestOutcome};
pub use registers::{Refusal, RegisterFile, SysInfo};
pub use synthetic::{MAX_RATE_HZ, SyntheticConfig, SyntheticSource};
pub use transport::EmulatedTransport;

use crate::davis346::usb::{DeviceIdentity, LinkSpeed, PRODUCT_ID_FX3, VENDOR_ID};
use crate::source::EventSource;

/// How the emulated camera's clock relates to the host's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Pacing {
    /// Camera time advances with the host clock while the timestamp generator runs, and the
    /// camera has the real one's limits: events go into a device FIFO of
    /// [`EmulatorConfig::device_fifo_bytes`], which drains only into the transfers the host
    /// has in flight ([`crate::davis346::usb::BulkConfig::transfers`]) and only while the host
    /// ring has a buffer for them to complete into. When transfers are not resubmitted
    /// ([`Faults::resubmit_stall`]) or the consumer falls behind, the FIFO fills and then
    /// drops events, counted in the MUX DVS-drop statistic as the FPGA does
    /// (`DROP_DVS_ON_TRANSFER_STALL`). (A real host's USB thread would rather complete such a
    /// transfer and drop it at the ring; that loss is injected with
    /// [`Faults::drop_transfer_every`]. Holding data back keeps the usbfs testbed, whose ring
    /// stands for the URBs the host has queued, free of unreported loss.)
    #[default]
    RealTime,
    /// Camera time advances only while data is streaming, as fast as the consumer takes it,
    /// and stops once a finite source (a replayed file) has been sent in full. The device
    /// waits for free buffers, and a pipeline fed this way waits for free stage batches
    /// ([`crate::runtime::PipelineBuilder::replay_file_paced`]), so nothing is dropped (tests,
    /// benchmarks, offline replays).
    AsFastAsPossible,
}

/// Faults to inject.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Unplug {
    /// Never.
    #[default]
    Never,
    /// When camera time reaches this many µs.
    AtCameraTimeUs(u64),
}

/// Faults the emulated camera injects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Faults {
    /// Unplug the camera (stream ends with `NoDevice`, every later request fails).
    pub unplug: Unplug,
    /// Stall the request with this index in the [`RequestLog`] (0-based, counting every
    /// request, clear-halt included).
    pub stall_request: Option<usize>,
    /// Lose every N-th committed bulk transfer at the host, as when the consumer has no free
    /// buffer: counted in the bulk stream's drop counters and reported to the consumer with the
    /// next delivered transfer ([`crate::davis346::usb::BulkBuffer::lost_before`]). `None` or
    /// `Some(0)`: never.
    pub drop_transfer_every: Option<u64>,
    /// The host stops resubmitting completed transfers from camera time `start_us` for
    /// `duration_us` (a starved USB event thread), real-time pacing only: the transfers in
    /// flight complete and are delivered, then the device FIFO fills and overflows. `None`:
    /// never.
    pub resubmit_stall: Option<ResubmitStall>,
}

/// A span of camera time during which the host resubmits no bulk transfer
/// ([`Faults::resubmit_stall`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ResubmitStall {
    /// Camera time the stall begins, µs.
    pub start_us: u64,
    /// How long it lasts, µs of camera time.
    pub duration_us: u64,
}

/// Default size of the emulated camera's device FIFO, bytes: 64 KiB, about 1.3 ms of a dense
/// DVS stream at 12 M events/s and 4.2 B/event. The protocol reference states no size for the
/// FPGA's and FX3's buffers; this is a stated assumption of the same order as a few FX3 DMA
/// buffers, small enough that a host which stops resubmitting for a few ms overflows it, as
/// the issue it models requires. Set [`EmulatorConfig::device_fifo_bytes`] for another.
pub const DEVICE_FIFO_BYTES: usize = 64 * 1024;

/// Everything configurable about the emulated camera.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EmulatorConfig {
    /// USB identity; `firmware_version` is what the driver's version gate checks.
    pub identity: DeviceIdentity,
    /// SYSINFO values; `logic_version` / `logic_patch` feed the version gate.
    pub sysinfo: SysInfo,
    /// Time a control transfer takes on the device; a bias lands this much camera time after
    /// the request (default 250 µs). In real-time pacing the request also takes this long.
    pub control_latency: Duration,
    /// Clock pacing.
    pub pacing: Pacing,
    /// Faults to inject.
    pub faults: Faults,
    /// Emit a full-array APS frame (a fixed grey ramp) this often while APS RUN is on; `None`
    /// (default): the emulated camera has no APS data.
    pub aps_frame_interval: Option<Duration>,
    /// Emit an IMU sample (fixed readings) this often while the accelerometer runs; `None`
    /// (default): no IMU data.
    pub imu_sample_interval: Option<Duration>,
    /// Bytes of encoded DVS data the device holds while no transfer is in flight to take them
    /// (real-time pacing; default [`DEVICE_FIFO_BYTES`]). Events that do not fit are dropped
    /// and counted in the MUX DVS-drop statistic.
    pub device_fifo_bytes: usize,
}

impl Default for EmulatorConfig {
    /// A DAVIS346B on FX3 firmware 6, serial `EMU00001`, SuperSpeed, real-time pacing.
    fn default() -> Self {
        Self {
            identity: DeviceIdentity {
                vendor_id: VENDOR_ID,
                product_id: PRODUCT_ID_FX3,
                serial: "EMU00001".into(),
                bus: 0,
                address: 0,
                speed: LinkSpeed::Super,
                firmware_version: 6,
            },
            sysinfo: SysInfo::default(),
            control_latency: Duration::from_micros(250),
            pacing: Pacing::RealTime,
            faults: Faults::default(),
            aps_frame_interval: None,
            imu_sample_interval: None,
            device_fifo_bytes: DEVICE_FIFO_BYTES,
        }
    }
}

/// State shared by the transport (control path), the device thread and [`EmulatorHandle`]s.
#[derive(Debug)]
struct Shared {
    /// Bits of [`device::RunFlags`].
    run_flags: AtomicU64,
    /// Early-packet interval, µs.
    early_packet_us: AtomicU64,
    /// Camera time reached by the device thread, µs.
    camera_us: AtomicU64,
    unplugged: AtomicBool,
    /// When the device was unplugged (host clock), for latency checks.
    unplugged_at: Mutex<Option<Instant>>,
    dvs_dropped: AtomicU64,
    dvs_events: AtomicU64,
    log: Mutex<RequestLog>,
}

impl Shared {
    fn unplug(&self) {
        if !self.unplugged.swap(true, Ordering::AcqRel)
            && let Ok(mut at) = self.unplugged_at.lock()
        {
            *at = Some(Instant::now());
        }
    }
}

/// An observer's handle on an emulated camera (request log, camera time, counters, unplug).
#[derive(Debug, Clone)]
pub struct EmulatorHandle {
    shared: Arc<Shared>,
}

impl EmulatorHandle {
    /// A copy of the request log so far.
    pub fn requests(&self) -> RequestLog {
        self.shared
            .log
            .lock()
            .map(|l| l.clone())
            .unwrap_or_default()
    }

    /// Camera time reached by the device, µs.
    pub fn camera_time_us(&self) -> u64 {
        self.shared.camera_us.load(Ordering::Acquire)
    }

    /// DVS events the device dropped because its FIFO was full (real-time pacing: transfers not
    /// resubmitted, or a consumer that fell behind), or because the source broke its contract.
    pub fn dvs_dropped(&self) -> u64 {
        self.shared.dvs_dropped.load(Ordering::Acquire)
    }

    /// DVS events the device has sent.
    pub fn dvs_events_sent(&self) -> u64 {
        self.shared.dvs_events.load(Ordering::Acquire)
    }

    /// Unplugs the camera now.
    pub fn unplug(&self) {
        self.shared.unplug();
    }

    /// When the camera was unplugged (host clock), if it was.
    pub fn unplugged_at(&self) -> Option<Instant> {
        self.shared.unplugged_at.lock().ok().and_then(|a| *a)
    }
}

/// Powers up an emulated DAVIS346 fed by `source`: returns the transport to give to
/// [`Driver::open`](crate::davis346::usb::Driver::open) and a handle for observing it. The
/// device thread stops when the transport is dropped.
pub fn emulate(
    config: EmulatorConfig,
    source: Box<dyn EventSource>,
) -> (EmulatedTransport, EmulatorHandle) {
    let transport = EmulatedTransport::new(config, source);
    let handle = transport.handle();
    (transport, handle)
}
