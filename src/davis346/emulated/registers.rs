//! The emulated camera's register file: the DAVIS346 module/parameter map with access rights,
//! and the validation a real device applies (it stalls whatever it does not accept).

use crate::davis346::bias::BiasAddress;
use crate::davis346::config::{aps, chip, dvs, extinput, imu, module, mux, sysinfo, usb};

/// Highest module address with registers (USB = 9).
const MODULES: usize = 10;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    Absent,
    ReadOnly,
    ReadWrite,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    access: Access,
    value: u32,
}

const ABSENT: Slot = Slot {
    access: Access::Absent,
    value: 0,
};

/// Why the emulated device refused a request (it answers with a STALL).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// No such module.
    UnknownModule,
    /// No such parameter in the module.
    UnknownParam,
    /// A write to a read-only parameter (all of SYSINFO, sizes, feature flags, statistics).
    ReadOnly,
    /// A value that does not fit the parameter (a bias word above 16 bits).
    ValueTooLarge,
    /// Wrong `wLength` / payload size.
    BadLength,
    /// A `bmRequestType`/`bRequest` pair the device does not implement.
    UnknownRequest,
    /// A malformed batched write (`wIndex` ≠ 0, no records, more than 682).
    BadMultiWrite,
    /// Injected by the test configuration.
    Injected,
}

impl Refusal {
    /// The refusal in words (for the request log).
    pub const fn reason(self) -> &'static str {
        match self {
            Refusal::UnknownModule => "unknown module",
            Refusal::UnknownParam => "unknown parameter",
            Refusal::ReadOnly => "write to a read-only parameter",
            Refusal::ValueTooLarge => "value too large for the parameter",
            Refusal::BadLength => "bad request length",
            Refusal::UnknownRequest => "unknown request",
            Refusal::BadMultiWrite => "malformed batched write",
            Refusal::Injected => "stall injected by the test",
        }
    }
}

/// Read-only values the emulated camera reports (SYSINFO and feature flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SysInfo {
    /// Logic version (18 for a current DAVIS346).
    pub logic_version: u32,
    /// Logic patch level (≥ 1 required).
    pub logic_patch: u32,
    /// Chip identifier (DAVIS346B = 5).
    pub chip_id: u32,
    /// Timestamp master.
    pub is_master: bool,
    /// Logic clock, MHz.
    pub logic_clock_mhz: u32,
    /// ADC clock, MHz.
    pub adc_clock_mhz: u32,
    /// USB clock, MHz.
    pub usb_clock_mhz: u32,
    /// Clock deviation, ‰ (1000 = nominal).
    pub clock_deviation: u32,
    /// IMU type (1 = InvenSense 6050/6150).
    pub imu_type: u32,
    /// APS global shutter present.
    pub has_global_shutter: bool,
    /// External-input generator present.
    pub has_generator: bool,
}

impl Default for SysInfo {
    /// A DAVIS346B: logic 18 patch 1, chip 5, logic and ADC at 104 MHz, USB at 80 MHz (no public
    /// source gives a DAVIS346's clocks; these are plausible choices), nominal deviation 1000,
    /// MPU-6050 IMU, global shutter, generator.
    fn default() -> Self {
        Self {
            logic_version: 18,
            logic_patch: 1,
            chip_id: 5,
            is_master: true,
            logic_clock_mhz: 104,
            adc_clock_mhz: 104,
            usb_clock_mhz: 80,
            clock_deviation: 1000,
            imu_type: 1,
            has_global_shutter: true,
            has_generator: true,
        }
    }
}

/// The DAVIS346 register map with current values.
#[derive(Debug, Clone)]
pub struct RegisterFile {
    slots: Vec<[Slot; 256]>,
}

impl RegisterFile {
    /// The register file of a freshly powered DAVIS346 reporting `info`.
    pub fn davis346(info: &SysInfo) -> Self {
        let mut rf = Self {
            slots: vec![[ABSENT; 256]; MODULES],
        };
        rf.map_mux();
        rf.map_dvs();
        rf.map_aps(info);
        rf.map_imu(info);
        rf.map_extinput(info);
        rf.map_bias_chip();
        rf.map_sysinfo(info);
        rf.rw(module::USB, usb::RUN, 0);
        rf.rw(
            module::USB,
            usb::EARLY_PACKET_DELAY,
            // 8 × 125 µs at the reported USB clock, the value libcaer programs.
            1000 * info.usb_clock_mhz * info.clock_deviation / 1000,
        );
        rf
    }

    fn set(&mut self, m: u8, p: u8, access: Access, value: u32) {
        if let Some(slot) = self
            .slots
            .get_mut(m as usize)
            .and_then(|s| s.get_mut(p as usize))
        {
            *slot = Slot { access, value };
        }
    }

    fn rw(&mut self, m: u8, p: u8, v: u32) {
        self.set(m, p, Access::ReadWrite, v);
    }

