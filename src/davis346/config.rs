//! Configuration addresses of the DAVIS346 FPGA and the vendor requests that carry them.
//!
//! Everything the host configures on a DAVIS346 — biases, chip bits, multiplexer, DVS filters,
//! USB FIFO — is a 32-bit *parameter* of a *module*, written and read with two vendor requests on
//! EP0 (protocol reference §2–§3):
//!
//! - `0xBF` (`VR_FPGA_CONFIG`): one parameter; `wValue` = module, `wIndex` = parameter, 4 data
//!   bytes holding the value big-endian. OUT writes it, IN reads it back.
//! - `0xC2` (`VR_FPGA_CONFIG_MULTIPLE`): up to [`MAX_MULTI_RECORDS`] writes in one OUT request;
//!   `wValue` = record count, data = 6-byte records `[module][param][value u32 BE]`.
//!
//! The functions here are pure: they build the setup fields and payload bytes and touch no USB.
//! They do not allocate: payloads are fixed arrays or caller-supplied buffers, so bias writes can
//! be encoded on a real-time thread.
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use thiserror::Error;

/// `bmRequestType` of a vendor OUT request to the device (host → device).
pub const REQUEST_TYPE_VENDOR_OUT: u8 = 0x40;
/// `bmRequestType` of a vendor IN request to the device (device → host).
pub const REQUEST_TYPE_VENDOR_IN: u8 = 0xC0;
/// `bRequest` of a single-parameter write or read.
pub const VR_FPGA_CONFIG: u8 = 0xBF;
/// `bRequest` of a batched parameter write.
pub const VR_FPGA_CONFIG_MULTIPLE: u8 = 0xC2;
/// Bytes of one record of a `0xC2` request.
pub const MULTI_RECORD_BYTES: usize = 6;
/// Most records one `0xC2` request carries (jAER's cap: 682 × 6 = 4,092 bytes ≤ 4 KiB).
pub const MAX_MULTI_RECORDS: usize = 682;
/// Largest `0xC2` payload in bytes.
pub const MAX_MULTI_PAYLOAD_BYTES: usize = MAX_MULTI_RECORDS * MULTI_RECORD_BYTES;

/// Configuration module addresses (protocol reference §3).
pub mod module {
    /// Multiplexer: merges sources, timestamps, drop policy.
    pub const MUX: u8 = 0;
    /// DVS array readout and its FPGA filters.
    pub const DVS: u8 = 1;
    /// APS (frame) readout.
    pub const APS: u8 = 2;
    /// Inertial measurement unit.
    pub const IMU: u8 = 3;
    /// External input detector and generator.
    pub const EXTINPUT: u8 = 4;
    /// Bias generator (params < 128) and chip configuration (params ≥ 128).
    pub const BIAS: u8 = 5;
    /// Read-only system information.
    pub const SYSINFO: u8 = 6;
    /// FPGA → FX3 FIFO.
    pub const USB: u8 = 9;
}

/// MUX (module 0) parameters.
pub mod mux {
    /// Run the multiplexer.
    pub const RUN: u8 = 0;
    /// Run the timestamp generator.
    pub const TIMESTAMP_RUN: u8 = 1;
    /// Impulse: write 1 then 0 to reset the device timestamp.
    pub const TIMESTAMP_RESET: u8 = 2;
    /// Power up the chip's bias generator.
    pub const RUN_CHIP: u8 = 3;
    /// Drop external-input events when the USB FIFO is full.
    pub const DROP_EXTINPUT_ON_TRANSFER_STALL: u8 = 4;
    /// Drop DVS events when the USB FIFO is full.
    pub const DROP_DVS_ON_TRANSFER_STALL: u8 = 5;
    /// Read-only: the MUX keeps statistics.
    pub const HAS_STATISTICS: u8 = 80;
    /// 64-bit count of dropped external-input events (high word; low word at +1).
    pub const STATISTICS_EXTINPUT_DROPPED: u8 = 81;
    /// 64-bit count of DVS events dropped on a full FIFO (high word; low word at +1).
    pub const STATISTICS_DVS_DROPPED: u8 = 83;
}

