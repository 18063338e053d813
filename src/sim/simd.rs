//! Every neighbour sum, each with its portable version and two explicit vector ones side
//! by side: the density/λ sums and the position correction, the curl (with XSPH fused)
//! and the confinement gradient, XSPH alone, and the neighbour scan. The lane loops (the
//! crate's only `unsafe` in `sim`) are in [`avx512`] (16 neighbours a lane group) and
//! [`avx2`] (8, with FMA: the x86-64 CPUs without AVX-512, most AMD before Zen 4 among
//! them); the passes call them through the [`Sums`] impls of the [`Avx512`] and [`Avx2`]
//! proofs (the scan through [`StagedScan`]), which are safe.
//!
//! The lane loops are bound by throughput, not latency: two particles' chunks
//! interleaved, and an estimated reciprocal square root (one Newton step) in place of the
//! exact root and division, were each no faster (measured 2026-12-17); the neighbours'
//! loads and the half-empty last chunk of each list are what they spend. Both paths
//! load a neighbour's position or velocity with one 16-byte load and transpose the
//! lanes in registers rather than gather x, y and z: on a Zen 4 (2026-12-25) the
//! AVX-512 lanes' real-time factor on the fountain rose 1.27–1.34× for it, on a Zen 3
//! the AVX2 lanes' solve 1.44× on the cube. The portable loops, which the compiler does
//! not vectorise across neighbours, take about twice as long as the AVX-512 ones
//! (docs/SOLVER.md, "Lanes and threads", has the figures).
//!
//! Which path runs is decided once per world from the CPU ([`Path::detect`]); each path
//! is deterministic on its own (same machine, any thread count), and they agree to
//! rounding, not bit for bit: the lane sums add in other orders. The neighbour scan is
//! exact on every path: the same lists in the same order.

use glam::Vec3A;

/// Which implementation of the neighbour sums a world uses.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Path {
    /// Portable scalar loops.
    Portable,
    /// AVX2 with FMA, 8 neighbours at a time, with the proof that this CPU has them.
    Avx2(Avx2),
    /// AVX-512F, 16 neighbours at a time, with the proof that this CPU has it.
    Avx512(Avx512),
}

/// Proof that the CPU running this process supports AVX-512F: only [`Path::detect`]
/// and [`Path::available`] make one, so a `Path::Avx512` cannot be asked for on a CPU
/// without it, and the lane loops behind it are safe to call (their neighbour indices are
/// checked in the lanes).
///
/// ```compile_fail
/// // Outside `sim::simd` the proof cannot be forged:
/// let forged = fountain::sim::simd::Avx512 { _detected: () };
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Avx512 {
    _detected: (),
}

/// Proof that the CPU running this process supports AVX2 and FMA, as [`Avx512`] is for
/// AVX-512F.
///
/// ```compile_fail
/// let forged = fountain::sim::simd::Avx2 { _detected: () };
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Avx2 {
    _detected: (),
}

impl Path {
    /// The fastest path this CPU supports. (Choosing another is the caller's:
    /// `World::with_simd_path`, `fountain bench step --paths avx2,portable`.)
    pub fn detect() -> Self {
        Self::available()[0]
    }

    /// Every path this CPU supports, fastest first; the portable one is always last.
    pub fn available() -> Vec<Self> {
        let mut paths = Vec::with_capacity(3);
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                paths.push(Path::Avx512(Avx512 { _detected: () }));
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                paths.push(Path::Avx2(Avx2 { _detected: () }));
            }
        }
        paths.push(Path::Portable);
        paths
    }

    /// The path's name, as `fountain bench step --paths` and a recording's metadata
    /// (`simd_path`) write it: `avx512`, `avx2` or `portable`.
    pub fn name(self) -> &'static str {
        match self {
            Path::Portable => "portable",
            Path::Avx2(_) => "avx2",
            Path::Avx512(_) => "avx512",
        }
    }

    /// The path called `name` ([`Path::name`]), if this CPU has it.
    pub fn available_named(name: &str) -> Option<Self> {
        Self::available().into_iter().find(|p| p.name() == name)
    }

    /// The names of [`Path::available`], fastest first (for telling a user what this CPU
    /// has).
    pub fn available_names() -> Vec<&'static str> {
        Self::available().into_iter().map(Self::name).collect()
    }
}

impl std::fmt::Debug for Path {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Path::Portable => "Portable",
            Path::Avx2(_) => "Avx2",
            Path::Avx512(_) => "Avx512",
        })
    }
}

/// The sums behind λ for one particle: the spiky density `Σ (h − r)³` over neighbours
/// within `h`, and its gradient's pieces `Σ (h − r)²/r · r` and `Σ (h − r)⁴` (constants
/// factored out).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LambdaSums {
    /// `Σ (h − r)³`, self excluded (a neighbour on the same point counts `h³`).
    pub w: f32,
    /// `Σ (h − r)²/r · (x_i − x_j)`.
    pub grad: Vec3A,
    /// `Σ (h − r)⁴`.
    pub grad2: f32,
}

