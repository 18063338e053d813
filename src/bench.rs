//! Timing helpers shared by `fountain bench` commands.

use std::time::{Duration, Instant};

use crate::sim::{StageTimes, World};

/// What a timed run measured.
#[derive(Clone, Debug, Default)]
pub struct StepTiming {
    /// Timed steps.
    pub steps: u64,
    /// Wall time of the timed steps.
    pub wall: Duration,
    /// Stage times summed over the timed steps.
    pub stages: StageTimes,
    /// Mean neighbours per particle over the timed steps.
    pub mean_neighbours: f64,
}

impl StepTiming {
    /// Steps per wall second.
    pub fn steps_per_second(&self) -> f64 {
        self.steps as f64 / self.wall.as_secs_f64().max(1e-12)
    }
}

/// Runs `warmup` untimed steps, then times `steps` more.
pub fn time_steps(world: &mut World, warmup: u64, steps: u64) -> StepTiming {
    for _ in 0..warmup {
        world.step();
    }
    let mut t = StepTiming {
        steps,
        ..Default::default()
    };
    let mut pairs = 0u64;
    let start = Instant::now();
    for _ in 0..steps {
        let d = world.step();
        t.stages += &d.stages;
        pairs += d.neighbour_pairs;
    }
    t.wall = start.elapsed();
    t.mean_neighbours = pairs as f64 / (steps.max(1) as f64 * world.len().max(1) as f64);
    t
}
