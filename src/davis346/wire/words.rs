//! Word layout of the bulk-endpoint stream (protocol reference §5.1–§5.3): the bit fields, codes and
//! special-event identifiers shared by the decoder and the encoder.
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

/// Bit 15 set: a timestamp word carrying the low 15 bits of the µs time.
pub const TIMESTAMP_FLAG: u16 = 0x8000;
/// Mask of the 15 timestamp bits of a timestamp word (µs).
pub const TIMESTAMP_MASK: u16 = 0x7FFF;
/// µs added to the time base by one timestamp wrap (2^15).
pub const WRAP_US: u64 = 0x8000;
/// Mask of the 12 data bits of a data word.
pub const DATA_MASK: u16 = 0x0FFF;
/// Largest multiplier one wrap word can carry (12 data bits).
pub const MAX_WRAP_MULTIPLIER: u16 = 0x0FFF;

/// Data-word codes (bits 14..12).
pub mod code {
    /// Special event; the data is a special identifier.
    pub const SPECIAL: u16 = 0;
    /// DVS row address (y).
    pub const Y_ADDRESS: u16 = 1;
    /// DVS column address (x) of an OFF event.
    pub const X_OFF: u16 = 2;
    /// DVS column address (x) of an ON event.
    pub const X_ON: u16 = 3;
    /// APS ADC sample (10 bits).
    pub const APS_SAMPLE: u16 = 4;
    /// Miscellaneous 8-bit datum: sub-code in bits 11..8, datum in bits 7..0.
    pub const MISC8: u16 = 5;
    /// Miscellaneous 10-bit datum: sub-code in bits 11..10, datum in bits 9..0.
    pub const MISC10: u16 = 6;
    /// Timestamp wrap; the data is the number of 2^15 µs wraps.
    pub const WRAP: u16 = 7;
}

/// Device special-event identifiers (code 0 data), protocol reference §5.3.
pub mod special_id {
    /// Reserved; never valid.
    pub const RESERVED: u16 = 0;
    /// Timestamp reset.
    pub const TIMESTAMP_RESET: u16 = 1;
    /// External input, falling edge.
    pub const EXT_INPUT_FALLING: u16 = 2;
    /// External input, rising edge.
    pub const EXT_INPUT_RISING: u16 = 3;
    /// External input, pulse.
    pub const EXT_INPUT_PULSE: u16 = 4;
    /// IMU 6-axis sample starts.
    pub const IMU_START: u16 = 5;
    /// IMU sample ends.
    pub const IMU_END: u16 = 7;
    /// APS frame starts, global shutter.
    pub const APS_FRAME_START_GLOBAL: u16 = 8;
    /// APS frame starts, rolling shutter.
    pub const APS_FRAME_START_ROLLING: u16 = 9;
    /// APS frame ends.
    pub const APS_FRAME_END: u16 = 10;
    /// APS reset-read column starts.
    pub const APS_RESET_COLUMN_START: u16 = 11;
    /// APS signal-read column starts.
    pub const APS_SIGNAL_COLUMN_START: u16 = 12;
    /// APS column (reset or signal read) ends.
    pub const APS_COLUMN_END: u16 = 13;
    /// APS exposure starts.
    pub const APS_EXPOSURE_START: u16 = 14;
    /// APS exposure ends.
    pub const APS_EXPOSURE_END: u16 = 15;
    /// External generator, falling edge.
    pub const EXT_GENERATOR_FALLING: u16 = 16;
    /// External generator, rising edge.
    pub const EXT_GENERATOR_RISING: u16 = 17;
}

/// Misc-8 sub-codes (bits 11..8 of a code-5 word).
pub mod misc8 {
    /// One IMU data byte.
    pub const IMU_DATA: u16 = 0;
    /// High byte of the next APS ROI coordinate.
    pub const ROI_HIGH: u16 = 1;
    /// Low byte of the next APS ROI coordinate (completes it).
    pub const ROI_LOW: u16 = 2;
    /// IMU scale and sensor-mask configuration.
    pub const IMU_SCALE: u16 = 3;
}

/// Misc-10 sub-codes (bits 11..10 of a code-6 word).
pub mod misc10 {
    /// One 10-bit chunk of the APS exposure in ADC clock cycles, least significant first.
    pub const EXPOSURE: u16 = 0;
}

/// A timestamp word for the low 15 bits of `t_us`.
#[inline]
pub const fn timestamp_word(t_us: u64) -> u16 {
    TIMESTAMP_FLAG | (t_us as u16 & TIMESTAMP_MASK)
}

/// A data word with `code` (0..=7) and 12-bit `data` (higher bits are cut off).
#[inline]
pub const fn data_word(code: u16, data: u16) -> u16 {
    ((code & 0x7) << 12) | (data & DATA_MASK)
}

/// A misc-8 word with `sub_code` (0..=15) and one byte `datum`.
#[inline]
pub const fn misc8_word(sub_code: u16, datum: u8) -> u16 {
    data_word(code::MISC8, ((sub_code & 0xF) << 8) | datum as u16)
}

/// A misc-10 word with `sub_code` (0..=3) and 10-bit `datum`.
#[inline]
pub const fn misc10_word(sub_code: u16, datum: u16) -> u16 {
    data_word(code::MISC10, ((sub_code & 0x3) << 10) | (datum & 0x3FF))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn word_builders_place_fields() {
        assert_eq!(timestamp_word(0x1_8001), 0x8001);
        assert_eq!(data_word(code::Y_ADDRESS, 259), 0x1103);
        assert_eq!(data_word(code::X_ON, 345), 0x3159);
        assert_eq!(data_word(code::WRAP, 1), 0x7001);
        assert_eq!(misc8_word(misc8::IMU_SCALE, 0xE5), 0x53E5);
        assert_eq!(misc10_word(misc10::EXPOSURE, 0x3FF), 0x63FF);
        assert_eq!(misc10_word(1, 0), 0x6400);
    }
}
