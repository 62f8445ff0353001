//! The simulator itself: the bias-aware DAVIS346 pixel array driven along a corridor route,
//! as an [`EventSource`].

use std::sync::Arc;

use crate::davis346::bias::{BiasAddress, BiasSet};
use crate::events::{Event, PIXELS};
use crate::source::EventSource;

use super::camera::CameraGeometry;
use super::noise::{NoiseCounts, NoiseProcesses};
use super::physics::{PHOTO_POLE_HZ_PER_A, PixelPhysics, TRANSIENT_SETTLE_US};
use super::pixel::{IntegratorCounts, PixelState, StepParams};
use super::rng::Rng;
use super::scene::{SceneInput, SceneSampler, TexelCache};
use super::traversal::{Lighting, Trajectory};
use super::world::World;
use crate::simd::Isa;

use super::config::validate;
use super::{SimConfig, SimError, WorldSource};
use super::{order, rng};

/// How often each pixel's photoreceptor cutoff is checked against its photocurrent, µs. The
/// cutoff follows the photocurrent, which changes by a few per cent per millisecond at walking
/// speed; checking half the array each 2 ms step (and recomputing only pixels whose
/// intensity moved by more than [`CUTOFF_LOG_TOLERANCE`](super::pixel::CUTOFF_LOG_TOLERANCE)) saves two exponentials per
/// pixel-step. Pixels whose input jumps (sub-stepped groups) and every pixel after a bias change
/// are recomputed at once.
pub const CUTOFF_REFRESH_US: u32 = 4000;

/// Largest lateral offset drawn for a traversal, metres: the path-following repeatability of a
/// robot driving a mapped route. Larger offsets are allowed explicitly; they change what every
/// wall pixel sees (a wall 5 % nearer shifts its texture by 5 % of the viewing distance).
pub const MAX_DRAWN_LATERAL_M: f64 = 0.05;

/// Counters since construction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimStats {
    /// Steps simulated.
    pub steps: u64,
    /// Events from the scene (and bias-change transients).
    pub signal_events: u64,
    /// Shot-noise events.
    pub shot_noise_events: u64,
    /// Leak events.
    pub leak_events: u64,
    /// Hot-pixel events.
    pub hot_pixel_events: u64,
    /// Noise events that fell in a refractory period and were not emitted.
    pub refractory_suppressed_noise: u64,
    /// Crossings dropped because a pixel hit the per-step event cap.
    pub capped_crossings: u64,
    /// Groups of 8 pixels integrated in sub-steps.
    pub substepped_groups: u64,
    /// Bias writes applied.
    pub bias_writes_applied: u64,
    /// Bias writes refused (illegal word for the bias).
    pub bias_writes_rejected: u64,
}

impl SimStats {
    /// All events emitted.
    pub fn total_events(&self) -> u64 {
        self.signal_events + self.shot_noise_events + self.leak_events + self.hot_pixel_events
    }
}

/// The simulated DAVIS346 on its traversal.
pub struct Simulator {
    config: SimConfig,
    world: Arc<World>,
    geometry: CameraGeometry,
    sampler: SceneSampler,
    texels: TexelCache,
    pixels: PixelState,
    noise: NoiseProcesses,
    trajectory: Trajectory,
    lighting: Lighting,
    biases: BiasSet,
    phys: PixelPhysics,
    kick: f32,
    cutoff_stale: bool,
    now_us: u64,
    step_events: Vec<Event>,
    sort_counts: Vec<u32>,
    pending: Vec<Event>,
    pending_head: usize,
    bias_queue: Vec<(u64, BiasAddress, u16)>,
    integrator: IntegratorCounts,
    noise_counts: NoiseCounts,
    bias_applied: u64,
    bias_rejected: u64,
}

/// Noise-seed streams.
mod stream {
    pub const TRAJECTORY: u64 = 1;
    pub const LATERAL: u64 = 2;
    pub const LIGHTING: u64 = 3;
    pub const INITIAL: u64 = 4;
}

impl Simulator {
    /// Builds the world of `config` (seconds of work for a 100 m route; share it across
    /// traversals with [`Simulator::with_world`]).
    pub fn build_world(config: &SimConfig) -> Result<Arc<World>, SimError> {
        let w = match &config.world {
            WorldSource::Procedural => World::procedural(config.world_seed, config.route_length_m)?,
            WorldSource::Image(img) => {
                World::from_image(img, config.world_seed, config.route_length_m)?
            }
        };
        Ok(Arc::new(w))
    }

