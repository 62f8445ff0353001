//! Counters of everything the decoder saw, emitted, dropped or ignored.

/// Running totals since the decoder was created (or [`super::Decoder::reset_stats`] was called).
///
/// Nothing is dropped silently: every invalid or unusable word, every odd trailing byte and every
/// incomplete IMU sample or APS frame increments one of the counters below.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct DecodeStats {
    /// Transfers (calls to `decode`) seen.
    pub transfers: u64,
    /// Bytes seen, including dropped odd bytes.
    pub bytes: u64,
    /// Odd trailing bytes dropped (one per odd-length transfer).
    pub odd_bytes: u64,
    /// Polarity events emitted.
    pub events: u64,
    /// ON events emitted (included in `events`).
    pub on_events: u64,
    /// OFF events emitted (included in `events`).
    pub off_events: u64,
    /// Timestamp words (bit 15 set).
    pub timestamp_words: u64,
    /// Timestamp words whose time was earlier than the time before them (kept as sent; libcaer
    /// only warns about these too).
    pub time_regressions: u64,
    /// Wrap words (code 7), each possibly carrying several 2^15 µs wraps.
    pub wraps: u64,
    /// Timestamp resets (special 1).
    pub resets: u64,
    /// X words dropped because x ≥ the DVS column count.
    pub invalid_x: u64,
    /// Y words ignored because y ≥ the DVS row count (the last valid row stays in use).
    pub invalid_y: u64,
    /// Special events reported to the caller.
    pub specials: u64,
    /// Special words with a reserved or unknown identifier (0, 6, 18..), ignored.
    pub unknown_specials: u64,
    /// Misc-8 / misc-10 words with an unknown sub-code, ignored.
    pub unknown_misc: u64,
    /// IMU samples emitted.
    pub imu_samples: u64,
    /// IMU samples dropped: not exactly 14 bytes at IMU end, restarted, or cut by a reset.
    pub imu_dropped: u64,
    /// APS frames emitted.
    pub aps_frames: u64,
    /// APS frames dropped: incomplete columns or rows, invalid ROI, restarted, or cut by a reset.
    pub aps_frames_dropped: u64,
    /// APS samples ignored inside a frame: past the ROI counts or outside a column readout.
    pub aps_samples_ignored: u64,
    /// IMU/APS words that arrived outside a started IMU sample or APS frame (at stream start or
    /// after a reset, until the next start event), ignored.
    pub orphan_words: u64,
    /// Losses before the decoder reported with [`super::Decoder::note_loss`] (one per gap in
    /// the stream, however many transfers it spans).
    pub gaps: u64,
    /// Transfers lost in those gaps.
    pub lost_transfers: u64,
    /// Bytes lost in those gaps.
    pub lost_bytes: u64,
    /// Words discarded while resynchronising after a gap (their time or row was unknown);
    /// X words among them would have been events.
    pub resync_discarded_words: u64,
    /// Of those, X (event) words.
    pub resync_discarded_events: u64,
    /// Resynchronisations whose time base was guessed rather than known: no arrival time was
    /// given, or the first timestamp after the gap lay more than
    /// [`super::RESYNC_TOLERANCE_US`] from the arrival-time estimate.
    pub resync_uncertain: u64,
}

impl DecodeStats {
    /// Words or samples dropped or ignored for any reason (everything except `odd_bytes`, which
    /// are bytes, and the informational `time_regressions`).
    pub const fn dropped_total(&self) -> u64 {
        self.invalid_x
            + self.invalid_y
            + self.unknown_specials
            + self.unknown_misc
            + self.imu_dropped
            + self.aps_frames_dropped
            + self.aps_samples_ignored
            + self.orphan_words
            + self.resync_discarded_words
    }
}

impl core::fmt::Display for DecodeStats {
    /// One summary line: `key=value` pairs separated by spaces.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "transfers={} bytes={} events={} on={} off={} specials={} imu_samples={} aps_frames={} \
             timestamp_words={} wraps={} resets={} time_regressions={} invalid_x={} invalid_y={} \
             odd_bytes={} unknown_specials={} unknown_misc={} imu_dropped={} aps_frames_dropped={} \
             aps_samples_ignored={} orphan_words={} gaps={} lost_transfers={} lost_bytes={} \
             resync_discarded_words={} resync_discarded_events={} resync_uncertain={}",
            self.transfers,
            self.bytes,
            self.events,
            self.on_events,
            self.off_events,
            self.specials,
            self.imu_samples,
            self.aps_frames,
            self.timestamp_words,
            self.wraps,
            self.resets,
            self.time_regressions,
            self.invalid_x,
            self.invalid_y,
            self.odd_bytes,
            self.unknown_specials,
            self.unknown_misc,
            self.imu_dropped,
            self.aps_frames_dropped,
            self.aps_samples_ignored,
            self.orphan_words,
            self.gaps,
            self.lost_transfers,
            self.lost_bytes,
            self.resync_discarded_words,
            self.resync_discarded_events,
            self.resync_uncertain,
        )
    }
}
