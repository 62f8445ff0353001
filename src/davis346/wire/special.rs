//! Special events the decoder reports to the caller (protocol reference §5.3).
//!
//! Only the events that mean something to an application are reported: the timestamp reset,
//! external input and generator edges, and the APS frame and exposure markers. The structural
//! markers (IMU start/end, APS column starts/ends) are consumed by the IMU and APS assemblers.
//! Timestamp wraps are not special events (unlike libcaer's 2^31 µs "big wrap", which does not
//! exist here because time is 64-bit).

use super::words::special_id;

/// What a [`SpecialEvent`] reports. The names ([`SpecialKind::name`]) are stable CSV identifiers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SpecialKind {
    /// The device timestamp was reset to 0 (device special 1).
    TimestampReset,
    /// External input falling edge (device special 2).
    ExternalInputFalling,
    /// External input rising edge (device special 3).
    ExternalInputRising,
    /// External input pulse (device special 4).
    ExternalInputPulse,
    /// External generator falling edge (device special 16).
    ExternalGeneratorFalling,
    /// External generator rising edge (device special 17).
    ExternalGeneratorRising,
    /// APS frame start, global shutter (device special 8).
    ApsFrameStartGlobalShutter,
    /// APS frame start, rolling shutter (device special 9).
    ApsFrameStartRollingShutter,
    /// APS frame end (device special 10).
    ApsFrameEnd,
    /// APS exposure start (device special 14).
    ApsExposureStart,
    /// APS exposure end (device special 15).
    ApsExposureEnd,
}

impl SpecialKind {
    /// Every kind, in declaration order.
    pub const ALL: [SpecialKind; 11] = [
        Self::TimestampReset,
        Self::ExternalInputFalling,
        Self::ExternalInputRising,
        Self::ExternalInputPulse,
        Self::ExternalGeneratorFalling,
        Self::ExternalGeneratorRising,
        Self::ApsFrameStartGlobalShutter,
        Self::ApsFrameStartRollingShutter,
        Self::ApsFrameEnd,
        Self::ApsExposureStart,
        Self::ApsExposureEnd,
    ];

    /// Stable snake_case name, used in the `kind` column of the special-event CSV.
    pub const fn name(self) -> &'static str {
        match self {
            Self::TimestampReset => "timestamp_reset",
            Self::ExternalInputFalling => "external_input_falling",
            Self::ExternalInputRising => "external_input_rising",
            Self::ExternalInputPulse => "external_input_pulse",
            Self::ExternalGeneratorFalling => "external_generator_falling",
            Self::ExternalGeneratorRising => "external_generator_rising",
            Self::ApsFrameStartGlobalShutter => "aps_frame_start_global_shutter",
            Self::ApsFrameStartRollingShutter => "aps_frame_start_rolling_shutter",
            Self::ApsFrameEnd => "aps_frame_end",
            Self::ApsExposureStart => "aps_exposure_start",
            Self::ApsExposureEnd => "aps_exposure_end",
        }
    }

    /// The device special identifier (code-0 data) that carries this kind.
    pub const fn device_id(self) -> u16 {
        match self {
            Self::TimestampReset => special_id::TIMESTAMP_RESET,
            Self::ExternalInputFalling => special_id::EXT_INPUT_FALLING,
            Self::ExternalInputRising => special_id::EXT_INPUT_RISING,
            Self::ExternalInputPulse => special_id::EXT_INPUT_PULSE,
            Self::ExternalGeneratorFalling => special_id::EXT_GENERATOR_FALLING,
            Self::ExternalGeneratorRising => special_id::EXT_GENERATOR_RISING,
            Self::ApsFrameStartGlobalShutter => special_id::APS_FRAME_START_GLOBAL,
            Self::ApsFrameStartRollingShutter => special_id::APS_FRAME_START_ROLLING,
            Self::ApsFrameEnd => special_id::APS_FRAME_END,
            Self::ApsExposureStart => special_id::APS_EXPOSURE_START,
            Self::ApsExposureEnd => special_id::APS_EXPOSURE_END,
        }
    }

    /// The kind reported for device special identifier `id`, or `None` for identifiers that are
    /// structural (IMU/APS assembly) or unknown.
    pub const fn from_device_id(id: u16) -> Option<Self> {
        Some(match id {
            special_id::TIMESTAMP_RESET => Self::TimestampReset,
            special_id::EXT_INPUT_FALLING => Self::ExternalInputFalling,
            special_id::EXT_INPUT_RISING => Self::ExternalInputRising,
            special_id::EXT_INPUT_PULSE => Self::ExternalInputPulse,
            special_id::EXT_GENERATOR_FALLING => Self::ExternalGeneratorFalling,
            special_id::EXT_GENERATOR_RISING => Self::ExternalGeneratorRising,
            special_id::APS_FRAME_START_GLOBAL => Self::ApsFrameStartGlobalShutter,
            special_id::APS_FRAME_START_ROLLING => Self::ApsFrameStartRollingShutter,
            special_id::APS_FRAME_END => Self::ApsFrameEnd,
            special_id::APS_EXPOSURE_START => Self::ApsExposureStart,
            special_id::APS_EXPOSURE_END => Self::ApsExposureEnd,
            _ => return None,
        })
    }
}

impl core::fmt::Display for SpecialKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// One reported special event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SpecialEvent {
    /// Time of the event in µs, on the same time base as the polarity events. For a
    /// [`SpecialKind::TimestampReset`] this is the time just *before* the reset (the end of the
    /// old timeline); see the decoder's time-base documentation.
    pub t_us: u64,
    /// What happened.
    pub kind: SpecialKind,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_ids_round_trip_and_names_are_unique() {
        let mut names = std::collections::HashSet::new();
        for kind in SpecialKind::ALL {
            assert_eq!(SpecialKind::from_device_id(kind.device_id()), Some(kind));
            assert!(names.insert(kind.name()));
        }
        for structural in [0, 5, 6, 7, 11, 12, 13, 18, 4095] {
            assert_eq!(SpecialKind::from_device_id(structural), None);
        }
    }
}
