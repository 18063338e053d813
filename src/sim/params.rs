//! Scene parameters: one struct per concern, each with documented defaults.
//!
//! Every struct derives `Deserialize` with `deny_unknown_fields`, so a scene file
//! (see `config/`) maps onto them one table per struct. [`SceneParams::validate`]
//! checks every value against its allowed range and names the offending key.

use serde::{Deserialize, Serialize};

/// A value outside the range the solver supports.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("`{key}` = {value} is out of range: allowed {allowed}")]
pub struct InvalidParam {
    /// Dotted key as written in the scene file, e.g. `solver.iterations`.
    pub key: String,
    /// The value that was given, printed.
    pub value: String,
    /// The allowed range, in words.
    pub allowed: String,
}

/// The whole scene: what a scene file describes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneParams {
    /// Human-readable scene name (default: `"unnamed"`).
    pub name: String,
    /// Seed of every random choice the scene makes, i.e. the pump's jitter (default: `1`).
    pub seed: u64,
    /// Gravity, m/s², z up (default: `[0, 0, -9.81]`).
    pub gravity: [f32; 3],
    /// Time stepping.
    pub time: TimeParams,
    /// The box of six planes that holds the water.
    pub basin: BasinParams,
    /// The fluid and where it starts.
    pub fluid: FluidParams,
    /// The density constraint solver.
    pub solver: SolverParams,
    /// Tensile-instability correction `s_corr`.
    pub tensile: TensileParams,
    /// Vorticity confinement.
    pub vorticity: VorticityParams,
    /// XSPH viscosity.
    pub viscosity: ViscosityParams,
    /// The faucet at the centre of the basin floor.
    pub fountain: FountainParams,
    /// Water at rest stops being solved.
    pub sleep: SleepParams,
}

impl Default for SceneParams {
    fn default() -> Self {
        Self {
            name: "unnamed".into(),
            seed: 1,
            gravity: [0.0, 0.0, -9.81],
            time: TimeParams::default(),
            basin: BasinParams::default(),
            fluid: FluidParams::default(),
            solver: SolverParams::default(),
            tensile: TensileParams::default(),
            vorticity: VorticityParams::default(),
            viscosity: ViscosityParams::default(),
            fountain: FountainParams::default(),
            sleep: SleepParams::default(),
        }
    }
}

/// Time stepping: a step advances the scene by `dt`, in `substeps` equal solver substeps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeParams {
    /// Simulated seconds per step, i.e. per published frame (default: `1/60`).
    pub dt: f32,
    /// Solver substeps per step (default: `4`). PBF at this resolution needs a substep of
    /// about 5 ms or less; `1/60 s` in one substep blows up. With `max_cfl` on, this is
    /// the least a step runs.
    pub substeps: u32,
    /// Largest distance a particle may travel in one substep, in kernel radii `h`
    /// (a CFL number), `0` or `0.05..=2` (default: [`DEFAULT_MAX_CFL`] = `0.5`). Before
    /// each step the solver takes `max(substeps, ⌈v·dt / (max_cfl·h)⌉)` substeps, where
    /// `v` is the fastest particle, the pump's top speed and what gravity adds in `dt`.
    /// The shipped scenes stay below it (the 15 m/s jet at 1/240 s moves 0.31 h), so it
    /// only acts when a scene outruns its time step. `0` turns it off (fixed substeps).
    pub max_cfl: f32,
    /// Most substeps the CFL limit may ask for, `1..=1000`, never fewer than `substeps`
    /// (default: [`DEFAULT_MAX_SUBSTEPS`] = `64`). Beyond it the step runs `max_substeps` and
    /// clamps every velocity to the speed they can hold, `max_cfl·h·max_substeps/dt`,
    /// and says so in the diagnostics (`clamped`, `speed_limit`).
    pub max_substeps: u32,
    /// How often vorticity confinement and XSPH act (default: [`EffectRate::Substep`]).
    pub effects: EffectRate,
}

