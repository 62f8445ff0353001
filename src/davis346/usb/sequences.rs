//! The configuration sequences of protocol reference §6.2–§6.4, as lists of parameter writes.
//!
//! The driver sends each entry as one `0xBF` write, in list order. The sleeps, the clear-halt and
//! the bulk submission between the start steps are the driver's (see [`super::Driver::start`]).
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use super::info::{DeviceInfo, cycles};
use crate::davis346::bias::{BiasSet, bias_write};
use crate::davis346::config::{
    ConfigWrite, aps, chip, dvs, extinput, imu, module, mux, usb as usb_params,
};

/// Which data producers §6.3 step 7 switches on (libcaer switches on all of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Producers {
    /// DVS events (DVS RUN, 1/3). Without it no polarity events arrive.
    pub dvs: bool,
    /// APS frames (APS RUN, 2/4).
    pub aps: bool,
    /// IMU samples (accelerometer, gyroscope, temperature: 3/2, 3/3, 3/4).
    pub imu: bool,
    /// External-input detector (4/0).
    pub ext_input: bool,
}

impl Default for Producers {
    /// Everything on, as libcaer's `davisDataStart`.
    fn default() -> Self {
        Self {
            dvs: true,
            aps: true,
            imu: true,
            ext_input: true,
        }
    }
}

impl Producers {
    /// Only DVS events: a DVS-only host (less USB bandwidth, no frames).
    pub const DVS_ONLY: Producers = Producers {
        dvs: true,
        aps: false,
        imu: false,
        ext_input: false,
    };
}

const fn w(m: u8, p: u8, v: u32) -> ConfigWrite {
    ConfigWrite::new(m, p, v)
}

/// §6.3 step 1 and §6.4 steps 1–2: every producer, then MUX, timestamps, USB and chip off.
pub const SHUTDOWN: [ConfigWrite; 10] = [
    w(module::DVS, dvs::RUN, 0),
    w(module::APS, aps::RUN, 0),
    w(module::IMU, imu::RUN_ACCELEROMETER, 0),
    w(module::IMU, imu::RUN_GYROSCOPE, 0),
    w(module::IMU, imu::RUN_TEMPERATURE, 0),
    w(module::EXTINPUT, extinput::RUN_DETECTOR, 0),
    w(module::MUX, mux::RUN, 0),
    w(module::MUX, mux::TIMESTAMP_RUN, 0),
    w(module::USB, usb_params::RUN, 0),
    w(module::MUX, mux::RUN_CHIP, 0),
];

/// §6.3 step 5: power the chip's bias generator (then sleep 200 ms).
pub const CHIP_ON: ConfigWrite = w(module::MUX, mux::RUN_CHIP, 1);

/// §6.3 step 6: USB FIFO, timestamp generator, multiplexer (then sleep 50 ms).
pub const RUN_ON: [ConfigWrite; 3] = [
    w(module::USB, usb_params::RUN, 1),
    w(module::MUX, mux::TIMESTAMP_RUN, 1),
    w(module::MUX, mux::RUN, 1),
];

/// §6.3 step 7: the producers chosen in `p`, in libcaer's order.
pub fn producers_on(p: Producers) -> impl Iterator<Item = ConfigWrite> {
    [
        (p.dvs, w(module::DVS, dvs::RUN, 1)),
        (p.aps, w(module::APS, aps::RUN, 1)),
        (p.imu, w(module::IMU, imu::RUN_ACCELEROMETER, 1)),
        (p.imu, w(module::IMU, imu::RUN_GYROSCOPE, 1)),
        (p.imu, w(module::IMU, imu::RUN_TEMPERATURE, 1)),
        (p.ext_input, w(module::EXTINPUT, extinput::RUN_DETECTOR, 1)),
    ]
    .into_iter()
    .filter_map(|(on, write)| on.then_some(write))
}

