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
//! # Loss and resynchronisation
//!
//! The stream has no loss marker (protocol reference §5.7) and its time is cumulative: a lost
//! transfer that held a wrap word would shift every later timestamp back by 32.768 ms for good,
//! and X words at the start of the next transfer belong to a row word that was lost. A carrier
//! that knows it lost data (the USB ring had no free buffer, a recording's gap record) says so
//! with [`Decoder::note_loss`] before decoding the next transfer. The decoder then cuts open
//! IMU/APS assemblies and **discards words until both time and row are certain again**:
//!
//! - time: at the first timestamp or wrap word, the number of whole 2^15 µs wraps is chosen so
//!   that the time is nearest to the time before the gap plus [`StreamGap::elapsed_us`] (the
//!   carrier's arrival-time difference) and never earlier than the time before the gap. Without
//!   an elapsed time, the earliest such time is taken and the resynchronisation is counted as
//!   uncertain ([`DecodeStats::resync_uncertain`]), as it is when the chosen time is more than
//!   [`RESYNC_TOLERANCE_US`] from the estimate;
//! - row: the next valid Y word.
//!
//! Until then X words are counted in [`DecodeStats::resync_discarded_events`] and every other
//! word except Y in [`DecodeStats::resync_discarded_words`]; from then on decoding is exact again.
//! A stream without gaps decodes exactly as before: none of this runs.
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

/// Largest distance between the time a resynchronisation chooses and the arrival-time estimate
/// that still counts as certain, µs: a quarter of the 2^15 µs wrap period, so the wrap chosen
/// is unambiguous with a margin of as much again.
pub const RESYNC_TOLERANCE_US: u64 = WRAP_US / 4;

/// Data lost from the stream before the next transfer (see [`Decoder::note_loss`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct StreamGap {
    /// Transfers lost.
    pub transfers: u64,
    /// Bytes lost.
    pub bytes: u64,
    /// Time from the arrival of the last transfer decoded before the gap to the arrival of the
    /// first one after it, µs (host or camera clock); `None` when unknown.
    pub elapsed_us: Option<u64>,
}

/// A resynchronisation in progress.
#[derive(Debug, Clone, Copy)]
struct Resync {
    /// Device time before the gap, µs.
    before_us: u64,
    /// Device time the gap's elapsed time points to, µs.
    estimate_us: Option<u64>,
    time_known: bool,
    row_known: bool,
}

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

/// Most words one [`hot_run`] call decodes: its packed 16-bit counts cannot overflow.
const HOT_RUN_MAX_WORDS: usize = 0xFFFF;

/// Decodes timestamp, Y and X words from the start of `words` (little-endian pairs) until the
/// first other word, the end or [`HOT_RUN_MAX_WORDS`]; returns the number of words decoded.
/// Time, row, write position and the counts stay in locals (CPU registers) for the whole run:
/// the caller's [`Regs`] are read once and written once, and four of the counts share one
/// register as 16-bit fields. An X word is written to the next free slot whatever its column
/// and kept (the position advanced) only when the column is valid.
#[inline(always)]
fn hot_run<const INVERT_XY: bool>(
    words: &[u8],
    r: &mut Regs,
    spare: &mut [MaybeUninit<Event>],
    size_x: u16,
    size_y: u16,
) -> usize {
    // Codes 0 and 4..=7 without the timestamp flag: the words `step` decodes.
    const RARE: u16 = 0b0000_0000_1111_0001;
    // Fields of `counts`: timestamp words, X words, valid ON events, invalid Y words.
    const TS: u64 = 1;
    const X: u64 = 1 << 16;
    const ON_SHIFT: u32 = 32;
    const BAD_Y_SHIFT: u32 = 48;
    let words = &words[..words.len().min(2 * HOT_RUN_MAX_WORDS)];
    let (base, mut now, mut last_y, mut written) = (r.base, r.now, r.last_y, r.written);
    let (mut counts, mut regressions) = (0u64, 0u64);
    let mut done = words.len() / 2;
    for (k, pair) in words.chunks_exact(2).enumerate() {
        let w = u16::from_le_bytes([pair[0], pair[1]]);
        let hi = w >> 12;
        if (RARE >> hi) & 1 != 0 {
            done = k;
            break;
        }
        let data = w & DATA_MASK;
        if hi >= 8 {
            let t = base.wrapping_add((w & TIMESTAMP_MASK) as u64);
            regressions += (t < now) as u64;
            now = t;
            counts += TS;
        } else if hi == 1 {
            let valid = data < size_y;
            last_y = if valid { data } else { last_y };
            counts += (!valid as u64) << BAD_Y_SHIFT;
        } else {
            let (ex, ey) = if INVERT_XY {
                (last_y, data)
            } else {
                (data, last_y)
            };
            if let Some(slot) = spare.get_mut(written) {
                slot.write(Event {
                    t_us: now,
                    x: ex,
                    y: ey,
                    polarity: Polarity::from_bit(hi as u8),
                });
                let valid = data < size_x;
                written += valid as usize;
                counts += X + (((valid & (hi == 3)) as u64) << ON_SHIFT);
            }
        }
    }
    r.now = now;
    r.last_y = last_y;
    r.written = written;
    r.ts_words += counts & 0xFFFF;
    r.x_words += (counts >> 16) & 0xFFFF;
    r.on += (counts >> ON_SHIFT) & 0xFFFF;
    r.invalid_y += counts >> BAD_Y_SHIFT;
    r.regressions += regressions;
    done
}