/// DVS (module 1) parameters.
pub mod dvs {
    /// Read-only: raw sensor columns.
    pub const SIZE_COLUMNS: u8 = 0;
    /// Read-only: raw sensor rows.
    pub const SIZE_ROWS: u8 = 1;
    /// Read-only: bit 2 = invertXY.
    pub const ORIENTATION_INFO: u8 = 2;
    /// Handshake with the chip's AER bus.
    pub const RUN: u8 = 3;
    /// Stall the AER handshake instead of dropping on a full FIFO.
    pub const WAIT_ON_TRANSFER_STALL: u8 = 4;
    /// Leave ACK high-impedance (needs RUN = 0).
    pub const EXTERNAL_AER_CONTROL: u8 = 5;
    /// Read-only: the pixel filter exists.
    pub const HAS_PIXEL_FILTER: u8 = 10;
    /// Row of masked pixel `n` (0..8): `11 + 2n`.
    pub const fn filter_pixel_row(n: u8) -> u8 {
        11 + 2 * n
    }
    /// Column of masked pixel `n` (0..8): `12 + 2n`.
    pub const fn filter_pixel_column(n: u8) -> u8 {
        12 + 2 * n
    }
    /// Read-only: the background-activity filter exists.
    pub const HAS_BACKGROUND_ACTIVITY_FILTER: u8 = 30;
    /// Enable the background-activity filter.
    pub const FILTER_BACKGROUND_ACTIVITY: u8 = 31;
    /// Background-activity time, 0..4095 in units of 250 µs.
    pub const FILTER_BACKGROUND_ACTIVITY_TIME: u8 = 32;
    /// Enable the FPGA refractory filter (not the RefrBp bias).
    pub const FILTER_REFRACTORY_PERIOD: u8 = 33;
    /// FPGA refractory time, 0..4095 in units of 250 µs.
    pub const FILTER_REFRACTORY_PERIOD_TIME: u8 = 34;
    /// Read-only: the ROI filter exists.
    pub const HAS_ROI_FILTER: u8 = 40;
    /// ROI start column.
    pub const FILTER_ROI_START_COLUMN: u8 = 41;
    /// ROI start row.
    pub const FILTER_ROI_START_ROW: u8 = 42;
    /// ROI end column.
    pub const FILTER_ROI_END_COLUMN: u8 = 43;
    /// ROI end row.
    pub const FILTER_ROI_END_ROW: u8 = 44;
    /// Read-only: the skip filter exists.
    pub const HAS_SKIP_FILTER: u8 = 50;
    /// Enable skipping events.
    pub const FILTER_SKIP_EVENTS: u8 = 51;
    /// Skip every n-th event, 0..255.
    pub const FILTER_SKIP_EVENTS_EVERY: u8 = 52;
    /// Read-only: the polarity filter exists.
    pub const HAS_POLARITY_FILTER: u8 = 60;
    /// Flatten polarities.
    pub const FILTER_POLARITY_FLATTEN: u8 = 61;
    /// Suppress one polarity.
    pub const FILTER_POLARITY_SUPPRESS: u8 = 62;
    /// Which polarity to suppress: 0 OFF, 1 ON.
    pub const FILTER_POLARITY_SUPPRESS_TYPE: u8 = 63;
    /// Read-only: the DVS keeps statistics.
    pub const HAS_STATISTICS: u8 = 80;
    /// 64-bit count of row events (high word; low at +1).
    pub const STATISTICS_EVENTS_ROW: u8 = 81;
    /// 64-bit count of column events (high word; low at +1).
    pub const STATISTICS_EVENTS_COLUMN: u8 = 83;
    /// 64-bit count of dropped events (high word; low at +1).
    pub const STATISTICS_EVENTS_DROPPED: u8 = 85;
    /// 64-bit count of pixel-filtered events (high word; low at +1).
    pub const STATISTICS_FILTERED_PIXELS: u8 = 87;
    /// 64-bit count of background-activity-filtered events (high word; low at +1).
    pub const STATISTICS_FILTERED_BACKGROUND_ACTIVITY: u8 = 89;
    /// 64-bit count of refractory-filtered events (high word; low at +1).
    pub const STATISTICS_FILTERED_REFRACTORY_PERIOD: u8 = 91;
}