/// How often the velocity effects (vorticity confinement, XSPH) act.
///
/// Both are rates per second: confinement is a force, and XSPH's `c` is scaled by the
/// time it covers ([`XSPH_REFERENCE_DT`]). So they can act once per step, over the whole
/// step, as well as once per substep over each: the same in the limit of small steps,
/// and their pass then costs a quarter at four substeps (docs/SOLVER.md, "Effects once
/// a step").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EffectRate {
    /// After every substep's solve, over the substep (Macklin & Müller's Algorithm 1).
    #[default]
    Substep,
    /// After the last substep's solve, over the whole step.
    Step,
}

/// Default CFL number of [`TimeParams::max_cfl`].
pub const DEFAULT_MAX_CFL: f32 = 0.5;
/// Default cap of [`TimeParams::max_substeps`].
pub const DEFAULT_MAX_SUBSTEPS: u32 = 64;

impl Default for TimeParams {
    fn default() -> Self {
        Self {
            dt: 1.0 / 60.0,
            substeps: 4,
            max_cfl: DEFAULT_MAX_CFL,
            max_substeps: DEFAULT_MAX_SUBSTEPS,
            effects: EffectRate::Substep,
        }
    }
}

impl TimeParams {
    /// The most substeps a step may take: `max(max_substeps, substeps)`.
    pub fn substep_cap(&self) -> u32 {
        self.max_substeps.max(self.substeps)
    }

    /// Length of one substep at the configured `substeps`, seconds.
    pub fn substep_dt(&self) -> f32 {
        self.dt / self.substeps as f32
    }
}

/// The box of six axis-aligned planes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BasinParams {
    /// Lower corner, m (default: `[0, 0, 0]`).
    pub min: [f32; 3],
    /// Upper corner, m (default: the paper's basin, `[9.45, 5.85, 12]`).
    pub max: [f32; 3],
    /// Fraction of the normal speed kept when a particle hits a wall, `0..=1`
    /// (default: `0.3`).
    pub restitution: f32,
    /// Kinematic viscosity of the water for the walls' friction, m²/s, `0..=1`
    /// (default: `0`, frictionless walls, which cost nothing). Real water is `1e-6`; a
    /// scene scaled up from an experiment keeps the experiment's Reynolds number with
    /// `1e-6 · (scale)^1.5` (docs/PHYSICS.md, "Wall friction").
    pub viscosity: f32,
}

impl Default for BasinParams {
    fn default() -> Self {
        Self {
            min: [0.0; 3],
            max: [9.45, 5.85, 12.0],
            restitution: 0.3,
            viscosity: 0.0,
        }
    }
}

/// The fluid: its discretisation, and the blocks of water it starts as.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FluidParams {
    /// Initial distance between particles, m (default: `0.1`, so a unit cube holds 1000).
    pub spacing: f32,
    /// Rest density ρ0, kg/m³ (default: `1000`). A particle's mass is `ρ0 · spacing³`.
    pub rest_density: f32,
    /// Kernel radius `h` in multiples of `spacing` (default: `2`, about 30 neighbours).
    pub kernel_radius: f32,
    /// Axis-aligned blocks filled with particles on a lattice of `spacing` (default: none).
    pub blocks: Vec<Block>,
}

impl Default for FluidParams {
    fn default() -> Self {
        Self {
            spacing: 0.1,
            rest_density: 1000.0,
            kernel_radius: 2.0,
            blocks: Vec::new(),
        }
    }
}

impl FluidParams {
    /// Kernel radius `h`, m.
    pub fn h(&self) -> f32 {
        self.kernel_radius * self.spacing
    }

    /// Mass of one particle, kg.
    pub fn particle_mass(&self) -> f32 {
        self.rest_density * self.spacing.powi(3)
    }
}

/// A block of water: the lattice points `min + (i + ½)·spacing` inside `[min, max]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Block {
    /// Lower corner, m.
    pub min: [f32; 3],
    /// Upper corner, m.
    pub max: [f32; 3],
}