    /// A simulator for `config`, building its world.
    pub fn new(config: SimConfig) -> Result<Self, SimError> {
        let world = Self::build_world(&config)?;
        Self::with_world(config, world)
    }

    /// A simulator for `config` in an already built `world` (which must have been built for the
    /// same world seed and route length for the traversal to mean what the config says).
    pub fn with_world(config: SimConfig, world: Arc<World>) -> Result<Self, SimError> {
        validate(&config)?;
        let mut lat_rng = Rng::for_stream(config.noise_seed, stream::LATERAL);
        let lateral = config
            .lateral_offset_m
            .unwrap_or_else(|| lat_rng.range(-MAX_DRAWN_LATERAL_M, MAX_DRAWN_LATERAL_M));
        let geometry = CameraGeometry::new(lateral);
        let gain = config.brightness.gain();
        let sampler = SceneSampler::new(&world, &geometry, gain);
        let trajectory = Trajectory::new(
            config.start_m,
            config.route_length_m.min(world.length_m),
            config.speed_mps,
            config.speed_profile,
            &mut Rng::for_stream(config.noise_seed, stream::TRAJECTORY),
        );
        let lighting = Lighting::new(
            &mut Rng::for_stream(config.noise_seed, stream::LIGHTING),
            config.flicker,
            config.mains_flicker,
        );
        let mut initial = vec![0.0f32; PIXELS];
        sampler.sample(
            trajectory.position_m(0),
            lighting.log_offset(0.0) as f32,
            &mut initial,
        );
        let seed = config.noise_seed;
        let slots = sampler.slot_pixels();
        let pixels = PixelState::new(config.sensor_seed, &initial, slots, |p| {
            rng::unit_f64(rng::hash3(seed, stream::INITIAL, p as u64)) as f32
        });
        let noise = NoiseProcesses::new(
            config.sensor_seed,
            config.noise_seed,
            gain,
            config.noise,
            config.shot_noise,
            slots,
        );
        let biases = config.biases;
        let phys = PixelPhysics::from_biases(&biases, config.current_model);
        let mut sim = Self {
            config,
            world,
            geometry,
            sampler,
            texels: TexelCache::new(PIXELS),
            pixels,
            noise,
            trajectory,
            lighting,
            biases,
            phys,
            kick: 0.0,
            cutoff_stale: true,
            now_us: 0,
            step_events: Vec::with_capacity(1 << 16),
            sort_counts: Vec::with_capacity(10_001),
            pending: Vec::with_capacity(1 << 16),
            pending_head: 0,
            bias_queue: Vec::new(),
            integrator: IntegratorCounts::default(),
            noise_counts: NoiseCounts::default(),
            bias_applied: 0,
            bias_rejected: 0,
        };
        sim.install_physics(phys, false);
        Ok(sim)
    }

    /// The instruction set running the per-step pixel pass ([`Isa::detect`] unless set).
    pub fn isa(&self) -> Isa {
        self.pixels.isa()
    }

    /// Runs the per-step pixel pass on `isa` from now on (see [`PixelState::set_isa`]). Every
    /// instruction set gives the same event stream, bit for bit; this is for testing and
    /// benchmarking them.
    pub fn set_isa(&mut self, isa: Isa) {
        self.pixels.set_isa(isa);
    }

    /// The configuration this traversal was built from (its `biases` are the initial ones).
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The world being traversed.
    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// The camera geometry (including the traversal's lateral offset).
    pub fn geometry(&self) -> &CameraGeometry {
        &self.geometry
    }

    /// Camera time up to which the pixels have been integrated, µs.
    pub fn now_us(&self) -> u64 {
        self.now_us
    }

    /// The biases in effect now.
    pub fn biases(&self) -> &BiasSet {
        &self.biases
    }

    /// The pixel physics of the biases in effect now.
    pub fn physics(&self) -> &PixelPhysics {
        &self.phys
    }

    /// Ground truth at `t_us`: (metres along the route, metres right of the corridor centre).
    pub fn position_m(&self, t_us: u64) -> (f64, f64) {
        (
            self.trajectory.position_m(t_us),
            self.geometry.lateral_offset_m,
        )
    }

    /// The traversal's motion (position and speed at any time).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// Camera time at which the route end is reached, µs (the camera then stands still).
    pub fn route_end_us(&self) -> u64 {
        self.trajectory.end_us()
    }

