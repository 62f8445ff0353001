//! The DAVIS346 driver, written once above the [`Transport`] seam.
//!
//! Open → (optionally) [`Driver::send_default_config`] → [`Driver::start`] → a loop of
//! [`Driver::next_transfer`] with bias writes in between → [`Driver::stop`]. The driver runs on
//! one thread; bulk transfers keep completing on the transport's own thread while a control
//! request (a bias write) is in progress, and wait in the recycled-buffer ring.
//!
//! A multi-threaded host [`Driver::split`]s a streaming driver, the way an audio API separates
//! a device from its stream: a [`DeviceControl`] (EP0: bias writes with write-through tracking,
//! statistics reads, stop; `Send + Sync`) for the thread that decides biases, and an
//! [`EventStream`] (bulk transfers and the decoder) for the thread that consumes events. The
//! stream's thread then never waits on a control transfer, and a bias write never waits for the
//! stream's thread to look for it.
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread;
use std::time::Duration;

use thiserror::Error;

use super::error::UsbError;
use super::info::{
    DeviceInfo, INFO_READS, REQUIRED_FIRMWARE_FX2, REQUIRED_FIRMWARE_FX3, REQUIRED_LOGIC_PATCH,
    REQUIRED_LOGIC_VERSION,
};
use super::sequences::{self, Producers};
use super::stream::{BulkBuffer, BulkReceiver, BulkStats};
use super::transport::{BulkConfig, DeviceIdentity, Transport};
use crate::davis346::bias::{BiasAddress, BiasError, BiasSet, BiasValue, bias_write};
use crate::davis346::config::{
    self, ConfigError, ConfigWrite, MAX_MULTI_PAYLOAD_BYTES, MAX_MULTI_RECORDS, dvs, module, mux,
    sysinfo,
};
use crate::davis346::wire::{DecodeStats, Decoder, DecoderConfig, ImuType, Sideband, StreamGap};
use crate::events::Event;

/// The sleeps of the §6.3 start sequence. The defaults are the specification's; shorten them
/// only for an emulated camera (a real chip needs them to drain buffers and settle biases).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StartSleeps {
    /// After switching everything off, before the clear-halt (FPGA buffers drain): 10 ms.
    pub drain: Duration,
    /// After MUX RUN_CHIP = 1 (biases settle): 200 ms.
    pub chip_settle: Duration,
    /// After USB RUN, TIMESTAMP_RUN, MUX RUN = 1: 50 ms.
    pub run_settle: Duration,
}

impl StartSleeps {
    /// The specification's sleeps: 10 ms, 200 ms, 50 ms.
    pub const SPEC: StartSleeps = StartSleeps {
        drain: Duration::from_millis(10),
        chip_settle: Duration::from_millis(200),
        run_settle: Duration::from_millis(50),
    };
    /// No sleeps at all (emulated camera only).
    pub const NONE: StartSleeps = StartSleeps {
        drain: Duration::ZERO,
        chip_settle: Duration::ZERO,
        run_settle: Duration::ZERO,
    };
}

impl Default for StartSleeps {
    fn default() -> Self {
        Self::SPEC
    }
}

/// How the driver runs the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriverOptions {
    /// Start-sequence sleeps ([`StartSleeps::SPEC`] by default).
    pub sleeps: StartSleeps,
    /// Bulk stream sizes.
    pub bulk: BulkConfig,
    /// Producers switched on by [`Driver::start`].
    pub producers: Producers,
    /// Biases sent by [`Driver::send_default_config`] (libcaer's defaults, §6.2).
    pub biases: BiasSet,
    /// Keep a journal of successful bias writes with their device time (for recording).
    pub journal_bias_writes: bool,
}

impl Default for DriverOptions {
    fn default() -> Self {
        Self {
            sleeps: StartSleeps::SPEC,
            bulk: BulkConfig::default(),
            producers: Producers::default(),
            biases: BiasSet::libcaer_defaults(),
            journal_bias_writes: false,
        }
    }
}

/// Which version check refused a camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VersionComponent {
    /// FX2/FX3 firmware (`bcdDevice` low byte).
    Firmware,
    /// FPGA logic version (SYSINFO 0).
    Logic,
    /// FPGA logic patch level (SYSINFO 7).
    LogicPatch,
}

impl core::fmt::Display for VersionComponent {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            VersionComponent::Firmware => "firmware version",
            VersionComponent::Logic => "logic (FPGA) version",
            VersionComponent::LogicPatch => "logic patch level",
        })
    }
}