/// The largest [`SolverParams::over_relaxation`]: 1.5. A solve that ends on its first
/// pair of steps (½, ω), as a solve stopped at its target after two corrections or capped
/// at two iterations does, scales a mode's error by `p = (1 − μ/2)(1 − ωμ)` (`μ` in
/// `[0, 2]`, the mode's eigenvalue of the diagonally scaled system). The correction's
/// displacement leaves as velocity, and the next substep predicts with it, so from one
/// substep to the next `e' = p (2e − e_prev)`, whose roots `p ± √(p² − p)` stay within
/// the unit circle only for `p ≥ −1/3`. The pair's most negative `p` is
/// `1 − (ω + ½)²/(2ω)`, `−1/3` at ω = 1.5: above it a mode grows each substep until
/// the compression-only constraint stops it, and a still pool churns (at ω = 1.65, 0.18 J
/// in a 180-particle pool after 15 s, where plain steps leave 0.003 J: docs/SOLVER.md,
/// "Over-relaxed steps").
pub const MAX_OVER_RELAXATION: f32 = 1.5;

/// The fewest iterations (the cap, [`SolverParams::iterations`]) at which a solve takes
/// over-relaxed steps: 3. A cap of 2 takes plain steps, `(½, 1)`, whatever
/// [`SolverParams::over_relaxation`] says. The bound above holds where the water is near
/// rest density, as it is where the target stops a solve. A solve that the *cap* stops
/// after its first pair leaves deep water compressed, and there the pair's overshoot grew:
/// a 4 m resting column at 2 substeps blew up to 28 kJ by 8 s at ω = 1.45, a 2 m one
/// churned at 30–100 J from 8 s on, and even ω = 1.2 kept the 4 m one stirred at 9 J,
/// where plain steps bring both to rest. From a cap of 3 on, the over-relaxed steps left
/// every column measured as quiet as plain steps or quieter (docs/SOLVER.md, "A cap of 2
/// takes plain steps").
pub const OVER_RELAXED_CAP: u32 = 3;

/// The iterative density constraint solver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverParams {
    /// Constraint iterations per substep (default: `4`); `2-3` for speed, `8+` for
    /// stiff water. With `target_error` set, this is the cap instead.
    pub iterations: u32,
    /// Stop iterating once the mean density error is at most this, % (default: none,
    /// always run `iterations`). At least one iteration always runs.
    pub target_error: Option<f32>,
    /// Relaxation ε of the constraint denominator, as a fraction of `Σ_k |∇_k C_i|²` of a
    /// particle at rest inside the initial lattice (≈ 37 1/m² at spacing 0.1), `1e-4..=10`
    /// (default: [`DEFAULT_RELAXATION`]). Each iteration applies `1/(1 + ε)` of a Newton
    /// step to a particle inside the water, at every spacing: larger is softer per
    /// iteration, never a different answer once the solve has converged
    /// (docs/PHYSICS.md). Before this was a fraction it was in 1/m² (`100`); such a
    /// value is now out of range.
    pub relaxation: f32,
    /// The over-relaxation ω of a substep's second, fourth, … Jacobi step,
    /// `1..=`[`MAX_OVER_RELAXATION`] (default: `1`, a plain Jacobi step after the first
    /// one's half step). Above 1 the steps alternate a half step and an ω step, a pair
    /// that damps both the stiffest mode and the smooth ones a shallow pool's weight lies
    /// in faster than a half and a full step: the default fountain meets its `target_error` at 2 substeps in 2
    /// corrections where plain steps run to the cap of 4 (docs/SOLVER.md, "Over-relaxed
    /// steps"). It does not change what a converged solve reaches, but a solve stopped
    /// early keeps the ω step's overshoot, so `1` is the default. A cap of 2 takes plain
    /// steps whatever this says ([`OVER_RELAXED_CAP`]).
    pub over_relaxation: f32,
}

/// Default [`SolverParams::relaxation`]: a 91 % Newton step inside the water.
pub const DEFAULT_RELAXATION: f32 = 0.1;

