//! What the solver reports after every step.

use std::time::Duration;

/// Wall time of each stage of a step, summed over its substeps. All zero unless the
/// world was given a [`Clock`](super::Clock).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Prediction, pump and box collision.
    pub predict: Duration,
    /// Cell sort, reordering and neighbour lists.
    pub neighbours: Duration,
    /// The density constraint iterations.
    pub solve: Duration,
    /// Velocity update and wall bounce.
    pub velocity: Duration,
    /// Vorticity confinement; with viscosity on too, XSPH and the density measurement
    /// as well (one pass takes the sums of both effects).
    pub vorticity: Duration,
    /// XSPH viscosity (and the density measurement fused with it), when vorticity is off.
    pub viscosity: Duration,
    /// Density measurement when viscosity is off, commit and statistics.
    pub commit: Duration,
}

impl std::ops::AddAssign<&StageTimes> for StageTimes {
    fn add_assign(&mut self, o: &StageTimes) {
        self.predict += o.predict;
        self.neighbours += o.neighbours;
        self.solve += o.solve;
        self.velocity += o.velocity;
        self.vorticity += o.vorticity;
        self.viscosity += o.viscosity;
        self.commit += o.commit;
    }
}

impl StageTimes {
    /// Names and values, in stage order.
    pub fn named(&self) -> [(&'static str, Duration); 7] {
        [
            ("predict", self.predict),
            ("neighbours", self.neighbours),
            ("solve", self.solve),
            ("velocity", self.velocity),
            ("vorticity", self.vorticity),
            ("viscosity", self.viscosity),
            ("commit", self.commit),
        ]
    }

    /// Sum of all stages.
    pub fn total(&self) -> Duration {
        self.named().iter().map(|(_, d)| *d).sum()
    }
}

/// The solver's health after one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepDiagnostics {
    /// Index of the step just taken (0 is the first).
    pub step: u64,
    /// Simulated time after the step, s.
    pub time: f64,
    /// Particles in the scene.
    pub particles: u32,
    /// Rest density ρ0, kg/m³.
    pub rest_density: f32,
    /// Mean density at the end of the step, kg/m³.
    pub mean_density: f32,
    /// Largest density at the end of the step, kg/m³.
    pub max_density: f32,
    /// Mean compression error, `mean(max(ρ/ρ0 − 1, 0))`, %.
    pub mean_error: f32,
    /// Largest compression error, %.
    pub max_error: f32,
    /// Constraint iterations per substep (the largest over the step's substeps).
    pub iterations: u32,
    /// Largest particle speed, m/s.
    pub max_speed: f32,
    /// Kinetic energy, J.
    pub kinetic_energy: f64,
    /// Base pump speed applied in this step, m/s (0 when the pump is off).
    pub pump_speed: f32,
    /// Neighbour pairs in the last substep (each pair counted from both ends).
    pub neighbour_pairs: u64,
    /// Solver substeps the step took: `time.substeps`, or more when the CFL limit
    /// `time.max_cfl` asked for them (0 before the first step, and in a step of a world
    /// whose water all sleeps: docs/SOLVER.md, "Sleeping water").
    pub substeps: u32,
    /// Particle velocities clamped to [`speed_limit`](Self::speed_limit) during the step,
    /// summed over its substeps: nonzero only when even `time.max_substeps` could not
    /// hold the fastest particle within the CFL limit.
    pub clamped: u32,
    /// Particles whose displacement in a substep was cut to one kernel radius, summed
    /// over the substeps (the CFL limit's guard against an explosive start).
    pub limited: u32,
    /// The speed velocities were clamped to in this step, m/s (0: no clamping).
    pub speed_limit: f32,
    /// The speed the scene's energy can give water, m/s: a fall across the basin (its
    /// diagonal, under the scene's gravity) on top of the pump's top speed,
    /// `√(2 |g| L + v_pump²)`, and at least a kernel radius a step. Water more than
    /// [`BLOWUP_SPEED_RATIO`] times as fast is driven by the solve, not by the physics
    /// (0: not known, as for diagnostics read back from a recording).
    pub fall_speed: f32,
    /// Mean signed density error, `mean(ρ/ρ0 − 1)`, %: negative where water is spread
    /// (a free surface, spray), positive where it is squeezed; unlike
    /// [`mean_error`](Self::mean_error) it cannot hide a deficit.
    pub signed_error: f32,
    /// The volume the water fills, m³, counted on cubes of 2 × 2 × 2 neighbour cells:
    /// each holds at most its own volume, so particles squeezed together (into a wall,
    /// a clump) count less than their rest volume `N·spacing³`, and a resting pool reads
    /// within about 1 % of it (docs/PHYSICS.md, "Diagnostics").
    pub volume: f32,
    /// Particles asleep after the step (docs/SOLVER.md, "Sleeping water"); 0 where the
    /// scene lets no water sleep.
    pub asleep: u32,
    /// Wall time per stage.
    pub stages: StageTimes,
    /// Wall time of the whole step.
    pub step_time: Duration,
}