/// Most reads of a 64-bit statistic's high word in [`Driver::read_config_u64`]. The high word
/// of a counter changes once per 2³² increments, so a second read almost always agrees; eight
/// allow for a carry between reads several times over, and a device whose high word changes on
/// every read is faulty rather than busy.
pub const MAX_U64_READ_ATTEMPTS: u32 = 8;

/// Why a driver operation failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DriverError {
    /// A control request failed.
    #[error("{direction} of module {module} param {param} failed: {source}")]
    Control {
        /// "write" or "read".
        direction: &'static str,
        /// Module address.
        module: u8,
        /// Parameter address.
        param: u8,
        /// The USB failure.
        source: UsbError,
    },
    /// A batched (0xC2) write failed.
    #[error("batched write of {records} parameters failed: {source}")]
    MultiWrite {
        /// Records in the request.
        records: usize,
        /// The USB failure.
        source: UsbError,
    },
    /// Any other USB failure (clear-halt, starting or stopping the bulk stream).
    #[error("{0}")]
    Usb(#[from] UsbError),
    /// The camera's firmware or logic is not the version this driver speaks.
    #[error(
        "camera {serial}: {component} {found} found, {required} required; update the camera with iniVation's Flashy tool"
    )]
    VersionMismatch {
        /// Serial number of the refused camera.
        serial: String,
        /// What was checked.
        component: VersionComponent,
        /// The version the camera reported.
        found: u32,
        /// What is required, in words ("6 or newer", "exactly 18").
        required: String,
    },
    /// A read answered with a wrong length.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// A bias word was refused before it was sent.
    #[error("{0}")]
    Bias(#[from] BiasError),
    /// The bulk stream ended (unplug, stall, transfer error).
    #[error("event stream ended: {0}")]
    StreamEnded(UsbError),
    /// A 64-bit statistic's high word kept changing between reads.
    #[error(
        "module {module} param {param}: the high word of the 64-bit value did not settle \
         within {attempts} reads (limit {MAX_U64_READ_ATTEMPTS})"
    )]
    UnstableCounter {
        /// Module address.
        module: u8,
        /// Parameter address of the high word.
        param: u8,
        /// Reads of the high word made.
        attempts: u32,
    },
    /// Data was asked for while not streaming.
    #[error("the camera is not streaming (call start first)")]
    NotStreaming,
    /// `start` while already streaming.
    #[error("the camera is already streaming")]
    AlreadyStreaming,
}

/// A bias write the device acknowledged, with the device time at which it was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BiasWritten {
    /// Device time (µs) of the latest decoded data when the write was sent.
    pub t_us: u64,
    /// The bias.
    pub bias: BiasAddress,
    /// The word now held by the device.
    pub word: u16,
}

/// Device-side drop counters (64-bit, read with the §2.5 protocol). `None` where the camera
/// reports no statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct DeviceDrops {
    /// External-input events dropped on a full FIFO (MUX 81/82).
    pub extinput_dropped: Option<u64>,
    /// DVS events dropped by the MUX on a full FIFO (MUX 83/84).
    pub mux_dvs_dropped: Option<u64>,
    /// DVS events dropped by the DVS module (DVS 85/86).
    pub dvs_dropped: Option<u64>,
}

/// One received bulk transfer. Read its [`bytes`](Transfer::bytes) and [`gap`](Transfer::gap),
/// then [`decode`](Transfer::decode) it (or drop it); the buffer goes back to the ring on drop.
pub struct Transfer<'a> {
    buf: Option<BulkBuffer>,
    gap: Option<StreamGap>,
    rx: &'a mut BulkReceiver,
    dec: &'a mut Decoding,
}

impl Transfer<'_> {
    /// The raw bytes of the transfer (16-bit little-endian words).
    pub fn bytes(&self) -> &[u8] {
        self.buf.as_ref().map_or(&[], |b| b.bytes())
    }

    /// What the host lost just before this transfer (transfers it had no free buffer for),
    /// with the arrival-time difference across the gap; `None` when nothing was lost.
    pub fn gap(&self) -> Option<StreamGap> {
        self.gap
    }

    /// When the transfer completed, µs on the transport's clock (see
    /// [`BulkBuffer::arrival_us`]).
    pub fn arrival_us(&self) -> u64 {
        self.buf.as_ref().map_or(0, |b| b.arrival_us())
    }

    /// Decodes the transfer with the stream's decoder (state carries across transfers): events
    /// are appended to `events`, everything else to `side`. Returns the events appended. After
    /// a [`gap`](Transfer::gap) the decoder first resynchronises its time base
    /// ([`Decoder::note_loss`]).
    pub fn decode(mut self, events: &mut Vec<Event>, side: &mut Sideband) -> usize {
        if let Some(gap) = self.gap.take() {
            self.dec.decoder.note_loss(gap);
        }
        match self.buf.take() {
            Some(buf) => {
                let n = self.dec.decoder.decode(buf.bytes(), events, side);
                self.rx.recycle(buf);
                self.dec.publish_time();
                n
            }
            None => 0,
        }
    }
}

