//! Vorticity confinement (Fedkiw, Stam & Jensen 2001), as Macklin & Müller 2013 §5 apply
//! it to PBF: it puts back the rotational energy that position projection damps.
//!
//! The sums here leave the spiky constant `−45/(π h⁶)` and the particle volume out; the
//! caller applies them once per particle.

use glam::Vec3A;

/// Calls `f(j, (h − r)²/r, x_i − x_j)` for every neighbour `j` with `0 < r < h`.
#[inline(always)]
fn for_each_spiky(
    pos: &[Vec3A],
    i: usize,
    nbrs: &[u32],
    h: f32,
    h2: f32,
    mut f: impl FnMut(usize, f32, Vec3A),
) {
    let xi = pos[i];
    for &j in nbrs {
        let j = j as usize;
        let d = xi - pos[j];
        let r2 = d.length_squared();
        if r2 < h2 && r2 > 0.0 {
            let r = r2.sqrt();
            let hr = h - r;
            f(j, hr * hr / r, d);
        }
    }
}

/// The raw sums of the first velocity pass over one particle's neighbours.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct CurlSums {
    /// `Σ_j (h − r)²/r · (x_i − x_j) × (v_j − v_i)`. Times `V · (−45/(π h⁶))` it is
    /// `ω_i = Σ_j V (v_j − v_i) × ∇_{x_j} W_ij = Σ_j V ∇_i W_ij × (v_j − v_i)`.
    pub omega: Vec3A,
    /// With XSPH fused in: [`super::viscosity::xsph_sum`]'s `Σ (h² − r²)³ (v_j − v_i)`.
    pub dv: Vec3A,
    /// With XSPH fused in: the spiky density sum `Σ (h − r)³`, self excluded, as the
    /// constraint's ([`super::simd::LambdaSums::w`]).
    pub w: f32,
}

/// Raw curl sum, and with `XSPH` the raw XSPH sums too, from the same neighbour loads:
/// both read the velocities the constraint solve left, so one pass serves both effects.
#[inline(always)]
pub(super) fn curl_sum<const XSPH: bool>(
    pos: &[Vec3A],
    vel: &[Vec3A],
    i: usize,
    nbrs: &[u32],
    h: f32,
    h2: f32,
) -> CurlSums {
    let (xi, vi) = (pos[i], vel[i]);
    let mut s = CurlSums::default();
    for &j in nbrs {
        let j = j as usize;
        let d = xi - pos[j];
        let r2 = d.length_squared();
        if r2 < h2 {
            let u = vel[j] - vi;
            let r = r2.sqrt();
            let hr = h - r;
            if XSPH {
                let q = h2 - r2;
                let w = q * q * q;
                s.w += hr * hr * hr;
                s.dv += w * u;
            }
            if r2 > 0.0 {
                s.omega += (hr * hr / r * d).cross(u);
            }
        }
    }
    s
}

/// Raw gradient of `|ω|`: `Σ_j (|ω_j| − |ω_i|) (h − r)²/r · (x_i − x_j)`, the difference
/// form, which is zero for a uniform field. Times `V · (−45/(π h⁶))` it is `η = ∇|ω|`.
#[inline(always)]
pub(super) fn eta_sum(
    pos: &[Vec3A],
    omega_len: &[f32],
    i: usize,
    nbrs: &[u32],
    h: f32,
    h2: f32,
) -> Vec3A {
    let wi = omega_len[i];
    let mut eta = Vec3A::ZERO;
    for_each_spiky(pos, i, nbrs, h, h2, |j, f, d| {
        eta += ((omega_len[j] - wi) * f) * d
    });
    eta
}

/// [`avx512::curl_sum`], made safe: `cpu` proves the CPU has AVX-512F, the lengths are
/// checked here and the neighbour indices in the lanes.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(super) fn curl_sum_avx512<const XSPH: bool>(
    cpu: super::simd::Avx512,
    pos: &[Vec3A],
    vel: &[Vec3A],
    i: usize,
    nbrs: &[u32],
    h: f32,
    h2: f32,
) -> CurlSums {
    let _ = cpu;
    assert!(vel.len() >= pos.len());
    // SAFETY: `cpu` exists only where `Path::detect` found AVX-512F; lengths checked.
    unsafe { avx512::curl_sum::<XSPH>(pos, vel, i, nbrs, h, h2) }
}

/// [`avx512::eta_sum`], made safe as [`curl_sum_avx512`] is.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(super) fn eta_sum_avx512(
    cpu: super::simd::Avx512,
    pos: &[Vec3A],
    omega_len: &[f32],
    i: usize,
    nbrs: &[u32],
    h: f32,
    h2: f32,
) -> Vec3A {
    let _ = cpu;
    assert!(omega_len.len() >= pos.len());
    // SAFETY: as in `curl_sum_avx512`.
    unsafe { avx512::eta_sum(pos, omega_len, i, nbrs, h, h2) }
}

