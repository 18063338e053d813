//! The pure simulation core: Position Based Fluids (Macklin & Müller 2013) in a box,
//! with a pumped faucet. No clock (unless one is injected for profiling), no I/O, no
//! transport: [`World::step`] is a function of the state and the inputs set before it.

pub mod boundary;
pub mod budget;
pub mod diagnostics;
pub mod fountain;
pub mod governor;
pub mod grid;
pub mod kernel;
pub mod params;
pub mod particles;
pub mod quality;
pub mod simd;
mod sleep;
mod solver;
mod vorticity;

use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::Vec3A;

pub use boundary::{Basin, WallFriction, Walls};
pub use diagnostics::{Health, StageTimes, StepDiagnostics};
pub use fountain::{Faucet, Pump};
pub use grid::Grid;
pub use kernel::Kernels;
pub use params::{InvalidParam, SceneParams};
pub use particles::Particles;
pub use quality::Quality;

/// Wall time, injected: the world's stage profiling (whose results never depend on it),
/// the node's pacing and the note publisher's (as `node::NodeClock` and
/// `music::sink::WallClock`, the same trait). Tests inject a mock.
pub trait Clock {
    /// Time since some fixed origin.
    fn now(&self) -> Duration;
    /// Waits `d` (a mock advances its time instead).
    fn sleep(&self, d: Duration) {
        std::thread::sleep(d);
    }
}

/// No profiling: every stage takes zero time.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoClock;

impl Clock for NoClock {
    fn now(&self) -> Duration {
        Duration::ZERO
    }
}

/// The process's monotonic clock.
#[derive(Clone, Copy, Debug)]
pub struct MonotonicClock(Instant);

impl Default for MonotonicClock {
    fn default() -> Self {
        Self(Instant::now())
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Duration {
        self.0.elapsed()
    }
}

/// Values derived once from the parameters.
#[derive(Clone, Copy, Debug)]
struct Derived {
    kernels: Kernels,
    /// Where particle centres may go: the basin inset by half a spacing.
    basin: Basin,
    faucet: Option<Faucet>,
    gravity: Vec3A,
    dt: f32,
    mass: f32,
    /// Which implementation of the neighbour sums runs.
    path: simd::Path,
    /// Particle volume at rest, `m/ρ0`: the weight of neighbour sums.
    volume: f32,
    /// The six planes as matter (their share of density and of the constraint gradient).
    walls: Walls,
    /// The walls' friction; `None` on frictionless walls (`basin.viscosity = 0`).
    friction: Option<WallFriction>,
    /// `Σ_j |∇_j C_i|²` of a particle inside the initial lattice, 1/m²: the scale of the
    /// constraint's denominator, so that `solver.relaxation` is a fraction of it.
    rest_grad2: f32,
}

impl Derived {
    /// The fluid's part of a density from a raw spiky sum `w = Σ_j (h − r)³` (self
    /// excluded): `m · spiky · (h³ + w)`, as the λ pass and the passes that measure the
    /// density at the final positions take it.
    #[inline(always)]
    fn fluid_density(&self, w: f32) -> f32 {
        let k = &self.kernels;
        self.mass * k.spiky_coefficient() * (k.h * k.h2 + w)
    }

