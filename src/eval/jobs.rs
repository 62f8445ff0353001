//! The evaluation's job runner: a fixed list of independent jobs (traversals, recordings) on
//! scoped worker threads, shared by the simulator sweep and the dataset evaluation.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Runs `job(i)` for every `i` in `0..n` on `workers` scoped threads (at least one). Each
/// worker takes the next index, so jobs start in index order. After the first error no new job
/// starts (running ones finish) and that error is returned.
pub(crate) fn run_jobs<E: Send>(
    n: usize,
    workers: usize,
    job: impl Fn(usize) -> Result<(), E> + Sync,
) -> Result<(), E> {
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let first_error = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..workers.max(1) {
            s.spawn(|| {
                while !failed.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        return;
                    }
                    if let Err(e) = job(i) {
                        failed.store(true, Ordering::Relaxed);
                        // A worker that panicked leaves nothing half-written in an Option.
                        let mut slot = first_error.lock().unwrap_or_else(|p| p.into_inner());
                        slot.get_or_insert(e);
                    }
                }
            });
        }
    });
    match first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_job_runs_once_on_any_number_of_workers() {
        for workers in [0, 1, 2, 5] {
            let ran: Vec<AtomicUsize> = (0..37).map(|_| AtomicUsize::new(0)).collect();
            let r: Result<(), ()> = run_jobs(ran.len(), workers, |i| {
                ran[i].fetch_add(1, Ordering::Relaxed);
                Ok(())
            });
            assert!(r.is_ok());
            assert!(
                ran.iter().all(|c| c.load(Ordering::Relaxed) == 1),
                "{workers}"
            );
        }
    }

    #[test]
    fn the_first_error_stops_new_jobs_and_is_returned() {
        let started = AtomicUsize::new(0);
        let r = run_jobs(1000, 1, |i| {
            started.fetch_add(1, Ordering::Relaxed);
            if i == 3 {
                Err(format!("job {i}"))
            } else {
                Ok(())
            }
        });
        assert_eq!(r, Err("job 3".to_owned()));
        assert_eq!(
            started.load(Ordering::Relaxed),
            4,
            "one worker: nothing after job 3"
        );
    }
}