/// §6.2: the default configuration for a camera described by `info`, with `biases`.
pub fn default_config(info: &DeviceInfo, biases: &BiasSet) -> Vec<ConfigWrite> {
    let mut out = Vec::with_capacity(128);
    // 1. Biases, in address order.
    out.extend(biases.iter().map(|(b, word)| bias_write(b, word)));
    // 2. Chip configuration.
    chip_defaults(&mut out);
    // 3. FPGA configuration.
    dvs_defaults(info, &mut out);
    aps_defaults(info, &mut out);
    imu_defaults(info, &mut out);
    extinput_defaults(info, &mut out);
    // 4. USB: early-packet delay 8 × 125 µs.
    out.push(w(
        module::USB,
        usb_params::EARLY_PACKET_DELAY,
        cycles(8.0 * 125.0, info.usb_clock_actual_mhz()),
    ));
    out
}

fn chip_defaults(out: &mut Vec<ConfigWrite>) {
    let b = module::BIAS;
    for p in chip::DIGITAL_MUX_0..=chip::BIAS_MUX_0 {
        out.push(w(b, p, 0));
    }
    out.push(w(b, chip::RESET_CALIB_NEURON, 1));
    out.push(w(b, chip::TYPE_N_CALIB_NEURON, 0));
    out.push(w(b, chip::RESET_TEST_PIXEL, 1));
    // 139 (SpecialPixelControl) does not exist on a DAVIS346.
    out.push(w(b, chip::AER_NAROW, 0));
    out.push(w(b, chip::USE_AOUT, 0));
    out.push(w(b, chip::SELECT_GRAY_COUNTER, 1));
    out.push(w(b, chip::TEST_ADC, 0));
}

fn dvs_defaults(info: &DeviceInfo, out: &mut Vec<ConfigWrite>) {
    // MUX: TIMESTAMP_RESET = 0 is not sent (libcaer sends nothing for 0).
    out.push(w(module::MUX, mux::DROP_EXTINPUT_ON_TRANSFER_STALL, 1));
    out.push(w(module::MUX, mux::DROP_DVS_ON_TRANSFER_STALL, 1));
    let d = module::DVS;
    out.push(w(d, dvs::WAIT_ON_TRANSFER_STALL, 0));
    out.push(w(d, dvs::EXTERNAL_AER_CONTROL, 0));
    let (cols, rows) = (info.dvs_columns as u32, info.dvs_rows as u32);
    if info.dvs_has_pixel_filter {
        // Out-of-range coordinates disable a slot.
        for n in 0..8 {
            out.push(w(d, dvs::filter_pixel_row(n), rows));
            out.push(w(d, dvs::filter_pixel_column(n), cols));
        }
    }
    if info.dvs_has_ba_filter {
        out.push(w(d, dvs::FILTER_BACKGROUND_ACTIVITY, 1));
        out.push(w(d, dvs::FILTER_BACKGROUND_ACTIVITY_TIME, 8));
        out.push(w(d, dvs::FILTER_REFRACTORY_PERIOD, 0));
        out.push(w(d, dvs::FILTER_REFRACTORY_PERIOD_TIME, 1));
    }
    if info.dvs_has_roi_filter {
        out.push(w(d, dvs::FILTER_ROI_START_COLUMN, 0));
        out.push(w(d, dvs::FILTER_ROI_START_ROW, 0));
        out.push(w(d, dvs::FILTER_ROI_END_COLUMN, cols.saturating_sub(1)));
        out.push(w(d, dvs::FILTER_ROI_END_ROW, rows.saturating_sub(1)));
    }
    if info.dvs_has_skip_filter {
        out.push(w(d, dvs::FILTER_SKIP_EVENTS, 0));
        out.push(w(d, dvs::FILTER_SKIP_EVENTS_EVERY, 5));
    }
    if info.dvs_has_polarity_filter {
        out.push(w(d, dvs::FILTER_POLARITY_FLATTEN, 0));
        out.push(w(d, dvs::FILTER_POLARITY_SUPPRESS, 0));
        out.push(w(d, dvs::FILTER_POLARITY_SUPPRESS_TYPE, 0));
    }
}

