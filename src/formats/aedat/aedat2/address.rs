//! The jAER DAVIS address word of AEDAT 2.0 records (vpr-pipeline.md §2.2).
//!
//! Bit 31 separates DVS events (0) from APS samples and IMU samples (1); among bit-31-clear words,
//! bit 10 marks external-input (trigger) events, which are not pixel events. The 9-bit row and
//! 10-bit column are stored mirrored (`raw_x = 345 − x`, `raw_y = 259 − y` with `x`, `y` the USB
//! coordinates, origin top-left).

use crate::events::{HEIGHT, Polarity, WIDTH};

/// Bit 31: set for APS and IMU samples.
const APS_IMU_FLAG: u32 = 1 << 31;
/// Bit 10 with bit 31 clear: external-input event.
const EXTERNAL_INPUT_FLAG: u32 = 1 << 10;
/// Row field, bits 30–22.
const Y_SHIFT: u32 = 22;
const Y_MASK: u32 = 0x1FF;
/// Column field, bits 21–12.
const X_SHIFT: u32 = 12;
const X_MASK: u32 = 0x3FF;
/// DVS polarity, bit 11 (1 = ON).
const POLARITY_SHIFT: u32 = 11;
/// Event type, bits 11–10; `11` with bit 31 set is an IMU sample.
const TYPE_SHIFT: u32 = 10;
const TYPE_IMU: u32 = 3;
/// Largest stored (mirrored) column and row of the DAVIS346.
const RAW_X_MAX: u32 = WIDTH as u32 - 1;
const RAW_Y_MAX: u32 = HEIGHT as u32 - 1;

/// What one address word holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AddressKind {
    /// A DVS polarity event at USB coordinates (`x`, `y`).
    Dvs {
        /// Column, 0..346.
        x: u16,
        /// Row, 0..260.
        y: u16,
        /// ON (bit 11 set) or OFF.
        polarity: Polarity,
    },
    /// An external-input (trigger) event: bit 31 clear, bit 10 set.
    ExternalInput,
    /// An APS ADC sample (bit 31 set, type bits 00, 01 or 10).
    ApsSample,
    /// An IMU sample (bit 31 set, type bits 11).
    ImuSample,
    /// A DVS word whose column or row lies outside the 346 × 260 array.
    OutOfRange,
}

/// Column/row/polarity of a bit-31-clear word, or `OutOfRange`.
#[inline]
fn dvs_fields(address: u32) -> AddressKind {
    let raw_x = (address >> X_SHIFT) & X_MASK;
    let raw_y = (address >> Y_SHIFT) & Y_MASK;
    if raw_x > RAW_X_MAX || raw_y > RAW_Y_MAX {
        return AddressKind::OutOfRange;
    }
    AddressKind::Dvs {
        // Both fit in u16: they are at most 345 and 259.
        x: (RAW_X_MAX - raw_x) as u16,
        y: (RAW_Y_MAX - raw_y) as u16,
        polarity: Polarity::from_bit(((address >> POLARITY_SHIFT) & 1) as u8),
    }
}

/// Classifies and decodes one address word.
///
/// With `external_input_as_dvs` (the reference pipeline's behaviour, vpr-pipeline.md §2.3 and
/// bug 5) external-input words are decoded as DVS events like any bit-31-clear word.
#[inline]
pub fn decode_address(address: u32, external_input_as_dvs: bool) -> AddressKind {
    if address & APS_IMU_FLAG != 0 {
        return if (address >> TYPE_SHIFT) & 3 == TYPE_IMU {
            AddressKind::ImuSample
        } else {
            AddressKind::ApsSample
        };
    }
    if address & EXTERNAL_INPUT_FLAG != 0 && !external_input_as_dvs {
        return AddressKind::ExternalInput;
    }
    dvs_fields(address)
}

/// The address word of a DVS event at USB coordinates (`x`, `y`), or `None` when the pixel is
/// outside the 346 × 260 array.
pub fn encode_dvs_address(x: u16, y: u16, polarity: Polarity) -> Option<u32> {
    if x >= WIDTH || y >= HEIGHT {
        return None;
    }
    let raw_x = RAW_X_MAX - u32::from(x);
    let raw_y = RAW_Y_MAX - u32::from(y);
    Some((raw_y << Y_SHIFT) | (raw_x << X_SHIFT) | (u32::from(polarity.bit()) << POLARITY_SHIFT))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_mirrored_coordinates_and_polarity() {
        // raw_x = 0, raw_y = 0, ON → bottom-right pixel in USB coordinates.
        assert_eq!(
            decode_address(1 << 11, false),
            AddressKind::Dvs {
                x: 345,
                y: 259,
                polarity: Polarity::On
            }
        );
        let word = (259 << 22) | (345 << 12);
        assert_eq!(
            decode_address(word, false),
            AddressKind::Dvs {
                x: 0,
                y: 0,
                polarity: Polarity::Off
            }
        );
    }

    #[test]
    fn classifies_special_words() {
        assert_eq!(decode_address(1 << 10, false), AddressKind::ExternalInput);
        assert!(matches!(
            decode_address(1 << 10, true),
            AddressKind::Dvs { x: 345, y: 259, .. }
        ));
        assert_eq!(decode_address(1 << 31, false), AddressKind::ApsSample);
        assert_eq!(
            decode_address((1 << 31) | (1 << 10), false),
            AddressKind::ApsSample
        );
        assert_eq!(
            decode_address((1 << 31) | (3 << 10), false),
            AddressKind::ImuSample
        );
        assert_eq!(decode_address(346 << 12, false), AddressKind::OutOfRange);
        assert_eq!(decode_address(260 << 22, false), AddressKind::OutOfRange);
    }

    #[test]
    fn encode_inverts_decode() {
        for &(x, y, p) in &[
            (0, 0, Polarity::On),
            (345, 259, Polarity::Off),
            (17, 200, Polarity::On),
        ] {
            let word = encode_dvs_address(x, y, p).unwrap();
            assert_eq!(
                decode_address(word, false),
                AddressKind::Dvs { x, y, polarity: p }
            );
        }
        assert_eq!(encode_dvs_address(346, 0, Polarity::On), None);
        assert_eq!(encode_dvs_address(0, 260, Polarity::On), None);
    }
}
