//! The bias-aware simulator and the closed loop (what `fastslow sim` and `fastslow control`
//! run), with their outputs as arrays.

use std::sync::Mutex;

use fastslow::control::{ClosedLoop, ControllerKind, LoopRecord};
use fastslow::davis346::bias::{BiasAddress, BiasSet, CurrentModel, NamedBiasSet};
use fastslow::events::Event;
use fastslow::sim::traversal::SpeedProfile;
use fastslow::sim::{Brightness, SimConfig, Simulator as Sim};
use numpy::ndarray::{Array1, Array2};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::err;
use crate::events::events_to_py;

/// The rate window of `fastslow sim`'s table and the simulator's run chunk here, µs.
const WINDOW_US: u64 = 300_000;

/// Longest simulated time one call accepts, s (as `fastslow sim`).
const MAX_SECONDS: f64 = 1e5;

/// The biases of `fastslow control`'s CSV, in its column order.
pub const TRACE_BIASES: [BiasAddress; 6] = [
    BiasAddress::RefrBp,
    BiasAddress::PrBp,
    BiasAddress::PrSFBp,
    BiasAddress::OnBn,
    BiasAddress::OffBn,
    BiasAddress::DiffBn,
];

/// Simulator settings from the Python keywords (the `fastslow sim` options).
#[allow(clippy::too_many_arguments)]
pub fn sim_config(
    brightness: &str,
    biases: &str,
    world_seed: u64,
    seed: u64,
    speed: f64,
    constant_speed: bool,
    route_m: f64,
) -> PyResult<SimConfig> {
    let brightness: Brightness = brightness.parse().map_err(err)?;
    let biases = biases.parse::<NamedBiasSet>().map_err(err)?.biases();
    Ok(SimConfig {
        world_seed,
        noise_seed: seed,
        brightness,
        speed_mps: speed,
        speed_profile: if constant_speed {
            SpeedProfile::Constant
        } else {
            SpeedProfile::Varied
        },
        route_length_m: route_m,
        biases,
        ..SimConfig::default()
    })
}

fn check_seconds(seconds: f64, max: f64) -> PyResult<u64> {
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= max) {
        return Err(err(format!("seconds {seconds} must be in (0, {max}]")));
    }
    Ok((seconds * 1e6).round() as u64)
}

/// Runs the simulator for `seconds` of camera time, in 300 ms chunks as `fastslow sim` does
/// (so the events equal the CLI's `--out` file); returns the event bytes. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (seconds = 3.0, brightness = "high", biases = "jaer", world_seed = 1, seed = 1,
                    speed = 1.0, constant_speed = false, route_m = 100.0))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    seconds: f64,
    brightness: &str,
    biases: &str,
    world_seed: u64,
    seed: u64,
    speed: f64,
    constant_speed: bool,
    route_m: f64,
) -> PyResult<Bound<'py, PyArray1<u8>>> {
    let end_us = check_seconds(seconds, MAX_SECONDS)?;
    let config = sim_config(
        brightness,
        biases,
        world_seed,
        seed,
        speed,
        constant_speed,
        route_m,
    )?;
    let events = py
        .detach(|| {
            let mut sim = Sim::new(config)?;
            let mut all = Vec::new();
            let mut batch = Vec::new();
            let mut t = 0;
            while t < end_us {
                let t1 = (t + WINDOW_US).min(end_us);
                batch.clear();
                sim.run_until(t1, &mut batch);
                all.extend_from_slice(&batch);
                t = t1;
            }
            Ok::<Vec<Event>, fastslow::sim::SimError>(all)
        })
        .map_err(err)?;
    Ok(events_to_py(py, &events))
}

/// The bias-aware DAVIS346 simulator on its corridor traversal, stepped from Python.
#[pyclass(module = "fastslow._fastslow")]
pub struct Simulator {
    sim: Mutex<Sim>,
}

impl Simulator {
    fn lock(&self) -> std::sync::MutexGuard<'_, Sim> {
        self.sim.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl Simulator {
    /// A simulator (same keywords as `simulate`).
    #[new]
    #[pyo3(signature = (brightness = "high", biases = "jaer", world_seed = 1, seed = 1,
                        speed = 1.0, constant_speed = false, route_m = 100.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        brightness: &str,
        biases: &str,
        world_seed: u64,
        seed: u64,
        speed: f64,
        constant_speed: bool,
        route_m: f64,
    ) -> PyResult<Self> {
        let config = sim_config(
            brightness,
            biases,
            world_seed,
            seed,
            speed,
            constant_speed,
            route_m,
        )?;
        let sim = py.detach(|| Sim::new(config)).map_err(err)?;
        Ok(Self {
            sim: Mutex::new(sim),
        })
    }

