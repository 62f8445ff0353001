//! The encoder: events, specials, IMU samples and APS frames → the device's word stream.
//!
//! The encoder plays the device. It tracks the same state a [`super::Decoder`] with the same
//! [`DecoderConfig`] will have (device time, wrap base, last valid row) and emits only the words
//! needed to move that state:
//!
//! - a timestamp word when an item's time differs from the current device time;
//! - wrap words first when the time is past the current 2^15 µs window (one wrap word carries up
//!   to 4095 wraps, so a long gap costs one word per ~134 s);
//! - a Y word only when the row changes, then one X word per event.
//!
//! All times given to the encoder are **device time** (µs since the last reset, as the camera
//! counts); they must never decrease. After [`Encoder::encode_timestamp_reset`] the device time
//! is 0 again. Coordinates are in the decoder's output orientation (the encoder swaps them back
//! when DVS invertXY is configured); a coordinate outside the configured sensor is encoded as is
//! and the decoder will count it invalid — except that a row ≥ the row count is not remembered,
//! exactly as the decoder does not.
//!
//! Every method appends little-endian bytes to a caller-owned `Vec<u8>`. `encode_events`
//! reserves the worst case (6 bytes per event) once per call, so a caller that reuses a buffer of
//! that capacity (cleared between calls) never allocates; rare multi-word wrap gaps may grow it.

use super::aps::{ADC_MAX, ApsFrame, Geometry, PIXEL_SHIFT};
use super::config::DecoderConfig;
use super::error::WireError;
use super::imu::ImuRaw;
use super::special::SpecialKind;
use super::words::{
    DATA_MASK, MAX_WRAP_MULTIPLIER, TIMESTAMP_MASK, WRAP_US, code, data_word, misc8, misc8_word,
    misc10, misc10_word, special_id, timestamp_word,
};
use crate::events::Event;

/// Streaming DAVIS word encoder (the inverse of [`super::Decoder`]).
#[derive(Debug, Clone)]
pub struct Encoder {
    config: DecoderConfig,
    /// Device time the decoder will be at after the words emitted so far, µs.
    device_us: u64,
    /// Wrap base the decoder will be at, µs (multiple of 2^15).
    wrap_add_us: u64,
    /// Row word the decoder will use for the next X word.
    last_row: u16,
}

impl Default for Encoder {
    /// An encoder for a default DAVIS346.
    fn default() -> Self {
        Self::new(DecoderConfig::default())
    }
}

#[inline]
fn push_word(out: &mut Vec<u8>, word: u16) {
    out.extend_from_slice(&word.to_le_bytes());
}

impl Encoder {
    /// An encoder at stream start (device time 0, row 0), emulating a device that a decoder
    /// configured with `config` reads.
    pub fn new(config: DecoderConfig) -> Self {
        Self {
            config,
            device_us: 0,
            wrap_add_us: 0,
            last_row: 0,
        }
    }

    /// Current device time (what the decoder's next event would carry in device time), µs.
    pub fn device_time_us(&self) -> u64 {
        self.device_us
    }

    fn check_time(&self, index: usize, t_us: u64) -> Result<(), WireError> {
        if t_us < self.device_us {
            return Err(WireError::TimeWentBackwards {
                index,
                t_us,
                now_us: self.device_us,
            });
        }
        Ok(())
    }

    /// Moves device time to `t_us` (µs, ≥ the current time; checked by callers).
    #[inline]
    fn advance(&mut self, t_us: u64, out: &mut Vec<u8>) {
        if t_us == self.device_us {
            return;
        }
        let window = t_us & !(TIMESTAMP_MASK as u64);
        if window != self.wrap_add_us {
            let mut wraps = (window - self.wrap_add_us) / WRAP_US;
            while wraps > 0 {
                let n = wraps.min(MAX_WRAP_MULTIPLIER as u64);
                push_word(out, data_word(code::WRAP, n as u16));
                wraps -= n;
            }
            self.wrap_add_us = window;
            self.device_us = window;
        }
        if t_us != self.device_us {
            push_word(out, timestamp_word(t_us));
            self.device_us = t_us;
        }
    }

    /// Emits the words that bring the decoder's time to `t_us` without any event (wraps and/or
    /// a timestamp word; nothing if already there).
    pub fn encode_time(&mut self, t_us: u64, out: &mut Vec<u8>) -> Result<(), WireError> {
        self.check_time(0, t_us)?;
        self.advance(t_us, out);
        Ok(())
    }