impl Drop for Transfer<'_> {
    fn drop(&mut self) {
        // A transfer dropped undecoded is a gap for the decoder too.
        if let Some(buf) = self.buf.as_ref() {
            let mut gap = self.gap.take().unwrap_or_default();
            gap.transfers += 1;
            gap.bytes += buf.bytes().len() as u64;
            self.dec.decoder.note_loss(gap);
        } else if let Some(gap) = self.gap.take() {
            self.dec.decoder.note_loss(gap);
        }
        if let Some(buf) = self.buf.take() {
            self.rx.recycle(buf);
        }
    }
}

/// The decoding side shared by [`Driver`] and [`EventStream`]: the decoder, the arrival time of
/// the latest transfer, and the device clock published for the control side's bias journal.
struct Decoding {
    decoder: Decoder,
    /// Arrival time of the latest received transfer, µs (for the gap estimate after a loss).
    last_arrival_us: u64,
    /// Device time of the latest decoded data, µs, for [`DeviceControl`] on another thread.
    clock: Arc<AtomicU64>,
}

impl Decoding {
    fn publish_time(&self) {
        self.clock.store(self.decoder.time_us(), Ordering::Relaxed);
    }

    /// The next transfer from `rx`, waiting up to `timeout`.
    fn next<'a>(
        &'a mut self,
        rx: &'a mut BulkReceiver,
        timeout: Duration,
    ) -> Result<Option<Transfer<'a>>, DriverError> {
        match rx.recv(timeout) {
            Ok(Some(buf)) => {
                let arrival = buf.arrival_us();
                let gap = buf.lost_before().map(|g| StreamGap {
                    elapsed_us: Some(arrival.saturating_sub(self.last_arrival_us)),
                    ..g
                });
                self.last_arrival_us = arrival;
                Ok(Some(Transfer {
                    buf: Some(buf),
                    gap,
                    rx,
                    dec: self,
                }))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(DriverError::StreamEnded(e)),
        }
    }
}

/// The control side of a camera (EP0): configuration, bias writes with write-through tracking,
/// statistics reads, the start and stop sequences. Owned by a [`Driver`] or, after
/// [`Driver::split`], by a [`DeviceControl`]. Stops the camera when dropped.
struct ControlCore<T: Transport> {
    transport: T,
    info: DeviceInfo,
    options: DriverOptions,
    biases: Option<BiasSet>,
    /// Between a successful start and stop.
    streaming: bool,
    journal: Vec<BiasWritten>,
    /// Scratch for batched writes, allocated once.
    multi_writes: Vec<ConfigWrite>,
    multi_payload: Vec<u8>,
    /// Device time of the latest decoded data, µs (published by the decoding side).
    clock: Arc<AtomicU64>,
}

/// A DAVIS346 behind a [`Transport`], driven from one thread: control requests and the event
/// stream through one handle. [`Driver::split`] separates the two for a multi-threaded host.
pub struct Driver<T: Transport> {
    // Field order is drop order: the receiver goes before the control side stops the camera.
    stream: Option<BulkReceiver>,
    dec: Decoding,
    core: ControlCore<T>,
}

/// The firmware a camera of this identity needs: (minimum version, board name).
fn required_firmware(identity: &DeviceIdentity) -> (u8, &'static str) {
    if identity.is_fx3() {
        (REQUIRED_FIRMWARE_FX3, "FX3")
    } else {
        (REQUIRED_FIRMWARE_FX2, "FX2")
    }
}

impl<T: Transport> ControlCore<T> {
    fn send_default_config(&mut self) -> Result<(), DriverError> {
        let writes = sequences::default_config(&self.info, &self.options.biases);
        let mut tracked = self.biases.unwrap_or(self.options.biases);
        for w in writes {
            self.write_config(w)?;
            if let Some(bias) = bias_of(w) {
                // The word came from a validated BiasSet; a failure here cannot happen.
                let _ = tracked.set_word(bias, w.value as u16);
                self.journal_push(bias, w.value as u16);
            }
        }
        self.biases = Some(tracked);
        Ok(())
    }

    fn write_config(&mut self, write: ConfigWrite) -> Result<(), DriverError> {
        let (setup, data) = config::write_request(write);
        self.transport
            .control_out(&setup, &data)
            .map_err(|source| DriverError::Control {
                direction: "write",
                module: write.module,
                param: write.param,
                source,
            })
    }