    /// Ground-truth trace: (t_us, metres along the route) every `every_us` from `t0_us` to
    /// `t1_us` inclusive.
    pub fn ground_truth(&self, t0_us: u64, t1_us: u64, every_us: u64) -> Vec<(u64, f64)> {
        let every = every_us.max(1);
        (t0_us..=t1_us)
            .step_by(every as usize)
            .map(|t| (t, self.trajectory.position_m(t)))
            .collect()
    }

    /// Counters since construction.
    pub fn stats(&self) -> SimStats {
        SimStats {
            steps: self.now_us / self.config.step_us as u64,
            signal_events: self.integrator.events,
            shot_noise_events: self.noise_counts.shot,
            leak_events: self.noise_counts.leak,
            hot_pixel_events: self.noise_counts.hot,
            refractory_suppressed_noise: self.noise_counts.refractory_suppressed,
            capped_crossings: self.integrator.capped,
            substepped_groups: self.integrator.substepped_groups,
            bias_writes_applied: self.bias_applied,
            bias_writes_rejected: self.bias_rejected,
        }
    }

    /// Indices (`y · 346 + x`) of the sensor's hot pixels.
    pub fn hot_pixels(&self) -> Vec<usize> {
        self.noise
            .hot_slots()
            .map(|q| self.pixels.cells[q].pixel as usize)
            .collect()
    }

    /// Replaces all biases now (at the current step boundary), as a controller writing every
    /// changed word at once would.
    pub fn set_biases(&mut self, biases: &BiasSet) {
        self.bias_applied += biases.diff(&self.biases).count() as u64;
        self.install_biases(*biases);
    }

    /// Sets one bias word now; refuses a word that is illegal for `bias`.
    pub fn set_bias(&mut self, bias: BiasAddress, word: u16) -> Result<(), SimError> {
        let mut b = self.biases;
        b.set_word(bias, word)?;
        self.bias_applied += 1;
        self.install_biases(b);
        Ok(())
    }

    /// Schedules a bias write that lands on the device at camera time `t_us`; it takes effect
    /// at the first step boundary ≥ `t_us` (immediately if that boundary has been passed).
    pub fn schedule_bias(&mut self, t_us: u64, bias: BiasAddress, word: u16) {
        let at = self.bias_queue.partition_point(|&(t, _, _)| t <= t_us);
        self.bias_queue.insert(at, (t_us, bias, word));
    }

    /// Appends every event with `t_us < until_us` not produced before to `out`, in timestamp
    /// order (ties by row, column, polarity).
    pub fn run_until(&mut self, until_us: u64, out: &mut Vec<Event>) {
        loop {
            let rest = &self.pending[self.pending_head..];
            let n = rest.partition_point(|e| e.t_us < until_us);
            out.extend_from_slice(&rest[..n]);
            self.pending_head += n;
            if self.pending_head < self.pending.len() || self.now_us >= until_us {
                return;
            }
            self.pending.clear();
            self.pending_head = 0;
            self.apply_due_biases();
            self.step();
        }
    }

    fn apply_due_biases(&mut self) {
        let due = self
            .bias_queue
            .partition_point(|&(t, _, _)| t <= self.now_us);
        if due == 0 {
            return;
        }
        let mut b = self.biases;
        for &(_, bias, word) in &self.bias_queue[..due] {
            match b.set_word(bias, word) {
                Ok(()) => self.bias_applied += 1,
                Err(_) => self.bias_rejected += 1,
            }
        }
        self.bias_queue.drain(..due);
        if b != self.biases {
            self.install_biases(b);
        }
    }

    fn install_biases(&mut self, b: BiasSet) {
        let phys = PixelPhysics::from_biases(&b, self.config.current_model);
        self.biases = b;
        self.install_physics(phys, true);
    }

    fn install_physics(&mut self, phys: PixelPhysics, transient: bool) {
        if transient {
            self.kick += self.phys.transient_kick(&phys) as f32;
        }
        self.phys = phys;
        self.cutoff_stale = true;
        self.pixels.set_thresholds(phys.theta_on, phys.theta_off);
        self.pixels
            .set_refractory(phys.refractory_us, phys.reset_settle_us);
        let (lo, hi) = self.sampler.log_range();
        let flick = self.lighting.max_abs_offset();
        self.noise.retune(
            self.now_us as f64,
            &self.phys,
            &self.pixels,
            (lo as f64 - flick - 0.1).exp() * 1e-15,
            (hi as f64 + flick + 0.1).exp() * 1e-15,
        );
    }

    /// Steps between recomputations of a pixel's cutoff from its photocurrent: every
    /// [`CUTOFF_REFRESH_US`] (at least every step).
    fn cutoff_refresh_period(&self) -> u32 {
        (CUTOFF_REFRESH_US / self.config.step_us).max(1)
    }

