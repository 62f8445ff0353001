//! What a DAVIS346 says about itself at open: SYSINFO and the feature/size parameters
//! (protocol reference §1.6), read in that table's order.
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use crate::davis346::config::{aps, dvs, extinput, imu, module, mux, sysinfo};

/// Logic (FPGA) version a DAVIS346 host requires, exactly.
pub const REQUIRED_LOGIC_VERSION: u32 = 18;
/// Minimum logic patch level.
pub const REQUIRED_LOGIC_PATCH: u32 = 1;
/// Minimum firmware version of an FX3 camera (libcaer 3.3.15 accepts this or newer).
pub const REQUIRED_FIRMWARE_FX3: u8 = 6;
/// Minimum firmware version of an FX2 camera.
pub const REQUIRED_FIRMWARE_FX2: u8 = 4;

/// The parameters read at open after the version gate, in order (§1.6 table).
/// (SYSINFO 0 and 7 — logic version and patch — are read first, by the gate.)
pub const INFO_READS: [(u8, u8); 24] = [
    (module::SYSINFO, sysinfo::CHIP_IDENTIFIER),
    (module::SYSINFO, sysinfo::DEVICE_IS_MASTER),
    (module::SYSINFO, sysinfo::LOGIC_CLOCK),
    (module::SYSINFO, sysinfo::ADC_CLOCK),
    (module::SYSINFO, sysinfo::USB_CLOCK),
    (module::SYSINFO, sysinfo::CLOCK_DEVIATION),
    (module::DVS, dvs::HAS_PIXEL_FILTER),
    (module::DVS, dvs::HAS_BACKGROUND_ACTIVITY_FILTER),
    (module::DVS, dvs::HAS_ROI_FILTER),
    (module::DVS, dvs::HAS_SKIP_FILTER),
    (module::DVS, dvs::HAS_POLARITY_FILTER),
    (module::DVS, dvs::HAS_STATISTICS),
    (module::DVS, dvs::SIZE_COLUMNS),
    (module::DVS, dvs::SIZE_ROWS),
    (module::DVS, dvs::ORIENTATION_INFO),
    (module::APS, aps::COLOR_FILTER),
    (module::APS, aps::HAS_GLOBAL_SHUTTER),
    (module::APS, aps::SIZE_COLUMNS),
    (module::APS, aps::SIZE_ROWS),
    (module::APS, aps::ORIENTATION_INFO),
    (module::IMU, imu::TYPE),
    (module::IMU, imu::ORIENTATION_INFO),
    (module::EXTINPUT, extinput::HAS_GENERATOR),
    (module::MUX, mux::HAS_STATISTICS),
];

/// A DAVIS346's self-description, read once at open.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct DeviceInfo {
    /// Logic (FPGA) version (SYSINFO 0).
    pub logic_version: u32,
    /// Logic patch level (SYSINFO 7).
    pub logic_patch: u32,
    /// Chip identifier: DAVIS346A = 4, B = 5, C = 9 (SYSINFO 1).
    pub chip_id: u32,
    /// The camera is the timestamp master (SYSINFO 2).
    pub is_master: bool,
    /// Logic clock, integer MHz (SYSINFO 3).
    pub logic_clock_mhz: u32,
    /// ADC clock, integer MHz (SYSINFO 4).
    pub adc_clock_mhz: u32,
    /// USB clock, integer MHz (SYSINFO 5).
    pub usb_clock_mhz: u32,
    /// Clock deviation factor, ‰ (SYSINFO 6): actual clock = clock × deviation / 1000.
    pub clock_deviation: u32,
    /// The DVS pixel filter exists.
    pub dvs_has_pixel_filter: bool,
    /// The DVS background-activity / refractory filter exists.
    pub dvs_has_ba_filter: bool,
    /// The DVS ROI filter exists.
    pub dvs_has_roi_filter: bool,
    /// The DVS skip filter exists.
    pub dvs_has_skip_filter: bool,
    /// The DVS polarity filter exists.
    pub dvs_has_polarity_filter: bool,
    /// The DVS keeps statistics.
    pub dvs_has_statistics: bool,
    /// Raw DVS columns (346).
    pub dvs_columns: u16,
    /// Raw DVS rows (260).
    pub dvs_rows: u16,
    /// DVS orientation bits (bit 2 = invertXY).
    pub dvs_orientation: u32,
    /// APS colour filter code (0 = mono).
    pub aps_color_filter: u32,
    /// The APS has a global shutter.
    pub aps_has_global_shutter: bool,
    /// APS columns.
    pub aps_columns: u16,
    /// APS rows.
    pub aps_rows: u16,
    /// APS orientation bits (bit 2 invertXY, bit 1 flipX, bit 0 flipY).
    pub aps_orientation: u32,
    /// IMU type: 0 none, 1 InvenSense 6050/6150, 2 InvenSense 9250.
    pub imu_type: u32,
    /// IMU orientation bits (bit 2 flipX, bit 1 flipY, bit 0 flipZ).
    pub imu_orientation: u32,
    /// The external-input generator exists.
    pub extinput_has_generator: bool,
    /// The MUX keeps statistics (drop counters).
    pub mux_has_statistics: bool,
}

