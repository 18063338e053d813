//! SPH smoothing kernels of Müller, Charypar & Gross 2003 ("Particle-based fluid
//! simulation for interactive applications"): spiky for the density constraint and its
//! gradient, poly6 for XSPH's smoothing and `s_corr`'s ratio.
//!
//! The constraint's density and its gradient use the same kernel, so the gradient the
//! solver projects along is the constraint's own: with poly6 density and spiky gradient
//! (the paper's pair) the projection is oblique, and water at rest churned for ever,
//! more so the more the solve cost (docs/PHYSICS.md, "One kernel").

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
    spiky: f32,
    spiky_grad: f32,
}

impl Kernels {
    /// Kernels of radius `h` (m).
    pub fn new(h: f32) -> Self {
        Self {
            h,
            h2: h * h,
            poly6: 315.0 / (64.0 * PI * h.powi(9)),
            spiky: 15.0 / (PI * h.powi(6)),
            spiky_grad: -45.0 / (PI * h.powi(6)),
        }
    }

    /// `315/(64π h⁹)`, the poly6 constant.
    pub fn poly6_coefficient(&self) -> f32 {
        self.poly6
    }

    /// `15/(π h⁶)`, the spiky constant.
    pub fn spiky_coefficient(&self) -> f32 {
        self.spiky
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

    /// `W_spiky(r, h) = 15/(π h⁶) (h − |r|)³` for `|r| < h`, from `|r|²`.
    #[inline(always)]
    pub fn spiky(&self, r2: f32) -> f32 {
        if r2 < self.h2 {
            let d = self.h - r2.sqrt();
            self.spiky * d * d * d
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spiky_kernel_integrates_to_one_and_its_gradient_is_its_slope() {
        let k = Kernels::new(1.0);
        // ∫ W dV over the ball, by shells.
        let n = 20_000;
        let dr = k.h / n as f32;
        let integral: f64 = (0..n)
            .map(|i| {
                let r = (i as f32 + 0.5) * dr;
                (4.0 * PI * r * r * k.spiky(r * r) * dr) as f64
            })
            .sum();
        assert!((integral - 1.0).abs() < 1e-4, "∫W = {integral}");
        // The constraint's gradient must be its density's: a central difference along x.
        for &x in &[0.05f32, 0.25, 0.5, 0.75, 0.95] {
            let e = 1e-3;
            let slope = (k.spiky((x + e) * (x + e)) - k.spiky((x - e) * (x - e))) / (2.0 * e);
            let grad = k.spiky_grad(Vec3A::new(x, 0.0, 0.0)).x;
            assert!(
                (slope - grad).abs() < 1e-3 * grad.abs().max(1.0),
                "r {x}: {slope} vs {grad}"
            );
        }
    }
}