/// APS (module 2) parameters.
pub mod aps {
    /// Read-only: columns.
    pub const SIZE_COLUMNS: u8 = 0;
    /// Read-only: rows.
    pub const SIZE_ROWS: u8 = 1;
    /// Read-only: bit 2 invertXY, bit 1 flipX, bit 0 flipY.
    pub const ORIENTATION_INFO: u8 = 2;
    /// Read-only: colour filter layout.
    pub const COLOR_FILTER: u8 = 3;
    /// Run the APS readout.
    pub const RUN: u8 = 4;
    /// Stall instead of dropping on a full FIFO.
    pub const WAIT_ON_TRANSFER_STALL: u8 = 5;
    /// Read-only: a global shutter exists.
    pub const HAS_GLOBAL_SHUTTER: u8 = 6;
    /// Global (1) or rolling (0) shutter; chip param 142 must match and is written first.
    pub const GLOBAL_SHUTTER: u8 = 7;
    /// ROI start column.
    pub const START_COLUMN_0: u8 = 8;
    /// ROI start row.
    pub const START_ROW_0: u8 = 9;
    /// ROI end column.
    pub const END_COLUMN_0: u8 = 10;
    /// ROI end row.
    pub const END_ROW_0: u8 = 11;
    /// Exposure in ADC clock cycles (host value µs × ADC MHz, rounded).
    pub const EXPOSURE: u8 = 12;
    /// Frame interval in ADC clock cycles.
    pub const FRAME_INTERVAL: u8 = 13;
}

/// IMU (module 3) parameters.
pub mod imu {
    /// Read-only: 0 none, 1 InvenSense 6050/6150, 2 InvenSense 9250.
    pub const TYPE: u8 = 0;
    /// Read-only: bit 2 flipX, bit 1 flipY, bit 0 flipZ.
    pub const ORIENTATION_INFO: u8 = 1;
    /// Run the accelerometer.
    pub const RUN_ACCELEROMETER: u8 = 2;
    /// Run the gyroscope.
    pub const RUN_GYROSCOPE: u8 = 3;
    /// Run the temperature sensor.
    pub const RUN_TEMPERATURE: u8 = 4;
    /// Sample-rate divider, 0..255.
    pub const SAMPLE_RATE_DIVIDER: u8 = 5;
    /// Accelerometer digital low-pass filter, 0..7.
    pub const ACCEL_DLPF: u8 = 6;
    /// Accelerometer full scale: 0 ±2 g, 1 ±4 g, 2 ±8 g, 3 ±16 g.
    pub const ACCEL_FULL_SCALE: u8 = 7;
    /// Gyroscope low-pass filter (MPU-9250 only).
    pub const GYRO_DLPF: u8 = 9;
    /// Gyroscope full scale: 0 250, 1 500, 2 1000, 3 2000 °/s.
    pub const GYRO_FULL_SCALE: u8 = 10;
}

/// EXTINPUT (module 4) parameters.
pub mod extinput {
    /// Run the detector.
    pub const RUN_DETECTOR: u8 = 0;
    /// Detect rising edges.
    pub const DETECT_RISING_EDGES: u8 = 1;
    /// Detect falling edges.
    pub const DETECT_FALLING_EDGES: u8 = 2;
    /// Detect pulses.
    pub const DETECT_PULSES: u8 = 3;
    /// Pulse polarity to detect.
    pub const DETECT_PULSE_POLARITY: u8 = 4;
    /// Minimum pulse length in logic clock cycles.
    pub const DETECT_PULSE_LENGTH: u8 = 5;
    /// Read-only: a generator exists.
    pub const HAS_GENERATOR: u8 = 10;
    /// Run the generator.
    pub const RUN_GENERATOR: u8 = 11;
    /// Generated pulse polarity.
    pub const GENERATE_PULSE_POLARITY: u8 = 12;
    /// Generated pulse interval in logic clock cycles.
    pub const GENERATE_PULSE_INTERVAL: u8 = 13;
    /// Generated pulse length in logic clock cycles.
    pub const GENERATE_PULSE_LENGTH: u8 = 14;
    /// Inject a special event on the generator's rising edge.
    pub const GENERATE_INJECT_ON_RISING_EDGE: u8 = 15;
    /// Inject a special event on the generator's falling edge.
    pub const GENERATE_INJECT_ON_FALLING_EDGE: u8 = 16;
}