    fn ro(&mut self, m: u8, p: u8, v: u32) {
        self.set(m, p, Access::ReadOnly, v);
    }

    fn map_mux(&mut self) {
        let m = module::MUX;
        for p in mux::RUN..=mux::DROP_DVS_ON_TRANSFER_STALL {
            self.rw(m, p, 0);
        }
        self.ro(m, mux::HAS_STATISTICS, 1);
        for p in mux::STATISTICS_EXTINPUT_DROPPED..=mux::STATISTICS_DVS_DROPPED + 1 {
            self.ro(m, p, 0);
        }
    }

    fn map_dvs(&mut self) {
        let m = module::DVS;
        self.ro(m, dvs::SIZE_COLUMNS, crate::events::WIDTH as u32);
        self.ro(m, dvs::SIZE_ROWS, crate::events::HEIGHT as u32);
        self.ro(m, dvs::ORIENTATION_INFO, 0);
        for p in dvs::RUN..=dvs::EXTERNAL_AER_CONTROL {
            self.rw(m, p, 0);
        }
        for (has, first, last) in [
            (
                dvs::HAS_PIXEL_FILTER,
                dvs::filter_pixel_row(0),
                dvs::filter_pixel_column(7),
            ),
            (
                dvs::HAS_BACKGROUND_ACTIVITY_FILTER,
                dvs::FILTER_BACKGROUND_ACTIVITY,
                dvs::FILTER_REFRACTORY_PERIOD_TIME,
            ),
            (
                dvs::HAS_ROI_FILTER,
                dvs::FILTER_ROI_START_COLUMN,
                dvs::FILTER_ROI_END_ROW,
            ),
            (
                dvs::HAS_SKIP_FILTER,
                dvs::FILTER_SKIP_EVENTS,
                dvs::FILTER_SKIP_EVENTS_EVERY,
            ),
            (
                dvs::HAS_POLARITY_FILTER,
                dvs::FILTER_POLARITY_FLATTEN,
                dvs::FILTER_POLARITY_SUPPRESS_TYPE,
            ),
        ] {
            self.ro(m, has, 1);
            for p in first..=last {
                self.rw(m, p, 0);
            }
        }
        self.ro(m, dvs::HAS_STATISTICS, 1);
        for p in dvs::STATISTICS_EVENTS_ROW..=dvs::STATISTICS_FILTERED_REFRACTORY_PERIOD + 1 {
            self.ro(m, p, 0);
        }
    }

    fn map_aps(&mut self, info: &SysInfo) {
        let m = module::APS;
        self.ro(m, aps::SIZE_COLUMNS, crate::events::WIDTH as u32);
        self.ro(m, aps::SIZE_ROWS, crate::events::HEIGHT as u32);
        self.ro(m, aps::ORIENTATION_INFO, 0);
        self.ro(m, aps::COLOR_FILTER, 0);
        self.rw(m, aps::RUN, 0);
        self.rw(m, aps::WAIT_ON_TRANSFER_STALL, 0);
        self.ro(m, aps::HAS_GLOBAL_SHUTTER, info.has_global_shutter as u32);
        for p in aps::GLOBAL_SHUTTER..=aps::FRAME_INTERVAL {
            self.rw(m, p, 0);
        }
    }

    fn map_imu(&mut self, info: &SysInfo) {
        let m = module::IMU;
        self.ro(m, imu::TYPE, info.imu_type);
        self.ro(m, imu::ORIENTATION_INFO, 0);
        for p in imu::RUN_ACCELEROMETER..=imu::ACCEL_FULL_SCALE {
            self.rw(m, p, 0);
        }
        self.rw(m, imu::GYRO_DLPF, 0);
        self.rw(m, imu::GYRO_FULL_SCALE, 0);
    }

    fn map_extinput(&mut self, info: &SysInfo) {
        let m = module::EXTINPUT;
        for p in extinput::RUN_DETECTOR..=extinput::DETECT_PULSE_LENGTH {
            self.rw(m, p, 0);
        }
        self.ro(m, extinput::HAS_GENERATOR, info.has_generator as u32);
        if info.has_generator {
            for p in extinput::RUN_GENERATOR..=extinput::GENERATE_INJECT_ON_FALLING_EDGE {
                self.rw(m, p, 0);
            }
        }
    }

    fn map_bias_chip(&mut self) {
        for b in BiasAddress::ALL {
            self.rw(module::BIAS, b.addr(), 0);
        }
        for p in chip::DIGITAL_MUX_0..=chip::TEST_ADC {
            // 139 (SpecialPixelControl) exists only on DAVIS240A/B.
            if p != 139 {
                self.rw(module::BIAS, p, 0);
            }
        }
    }

