//! SPH smoothing kernels of Müller, Charypar & Gross 2003 ("Particle-based fluid
//! simulation for interactive applications"): poly6 for density, spiky for gradients.
//!
//! Both are evaluated from the squared distance where they can be, so the density sum
//! needs no square root.

use glam::Vec3A;
use std::f32::consts::PI;

/// Poly6 and spiky kernels for one radius `h`, with their constants folded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kernels {
    /// Kernel radius `h`, m.
    pub h: f32,
    /// `h²`.
    pub h2: f32,
    poly6: f32,
    spiky_grad: f32,
}

impl Kernels {
    /// Kernels of radius `h` (m).
    pub fn new(h: f32) -> Self {
        Self {
            h,
            h2: h * h,
            poly6: 315.0 / (64.0 * PI * h.powi(9)),
            spiky_grad: -45.0 / (PI * h.powi(6)),
        }
    }

    /// `315/(64π h⁹)`, the poly6 constant.
    pub fn poly6_coefficient(&self) -> f32 {
        self.poly6
    }

    /// `−45/(π h⁶)`, the spiky gradient constant.
    pub fn spiky_grad_coefficient(&self) -> f32 {
        self.spiky_grad
    }

    /// `W_poly6(r, h) = 315/(64π h⁹) (h² − |r|²)³` for `|r| < h`, from `|r|²`.
    #[inline(always)]
    pub fn poly6(&self, r2: f32) -> f32 {
        if r2 < self.h2 {
            let d = self.h2 - r2;
            self.poly6 * d * d * d
        } else {
            0.0
        }
    }

    /// `∇W_spiky(r, h) = −45/(π h⁶) (h − |r|)² r/|r|` for `0 < |r| < h`, else 0.
    #[inline(always)]
    pub fn spiky_grad(&self, r: Vec3A) -> Vec3A {
        self.spiky_grad_r2(r, r.length_squared())
    }

    /// [`Self::spiky_grad`] with `|r|²` already known.
    #[inline(always)]
    pub fn spiky_grad_r2(&self, r: Vec3A, r2: f32) -> Vec3A {
        if r2 < self.h2 && r2 > 0.0 {
            let len = r2.sqrt();
            let d = self.h - len;
            r * (self.spiky_grad * d * d / len)
        } else {
            Vec3A::ZERO
        }
    }
}