    fn new(p: &SceneParams) -> Self {
        let h = p.fluid.h();
        let kernels = Kernels::new(h);
        let faucet = p.fountain.enabled.then(|| {
            let r = 0.5 * p.fountain.diameter;
            Faucet {
                center: p.faucet_center(),
                radius2: r * r,
                bottom: p.basin.min[2],
                top: p.basin.min[2] + p.fountain.height,
            }
        });
        let mass = p.fluid.particle_mass() * lattice_mass_correction(&kernels, p.fluid.spacing);
        let volume = mass / p.fluid.rest_density;
        let planes = Basin {
            min: p.basin.min.into(),
            max: p.basin.max.into(),
            restitution: p.basin.restitution,
        };
        Self {
            kernels,
            basin: planes.inset(0.5 * p.fluid.spacing),
            walls: Walls::new(&planes, h, p.fluid.spacing),
            friction: (p.basin.viscosity > 0.0).then_some(WallFriction {
                nu: p.basin.viscosity,
                spacing: p.fluid.spacing,
            }),
            rest_grad2: lattice_grad2(&kernels, p.fluid.spacing, volume),
            faucet,
            gravity: p.gravity.into(),
            dt: p.time.substep_dt(),
            mass,
            volume,
            path: simd::Path::detect(),
        }
    }
}

/// `ρ0 s³ / (m Σ W)` over a lattice: the factor that puts a particle inside a block of
/// the initial lattice exactly at rest density. Without it the lattice would not start at
/// rest density (a kernel sum over a lattice at `h = 2s` is not exactly `1/s³`: poly6
/// over-counts by about 1 %), and with the compression-only constraint nothing pulls
/// back an expansion.
fn lattice_mass_correction(k: &Kernels, spacing: f32) -> f32 {
    let sum = lattice_sum(k, spacing, |[x, y, z]| {
        let r2 = ((x * x + y * y + z * z) as f32) * spacing * spacing;
        k.spiky(r2) as f64
    });
    (1.0 / (sum * (spacing as f64).powi(3))) as f32
}

/// `Σ_j |∇_j C_i|² = Σ_j (V |∇W_spiky(x_i − x_j)|)²` for a particle inside a lattice of
/// `spacing` (its own gradient `∇_i C_i` vanishes by symmetry), 1/m². About 37 1/m² at
/// spacing 0.1 and `h = 2·spacing`; it grows as 1/spacing².
fn lattice_grad2(k: &Kernels, spacing: f32, volume: f32) -> f32 {
    lattice_sum(k, spacing, |[x, y, z]| {
        let r = Vec3A::new(x as f32, y as f32, z as f32) * spacing;
        (volume * k.spiky_grad(r).length()).powi(2) as f64
    }) as f32
}

/// `Σ term(offset)` over the lattice offsets (in spacings) within the kernel's reach of a
/// particle, itself included, in a fixed order.
fn lattice_sum(k: &Kernels, spacing: f32, term: impl Fn([i32; 3]) -> f64) -> f64 {
    let reach = (k.h / spacing).ceil() as i32;
    let mut sum = 0.0f64;
    for x in -reach..=reach {
        for y in -reach..=reach {
            for z in -reach..=reach {
                sum += term([x, y, z]);
            }
        }
    }
    sum
}

/// Buffers the solver keeps across steps so the steady state allocates nothing.
#[derive(Clone, Debug, Default)]
struct Scratch {
    /// Predicted positions `x*`.
    pred: Vec<Vec3A>,
    /// The next `x*` (Jacobi iteration), and the reorder buffer for positions.
    pred_next: Vec<Vec3A>,
    /// The next velocities, and the reorder buffer for velocities.
    vel_next: Vec<Vec3A>,
    /// Reorder buffer for ids.
    id_next: Vec<u32>,
    /// Constraint multipliers λ.
    lambda: Vec<f32>,
    /// Densities of the last evaluation, kg/m³.
    density: Vec<f32>,
    /// The walls' part of each particle's constraint gradient `∇_i C_i` (zero away from
    /// the walls), kept by the λ pass for the correction pass of the same iteration.
    wall_grad: Vec<Vec3A>,
    /// Vorticity ω.
    omega: Vec<Vec3A>,
    /// `|ω|`.
    omega_len: Vec<f32>,
    /// The XSPH velocity change, when the vorticity pass takes it.
    xsph: Vec<Vec3A>,
}

/// The simulated scene: particles in a basin, and the solver that steps them.
pub struct World {
    params: SceneParams,
    derived: Derived,
    particles: Particles,
    scratch: Scratch,
    grid: Grid,
    /// Which particles sleep; `None` where the scene lets no water sleep.
    sleep: Option<sleep::Sleep>,
    pump: Pump,
    step: u64,
    time: f64,
    clock: Arc<dyn Clock + Send + Sync>,
    last: StepDiagnostics,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("scene", &self.params.name)
            .field("particles", &self.particles.len())
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl World {
    /// Builds the scene's initial state. The parameters are validated first.
    pub fn new(params: SceneParams) -> Result<Self, InvalidParam> {
        params.validate()?;
        let derived = Derived::new(&params);
        let particles = Particles::from_blocks(&params.fluid, &derived.basin);
        let n = particles.len();
        // On the walls' planes, not the inset box, so that the lattice's cells line up
        // with the blocks (the filled volume of the initial state is exact).
        let grid = Grid::new(
            params.basin.min.into(),
            params.basin.max.into(),
            derived.kernels.h,
        );
        let pump = Pump {
            speed: params.fountain.speed,
            jitter: params.fountain.jitter,
        };
        let sleep = params.sleep.enabled.then(|| {
            sleep::Sleep::new(&params.sleep, n, params.time.dt, params.fluid.rest_density)
        });
        let mut world = Self {
            params,
            derived,
            particles,
            scratch: Scratch::default(),
            grid,
            sleep,
            pump,
            step: 0,
            time: 0.0,
            clock: Arc::new(NoClock),
            last: StepDiagnostics::default(),
        };
        world.scratch.resize(n);
        world.measure_initial_density();
        Ok(world)
    }

    /// Profiles the stages with `clock` (default: none, all stage times zero).
    pub fn with_clock(mut self, clock: Arc<dyn Clock + Send + Sync>) -> Self {
        self.clock = clock;
        self
    }

    /// Returns to the initial state (same parameters, same seed; the pump setting too).
    pub fn reset(&mut self) {
        let clock = self.clock.clone();
        *self = World::new(self.params.clone())
            .expect("parameters were validated")
            .with_clock(clock);
    }

    /// Which implementation of the neighbour sums this world runs (detected from the CPU).
    pub fn simd_path(&self) -> simd::Path {
        self.derived.path
    }

    /// Chooses the implementation of the neighbour sums (for tests and benchmarks). A
    /// `Path::Avx512` exists only where [`simd::Path::detect`] found the CPU to have it.
    pub fn with_simd_path(mut self, path: simd::Path) -> Self {
        self.derived.path = path;
        self
    }

    /// The scene's parameters.
    pub fn params(&self) -> &SceneParams {
        &self.params
    }

    /// The particles, in the solver's current (cell) order.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Whether the scene has no particles.
    pub fn is_empty(&self) -> bool {
        self.particles.len() == 0
    }

    /// Bytes the world's particle, scratch and grid buffers hold (their capacities): what
    /// the solver keeps per particle, without the allocator's or the process's overhead.
    pub fn buffer_bytes(&self) -> usize {
        let p = &self.particles;
        let s = &self.scratch;
        let v3 = |v: &Vec<Vec3A>| v.capacity() * std::mem::size_of::<Vec3A>();
        let f = |v: &Vec<f32>| v.capacity() * 4;
        let u = |v: &Vec<u32>| v.capacity() * 4;
        [
            &p.pos,
            &p.vel,
            &s.pred,
            &s.pred_next,
            &s.vel_next,
            &s.wall_grad,
            &s.omega,
            &s.xsph,
        ]
        .into_iter()
        .map(v3)
        .sum::<usize>()
            + [&s.lambda, &s.density, &s.omega_len]
                .into_iter()
                .map(f)
                .sum::<usize>()
            + u(&p.id)
            + u(&s.id_next)
            + self.grid.buffer_bytes()
            + self.sleep.as_ref().map_or(0, sleep::Sleep::buffer_bytes)
    }

    /// Steps taken so far.
    pub fn steps_taken(&self) -> u64 {
        self.step
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Diagnostics of the last step (before the first step: the initial densities).
    pub fn diagnostics(&self) -> &StepDiagnostics {
        &self.last
    }

    /// The pump setting the next step will use.
    pub fn pump(&self) -> Pump {
        self.pump
    }

    /// Sets the pump for the following steps. A setting outside `0..=200 m/s` (or not a
    /// number) is refused and the state is unchanged.
    pub fn set_pump(&mut self, pump: Pump) -> Result<(), InvalidParam> {
        params::check_pump(pump.speed, pump.jitter)?;
        if pump != self.pump {
            // What the faucet's water feels changes: its island, if asleep, wakes.
            self.wake_faucet();
        }
        self.pump = pump;
        Ok(())
    }

    /// Sets the constraint iterations per substep (the cap, with a target error).
    pub fn set_iterations(&mut self, iterations: u32) -> Result<(), InvalidParam> {
        self.params.solver.iterations = params::check_iterations(iterations)?;
        Ok(())
    }

    /// Sets the substeps a step starts from (`time.substeps`; the CFL limit may still
    /// take more); refused (and nothing changed) where the scene would not take the
    /// count: `1..=1000`, a substep of at least 1 µs, XSPH's pull over the substep
    /// within the neighbours' mean.
    pub fn set_substeps(&mut self, substeps: u32) -> Result<(), InvalidParam> {
        self.amend(|p| p.time.substeps = substeps)
    }

    /// Sets the mean compression, %, at which a substep's solve stops
    /// (`solver.target_error`; `None`: every iteration runs); refused (and nothing
    /// changed) outside `0 < target ≤ 100`.
    pub fn set_target_error(&mut self, target: Option<f32>) -> Result<(), InvalidParam> {
        self.amend(|p| p.solver.target_error = target)
    }

    /// Sets the over-relaxation of a substep's second, fourth, … Jacobi step
    /// (`solver.over_relaxation`); refused (and nothing changed) outside `1..=1.5`.
    pub fn set_over_relaxation(&mut self, omega: f32) -> Result<(), InvalidParam> {
        self.amend(|p| p.solver.over_relaxation = omega)
    }

    /// Sets how often vorticity confinement and XSPH act; refused (and nothing changed)
    /// where XSPH's pull over the time it would cover passes the neighbours' mean.
    pub fn set_effects(&mut self, rate: params::EffectRate) -> Result<(), InvalidParam> {
        self.amend(|p| p.time.effects = rate)
    }

    /// Applies `change` to the parameters if the result validates; otherwise refuses it
    /// and changes nothing.
    fn amend(&mut self, change: impl FnOnce(&mut SceneParams)) -> Result<(), InvalidParam> {
        let mut p = self.params.clone();
        change(&mut p);
        p.validate()?;
        self.params = p;
        Ok(())
    }

    /// The neighbours of the particle at (cell-order) index `i`, as the last substep that
    /// ran listed them (none for a particle that was asleep then: it is not solved; a
    /// world whose water all sleeps runs no substep).
    pub fn neighbours(&self, i: usize) -> &[u32] {
        self.grid.neighbours(i)
    }

    /// Positions in particle-id order.
    pub fn positions_by_id(&self) -> Vec<Vec3A> {
        let mut out = vec![Vec3A::ZERO; self.len()];
        for (p, &id) in self.particles.pos.iter().zip(&self.particles.id) {
            out[id as usize] = *p;
        }
        out
    }

    /// Whether the particle at (cell-order) index `i` is asleep (docs/SOLVER.md,
    /// "Sleeping water"); never where the scene lets no water sleep.
    pub fn is_asleep(&self, i: usize) -> bool {
        sleep::asleep(self.asleep_view(), i)
    }

    /// Particles asleep now (after the last step, or the pump change since).
    pub fn asleep(&self) -> u32 {
        self.sleep.as_ref().map_or(0, sleep::Sleep::count)
    }

    /// The densities of the last measurement (kg/m³), in the solver's (cell) order, as
    /// [`World::particles`].
    pub fn densities(&self) -> &[f32] {
        &self.scratch.density
    }
}

impl Scratch {
    fn resize(&mut self, n: usize) {
        self.pred.resize(n, Vec3A::ZERO);
        self.pred_next.resize(n, Vec3A::ZERO);
        self.vel_next.resize(n, Vec3A::ZERO);
        self.id_next.resize(n, 0);
        self.lambda.resize(n, 0.0);
        self.density.resize(n, 0.0);
        self.wall_grad.resize(n, Vec3A::ZERO);
        self.omega.resize(n, Vec3A::ZERO);
        self.omega_len.resize(n, 0.0);
        self.xsph.resize(n, Vec3A::ZERO);
    }
}