    /// Simulates up to camera time `until_us` µs; returns the event bytes produced.
    fn run_until<'py>(&self, py: Python<'py>, until_us: u64) -> Bound<'py, PyArray1<u8>> {
        let events = py.detach(|| {
            let mut out = Vec::new();
            self.lock().run_until(until_us, &mut out);
            out
        });
        events_to_py(py, &events)
    }

    /// Camera time reached, µs.
    #[getter]
    fn now_us(&self) -> u64 {
        self.lock().now_us()
    }

    /// Camera time at which the traversal reaches the end of its route, µs.
    #[getter]
    fn route_end_us(&self) -> u64 {
        self.lock().route_end_us()
    }

    /// (position along the route m, lateral offset m) at camera time `t_us`.
    fn position_m(&self, t_us: u64) -> (f64, f64) {
        self.lock().position_m(t_us)
    }

    /// Writes a 16-bit bias word (e.g. `set_bias("RefrBp", 0x...)`), effective at once.
    fn set_bias(&self, bias: &str, word: u16) -> PyResult<()> {
        let bias: BiasAddress = bias.parse().map_err(err)?;
        self.lock().set_bias(bias, word).map_err(err)
    }

    /// The current bias words, by bias name.
    fn biases<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        biases_dict(py, self.lock().biases())
    }

    /// Event counters since construction, by name.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.lock().stats();
        let d = PyDict::new(py);
        d.set_item("steps", s.steps)?;
        d.set_item("signal_events", s.signal_events)?;
        d.set_item("shot_noise_events", s.shot_noise_events)?;
        d.set_item("leak_events", s.leak_events)?;
        d.set_item("hot_pixel_events", s.hot_pixel_events)?;
        d.set_item("refractory_suppressed_noise", s.refractory_suppressed_noise)?;
        d.set_item("capped_crossings", s.capped_crossings)?;
        d.set_item("bias_writes_applied", s.bias_writes_applied)?;
        d.set_item("bias_writes_rejected", s.bias_writes_rejected)?;
        d.set_item("total_events", s.total_events())?;
        Ok(d)
    }
}

/// Every bias word of `b`, by name.
pub fn biases_dict<'py>(py: Python<'py>, b: &BiasSet) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for bias in BiasAddress::ALL {
        d.set_item(bias.name(), b.word(bias))?;
    }
    Ok(d)
}

/// One closed-loop run, per 300 ms window.
struct Trace {
    records: Vec<LoopRecord>,
    events: Vec<Event>,
    name: String,
    band: Option<(f64, f64)>,
    summary: fastslow::control::LoopSummary,
}

/// A controller in closed loop with the simulator for `seconds`, set up exactly as `fastslow
/// control` (camera at jAER's defaults, world and noise seed `seed`); returns the per-window
/// trace as arrays (and the events when `keep_events`). Releases the GIL.
#[pyfunction]
#[pyo3(signature = (controller = "fast-slow", n = None, brightness = "low", seconds = 10.0,
                    seed = 1, keep_events = false))]
pub fn control<'py>(
    py: Python<'py>,
    controller: &str,
    n: Option<u32>,
    brightness: &str,
    seconds: f64,
    seed: u64,
    keep_events: bool,
) -> PyResult<Bound<'py, PyDict>> {
    check_seconds(seconds, 86_400.0)?;
    let kind: ControllerKind = controller.parse().map_err(err)?;
    let controller = kind.build(n).map_err(err)?;
    let brightness: Brightness = brightness.parse().map_err(err)?;
    let device = BiasSet::jaer_defaults();
    let config = SimConfig {
        brightness,
        biases: device,
        world_seed: seed,
        noise_seed: seed,
        ..SimConfig::default()
    };
    let trace = py
        .detach(|| {
            let sim = Sim::new(config).map_err(|e| format!("building the simulator: {e}"))?;
            let mut cl = ClosedLoop::new(sim, controller, device);
            let mut records = Vec::new();
            let mut events = Vec::new();
            cl.run_for_with_events(
                (seconds * 1e6) as u64,
                |r| records.push(*r),
                |e| {
                    if keep_events {
                        events.extend_from_slice(e)
                    }
                },
            );
            cl.finish(|r| records.push(*r));
            Ok::<Trace, String>(Trace {
                records,
                events,
                name: cl.controller().name().to_owned(),
                band: cl.controller().band_hz(),
                summary: cl.summary(),
            })
        })
        .map_err(err)?;
    let w = trace.records.len();
    let out = PyDict::new(py);
    let col =
        |f: &dyn Fn(&LoopRecord) -> f64| -> Vec<f64> { trace.records.iter().map(f).collect() };
    out.set_item(
        "t_us",
        PyArray1::from_owned_array(
            py,
            trace
                .records
                .iter()
                .map(|r| r.t_us)
                .collect::<Array1<u64>>(),
        ),
    )?;
    out.set_item("rate_hz", PyArray1::from_vec(py, col(&|r| r.rate_hz)))?;
    out.set_item(
        "in_band",
        PyArray1::from_vec(
            py,
            trace
                .records
                .iter()
                .map(|r| r.in_band)
                .collect::<Vec<bool>>(),
        ),
    )?;
    let names: Vec<&str> = TRACE_BIASES.iter().map(|b| b.name()).collect();
    let mut amps = Array2::<f64>::zeros((w, TRACE_BIASES.len()));
    let mut words = Array2::<u16>::zeros((w, TRACE_BIASES.len()));
    for (i, r) in trace.records.iter().enumerate() {
        for (j, &b) in TRACE_BIASES.iter().enumerate() {
            amps[[i, j]] = r
                .biases
                .current_amperes(b, CurrentModel::Jaer)
                .unwrap_or(0.0);
            words[[i, j]] = r.biases.word(b);
        }
    }
    out.set_item("bias_names", names)?;
    out.set_item("bias_amperes", PyArray2::from_owned_array(py, amps))?;
    out.set_item("bias_words", PyArray2::from_owned_array(py, words))?;
    out.set_item("controller", trace.name)?;
    out.set_item("band_hz", trace.band)?;
    let s = trace.summary;
    let summary = PyDict::new(py);
    summary.set_item("windows", s.windows)?;
    summary.set_item("in_band", s.in_band)?;
    summary.set_item("fraction_in_band", s.fraction_in_band())?;
    summary.set_item("control_windows", s.control_windows)?;
    summary.set_item("writes", s.writes)?;
    summary.set_item("rejected_writes", s.rejected_writes)?;
    summary.set_item("events", s.events)?;
    out.set_item("summary", summary)?;
    if keep_events {
        out.set_item("events", events_to_py(py, &trace.events))?;
    }
    Ok(out)
}