    /// One step of `step_us` from `now_us`: sample the scene, integrate, add noise, sort.
    fn step(&mut self) {
        let h_us = self.config.step_us as f64;
        let t0 = self.now_us as f64;
        let t1_us = self.now_us + self.config.step_us as u64;
        let pos = self.sampler.position(self.trajectory.position_m(t1_us));
        let offset = self.lighting.log_offset(t1_us as f64) as f32;
        let h_s = h_us * 1e-6;
        let tau = core::f64::consts::TAU;
        let kick_decay = (-h_us / TRANSIENT_SETTLE_US).exp();
        let params = StepParams {
            t0_us: t0,
            h_us,
            beta_bias: ((1.0 / self.phys.sf_pole_hz + 1.0 / self.phys.pr_pole_hz) / (tau * h_s))
                as f32,
            beta_photo: (1.0 / (tau * h_s * PHOTO_POLE_HZ_PER_A * 1e-15)) as f32,
            kick0: self.kick,
            kick_tau_us: TRANSIENT_SETTLE_US,
            kick_decay: kick_decay as f32,
            cutoff_refresh_period: self.cutoff_refresh_period(),
            cutoff_refresh_phase: (self.now_us / self.config.step_us as u64
                % self.cutoff_refresh_period() as u64) as u32,
            cutoff_refresh_all: self.cutoff_stale,
        };
        self.cutoff_stale = false;
        self.step_events.clear();
        let mut input = SceneInput {
            sampler: &self.sampler,
            cache: &mut self.texels,
            pos,
            offset,
        };
        self.pixels.step(
            &params,
            &mut input,
            &mut self.step_events,
            &mut self.integrator,
        );
        self.kick *= kick_decay as f32;
        if self.kick.abs() < 1e-5 {
            self.kick = 0.0;
        }
        self.noise.step(
            t0,
            t1_us as f64,
            &mut self.pixels,
            self.kick,
            self.config.sensor_seed,
            &mut self.step_events,
            &mut self.noise_counts,
        );
        order::append_sorted(
            &self.step_events,
            self.now_us,
            self.config.step_us as usize,
            &mut self.sort_counts,
            &mut self.pending,
        );
        self.now_us = t1_us;
    }
}

impl EventSource for Simulator {
    fn produce(&mut self, until_us: u64, out: &mut Vec<Event>) -> bool {
        self.run_until(until_us, out);
        true
    }

    fn apply_bias(&mut self, t_us: u64, bias: BiasAddress, word: u16) {
        self.schedule_bias(t_us, bias, word);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The event stream of 0.4 s from 3 m along a 12 m route with `kernel`, a bias write at
    /// 0.2 s (new ON thresholds, a transient kick and a cutoff refresh of every pixel).
    fn stream(kernel: Isa, world: &Arc<World>) -> (Vec<Event>, SimStats) {
        let config = SimConfig {
            route_length_m: 12.0,
            start_m: 3.0,
            ..SimConfig::default()
        };
        let mut sim = Simulator::with_world(config, Arc::clone(world)).unwrap();
        sim.set_isa(kernel);
        let on_bn = BiasSet::paper_initial().word(BiasAddress::OnBn);
        sim.schedule_bias(200_000, BiasAddress::OnBn, on_bn);
        let mut out = Vec::new();
        sim.run_until(400_000, &mut out);
        (out, sim.stats())
    }

    #[test]
    fn every_kernel_gives_the_same_stream_bit_for_bit() {
        eprintln!(
            "every_kernel_gives_the_same_stream_bit_for_bit: {}",
            crate::simd::coverage_summary()
        );
        let config = SimConfig {
            route_length_m: 12.0,
            ..SimConfig::default()
        };
        let world = Simulator::build_world(&config).unwrap();
        let (portable, portable_stats) = stream(Isa::Portable, &world);
        assert!(portable.len() > 10_000, "{} events", portable.len());
        assert!(
            portable_stats.bias_writes_applied == 1,
            "{portable_stats:?}"
        );
        for kernel in [Isa::Avx2, Isa::Avx512] {
            if !kernel.is_native() {
                eprintln!("{}: not on this CPU", kernel.name());
                continue;
            }
            let (other, other_stats) = stream(kernel, &world);
            assert_eq!(other_stats, portable_stats, "{}", kernel.name());
            assert!(
                other == portable,
                "the {} stream differs from the portable one",
                kernel.name()
            );
        }
    }
}
