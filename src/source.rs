//! Where events come from when no camera is attached: the seam between producers of events
//! (the bias-aware simulator, a replayed file, a synthetic pattern) and whatever carries them
//! (the emulated DAVIS346's bulk endpoint, or an offline evaluation loop).

use crate::davis346::bias::BiasAddress;
use crate::events::Event;

/// A producer of DVS events in camera time that reacts to bias writes.
///
/// Contract:
/// - [`EventSource::produce`] is called with non-decreasing `until_us`; it appends, in
///   non-decreasing timestamp order, every event with `t_us < until_us` not produced before, and
///   leaves later events for the next call. Timestamps are µs of camera time starting at 0.
/// - [`EventSource::apply_bias`] tells the source that the device now holds `word` for `bias`,
///   effective from camera time `t_us` (never earlier than the last `until_us`).
/// - Implementations must be deterministic: the same construction and the same sequence of calls
///   give the same events.
pub trait EventSource: Send {
    /// Appends the events of `[last until_us, until_us)` to `out`. Returns `false` once the source
    /// is exhausted (a replayed file that ended); a simulator never is.
    fn produce(&mut self, until_us: u64, out: &mut Vec<Event>) -> bool;

    /// A bias write has landed on the device at camera time `t_us` (µs).
    fn apply_bias(&mut self, t_us: u64, bias: BiasAddress, word: u16);
}
