//! The box of six axis-aligned planes that holds the water.

use glam::Vec3A;

/// The basin: particles stay inside `[min, max]` on every axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Basin {
    /// Lower corner, m.
    pub min: Vec3A,
    /// Upper corner, m.
    pub max: Vec3A,
    /// Fraction of the normal speed kept in a bounce.
    pub restitution: f32,
}

impl Basin {
    /// Stops a position at the walls: a move or a correction that would cross a plane
    /// ends on it.
    #[inline(always)]
    pub fn clamp(&self, p: Vec3A) -> Vec3A {
        p.clamp(self.min, self.max)
    }

    /// Whether `p` lies inside the basin, walls included.
    pub fn contains(&self, p: Vec3A) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Reflects the normal component of a velocity that points out through a wall the
    /// particle is touching, scaled by the restitution. PBF derives velocities from
    /// positions, so this is where a collision gets its bounce.
    #[inline(always)]
    pub fn reflect(&self, p: Vec3A, mut v: Vec3A) -> Vec3A {
        for a in 0..3 {
            let out = (p[a] <= self.min[a] && v[a] < 0.0) || (p[a] >= self.max[a] && v[a] > 0.0);
            if out {
                v[a] *= -self.restitution;
            }
        }
        v
    }
}