    fn map_sysinfo(&mut self, i: &SysInfo) {
        let m = module::SYSINFO;
        self.ro(m, sysinfo::LOGIC_VERSION, i.logic_version);
        self.ro(m, sysinfo::CHIP_IDENTIFIER, i.chip_id);
        self.ro(m, sysinfo::DEVICE_IS_MASTER, i.is_master as u32);
        self.ro(m, sysinfo::LOGIC_CLOCK, i.logic_clock_mhz);
        self.ro(m, sysinfo::ADC_CLOCK, i.adc_clock_mhz);
        self.ro(m, sysinfo::USB_CLOCK, i.usb_clock_mhz);
        self.ro(m, sysinfo::CLOCK_DEVIATION, i.clock_deviation);
        self.ro(m, sysinfo::LOGIC_PATCH, i.logic_patch);
    }

    fn slot(&self, m: u8, p: u8) -> Result<Slot, Refusal> {
        let module_slots = self.slots.get(m as usize).ok_or(Refusal::UnknownModule)?;
        if module_slots.iter().all(|s| s.access == Access::Absent) {
            return Err(Refusal::UnknownModule);
        }
        match module_slots.get(p as usize) {
            Some(s) if s.access != Access::Absent => Ok(*s),
            _ => Err(Refusal::UnknownParam),
        }
    }

    /// The value of `(m, p)` (the TIMESTAMP_RESET impulse always reads 0).
    pub fn read(&self, m: u8, p: u8) -> Result<u32, Refusal> {
        let s = self.slot(m, p)?;
        if (m, p) == (module::MUX, mux::TIMESTAMP_RESET) {
            return Ok(0);
        }
        Ok(s.value)
    }

    /// Whether a write of `value` to `(m, p)` would be accepted.
    pub fn check_write(&self, m: u8, p: u8, value: u32) -> Result<(), Refusal> {
        let s = self.slot(m, p)?;
        if s.access != Access::ReadWrite {
            return Err(Refusal::ReadOnly);
        }
        if m == module::BIAS && p < 128 && value > u16::MAX as u32 {
            return Err(Refusal::ValueTooLarge);
        }
        Ok(())
    }

    /// Writes `value` to `(m, p)` after [`RegisterFile::check_write`].
    pub fn write(&mut self, m: u8, p: u8, value: u32) -> Result<(), Refusal> {
        self.check_write(m, p, value)?;
        self.rw(m, p, value);
        Ok(())
    }

    /// Sets a read-only statistic (the device's own counters).
    pub fn set_statistic(&mut self, m: u8, p: u8, value: u32) {
        if let Ok(s) = self.slot(m, p)
            && s.access == Access::ReadOnly
        {
            self.ro(m, p, value);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_refuses_what_a_davis346_lacks() {
        let rf = RegisterFile::davis346(&SysInfo::default());
        assert_eq!(rf.read(module::SYSINFO, sysinfo::LOGIC_VERSION), Ok(18));
        assert_eq!(rf.read(module::DVS, dvs::SIZE_COLUMNS), Ok(346));
        assert_eq!(rf.read(7, 0), Err(Refusal::UnknownModule));
        assert_eq!(rf.read(200, 0), Err(Refusal::UnknownModule));
        assert_eq!(rf.read(module::BIAS, 5), Err(Refusal::UnknownParam));
        assert_eq!(rf.read(module::BIAS, 139), Err(Refusal::UnknownParam));
        assert_eq!(rf.read(module::IMU, 8), Err(Refusal::UnknownParam));
        assert_eq!(
            rf.check_write(module::SYSINFO, sysinfo::LOGIC_VERSION, 18),
            Err(Refusal::ReadOnly)
        );
        assert_eq!(
            rf.check_write(module::DVS, dvs::STATISTICS_EVENTS_DROPPED, 0),
            Err(Refusal::ReadOnly)
        );
        assert_eq!(
            rf.check_write(module::BIAS, 16, 0x1_0000),
            Err(Refusal::ValueTooLarge)
        );
        assert_eq!(rf.read(module::USB, usb::EARLY_PACKET_DELAY), Ok(80_000));
    }

    #[test]
    fn writes_read_back_except_the_reset_impulse() {
        let mut rf = RegisterFile::davis346(&SysInfo::default());
        rf.write(module::BIAS, 16, 0x419D).unwrap();
        assert_eq!(rf.read(module::BIAS, 16), Ok(0x419D));
        rf.write(module::MUX, mux::TIMESTAMP_RESET, 1).unwrap();
        assert_eq!(rf.read(module::MUX, mux::TIMESTAMP_RESET), Ok(0));
        rf.set_statistic(module::MUX, mux::STATISTICS_DVS_DROPPED + 1, 7);
        assert_eq!(rf.read(module::MUX, mux::STATISTICS_DVS_DROPPED + 1), Ok(7));
        rf.set_statistic(module::BIAS, 16, 1); // not a statistic: ignored
        assert_eq!(rf.read(module::BIAS, 16), Ok(0x419D));
    }
}
