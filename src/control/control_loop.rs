//! The control stage's core, threadless: events in, bias writes out.
//!
//! [`ControlLoop`] joins the pieces every user of a controller needs in the same order — the
//! [`RateWindow`] that cuts the stream into windows, the [`CorrelationNoiseEstimator`] for
//! controllers that want a noise rate, the [`Controller`] itself, and the controller's view of
//! the biases on the device. The runtime's controller thread, the closed-loop harness (and so
//! the evaluation and the CLI) all drive this one type; a robot with its own threads and event
//! source can drive it directly.
//!
//! The caller owns delivery: each [`Decision`] carries the writes the controller wants, and the
//! caller says with [`ControlLoop::commit`] which of them it sent, so the view the controller
//! decides on next is what the device will hold.

use crate::davis346::bias::BiasSet;
use crate::events::Event;

use super::{BiasWrites, Controller, CorrelationNoiseEstimator, RateWindow, WindowReport, rate_hz};

/// One closed window and what the controller made of it.
#[derive(Debug, Clone, Copy)]
pub struct Decision {
    /// The window that closed (with its noise-rate estimate when the controller wants one).
    pub window: WindowReport,
    /// The writes the controller wants issued; not yet in the loop's device view.
    pub writes: BiasWrites,
    /// The device view the controller decided on (before these writes).
    pub device: BiasSet,
}

impl Decision {
    /// The device view once this decision's writes land.
    pub fn device_after(&self) -> BiasSet {
        with_writes(self.device, &self.writes)
    }
}

/// `device` with `writes` applied (illegal words are ignored: the device would refuse them too).
fn with_writes(mut device: BiasSet, writes: &BiasWrites) -> BiasSet {
    for &(bias, word) in writes {
        let _ = device.set_word(bias, word);
    }
    device
}

/// A controller with its rate window, noise estimate and device view (see the module doc).
pub struct ControlLoop {
    controller: Box<dyn Controller + Send>,
    window: RateWindow,
    noise: Option<CorrelationNoiseEstimator>,
    device: BiasSet,
    deadline: bool,
}

impl ControlLoop {
    /// A loop of `controller` on a device that holds `device` now. Windows also close on the
    /// host deadline of [`RateWindow`] (a silent camera still gets decisions).
    pub fn new(controller: Box<dyn Controller + Send>, device: BiasSet) -> Self {
        let mut lp = Self {
            window: RateWindow::new(controller.window_us()),
            noise: None,
            controller,
            device,
            deadline: true,
        };
        lp.reset_windows();
        lp
    }

    /// Windows close on camera time only, never on the host deadline (for replays whose host
    /// time says nothing about camera time).
    pub fn without_deadline(mut self) -> Self {
        self.deadline = false;
        self.reset_windows();
        self
    }

    fn reset_windows(&mut self) {
        let mut window = RateWindow::new(self.controller.window_us());
        if !self.deadline {
            window = window.with_deadline_us(u64::MAX / 4);
        }
        self.window = window;
        self.noise = self
            .controller
            .needs_noise_estimate()
            .then(CorrelationNoiseEstimator::new);
    }

    /// The controller's start-up writes ([`Controller::start`] on the device view); call once
    /// before the first events, then [`ControlLoop::commit`] what was sent.
    pub fn start(&mut self) -> BiasWrites {
        self.controller.start(&self.device)
    }

    /// Replaces the controller: fresh windows and noise estimate, starting from the biases in
    /// the device view. Returns the new controller's start-up writes (to commit as for
    /// [`ControlLoop::start`]) and the old controller.
    pub fn swap(
        &mut self,
        controller: Box<dyn Controller + Send>,
    ) -> (BiasWrites, Box<dyn Controller + Send>) {
        let old = std::mem::replace(&mut self.controller, controller);
        self.reset_windows();
        (self.start(), old)
    }

    /// Feeds `events` (camera-time ordered) at host time `host_now_us`, µs, calling
    /// `on_decision` for every window that closes; its return value says whether the writes
    /// were sent (and so enter the device view before the next decision).
    pub fn push(
        &mut self,
        events: &[Event],
        host_now_us: u64,
        mut on_decision: impl FnMut(&Decision) -> bool,
    ) {
        let mut rest = events;
        while !rest.is_empty() {
            let p = self.window.push(rest, host_now_us);
            let (head, tail) = rest.split_at(p.consumed.min(rest.len()));
            if let Some(noise) = self.noise.as_mut() {
                noise.feed(head);
            }
            rest = tail;
            if let Some(r) = p.closed {
                self.decide(r, &mut on_decision);
            }
        }
    }