fn aps_defaults(info: &DeviceInfo, out: &mut Vec<ConfigWrite>) {
    let a = module::APS;
    out.push(w(a, aps::WAIT_ON_TRANSFER_STALL, 1));
    if info.aps_has_global_shutter {
        // Chip bit first, then the APS parameter (they must agree).
        out.push(w(module::BIAS, chip::GLOBAL_SHUTTER, 1));
        out.push(w(a, aps::GLOBAL_SHUTTER, 1));
    }
    out.push(w(a, aps::START_COLUMN_0, 0));
    out.push(w(a, aps::START_ROW_0, 0));
    out.push(w(
        a,
        aps::END_COLUMN_0,
        (info.aps_columns as u32).saturating_sub(1),
    ));
    out.push(w(
        a,
        aps::END_ROW_0,
        (info.aps_rows as u32).saturating_sub(1),
    ));
    let adc = info.adc_clock_actual_mhz();
    out.push(w(a, aps::EXPOSURE, cycles(4000.0, adc)));
    out.push(w(a, aps::FRAME_INTERVAL, cycles(40_000.0, adc)));
}

fn imu_defaults(info: &DeviceInfo, out: &mut Vec<ConfigWrite>) {
    let i = module::IMU;
    out.push(w(i, imu::SAMPLE_RATE_DIVIDER, 0));
    out.push(w(i, imu::ACCEL_DLPF, 1));
    out.push(w(i, imu::ACCEL_FULL_SCALE, 1));
    if info.imu_type == 2 {
        out.push(w(i, imu::GYRO_DLPF, 1));
    }
    out.push(w(i, imu::GYRO_FULL_SCALE, 1));
}

fn extinput_defaults(info: &DeviceInfo, out: &mut Vec<ConfigWrite>) {
    let e = module::EXTINPUT;
    let logic = info.logic_clock_actual_mhz();
    out.push(w(e, extinput::DETECT_RISING_EDGES, 0));
    out.push(w(e, extinput::DETECT_FALLING_EDGES, 0));
    out.push(w(e, extinput::DETECT_PULSES, 1));
    out.push(w(e, extinput::DETECT_PULSE_POLARITY, 1));
    out.push(w(e, extinput::DETECT_PULSE_LENGTH, cycles(10.0, logic)));
    if info.extinput_has_generator {
        out.push(w(e, extinput::RUN_GENERATOR, 0));
        out.push(w(e, extinput::GENERATE_PULSE_POLARITY, 1));
        out.push(w(e, extinput::GENERATE_PULSE_INTERVAL, cycles(10.0, logic)));
        out.push(w(e, extinput::GENERATE_PULSE_LENGTH, cycles(5.0, logic)));
        out.push(w(e, extinput::GENERATE_INJECT_ON_RISING_EDGE, 0));
        out.push(w(e, extinput::GENERATE_INJECT_ON_FALLING_EDGE, 0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn producers_filter_keeps_order() {
        let all: Vec<_> = producers_on(Producers::default()).collect();
        assert_eq!(all.len(), 6);
        assert_eq!(all[0], w(1, 3, 1));
        assert_eq!(all[5], w(4, 0, 1));
        let dvs: Vec<_> = producers_on(Producers::DVS_ONLY).collect();
        assert_eq!(dvs, [w(1, 3, 1)]);
    }

    #[test]
    fn default_config_skips_absent_features() {
        let bare = DeviceInfo {
            clock_deviation: 1000,
            usb_clock_mhz: 80,
            ..Default::default()
        };
        let c = default_config(&bare, &BiasSet::libcaer_defaults());
        // 28 biases + 15 chip + 2 MUX + 2 DVS + 7 APS + 4 IMU + 5 EXTINPUT + 1 USB.
        assert_eq!(c.len(), 28 + 15 + 2 + 2 + 7 + 4 + 5 + 1);
        assert_eq!(c.last(), Some(&w(9, 1, 80_000)));
    }
}
