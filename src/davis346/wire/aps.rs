//! APS (intensity) frame assembly (protocol reference §5.5).
//!
//! A frame arrives as: frame start (special 8/9), optional ROI (four misc-8 high/low byte pairs:
//! start column, start row, end column, end row — accepted at any time, they set the ROI of the
//! following samples), exposure start/end specials and exposure cycles (misc-10 code 0 chunks,
//! least significant first), then per column a reset read (special 11, samples, special 13) and a
//! signal read (special 12, samples, special 13), and finally frame end (special 10).
//!
//! A frame is emitted only if every one of its columns was read completely in both reads; samples
//! beyond the ROI counts are ignored (and counted). The pixel is `reset − signal` clamped to
//! 0..=1023, forced to 1023 (white) when `reset < 384` or `signal == 0`, then shifted left by 6
//! to a 16-bit range.

use super::config::DecoderConfig;
use super::stats::DecodeStats;

/// Smallest reset read considered valid; below it the pixel is forced to white (1023).
pub const MIN_VALID_RESET: u16 = 384;
/// Largest 10-bit ADC value.
pub const ADC_MAX: u16 = 1023;
/// Shift from the 10-bit ADC range to the 16-bit pixel range.
pub const PIXEL_SHIFT: u32 = 6;

/// Region of interest in raw sensor coordinates, inclusive on both ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ApsRoi {
    /// First column.
    pub start_x: u16,
    /// First row.
    pub start_y: u16,
    /// Last column (inclusive).
    pub end_x: u16,
    /// Last row (inclusive).
    pub end_y: u16,
}

impl ApsRoi {
    /// The whole array of `config`'s APS size.
    pub fn full(config: &DecoderConfig) -> Self {
        Self {
            start_x: 0,
            start_y: 0,
            end_x: config.aps_size_x.saturating_sub(1),
            end_y: config.aps_size_y.saturating_sub(1),
        }
    }

    /// Columns × rows covered, or `None` if the ROI is empty, reversed or reaches past the array.
    pub fn size(&self, config: &DecoderConfig) -> Option<(u16, u16)> {
        let valid = self.start_x <= self.end_x
            && self.start_y <= self.end_y
            && self.end_x < config.aps_size_x
            && self.end_y < config.aps_size_y;
        valid.then(|| (self.end_x - self.start_x + 1, self.end_y - self.start_y + 1))
    }

    /// The four coordinates in wire order.
    pub const fn coordinates(&self) -> [u16; 4] {
        [self.start_x, self.start_y, self.end_x, self.end_y]
    }
}

/// One assembled APS frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ApsFrame {
    /// Time of the frame-start special, µs.
    pub start_us: u64,
    /// Time of the frame-end special, µs.
    pub end_us: u64,
    /// Time of the exposure-start special, µs, if one arrived during the frame.
    pub exposure_start_us: Option<u64>,
    /// Time of the exposure-end special, µs, if one arrived during the frame.
    pub exposure_end_us: Option<u64>,
    /// Exposure as reported by the device, in ADC clock cycles (0 if not reported).
    pub exposure_cycles: u32,
    /// `exposure_cycles` converted with the configured ADC clock, µs.
    pub exposure_us: f32,
    /// Global shutter (special 8) rather than rolling shutter (special 9).
    pub global_shutter: bool,
    /// ROI the frame covers, raw sensor coordinates.
    pub roi: ApsRoi,
    /// Pixels per row of `pixels` (ROI columns).
    pub width: u16,
    /// Rows of `pixels` (ROI rows).
    pub height: u16,
    /// Intensities, row-major `width × height`, 16-bit (10-bit ADC value << 6), orientation
    /// flags applied.
    pub pixels: Vec<u16>,
}

/// The 16-bit pixel value of one reset/signal read pair.
#[inline]
pub fn pixel_value(reset: u16, signal: u16) -> u16 {
    let v = if reset < MIN_VALID_RESET || signal == 0 {
        ADC_MAX
    } else {
        (reset as i32 - signal as i32).clamp(0, ADC_MAX as i32) as u16
    };
    v << PIXEL_SHIFT
}

/// How readout positions map to frame pixels for one ROI and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Geometry {
    /// Columns per read (ROI columns, or rows under invertXY).
    pub expected_x: u16,
    /// Samples per column (ROI rows, or columns under invertXY).
    pub expected_y: u16,
    /// Output width (ROI columns).
    pub width: u16,
    flip_x: bool,
    flip_y: bool,
    invert_xy: bool,
}

impl Geometry {
    /// Geometry of `roi`, or `None` if the ROI is invalid for `config`.
    pub(crate) fn new(roi: &ApsRoi, config: &DecoderConfig) -> Option<Self> {
        let (cols, rows) = roi.size(config)?;
        let (expected_x, expected_y) = if config.aps_invert_xy {
            (rows, cols)
        } else {
            (cols, rows)
        };
        Some(Self {
            expected_x,
            expected_y,
            width: cols,
            flip_x: config.aps_flip_x,
            flip_y: config.aps_flip_y,
            invert_xy: config.aps_invert_xy,
        })
    }