/// The substep at which `s_corr`'s `k` has the paper's meaning, s (`1/240`: a 1/60 s
/// frame in 4 substeps); see [`TensileParams`].
pub const S_CORR_REFERENCE_DT: f32 = 1.0 / 240.0;
/// The substep at which XSPH's `c` has the paper's meaning, s (`1/240`, as
/// [`S_CORR_REFERENCE_DT`]); see [`ViscosityParams::c`].
pub const XSPH_REFERENCE_DT: f32 = S_CORR_REFERENCE_DT;
/// The kernel radius at which `s_corr`'s `k` has the paper's meaning, m (`0.2`: spacing
/// 0.1 at `h = 2·spacing`); see [`TensileParams`].
pub const S_CORR_REFERENCE_H: f32 = 0.2;

impl SolverParams {
    /// Every iteration run, each a plain step: no `target_error`, no `over_relaxation`
    /// (the savings a solve has; what [`SceneParams::full_solve`] and the quality
    /// presets run).
    pub fn run_every_iteration_plain(&mut self) {
        self.target_error = None;
        self.over_relaxation = 1.0;
    }
}

impl Default for SolverParams {
    fn default() -> Self {
        Self {
            iterations: 4,
            target_error: None,
            relaxation: DEFAULT_RELAXATION,
            over_relaxation: 1.0,
        }
    }
}

/// Artificial pressure against tensile instability (Monaghan 2000; Macklin & Müller 2013
/// eq. 13): `s_corr = −k (W(r)/W(Δq))ⁿ`, added to `λ_i + λ_j` in the first constraint
/// iteration of each substep. Its displacement is scaled by `(dt/dt_ref)² (h/h_ref)²`
/// ([`S_CORR_REFERENCE_DT`], [`S_CORR_REFERENCE_H`]) so that it is a bounded artificial
/// pressure, not a push that grows with the iterations, the substeps or the resolution:
/// at the reference substep and kernel radius it is exactly the paper's term. With the
/// compression-only constraint nothing else keeps two or three spray particles from
/// merging into one point (their density is below ρ0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TensileParams {
    /// Apply `s_corr` (default: `true`).
    pub enabled: bool,
    /// Strength `k` (default: `0.001`; `0.1` blows up at this resolution).
    pub k: f32,
    /// Exponent `n` (default: `4`).
    pub n: u32,
    /// `|Δq|` as a fraction of `h` (default: `0.2`).
    pub delta_q: f32,
}

impl Default for TensileParams {
    fn default() -> Self {
        Self {
            enabled: true,
            k: 0.001,
            n: 4,
            delta_q: 0.2,
        }
    }
}

/// Vorticity confinement (Fedkiw et al. 2001), which returns the energy PBF damps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VorticityParams {
    /// Apply vorticity confinement (default: `true`).
    pub enabled: bool,
    /// Strength ε_vort, in the paper's units, `0..=1` (default: `0.002`).
    pub epsilon: f32,
}

impl Default for VorticityParams {
    fn default() -> Self {
        Self {
            enabled: true,
            epsilon: 0.002,
        }
    }
}

/// XSPH viscosity (Schechter & Bridson 2012): `v_i += c Σ_j (v_j − v_i) W_ij m/ρ0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViscosityParams {
    /// Apply XSPH viscosity (default: `true`).
    pub enabled: bool,
    /// Coefficient `c`, dimensionless, `0..=1` (default: `0.001`): the share of the
    /// difference from the neighbours' mean velocity that one substep of
    /// [`XSPH_REFERENCE_DT`] removes. A substep of `dt` removes `c · dt / XSPH_REFERENCE_DT`
    /// of it, so the damping per second does not depend on the substep.
    pub c: f32,
}

impl Default for ViscosityParams {
    fn default() -> Self {
        Self {
            enabled: true,
            c: 0.001,
        }
    }
}

/// The faucet: a vertical cylinder standing on the basin floor. A particle inside it
/// gets the pump speed upward, plus a random variation: `speed + jitter · rand()`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FountainParams {
    /// Run the pump (default: `false`).
    pub enabled: bool,
    /// Centre of the faucet on the floor, `[x, y]` in m (default: the floor's centre).
    pub center: Option<[f32; 2]>,
    /// Diameter of the faucet, m (default: `0.15`, the paper's).
    pub diameter: f32,
    /// Height of the faucet region above the floor, m (default: `0.3`).
    pub height: f32,
    /// Base exit speed, m/s, `0..=200` (default: `10`).
    pub speed: f32,
    /// Amplitude of the uniform random variation added to `speed`, m/s (default: `5`).
    pub jitter: f32,
}