impl DeviceInfo {
    /// Stores `value` read from `(module, param)` of [`INFO_READS`]; other addresses are ignored.
    pub fn set(&mut self, module_addr: u8, param: u8, value: u32) {
        let b = value != 0;
        let size = value.min(u16::MAX as u32) as u16;
        match (module_addr, param) {
            (module::SYSINFO, sysinfo::LOGIC_VERSION) => self.logic_version = value,
            (module::SYSINFO, sysinfo::LOGIC_PATCH) => self.logic_patch = value,
            (module::SYSINFO, sysinfo::CHIP_IDENTIFIER) => self.chip_id = value,
            (module::SYSINFO, sysinfo::DEVICE_IS_MASTER) => self.is_master = b,
            (module::SYSINFO, sysinfo::LOGIC_CLOCK) => self.logic_clock_mhz = value,
            (module::SYSINFO, sysinfo::ADC_CLOCK) => self.adc_clock_mhz = value,
            (module::SYSINFO, sysinfo::USB_CLOCK) => self.usb_clock_mhz = value,
            (module::SYSINFO, sysinfo::CLOCK_DEVIATION) => self.clock_deviation = value,
            (module::DVS, dvs::HAS_PIXEL_FILTER) => self.dvs_has_pixel_filter = b,
            (module::DVS, dvs::HAS_BACKGROUND_ACTIVITY_FILTER) => self.dvs_has_ba_filter = b,
            (module::DVS, dvs::HAS_ROI_FILTER) => self.dvs_has_roi_filter = b,
            (module::DVS, dvs::HAS_SKIP_FILTER) => self.dvs_has_skip_filter = b,
            (module::DVS, dvs::HAS_POLARITY_FILTER) => self.dvs_has_polarity_filter = b,
            (module::DVS, dvs::HAS_STATISTICS) => self.dvs_has_statistics = b,
            (module::DVS, dvs::SIZE_COLUMNS) => self.dvs_columns = size,
            (module::DVS, dvs::SIZE_ROWS) => self.dvs_rows = size,
            (module::DVS, dvs::ORIENTATION_INFO) => self.dvs_orientation = value,
            (module::APS, aps::COLOR_FILTER) => self.aps_color_filter = value,
            (module::APS, aps::HAS_GLOBAL_SHUTTER) => self.aps_has_global_shutter = b,
            (module::APS, aps::SIZE_COLUMNS) => self.aps_columns = size,
            (module::APS, aps::SIZE_ROWS) => self.aps_rows = size,
            (module::APS, aps::ORIENTATION_INFO) => self.aps_orientation = value,
            (module::IMU, imu::TYPE) => self.imu_type = value,
            (module::IMU, imu::ORIENTATION_INFO) => self.imu_orientation = value,
            (module::EXTINPUT, extinput::HAS_GENERATOR) => self.extinput_has_generator = b,
            (module::MUX, mux::HAS_STATISTICS) => self.mux_has_statistics = b,
            _ => {}
        }
    }

    fn actual_mhz(&self, clock_mhz: u32) -> f64 {
        clock_mhz as f64 * self.clock_deviation as f64 / 1000.0
    }

    /// Actual logic clock, MHz (clock × deviation / 1000).
    pub fn logic_clock_actual_mhz(&self) -> f64 {
        self.actual_mhz(self.logic_clock_mhz)
    }

    /// Actual ADC clock, MHz.
    pub fn adc_clock_actual_mhz(&self) -> f64 {
        self.actual_mhz(self.adc_clock_mhz)
    }

    /// Actual USB clock, MHz.
    pub fn usb_clock_actual_mhz(&self) -> f64 {
        self.actual_mhz(self.usb_clock_mhz)
    }

    /// DVS invertXY (orientation bit 2): the user-facing sizes are swapped.
    pub fn dvs_invert_xy(&self) -> bool {
        self.dvs_orientation & 0b100 != 0
    }

    /// The chip's name from its identifier.
    pub fn chip_name(&self) -> &'static str {
        match self.chip_id {
            4 => "DAVIS346A",
            5 => "DAVIS346B",
            9 => "DAVIS346C",
            _ => "unknown DAVIS chip",
        }
    }
}

/// Device clock cycles for `us` µs at `clock_mhz` MHz, rounded (protocol reference §7.10).
pub fn cycles(us: f64, clock_mhz: f64) -> u32 {
    let c = (us * clock_mhz).round();
    if c.is_finite() && c > 0.0 {
        c.min(u32::MAX as f64) as u32
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_conversion_uses_deviation() {
        let info = DeviceInfo {
            usb_clock_mhz: 80,
            clock_deviation: 1000,
            ..Default::default()
        };
        assert_eq!(cycles(1000.0, info.usb_clock_actual_mhz()), 80_000);
        let skewed = DeviceInfo {
            clock_deviation: 1010,
            ..info
        };
        assert_eq!(cycles(1000.0, skewed.usb_clock_actual_mhz()), 80_800);
        assert_eq!(cycles(-1.0, 80.0), 0);
    }

    #[test]
    fn set_ignores_unknown_addresses() {
        let mut info = DeviceInfo::default();
        info.set(module::DVS, dvs::SIZE_COLUMNS, 346);
        info.set(module::DVS, 200, 7);
        assert_eq!(info.dvs_columns, 346);
        assert_eq!(
            info,
            DeviceInfo {
                dvs_columns: 346,
                ..Default::default()
            }
        );
    }
}