/// Loop registers of one transfer (kept out of `self` so they stay in CPU registers).
struct Regs {
    epoch: u64,
    base: u64,
    now: u64,
    last_y: u16,
    written: usize,
    on: u64,
    /// Words that are neither X nor timestamp words ([`Decoder::step`]).
    slow_words: u64,
    /// X words ([`hot_run`]).
    x_words: u64,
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
    resync: Option<Resync>,
    /// The last transfer was mostly X words (row bursts): the next takes the four-X loop.
    bursty: bool,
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
            resync: None,
            bursty: false,
        }
    }

    /// Tells the decoder that `gap` was lost from the stream just before the next transfer:
    /// open IMU samples and APS frames are dropped (counted), and the next words are decoded in
    /// resynchronisation mode (module documentation, "Loss and resynchronisation"). Several
    /// gaps before a transfer add up; the time estimate uses the latest elapsed time, counted
    /// from the time before the first gap.
    pub fn note_loss(&mut self, gap: StreamGap) {
        self.stats.gaps += 1;
        self.stats.lost_transfers = self.stats.lost_transfers.saturating_add(gap.transfers);
        self.stats.lost_bytes = self.stats.lost_bytes.saturating_add(gap.bytes);
        self.imu.reset(&mut self.stats);
        self.aps.reset(&mut self.stats);
        let before_us = match self.resync {
            Some(r) if !r.time_known => r.before_us,
            _ => self.device_us,
        };
        let estimate_us = match (self.resync, gap.elapsed_us) {
            (Some(r), Some(e)) if !r.time_known => {
                Some(r.estimate_us.unwrap_or(before_us).saturating_add(e))
            }
            (_, e) => e.map(|e| before_us.saturating_add(e)),
        };
        self.resync = Some(Resync {
            before_us,
            estimate_us,
            time_known: false,
            row_known: false,
        });
    }

    /// True while the decoder is discarding words after a gap (time or row not yet certain).
    pub fn is_resynchronising(&self) -> bool {
        self.resync.is_some()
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
        let (mut words, odd) = transfer.split_at(transfer.len() & !1);
        self.stats.odd_bytes += odd.len() as u64;
        if self.resync.is_some() {
            let used = self.resync_prefix(words, side);
            words = words.get(used..).unwrap_or(&[]);
        }
        // Row bursts (more than two thirds X words in the last transfer) take the loop with a
        // four-X fast path; any other mix the hot-run loop. Both give the same output.
        match (self.config.dvs_invert_xy, self.bursty) {
            (true, false) => self.decode_words::<true>(words, events, side),
            (false, false) => self.decode_words::<false>(words, events, side),
            (true, true) => self.decode_quads::<true>(words, events, side),
            (false, true) => self.decode_quads::<false>(words, events, side),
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

    /// The word loop. Timestamp, Y and X words — the bulk of any DVS stream, in whatever mix —
    /// are decoded by [`hot_run`] without data-dependent branches, with time, row and write
    /// position in CPU registers; it stops at the first other word (special, wrap, APS, misc:
    /// rare), which goes through [`Decoder::step`]. On real and simulated scenes (about one X
    /// word per Y word) it beats the four-X loop ([`Decoder::decode_quads`]); on row bursts the
    /// latter wins, and [`Decoder::decode`] picks by the last transfer's mix.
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
        let size_y = self.config.dvs_size_y;
        let mut r = self.regs();
        let spare = events.spare_capacity_mut();
        let spare_len = n_words.min(spare.len());
        let spare = &mut spare[..spare_len];
        let mut at = 0;
        while at < n_words {
            at += hot_run::<INVERT_XY>(&words[2 * at..], &mut r, spare, size_x, size_y);
            if let Some(pair) = words.get(2 * at..2 * at + 2) {
                let w = u16::from_le_bytes([pair[0], pair[1]]);
                self.step::<INVERT_XY>(w, &mut r, spare, side);
                at += 1;
            }
        }
        // SAFETY: every slot below `written` was initialised: `written` only advances right after
        // a write to slot `written`, and `written <= spare.len()`, so
        // `start_len + written <= capacity`.
        let written = r.written.min(spare_len);
        unsafe { events.set_len(start_len + written) };
        self.commit(&r, written, r.x_words, n_words);
        written
    }

    /// The word loop for row bursts (see [`Decoder::decode`]). Words are taken four at a time:
    /// when all four are X words (the bulk of a row-wise AER stream) they are written as four events with one capacity check and no
    /// branches; any other group goes word by word through [`Decoder::step`]. Time, row and the
    /// hot counters live in registers ([`Regs`]) for the whole transfer.
    #[inline(always)]
    fn decode_quads<const INVERT_XY: bool>(
        &mut self,
        words: &[u8],
        events: &mut Vec<Event>,
        side: &mut Sideband,
    ) -> usize {
        let n_words = words.len() / 2;
        events.reserve(n_words);
        let start_len = events.len();
        let size_x = self.config.dvs_size_x;
        let mut r = self.regs();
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
        self.commit(
            &r,
            written,
            n_words as u64 - r.slow_words - r.ts_words,
            n_words,
        );
        written
    }

    /// The loop registers of a transfer, loaded from the decoder's time and row state.
    #[inline(always)]
    fn regs(&self) -> Regs {
        let epoch = self.epoch_us;
        Regs {
            epoch,
            base: epoch.wrapping_add(self.wrap_add_us),
            now: epoch.wrapping_add(self.device_us),
            last_y: self.last_y,
            written: 0,
            on: 0,
            slow_words: 0,
            x_words: 0,
            ts_words: 0,
            regressions: 0,
            invalid_y: 0,
        }
    }

    /// Stores a loop's time and row back into the decoder (the inverse of [`Decoder::regs`])
    /// and adds its timestamp-word, time-regression and invalid-row counts.
    #[inline(always)]
    fn commit_time(&mut self, r: &Regs) {
        self.epoch_us = r.epoch;
        self.wrap_add_us = r.base.wrapping_sub(r.epoch);
        self.device_us = r.now.wrapping_sub(r.epoch);
        self.last_y = r.last_y;
        self.stats.timestamp_words += r.ts_words;
        self.stats.time_regressions += r.regressions;
        self.stats.invalid_y += r.invalid_y;
    }

    /// [`Decoder::commit_time`] for a word loop that kept `written` events of its `x_words` X
    /// words among `n_words` words; also chooses the next transfer's loop by the share of X
    /// words.
    #[inline(always)]
    fn commit(&mut self, r: &Regs, written: usize, x_words: u64, n_words: usize) {
        self.commit_time(r);
        self.stats.events += written as u64;
        self.stats.on_events += r.on;
        self.stats.off_events += written as u64 - r.on;
        self.stats.invalid_x += x_words - written as u64;
        self.bursty = 3 * x_words > 2 * n_words as u64;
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
            r.x_words += 1;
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
            0 if data == special_id::TIMESTAMP_RESET => self.timestamp_reset(r, side),
            0 => self.special(data, r.now, side),
            _ => self.misc(w),
        }
    }

    /// Decodes words in resynchronisation mode until time and row are certain (or the words
    /// run out); returns the bytes consumed. Only runs after [`Decoder::note_loss`].
    #[inline(never)]
    fn resync_prefix(&mut self, words: &[u8], side: &mut Sideband) -> usize {
        let epoch = self.epoch_us;
        let mut r = self.regs();
        let mut used = 0;
        for pair in words.chunks_exact(2) {
            let Some(mut rs) = self.resync else {
                break;
            };
            used += 2;
            let w = u16::from_le_bytes([pair[0], pair[1]]);
            if w & 0xE000 == 0x2000 {
                // An X word whose time or row is not certain.
                self.stats.resync_discarded_words += 1;
                self.stats.resync_discarded_events += 1;
                continue;
            }
            let code = w >> 12;
            if code == 1 {
                let data = w & DATA_MASK;
                if data < self.config.dvs_size_y {
                    r.last_y = data;
                    rs.row_known = true;
                } else {
                    r.invalid_y += 1;
                }
            } else if !rs.time_known {
                if w & 0x8000 != 0 {
                    self.resolve_time(&mut rs, &mut r, (w & TIMESTAMP_MASK) as u64);
                    r.ts_words += 1;
                } else if code == 7 {
                    self.resolve_time(&mut rs, &mut r, 0);
                    self.stats.wraps += 1;
                } else if code == 0 && w & DATA_MASK == special_id::TIMESTAMP_RESET {
                    // Device time restarts at 0: certain from here on. Monotonic output time
                    // continues from the best estimate of the time reached.
                    let t = rs.estimate_us.unwrap_or(rs.before_us).max(rs.before_us);
                    r.now = epoch.wrapping_add(t);
                    self.timestamp_reset(&mut r, side);
                    rs.time_known = true;
                } else {
                    self.stats.resync_discarded_words += 1;
                }
            } else {
                // Time is certain: everything but X words decodes as usual.
                self.step::<false>(w, &mut r, &mut [], side);
            }
            self.resync = (!(rs.time_known && rs.row_known)).then_some(rs);
        }
        self.commit_time(&r);
        used
    }

    /// Chooses the device time of the first timestamp (low 15 bits `low`) or wrap word (`low` =
    /// 0) after a gap: whole wraps nearest the estimate, never before the time before the gap.
    fn resolve_time(&mut self, rs: &mut Resync, r: &mut Regs, low: u64) {
        let target = rs.estimate_us.unwrap_or(rs.before_us).max(rs.before_us);
        let wraps = target.saturating_sub(low).saturating_add(WRAP_US / 2) / WRAP_US;
        let mut t = wraps.saturating_mul(WRAP_US).saturating_add(low);
        while t < rs.before_us {
            t = t.saturating_add(WRAP_US);
        }
        let certain = rs
            .estimate_us
            .is_some_and(|e| t.abs_diff(e) <= RESYNC_TOLERANCE_US);
        if !certain {
            self.stats.resync_uncertain += 1;
        }
        r.base = r.epoch.wrapping_add(t.saturating_sub(low));
        r.now = r.epoch.wrapping_add(t);
        rs.time_known = true;
    }

    /// Special 1: report it at the time before the reset, cut open IMU/APS assemblies, restart
    /// device time at 0 (output time continues from here in [`TimeBase::Monotonic`]).
    #[inline(never)]
    fn timestamp_reset(&mut self, r: &mut Regs, side: &mut Sideband) {
        self.stats.resets += 1;
        self.stats.specials += 1;
        side.specials.push(SpecialEvent {
            t_us: r.now,
            kind: SpecialKind::TimestampReset,
        });
        self.imu.reset(&mut self.stats);
        self.aps.reset(&mut self.stats);
        r.epoch = match self.config.time_base {
            TimeBase::Monotonic => r.now,
            TimeBase::Device => 0,
        };
        r.base = r.epoch;
        r.now = r.epoch;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::davis346::wire::Encoder;
    use std::collections::HashSet;

    /// A stream over `span_us` µs (several wraps): one event every `step_us`, rows changing,
    /// encoded and cut into transfers each committed at a known camera time (its last event's).
    fn stream(span_us: u64, step_us: u64) -> (Vec<Event>, Vec<(Vec<u8>, u64)>) {
        let events: Vec<Event> = (0..span_us / step_us)
            .map(|i| {
                let t = 5 + i * step_us;
                Event::new(
                    t,
                    (i % 346) as u16,
                    ((i / 7) % 260) as u16,
                    Polarity::from_bit((i & 1) as u8),
                )
            })
            .collect();
        let mut enc = Encoder::default();
        let mut transfers = Vec::new();
        for chunk in events.chunks(97) {
            let mut bytes = Vec::new();
            enc.encode_events(chunk, &mut bytes).unwrap();
            transfers.push((bytes, chunk.last().unwrap().t_us));
        }
        (events, transfers)
    }

    /// Decodes `transfers`, skipping those whose index satisfies `lost`, telling the decoder of
    /// each gap with the arrival-time difference when `with_elapsed`.
    fn decode_with_losses(
        transfers: &[(Vec<u8>, u64)],
        lost: impl Fn(usize) -> bool,
        with_elapsed: bool,
    ) -> (Vec<Event>, DecodeStats) {
        let mut d = Decoder::default();
        let (mut out, mut side) = (Vec::new(), Sideband::default());
        let (mut gap, mut last_arrival) = (StreamGap::default(), 0);
        for (i, (bytes, arrival)) in transfers.iter().enumerate() {
            if lost(i) {
                gap.transfers += 1;
                gap.bytes += bytes.len() as u64;
                continue;
            }
            if gap.transfers > 0 {
                gap.elapsed_us = with_elapsed.then_some(arrival - last_arrival);
                d.note_loss(core::mem::take(&mut gap));
            }
            last_arrival = *arrival;
            d.decode(bytes, &mut out, &mut side);
        }
        (out, *d.stats())
    }

    #[test]
    fn one_long_transfer_counts_as_many_short_ones() {
        // Longer than one hot run (HOT_RUN_MAX_WORDS), with invalid X and Y words, wraps and
        // specials mixed in: same events and same counts as 8 KiB transfers.
        use crate::davis346::wire::words::{code, data_word, timestamp_word};
        let mut words = Vec::new();
        for i in 0..300_000u32 {
            // Rare words far apart, so the runs between them exceed HOT_RUN_MAX_WORDS.
            let w = match (i, i % 11) {
                (100_000, _) => data_word(code::SPECIAL, special_id::EXT_INPUT_RISING),
                (200_000, _) => data_word(code::WRAP, 1),
                (_, 0) => timestamp_word(i as u64 * 3),
                (_, 1 | 6) => data_word(code::Y_ADDRESS, (i % 300) as u16),
                (_, 7) => data_word(code::X_ON, (i % 400) as u16),
                _ => data_word(code::X_OFF + (i & 1) as u16, (i % 350) as u16),
            };
            words.extend_from_slice(&w.to_le_bytes());
        }
        let decode = |chunk: usize| {
            let mut d = Decoder::default();
            let (mut out, mut side) = (Vec::new(), Sideband::default());
            for t in words.chunks(chunk) {
                d.decode(t, &mut out, &mut side);
            }
            let mut stats = *d.stats();
            (stats.transfers, stats.bytes) = (0, 0);
            (out, stats, side.specials.len())
        };
        let (one, one_stats, one_specials) = decode(words.len());
        let (many, many_stats, many_specials) = decode(8192);
        assert!(one.len() > 2 * HOT_RUN_MAX_WORDS);
        assert!(one == many);
        assert_eq!(one_stats, many_stats);
        assert_eq!(one_specials, many_specials);
        assert!(one_specials > 0 && one_stats.wraps > 0);
        assert!(one_stats.invalid_x > 0 && one_stats.invalid_y > 0);
        assert_eq!(
            one_stats.events + one_stats.invalid_x,
            words
                .chunks(2)
                .filter(|p| u16::from_le_bytes([p[0], p[1]]) & 0xE000 == 0x2000)
                .count() as u64
        );
        assert_eq!(one_stats.on_events + one_stats.off_events, one_stats.events);
    }

    #[test]
    fn row_bursts_decode_the_same_through_either_loop() {
        // 8 KiB transfers of 100-X rows take the four-X loop from the second transfer on;
        // 6-byte transfers alternate between the loops. Same events, same counts.
        let events: Vec<Event> = (0..50_000u64)
            .map(|i| {
                let x = (i % 100) as u16 * 3 + (i % 7 == 0) as u16 * 100; // some x >= 346
                Event::new(
                    i / 100 * 2,
                    x,
                    ((i / 100) % 260) as u16,
                    Polarity::from_bit(i as u8),
                )
            })
            .filter(|e| e.x < 4096)
            .collect();
        let mut bytes = Vec::new();
        Encoder::default()
            .encode_events(&events, &mut bytes)
            .unwrap();
        let decode = |chunk: usize| {
            let mut d = Decoder::default();
            let (mut out, mut side) = (Vec::new(), Sideband::default());
            let mut bursty = 0;
            for t in bytes.chunks(chunk) {
                bursty += d.bursty as usize;
                d.decode(t, &mut out, &mut side);
            }
            let mut stats = *d.stats();
            (stats.transfers, stats.bytes) = (0, 0);
            (out, stats, bursty)
        };
        let (a, sa, bursty_a) = decode(8192);
        let (b, sb, bursty_b) = decode(6);
        assert!(bursty_a > 0 && bursty_b > 0);
        assert!(a == b);
        assert_eq!(sa, sb);
        let valid: Vec<Event> = events.iter().copied().filter(|e| e.x < 346).collect();
        assert!(a == valid);
        assert_eq!(sa.invalid_x, (events.len() - valid.len()) as u64);
    }

    #[test]
    fn without_a_loss_notice_a_lost_wrap_shifts_time_for_good() {
        let (truth, transfers) = stream(200_000, 40);
        // Find a transfer holding a wrap word and lose it without telling the decoder.
        let mut probe = Decoder::default();
        let (mut sink, mut side) = (Vec::new(), Sideband::default());
        let with_wrap = transfers
            .iter()
            .position(|(b, _)| {
                let before = probe.stats().wraps;
                probe.decode(b, &mut sink, &mut side);
                probe.stats().wraps > before
            })
            .unwrap();
        let mut d = Decoder::default();
        let mut out = Vec::new();
        for (i, (b, _)) in transfers.iter().enumerate() {
            if i != with_wrap {
                d.decode(b, &mut out, &mut side);
            }
        }
        let truth: HashSet<_> = truth.iter().map(|e| (e.t_us, e.x, e.y)).collect();
        let wrong = out
            .iter()
            .filter(|e| !truth.contains(&(e.t_us, e.x, e.y)))
            .count();
        assert!(wrong > out.len() / 2, "{wrong} of {} wrong", out.len());
    }

    #[test]
    fn after_a_noted_loss_every_event_matches_ground_truth() {
        let (truth, transfers) = stream(400_000, 40);
        let truth_set: HashSet<Event> = truth.iter().copied().collect();
        // Lose every 5th transfer, and a run of 12 (≈ 47 ms, more than a wrap) in the middle.
        // (The last transfer is kept: a loss is reported with the next delivered transfer.)
        let n = transfers.len();
        let lost = |i: usize| i + 1 < n && (i % 5 == 3 || (40..52).contains(&i));
        let (out, stats) = decode_with_losses(&transfers, lost, true);
        assert!(
            out.iter().all(|e| truth_set.contains(e)),
            "an event off ground truth"
        );
        assert!(out.windows(2).all(|w| w[0].t_us <= w[1].t_us));
        let lost_transfers = (0..transfers.len()).filter(|&i| lost(i)).count() as u64;
        assert_eq!(stats.lost_transfers, lost_transfers);
        assert_eq!(stats.resync_uncertain, 0);
        // What was delivered is decoded, less what the resynchronisation had to discard.
        let delivered: u64 = (0..transfers.len())
            .filter(|&i| !lost(i))
            .map(|i| truth.chunks(97).nth(i).map_or(0, |c| c.len() as u64))
            .sum();
        assert_eq!(stats.events + stats.resync_discarded_events, delivered);
        assert!(stats.resync_discarded_events > 0);
    }

    #[test]
    fn without_elapsed_time_the_resync_is_counted_uncertain_and_stays_monotonic() {
        let (_, transfers) = stream(200_000, 40);
        let (out, stats) = decode_with_losses(&transfers, |i| i % 9 == 4, false);
        assert!(stats.gaps > 0);
        assert_eq!(stats.resync_uncertain, stats.gaps);
        assert!(out.windows(2).all(|w| w[0].t_us <= w[1].t_us));
    }

    #[test]
    fn hostile_gaps_never_panic() {
        let (_, transfers) = stream(100_000, 40);
        let mut d = Decoder::default();
        let (mut out, mut side) = (Vec::new(), Sideband::default());
        for (i, (b, _)) in transfers.iter().enumerate() {
            d.note_loss(StreamGap {
                transfers: u64::MAX,
                bytes: u64::MAX,
                elapsed_us: Some(if i % 2 == 0 { u64::MAX } else { 0 }),
            });
            d.decode(b, &mut out, &mut side);
        }
        assert!(d.stats().gaps > 0);
    }

    #[test]
    fn a_gap_claiming_the_longest_time_resolves_near_it_without_overflow() {
        // The wrap count nearest an estimate at the top of u64 must saturate, not wrap round
        // to a time just after the gap (the fuzzer's `gaps-hostile-values.fsrec`).
        let (_, transfers) = stream(100_000, 40);
        let mut d = Decoder::default();
        let (mut out, mut side) = (Vec::new(), Sideband::default());
        d.decode(&transfers[0].0, &mut out, &mut side);
        let before = out.len();
        d.note_loss(StreamGap {
            transfers: 1,
            bytes: 1,
            elapsed_us: Some(u64::MAX),
        });
        for (b, _) in &transfers[1..] {
            d.decode(b, &mut out, &mut side);
        }
        assert!(out.len() > before);
        assert!(out[before].t_us > u64::MAX / 2, "{:?}", out[before]);
    }
}