    fn read_config(&mut self, module_addr: u8, param: u8) -> Result<u32, DriverError> {
        read_param(&mut self.transport, module_addr, param)
    }

    fn read_config_u64(&mut self, module_addr: u8, param: u8) -> Result<u64, DriverError> {
        let lo_param = param.wrapping_add(1);
        let mut hi = self.read_config(module_addr, param)?;
        for _ in 1..MAX_U64_READ_ATTEMPTS {
            let lo = self.read_config(module_addr, lo_param)?;
            let hi_again = self.read_config(module_addr, param)?;
            if hi_again == hi {
                return Ok(((hi as u64) << 32) | lo as u64);
            }
            hi = hi_again;
        }
        Err(DriverError::UnstableCounter {
            module: module_addr,
            param,
            attempts: MAX_U64_READ_ATTEMPTS,
        })
    }

    fn device_drops(&mut self) -> Result<DeviceDrops, DriverError> {
        let mut d = DeviceDrops::default();
        if self.info.mux_has_statistics {
            d.extinput_dropped =
                Some(self.read_config_u64(module::MUX, mux::STATISTICS_EXTINPUT_DROPPED)?);
            d.mux_dvs_dropped =
                Some(self.read_config_u64(module::MUX, mux::STATISTICS_DVS_DROPPED)?);
        }
        if self.info.dvs_has_statistics {
            d.dvs_dropped =
                Some(self.read_config_u64(module::DVS, dvs::STATISTICS_EVENTS_DROPPED)?);
        }
        Ok(d)
    }

    /// The §6.3 start sequence; returns the bulk stream's consumer side.
    fn start(&mut self) -> Result<BulkReceiver, DriverError> {
        if self.streaming {
            return Err(DriverError::AlreadyStreaming);
        }
        for w in sequences::SHUTDOWN {
            self.write_config(w)?;
        }
        sleep(self.options.sleeps.drain);
        self.transport.clear_halt(self.options.bulk.endpoint)?;
        let rx = self.transport.start_bulk(&self.options.bulk)?;
        self.streaming = true;
        // From here a failure must take the transfers back down.
        if let Err(e) = self.start_producing() {
            self.streaming = false;
            drop(rx);
            let _ = self.transport.stop_bulk();
            return Err(e);
        }
        Ok(rx)
    }