    /// Encodes polarity events (non-decreasing device time, coordinates < 4096). Validates all
    /// events first: on error nothing is written.
    pub fn encode_events(&mut self, events: &[Event], out: &mut Vec<u8>) -> Result<(), WireError> {
        let mut now = self.device_us;
        for (index, e) in events.iter().enumerate() {
            if e.t_us < now {
                return Err(WireError::TimeWentBackwards {
                    index,
                    t_us: e.t_us,
                    now_us: now,
                });
            }
            if e.x > DATA_MASK || e.y > DATA_MASK {
                return Err(WireError::CoordinateTooLarge {
                    index,
                    x: e.x,
                    y: e.y,
                });
            }
            now = e.t_us;
        }
        out.reserve(events.len() * 6);
        let invert = self.config.dvs_invert_xy;
        let size_y = self.config.dvs_size_y;
        for e in events {
            if e.t_us != self.device_us {
                self.advance(e.t_us, out);
            }
            let (row, column) = if invert { (e.x, e.y) } else { (e.y, e.x) };
            if row != self.last_row {
                push_word(out, data_word(code::Y_ADDRESS, row));
                if row < size_y {
                    self.last_row = row;
                }
            }
            push_word(
                out,
                data_word(code::X_OFF | e.polarity.bit() as u16, column),
            );
        }
        Ok(())
    }

    /// Encodes a special event at device time `t_us`. [`SpecialKind::TimestampReset`] behaves as
    /// [`Encoder::encode_timestamp_reset`]. APS frame/exposure markers are emitted bare (use
    /// [`Encoder::encode_aps_frame`] for a whole frame).
    pub fn encode_special(
        &mut self,
        t_us: u64,
        kind: SpecialKind,
        out: &mut Vec<u8>,
    ) -> Result<(), WireError> {
        self.check_time(0, t_us)?;
        self.advance(t_us, out);
        push_word(out, data_word(code::SPECIAL, kind.device_id()));
        if kind == SpecialKind::TimestampReset {
            self.device_us = 0;
            self.wrap_add_us = 0;
        }
        Ok(())
    }

    /// Encodes a timestamp reset at device time `t_us`; device time is 0 afterwards (the row is
    /// kept, as the decoder keeps it).
    pub fn encode_timestamp_reset(
        &mut self,
        t_us: u64,
        out: &mut Vec<u8>,
    ) -> Result<(), WireError> {
        self.encode_special(t_us, SpecialKind::TimestampReset, out)
    }

    /// Encodes one IMU sample ending at device time `t_us`: IMU start, scale word (all sensors),
    /// the 14 data bytes, IMU end.
    pub fn encode_imu(
        &mut self,
        t_us: u64,
        raw: &ImuRaw,
        out: &mut Vec<u8>,
    ) -> Result<(), WireError> {
        self.check_time(0, t_us)?;
        self.advance(t_us, out);
        push_word(out, data_word(code::SPECIAL, special_id::IMU_START));
        push_word(out, misc8_word(misc8::IMU_SCALE, raw.scale_byte()));
        for byte in raw.bytes() {
            push_word(out, misc8_word(misc8::IMU_DATA, byte));
        }
        push_word(out, data_word(code::SPECIAL, special_id::IMU_END));
        Ok(())
    }

    /// Encodes a whole APS frame so that the decoder reproduces it: frame start at `start_us`,
    /// ROI, exposure start (if set), all reset reads, exposure end (if set), the exposure cycles,
    /// all signal reads, frame end at `end_us`. Pixels (16-bit, low 6 bits ignored) are sent as
    /// reset = 1023, signal = 1023 − value; 1023 is sent as signal 0, which decodes to 1023 too.
    pub fn encode_aps_frame(
        &mut self,
        frame: &ApsFrame,
        out: &mut Vec<u8>,
    ) -> Result<(), WireError> {
        let times = [
            Some(frame.start_us),
            frame.exposure_start_us,
            frame.exposure_end_us,
            Some(frame.end_us),
        ];
        let mut now = self.device_us;
        for t in times.into_iter().flatten() {
            if t < now {
                return Err(WireError::TimeWentBackwards {
                    index: 0,
                    t_us: t,
                    now_us: now,
                });
            }
            now = t;
        }
        let geometry = Geometry::new(&frame.roi, &self.config)
            .ok_or(WireError::InvalidFrame("ROI outside the APS array"))?;
        if frame.width != geometry.width || frame.pixels.len() != geometry.len() {
            return Err(WireError::InvalidFrame(
                "width/pixel count do not match the ROI",
            ));
        }
        if frame.exposure_cycles >= 1 << 30 {
            return Err(WireError::InvalidFrame("exposure cycles exceed 30 bits"));
        }
        self.advance(frame.start_us, out);
        let start = if frame.global_shutter {
            special_id::APS_FRAME_START_GLOBAL
        } else {
            special_id::APS_FRAME_START_ROLLING
        };
        push_word(out, data_word(code::SPECIAL, start));
        for c in frame.roi.coordinates() {
            push_word(out, misc8_word(misc8::ROI_HIGH, (c >> 8) as u8));
            push_word(out, misc8_word(misc8::ROI_LOW, c as u8));
        }
        if let Some(t) = frame.exposure_start_us {
            self.advance(t, out);
            push_word(
                out,
                data_word(code::SPECIAL, special_id::APS_EXPOSURE_START),
            );
        }
        self.encode_reads(&geometry, frame, false, out);
        if let Some(t) = frame.exposure_end_us {
            self.advance(t, out);
            push_word(out, data_word(code::SPECIAL, special_id::APS_EXPOSURE_END));
        }
        for k in 0..3 {
            push_word(
                out,
                misc10_word(
                    misc10::EXPOSURE,
                    ((frame.exposure_cycles >> (10 * k)) & 0x3FF) as u16,
                ),
            );
        }
        self.encode_reads(&geometry, frame, true, out);
        self.advance(frame.end_us, out);
        push_word(out, data_word(code::SPECIAL, special_id::APS_FRAME_END));
        Ok(())
    }

