//! The decoder: bulk-endpoint bytes → polarity events, special events, IMU samples, APS frames.
//!
//! # Time
//!
//! The device sends 15-bit timestamps plus wrap words; the decoder keeps a 64-bit `wrap_add`
//! (µs) so time never overflows and never shows libcaer's 2^31 µs "big wrap" jumps:
//!
//! - timestamp word: `device_us = wrap_add + (word & 0x7FFF)`;
//! - wrap word (code 7, data `n`): `wrap_add += 0x8000 · n`, `device_us = wrap_add` (no special
//!   event is reported);
//! - timestamp reset (special 1): `wrap_add = device_us = 0`.
//!
//! Events carry the time of the latest timestamp/wrap word before them, so events before the first
//! timestamp word have device time 0, and so do events after a reset until the next timestamp
//! word. What `t_us` is across resets depends on [`TimeBase`]:
//!
//! - [`TimeBase::Monotonic`] (default): `t_us = epoch_us + device_us`, and a reset sets
//!   `epoch_us` to the time reached just before it. Time therefore continues where it was
//!   (events right after a reset carry `t_us = epoch_us`, i.e. device time 0) and is monotonic
//!   across resets and wraps whenever the device timestamps are.
//! - [`TimeBase::Device`]: `t_us = device_us`, exactly libcaer's values (restarting at 0).
//!
//! In both bases the [`SpecialKind::TimestampReset`] event carries the time just before the
//! reset, which in monotonic time is also the new `epoch_us`.
//!
//! # Addressing
//!
//! A Y word (code 1) sets the row for the X words (codes 2/3, polarity = code & 1) that follow.
//! Y ≥ the DVS row count is counted and ignored (the last valid row stays, and survives resets);
//! X ≥ the DVS column count is counted and dropped. Before any Y word the row is 0. With DVS
//! invertXY the output is (x = row word, y = column word); range checks use the raw sizes.
//!
//! # Allocation
//!
//! `decode` reserves room for one event per word in the caller's vector once per transfer; a
//! caller that reuses a vector of at least `transfer_bytes / 2` capacity (cleared between
//! transfers) never allocates. Specials and IMU samples are pushed to the caller's
//! [`Sideband`] vectors (reuse them too). An emitted APS frame owns its pixel buffer; hand it back
//! with [`Decoder::recycle_frame`] to make frame assembly allocation-free as well.

use super::aps::{ApsAssembler, ApsFrame};
use super::config::{DecoderConfig, TimeBase};
use super::error::WireError;
use super::imu::{ImuAssembler, ImuSample};
use super::special::{SpecialEvent, SpecialKind};
use super::stats::DecodeStats;
use super::words::{DATA_MASK, TIMESTAMP_MASK, WRAP_US, misc8, misc10, special_id};
use crate::events::{Event, EventBatch, Polarity};
use core::mem::MaybeUninit;

/// Everything a transfer yields besides polarity events. Reuse one across transfers (`clear`).
#[derive(Debug, Clone, Default)]
pub struct Sideband {
    /// Special events, oldest first.
    pub specials: Vec<SpecialEvent>,
    /// IMU samples, oldest first.
    pub imu: Vec<ImuSample>,
    /// Complete APS frames, oldest first.
    pub frames: Vec<ApsFrame>,
}

impl Sideband {
    /// Empty vectors with room for `specials` special events and `imu` samples.
    pub fn with_capacity(specials: usize, imu: usize) -> Self {
        Self {
            specials: Vec::with_capacity(specials),
            imu: Vec::with_capacity(imu),
            frames: Vec::new(),
        }
    }

    /// Forgets all items, keeping the allocations.
    pub fn clear(&mut self) {
        self.specials.clear();
        self.imu.clear();
        self.frames.clear();
    }
}

/// Loop registers of one transfer (kept out of `self` so they stay in CPU registers).
struct Regs {
    epoch: u64,
    base: u64,
    now: u64,
    last_y: u16,
    written: usize,
    on: u64,
    /// Words that are neither X nor timestamp words.
    slow_words: u64,
    ts_words: u64,
    regressions: u64,
    invalid_y: u64,
}