impl Default for FountainParams {
    fn default() -> Self {
        Self {
            enabled: false,
            center: None,
            diameter: 0.15,
            height: 0.3,
            speed: 10.0,
            jitter: 5.0,
        }
    }
}

/// Sleeping water (docs/SOLVER.md, "Sleeping water"): a body of water (particles joined
/// through their neighbour lists) whose every particle has been calm (slower than
/// `speed`, compressed by at most `error`) for `after` seconds sleeps as a whole: it is
/// no longer predicted, listed or solved, and its positions and densities are held, at
/// rest. It wakes as a whole when an awake particle comes within the kernel's reach of
/// it, or when the pump changes while it holds water in the faucet. Until a body
/// sleeps, a scene runs exactly as with sleeping off.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SleepParams {
    /// Let water at rest sleep (default: `false`).
    pub enabled: bool,
    /// Speed below which a particle is calm, m/s, `0 < speed ≤ 1` (default: `0.02`).
    pub speed: f32,
    /// Compression above which a particle is not calm, %, `0 < error ≤ 100` (default: `1`).
    pub error: f32,
    /// How long a particle stays calm before it sleeps, s, `0 < after ≤ 600` (default:
    /// `0.5`); rounded up to whole steps.
    pub after: f32,
}

impl Default for SleepParams {
    fn default() -> Self {
        Self {
            enabled: false,
            speed: 0.02,
            error: 1.0,
            after: 0.5,
        }
    }
}

impl SleepParams {
    /// Steps of `dt` a particle stays calm before it sleeps (at least one).
    pub fn steps(&self, dt: f32) -> u32 {
        ((self.after / dt).ceil() as u32).max(1)
    }
}

/// Largest grid the neighbour search may allocate, in cells.
pub const MAX_GRID_CELLS: u64 = 1 << 26;
/// Most constraint iterations a substep may run.
pub const MAX_ITERATIONS: u32 = 1000;
/// Largest pump speed a scene or a command may ask for, m/s.
pub const MAX_PUMP_SPEED: f32 = 200.0;

/// Checks one value against a range and says which key broke it.
fn check<T: PartialOrd + std::fmt::Display>(
    key: &str,
    value: T,
    ok: bool,
    allowed: &str,
) -> Result<T, InvalidParam> {
    if ok {
        Ok(value)
    } else {
        Err(InvalidParam {
            key: key.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        })
    }
}

fn finite_vec(key: &str, v: [f32; 3]) -> Result<(), InvalidParam> {
    let ok = v.iter().all(|c| c.is_finite());
    check(key, format!("{v:?}"), ok, "finite numbers").map(|_| ())
}

impl SceneParams {
    /// Checks every value against the range the solver supports.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        finite_vec("gravity", self.gravity)?;
        let g = self.gravity;
        check(
            "gravity",
            format!("{g:?}"),
            g.iter().all(|c| c.abs() <= 1000.0),
            "|g| ≤ 1000 m/s² per axis",
        )?;

        let t = &self.time;
        check(
            "time.dt",
            t.dt,
            t.dt.is_finite() && t.dt > 0.0 && t.dt <= 0.1,
            "0 < dt ≤ 0.1 s",
        )?;
        check(
            "time.substeps",
            t.substeps,
            (1..=1000).contains(&t.substeps),
            "1..=1000",
        )?;
        check(
            "time.dt",
            t.substep_dt(),
            t.substep_dt() >= 1e-6,
            "dt/substeps ≥ 1e-6 s",
        )?;
        check(
            "time.max_cfl",
            t.max_cfl,
            t.max_cfl == 0.0 || (0.05..=2.0).contains(&t.max_cfl),
            "0 (off) or 0.05..=2 kernel radii per substep",
        )?;
        check(
            "time.max_substeps",
            t.max_substeps,
            (1..=1000).contains(&t.max_substeps),
            "1..=1000",
        )?;