/// CHIP configuration (module 5, params ≥ 128) of a DAVIS346.
pub mod chip {
    /// Digital multiplexer 0 (1..3 follow at 129..131).
    pub const DIGITAL_MUX_0: u8 = 128;
    /// Analog multiplexer 0 (1..2 follow at 133..134).
    pub const ANALOG_MUX_0: u8 = 132;
    /// Bias multiplexer 0.
    pub const BIAS_MUX_0: u8 = 135;
    /// Reset the calibration neuron.
    pub const RESET_CALIB_NEURON: u8 = 136;
    /// Calibration neuron type N.
    pub const TYPE_N_CALIB_NEURON: u8 = 137;
    /// Reset the test pixel.
    pub const RESET_TEST_PIXEL: u8 = 138;
    /// AER nArow.
    pub const AER_NAROW: u8 = 140;
    /// Use the analog output.
    pub const USE_AOUT: u8 = 141;
    /// Global shutter (must match APS param 7).
    pub const GLOBAL_SHUTTER: u8 = 142;
    /// Select the gray counter.
    pub const SELECT_GRAY_COUNTER: u8 = 143;
    /// ADC test mode.
    pub const TEST_ADC: u8 = 144;
}

/// SYSINFO (module 6, read-only) parameters.
pub mod sysinfo {
    /// Logic (FPGA) version; a DAVIS346 host requires 18.
    pub const LOGIC_VERSION: u8 = 0;
    /// Chip identifier: DAVIS346A = 4, DAVIS346B = 5, DAVIS346C = 9.
    pub const CHIP_IDENTIFIER: u8 = 1;
    /// The device is the timestamp master.
    pub const DEVICE_IS_MASTER: u8 = 2;
    /// Logic clock in MHz (integer part).
    pub const LOGIC_CLOCK: u8 = 3;
    /// ADC clock in MHz.
    pub const ADC_CLOCK: u8 = 4;
    /// USB clock in MHz.
    pub const USB_CLOCK: u8 = 5;
    /// Clock deviation factor: actual clock = clock × deviation / 1000.
    pub const CLOCK_DEVIATION: u8 = 6;
    /// Logic patch level; a DAVIS346 host requires ≥ 1.
    pub const LOGIC_PATCH: u8 = 7;
}

/// USB (module 9) parameters.
pub mod usb {
    /// Enable the FPGA → FX3 FIFO; nothing reaches the host without it.
    pub const RUN: u8 = 0;
    /// Early-packet delay in USB clock cycles (host unit: 125 µs slices).
    pub const EARLY_PACKET_DELAY: u8 = 1;
}

/// One parameter write: `value` to parameter `param` of module `module`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ConfigWrite {
    /// Module address (see [`module`]).
    pub module: u8,
    /// Parameter address within the module.
    pub param: u8,
    /// The 32-bit value (a bias word is zero-extended).
    pub value: u32,
}

impl ConfigWrite {
    /// `value` for `param` of `module`.
    pub const fn new(module: u8, param: u8, value: u32) -> Self {
        Self {
            module,
            param,
            value,
        }
    }
}

/// The setup packet of a vendor control request, minus `wLength` (the payload length gives it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ControlSetup {
    /// `bmRequestType`: [`REQUEST_TYPE_VENDOR_OUT`] or [`REQUEST_TYPE_VENDOR_IN`].
    pub request_type: u8,
    /// `bRequest`: [`VR_FPGA_CONFIG`] or [`VR_FPGA_CONFIG_MULTIPLE`].
    pub request: u8,
    /// `wValue`: module address, or the record count of a multi-write.
    pub value: u16,
    /// `wIndex`: parameter address, or 0 for a multi-write.
    pub index: u16,
}

