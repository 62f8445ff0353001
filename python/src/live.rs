//! The live pipeline (ingest, bias controller, matcher on their own threads) on the emulated
//! camera fed by the simulator or a synthetic bar, or on a replayed event file; match results and
//! controller updates are drained from Python.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use fastslow::control::ControllerKind;
use fastslow::davis346::emulated::{EmulatorConfig, Pacing, SyntheticConfig, SyntheticSource};
use fastslow::runtime::{
    ControlUpdate, MatchResult, MatcherMode, MatcherSettings, Pipeline as RtPipeline, Placements,
};
use fastslow::sim::Simulator as Sim;
use pyo3::exceptions::PyStopIteration;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::err;
use crate::sim::{biases_dict, sim_config};

/// One match result of the live pipeline.
#[pyclass(module = "fastslow._fastslow", frozen, get_all)]
#[derive(Debug, Clone)]
pub struct Match {
    /// Camera time of the frame's start, µs.
    pub frame_start_us: u64,
    /// Events counted into the frame.
    pub frame_events: u64,
    /// Build mode: the reference index the frame was stored at; query mode: None.
    pub stored_as: Option<usize>,
    /// Query mode: the closest reference indices, closest first.
    pub references: Vec<usize>,
    /// Query mode: their mean absolute differences (fast-mode f32 descriptors), same order.
    pub distances: Vec<f32>,
}

#[pymethods]
impl Match {
    fn __repr__(&self) -> String {
        match self.stored_as {
            Some(i) => format!(
                "Match(frame_start_us={}, frame_events={}, stored_as={i})",
                self.frame_start_us, self.frame_events
            ),
            None => format!(
                "Match(frame_start_us={}, frame_events={}, references={:?}, distances={:?})",
                self.frame_start_us, self.frame_events, self.references, self.distances
            ),
        }
    }
}

impl From<&MatchResult> for Match {
    fn from(m: &MatchResult) -> Self {
        Self {
            frame_start_us: m.frame_start_us,
            frame_events: m.frame_events,
            stored_as: m.stored_as,
            references: m.matches().iter().map(|x| x.reference).collect(),
            distances: m.matches().iter().map(|x| x.distance).collect(),
        }
    }
}

/// One wait of the iterator between checks for the end of a run.
const ITER_SLICE: Duration = Duration::from_millis(100);

/// A replay whose file has been read to the end is over once its matcher has closed no new
/// frame for this long.
const REPLAY_GRACE: Duration = Duration::from_secs(1);

fn parse_mode(mode: &str) -> PyResult<MatcherMode> {
    match mode {
        "build" => Ok(MatcherMode::Build),
        "query" => Ok(MatcherMode::Query),
        other => Err(err(format!(
            "mode {other:?} is neither \"build\" nor \"query\""
        ))),
    }
}

/// The real-time pipeline: USB ingest, the bias controller and the place matcher on their own
/// threads, on the emulated DAVIS346 (`source="simulator"` or `"synthetic"`) or replaying a
/// file (`source="file", file=PATH`: AEDAT 2.0, AEDAT 4.0 or a fastslow recording).
///
/// Iterating it yields `Match` results as frames close (66 ms of camera time each): in
/// `mode="build"` every accepted frame is stored as a reference (`stored_as`); after
/// `set_mode("query")` each is matched against them (`references`, `distances`). Iteration
/// ends when the pipeline stops, when a replayed file has been matched to its end, or
/// when nothing arrives for `iter_timeout` s. Use it as a context
/// manager or call `shutdown()`. Threads run unpinned at normal priority unless `pinned=True`
/// (core placement and SCHED_FIFO where permitted); the emulated camera runs as fast as the
/// pipeline takes data unless `realtime=True`.
///
/// Keywords: `controller` (a preset as for `control`), `mode` ("build" or "query"), `top_k`
/// (matches per query, 1..=8), `max_references` (room reserved for references), `realtime`,
/// `pinned`, `brightness`, `seed`, `world_seed` (the simulator's), `file` (a path),
/// `synthetic_rate_hz` (events/s of the synthetic bar), `iter_timeout` (s).
#[pyclass(module = "fastslow._fastslow")]
pub struct Pipeline {
    inner: Mutex<Option<RtPipeline>>,
    /// Longest wait of one iteration step, s.
    iter_timeout: f64,
}

impl Pipeline {
    fn with<R>(&self, f: impl FnOnce(&mut RtPipeline) -> R) -> PyResult<R> {
        let mut guard = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        match guard.as_mut() {
            Some(p) => Ok(f(p)),
            None => Err(err("the pipeline has been shut down")),
        }
    }

