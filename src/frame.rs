//! [`Frame`]: the one thing a step publishes, and the particle layout every sink shares.

use iceoryx2::prelude::ZeroCopySend;

use crate::sim::{StepDiagnostics, World};

/// One particle as published: the layout of a point of `/fountain/points` and of an
/// element of the `fountain/particles` shared-memory slice (32 bytes, little-endian on
/// every platform we build for).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("FountainParticle")]
pub struct Particle {
    /// Position, m.
    pub x: f32,
    /// Position, m.
    pub y: f32,
    /// Position, m (up).
    pub z: f32,
    /// Density at the end of the step, kg/m³.
    pub density: f32,
    /// Velocity, m/s.
    pub vx: f32,
    /// Velocity, m/s.
    pub vy: f32,
    /// Velocity, m/s.
    pub vz: f32,
    /// Rainbow colour by particle id, packed `0x00RRGGBB`.
    pub rgb: u32,
}

const _: () = assert!(std::mem::size_of::<Particle>() == 32);

/// A step's output: the particles in id order and the diagnostics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    /// The step's diagnostics (its index, time, densities, timings).
    pub diagnostics: StepDiagnostics,
    /// Every particle, in id order.
    pub particles: Vec<Particle>,
}

impl Frame {
    /// Fills this frame from the world's current state, reusing its buffer.
    pub fn capture(&mut self, world: &World) {
        self.diagnostics = *world.diagnostics();
        self.particles.resize(world.len(), Particle::default());
        world.write_particles(&mut self.particles);
    }

    /// Simulated time, ns.
    pub fn sim_time_ns(&self) -> u64 {
        sim_time_ns(&self.diagnostics)
    }
}

/// Simulated time at the end of the step `d` describes, ns (the stamp every sink uses).
pub fn sim_time_ns(d: &StepDiagnostics) -> u64 {
    (d.time * 1e9).round() as u64
}