/// How far a step is from a healthy solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Health {
    /// Nothing to report.
    Ok,
    /// The CFL limit cut displacements, or the water is squeezed beyond
    /// [`WARN_DENSITY_RATIO`]·ρ0 somewhere.
    Warn,
    /// A blow-up: velocities clamped at the substep cap's speed limit, water more than
    /// [`BLOWUP_SPEED_RATIO`] times as fast as [`StepDiagnostics::fall_speed`], or a
    /// density beyond [`BLOWUP_DENSITY_RATIO`]·ρ0.
    Blowup,
}

/// Largest density a healthy step reaches, as a multiple of ρ0 (a falling block's
/// impact stays below it at the shipped settings).
pub const WARN_DENSITY_RATIO: f32 = 1.5;
/// A density this many times ρ0 means the solve has lost the water.
pub const BLOWUP_DENSITY_RATIO: f32 = 3.0;

/// Water this many times as fast as [`StepDiagnostics::fall_speed`] has taken energy
/// the scene never gave it: the solve is making it (an 8 m column at 2 substeps reached
/// 88 m/s against a fall speed of 13 m/s, with no velocity at the CFL cap: docs/SOLVER.md,
/// "A cap of 2 takes plain steps"). Four times (16 times the energy), because pressure
/// passes a splash's tip more than its own share: the falling cube's splash reaches 1.7
/// times its basin's fall speed (28 against 16 m/s), 2.8 times the speed of its impact.
pub const BLOWUP_SPEED_RATIO: f32 = 4.0;

impl StepDiagnostics {
    /// The step's health and, unless it is [`Health::Ok`], why, in words.
    pub fn health(&self) -> (Health, String) {
        let ratio = self.max_density / self.rest_density.max(f32::MIN_POSITIVE);
        if self.clamped > 0 {
            return (
                Health::Blowup,
                format!(
                    "{} particle velocities clamped at the substep cap's {:.1} m/s: the step cannot hold its fastest water",
                    self.clamped, self.speed_limit
                ),
            );
        }
        if self.fall_speed > 0.0 && self.max_speed > BLOWUP_SPEED_RATIO * self.fall_speed {
            return (
                Health::Blowup,
                format!(
                    "the fastest water at {:.1} m/s, more than {BLOWUP_SPEED_RATIO} times the {:.1} m/s a fall across the basin and the pump can give it: the solve is making energy",
                    self.max_speed, self.fall_speed
                ),
            );
        }
        if !ratio.is_finite() || ratio > BLOWUP_DENSITY_RATIO {
            return (
                Health::Blowup,
                format!("density {ratio:.1}× ρ0: the solve has lost the water"),
            );
        }
        if ratio > WARN_DENSITY_RATIO {
            return (Health::Warn, format!("density {ratio:.2}× ρ0"));
        }
        if self.limited > 0 {
            return (
                Health::Warn,
                format!(
                    "{} substep displacements cut to one kernel radius",
                    self.limited
                ),
            );
        }
        (Health::Ok, String::new())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn water_faster_than_its_fall_speed_allows_is_a_blow_up_where_that_speed_is_known() {
        let d = StepDiagnostics {
            rest_density: 1000.0,
            max_density: 1000.0,
            max_speed: 60.0,
            fall_speed: 13.0,
            ..Default::default()
        };
        assert_eq!(d.health().0, Health::Blowup);
        // Within the ratio, or read back from a recording that does not carry it: not.
        for fall_speed in [15.5, 0.0] {
            let d = StepDiagnostics { fall_speed, ..d };
            assert_eq!(d.health(), (Health::Ok, String::new()), "{fall_speed}");
        }
    }
}
