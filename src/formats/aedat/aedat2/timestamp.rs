//! Unwrapping of the 32-bit µs timestamps of AEDAT 2.0 records into a monotonic 64-bit clock.

/// Half the 32-bit range: a backward step larger than this is a wrap, a smaller one a backstep.
const HALF_RANGE: u32 = 1 << 31;
/// One full turn of the 32-bit µs counter (≈ 71.6 minutes).
const WRAP_US: u64 = 1 << 32;

/// Turns raw 32-bit µs timestamps into 64-bit ones, counting wraps and backward steps.
#[derive(Debug, Clone, Default)]
pub struct TimestampUnwrapper {
    /// Multiples of 2³² µs added to the raw timestamps.
    epoch_us: u64,
    /// Last raw timestamp that advanced the clock.
    last_raw: Option<u32>,
    /// Wraps detected (raw timestamp fell by more than 2³¹ µs).
    pub wraps: u64,
    /// Records whose timestamp went back by less than 2³¹ µs (out-of-order records).
    pub backsteps: u64,
}

impl TimestampUnwrapper {
    /// The 64-bit µs timestamp of the next record with raw timestamp `raw_us`.
    #[inline]
    pub fn unwrap(&mut self, raw_us: u32) -> u64 {
        let Some(last) = self.last_raw else {
            self.last_raw = Some(raw_us);
            return u64::from(raw_us);
        };
        if raw_us < last {
            if last - raw_us > HALF_RANGE {
                self.wraps += 1;
                self.epoch_us += WRAP_US;
            } else {
                self.backsteps += 1;
            }
        } else if raw_us - last > HALF_RANGE && self.epoch_us >= WRAP_US {
            // A late record from before the last wrap: place it in the previous turn and keep
            // the clock where it is.
            self.backsteps += 1;
            return self.epoch_us - WRAP_US + u64::from(raw_us);
        }
        self.last_raw = Some(raw_us);
        self.epoch_us + u64::from(raw_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unwraps_and_counts() {
        let mut u = TimestampUnwrapper::default();
        assert_eq!(u.unwrap(u32::MAX - 10), u64::from(u32::MAX - 10));
        assert_eq!(u.unwrap(5), WRAP_US + 5);
        assert_eq!(u.wraps, 1);
        // A straggler from before the wrap.
        assert_eq!(u.unwrap(u32::MAX - 2), u64::from(u32::MAX - 2));
        assert_eq!(u.backsteps, 1);
        // A small backstep stays in the current turn.
        assert_eq!(u.unwrap(3), WRAP_US + 3);
        assert_eq!(u.backsteps, 2);
        assert_eq!(u.unwrap(10), WRAP_US + 10);
        assert_eq!(u.wraps, 1);
    }
}
