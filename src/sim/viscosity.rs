//! XSPH viscosity (Schechter & Bridson 2012, as Macklin & Müller 2013 eq. 17 use it):
//! each particle's velocity is pulled towards the kernel-weighted mean of its neighbours'.

use glam::Vec3A;

use super::Kernels;

/// `v_i + c Σ_j V (v_j − v_i) W_ij`, and the density `m (W(0) + Σ_j W_ij)` from the same
/// kernel values. `V = m/ρ0` is the particle volume, so `c` means the same at any mass.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn xsph(
    k: &Kernels,
    mass: f32,
    volume: f32,
    c: f32,
    pos: &[Vec3A],
    vel: &[Vec3A],
    i: usize,
    nbrs: &[u32],
) -> (Vec3A, f32) {
    let (xi, vi) = (pos[i], vel[i]);
    let mut w_sum = k.poly6(0.0);
    let mut dv = Vec3A::ZERO;
    for &j in nbrs {
        let j = j as usize;
        let w = k.poly6((xi - pos[j]).length_squared());
        w_sum += w;
        dv += w * (vel[j] - vi);
    }
    (vi + (c * volume) * dv, mass * w_sum)
}