    /// All columns of one read (reset or signal) in readout order.
    fn encode_reads(&self, g: &Geometry, frame: &ApsFrame, signal: bool, out: &mut Vec<u8>) {
        let column_start = if signal {
            special_id::APS_SIGNAL_COLUMN_START
        } else {
            special_id::APS_RESET_COLUMN_START
        };
        for cx in 0..g.expected_x {
            push_word(out, data_word(code::SPECIAL, column_start));
            for cy in 0..g.expected_y {
                let value = if signal {
                    let pixel = frame
                        .pixels
                        .get(g.output_index(cx, cy))
                        .copied()
                        .unwrap_or(0)
                        >> PIXEL_SHIFT;
                    ADC_MAX - pixel.min(ADC_MAX)
                } else {
                    ADC_MAX
                };
                push_word(out, data_word(code::APS_SAMPLE, value));
            }
            push_word(out, data_word(code::SPECIAL, special_id::APS_COLUMN_END));
        }
    }

    /// Appends one raw word, bypassing the encoder's model of the decoder (its time and row are
    /// not updated). For tests that need invalid, unknown or hand-made words.
    pub fn encode_raw_word(&mut self, word: u16, out: &mut Vec<u8>) {
        push_word(out, word);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;

    fn words(bytes: &[u8]) -> Vec<u16> {
        bytes
            .chunks_exact(2)
            .map(|p| u16::from_le_bytes([p[0], p[1]]))
            .collect()
    }

    #[test]
    fn rows_are_sent_once_and_time_only_when_it_changes() {
        let mut enc = Encoder::default();
        let mut out = Vec::new();
        let ev = [
            Event::new(0, 1, 0, Polarity::On),
            Event::new(0, 2, 0, Polarity::Off),
            Event::new(5, 3, 0, Polarity::On),
            Event::new(5, 4, 9, Polarity::On),
        ];
        enc.encode_events(&ev, &mut out).unwrap();
        assert_eq!(
            words(&out),
            vec![0x3001, 0x2002, 0x8005, 0x3003, 0x1009, 0x3004]
        );
    }

    #[test]
    fn long_gaps_use_multiplier_wraps() {
        let mut enc = Encoder::default();
        let mut out = Vec::new();
        let t = 5000 * WRAP_US + 7;
        enc.encode_time(t, &mut out).unwrap();
        assert_eq!(words(&out), vec![0x7FFF, 0x7000 | 905, 0x8007]);
        assert_eq!(enc.device_time_us(), t);
        // Landing exactly on a wrap boundary needs no timestamp word.
        out.clear();
        enc.encode_time(5001 * WRAP_US, &mut out).unwrap();
        assert_eq!(words(&out), vec![0x7001]);
    }

    #[test]
    fn invalid_input_is_refused_without_output() {
        let mut enc = Encoder::default();
        let mut out = Vec::new();
        enc.encode_time(100, &mut out).unwrap();
        out.clear();
        let back = [
            Event::new(100, 1, 1, Polarity::On),
            Event::new(99, 1, 1, Polarity::On),
        ];
        assert_eq!(
            enc.encode_events(&back, &mut out),
            Err(WireError::TimeWentBackwards {
                index: 1,
                t_us: 99,
                now_us: 100
            })
        );
        let big = [Event::new(100, 4096, 1, Polarity::On)];
        assert!(matches!(
            enc.encode_events(&big, &mut out),
            Err(WireError::CoordinateTooLarge { .. })
        ));
        assert!(
            enc.encode_special(50, SpecialKind::ExternalInputPulse, &mut out)
                .is_err()
        );
        assert!(out.is_empty());
    }

    #[test]
    fn reset_restarts_device_time() {
        let mut enc = Encoder::default();
        let mut out = Vec::new();
        enc.encode_timestamp_reset(70_000, &mut out).unwrap();
        assert_eq!(
            words(&out),
            vec![0x7002, 0x8000 | (70_000 - 2 * 32_768) as u16, 0x0001]
        );
        assert_eq!(enc.device_time_us(), 0);
    }
}
