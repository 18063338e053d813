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
    /// `time.max_cfl` asked for them (0 before the first step).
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
    /// Wall time per stage.
    pub stages: StageTimes,
    /// Wall time of the whole step.
    pub step_time: Duration,
}
