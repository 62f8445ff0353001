//! What the decoder (and the encoder that emulates a device) needs to know about the camera:
//! sensor sizes, orientation flags, IMU type and ADC clock, as read from SYSINFO/DVS/APS/IMU
//! parameters at open (protocol reference §1.6).

use crate::events::{HEIGHT, WIDTH};

/// How the 64-bit event time behaves across a device timestamp reset (special 1).
///
/// Both bases are identical until the first reset and never show 2^31 µs jumps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum TimeBase {
    /// Host-monotonic time (default): `t_us = epoch_us + device_us`. At a reset `epoch_us` becomes
    /// the time reached just before the reset, so time continues from there instead of jumping
    /// back to 0. Events after a reset and before the next timestamp word carry device time 0,
    /// i.e. `t_us = epoch_us`.
    #[default]
    Monotonic,
    /// Device-relative time, exactly as libcaer reports it: `t_us = device_us`, which restarts at
    /// 0 on every reset (events after a reset and before the next timestamp word carry `t_us = 0`).
    Device,
}

/// IMU chip fitted to the camera (IMU module 3, param 0); selects the temperature formula.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ImuType {
    /// No IMU reported (type 0). Samples, if any arrive, use the MPU-6050 temperature formula.
    None,
    /// InvenSense MPU-6050/6150 (type 1): °C = raw / 340 + 35.
    #[default]
    Mpu6050,
    /// InvenSense MPU-9250 (type 2): °C = raw / 333.87 + 21.
    Mpu9250,
}

impl ImuType {
    /// The type for the IMU module's param-0 value (0 none, 1 MPU-6050/6150, 2 MPU-9250; others none).
    pub const fn from_param(value: u32) -> Self {
        match value {
            1 => Self::Mpu6050,
            2 => Self::Mpu9250,
            _ => Self::None,
        }
    }
}

/// Decoder configuration with DAVIS346 defaults ([`DecoderConfig::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecoderConfig {
    /// Raw DVS columns as the device reports them (DVS param 0); X words ≥ this are dropped.
    pub dvs_size_x: u16,
    /// Raw DVS rows (DVS param 1); Y words ≥ this are invalid.
    pub dvs_size_y: u16,
    /// DVS orientation bit 2: output events as (x = row word, y = column word).
    pub dvs_invert_xy: bool,
    /// Raw APS columns (APS param 0); an ROI reaching past this drops the frame.
    pub aps_size_x: u16,
    /// Raw APS rows (APS param 1).
    pub aps_size_y: u16,
    /// APS orientation bit 2: swap X and Y of the assembled frame.
    pub aps_invert_xy: bool,
    /// APS orientation bit 1: mirror columns.
    pub aps_flip_x: bool,
    /// APS orientation bit 0: mirror rows.
    pub aps_flip_y: bool,
    /// IMU chip, for the temperature formula.
    pub imu_type: ImuType,
    /// IMU orientation bit 2: negate accel X and gyro X.
    pub imu_flip_x: bool,
    /// IMU orientation bit 1: negate accel Y and gyro Y.
    pub imu_flip_y: bool,
    /// IMU orientation bit 0: negate accel Z and gyro Z.
    pub imu_flip_z: bool,
    /// Actual ADC clock in MHz (SYSINFO param 4 × param 6 / 1000), converting APS exposure
    /// cycles to µs. The default 30 MHz is a placeholder; read it from the device.
    pub adc_clock_mhz: f32,
    /// Time behaviour across timestamp resets.
    pub time_base: TimeBase,
}

impl Default for DecoderConfig {
    /// A DAVIS346: 346 × 260 DVS and APS, no inversion or flips, MPU-6050 IMU, monotonic time.
    fn default() -> Self {
        Self {
            dvs_size_x: WIDTH,
            dvs_size_y: HEIGHT,
            dvs_invert_xy: false,
            aps_size_x: WIDTH,
            aps_size_y: HEIGHT,
            aps_invert_xy: false,
            aps_flip_x: false,
            aps_flip_y: false,
            imu_type: ImuType::Mpu6050,
            imu_flip_x: false,
            imu_flip_y: false,
            imu_flip_z: false,
            adc_clock_mhz: 30.0,
            time_base: TimeBase::Monotonic,
        }
    }
}

impl DecoderConfig {
    /// Sets the DVS flags from the DVS orientation parameter (DVS param 2, bit 2 = invertXY).
    pub fn with_dvs_orientation(mut self, value: u32) -> Self {
        self.dvs_invert_xy = value & 0b100 != 0;
        self
    }

    /// Sets the APS flags from the APS orientation parameter (APS param 2: bit 2 invertXY,
    /// bit 1 flipX, bit 0 flipY).
    pub fn with_aps_orientation(mut self, value: u32) -> Self {
        self.aps_invert_xy = value & 0b100 != 0;
        self.aps_flip_x = value & 0b010 != 0;
        self.aps_flip_y = value & 0b001 != 0;
        self
    }

    /// Sets the IMU flags from the IMU orientation parameter (IMU param 1: bit 2 flipX, bit 1
    /// flipY, bit 0 flipZ).
    pub fn with_imu_orientation(mut self, value: u32) -> Self {
        self.imu_flip_x = value & 0b100 != 0;
        self.imu_flip_y = value & 0b010 != 0;
        self.imu_flip_z = value & 0b001 != 0;
        self
    }

    /// User-facing DVS size `(width, height)` in pixels: the raw sizes, swapped under invertXY.
    pub const fn dvs_output_size(&self) -> (u16, u16) {
        if self.dvs_invert_xy {
            (self.dvs_size_y, self.dvs_size_x)
        } else {
            (self.dvs_size_x, self.dvs_size_y)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_bits_map_to_flags() {
        let c = DecoderConfig::default()
            .with_dvs_orientation(4)
            .with_aps_orientation(0b011)
            .with_imu_orientation(0b101);
        assert!(c.dvs_invert_xy);
        assert_eq!(c.dvs_output_size(), (260, 346));
        assert!(!c.aps_invert_xy && c.aps_flip_x && c.aps_flip_y);
        assert!(c.imu_flip_x && !c.imu_flip_y && c.imu_flip_z);
        assert_eq!(ImuType::from_param(2), ImuType::Mpu9250);
        assert_eq!(ImuType::from_param(3), ImuType::None);
    }
}