    fn start_producing(&mut self) -> Result<(), DriverError> {
        self.write_config(sequences::CHIP_ON)?;
        sleep(self.options.sleeps.chip_settle);
        for w in sequences::RUN_ON {
            self.write_config(w)?;
        }
        sleep(self.options.sleeps.run_settle);
        for w in sequences::producers_on(self.options.producers) {
            self.write_config(w)?;
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        if !self.streaming {
            return Ok(());
        }
        let mut first: Option<DriverError> = None;
        for w in sequences::SHUTDOWN {
            if let Err(e) = self.write_config(w) {
                let gone =
                    matches!(&e, DriverError::Control { source, .. } if source.is_disconnect());
                first.get_or_insert(e);
                if gone {
                    break;
                }
            }
        }
        self.streaming = false;
        if let Err(e) = self.transport.stop_bulk() {
            first.get_or_insert(DriverError::Usb(e));
        }
        first.map_or(Ok(()), Err)
    }

    fn write_bias(&mut self, bias: BiasAddress, word: u16) -> Result<(), DriverError> {
        BiasValue::decode(bias, word)?;
        self.write_config(bias_write(bias, word))?;
        if let Some(set) = self.biases.as_mut() {
            let _ = set.set_word(bias, word);
        }
        self.journal_push(bias, word);
        Ok(())
    }

    fn write_biases(&mut self, writes: &[(BiasAddress, u16)]) -> Result<(), DriverError> {
        if writes.len() > MAX_MULTI_RECORDS {
            return Err(ConfigError::TooManyRecords {
                records: writes.len(),
            }
            .into());
        }
        self.multi_writes.clear();
        for &(bias, word) in writes {
            BiasValue::decode(bias, word)?;
            self.multi_writes.push(bias_write(bias, word));
        }
        let (setup, len) =
            config::multi_write_request(&self.multi_writes, &mut self.multi_payload)?;
        let payload = self.multi_payload.get(..len).unwrap_or(&[]);
        self.transport
            .control_out(&setup, payload)
            .map_err(|source| DriverError::MultiWrite {
                records: writes.len(),
                source,
            })?;
        for &(bias, word) in writes {
            if let Some(set) = self.biases.as_mut() {
                let _ = set.set_word(bias, word);
            }
            self.journal_push(bias, word);
        }
        Ok(())
    }

    fn read_biases(&mut self) -> Result<BiasSet, DriverError> {
        let mut set = self.biases.unwrap_or(self.options.biases);
        for bias in BiasAddress::ALL {
            let v = self.read_config(module::BIAS, bias.addr())?;
            set.set_word(bias, (v & 0xFFFF) as u16)?;
        }
        self.biases = Some(set);
        Ok(set)
    }

    fn reset_timestamps(&mut self) -> Result<(), DriverError> {
        let (setup, len) =
            config::multi_write_request(&config::TIMESTAMP_RESET_IMPULSE, &mut self.multi_payload)?;
        let payload = self.multi_payload.get(..len).unwrap_or(&[]);
        self.transport
            .control_out(&setup, payload)
            .map_err(|source| DriverError::MultiWrite { records: 2, source })
    }

    fn journal_push(&mut self, bias: BiasAddress, word: u16) {
        if self.options.journal_bias_writes {
            let t_us = self.clock.load(Ordering::Relaxed);
            self.journal.push(BiasWritten { t_us, bias, word });
        }
    }
}

impl<T: Transport> Drop for ControlCore<T> {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

impl<T: Transport> Driver<T> {
    /// Opens the camera behind `transport` (§6.1 steps 5–6): checks firmware (≥ 6 on FX3, ≥ 4 on
    /// FX2), logic (exactly 18) and patch (≥ 1), then reads the §1.6 information. Sends no
    /// configuration.
    pub fn open(mut transport: T, options: DriverOptions) -> Result<Self, DriverError> {
        options.bulk.validate()?;
        let identity = transport.identity().clone();
        let (fw_required, board) = required_firmware(&identity);
        if identity.firmware_version < fw_required {
            return Err(DriverError::VersionMismatch {
                serial: identity.serial,
                component: VersionComponent::Firmware,
                found: identity.firmware_version as u32,
                required: format!("{fw_required} or newer ({board})"),
            });
        }
        let mut info = DeviceInfo::default();
        let logic = read_param(&mut transport, module::SYSINFO, sysinfo::LOGIC_VERSION)?;
        if logic != REQUIRED_LOGIC_VERSION {
            return Err(DriverError::VersionMismatch {
                serial: identity.serial,
                component: VersionComponent::Logic,
                found: logic,
                required: format!("exactly {REQUIRED_LOGIC_VERSION}"),
            });
        }
        let patch = read_param(&mut transport, module::SYSINFO, sysinfo::LOGIC_PATCH)?;
        if patch < REQUIRED_LOGIC_PATCH {
            return Err(DriverError::VersionMismatch {
                serial: identity.serial,
                component: VersionComponent::LogicPatch,
                found: patch,
                required: format!("{REQUIRED_LOGIC_PATCH} or newer"),
            });
        }
        info.set(module::SYSINFO, sysinfo::LOGIC_VERSION, logic);
        info.set(module::SYSINFO, sysinfo::LOGIC_PATCH, patch);
        for (m, p) in INFO_READS {
            let v = read_param(&mut transport, m, p)?;
            info.set(m, p, v);
        }
        let clock = Arc::new(AtomicU64::new(0));
        let dec = Decoding {
            decoder: Decoder::new(decoder_config(&info)),
            last_arrival_us: 0,
            clock: Arc::clone(&clock),
        };
        Ok(Self {
            stream: None,
            dec,
            core: ControlCore {
                transport,
                info,
                options,
                biases: None,
                streaming: false,
                journal: Vec::with_capacity(if options.journal_bias_writes { 1024 } else { 0 }),
                multi_writes: Vec::with_capacity(MAX_MULTI_RECORDS),
                multi_payload: vec![0u8; MAX_MULTI_PAYLOAD_BYTES],
                clock,
            },
        })
    }

    /// The camera's USB identity.
    pub fn identity(&self) -> &DeviceIdentity {
        self.core.transport.identity()
    }

    /// What the camera reported at open.
    pub fn info(&self) -> &DeviceInfo {
        &self.core.info
    }

    /// The options the driver runs with.
    pub fn options(&self) -> &DriverOptions {
        &self.core.options
    }

    /// Sends the §6.2 default configuration (biases from [`DriverOptions::biases`], chip, FPGA,
    /// USB), one 0xBF write each. Afterwards [`Driver::biases`] is known.
    pub fn send_default_config(&mut self) -> Result<(), DriverError> {
        self.core.send_default_config()
    }

    /// Writes one parameter (0xBF OUT).
    pub fn write_config(&mut self, write: ConfigWrite) -> Result<(), DriverError> {
        self.core.write_config(write)
    }

