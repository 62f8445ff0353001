//! An event source that records what it produced: the ground truth a decoded stream is
//! compared with.

use std::sync::{Arc, Mutex};

use fastslow::davis346::bias::BiasAddress;
use fastslow::davis346::emulated::{SyntheticConfig, SyntheticSource};
use fastslow::events::Event;
use fastslow::source::EventSource;

/// Wraps a synthetic source and records everything it produced.
pub struct Tee {
    inner: SyntheticSource,
    events: Arc<Mutex<Vec<Event>>>,
}

impl EventSource for Tee {
    fn produce(&mut self, until_us: u64, out: &mut Vec<Event>) -> bool {
        let start = out.len();
        let more = self.inner.produce(until_us, out);
        self.events.lock().unwrap().extend_from_slice(&out[start..]);
        more
    }
    fn apply_bias(&mut self, t_us: u64, bias: BiasAddress, word: u16) {
        self.inner.apply_bias(t_us, bias, word);
    }
}

/// A synthetic source at `rate_hz` events/s and the events it will have produced.
pub fn tee(rate_hz: u64) -> (Box<Tee>, Arc<Mutex<Vec<Event>>>) {
    let events = Arc::new(Mutex::new(Vec::new()));
    let src = Tee {
        inner: SyntheticSource::new(SyntheticConfig {
            rate_hz,
            ..Default::default()
        }),
        events: Arc::clone(&events),
    };
    (Box::new(src), events)
}