    /// Closes the open window if its host deadline passed at `host_now_us`, µs, and decides on
    /// it as [`ControlLoop::push`] does.
    pub fn poll_deadline(
        &mut self,
        host_now_us: u64,
        mut on_decision: impl FnMut(&Decision) -> bool,
    ) {
        if let Some(r) = self.window.poll_deadline(host_now_us) {
            self.decide(r, &mut on_decision);
        }
    }

    /// Counts `n` events lost before they reached the loop into the open window, which is then
    /// reported undercounted.
    pub fn note_dropped(&mut self, n: u64) {
        self.window.note_dropped(n);
    }

    /// Enters sent writes into the device view (illegal words are ignored: the device would
    /// refuse them too).
    pub fn commit(&mut self, writes: &BiasWrites) {
        self.device = with_writes(self.device, writes);
    }

    /// The controller's view of the biases on the device.
    pub fn device(&self) -> &BiasSet {
        &self.device
    }

    /// The controller.
    pub fn controller(&self) -> &dyn Controller {
        self.controller.as_ref()
    }

    /// Gives the controller back (e.g. for inspection after a run).
    pub fn into_controller(self) -> Box<dyn Controller + Send> {
        self.controller
    }

    fn decide(
        &mut self,
        mut window: WindowReport,
        on_decision: &mut impl FnMut(&Decision) -> bool,
    ) {
        if let Some(noise) = self.noise.as_mut() {
            window.noise_rate_hz = Some(rate_hz(noise.take_noise(), window.span_us));
        }
        let writes = self.controller.on_window(&window, &self.device);
        let decision = Decision {
            window,
            writes,
            device: self.device,
        };
        if on_decision(&decision) {
            self.commit(&decision.writes);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ControllerKind;
    use crate::davis346::bias::BiasAddress;
    use crate::events::Polarity;

    fn events(n: u64, from_us: u64, span_us: u64) -> Vec<Event> {
        (0..n)
            .map(|i| Event::new(from_us + i * span_us / n.max(1), 1, 1, Polarity::On))
            .collect()
    }

    fn fast_slow() -> ControlLoop {
        let c = ControllerKind::FastSlow.build(None).unwrap();
        ControlLoop::new(c, BiasSet::paper_initial()).without_deadline()
    }

    #[test]
    fn one_decision_per_closed_window_in_order() {
        let mut lp = fast_slow();
        let mut ends = Vec::new();
        // 1 s of camera time at 100 k events/s: three 300 ms windows close.
        lp.push(&events(100_000, 0, 1_000_000), 0, |d| {
            ends.push(d.window.end_us());
            true
        });
        assert_eq!(ends, [300_000, 600_000, 900_000]);
    }

    #[test]
    fn committed_writes_enter_the_view_and_refused_ones_do_not() {
        // A rate far below the band drives the fast loop to write RefrBp every window.
        let mut sent = fast_slow();
        let mut refused = fast_slow();
        let before = *sent.device();
        let ev = events(3_000, 0, 700_000);
        let mut writes = 0;
        let mut last_after = None;
        sent.push(&ev, 0, |d| {
            writes += d.writes.len();
            last_after = Some(d.device_after());
            true
        });
        // The last decision's view once its writes land is the loop's view after committing.
        assert_eq!(last_after, Some(*sent.device()));
        refused.push(&ev, 0, |_| false);
        assert!(writes > 0);
        assert_ne!(
            sent.device().word(BiasAddress::RefrBp),
            before.word(BiasAddress::RefrBp)
        );
        assert_eq!(*refused.device(), before);
    }

    #[test]
    fn swapping_starts_fresh_windows_from_the_view() {
        let mut lp = fast_slow();
        lp.push(&events(1_000, 0, 200_000), 0, |_| true);
        let pxth = ControllerKind::PxTh.build(None).unwrap();
        let (_start, old) = lp.swap(pxth);
        assert_eq!(old.name(), "fast-slow");
        assert_eq!(lp.controller().name(), "pxth");
        // The half-open window of the old controller is gone: the new one's 50 ms windows
        // start at the next event (500 ms), not on the old 300 ms grid.
        let mut ends = Vec::new();
        lp.push(&events(1_000, 500_000, 400_000), 0, |d| {
            ends.push(d.window.end_us());
            true
        });
        let expected: Vec<u64> = (1..=7).map(|k| 500_000 + k * 50_000).collect();
        assert_eq!(ends, expected);
    }
}