    /// Reads one parameter (0xBF IN, 4 bytes big-endian).
    pub fn read_config(&mut self, module_addr: u8, param: u8) -> Result<u32, DriverError> {
        self.core.read_config(module_addr, param)
    }

    /// Reads a 64-bit statistic at `param` (high word) and `param + 1` (low word), re-reading
    /// until the high word is stable (§2.5), at most [`MAX_U64_READ_ATTEMPTS`] reads of the high
    /// word; [`DriverError::UnstableCounter`] when it never is.
    pub fn read_config_u64(&mut self, module_addr: u8, param: u8) -> Result<u64, DriverError> {
        self.core.read_config_u64(module_addr, param)
    }

    /// The device-side drop counters (MUX 81/83, DVS 85).
    pub fn device_drops(&mut self) -> Result<DeviceDrops, DriverError> {
        self.core.device_drops()
    }

    /// Starts streaming, exactly as §6.3: everything off, sleep, clear-halt 0x82, submit the bulk
    /// transfers, chip on, sleep, USB/timestamps/MUX on, sleep, producers on.
    pub fn start(&mut self) -> Result<(), DriverError> {
        if self.stream.is_some() {
            return Err(DriverError::AlreadyStreaming);
        }
        self.stream = Some(self.core.start()?);
        self.dec.last_arrival_us = 0;
        Ok(())
    }

    /// Stops streaming (§6.4): producers off, MUX/timestamps/USB/chip off, then every bulk
    /// transfer cancelled and returned. The bulk stream is taken down even when a write fails
    /// (e.g. after an unplug); the first error is returned.
    pub fn stop(&mut self) -> Result<(), DriverError> {
        self.stream = None;
        self.core.stop()
    }

    /// True between a successful [`Driver::start`] and [`Driver::stop`].
    pub fn is_streaming(&self) -> bool {
        self.stream.is_some()
    }

    /// Separates a streaming camera into its control side ([`DeviceControl`]: `Send + Sync`,
    /// for the thread that writes biases and reads statistics) and its event stream
    /// ([`EventStream`]: bulk transfers and the decoder, for the thread that consumes them), so
    /// that no control transfer ever waits on the stream's thread or the other way round.
    /// [`DriverError::NotStreaming`] before [`Driver::start`] (the driver is dropped, which
    /// does nothing to a camera that is not streaming).
    pub fn split(self) -> Result<(DeviceControl<T>, EventStream), DriverError> {
        let Driver { stream, dec, core } = self;
        let rx = stream.ok_or(DriverError::NotStreaming)?;
        let identity = core.transport.identity().clone();
        let info = core.info;
        let options = core.options;
        let clock = Arc::clone(&core.clock);
        Ok((
            DeviceControl {
                core: Mutex::new(core),
                identity,
                info,
                options,
                clock,
            },
            EventStream { rx, dec },
        ))
    }

    /// The next bulk transfer, waiting up to `timeout`; `Ok(None)` on timeout. An unplug, stall
    /// or transfer error is returned as [`DriverError::StreamEnded`] once the transfers
    /// delivered before it have been taken.
    pub fn next_transfer(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<Transfer<'_>>, DriverError> {
        let rx = self.stream.as_mut().ok_or(DriverError::NotStreaming)?;
        self.dec.next(rx, timeout)
    }

    /// Receives and decodes the next transfer: `Ok(Some(n))` with `n` events appended, `Ok(None)`
    /// on timeout.
    pub fn next_events(
        &mut self,
        timeout: Duration,
        events: &mut Vec<Event>,
        side: &mut Sideband,
    ) -> Result<Option<usize>, DriverError> {
        Ok(self.next_transfer(timeout)?.map(|t| t.decode(events, side)))
    }

    /// Writes one bias (0xBF to module 5). The word is checked first; on any failure the tracked
    /// set is unchanged.
    pub fn write_bias(&mut self, bias: BiasAddress, word: u16) -> Result<(), DriverError> {
        self.core.write_bias(bias, word)
    }

    /// Writes several biases in one 0xC2 request (at most 682), all or nothing: every word is
    /// checked first, and on a failed request the tracked set is unchanged.
    pub fn write_biases(&mut self, writes: &[(BiasAddress, u16)]) -> Result<(), DriverError> {
        self.core.write_biases(writes)
    }

    /// Reads every bias word back from the device and makes it the tracked set.
    pub fn read_biases(&mut self) -> Result<BiasSet, DriverError> {
        self.core.read_biases()
    }