    fn wait_match(&self, py: Python<'_>, timeout: f64) -> PyResult<Option<Match>> {
        let timeout = duration(timeout)?;
        py.detach(|| self.with(|p| p.recv_match_timeout(timeout).as_ref().map(Match::from)))
    }
}

fn duration(seconds: f64) -> PyResult<Duration> {
    if !(0.0..=86_400.0).contains(&seconds) {
        return Err(err(format!("timeout {seconds} s must be in [0, 86400]")));
    }
    Ok(Duration::from_secs_f64(seconds))
}

fn update_dict<'py>(py: Python<'py>, u: &ControlUpdate) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("index", u.window.index)?;
    d.set_item("start_us", u.window.start_us)?;
    d.set_item("span_us", u.window.span_us)?;
    d.set_item("events", u.window.count)?;
    d.set_item("dropped", u.window.dropped)?;
    d.set_item("rate_hz", u.window.rate_hz)?;
    d.set_item("writes", u.writes)?;
    d.set_item("biases", biases_dict(py, &u.biases)?)?;
    Ok(d)
}

#[pymethods]
impl Pipeline {
    /// Starts the pipeline. `source`: "simulator" (the simulator behind the emulated camera,
    /// with the `simulate` keywords), "synthetic" (a moving bar at `synthetic_rate_hz`), or
    /// "file" (the event file `file`, replayed as fast as the pipeline takes it).
    #[new]
    #[pyo3(signature = (source = "simulator", *, controller = "fast-slow", mode = "build", top_k = 1,
                        max_references = 4000, realtime = false, pinned = false,
                        brightness = "high", seed = 1, world_seed = 1, file = None,
                        synthetic_rate_hz = 1_000_000, iter_timeout = 10.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        source: &str,
        controller: &str,
        mode: &str,
        top_k: usize,
        max_references: usize,
        realtime: bool,
        pinned: bool,
        brightness: &str,
        seed: u64,
        world_seed: u64,
        file: Option<std::path::PathBuf>,
        synthetic_rate_hz: u64,
        iter_timeout: f64,
    ) -> PyResult<Self> {
        duration(iter_timeout)?;
        let kind: ControllerKind = controller.parse().map_err(err)?;
        let settings = MatcherSettings {
            mode: parse_mode(mode)?,
            top_k,
            max_references,
            ..MatcherSettings::default()
        };
        let mut builder = RtPipeline::builder().controller(kind).matcher(settings);
        if !pinned {
            builder = builder.placements(Placements::unpinned());
        }
        let config = EmulatorConfig {
            pacing: if realtime {
                Pacing::RealTime
            } else {
                Pacing::AsFastAsPossible
            },
            ..EmulatorConfig::default()
        };
        builder = match (source, file) {
            ("simulator", None) => {
                let sim_cfg = sim_config(brightness, "jaer", world_seed, seed, 1.0, false, 100.0)?;
                let sim = py.detach(|| Sim::new(sim_cfg)).map_err(err)?;
                builder.emulated(config, Box::new(sim))
            }
            ("synthetic", None) => {
                let camera = SyntheticSource::new(SyntheticConfig {
                    rate_hz: synthetic_rate_hz,
                    seed,
                    ..SyntheticConfig::default()
                });
                builder.emulated(config, Box::new(camera))
            }
            ("file", Some(path)) => builder.replay_file_paced(
                path,
                if realtime {
                    Pacing::RealTime
                } else {
                    Pacing::AsFastAsPossible
                },
            ),
            ("file", None) => return Err(err("source \"file\" needs file=PATH")),
            (s @ ("simulator" | "synthetic"), Some(_)) => {
                return Err(err(format!(
                    "file=PATH goes with source=\"file\", not {s:?}"
                )));
            }
            (other, _) => {
                return Err(err(format!(
                    "source {other:?} is not one of simulator, synthetic, file"
                )));
            }
        };
        let pipeline = py.detach(|| builder.start()).map_err(err)?;
        Ok(Self {
            inner: Mutex::new(Some(pipeline)),
            iter_timeout,
        })
    }

    /// The next match result, waiting up to `timeout` s (None when nothing came).
    #[pyo3(signature = (timeout = 1.0))]
    fn next_match(&self, py: Python<'_>, timeout: f64) -> PyResult<Option<Match>> {
        self.wait_match(py, timeout)
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    /// The next match; iteration ends when the pipeline has stopped (an error), when a
    /// replayed file has been read to its end and no frame closed for 1 s since, or when
    /// nothing came for `iter_timeout` s.
    fn __next__(&self, py: Python<'_>) -> PyResult<Match> {
        let timeout = duration(self.iter_timeout)?;
        let next = py.detach(|| {
            self.with(|p| {
                let started = Instant::now();
                // (when the replay was seen finished, frames closed then)
                let mut drained: Option<(Instant, u64)> = None;
                loop {
                    let left = timeout.saturating_sub(started.elapsed());
                    if let Some(m) = p.recv_match_timeout(left.min(ITER_SLICE)) {
                        return Some(Match::from(&m));
                    }
                    if p.is_stopped() || started.elapsed() >= timeout {
                        return p.try_recv_match().as_ref().map(Match::from);
                    }
                    if p.replay_status().is_some_and(|r| r.is_finished()) {
                        let frames = p.stats().frames;
                        match drained {
                            Some((at, f)) if f == frames => {
                                if at.elapsed() >= REPLAY_GRACE {
                                    return p.try_recv_match().as_ref().map(Match::from);
                                }
                            }
                            _ => drained = Some((Instant::now(), frames)),
                        }
                    }
                }
            })
        })?;
        next.ok_or_else(|| PyStopIteration::new_err(()))
    }

    /// The controller updates queued since the last call (one per closed 300 ms window).
    fn control_updates<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let updates = self.with(|p| {
            let mut v = Vec::new();
            while let Some(u) = p.try_recv_control() {
                v.push(u);
            }
            v
        })?;
        updates.iter().map(|u| update_dict(py, u)).collect()
    }

    /// Switches the matcher to "build" or "query"; False when the request could not be queued.
    fn set_mode(&self, mode: &str) -> PyResult<bool> {
        let mode = parse_mode(mode)?;
        self.with(|p| p.set_matcher_mode(mode))
    }

    /// Swaps the bias controller at run time (a preset name as for `control`).
    #[pyo3(signature = (controller, n = None))]
    fn swap_controller(&self, controller: &str, n: Option<u32>) -> PyResult<()> {
        let kind: ControllerKind = controller.parse().map_err(err)?;
        let c = kind.build(n).map_err(err)?;
        self.with(|p| {
            p.swap_controller(c)
                .map_err(|_| err("the controller swap queue is full"))
        })?
    }

    /// True once the pipeline has stopped by itself (end of a replayed file, an error).
    #[getter]
    fn is_stopped(&self) -> PyResult<bool> {
        self.with(|p| p.is_stopped())
    }

    /// Every counter of the pipeline (drops per stage included), by name.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.with(|p| p.stats())?;
        stats_dict(py, &s)
    }

    /// Stops the threads and the camera; returns the final counters, the references stored
    /// and the run's wall time. Raises the first error any stage hit.
    fn shutdown<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let taken = self.inner.lock().unwrap_or_else(|p| p.into_inner()).take();
        let Some(p) = taken else {
            return Err(err("the pipeline has been shut down"));
        };
        let report = py.detach(|| p.shutdown()).map_err(err)?;
        let d = stats_dict(py, &report.stats)?;
        d.set_item("references", report.matcher.database.len())?;
        d.set_item("elapsed_s", report.elapsed.as_secs_f64())?;
        Ok(d)
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    /// Shuts the pipeline down (errors are raised unless an exception is already in flight).
    fn __exit__(
        &self,
        py: Python<'_>,
        exc_type: Option<&Bound<'_, PyAny>>,
        _exc: Option<&Bound<'_, PyAny>>,
        _tb: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        let taken = self.inner.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(p) = taken {
            let r = py.detach(|| p.shutdown());
            if exc_type.is_none() {
                r.map_err(err)?;
            }
        }
        Ok(false)
    }
}

fn stats_dict<'py>(
    py: Python<'py>,
    s: &fastslow::runtime::PipelineStats,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("transfers", s.transfers)?;
    d.set_item("events", s.events)?;
    d.set_item("controller_dropped_events", s.controller_dropped_events)?;
    d.set_item("matcher_dropped_events", s.matcher_dropped_events)?;
    d.set_item("windows", s.windows)?;
    d.set_item("undercounted_windows", s.undercounted_windows)?;
    d.set_item("bias_commands", s.bias_commands)?;
    d.set_item("bias_commands_dropped", s.bias_commands_dropped)?;
    d.set_item("bias_writes_acked", s.bias_writes_acked)?;
    d.set_item("frames", s.frames)?;
    d.set_item("frames_rejected", s.frames_rejected)?;
    d.set_item("matches", s.matches)?;
    d.set_item("references_stored", s.references_stored)?;
    d.set_item("match_results_dropped", s.match_results_dropped)?;
    d.set_item("control_updates_dropped", s.control_updates_dropped)?;
    d.set_item("last_rate_hz", s.last_rate_hz)?;
    d.set_item("device_time_us", s.device_time_us)?;
    Ok(d)
}