impl ControlSetup {
    /// The 8-byte USB setup packet with `length` as `wLength`, little-endian as on the wire.
    pub fn to_bytes(&self, length: u16) -> [u8; 8] {
        let [v0, v1] = self.value.to_le_bytes();
        let [i0, i1] = self.index.to_le_bytes();
        let [l0, l1] = length.to_le_bytes();
        [self.request_type, self.request, v0, v1, i0, i1, l0, l1]
    }
}

/// Why a multi-write could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ConfigError {
    /// A multi-write needs at least one record.
    #[error("multi-write has no records")]
    Empty,
    /// More records than one 0xC2 request carries.
    #[error(
        "multi-write has {records} records, more than the {MAX_MULTI_RECORDS} one request carries"
    )]
    TooManyRecords {
        /// Records asked for.
        records: usize,
    },
    /// The caller's payload buffer is too small.
    #[error("payload buffer of {have} bytes is smaller than the {need} bytes needed")]
    BufferTooSmall {
        /// Bytes needed.
        need: usize,
        /// Bytes supplied.
        have: usize,
    },
    /// A read answered with a payload other than 4 bytes.
    #[error("config read returned {len} bytes, expected 4")]
    BadReadLength {
        /// Bytes returned.
        len: usize,
    },
}

/// Setup and 4-byte big-endian payload of a single-parameter write (`0x40 0xBF`).
pub fn write_request(write: ConfigWrite) -> (ControlSetup, [u8; 4]) {
    (
        ControlSetup {
            request_type: REQUEST_TYPE_VENDOR_OUT,
            request: VR_FPGA_CONFIG,
            value: write.module as u16,
            index: write.param as u16,
        },
        write.value.to_be_bytes(),
    )
}

/// Setup of a single-parameter read (`0xC0 0xBF`, `wLength` = 4).
pub fn read_request(module: u8, param: u8) -> ControlSetup {
    ControlSetup {
        request_type: REQUEST_TYPE_VENDOR_IN,
        request: VR_FPGA_CONFIG,
        value: module as u16,
        index: param as u16,
    }
}

/// The value of a read answer: exactly 4 bytes, big-endian.
pub fn parse_read_response(data: &[u8]) -> Result<u32, ConfigError> {
    let bytes: [u8; 4] = data
        .try_into()
        .map_err(|_| ConfigError::BadReadLength { len: data.len() })?;
    Ok(u32::from_be_bytes(bytes))
}

/// Encodes `writes` as one `0x40 0xC2` request into `out`; returns the setup and the payload
/// length (6 bytes per record). Refuses an empty list and more than [`MAX_MULTI_RECORDS`].
pub fn multi_write_request(
    writes: &[ConfigWrite],
    out: &mut [u8],
) -> Result<(ControlSetup, usize), ConfigError> {
    if writes.is_empty() {
        return Err(ConfigError::Empty);
    }
    if writes.len() > MAX_MULTI_RECORDS {
        return Err(ConfigError::TooManyRecords {
            records: writes.len(),
        });
    }
    let need = writes.len() * MULTI_RECORD_BYTES;
    if out.len() < need {
        return Err(ConfigError::BufferTooSmall {
            need,
            have: out.len(),
        });
    }
    for (w, rec) in writes.iter().zip(out.chunks_exact_mut(MULTI_RECORD_BYTES)) {
        rec[0] = w.module;
        rec[1] = w.param;
        rec[2..6].copy_from_slice(&w.value.to_be_bytes());
    }
    let setup = ControlSetup {
        request_type: REQUEST_TYPE_VENDOR_OUT,
        request: VR_FPGA_CONFIG_MULTIPLE,
        value: writes.len() as u16,
        index: 0,
    };
    Ok((setup, need))
}

/// Decodes the records of a `0xC2` payload (the inverse of [`multi_write_request`]); used by the
/// emulated camera. `None` when the payload is not a whole number of records.
pub fn parse_multi_write(data: &[u8]) -> Option<impl Iterator<Item = ConfigWrite> + '_> {
    if !data.len().is_multiple_of(MULTI_RECORD_BYTES) {
        return None;
    }
    Some(
        data.chunks_exact(MULTI_RECORD_BYTES)
            .map(|r| ConfigWrite::new(r[0], r[1], u32::from_be_bytes([r[2], r[3], r[4], r[5]]))),
    )
}