    /// The bias words the device holds, as far as the driver knows (write-through tracking):
    /// `None` until [`Driver::send_default_config`] or [`Driver::read_biases`].
    pub fn biases(&self) -> Option<BiasSet> {
        self.core.biases
    }

    /// Sends the timestamp-reset impulse `(0,2,1),(0,2,0)` as one 0xC2 request (§6.6).
    pub fn reset_timestamps(&mut self) -> Result<(), DriverError> {
        self.core.reset_timestamps()
    }

    /// Moves the journal of acknowledged bias writes into `out` (oldest first). Empty unless
    /// [`DriverOptions::journal_bias_writes`] is set.
    pub fn drain_bias_journal(&mut self, out: &mut Vec<BiasWritten>) {
        out.append(&mut self.core.journal);
    }

    /// Host-side counters of the bulk stream (delivered and dropped transfers), while streaming.
    pub fn bulk_stats(&self) -> Option<BulkStats> {
        self.stream.as_ref().map(|s| s.stats())
    }

    /// Hands a decoded APS frame's pixel buffer back to the decoder, so that the next frame is
    /// assembled without allocating.
    pub fn recycle_frame(&mut self, frame: crate::davis346::wire::ApsFrame) {
        self.dec.decoder.recycle_frame(frame);
    }

    /// The decoder's counters (events, invalid words, wraps …).
    pub fn decode_stats(&self) -> &DecodeStats {
        self.dec.decoder.stats()
    }

    /// Device time of the latest decoded data, µs.
    pub fn device_time_us(&self) -> u64 {
        self.dec.decoder.time_us()
    }

    /// The transport (for inspection, e.g. the emulated camera's request log).
    pub fn transport(&self) -> &T {
        &self.core.transport
    }
}

/// The control side of a streaming camera, made by [`Driver::split`]: bias writes with
/// write-through tracking, configuration and statistics reads, the stop sequence. `Send + Sync`
/// (share it in an `Arc`): requests from several threads are serialised by an internal mutex,
/// held for one request (EP0 carries one request at a time anyway), which the thread that
/// makes every request in steady state (the controller) never finds contended. Dropping it
/// stops the camera.
pub struct DeviceControl<T: Transport = Box<dyn Transport>> {
    core: Mutex<ControlCore<T>>,
    identity: DeviceIdentity,
    info: DeviceInfo,
    options: DriverOptions,
    clock: Arc<AtomicU64>,
}

impl<T: Transport> DeviceControl<T> {
    fn core(&self) -> MutexGuard<'_, ControlCore<T>> {
        // A panic in another thread mid-request leaves nothing half-updated that matters here:
        // the tracked biases change only after a request succeeded.
        self.core.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The camera's USB identity.
    pub fn identity(&self) -> &DeviceIdentity {
        &self.identity
    }

    /// What the camera reported at open.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// The options the camera was opened with.
    pub fn options(&self) -> &DriverOptions {
        &self.options
    }

    /// Writes one bias (0xBF to module 5); as [`Driver::write_bias`].
    pub fn write_bias(&self, bias: BiasAddress, word: u16) -> Result<(), DriverError> {
        self.core().write_bias(bias, word)
    }

    /// Writes several biases in one 0xC2 request, all or nothing; as [`Driver::write_biases`].
    pub fn write_biases(&self, writes: &[(BiasAddress, u16)]) -> Result<(), DriverError> {
        self.core().write_biases(writes)
    }

    /// Reads every bias word back from the device and makes it the tracked set.
    pub fn read_biases(&self) -> Result<BiasSet, DriverError> {
        self.core().read_biases()
    }

    /// The bias words the device holds, as far as the host knows (write-through tracking).
    pub fn biases(&self) -> Option<BiasSet> {
        self.core().biases
    }

    /// Writes one parameter (0xBF OUT).
    pub fn write_config(&self, write: ConfigWrite) -> Result<(), DriverError> {
        self.core().write_config(write)
    }

    /// Reads one parameter (0xBF IN, 4 bytes big-endian).
    pub fn read_config(&self, module_addr: u8, param: u8) -> Result<u32, DriverError> {
        self.core().read_config(module_addr, param)
    }

    /// Reads a 64-bit statistic; as [`Driver::read_config_u64`].
    pub fn read_config_u64(&self, module_addr: u8, param: u8) -> Result<u64, DriverError> {
        self.core().read_config_u64(module_addr, param)
    }

    /// The device-side drop counters (MUX 81/83, DVS 85), cumulative since power-up.
    pub fn device_drops(&self) -> Result<DeviceDrops, DriverError> {
        self.core().device_drops()
    }

