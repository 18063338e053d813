//! The faucet: a cylinder on the basin floor that pumps water upward (the paper's §3.1).

use glam::Vec3A;

/// The pump's setting: each particle in the faucet leaves at `speed + jitter · rand()`,
/// one draw a particle a step ([`unit_random`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pump {
    /// Base exit speed, m/s.
    pub speed: f32,
    /// Amplitude of the uniform random variation, m/s.
    pub jitter: f32,
}

/// The faucet region: a vertical cylinder standing on the floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Faucet {
    /// Centre on the floor, m.
    pub center: [f32; 2],
    /// Radius squared, m².
    pub radius2: f32,
    /// Floor height, m.
    pub bottom: f32,
    /// Top of the faucet region, m.
    pub top: f32,
}

impl Faucet {
    /// Whether `p` is inside the faucet.
    #[inline(always)]
    pub fn contains(&self, p: Vec3A) -> bool {
        let dx = p.x - self.center[0];
        let dy = p.y - self.center[1];
        p.z >= self.bottom && p.z <= self.top && dx * dx + dy * dy <= self.radius2
    }
}

/// A uniform number in `[0, 1)` that depends only on its arguments: the pump's jitter
/// for one particle in one step (`counter` is the step, so the same for each of the
/// step's substeps). Counter-based (the SplitMix64 finaliser over a mixed key), so
/// results do not depend on particle order or thread count.
#[inline(always)]
pub fn unit_random(seed: u64, counter: u64, id: u32) -> f32 {
    let mut z = seed
        ^ counter.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (id as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    // 24 random bits: every value is exactly representable and below 1.
    (z >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
}

/// Points left out as spray above the jet's measured top: this many, or 0.5 % of the
/// points measured if that is more. (The surge front leaves out a share of its column's
/// water instead: `validation::FRONT_SPRAY`.)
pub const SPRAY_PARTICLES: usize = 3;

/// How far from the faucet's axis a particle counts as part of the jet, m.
pub const JET_RADIUS: f32 = 0.5;

/// The highest of `values` once the [`SPRAY_PARTICLES`] (or 0.5 %) highest are left out
/// as spray; `None` without values.
pub fn highest_but_spray(mut values: Vec<f32>) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let skip = SPRAY_PARTICLES
        .max(values.len() / 200)
        .min(values.len() - 1);
    let k = values.len() - 1 - skip;
    Some(*values.select_nth_unstable_by(k, f32::total_cmp).1)
}

/// The jet's height above the floor at `floor`, m: among the `points` within
/// [`JET_RADIUS`] of the faucet's axis `axis` (the jet, not the basin's water or what
/// fell back beside it), the highest once a few drops of spray are left out
/// ([`highest_but_spray`]). 0 when no point is that near the axis. The one jet measure:
/// the jet log of `fountain simulate`, the physics checks and the trade benches use it.
pub fn jet_height(points: impl IntoIterator<Item = [f32; 3]>, axis: [f32; 2], floor: f32) -> f64 {
    let [cx, cy] = axis;
    let heights = points
        .into_iter()
        .filter(|&[x, y, _]| (x - cx).hypot(y - cy) < JET_RADIUS)
        .map(|[_, _, z]| z - floor)
        .collect();
    highest_but_spray(heights).map_or(0.0, f64::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_random_is_uniform_in_unit_interval() {
        let n = 100_000;
        let mut sum = 0.0f64;
        let mut buckets = [0u32; 10];
        for id in 0..n {
            let u = unit_random(7, 3, id);
            assert!((0.0..1.0).contains(&u));
            sum += u as f64;
            buckets[(u * 10.0) as usize] += 1;
        }
        assert!((sum / n as f64 - 0.5).abs() < 0.01);
        for b in buckets {
            assert!((b as f64 - 10_000.0).abs() < 500.0, "bucket {b}");
        }
    }

    #[test]
    fn unit_random_depends_on_every_argument() {
        let u = unit_random(1, 2, 3);
        assert_ne!(u, unit_random(2, 2, 3));
        assert_ne!(u, unit_random(1, 3, 3));
        assert_ne!(u, unit_random(1, 2, 4));
        assert_eq!(u, unit_random(1, 2, 3));
    }
}
