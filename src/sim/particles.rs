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
    /// that would start outside the basin starts on its nearest wall instead. Particles
    /// that would start on the same point (overlapping blocks, a block clamped onto a
    /// wall) are spread apart first: see [`separate_coincident`].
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
        separate_coincident(&mut pos, s, basin);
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

/// Seed of the offsets [`separate_coincident`] draws (fixed: not the scene's seed, so
/// the jitter seed changes only the pump).
const SEPARATION_SEED: u64 = 0x5E9A_4A7E;

/// Moves every particle that shares its position with an earlier one (in creation
/// order) by a small deterministic offset, up to a quarter `spacing` per axis, pointing
/// into the basin at a wall. The spiky gradient vanishes at `r = 0`, so without this
/// particles on one point would never push each other apart: the density constraint
/// would hold them there at any compression. A scene without coincident particles is
/// left bit-for-bit unchanged.
pub fn separate_coincident(pos: &mut [Vec3A], spacing: f32, basin: &Basin) {
    let key = |p: Vec3A| (p.x.to_bits(), p.y.to_bits(), p.z.to_bits());
    let mut order: Vec<u32> = (0..pos.len() as u32).collect();
    // Stable, so the first particle of a group (in creation order) stays where it is.
    order.sort_by_key(|&i| key(pos[i as usize]));
    let mut w = 0;
    while w < order.len() {
        let first = pos[order[w] as usize];
        let mut end = w + 1;
        while end < order.len() && key(pos[order[end] as usize]) == key(first) {
            end += 1;
        }
        for &i in &order[w + 1..end] {
            let mut p = first;
            for a in 0..3 {
                let u = super::fountain::unit_random(SEPARATION_SEED, a as u64, i) - 0.5;
                let mut o = 0.5 * spacing * u;
                if first[a] <= basin.min[a] {
                    o = o.abs();
                } else if first[a] >= basin.max[a] {
                    o = -o.abs();
                }
                p[a] += o;
            }
            pos[i as usize] = basin.clamp(p);
        }
        w = end;
    }
}