    /// Sends the timestamp-reset impulse (§6.6).
    pub fn reset_timestamps(&self) -> Result<(), DriverError> {
        self.core().reset_timestamps()
    }

    /// Moves the journal of acknowledged bias writes into `out` (oldest first); its times are
    /// the device time the [`EventStream`] had decoded when each write was acknowledged.
    pub fn drain_bias_journal(&self, out: &mut Vec<BiasWritten>) {
        out.append(&mut self.core().journal);
    }

    /// Stops streaming (§6.4), as [`Driver::stop`]; the [`EventStream`] then ends with
    /// [`DriverError::StreamEnded`]. A no-op once stopped.
    pub fn stop(&self) -> Result<(), DriverError> {
        self.core().stop()
    }

    /// True until [`DeviceControl::stop`].
    pub fn is_streaming(&self) -> bool {
        self.core().streaming
    }

    /// Device time of the latest data the [`EventStream`] decoded, µs.
    pub fn device_time_us(&self) -> u64 {
        self.clock.load(Ordering::Relaxed)
    }

    /// Runs `f` on the transport (for inspection, e.g. the emulated camera's request log),
    /// holding the control lock.
    pub fn with_transport<R>(&self, f: impl FnOnce(&T) -> R) -> R {
        f(&self.core().transport)
    }
}

/// The event stream of a camera, made by [`Driver::split`]: the bulk transfers and the decoder,
/// for the one thread that consumes them. It never makes a control request.
pub struct EventStream {
    rx: BulkReceiver,
    dec: Decoding,
}

impl EventStream {
    /// The next bulk transfer, waiting up to `timeout`; as [`Driver::next_transfer`].
    pub fn next_transfer(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<Transfer<'_>>, DriverError> {
        self.dec.next(&mut self.rx, timeout)
    }

    /// Receives and decodes the next transfer; as [`Driver::next_events`].
    pub fn next_events(
        &mut self,
        timeout: Duration,
        events: &mut Vec<Event>,
        side: &mut Sideband,
    ) -> Result<Option<usize>, DriverError> {
        Ok(self.next_transfer(timeout)?.map(|t| t.decode(events, side)))
    }

    /// Host-side counters of the bulk stream (delivered and dropped transfers).
    pub fn bulk_stats(&self) -> BulkStats {
        self.rx.stats()
    }

    /// True once the stream has ended (transfers may still be waiting).
    pub fn is_ended(&self) -> bool {
        self.rx.is_ended()
    }

    /// Completed transfers waiting in the host ring (its occupancy now).
    pub fn waiting_transfers(&self) -> usize {
        self.rx.waiting_transfers()
    }

    /// Hands a decoded APS frame's pixel buffer back to the decoder.
    pub fn recycle_frame(&mut self, frame: crate::davis346::wire::ApsFrame) {
        self.dec.decoder.recycle_frame(frame);
    }

    /// The decoder's counters (events, invalid words, wraps …).
    pub fn decode_stats(&self) -> &DecodeStats {
        self.dec.decoder.stats()
    }

    /// Device time of the latest decoded data, µs.
    pub fn device_time_us(&self) -> u64 {
        self.dec.decoder.time_us()
    }
}

fn sleep(d: Duration) {
    if !d.is_zero() {
        thread::sleep(d);
    }
}

fn bias_of(w: ConfigWrite) -> Option<BiasAddress> {
    if w.module == module::BIAS {
        BiasAddress::from_addr(w.param)
    } else {
        None
    }
}

fn read_param<T: Transport + ?Sized>(
    transport: &mut T,
    module_addr: u8,
    param: u8,
) -> Result<u32, DriverError> {
    let setup = config::read_request(module_addr, param);
    let mut buf = [0u8; 4];
    let n = transport
        .control_in(&setup, &mut buf)
        .map_err(|source| DriverError::Control {
            direction: "read",
            module: module_addr,
            param,
            source,
        })?;
    Ok(config::parse_read_response(buf.get(..n).unwrap_or(&buf))?)
}

/// The decoder configuration matching what the camera reported.
pub fn decoder_config(info: &DeviceInfo) -> DecoderConfig {
    let mut c = DecoderConfig {
        dvs_size_x: info.dvs_columns,
        dvs_size_y: info.dvs_rows,
        aps_size_x: info.aps_columns,
        aps_size_y: info.aps_rows,
        imu_type: ImuType::from_param(info.imu_type),
        adc_clock_mhz: info.adc_clock_actual_mhz() as f32,
        ..DecoderConfig::default()
    };
    c = c
        .with_dvs_orientation(info.dvs_orientation)
        .with_aps_orientation(info.aps_orientation)
        .with_imu_orientation(info.imu_orientation);
    c
}