        let b = &self.basin;
        finite_vec("basin.min", b.min)?;
        finite_vec("basin.max", b.max)?;
        let ordered = (0..3).all(|a| b.max[a] > b.min[a]);
        check(
            "basin.max",
            format!("{:?}", b.max),
            ordered,
            "greater than basin.min on every axis",
        )?;
        let r = b.restitution;
        check("basin.restitution", r, (0.0..=1.0).contains(&r), "0..=1")?;
        let nu = b.viscosity;
        check(
            "basin.viscosity",
            nu,
            (0.0..=1.0).contains(&nu),
            "0..=1 m²/s",
        )?;

        let f = &self.fluid;
        check(
            "fluid.spacing",
            f.spacing,
            f.spacing.is_finite() && f.spacing >= 1e-3 && f.spacing <= 10.0,
            "0.001..=10 m",
        )?;
        let rho = f.rest_density;
        check(
            "fluid.rest_density",
            rho,
            rho.is_finite() && (1.0..=1e5).contains(&rho),
            "1..=100000 kg/m³",
        )?;
        let kr = f.kernel_radius;
        check(
            "fluid.kernel_radius",
            kr,
            kr.is_finite() && (1.0..=4.0).contains(&kr),
            "1..=4 (multiples of spacing)",
        )?;
        for (i, blk) in f.blocks.iter().enumerate() {
            finite_vec(&format!("fluid.blocks[{i}].min"), blk.min)?;
            finite_vec(&format!("fluid.blocks[{i}].max"), blk.max)?;
            let ok = (0..3).all(|a| blk.max[a] >= blk.min[a]);
            check(
                &format!("fluid.blocks[{i}].max"),
                format!("{:?}", blk.max),
                ok,
                "at least fluid.blocks.min on every axis",
            )?;
        }
        let cells: u64 = (0..3)
            .map(|a| (((b.max[a] - b.min[a]) / f.h()).ceil() as u64).max(1))
            .product();
        check(
            "fluid.spacing",
            f.spacing,
            cells <= MAX_GRID_CELLS,
            &format!("a grid of at most {MAX_GRID_CELLS} cells of size h over the basin"),
        )?;

        let s = &self.solver;
        check_iterations(s.iterations).map_err(|mut e| {
            e.key = "solver.iterations".into();
            e
        })?;
        if let Some(e) = s.target_error {
            check(
                "solver.target_error",
                e,
                e.is_finite() && e > 0.0 && e <= 100.0,
                "0 < target_error ≤ 100 %",
            )?;
        }
        let eps = s.relaxation;
        check(
            "solver.relaxation",
            eps,
            (1e-4..=10.0).contains(&eps),
            "1e-4..=10, a fraction of the rest lattice's Σ|∇C|² (values in 1/m², such as the old default 100, are no longer accepted)",
        )?;
        check(
            "solver.over_relaxation",
            s.over_relaxation,
            (1.0..=MAX_OVER_RELAXATION).contains(&s.over_relaxation),
            "1..=1.5 (1: plain Jacobi steps; above 1.5 a solve that ends on its first ω step grows a mode from substep to substep)",
        )?;

        let te = &self.tensile;
        check(
            "tensile.k",
            te.k,
            te.k.is_finite() && (0.0..=0.1).contains(&te.k),
            "0..=0.1",
        )?;
        check("tensile.n", te.n, (1..=8).contains(&te.n), "1..=8")?;
        check(
            "tensile.delta_q",
            te.delta_q,
            te.delta_q.is_finite() && te.delta_q > 0.0 && te.delta_q < 1.0,
            "0 < delta_q < 1 (fraction of h)",
        )?;

