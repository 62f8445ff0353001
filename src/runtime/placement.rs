//! Where a pipeline thread runs: which core it is pinned to and at what priority.
//!
//! Pinning uses `core_affinity`; real-time priority uses `thread-priority` with `SCHED_FIFO` on
//! Linux. Neither is fatal when refused (an unprivileged process may not raise its priority, a
//! container may hide cores): the thread then runs unpinned or at normal priority, and the
//! [`PlacementOutcome`] says so, so the embedder can print one clear warning and the latency
//! report can state what was in force.

use core::fmt;

/// Scheduling class a pipeline thread asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Priority {
    /// The default time-sharing scheduler.
    Normal,
    /// `SCHED_FIFO` at this priority (1..=99 on Linux); falls back to normal where not permitted.
    RealtimeFifo(u8),
}

/// The core and priority one pipeline thread asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ThreadPlacement {
    /// Zero-based index into the machine's cores, or `None` to leave the thread unpinned.
    pub core: Option<usize>,
    /// Scheduling class.
    pub priority: Priority,
}

impl ThreadPlacement {
    /// Pinned to `core` at `SCHED_FIFO` priority `fifo`.
    pub const fn realtime(core: usize, fifo: u8) -> Self {
        Self {
            core: Some(core),
            priority: Priority::RealtimeFifo(fifo),
        }
    }

    /// Unpinned, normal priority.
    pub const fn unpinned() -> Self {
        Self {
            core: None,
            priority: Priority::Normal,
        }
    }
}

/// What a thread actually got.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct PlacementOutcome {
    /// The core it is pinned to, if pinning succeeded.
    pub pinned_core: Option<usize>,
    /// Whether `SCHED_FIFO` is in force.
    pub realtime: bool,
    /// Why a request was not honoured (empty when everything was).
    pub warnings: Vec<String>,
}

impl fmt::Display for PlacementOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.pinned_core {
            Some(c) => write!(f, "core {c}")?,
            None => write!(f, "unpinned")?,
        }
        write!(
            f,
            ", {}",
            if self.realtime {
                "SCHED_FIFO"
            } else {
                "normal priority"
            }
        )
    }
}

/// Applies `placement` to the calling thread. Call it first thing in a spawned thread; it makes
/// syscalls and allocates its warnings, so never on a hot path.
pub fn apply_to_current_thread(placement: ThreadPlacement) -> PlacementOutcome {
    let mut outcome = PlacementOutcome {
        pinned_core: None,
        realtime: false,
        warnings: Vec::new(),
    };
    if let Some(core) = placement.core {
        pin(core, &mut outcome);
    }
    if let Priority::RealtimeFifo(level) = placement.priority {
        raise_priority(level, &mut outcome);
    }
    outcome
}

fn pin(core: usize, outcome: &mut PlacementOutcome) {
    let ids = core_affinity::get_core_ids().unwrap_or_default();
    match ids.get(core) {
        Some(&id) if core_affinity::set_for_current(id) => outcome.pinned_core = Some(core),
        Some(_) => outcome
            .warnings
            .push(format!("could not pin to core {core}; running unpinned")),
        None => outcome.warnings.push(format!(
            "core {core} does not exist ({} visible); running unpinned",
            ids.len()
        )),
    }
}

#[cfg(unix)]
fn raise_priority(level: u8, outcome: &mut PlacementOutcome) {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let value = match ThreadPriorityValue::try_from(level.clamp(1, 99)) {
        Ok(v) => v,
        Err(e) => {
            outcome
                .warnings
                .push(format!("invalid real-time priority {level}: {e}"));
            return;
        }
    };
    let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    match set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        policy,
    ) {
        Ok(()) => outcome.realtime = true,
        Err(e) => outcome.warnings.push(format!(
            "SCHED_FIFO priority {level} refused ({e:?}); running at normal priority \
             (grant CAP_SYS_NICE or an rtprio limit in /etc/security/limits.conf)"
        )),
    }
}

#[cfg(not(unix))]
fn raise_priority(level: u8, outcome: &mut PlacementOutcome) {
    outcome.warnings.push(format!(
        "real-time priority {level} is only implemented for Unix; running at normal priority"
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unpinned_normal_changes_nothing() {
        let o = std::thread::spawn(|| apply_to_current_thread(ThreadPlacement::unpinned()))
            .join()
            .unwrap();
        assert_eq!(o.pinned_core, None);
        assert!(!o.realtime);
        assert!(o.warnings.is_empty());
    }

    #[test]
    fn pinning_to_core_zero_works_and_missing_core_warns() {
        let placement = ThreadPlacement {
            core: Some(0),
            priority: Priority::Normal,
        };
        let o = std::thread::spawn(move || apply_to_current_thread(placement))
            .join()
            .unwrap();
        assert_eq!(o.pinned_core, Some(0), "{:?}", o.warnings);
        let far = ThreadPlacement {
            core: Some(10_000),
            priority: Priority::Normal,
        };
        let o = std::thread::spawn(move || apply_to_current_thread(far))
            .join()
            .unwrap();
        assert_eq!(o.pinned_core, None);
        assert!(o.warnings[0].contains("does not exist"), "{:?}", o.warnings);
    }

    #[test]
    fn realtime_is_granted_or_explained() {
        let o = std::thread::spawn(|| apply_to_current_thread(ThreadPlacement::realtime(0, 10)))
            .join()
            .unwrap();
        // Root in CI may get SCHED_FIFO; an unprivileged user gets a warning instead. Either way
        // the outcome must say which.
        assert!(
            o.realtime || o.warnings.iter().any(|w| w.contains("SCHED_FIFO")),
            "{o:?}"
        );
    }
}