/// Portable [`LambdaSums`].
#[inline(always)]
pub fn lambda_sums(pos: &[Vec3A], i: usize, nbrs: &[u32], h: f32, h2: f32) -> LambdaSums {
    let xi = pos[i];
    let (mut w, mut gx, mut gy, mut gz, mut g2) = (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for &j in nbrs {
        let xj = pos[j as usize];
        let (dx, dy, dz) = (xi.x - xj.x, xi.y - xj.y, xi.z - xj.z);
        let r2 = dx * dx + dy * dy + dz * dz;
        if r2 < h2 {
            let r = r2.sqrt();
            let hr = h - r;
            w += hr * hr * hr;
            if r2 > 0.0 {
                let f = hr * hr / r;
                gx += f * dx;
                gy += f * dy;
                gz += f * dz;
                g2 += hr * hr * hr * hr;
            }
        }
    }
    LambdaSums {
        w,
        grad: Vec3A::new(gx, gy, gz),
        grad2: g2,
    }
}

/// Constants of the position correction.
#[derive(Clone, Copy, Debug)]
pub struct Correction {
    /// Kernel radius `h`.
    pub h: f32,
    /// `h²`.
    pub h2: f32,
    /// `s_corr` strength `k`; 0 switches it off.
    pub k: f32,
    /// `1 / (h² − Δq²)³`.
    pub inv_q_dq: f32,
    /// `(W(s)/W(Δq))ⁿ` at the rest spacing `s`: subtracted, so that `s_corr` vanishes
    /// for pairs at or beyond the rest spacing (a lattice at rest is its fixed point).
    pub t_rest: f32,
}

/// Portable `Σ_j (λ_i + λ_j + s_corr) (h − r)²/r · (x_i − x_j)`, with `s_corr =
/// −k max((W(r)/W(Δq))ⁿ − t_rest, 0)` when `TENSILE`.
#[inline(always)]
pub fn correction_sum<const TENSILE: bool>(
    pos: &[Vec3A],
    lambda: &[f32],
    i: usize,
    nbrs: &[u32],
    c: &Correction,
    n: u32,
) -> Vec3A {
    let xi = pos[i];
    let li = lambda[i];
    let (mut px, mut py, mut pz) = (0.0f32, 0.0f32, 0.0f32);
    for &j in nbrs {
        let j = j as usize;
        let xj = pos[j];
        let (dx, dy, dz) = (xi.x - xj.x, xi.y - xj.y, xi.z - xj.z);
        let r2 = dx * dx + dy * dy + dz * dz;
        if r2 < c.h2 && r2 > 0.0 {
            let mut coeff = li + lambda[j];
            if TENSILE {
                let q = c.h2 - r2;
                coeff -= c.k * (pow_n(s_corr_ratio(q, c.inv_q_dq), n) - c.t_rest).max(0.0);
            }
            let r = r2.sqrt();
            let hr = c.h - r;
            let f = coeff * hr * hr / r;
            px += f * dx;
            py += f * dy;
            pz += f * dz;
        }
    }
    Vec3A::new(px, py, pz)
}

/// `W(r)/W(Δq)`, floored so that its 4th power stays out of the subnormal range near
/// `r = h`, where it would cost ~100 cycles a pair and change nothing (`k·1e-36`).
#[inline(always)]
fn s_corr_ratio(q: f32, inv_q_dq: f32) -> f32 {
    (q * q * q * inv_q_dq).max(1e-9)
}

/// `x^n` for the small integer exponents of `s_corr`, without a call for `n = 4`.
#[inline(always)]
pub fn pow_n(x: f32, n: u32) -> f32 {
    match n {
        4 => {
            let x2 = x * x;
            x2 * x2
        }
        _ => x.powi(n as i32),
    }
}

// ---------------------------------------------------------------------------------------
// The velocity passes' sums: vorticity confinement (Fedkiw, Stam & Jensen 2001, as Macklin
// & Müller 2013 §5 apply it) and XSPH viscosity (Schechter & Bridson 2012, the paper's
// eq. 17). They leave the spiky constant `−45/(π h⁶)` (and poly6's) and the particle
// volume out; the caller applies them once per particle.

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
pub(crate) struct CurlSums {
    /// `Σ_j (h − r)²/r · (x_i − x_j) × (v_j − v_i)`. Times `V · (−45/(π h⁶))` it is
    /// `ω_i = Σ_j V (v_j − v_i) × ∇_{x_j} W_ij = Σ_j V ∇_i W_ij × (v_j − v_i)`.
    pub omega: Vec3A,
    /// With XSPH fused in: [`xsph_sum`]'s `Σ (h² − r²)³ (v_j − v_i)`.
    pub dv: Vec3A,
    /// With XSPH fused in: the spiky density sum `Σ (h − r)³`, self excluded, as the
    /// constraint's ([`LambdaSums::w`]).
    pub w: f32,
}

/// Raw curl sum, and with `XSPH` the raw XSPH sums too, from the same neighbour loads:
/// both read the velocities the constraint solve left, so one pass serves both effects.
#[inline(always)]
pub(crate) fn curl_sum<const XSPH: bool>(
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
pub(crate) fn eta_sum(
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

/// Raw sums `(Σ_j (h² − r²)³ (v_j − v_i), Σ_j (h − r)³)`, self excluded. Times the
/// poly6 and the spiky constant they are `Σ W_ij (v_j − v_i)` and the density's `Σ W_ij`.
#[inline(always)]
pub(crate) fn xsph_sum(
    pos: &[Vec3A],
    vel: &[Vec3A],
    i: usize,
    nbrs: &[u32],
    h: f32,
    h2: f32,
) -> (Vec3A, f32) {
    let (xi, vi) = (pos[i], vel[i]);
    let mut w_sum = 0.0;
    let mut dv = Vec3A::ZERO;
    for &j in nbrs {
        let j = j as usize;
        let r2 = (xi - pos[j]).length_squared();
        if r2 < h2 {
            let q = h2 - r2;
            let w = q * q * q;
            let hr = h - r2.sqrt();
            w_sum += hr * hr * hr;
            dv += w * (vel[j] - vi);
        }
    }
    (dv, w_sum)
}

/// The portable path, as the [`Sums`] of a pass.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Portable;

/// The velocity passes' neighbour sums on one path. A pass is generic over it and the
/// world's [`Path`] is matched once, before the pass, so its per-particle loop calls one
/// version directly ([`Portable`], or [`Avx512`] whose proof makes the lane loops safe).
pub(crate) trait Sums: Copy + Send + Sync {
    /// [`lambda_sums`].
    fn lambda(self, pos: &[Vec3A], i: usize, nbrs: &[u32], h: f32, h2: f32) -> LambdaSums;
    /// [`correction_sum`] (the AVX-512 lanes take `s_corr`'s exponent 4 only).
    fn correction<const TENSILE: bool>(
        self,
        pos: &[Vec3A],
        lambda: &[f32],
        i: usize,
        nbrs: &[u32],
        c: &Correction,
        n: u32,
    ) -> Vec3A;
    /// [`curl_sum`].
    fn curl<const XSPH: bool>(
        self,
        pos: &[Vec3A],
        vel: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> CurlSums;
    /// [`eta_sum`].
    fn eta(
        self,
        pos: &[Vec3A],
        omega_len: &[f32],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> Vec3A;
    /// [`xsph_sum`].
    fn xsph(
        self,
        pos: &[Vec3A],
        vel: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> (Vec3A, f32);
}

impl Sums for Portable {
    #[inline(always)]
    fn lambda(self, pos: &[Vec3A], i: usize, nbrs: &[u32], h: f32, h2: f32) -> LambdaSums {
        lambda_sums(pos, i, nbrs, h, h2)
    }
    #[inline(always)]
    fn correction<const TENSILE: bool>(
        self,
        pos: &[Vec3A],
        lambda: &[f32],
        i: usize,
        nbrs: &[u32],
        c: &Correction,
        n: u32,
    ) -> Vec3A {
        correction_sum::<TENSILE>(pos, lambda, i, nbrs, c, n)
    }
    #[inline(always)]
    fn curl<const XSPH: bool>(
        self,
        pos: &[Vec3A],
        vel: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> CurlSums {
        curl_sum::<XSPH>(pos, vel, i, nbrs, h, h2)
    }
    #[inline(always)]
    fn eta(
        self,
        pos: &[Vec3A],
        omega_len: &[f32],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> Vec3A {
        eta_sum(pos, omega_len, i, nbrs, h, h2)
    }
    #[inline(always)]
    fn xsph(
        self,
        pos: &[Vec3A],
        vel: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> (Vec3A, f32) {
        xsph_sum(pos, vel, i, nbrs, h, h2)
    }
}

/// The [`Sums`] of a lane proof, calling its module's lane loops: the same checks and
/// the same safety argument for [`Avx512`] and [`Avx2`].
macro_rules! lane_sums {
    ($proof:ty, $lanes:ident) => {
        #[cfg(target_arch = "x86_64")]
        impl Sums for $proof {
            #[inline]
            fn lambda(self, pos: &[Vec3A], i: usize, nbrs: &[u32], h: f32, h2: f32) -> LambdaSums {
                // SAFETY: `self` exists only where `Path::available` found the CPU to
                // have the lanes' features (the neighbour indices are checked in the lanes).
                unsafe { $lanes::lambda_sums(pos, i, nbrs, h, h2) }
            }
            #[inline]
            fn correction<const TENSILE: bool>(
                self,
                pos: &[Vec3A],
                lambda: &[f32],
                i: usize,
                nbrs: &[u32],
                c: &Correction,
                n: u32,
            ) -> Vec3A {
                assert!(
                    !TENSILE || n == 4,
                    "the lanes take s_corr's exponent 4 only"
                );
                assert!(
                    lambda.len() >= pos.len(),
                    "fewer multipliers than particles"
                );
                // SAFETY: as in `lambda`; `λ_j` is read only at indices the lanes checked
                // against `pos.len() ≤ lambda.len()` (gathered by the AVX-512 lanes, loaded
                // through `slice::get` by the AVX2 ones).
                unsafe { $lanes::correction_sum::<TENSILE>(pos, lambda, i, nbrs, c) }
            }
            #[inline]
            fn curl<const XSPH: bool>(
                self,
                pos: &[Vec3A],
                vel: &[Vec3A],
                i: usize,
                nbrs: &[u32],
                h: f32,
                h2: f32,
            ) -> CurlSums {
                assert!(vel.len() >= pos.len());
                // SAFETY: as in `lambda`; lengths checked (the neighbour indices are
                // checked in the lanes).
                unsafe { $lanes::curl_sum::<XSPH>(pos, vel, i, nbrs, h, h2) }
            }
            #[inline]
            fn eta(
                self,
                pos: &[Vec3A],
                omega_len: &[f32],
                i: usize,
                nbrs: &[u32],
                h: f32,
                h2: f32,
            ) -> Vec3A {
                assert!(omega_len.len() >= pos.len());
                // SAFETY: as in `curl`.
                unsafe { $lanes::eta_sum(pos, omega_len, i, nbrs, h, h2) }
            }
            #[inline]
            fn xsph(
                self,
                pos: &[Vec3A],
                vel: &[Vec3A],
                i: usize,
                nbrs: &[u32],
                h: f32,
                h2: f32,
            ) -> (Vec3A, f32) {
                assert!(vel.len() >= pos.len());
                // SAFETY: as in `curl`.
                unsafe { $lanes::xsph_sum(pos, vel, i, nbrs, h, h2) }
            }
        }

        #[cfg(target_arch = "x86_64")]
        impl StagedScan for $proof {
            #[inline]
            fn scan(self, stage: &Stage, xi: Vec3A, i: usize, h2: f32, out: &mut Vec<u32>) {
                // SAFETY: `self` exists only where `Path::available` found the lanes'
                // features; `Stage::fill` pads every array of the stage to the same
                // multiple of `Stage::LANES`, a multiple of every path's lane count.
                unsafe { $lanes::scan_stage(stage, xi, i, h2, out) }
            }
        }
    };
}

lane_sums!(Avx512, avx512);
lane_sums!(Avx2, avx2);

// ---------------------------------------------------------------------------------------
// The neighbour scan.

/// The 27-cell candidates of one cell, copied out contiguously as a struct of arrays.
///
/// Every particle of a cell scans the same candidates (about 8 particles a cell at the
/// scenes' `h = 2·spacing`), so staging them once lets the vector scan load 16 positions
/// a time instead of gathering them, and runs the 9 runs as one padded sequence. The
/// stage copies them from the [`Columns`], three slice copies a run: transposing the
/// `Vec3A`s here instead, 27 times a particle a build, was 6.6 % of the default
/// fountain's step.
#[derive(Clone, Debug, Default)]
pub(crate) struct Stage {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    /// Index of each candidate in the cell-ordered arrays; padding is `u32::MAX`.
    idx: Vec<u32>,
}

impl Stage {
    /// Bytes the stage's buffers hold.
    pub(crate) fn buffer_bytes(&self) -> usize {
        4 * (self.x.capacity() + self.y.capacity() + self.z.capacity() + self.idx.capacity())
    }

    /// Pads with far-away candidates to a whole number of 16-lane groups: their
    /// distance is infinite, so no scan ever keeps one.
    const LANES: usize = 16;

    pub(crate) fn fill(&mut self, columns: &Columns, runs: &[(u32, u32); 9]) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
        self.idx.clear();
        for &(start, end) in runs {
            let run = start as usize..end as usize;
            self.x.extend_from_slice(&columns.x[run.clone()]);
            self.y.extend_from_slice(&columns.y[run.clone()]);
            self.z.extend_from_slice(&columns.z[run]);
            self.idx.extend(start..end);
        }
        let padded = self.idx.len().next_multiple_of(Self::LANES);
        self.x.resize(padded, f32::INFINITY);
        self.y.resize(padded, f32::INFINITY);
        self.z.resize(padded, f32::INFINITY);
        self.idx.resize(padded, u32::MAX);
    }
}

/// Positions as a struct of arrays: the cell-ordered positions' x, y and z, written once
/// a neighbour build, from which [`Stage::fill`] copies a cell's candidates a run at a
/// time (each particle is a candidate of 27 cells).
#[derive(Clone, Debug, Default)]
pub(crate) struct Columns {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

impl Columns {
    /// Transposes `sorted`.
    pub(crate) fn fill(&mut self, sorted: &[Vec3A]) {
        for (axis, column) in [&mut self.x, &mut self.y, &mut self.z]
            .into_iter()
            .enumerate()
        {
            column.clear();
            column.extend(sorted.iter().map(|p| p[axis]));
        }
    }

    /// Bytes the columns hold.
    pub(crate) fn buffer_bytes(&self) -> usize {
        4 * (self.x.capacity() + self.y.capacity() + self.z.capacity())
    }
}

/// Appends to `out` the particles of the 9 `runs` of `sorted` (the 27 cells around
/// particle `i`'s, see `Grid`) within `√h2` of particle `i`, but `i` itself, in stencil
/// order: the portable neighbour scan.
#[inline(always)]
pub(crate) fn scan_runs(
    sorted: &[Vec3A],
    runs: &[(u32, u32); 9],
    i: usize,
    h2: f32,
    out: &mut Vec<u32>,
) {
    let pi = sorted[i];
    for &(start, end) in runs {
        let (start, end) = (start as usize, end as usize);
        for (j, &pj) in sorted[start..end].iter().enumerate() {
            if (pj - pi).length_squared() < h2 && start + j != i {
                out.push((start + j) as u32);
            }
        }
    }
}

/// [`scan_runs`] over a [`Stage`]'s candidates, a lane group at a time: the same
/// neighbours in the same order. Implemented by the lane proofs ([`Avx512`], [`Avx2`]);
/// [`Stage::fill`] keeps the arrays padded to whole lane groups, which is all the lane
/// loops need.
pub(crate) trait StagedScan: Copy + Send + Sync {
    /// Appends to `out` every staged candidate but `i` within `√h2` of `xi`, in order.
    fn scan(self, stage: &Stage, xi: Vec3A, i: usize, h2: f32, out: &mut Vec<u32>);
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512 {
    //! The AVX-512F lane loops and the pieces they share. Callers must have checked
    //! [`super::Path::Avx512`].

    use super::{Correction, CurlSums, LambdaSums};
    use glam::Vec3A;
    use std::arch::x86_64::*;

    /// Up to 16 neighbours of a list: which lanes are live, their indices (for the
    /// gathers), and the same indices with the dead lanes 0, stored once for every
    /// array the chunk loads from ([`Chunk::load_xyz`]).
    pub struct Chunk {
        /// Lanes whose index is in the chunk and below the arrays' length.
        pub live: __mmask16,
        /// The indices, dead lanes as loaded.
        pub idx: __m512i,
        /// The live lanes' indices, dead lanes 0.
        at: [u32; 16],
    }

    impl Chunk {
        /// The first 16 (or fewer) indices of `chunk`; those not below `len` are dead.
        #[inline]
        #[target_feature(enable = "avx512f")]
        pub fn new(chunk: &[u32], len: usize) -> Self {
            let (live, idx) = load_indices(chunk, len);
            let mut at = [0u32; 16];
            // SAFETY: `at` holds 16 u32.
            unsafe {
                _mm512_storeu_si512(
                    at.as_mut_ptr() as *mut __m512i,
                    _mm512_maskz_mov_epi32(live, idx),
                )
            };
            Self { live, idx, at }
        }

        /// x, y and z of the live lanes' elements of a `Vec3A` array, dead lanes 0:
        /// sixteen 16-byte loads and a 4 × 4 transpose in each quarter, in place of three
        /// gathers. A dead lane loads element 0 and is then zeroed, so the loads need no
        /// branch.
        ///
        /// # Safety
        /// `arr` must be at least as long as the `len` the chunk was checked against, and
        /// `live` as [`Chunk::new`] left it.
        #[inline]
        #[target_feature(enable = "avx512f")]
        pub unsafe fn load_xyz(&self, arr: &[Vec3A]) -> (__m512, __m512, __m512) {
            let live = self.live;
            if live == 0 {
                // Nothing to load, and `arr` may be empty.
                let zero = _mm512_setzero_ps();
                return (zero, zero, zero);
            }
            let base = arr.as_ptr() as *const f32;
            // SAFETY: a live index addresses an element (checked against a length no
            // more than `arr`'s); a dead one is 0, an element too, since a live lane
            // means `arr` is not empty; a `Vec3A` is 16 bytes, 16-aligned.
            let e = |k: usize| unsafe { _mm_load_ps(base.add(4 * self.at[k] as usize)) };
            let quad = |m: usize| {
                let v = _mm512_castps128_ps512(e(m));
                let v = _mm512_insertf32x4::<1>(v, e(m + 4));
                let v = _mm512_insertf32x4::<2>(v, e(m + 8));
                _mm512_insertf32x4::<3>(v, e(m + 12))
            };
            // t_m = [p_m | p_{m+4} | p_{m+8} | p_{m+12}], each p = (x, y, z, w).
            let (t0, t1, t2, t3) = (quad(0), quad(1), quad(2), quad(3));
            let (u0, u1) = (_mm512_unpacklo_ps(t0, t1), _mm512_unpackhi_ps(t0, t1));
            let (u2, u3) = (_mm512_unpacklo_ps(t2, t3), _mm512_unpackhi_ps(t2, t3));
            (
                _mm512_maskz_shuffle_ps::<0b01_00_01_00>(live, u0, u2),
                _mm512_maskz_shuffle_ps::<0b11_10_11_10>(live, u0, u2),
                _mm512_maskz_shuffle_ps::<0b01_00_01_00>(live, u1, u3),
            )
        }
    }

    /// Gathers the `mask` lanes' elements of an `f32` array.
    ///
    /// # Safety
    /// Every live index must address an element of the array at `base`.
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub unsafe fn gather_f32(base: *const f32, idx: __m512i, mask: __mmask16) -> __m512 {
        // SAFETY: the caller's contract.
        unsafe { _mm512_mask_i32gather_ps::<4>(_mm512_setzero_ps(), mask, idx, base) }
    }

    /// The first 16 (or fewer) indices of `chunk`, and the mask of those below `len`.
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub fn load_indices(chunk: &[u32], len: usize) -> (__mmask16, __m512i) {
        let room: __mmask16 = if chunk.len() >= 16 {
            0xFFFF
        } else {
            ((1u32 << chunk.len()) - 1) as u16
        };
        // SAFETY: `room` covers only elements of `chunk`.
        let idx = unsafe { _mm512_maskz_loadu_epi32(room, chunk.as_ptr() as *const i32) };
        let bound = _mm512_set1_epi32(len.min(u32::MAX as usize) as u32 as i32);
        (room & _mm512_cmplt_epu32_mask(idx, bound), idx)
    }

    /// Sums each of four accumulators across its lanes, all four at once: two folds of
    /// 128-bit quarters across the pairs, then two within each quarter: 14 shuffles and
    /// adds where four separate reductions take 32 (a fixed order: deterministic).
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub fn reduce4(a: __m512, b: __m512, c: __m512, d: __m512) -> [f32; 4] {
        // [a0+a2, a1+a3, b0+b2, b1+b3] in quarters, and the same for c and d.
        let ab = _mm512_add_ps(
            _mm512_shuffle_f32x4::<0b01_00_01_00>(a, b),
            _mm512_shuffle_f32x4::<0b11_10_11_10>(a, b),
        );
        let cd = _mm512_add_ps(
            _mm512_shuffle_f32x4::<0b01_00_01_00>(c, d),
            _mm512_shuffle_f32x4::<0b11_10_11_10>(c, d),
        );
        // One quarter each: [a, b, c, d], four partial sums in each.
        let q = _mm512_add_ps(
            _mm512_shuffle_f32x4::<0b10_00_10_00>(ab, cd),
            _mm512_shuffle_f32x4::<0b11_01_11_01>(ab, cd),
        );
        let q = _mm512_add_ps(q, _mm512_permute_ps::<0b01_00_11_10>(q));
        let q = _mm512_add_ps(q, _mm512_permute_ps::<0b10_11_00_01>(q));
        let lanes = _mm512_castps512_ps128(_mm512_permutexvar_ps(
            _mm512_setr_epi32(0, 4, 8, 12, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
            q,
        ));
        let mut out = [0.0f32; 4];
        // SAFETY: `out` holds four f32.
        unsafe { _mm_storeu_ps(out.as_mut_ptr(), lanes) };
        out
    }

    /// Sums each of three accumulators across its lanes ([`reduce4`]).
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub fn reduce3(x: __m512, y: __m512, z: __m512) -> Vec3A {
        let [x, y, z, _] = reduce4(x, y, z, _mm512_setzero_ps());
        Vec3A::new(x, y, z)
    }

    /// `x_i − x_j` for 16 neighbours, and `r²`.
    pub struct Delta {
        /// x component.
        pub x: __m512,
        /// y component.
        pub y: __m512,
        /// z component.
        pub z: __m512,
        /// Squared distance.
        pub r2: __m512,
    }

    /// Particle `i` and the kernel radius, broadcast to 16 lanes.
    pub struct Lanes {
        x: __m512,
        y: __m512,
        z: __m512,
        h: __m512,
        pub(super) h2: __m512,
    }

    impl Lanes {
        /// Broadcasts `xi`, `h` and `h²`.
        #[inline]
        #[target_feature(enable = "avx512f")]
        pub fn new(xi: Vec3A, h: f32, h2: f32) -> Self {
            Self {
                x: _mm512_set1_ps(xi.x),
                y: _mm512_set1_ps(xi.y),
                z: _mm512_set1_ps(xi.z),
                h: _mm512_set1_ps(h),
                h2: _mm512_set1_ps(h2),
            }
        }

        /// Loads up to 16 neighbour indices and their offsets from particle `i`.
        /// Returns the chunk (live lanes and indices) and the offsets. Lanes whose index
        /// is not below `pos.len()` stay dead (never read): a damaged list cannot reach
        /// past the array, so the sums need no promise about their indices.
        #[inline]
        #[target_feature(enable = "avx512f")]
        pub fn load(&self, pos: &[Vec3A], chunk: &[u32]) -> (Chunk, Delta) {
            let c = Chunk::new(chunk, pos.len());
            // SAFETY: the chunk was checked against `pos.len()`.
            let (xj, yj, zj) = unsafe { c.load_xyz(pos) };
            let (x, y, z) = (
                _mm512_sub_ps(self.x, xj),
                _mm512_sub_ps(self.y, yj),
                _mm512_sub_ps(self.z, zj),
            );
            let r2 = _mm512_fmadd_ps(z, z, _mm512_fmadd_ps(y, y, _mm512_mul_ps(x, x)));
            (c, Delta { x, y, z, r2 })
        }

        /// `(h² − r²)³` where `r < h`, else 0.
        #[inline]
        #[target_feature(enable = "avx512f")]
        pub fn poly6(&self, live: __mmask16, d: &Delta) -> __m512 {
            let inside = live & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(d.r2, self.h2);
            let q = _mm512_sub_ps(self.h2, d.r2);
            _mm512_maskz_mul_ps(inside, _mm512_mul_ps(q, q), q)
        }

        /// `((h − r)²/r, (h − r)²)` where `0 < r < h`, else 0.
        #[inline]
        #[target_feature(enable = "avx512f")]
        pub fn spiky(&self, live: __mmask16, d: &Delta) -> (__m512, __m512) {
            let (f, hr2, _) = self.spiky_density(live, d);
            (f, hr2)
        }

        /// [`Self::spiky`] and the spiky density's `(h − r)³` where `r < h` (a
        /// neighbour on the same point counts `h³`), else 0, from one square root.
        #[inline]
        #[target_feature(enable = "avx512f")]
        pub fn spiky_density(&self, live: __mmask16, d: &Delta) -> (__m512, __m512, __m512) {
            let zero = _mm512_setzero_ps();
            let inside = live & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(d.r2, self.h2);
            let apart = inside & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(d.r2, zero);
            let r = _mm512_sqrt_ps(d.r2);
            let hr = _mm512_sub_ps(self.h, r);
            let hr2_in = _mm512_maskz_mul_ps(inside, hr, hr);
            let w = _mm512_mul_ps(hr2_in, hr);
            let hr2 = _mm512_maskz_mov_ps(apart, hr2_in);
            (_mm512_maskz_div_ps(apart, hr2, r), hr2, w)
        }
    }

    /// [`super::lambda_sums`], 16 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX-512F (the [`super::Avx512`] proof).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn lambda_sums(
        pos: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> LambdaSums {
        let l = Lanes::new(pos[i], h, h2);
        let zero = _mm512_setzero_ps();
        let (mut w, mut gx, mut gy, mut gz, mut g2) = (zero, zero, zero, zero, zero);
        for chunk in nbrs.chunks(16) {
            let (c, d) = l.load(pos, chunk);
            let (f, hr2, wd) = l.spiky_density(c.live, &d);
            w = _mm512_add_ps(w, wd);
            gx = _mm512_fmadd_ps(f, d.x, gx);
            gy = _mm512_fmadd_ps(f, d.y, gy);
            gz = _mm512_fmadd_ps(f, d.z, gz);
            g2 = _mm512_fmadd_ps(hr2, hr2, g2);
        }
        let [gx, gy, gz, w] = reduce4(gx, gy, gz, w);
        LambdaSums {
            w,
            grad: Vec3A::new(gx, gy, gz),
            grad2: _mm512_reduce_add_ps(g2),
        }
    }

    /// [`super::correction_sum`] (`s_corr` exponent 4 only), 16 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX-512F, and `lambda` must be at least as long as `pos`
    /// ([`super::Sums::correction`] for [`super::Avx512`] checks both).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn correction_sum<const TENSILE: bool>(
        pos: &[Vec3A],
        lambda: &[f32],
        i: usize,
        nbrs: &[u32],
        c: &Correction,
    ) -> Vec3A {
        let l = Lanes::new(pos[i], c.h, c.h2);
        let zero = _mm512_setzero_ps();
        let vk = _mm512_set1_ps(c.k);
        let (vinv, floor) = (_mm512_set1_ps(c.inv_q_dq), _mm512_set1_ps(1e-9));
        let t_rest = _mm512_set1_ps(c.t_rest);
        let li = _mm512_set1_ps(lambda[i]);
        let (mut px, mut py, mut pz) = (zero, zero, zero);
        for chunk in nbrs.chunks(16) {
            let (c, d) = l.load(pos, chunk);
            let (live, idx) = (c.live, c.idx);
            let (f, _) = l.spiky(live, &d);
            // SAFETY: the live lanes' indices are below `pos.len() ≤ lambda.len()`.
            let lj = unsafe { gather_f32(lambda.as_ptr(), idx, live) };
            let mut coeff = _mm512_add_ps(li, lj);
            if TENSILE {
                let q = _mm512_sub_ps(l.h2, d.r2);
                let x = _mm512_max_ps(
                    _mm512_mul_ps(_mm512_mul_ps(_mm512_mul_ps(q, q), q), vinv),
                    floor,
                );
                let x2 = _mm512_mul_ps(x, x);
                let t = _mm512_max_ps(_mm512_sub_ps(_mm512_mul_ps(x2, x2), t_rest), zero);
                coeff = _mm512_fnmadd_ps(vk, t, coeff);
            }
            let f = _mm512_mul_ps(coeff, f);
            px = _mm512_fmadd_ps(f, d.x, px);
            py = _mm512_fmadd_ps(f, d.y, py);
            pz = _mm512_fmadd_ps(f, d.z, pz);
        }
        reduce3(px, py, pz)
    }

    /// [`super::curl_sum`], 16 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX-512F, and `vel` must be at least as long as `pos`
    /// ([`super::Sums::curl`] for [`super::Avx512`] checks both).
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
            let (c, d) = l.load(pos, chunk);
            let live = c.live;
            // SAFETY: the chunk was checked against `pos.len()`, and `vel` is as long (the
            // contract).
            let (vx, vy, vz) = unsafe { c.load_xyz(vel) };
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
        if XSPH {
            let [dx, dy, dz, w] = reduce4(ax, ay, az, ws);
            CurlSums {
                omega: reduce3(ox, oy, oz),
                dv: Vec3A::new(dx, dy, dz),
                w,
            }
        } else {
            CurlSums {
                omega: reduce3(ox, oy, oz),
                dv: Vec3A::ZERO,
                w: 0.0,
            }
        }
    }

    /// [`super::eta_sum`], 16 lanes at a time.
    ///
    /// # Safety
    /// As [`curl_sum`], with `omega_len` for `vel` ([`super::Sums::eta`] for [`super::Avx512`]).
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
            let (c, d) = l.load(pos, chunk);
            let (live, idx) = (c.live, c.idx);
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

    /// [`super::xsph_sum`], 16 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX-512F, and `vel` must be at least as long as `pos`
    /// ([`super::Sums::xsph`] for [`super::Avx512`] checks both).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn xsph_sum(
        pos: &[Vec3A],
        vel: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> (Vec3A, f32) {
        let l = Lanes::new(pos[i], h, h2);
        let vi = vel[i];
        let (vix, viy, viz) = (
            _mm512_set1_ps(vi.x),
            _mm512_set1_ps(vi.y),
            _mm512_set1_ps(vi.z),
        );
        let zero = _mm512_setzero_ps();
        let (mut ax, mut ay, mut az, mut ws) = (zero, zero, zero, zero);
        for chunk in nbrs.chunks(16) {
            let (c, d) = l.load(pos, chunk);
            let live = c.live;
            // SAFETY: the chunk was checked against `pos.len()`, and `vel` is as long (the
            // contract).
            let (vx, vy, vz) = unsafe { c.load_xyz(vel) };
            let w = l.poly6(live, &d);
            let (_, _, wd) = l.spiky_density(live, &d);
            ws = _mm512_add_ps(ws, wd);
            ax = _mm512_fmadd_ps(w, _mm512_sub_ps(vx, vix), ax);
            ay = _mm512_fmadd_ps(w, _mm512_sub_ps(vy, viy), ay);
            az = _mm512_fmadd_ps(w, _mm512_sub_ps(vz, viz), az);
        }
        let [ax, ay, az, w] = reduce4(ax, ay, az, ws);
        (Vec3A::new(ax, ay, az), w)
    }

    /// Appends to `out` every staged candidate (but `i`) within `√h2` of `xi`, in order:
    /// 16 candidates a time, kept by a compress-store.
    ///
    /// # Safety
    /// The CPU must support AVX-512F; the stage's arrays must be padded to a multiple of
    /// 16 (as [`super::Stage::fill`] leaves them).
    #[target_feature(enable = "avx512f")]
    pub unsafe fn scan_stage(st: &super::Stage, xi: Vec3A, i: usize, h2: f32, out: &mut Vec<u32>) {
        let (xi_x, xi_y, xi_z) = (
            _mm512_set1_ps(xi.x),
            _mm512_set1_ps(xi.y),
            _mm512_set1_ps(xi.z),
        );
        let vh2 = _mm512_set1_ps(h2);
        let self_idx = _mm512_set1_epi32(i as i32);
        let n = st.idx.len();
        debug_assert!(n.is_multiple_of(super::Stage::LANES));
        out.reserve(n);
        let mut k = 0;
        while k < n {
            // SAFETY: `k + 16 <= n` for every array of the stage (padded); `out` has room
            // for every candidate (reserved above), and `set_len` counts only the kept ones.
            unsafe {
                let xj = _mm512_loadu_ps(st.x.as_ptr().add(k));
                let yj = _mm512_loadu_ps(st.y.as_ptr().add(k));
                let zj = _mm512_loadu_ps(st.z.as_ptr().add(k));
                let idx = _mm512_loadu_si512(st.idx.as_ptr().add(k) as *const __m512i);
                let (dx, dy, dz) = (
                    _mm512_sub_ps(xi_x, xj),
                    _mm512_sub_ps(xi_y, yj),
                    _mm512_sub_ps(xi_z, zj),
                );
                // (x² + y²) + z² without fused multiply-adds: exactly the rounding of
                // the portable path, so a pair at r ≈ h is listed by both or neither.
                let xy = _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy));
                let r2 = _mm512_add_ps(xy, _mm512_mul_ps(dz, dz));
                let keep = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(r2, vh2)
                    & _mm512_cmpneq_epi32_mask(idx, self_idx);
                let len = out.len();
                _mm512_mask_compressstoreu_epi32(out.as_mut_ptr().add(len) as *mut i32, keep, idx);
                out.set_len(len + keep.count_ones() as usize);
            }
            k += super::Stage::LANES;
        }
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2 {
    //! The AVX2 + FMA lane loops: [`super::avx512`]'s, 8 lanes wide, with vector masks
    //! (all-ones lanes) where AVX-512 has mask registers, and a table of permutations
    //! where it has a compress-store. The neighbours are loaded, not gathered: eight
    //! 16-byte loads and a transpose for a `Vec3A` array, eight scalar loads for an `f32`
    //! one, each index checked by the load (`slice::get`). On the AMD EPYC (Zen 3) of
    //! 2026-12-18 the `Vec3A` loads made the solve 1.2–1.3× faster than three gathers,
    //! and the scalar loads were as fast as a gather. Callers must have checked
    //! [`super::Path::Avx2`].

    use super::{Correction, CurlSums, LambdaSums};
    use glam::Vec3A;
    use std::arch::x86_64::*;

    /// Lanes in a group.
    const LANES: usize = 8;

    /// Element `chunk[k]` of `arr` as a vector register, or zeros where `chunk` has no
    /// lane `k` or its index is past `arr` (a dead lane, never summed).
    #[inline]
    fn element(arr: &[Vec3A], chunk: &[u32], k: usize) -> __m128 {
        let v = chunk.get(k).and_then(|&j| arr.get(j as usize));
        v.copied().unwrap_or(Vec3A::ZERO).into()
    }

    /// x, y and z of the elements `chunk[..8]` of `arr`, dead lanes as [`element`]: eight
    /// 16-byte loads and a 4 × 4 transpose in each half, in place of three gathers
    /// (which the Zen 3 cores this path was measured on run slowly).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub fn load_xyz(arr: &[Vec3A], chunk: &[u32]) -> (__m256, __m256, __m256) {
        let pair = |lo: usize| {
            _mm256_insertf128_ps::<1>(
                _mm256_castps128_ps256(element(arr, chunk, lo)),
                element(arr, chunk, lo + 4),
            )
        };
        // t_k = [p_k | p_{k+4}], each p = (x, y, z, w).
        let (t0, t1, t2, t3) = (pair(0), pair(1), pair(2), pair(3));
        // [x0 x1 y0 y1 | x4 x5 y4 y5], [z0 z1 w0 w1 | …], and the same for 2, 3 and 6, 7.
        let (u0, u1) = (_mm256_unpacklo_ps(t0, t1), _mm256_unpackhi_ps(t0, t1));
        let (u2, u3) = (_mm256_unpacklo_ps(t2, t3), _mm256_unpackhi_ps(t2, t3));
        (
            _mm256_shuffle_ps::<0b01_00_01_00>(u0, u2),
            _mm256_shuffle_ps::<0b11_10_11_10>(u0, u2),
            _mm256_shuffle_ps::<0b01_00_01_00>(u1, u3),
        )
    }

    /// The elements `chunk[..8]` of `arr`, dead lanes (no lane `k` in `chunk`, or an
    /// index past `arr`) 0: eight scalar loads, in place of a gather.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub fn load_f32(arr: &[f32], chunk: &[u32]) -> __m256 {
        let at = |k: usize| chunk.get(k).and_then(|&j| arr.get(j as usize)).copied();
        let at = |k| at(k).unwrap_or(0.0);
        _mm256_setr_ps(at(0), at(1), at(2), at(3), at(4), at(5), at(6), at(7))
    }

    /// The mask of the lanes of `chunk[..8]` whose index is below `len` (compared
    /// unsigned: an index of 2³¹ or more is dead too).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub fn live_lanes(chunk: &[u32], len: usize) -> __m256 {
        let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let room = _mm256_cmpgt_epi32(_mm256_set1_epi32(chunk.len().min(LANES) as i32), lane);
        // SAFETY: `room` covers only elements of `chunk`; a masked-off lane is not read.
        let idx = unsafe { _mm256_maskload_epi32(chunk.as_ptr() as *const i32, room) };
        // idx < len, unsigned: flip the sign bits and compare signed.
        let sign = _mm256_set1_epi32(i32::MIN);
        let bound = _mm256_set1_epi32(len.min(u32::MAX as usize) as u32 as i32);
        let below = _mm256_cmpgt_epi32(_mm256_xor_si256(bound, sign), _mm256_xor_si256(idx, sign));
        _mm256_castsi256_ps(_mm256_and_si256(room, below))
    }

    /// One accumulator's 8 lanes folded to 4: the upper half added to the lower.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn fold(v: __m256) -> __m128 {
        _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v))
    }

    /// Sums each of four accumulators across its lanes, all four at once: a fold of the
    /// halves, then two horizontal adds (a fixed order: deterministic).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub fn reduce4(a: __m256, b: __m256, c: __m256, d: __m256) -> [f32; 4] {
        let ab = _mm_hadd_ps(fold(a), fold(b));
        let cd = _mm_hadd_ps(fold(c), fold(d));
        let mut out = [0.0f32; 4];
        // SAFETY: `out` holds four f32.
        unsafe { _mm_storeu_ps(out.as_mut_ptr(), _mm_hadd_ps(ab, cd)) };
        out
    }

    /// Sums each of three accumulators across its lanes ([`reduce4`]).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub fn reduce3(x: __m256, y: __m256, z: __m256) -> Vec3A {
        let [x, y, z, _] = reduce4(x, y, z, _mm256_setzero_ps());
        Vec3A::new(x, y, z)
    }

    /// `x_i − x_j` for 8 neighbours, and `r²`.
    pub struct Delta {
        /// x component.
        pub x: __m256,
        /// y component.
        pub y: __m256,
        /// z component.
        pub z: __m256,
        /// Squared distance.
        pub r2: __m256,
    }

    /// Particle `i` and the kernel radius, broadcast to 8 lanes.
    pub struct Lanes {
        x: __m256,
        y: __m256,
        z: __m256,
        h: __m256,
        h2: __m256,
    }

    impl Lanes {
        /// Broadcasts `xi`, `h` and `h²`.
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        pub fn new(xi: Vec3A, h: f32, h2: f32) -> Self {
            Self {
                x: _mm256_set1_ps(xi.x),
                y: _mm256_set1_ps(xi.y),
                z: _mm256_set1_ps(xi.z),
                h: _mm256_set1_ps(h),
                h2: _mm256_set1_ps(h2),
            }
        }

        /// Loads up to 8 neighbours' offsets from particle `i`, and the live-lane mask.
        /// Lanes whose index is not below `pos.len()` stay dead (loaded as 0, never
        /// summed), as in [`super::avx512::Lanes::load`].
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        pub fn load(&self, pos: &[Vec3A], chunk: &[u32]) -> (__m256, Delta) {
            let live = live_lanes(chunk, pos.len());
            let (xj, yj, zj) = load_xyz(pos, chunk);
            let (x, y, z) = (
                _mm256_sub_ps(self.x, xj),
                _mm256_sub_ps(self.y, yj),
                _mm256_sub_ps(self.z, zj),
            );
            let r2 = _mm256_fmadd_ps(z, z, _mm256_fmadd_ps(y, y, _mm256_mul_ps(x, x)));
            (live, Delta { x, y, z, r2 })
        }

        /// `(h² − r²)³` where `r < h`, else 0.
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        pub fn poly6(&self, live: __m256, d: &Delta) -> __m256 {
            let inside = _mm256_and_ps(live, _mm256_cmp_ps::<_CMP_LT_OQ>(d.r2, self.h2));
            let q = _mm256_sub_ps(self.h2, d.r2);
            _mm256_and_ps(inside, _mm256_mul_ps(_mm256_mul_ps(q, q), q))
        }

        /// `((h − r)²/r, (h − r)²)` where `0 < r < h`, else 0.
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        pub fn spiky(&self, live: __m256, d: &Delta) -> (__m256, __m256) {
            let (f, hr2, _) = self.spiky_density(live, d);
            (f, hr2)
        }

        /// [`Self::spiky`] and the spiky density's `(h − r)³` where `r < h` (a
        /// neighbour on the same point counts `h³`), else 0, from one square root.
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        pub fn spiky_density(&self, live: __m256, d: &Delta) -> (__m256, __m256, __m256) {
            let zero = _mm256_setzero_ps();
            let inside = _mm256_and_ps(live, _mm256_cmp_ps::<_CMP_LT_OQ>(d.r2, self.h2));
            let apart = _mm256_and_ps(inside, _mm256_cmp_ps::<_CMP_GT_OQ>(d.r2, zero));
            let r = _mm256_sqrt_ps(d.r2);
            let hr = _mm256_sub_ps(self.h, r);
            let hr2_in = _mm256_and_ps(inside, _mm256_mul_ps(hr, hr));
            let w = _mm256_mul_ps(hr2_in, hr);
            let hr2 = _mm256_and_ps(apart, hr2_in);
            // 0/0 where r = 0 is NaN, and the mask clears it.
            (_mm256_and_ps(apart, _mm256_div_ps(hr2, r)), hr2, w)
        }
    }

    /// [`super::lambda_sums`], 8 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA (the [`super::Avx2`] proof).
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn lambda_sums(
        pos: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> LambdaSums {
        let l = Lanes::new(pos[i], h, h2);
        let zero = _mm256_setzero_ps();
        let (mut w, mut gx, mut gy, mut gz, mut g2) = (zero, zero, zero, zero, zero);
        for chunk in nbrs.chunks(LANES) {
            let (live, d) = l.load(pos, chunk);
            let (f, hr2, wd) = l.spiky_density(live, &d);
            w = _mm256_add_ps(w, wd);
            gx = _mm256_fmadd_ps(f, d.x, gx);
            gy = _mm256_fmadd_ps(f, d.y, gy);
            gz = _mm256_fmadd_ps(f, d.z, gz);
            g2 = _mm256_fmadd_ps(hr2, hr2, g2);
        }
        let [gx, gy, gz, w] = reduce4(gx, gy, gz, w);
        let [g2, _, _, _] = reduce4(g2, zero, zero, zero);
        LambdaSums {
            w,
            grad: Vec3A::new(gx, gy, gz),
            grad2: g2,
        }
    }

    /// [`super::correction_sum`] (`s_corr` exponent 4 only), 8 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA. (A `lambda` shorter than `pos` would read its
    /// missing multipliers as 0; [`super::Sums::correction`] refuses one.)
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn correction_sum<const TENSILE: bool>(
        pos: &[Vec3A],
        lambda: &[f32],
        i: usize,
        nbrs: &[u32],
        c: &Correction,
    ) -> Vec3A {
        let l = Lanes::new(pos[i], c.h, c.h2);
        let zero = _mm256_setzero_ps();
        let vk = _mm256_set1_ps(c.k);
        let (vinv, floor) = (_mm256_set1_ps(c.inv_q_dq), _mm256_set1_ps(1e-9));
        let t_rest = _mm256_set1_ps(c.t_rest);
        let li = _mm256_set1_ps(lambda[i]);
        let (mut px, mut py, mut pz) = (zero, zero, zero);
        for chunk in nbrs.chunks(LANES) {
            let (live, d) = l.load(pos, chunk);
            let (f, _) = l.spiky(live, &d);
            let lj = load_f32(lambda, chunk);
            let mut coeff = _mm256_add_ps(li, lj);
            if TENSILE {
                let q = _mm256_sub_ps(l.h2, d.r2);
                let x = _mm256_max_ps(
                    _mm256_mul_ps(_mm256_mul_ps(_mm256_mul_ps(q, q), q), vinv),
                    floor,
                );
                let x2 = _mm256_mul_ps(x, x);
                let t = _mm256_max_ps(_mm256_sub_ps(_mm256_mul_ps(x2, x2), t_rest), zero);
                coeff = _mm256_fnmadd_ps(vk, t, coeff);
            }
            let f = _mm256_mul_ps(coeff, f);
            px = _mm256_fmadd_ps(f, d.x, px);
            py = _mm256_fmadd_ps(f, d.y, py);
            pz = _mm256_fmadd_ps(f, d.z, pz);
        }
        reduce3(px, py, pz)
    }

    /// `v_j − v_i` for the neighbours of a chunk (dead lanes as [`load_xyz`]).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn relative_velocity(
        vel: &[Vec3A],
        vi: &[__m256; 3],
        chunk: &[u32],
    ) -> (__m256, __m256, __m256) {
        let (vx, vy, vz) = load_xyz(vel, chunk);
        (
            _mm256_sub_ps(vx, vi[0]),
            _mm256_sub_ps(vy, vi[1]),
            _mm256_sub_ps(vz, vi[2]),
        )
    }

    /// `v_i` broadcast to 8 lanes, x, y, z.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn broadcast(v: Vec3A) -> [__m256; 3] {
        [
            _mm256_set1_ps(v.x),
            _mm256_set1_ps(v.y),
            _mm256_set1_ps(v.z),
        ]
    }

    /// [`super::curl_sum`], 8 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA (the loads check every index).
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn curl_sum<const XSPH: bool>(
        pos: &[Vec3A],
        vel: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> CurlSums {
        let l = Lanes::new(pos[i], h, h2);
        let vi = broadcast(vel[i]);
        let zero = _mm256_setzero_ps();
        let (mut ox, mut oy, mut oz) = (zero, zero, zero);
        let (mut ax, mut ay, mut az, mut ws) = (zero, zero, zero, zero);
        for chunk in nbrs.chunks(LANES) {
            let (live, d) = l.load(pos, chunk);
            let (ux, uy, uz) = relative_velocity(vel, &vi, chunk);
            let (f, _, wd) = l.spiky_density(live, &d);
            let (gx, gy, gz) = (
                _mm256_mul_ps(f, d.x),
                _mm256_mul_ps(f, d.y),
                _mm256_mul_ps(f, d.z),
            );
            // g × u; lanes outside the kernel have f = 0, so g = 0.
            ox = _mm256_add_ps(ox, _mm256_fmsub_ps(gy, uz, _mm256_mul_ps(gz, uy)));
            oy = _mm256_add_ps(oy, _mm256_fmsub_ps(gz, ux, _mm256_mul_ps(gx, uz)));
            oz = _mm256_add_ps(oz, _mm256_fmsub_ps(gx, uy, _mm256_mul_ps(gy, ux)));
            if XSPH {
                let w = l.poly6(live, &d);
                ws = _mm256_add_ps(ws, wd);
                ax = _mm256_fmadd_ps(w, ux, ax);
                ay = _mm256_fmadd_ps(w, uy, ay);
                az = _mm256_fmadd_ps(w, uz, az);
            }
        }
        let omega = reduce3(ox, oy, oz);
        if XSPH {
            let [dx, dy, dz, w] = reduce4(ax, ay, az, ws);
            CurlSums {
                omega,
                dv: Vec3A::new(dx, dy, dz),
                w,
            }
        } else {
            CurlSums {
                omega,
                dv: Vec3A::ZERO,
                w: 0.0,
            }
        }
    }

    /// [`super::eta_sum`], 8 lanes at a time.
    ///
    /// # Safety
    /// As [`curl_sum`].
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn eta_sum(
        pos: &[Vec3A],
        omega_len: &[f32],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> Vec3A {
        let l = Lanes::new(pos[i], h, h2);
        let wi = _mm256_set1_ps(omega_len[i]);
        let zero = _mm256_setzero_ps();
        let (mut ex, mut ey, mut ez) = (zero, zero, zero);
        for chunk in nbrs.chunks(LANES) {
            let (live, d) = l.load(pos, chunk);
            let wj = load_f32(omega_len, chunk);
            let (f, _) = l.spiky(live, &d);
            let s = _mm256_mul_ps(_mm256_sub_ps(wj, wi), f);
            ex = _mm256_fmadd_ps(s, d.x, ex);
            ey = _mm256_fmadd_ps(s, d.y, ey);
            ez = _mm256_fmadd_ps(s, d.z, ez);
        }
        reduce3(ex, ey, ez)
    }

    /// [`super::xsph_sum`], 8 lanes at a time.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA (the loads check every index).
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn xsph_sum(
        pos: &[Vec3A],
        vel: &[Vec3A],
        i: usize,
        nbrs: &[u32],
        h: f32,
        h2: f32,
    ) -> (Vec3A, f32) {
        let l = Lanes::new(pos[i], h, h2);
        let vi = broadcast(vel[i]);
        let zero = _mm256_setzero_ps();
        let (mut ax, mut ay, mut az, mut ws) = (zero, zero, zero, zero);
        for chunk in nbrs.chunks(LANES) {
            let (live, d) = l.load(pos, chunk);
            let (ux, uy, uz) = relative_velocity(vel, &vi, chunk);
            let w = l.poly6(live, &d);
            let (_, _, wd) = l.spiky_density(live, &d);
            ws = _mm256_add_ps(ws, wd);
            ax = _mm256_fmadd_ps(w, ux, ax);
            ay = _mm256_fmadd_ps(w, uy, ay);
            az = _mm256_fmadd_ps(w, uz, az);
        }
        let [ax, ay, az, w] = reduce4(ax, ay, az, ws);
        (Vec3A::new(ax, ay, az), w)
    }

    /// For each 8-bit mask of kept lanes, the permutation that moves the kept lanes to
    /// the front in their order: AVX2's stand-in for a compress-store.
    const COMPRESS: [[u32; 8]; 256] = {
        let mut table = [[0u32; 8]; 256];
        let mut mask = 0;
        while mask < 256 {
            let (mut lane, mut kept) = (0, 0);
            while lane < 8 {
                if mask & (1 << lane) != 0 {
                    table[mask][kept] = lane as u32;
                    kept += 1;
                }
                lane += 1;
            }
            mask += 1;
        }
        table
    };

    /// Appends to `out` every staged candidate (but `i`) within `√h2` of `xi`, in order:
    /// 8 candidates a time, the kept ones moved to the front by [`COMPRESS`] and all 8
    /// stored, of which the kept are counted.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA; the stage's arrays must be padded to a multiple
    /// of 8 (as [`super::Stage::fill`] leaves them, to 16).
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn scan_stage(st: &super::Stage, xi: Vec3A, i: usize, h2: f32, out: &mut Vec<u32>) {
        let (xi_x, xi_y, xi_z) = (
            _mm256_set1_ps(xi.x),
            _mm256_set1_ps(xi.y),
            _mm256_set1_ps(xi.z),
        );
        let vh2 = _mm256_set1_ps(h2);
        let self_idx = _mm256_set1_epi32(i as i32);
        let n = st.idx.len();
        debug_assert!(n.is_multiple_of(LANES));
        out.reserve(n);
        let mut k = 0;
        while k < n {
            // SAFETY: `k + 8 <= n` for every array of the stage (padded); `out` has room
            // for 8 past its length while at most `k` of the `n` reserved are kept, and
            // `set_len` counts only the kept ones.
            unsafe {
                let xj = _mm256_loadu_ps(st.x.as_ptr().add(k));
                let yj = _mm256_loadu_ps(st.y.as_ptr().add(k));
                let zj = _mm256_loadu_ps(st.z.as_ptr().add(k));
                let idx = _mm256_loadu_si256(st.idx.as_ptr().add(k) as *const __m256i);
                let (dx, dy, dz) = (
                    _mm256_sub_ps(xi_x, xj),
                    _mm256_sub_ps(xi_y, yj),
                    _mm256_sub_ps(xi_z, zj),
                );
                // (x² + y²) + z² without fused multiply-adds: exactly the rounding of
                // the portable path, so a pair at r ≈ h is listed by both or neither.
                let xy = _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy));
                let r2 = _mm256_add_ps(xy, _mm256_mul_ps(dz, dz));
                let near = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(r2, vh2));
                let me = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(idx, self_idx)));
                let keep = (near & !me) as usize & 0xFF;
                let order = _mm256_loadu_si256(COMPRESS[keep].as_ptr() as *const __m256i);
                let len = out.len();
                _mm256_storeu_si256(
                    out.as_mut_ptr().add(len) as *mut __m256i,
                    _mm256_permutevar8x32_epi32(idx, order),
                );
                out.set_len(len + keep.count_ones() as usize);
            }
            k += LANES;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Particle 0 at the origin and `n` neighbours scattered within 1.2 `h` (some outside
    /// the kernel), one on particle 0's own point, with velocities, multipliers and
    /// vorticity magnitudes; a small deterministic generator stands in for a seed.
    fn neighbourhood(n: usize, h: f32) -> (Vec<Vec3A>, Vec<Vec3A>, Vec<f32>, Vec<f32>) {
        let mut state = 0x9E37_79B9u32;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32 * 2.0 - 1.0
        };
        let mut pos = vec![Vec3A::ZERO];
        let mut vel = vec![Vec3A::new(0.1, -0.2, 0.3)];
        for k in 0..n {
            let p = if k == 3 {
                Vec3A::ZERO
            } else {
                0.7 * h * Vec3A::new(next(), next(), next())
            };
            pos.push(p);
            vel.push(Vec3A::new(next(), next(), next()));
        }
        let lambda = (0..=n).map(|_| -next().abs()).collect();
        let omega = (0..=n).map(|_| next().abs()).collect();
        (pos, vel, lambda, omega)
    }

    fn close(a: f32, b: f32, scale: f32) -> bool {
        (a - b).abs() <= 1e-5 * scale.max(1e-12)
    }

    fn close3(a: Vec3A, b: Vec3A, scale: f32) -> bool {
        (0..3).all(|k| close(a[k], b[k], scale))
    }

    /// Every lane sum gives the portable loop's answer, to rounding, at each count around
    /// the 16-lane boundaries (an empty list, a partial chunk, exact chunks, a tail).
    fn agree_with_portable(lanes: impl Sums) {
        let (h, h2) = (0.2f32, 0.04f32);
        let c = Correction {
            h,
            h2,
            k: 0.1,
            inv_q_dq: 1.0 / (h2 - 0.0016).powi(3),
            t_rest: 0.01,
        };
        for n in [0, 1, 3, 4, 15, 16, 17, 31, 32, 33, 47, 48, 49] {
            let (pos, vel, lambda, omega) = neighbourhood(n, h);
            let nbrs: Vec<u32> = (1..=n as u32).collect();
            let (p, l) = (
                lambda_sums(&pos, 0, &nbrs, h, h2),
                lanes.lambda(&pos, 0, &nbrs, h, h2),
            );
            let scale = h * h * h * (n as f32 + 1.0);
            assert!(close(p.w, l.w, scale), "{n}: w {p:?} vs {l:?}");
            assert!(close3(p.grad, l.grad, scale), "{n}: grad {p:?} vs {l:?}");
            assert!(
                close(p.grad2, l.grad2, scale * h),
                "{n}: grad2 {p:?} vs {l:?}"
            );
            let (p, l) = (
                correction_sum::<true>(&pos, &lambda, 0, &nbrs, &c, 4),
                lanes.correction::<true>(&pos, &lambda, 0, &nbrs, &c, 4),
            );
            assert!(close3(p, l, 2.0 * scale), "{n}: correction {p} vs {l}");
            let (p, l) = (
                curl_sum::<true>(&pos, &vel, 0, &nbrs, h, h2),
                lanes.curl::<true>(&pos, &vel, 0, &nbrs, h, h2),
            );
            assert!(
                close3(p.omega, l.omega, 2.0 * scale),
                "{n}: curl {p:?} vs {l:?}"
            );
            assert!(
                close3(p.dv, l.dv, 2.0 * scale * h2),
                "{n}: xsph {p:?} vs {l:?}"
            );
            assert!(close(p.w, l.w, scale), "{n}: density {p:?} vs {l:?}");
            let (p, l) = (
                eta_sum(&pos, &omega, 0, &nbrs, h, h2),
                lanes.eta(&pos, &omega, 0, &nbrs, h, h2),
            );
            assert!(close3(p, l, scale), "{n}: eta {p} vs {l}");
            let (p, l) = (
                xsph_sum(&pos, &vel, 0, &nbrs, h, h2),
                lanes.xsph(&pos, &vel, 0, &nbrs, h, h2),
            );
            assert!(
                close3(p.0, l.0, 2.0 * scale * h2),
                "{n}: xsph {p:?} vs {l:?}"
            );
            assert!(close(p.1, l.1, scale), "{n}: xsph density {p:?} vs {l:?}");
        }
    }

    #[test]
    fn the_lanes_sum_what_the_portable_loops_sum_at_every_chunk_boundary() {
        // Every path this CPU has (the CI machines have AVX2 at least; where there are
        // none but the portable path, the test checks the harness against itself).
        for path in Path::available() {
            match path {
                #[cfg(target_arch = "x86_64")]
                Path::Avx512(cpu) => agree_with_portable(cpu),
                #[cfg(target_arch = "x86_64")]
                Path::Avx2(cpu) => agree_with_portable(cpu),
                _ => agree_with_portable(Portable),
            }
        }
    }

    /// A damaged list (indices past the arrays, with the sign bit set among them) sums
    /// as if those entries were not there: the lanes check every index, so they never
    /// read outside the arrays (the portable loops' indexing panics instead).
    fn ignore_indices_past_the_arrays(lanes: impl Sums) {
        let (h, h2) = (0.2f32, 0.04f32);
        let (pos, vel, lambda, _) = neighbourhood(20, h);
        let clean: Vec<u32> = (1..=20).collect();
        let len = pos.len() as u32;
        let mut damaged = clean.clone();
        for (k, bad) in [len, len + 1, 1 << 31, u32::MAX, 0x7FFF_FFFF]
            .into_iter()
            .enumerate()
        {
            damaged.insert(3 * k + 1, bad);
        }
        let scale = h * h * h * 21.0;
        let (p, l) = (
            lambda_sums(&pos, 0, &clean, h, h2),
            lanes.lambda(&pos, 0, &damaged, h, h2),
        );
        assert!(
            close(p.w, l.w, scale) && close3(p.grad, l.grad, scale),
            "{p:?} vs {l:?}"
        );
        let c = Correction {
            h,
            h2,
            k: 0.1,
            inv_q_dq: 1.0 / (h2 - 0.0016).powi(3),
            t_rest: 0.01,
        };
        let (p, l) = (
            correction_sum::<true>(&pos, &lambda, 0, &clean, &c, 4),
            lanes.correction::<true>(&pos, &lambda, 0, &damaged, &c, 4),
        );
        assert!(close3(p, l, 2.0 * scale), "correction {p} vs {l}");
        let (p, l) = (
            curl_sum::<true>(&pos, &vel, 0, &clean, h, h2),
            lanes.curl::<true>(&pos, &vel, 0, &damaged, h, h2),
        );
        assert!(close3(p.omega, l.omega, 2.0 * scale), "curl {p:?} vs {l:?}");
    }

    #[test]
    fn the_lanes_never_read_past_the_arrays_for_a_damaged_list() {
        let mut lane_paths = 0;
        for path in Path::available() {
            match path {
                #[cfg(target_arch = "x86_64")]
                Path::Avx512(cpu) => ignore_indices_past_the_arrays(cpu),
                #[cfg(target_arch = "x86_64")]
                Path::Avx2(cpu) => ignore_indices_past_the_arrays(cpu),
                _ => continue,
            }
            lane_paths += 1;
        }
        #[cfg(target_arch = "x86_64")]
        assert!(
            lane_paths > 0
                || !(std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")),
            "an x86-64 CPU with AVX2 and FMA has a lane path"
        );
        let _ = lane_paths;
    }

    #[test]
    fn every_path_this_cpu_has_is_listed_fastest_first_and_portable_last() {
        let paths = Path::available();
        assert_eq!(paths.last(), Some(&Path::Portable));
        assert_eq!(paths[0], Path::detect());
        #[cfg(target_arch = "x86_64")]
        {
            let has = |wanted: fn(&Path) -> bool| paths.iter().any(wanted);
            assert_eq!(
                has(|p| matches!(p, Path::Avx512(_))),
                std::arch::is_x86_feature_detected!("avx512f")
            );
            assert_eq!(
                has(|p| matches!(p, Path::Avx2(_))),
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            );
        }
    }
}