        let v = &self.vorticity;
        check(
            "vorticity.epsilon",
            v.epsilon,
            v.epsilon.is_finite() && (0.0..=1.0).contains(&v.epsilon),
            "0..=1",
        )?;
        let vi = &self.viscosity;
        check(
            "viscosity.c",
            vi.c,
            vi.c.is_finite() && (0.0..=1.0).contains(&vi.c),
            "0..=1",
        )?;
        // `c` is per 1/240 s; over a longer time it pulls harder, and beyond a whole
        // pull towards the neighbours' mean it overshoots it.
        let effect_dt = match t.effects {
            EffectRate::Substep => t.substep_dt(),
            EffectRate::Step => t.dt,
        };
        if vi.enabled {
            check(
                "viscosity.c",
                vi.c,
                vi.c * effect_dt / XSPH_REFERENCE_DT <= 1.0,
                "c·(the time XSPH covers, a substep or with time.effects = \"step\" the step)/(1/240 s) ≤ 1",
            )?;
        }

        let p = &self.fountain;
        if let Some(c) = p.center {
            let ok = c.iter().all(|v| v.is_finite());
            check("fountain.center", format!("{c:?}"), ok, "finite numbers")?;
        }
        check(
            "fountain.diameter",
            p.diameter,
            p.diameter.is_finite() && p.diameter > 0.0,
            "greater than 0 m",
        )?;
        check(
            "fountain.height",
            p.height,
            p.height.is_finite() && p.height > 0.0,
            "greater than 0 m",
        )?;
        check_pump(p.speed, p.jitter).map_err(|mut e| {
            e.key = format!("fountain.{}", e.key);
            e
        })?;

        let sl = &self.sleep;
        check(
            "sleep.speed",
            sl.speed,
            sl.speed > 0.0 && sl.speed <= 1.0,
            "0 < speed ≤ 1 m/s",
        )?;
        check(
            "sleep.error",
            sl.error,
            sl.error > 0.0 && sl.error <= 100.0,
            "0 < error ≤ 100 %",
        )?;
        check(
            "sleep.after",
            sl.after,
            sl.after > 0.0 && sl.after <= 600.0,
            "0 < after ≤ 600 s",
        )?;
        super::budget::check(self).map_err(|e| InvalidParam {
            key: "fluid.blocks".into(),
            value: format!("{} blocks", self.fluid.blocks.len()),
            allowed: format!("a scene within the particle budget; this one makes {e}"),
        })?;
        Ok(())
    }

    /// The same scene with every saving off: the effects every substep, every
    /// constraint iteration run (no `target_error`) as plain Jacobi steps (no
    /// `over_relaxation`), no water asleep. What `bench realtime` measures the
    /// savings' accuracy against.
    pub fn full_solve(&self) -> Self {
        let mut s = self.clone();
        s.time.effects = EffectRate::Substep;
        s.solver.run_every_iteration_plain();
        s.sleep.enabled = false;
        s
    }

    /// Centre of the faucet on the floor, `[x, y]`.
    pub fn faucet_center(&self) -> [f32; 2] {
        self.fountain.center.unwrap_or([
            0.5 * (self.basin.min[0] + self.basin.max[0]),
            0.5 * (self.basin.min[1] + self.basin.max[1]),
        ])
    }
}

/// Validates a constraint iteration count.
pub fn check_iterations(iterations: u32) -> Result<u32, InvalidParam> {
    check(
        "iterations",
        iterations,
        (1..=MAX_ITERATIONS).contains(&iterations),
        &format!("1..={MAX_ITERATIONS}"),
    )
}

/// Validates a pump setting: the one check that scene files, ROS 2 and shared-memory
/// commands all go through.
pub fn check_pump(speed: f32, jitter: f32) -> Result<(), InvalidParam> {
    let range = format!("0..={MAX_PUMP_SPEED} m/s");
    check(
        "speed",
        speed,
        speed.is_finite() && (0.0..=MAX_PUMP_SPEED).contains(&speed),
        &range,
    )?;
    check(
        "jitter",
        jitter,
        jitter.is_finite() && (0.0..=MAX_PUMP_SPEED).contains(&jitter),
        &range,
    )?;
    check(
        "speed",
        speed + jitter,
        speed + jitter <= MAX_PUMP_SPEED,
        &format!("speed + jitter ≤ {MAX_PUMP_SPEED} m/s"),
    )?;
    Ok(())
}