/// Streaming DAVIS decoder; state (time, last row, IMU/APS assembly) carries across transfers.
#[derive(Debug, Clone)]
pub struct Decoder {
    config: DecoderConfig,
    /// µs added by wraps since the last reset (device time base).
    wrap_add_us: u64,
    /// Device time of the latest timestamp/wrap word, µs.
    device_us: u64,
    /// Offset added to device time to form output time, µs (0 in [`TimeBase::Device`]).
    epoch_us: u64,
    /// Last valid row word.
    last_y: u16,
    imu: ImuAssembler,
    aps: ApsAssembler,
    stats: DecodeStats,
}

impl Default for Decoder {
    /// A decoder for a default DAVIS346 ([`DecoderConfig::default`]).
    fn default() -> Self {
        Self::new(DecoderConfig::default())
    }
}

impl Decoder {
    /// A decoder at stream start (time 0, row 0, no IMU sample or APS frame open).
    pub fn new(config: DecoderConfig) -> Self {
        Self {
            config,
            wrap_add_us: 0,
            device_us: 0,
            epoch_us: 0,
            last_y: 0,
            imu: ImuAssembler::default(),
            aps: ApsAssembler::default(),
            stats: DecodeStats::default(),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &DecoderConfig {
        &self.config
    }

    /// Totals so far.
    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }

    /// Zeroes the totals (decoder state is kept).
    pub fn reset_stats(&mut self) {
        self.stats = DecodeStats::default();
    }

    /// Current output time (what the next event would carry), µs.
    pub fn time_us(&self) -> u64 {
        self.epoch_us.wrapping_add(self.device_us)
    }

    /// Current device-relative time (since the last reset), µs.
    pub fn device_time_us(&self) -> u64 {
        self.device_us
    }

    /// Offset of output time over device time, µs (changes only at resets, monotonic base only).
    pub fn epoch_us(&self) -> u64 {
        self.epoch_us
    }

    /// Row that the next X word will use.
    pub fn last_y(&self) -> u16 {
        self.last_y
    }

    /// Hands an emitted frame's pixel buffer back for reuse by the next frame.
    pub fn recycle_frame(&mut self, frame: ApsFrame) {
        self.aps.recycle(frame.pixels);
    }

    /// Decodes one transfer, appending polarity events to `events` and everything else to
    /// `side`; returns the number of events appended. An odd trailing byte is dropped and
    /// counted. Never fails and never panics, whatever the bytes.
    pub fn decode(
        &mut self,
        transfer: &[u8],
        events: &mut Vec<Event>,
        side: &mut Sideband,
    ) -> usize {
        self.stats.transfers += 1;
        self.stats.bytes += transfer.len() as u64;
        let (words, odd) = transfer.split_at(transfer.len() & !1);
        self.stats.odd_bytes += odd.len() as u64;
        if self.config.dvs_invert_xy {
            self.decode_words::<true>(words, events, side)
        } else {
            self.decode_words::<false>(words, events, side)
        }
    }

    /// [`Decoder::decode`] into a fixed-capacity batch. Refuses (decoding nothing) unless the
    /// batch has room for one event per word, so it never allocates.
    pub fn decode_batch(
        &mut self,
        transfer: &[u8],
        batch: &mut EventBatch,
        side: &mut Sideband,
    ) -> Result<usize, WireError> {
        let needed = transfer.len() / 2;
        if batch.remaining() < needed {
            return Err(WireError::BatchTooSmall {
                needed,
                remaining: batch.remaining(),
            });
        }
        Ok(self.decode(transfer, batch.as_mut_vec(), side))
    }

    /// The word loop. Words are taken four at a time: when all four are X words (the bulk of a
    /// row-wise AER stream) they are written as four events with one capacity check and no
    /// branches; any other group goes word by word through [`Decoder::step`]. Time, row and the
    /// hot counters live in registers ([`Regs`]) for the whole transfer.
    #[inline(always)]
    fn decode_words<const INVERT_XY: bool>(
        &mut self,
        words: &[u8],
        events: &mut Vec<Event>,
        side: &mut Sideband,
    ) -> usize {
        let n_words = words.len() / 2;
        events.reserve(n_words);
        let start_len = events.len();
        let size_x = self.config.dvs_size_x;
        let epoch = self.epoch_us;
        let mut r = Regs {
            epoch,
            base: epoch.wrapping_add(self.wrap_add_us),
            now: epoch.wrapping_add(self.device_us),
            last_y: self.last_y,
            written: 0,
            on: 0,
            slow_words: 0,
            ts_words: 0,
            regressions: 0,
            invalid_y: 0,
        };
        let spare = events.spare_capacity_mut();
        let spare_len = n_words.min(spare.len());
        let spare = &mut spare[..spare_len];
        let x_bias = (0x1000 - size_x.min(0x1000) as u64) * 0x0001_0001_0001_0001;
        let mut quads = words.chunks_exact(8);
        for quad in &mut quads {
            let mut b = [0u8; 8];
            b.copy_from_slice(quad);
            let v = u64::from_le_bytes(b);
            if v & 0xE000_E000_E000_E000 == 0x2000_2000_2000_2000 {
                // SWAR range check: adding 0x1000 - size_x to each 12-bit x sets bit 12 of its
                // lane iff x >= size_x (no carry can cross lanes: 4095 + 4096 < 2^16).
                let xs = v & 0x0FFF_0FFF_0FFF_0FFF;
                let out_of_range = xs.wrapping_add(x_bias) & 0x1000_1000_1000_1000;
                let first = r.written;
                let dst: Option<&mut [MaybeUninit<Event>; 4]> = spare
                    .get_mut(first..first + 4)
                    .and_then(|d| d.try_into().ok());
                if let (0, Some(dst)) = (out_of_range, dst) {
                    for (k, slot) in dst.iter_mut().enumerate() {
                        let w = (v >> (16 * k)) as u16;
                        let x = w & DATA_MASK;
                        let bit = (w >> 12) & 1;
                        let (ex, ey) = if INVERT_XY {
                            (r.last_y, x)
                        } else {
                            (x, r.last_y)
                        };
                        slot.write(Event {
                            t_us: r.now,
                            x: ex,
                            y: ey,
                            polarity: Polarity::from_bit(bit as u8),
                        });
                    }
                    r.written += 4;
                    // Sum the four polarity bits with one multiply (no popcnt in baseline x86-64).
                    r.on += ((v >> 12) & 0x0001_0001_0001_0001).wrapping_mul(0x0001_0001_0001_0001)
                        >> 48;
                    continue;
                }
            }
            for pair in quad.chunks_exact(2) {
                let w = u16::from_le_bytes([pair[0], pair[1]]);
                self.step::<INVERT_XY>(w, &mut r, spare, side);
            }
        }
        for pair in quads.remainder().chunks_exact(2) {
            let w = u16::from_le_bytes([pair[0], pair[1]]);
            self.step::<INVERT_XY>(w, &mut r, spare, side);
        }
        // SAFETY: every slot below `written` was initialised: `written` only advances right after
        // a write to slot `written`, and `written <= spare.len()`, so
        // `start_len + written <= capacity`.
        let written = r.written.min(spare_len);
        unsafe { events.set_len(start_len + written) };
        self.epoch_us = r.epoch;
        self.wrap_add_us = r.base.wrapping_sub(r.epoch);
        self.device_us = r.now.wrapping_sub(r.epoch);
        self.last_y = r.last_y;
        let x_words = n_words as u64 - r.slow_words - r.ts_words;
        self.stats.events += written as u64;
        self.stats.on_events += r.on;
        self.stats.off_events += written as u64 - r.on;
        self.stats.invalid_x += x_words - written as u64;
        self.stats.timestamp_words += r.ts_words;
        self.stats.time_regressions += r.regressions;
        self.stats.invalid_y += r.invalid_y;
        written
    }

    /// Decodes one word (any kind).
    #[inline(always)]
    fn step<const INVERT_XY: bool>(
        &mut self,
        w: u16,
        r: &mut Regs,
        spare: &mut [MaybeUninit<Event>],
        side: &mut Sideband,
    ) {
        if w & 0xE000 == 0x2000 {
            // Codes 2/3: X address. Write unconditionally, keep only if in range.
            let x = w & DATA_MASK;
            let bit = (w >> 12) & 1;
            let valid = x < self.config.dvs_size_x;
            let (ex, ey) = if INVERT_XY {
                (r.last_y, x)
            } else {
                (x, r.last_y)
            };
            if let Some(slot) = spare.get_mut(r.written) {
                slot.write(Event {
                    t_us: r.now,
                    x: ex,
                    y: ey,
                    polarity: Polarity::from_bit(bit as u8),
                });
                r.written += valid as usize;
                r.on += (valid as u64) & bit as u64;
            }
            return;
        }
        if w & 0x8000 != 0 {
            let t = r.base.wrapping_add((w & TIMESTAMP_MASK) as u64);
            r.regressions += (t < r.now) as u64;
            r.now = t;
            r.ts_words += 1;
            return;
        }
        r.slow_words += 1;
        let data = w & DATA_MASK;
        if w >> 12 == 1 {
            // Y address: keep the last valid row.
            let valid = data < self.config.dvs_size_y;
            r.last_y = if valid { data } else { r.last_y };
            r.invalid_y += !valid as u64;
            return;
        }
        match w >> 12 {
            7 => {
                r.base = r.base.wrapping_add(WRAP_US * data as u64);
                r.now = r.base;
                self.stats.wraps += 1;
            }
            0 if data == special_id::TIMESTAMP_RESET => {
                r.epoch = self.timestamp_reset(r.now, side);
                r.base = r.epoch;
                r.now = r.epoch;
            }
            0 => self.special(data, r.now, side),
            _ => self.misc(w),
        }
    }

    /// Special 1 at output time `now_us`: reports it, cuts open IMU/APS assemblies and returns
    /// the new epoch (device time restarts at 0; output time continues from `now_us` in
    /// [`TimeBase::Monotonic`]). Takes plain values so the loop registers never escape.
    #[inline(never)]
    fn timestamp_reset(&mut self, now_us: u64, side: &mut Sideband) -> u64 {
        self.stats.resets += 1;
        self.stats.specials += 1;
        side.specials.push(SpecialEvent {
            t_us: now_us,
            kind: SpecialKind::TimestampReset,
        });
        self.imu.reset(&mut self.stats);
        self.aps.reset(&mut self.stats);
        match self.config.time_base {
            TimeBase::Monotonic => now_us,
            TimeBase::Device => 0,
        }
    }

    /// Special events other than the reset (which changes the loop's time registers).
    #[inline(never)]
    fn special(&mut self, id: u16, t_us: u64, side: &mut Sideband) {
        let stats = &mut self.stats;
        match id {
            special_id::IMU_START => self.imu.start(stats),
            special_id::IMU_END => self.imu.end(t_us, &self.config, stats, &mut side.imu),
            special_id::APS_RESET_COLUMN_START => self.aps.column_start(false, stats),
            special_id::APS_SIGNAL_COLUMN_START => self.aps.column_start(true, stats),
            special_id::APS_COLUMN_END => self.aps.column_end(stats),
            _ => {
                let Some(kind) = SpecialKind::from_device_id(id) else {
                    stats.unknown_specials += 1;
                    return;
                };
                match kind {
                    SpecialKind::ApsFrameStartGlobalShutter => {
                        self.aps.start(t_us, true, &self.config, stats)
                    }
                    SpecialKind::ApsFrameStartRollingShutter => {
                        self.aps.start(t_us, false, &self.config, stats)
                    }
                    SpecialKind::ApsFrameEnd => {
                        self.aps.end(t_us, &self.config, stats, &mut side.frames)
                    }
                    SpecialKind::ApsExposureStart => self.aps.exposure_mark(t_us, false),
                    SpecialKind::ApsExposureEnd => self.aps.exposure_mark(t_us, true),
                    _ => {}
                }
                stats.specials += 1;
                side.specials.push(SpecialEvent { t_us, kind });
            }
        }
    }

    /// APS samples (code 4), misc-8 (code 5) and misc-10 (code 6) words.
    #[inline(never)]
    fn misc(&mut self, w: u16) {
        let stats = &mut self.stats;
        match (w >> 12) & 0x7 {
            4 => self.aps.sample(w & 0x3FF, stats),
            5 => {
                let datum = (w & 0xFF) as u8;
                match (w >> 8) & 0xF {
                    misc8::IMU_DATA => self.imu.byte(datum, stats),
                    misc8::ROI_HIGH => self.aps.roi_byte(true, datum, &self.config),
                    misc8::ROI_LOW => self.aps.roi_byte(false, datum, &self.config),
                    misc8::IMU_SCALE => self.imu.scale(datum, stats),
                    _ => stats.unknown_misc += 1,
                }
            }
            6 => {
                if (w >> 10) & 0x3 == misc10::EXPOSURE {
                    self.aps.exposure_chunk(w & 0x3FF, stats);
                } else {
                    stats.unknown_misc += 1;
                }
            }
            _ => {}
        }
    }
}