/// The confinement force `f_i = ε (N × ω_i)`, `N = η/|η|`.
#[inline(always)]
pub(super) fn confinement(epsilon: f32, eta: Vec3A, omega: Vec3A) -> Vec3A {
    let len = eta.length();
    if len > 1e-12 {
        epsilon * (eta / len).cross(omega)
    } else {
        Vec3A::ZERO
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) mod avx512 {
    //! The lane loops of [`super::curl_sum`] and [`super::eta_sum`].

    use glam::Vec3A;
    use std::arch::x86_64::*;

    use super::CurlSums;
    use crate::sim::simd::avx512::{Lanes, gather_f32, gather_xyz, reduce3};

    /// [`super::curl_sum`], 16 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX-512F, and `vel` must be at least as long as `pos`
    /// ([`super::curl_sum_avx512`] checks both).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn curl_sum<const XSPH: bool>(
        pos: &[Vec3A],
        vel: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> CurlSums {
        let l = Lanes::new(pos[i], h, h2);
        let vi = vel[i];
        let (vix, viy, viz) = (
            _mm512_set1_ps(vi.x),
            _mm512_set1_ps(vi.y),
            _mm512_set1_ps(vi.z),
        );
        let zero = _mm512_setzero_ps();
        let (mut ox, mut oy, mut oz) = (zero, zero, zero);
        let (mut ax, mut ay, mut az, mut ws) = (zero, zero, zero, zero);
        for chunk in nbrs.chunks(16) {
            let (live, idx, d) = l.load(pos, chunk);
            // SAFETY: `live` lanes index `pos`, and `vel` is as long (the contract).
            let (vx, vy, vz) = unsafe { gather_xyz(vel.as_ptr() as *const f32, idx, live) };
            let (f, _, wd) = l.spiky_density(live, &d);
            let (gx, gy, gz) = (
                _mm512_mul_ps(f, d.x),
                _mm512_mul_ps(f, d.y),
                _mm512_mul_ps(f, d.z),
            );
            let (ux, uy, uz) = (
                _mm512_sub_ps(vx, vix),
                _mm512_sub_ps(vy, viy),
                _mm512_sub_ps(vz, viz),
            );
            // g × u; lanes outside the kernel have f = 0, so g = 0.
            ox = _mm512_add_ps(ox, _mm512_fmsub_ps(gy, uz, _mm512_mul_ps(gz, uy)));
            oy = _mm512_add_ps(oy, _mm512_fmsub_ps(gz, ux, _mm512_mul_ps(gx, uz)));
            oz = _mm512_add_ps(oz, _mm512_fmsub_ps(gx, uy, _mm512_mul_ps(gy, ux)));
            if XSPH {
                let w = l.poly6(live, &d);
                ws = _mm512_add_ps(ws, wd);
                ax = _mm512_fmadd_ps(w, ux, ax);
                ay = _mm512_fmadd_ps(w, uy, ay);
                az = _mm512_fmadd_ps(w, uz, az);
            }
        }
        CurlSums {
            omega: reduce3(ox, oy, oz),
            dv: if XSPH {
                reduce3(ax, ay, az)
            } else {
                Vec3A::ZERO
            },
            w: if XSPH { _mm512_reduce_add_ps(ws) } else { 0.0 },
        }
    }

    /// [`super::eta_sum`], 16 lanes at a time.
    ///
    /// # Safety
    /// As [`curl_sum`], with `omega_len` for `vel` ([`super::eta_sum_avx512`]).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn eta_sum(
        pos: &[Vec3A],
        omega_len: &[f32],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> Vec3A {
        let l = Lanes::new(pos[i], h, h2);
        let wi = _mm512_set1_ps(omega_len[i]);
        let zero = _mm512_setzero_ps();
        let (mut ex, mut ey, mut ez) = (zero, zero, zero);
        for chunk in nbrs.chunks(16) {
            let (live, idx, d) = l.load(pos, chunk);
            // SAFETY: `live` lanes index `pos`, and `omega_len` is as long (the contract).
            let wj = unsafe { gather_f32(omega_len.as_ptr(), idx, live) };
            let (f, _) = l.spiky(live, &d);
            let s = _mm512_mul_ps(_mm512_sub_ps(wj, wi), f);
            ex = _mm512_fmadd_ps(s, d.x, ex);
            ey = _mm512_fmadd_ps(s, d.y, ey);
            ez = _mm512_fmadd_ps(s, d.z, ez);
        }
        reduce3(ex, ey, ez)
    }
}