    /// Readout positions in one read.
    pub(crate) fn len(&self) -> usize {
        self.expected_x as usize * self.expected_y as usize
    }

    /// Row-major output index of readout position (`cx`, `cy`).
    #[inline]
    pub(crate) fn output_index(&self, cx: u16, cy: u16) -> usize {
        let fx = if self.flip_x {
            self.expected_x - 1 - cx
        } else {
            cx
        };
        let fy = if self.flip_y {
            self.expected_y - 1 - cy
        } else {
            cy
        };
        let (ox, oy) = if self.invert_xy { (fy, fx) } else { (fx, fy) };
        oy as usize * self.width as usize + ox as usize
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Readout {
    Reset = 0,
    Signal = 1,
}

/// Collects the samples of one APS frame.
#[derive(Debug, Clone, Default)]
pub(crate) struct ApsAssembler {
    roi_values: [u16; 4],
    roi_index: u8,
    roi_high: u8,
    roi: Option<ApsRoi>,
    in_frame: bool,
    /// The frame lost structure (short column, bad ROI, ROI change mid-frame) and will be dropped.
    bad: bool,
    samples_seen: bool,
    geometry: Option<Geometry>,
    frame: ApsFrame,
    exposure_chunk: u8,
    readout: Option<Readout>,
    count_x: [u16; 2],
    count_y: u16,
    /// Reset and signal reads in readout order (`cx · expected_y + cy`).
    reads: [Vec<u16>; 2],
    /// A pixel buffer handed back by the caller, reused for the next frame.
    spare: Option<Vec<u16>>,
}

impl ApsAssembler {
    /// Frame start (special 8 or 9) at `t_us`; a frame still open is dropped.
    pub(crate) fn start(
        &mut self,
        t_us: u64,
        global_shutter: bool,
        config: &DecoderConfig,
        stats: &mut DecodeStats,
    ) {
        if self.in_frame {
            stats.aps_frames_dropped += 1;
        }
        let roi = self.roi.unwrap_or_else(|| ApsRoi::full(config));
        self.geometry = Geometry::new(&roi, config);
        self.in_frame = true;
        self.bad = self.geometry.is_none();
        self.samples_seen = false;
        self.exposure_chunk = 0;
        self.readout = None;
        self.count_x = [0, 0];
        self.count_y = 0;
        let pixels = std::mem::take(&mut self.frame.pixels);
        self.frame = ApsFrame {
            start_us: t_us,
            global_shutter,
            roi,
            pixels,
            ..ApsFrame::default()
        };
        self.start_buffers();
    }

    /// Misc-8 code 1 (`high`) or 2 (low): one byte of the next ROI coordinate.
    pub(crate) fn roi_byte(&mut self, high: bool, datum: u8, config: &DecoderConfig) {
        if high {
            self.roi_high = datum;
            return;
        }
        if let Some(slot) = self.roi_values.get_mut(self.roi_index as usize) {
            *slot = (self.roi_high as u16) << 8 | datum as u16;
        }
        self.roi_index += 1;
        if self.roi_index as usize == self.roi_values.len() {
            self.roi_index = 0;
            let [start_x, start_y, end_x, end_y] = self.roi_values;
            let roi = ApsRoi {
                start_x,
                start_y,
                end_x,
                end_y,
            };
            self.roi = Some(roi);
            if self.in_frame {
                if self.samples_seen {
                    self.bad = true;
                } else {
                    self.geometry = Geometry::new(&roi, config);
                    self.frame.roi = roi;
                    self.bad = self.geometry.is_none();
                    self.start_buffers();
                }
            }
        }
    }

    /// Sizes the read buffers for the current geometry (grows only; the largest frame sets it).
    fn start_buffers(&mut self) {
        if let Some(g) = self.geometry {
            for read in &mut self.reads {
                if read.len() < g.len() {
                    read.resize(g.len(), 0);
                }
            }
        }
    }

    /// Exposure start (special 14) or end (special 15) at `t_us`.
    pub(crate) fn exposure_mark(&mut self, t_us: u64, end: bool) {
        if self.in_frame {
            if end {
                self.frame.exposure_end_us = Some(t_us);
            } else {
                self.frame.exposure_start_us = Some(t_us);
            }
        }
    }

    /// Misc-10 code 0: the next 10-bit chunk of the exposure cycles.
    pub(crate) fn exposure_chunk(&mut self, datum: u16, stats: &mut DecodeStats) {
        if !self.in_frame {
            stats.orphan_words += 1;
        } else if self.exposure_chunk < 3 {
            self.frame.exposure_cycles |= ((datum & 0x3FF) as u32) << (10 * self.exposure_chunk);
            self.exposure_chunk += 1;
        } else {
            stats.aps_samples_ignored += 1;
        }
    }

    /// Reset-column start (special 11) or signal-column start (special 12).
    pub(crate) fn column_start(&mut self, signal: bool, stats: &mut DecodeStats) {
        if !self.in_frame {
            stats.orphan_words += 1;
            return;
        }
        self.readout = Some(if signal {
            Readout::Signal
        } else {
            Readout::Reset
        });
        self.count_y = 0;
    }

    /// Column end (special 13): a column that is short of samples spoils the frame.
    pub(crate) fn column_end(&mut self, stats: &mut DecodeStats) {
        if !self.in_frame {
            stats.orphan_words += 1;
            return;
        }
        let (Some(r), Some(g)) = (self.readout.take(), self.geometry) else {
            self.bad = true;
            return;
        };
        let cx = &mut self.count_x[r as usize];
        if *cx < g.expected_x && self.count_y < g.expected_y {
            self.bad = true;
        }
        *cx = cx.saturating_add(1);
    }

    /// APS ADC sample (code 4), 10-bit `value`.
    #[inline]
    pub(crate) fn sample(&mut self, value: u16, stats: &mut DecodeStats) {
        if !self.in_frame {
            stats.orphan_words += 1;
            return;
        }
        self.samples_seen = true;
        let (Some(r), Some(g)) = (self.readout, self.geometry) else {
            stats.aps_samples_ignored += 1;
            return;
        };
        let (cx, cy) = (self.count_x[r as usize], self.count_y);
        self.count_y = cy.saturating_add(1);
        if cx >= g.expected_x || cy >= g.expected_y {
            stats.aps_samples_ignored += 1;
            return;
        }
        let index = cx as usize * g.expected_y as usize + cy as usize;
        if let Some(slot) = self.reads[r as usize].get_mut(index) {
            *slot = value & ADC_MAX;
        }
    }

    /// Frame end (special 10) at `t_us`: emits the frame into `out` if complete.
    pub(crate) fn end(
        &mut self,
        t_us: u64,
        config: &DecoderConfig,
        stats: &mut DecodeStats,
        out: &mut Vec<ApsFrame>,
    ) {
        if !self.in_frame {
            stats.orphan_words += 1;
            return;
        }
        self.in_frame = false;
        self.roi_index = 0;
        let complete = self
            .geometry
            .filter(|g| !self.bad && self.count_x.iter().all(|&c| c >= g.expected_x));
        let Some(g) = complete else {
            stats.aps_frames_dropped += 1;
            return;
        };
        let mut pixels = self.spare.take().unwrap_or_default();
        pixels.clear();
        pixels.resize(g.len(), 0);
        let [reset, signal] = &self.reads;
        for cx in 0..g.expected_x {
            for cy in 0..g.expected_y {
                let i = cx as usize * g.expected_y as usize + cy as usize;
                let (Some(&r), Some(&s)) = (reset.get(i), signal.get(i)) else {
                    continue;
                };
                if let Some(p) = pixels.get_mut(g.output_index(cx, cy)) {
                    *p = pixel_value(r, s);
                }
            }
        }
        let mut frame = std::mem::take(&mut self.frame);
        frame.end_us = t_us;
        frame.width = g.width;
        frame.height = (g.len() / g.width.max(1) as usize) as u16;
        frame.exposure_us = frame.exposure_cycles as f32 / config.adc_clock_mhz;
        frame.pixels = pixels;
        out.push(frame);
        stats.aps_frames += 1;
    }

    /// Timestamp reset: a frame in progress is dropped; samples are ignored until the next start.
    pub(crate) fn reset(&mut self, stats: &mut DecodeStats) {
        if self.in_frame {
            stats.aps_frames_dropped += 1;
            self.in_frame = false;
        }
        self.roi_index = 0;
    }

    /// Takes back a frame's pixel buffer for reuse, so steady-state assembly does not allocate.
    pub(crate) fn recycle(&mut self, pixels: Vec<u16>) {
        if self.spare.is_none() {
            self.spare = Some(pixels);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_rule_matches_reference() {
        assert_eq!(pixel_value(1000, 400), 600 << 6);
        assert_eq!(pixel_value(400, 1000), 0);
        assert_eq!(pixel_value(383, 100), 1023 << 6);
        assert_eq!(pixel_value(1000, 0), 1023 << 6);
        assert_eq!(pixel_value(384, 1), 383 << 6);
    }

    #[test]
    fn geometry_applies_flips_then_swap() {
        let c = DecoderConfig::default().with_aps_orientation(0b111);
        let roi = ApsRoi {
            start_x: 0,
            start_y: 0,
            end_x: 2,
            end_y: 1,
        }; // 3 columns, 2 rows
        let g = Geometry::new(&roi, &c).expect("valid roi");
        assert_eq!((g.expected_x, g.expected_y, g.width), (2, 3, 3));
        // cx 0 → flipped 1 → output row 1; cy 0 → flipped 2 → output column 2.
        assert_eq!(g.output_index(0, 0), 3 + 2);
        assert_eq!(g.output_index(1, 2), 0);
        let bad = ApsRoi { end_x: 346, ..roi };
        assert!(Geometry::new(&bad, &c).is_none());
    }
}