/// The timestamp-reset impulse, `(0,2,1)` then `(0,2,0)`, which libcaer sends as one `0xC2`.
pub const TIMESTAMP_RESET_IMPULSE: [ConfigWrite; 2] = [
    ConfigWrite::new(module::MUX, mux::TIMESTAMP_RESET, 1),
    ConfigWrite::new(module::MUX, mux::TIMESTAMP_RESET, 0),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prbp_write_matches_reference_bytes() {
        // Protocol reference §2.1: PrBp (5/14) = 0x23AD.
        let (setup, data) = write_request(ConfigWrite::new(module::BIAS, 14, 0x23AD));
        assert_eq!(
            setup.to_bytes(4),
            [0x40, 0xBF, 0x05, 0x00, 0x0E, 0x00, 0x04, 0x00]
        );
        assert_eq!(data, [0x00, 0x00, 0x23, 0xAD]);
    }

    #[test]
    fn refrbp_fine_30_matches_reference_bytes() {
        // controllers.md §2: RefrBp fine 30 ⇒ word 0x41ED.
        let (setup, data) = write_request(ConfigWrite::new(module::BIAS, 16, 0x41ED));
        assert_eq!(
            setup.to_bytes(4),
            [0x40, 0xBF, 0x05, 0x00, 0x10, 0x00, 0x04, 0x00]
        );
        assert_eq!(data, [0x00, 0x00, 0x41, 0xED]);
    }

    #[test]
    fn timestamp_reset_multi_matches_reference_bytes() {
        let mut buf = [0u8; 12];
        let (setup, len) = multi_write_request(&TIMESTAMP_RESET_IMPULSE, &mut buf).unwrap();
        assert_eq!(len, 12);
        assert_eq!(
            setup.to_bytes(len as u16),
            [0x40, 0xC2, 0x02, 0x00, 0x00, 0x00, 0x0C, 0x00]
        );
        assert_eq!(buf, [0, 2, 0, 0, 0, 1, 0, 2, 0, 0, 0, 0]);
        let back: Vec<_> = parse_multi_write(&buf).unwrap().collect();
        assert_eq!(back, TIMESTAMP_RESET_IMPULSE);
    }

    #[test]
    fn read_request_and_response() {
        let s = read_request(module::SYSINFO, sysinfo::LOGIC_VERSION);
        assert_eq!(
            s.to_bytes(4),
            [0xC0, 0xBF, 0x06, 0x00, 0x00, 0x00, 0x04, 0x00]
        );
        assert_eq!(parse_read_response(&[0, 0, 0, 18]), Ok(18));
        assert_eq!(
            parse_read_response(&[0, 18]),
            Err(ConfigError::BadReadLength { len: 2 })
        );
    }

    #[test]
    fn multi_write_limits() {
        let mut buf = vec![0u8; MAX_MULTI_PAYLOAD_BYTES + 6];
        assert_eq!(multi_write_request(&[], &mut buf), Err(ConfigError::Empty));
        let many = vec![ConfigWrite::new(5, 16, 0x419D); MAX_MULTI_RECORDS + 1];
        assert_eq!(
            multi_write_request(&many, &mut buf),
            Err(ConfigError::TooManyRecords { records: 683 })
        );
        let (setup, len) = multi_write_request(&many[..MAX_MULTI_RECORDS], &mut buf).unwrap();
        assert_eq!(len, 4092);
        assert_eq!(setup.value, 682);
        let mut small = [0u8; 5];
        assert_eq!(
            multi_write_request(&many[..1], &mut small),
            Err(ConfigError::BufferTooSmall { need: 6, have: 5 })
        );
        assert!(parse_multi_write(&buf[..7]).is_none());
    }

    #[test]
    fn pixel_filter_slots() {
        assert_eq!(dvs::filter_pixel_row(0), 11);
        assert_eq!(dvs::filter_pixel_column(0), 12);
        assert_eq!(dvs::filter_pixel_row(7), 25);
        assert_eq!(dvs::filter_pixel_column(7), 26);
    }
}
