//! Vorticity confinement (Fedkiw, Stam & Jensen 2001), as Macklin & Müller 2013 §5 apply
//! it to PBF: it puts back the rotational energy that position projection damps.

use glam::Vec3A;

use super::Kernels;

/// `ω_i = ∇ × v = Σ_j V (v_j − v_i) × ∇_{x_j} W_ij`, with `V = m/ρ0` the particle volume.
#[inline(always)]
pub(super) fn curl(
    k: &Kernels,
    volume: f32,
    pos: &[Vec3A],
    vel: &[Vec3A],
    i: usize,
    nbrs: &[u32],
) -> Vec3A {
    let (xi, vi) = (pos[i], vel[i]);
    let mut omega = Vec3A::ZERO;
    for &j in nbrs {
        let j = j as usize;
        // ∇_{x_j} W(x_i − x_j) = −∇_{x_i} W, so (v_j − v_i) × ∇_j W = ∇_i W × (v_j − v_i).
        omega += k.spiky_grad(xi - pos[j]).cross(vel[j] - vi);
    }
    volume * omega
}

/// The confinement force `f_i = ε (N × ω_i)`, `N = η/|η|`, `η = ∇|ω|` estimated as
/// `Σ_j V (|ω_j| − |ω_i|) ∇W_ij` (zero for a uniform field).
#[inline(always)]
pub(super) fn confinement(
    k: &Kernels,
    volume: f32,
    epsilon: f32,
    pos: &[Vec3A],
    omega: &[Vec3A],
    i: usize,
    nbrs: &[u32],
) -> Vec3A {
    let xi = pos[i];
    let wi = omega[i].length();
    let mut eta = Vec3A::ZERO;
    for &j in nbrs {
        let j = j as usize;
        eta += (omega[j].length() - wi) * k.spiky_grad(xi - pos[j]);
    }
    let len = (volume * eta).length();
    if len > 1e-9 {
        epsilon * (volume * eta / len).cross(omega[i])
    } else {
        Vec3A::ZERO
    }
}
