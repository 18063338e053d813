//! Particle storage: a struct of arrays.

use glam::Vec3A;

use super::boundary::Basin;
use super::params::FluidParams;

/// The particles' state. The solver keeps the arrays in cell order, so index `k` is not
/// a particle's identity: `id[k]` is (ids are `0..len`, in the order the scene made them).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    /// Positions, m.
    pub pos: Vec<Vec3A>,
    /// Velocities, m/s.
    pub vel: Vec<Vec3A>,
    /// Identity of each particle.
    pub id: Vec<u32>,
}

impl Particles {
    /// Fills the scene's blocks on a lattice of `fluid.spacing`, at rest. A particle
    /// that would start outside the basin starts on its nearest wall instead.
    pub fn from_blocks(fluid: &FluidParams, basin: &Basin) -> Self {
        let s = fluid.spacing;
        let mut pos = Vec::new();
        for b in &fluid.blocks {
            let count = [0, 1, 2].map(|a| ((b.max[a] - b.min[a]) / s).round().max(0.0) as usize);
            for k in 0..count[2] {
                for j in 0..count[1] {
                    for i in 0..count[0] {
                        let p = Vec3A::new(
                            b.min[0] + (i as f32 + 0.5) * s,
                            b.min[1] + (j as f32 + 0.5) * s,
                            b.min[2] + (k as f32 + 0.5) * s,
                        );
                        pos.push(basin.clamp(p));
                    }
                }
            }
        }
        let n = pos.len();
        Self {
            pos,
            vel: vec![Vec3A::ZERO; n],
            id: (0..n as u32).collect(),
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
}
