//! Physical validation: the dam break against Martin & Moyce (1952).
//!
//! A column of water `a` wide and `2a` high stands at the `x = min` end of a long tank
//! and is released at `t = 0`. The literature compares the surge front `x(t)` in the
//! non-dimensional form `Z = x/a` against `T = t·√(2g/a)` (Martin & Moyce's `T = n t
//! √(g/a)` with `n² = 2`, the column's height over its width).

use glam::Vec3A;

use crate::sim::{InvalidParam, SceneParams, World};

/// Martin, J. C. & Moyce, W. J. (1952), "Part IV. An experimental study of the collapse
/// of liquid columns on a rigid horizontal plane", Phil. Trans. R. Soc. Lond. A 244,
/// 312–324: the surge front of the `n² = 2` column (height `2a`), as `(T, Z)`.
///
/// Transcribed from memory of the table as it is reproduced in SPH and MPS validation
/// papers (e.g. Koshizuka & Oka 1996, Colagrossi & Landrini 2003), not from the original:
/// the `Z` values step by 0.5 in over the 2¼ in column as the experiment measured them;
/// the `T` values may be off by a few hundredths. Checked against an independent
/// digitisation of the paper's Figure 3 (`n² = 2`, `a = 2.25 in`, the one PySPH's
/// dam-break example uses): interpolated at these `T`, the two differ by at most 0.09 in
/// `Z` (RMS 0.05) over `0.83 ≤ T ≤ 3.33`, against the solver's RMS deviation of 0.14 at
/// the defaults (`fountain bench dambreak`, 2026-12-17; 0.6 before the walls counted).
pub const MARTIN_MOYCE_N2_2: [(f64, f64); 15] = [
    (0.41, 1.11),
    (0.84, 1.22),
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.83, 2.11),
    (1.98, 2.33),
    (2.20, 2.56),
    (2.32, 2.78),
    (2.51, 3.00),
    (2.65, 3.22),
    (2.83, 3.44),
    (2.98, 3.67),
    (3.11, 3.89),
    (3.33, 4.11),
];

/// Koshizuka, S. & Oka, Y. (1996), "Moving-particle semi-implicit method for
/// fragmentation of incompressible fluid", Nucl. Sci. Eng. 123, 421–434: their own
/// experiment, a column `a` = 0.146 m wide and `2a` high, its surge front as `(T, Z)`
/// in the same form as [`MARTIN_MOYCE_N2_2`].
///
/// A second experiment of the same column, for how far two experiments agree. These
/// are the points of the independent digitisation of the paper's figure that PySPH's
/// dam-break example plots (`pysph/examples/db_exp_data.py`), less its `(0, 1)`: a
/// digitisation, so each point may be off by a few hundredths in `T` and `Z`. Against
/// Martin & Moyce interpolated at its `T` it runs 4–6 % ahead up to `T ≈ 1.5` and
/// 6–9 % behind from `T ≈ 2.3` on (docs/PHYSICS.md, "What is left").
pub const KOSHIZUKA_OKA_1996: [(f64, f64); 8] = [
    (0.381, 1.111),
    (0.769, 1.252),
    (1.153, 1.505),
    (1.537, 1.892),
    (1.935, 2.241),
    (2.323, 2.615),
    (2.719, 3.003),
    (3.096, 3.624),
];

/// How much of the column's water the surge front leaves out as spray ahead of it, as a
/// fraction of the column's volume: 0.25 %, three particles of the 1,200 at the default
/// spacing 0.1. A share of the water, not a count of particles, so that the front is the
/// same measure at every spacing (three particles at spacing 0.05 are an eighth of the
/// water, and the front they left read 2.3 points further ahead: docs/PHYSICS.md, "What
/// is left").
pub const FRONT_SPRAY: f64 = 0.0025;

/// How near the floor the surge front is measured, in column widths `a` (two spacings at
/// the default 0.1 and `a = 1 m`).
pub const FRONT_NEAR: f32 = 0.2;

/// The surge front, m from the tank's back wall `x0`: the largest `x` among particles
/// within `near` of the floor `z0`, once the `spray` furthest ahead are left out (water
/// that left the front), plus half a `spacing` (a particle stands for the cube of water
/// around it, so the initial column's front is at `a`, not `a − spacing/2`). 0 when no
/// particle is near the floor. [`Column::front`] chooses `near` and `spray` for a column.
pub fn surge_front(
    positions: &[Vec3A],
    x0: f32,
    z0: f32,
    near: f32,
    spacing: f32,
    spray: usize,
) -> f32 {
    let mut xs: Vec<f32> = positions
        .iter()
        .filter(|p| p.z - z0 <= near)
        .map(|p| p.x - x0)
        .collect();
    if xs.is_empty() {
        return 0.0;
    }
    let k = xs.len() - 1 - spray.min(xs.len() - 1);
    *xs.select_nth_unstable_by(k, f32::total_cmp).1 + 0.5 * spacing
}

/// `Z(T)` at `t`, linearly interpolated in a series sorted by `T`; `None` outside it.
pub fn interpolate(series: &[(f64, f64)], t: f64) -> Option<f64> {
    let i = series.partition_point(|&(ti, _)| ti < t);
    if i == series.len() {
        return None;
    }
    let (t1, z1) = series[i];
    if t1 == t {
        return Some(z1);
    }
    let (t0, z0) = *series.get(i.checked_sub(1)?)?;
    Some(z0 + (z1 - z0) * (t - t0) / (t1 - t0))
}

/// A run's front at one of an experiment's points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Deviation {
    /// The experiment's `T`.
    pub t: f64,
    /// The run's `Z` there, interpolated.
    pub z: f64,
    /// The experiment's `Z`.
    pub z_exp: f64,
}

impl Deviation {
    /// `(Z − Z_exp) / Z_exp`: negative where the run lags.
    pub fn relative(&self) -> f64 {
        (self.z - self.z_exp) / self.z_exp
    }
}

/// `series` at each of `reference`'s points that it covers, in the reference's order.
pub fn deviations(series: &[(f64, f64)], reference: &[(f64, f64)]) -> Vec<Deviation> {
    reference
        .iter()
        .filter_map(|&(t, z_exp)| {
            let z = interpolate(series, t)?;
            Some(Deviation { t, z, z_exp })
        })
        .collect()
}

/// The mean of the points' [`Deviation::relative`] (signed; 0 for none).
pub fn mean_relative(devs: &[Deviation]) -> f64 {
    devs.iter().map(Deviation::relative).sum::<f64>() / devs.len().max(1) as f64
}

/// Root-mean-square difference of `series` from `reference`, at the reference's `T`
/// values that the series covers, and how many it covered.
pub fn rms_deviation(series: &[(f64, f64)], reference: &[(f64, f64)]) -> (f64, usize) {
    let diffs: Vec<f64> = deviations(series, reference)
        .iter()
        .map(|d| d.z - d.z_exp)
        .collect();
    if diffs.is_empty() {
        return (f64::NAN, 0);
    }
    let ms = diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64;
    (ms.sqrt(), diffs.len())
}

/// The dam-break geometry a scene implies: its first block is the column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Column {
    /// Column width `a`, m.
    pub a: f32,
    /// The tank's back wall, m.
    pub x0: f32,
    /// The floor, m.
    pub z0: f32,
    /// The column's volume, m³.
    pub volume: f32,
}

impl Column {
    /// The column of a dam-break scene, or an error naming the missing block.
    pub fn of(scene: &SceneParams) -> Result<Self, InvalidParam> {
        let b = scene.fluid.blocks.first().ok_or_else(|| InvalidParam {
            key: "fluid.blocks".into(),
            value: "[]".into(),
            allowed: "a first block: the dam-break column".into(),
        })?;
        if scene.fountain.enabled {
            return Err(InvalidParam {
                key: "fountain.enabled".into(),
                value: "true".into(),
                allowed: "false: a dam break has no pump (this looks like a fountain scene)".into(),
            });
        }
        Ok(Self {
            a: b.max[0] - b.min[0],
            x0: scene.basin.min[0],
            z0: scene.basin.min[2],
            volume: (0..3).map(|k| b.max[k] - b.min[k]).product(),
        })
    }

    /// The surge front of `positions` at particle `spacing`, m from the back wall:
    /// [`surge_front`] within [`FRONT_NEAR`] column widths of the floor, leaving out the
    /// particles that hold [`FRONT_SPRAY`] of the column's water.
    pub fn front(&self, positions: &[Vec3A], spacing: f32) -> f32 {
        let spray = (FRONT_SPRAY * self.volume as f64 / (spacing as f64).powi(3)).round();
        surge_front(
            positions,
            self.x0,
            self.z0,
            FRONT_NEAR * self.a,
            spacing,
            spray as usize,
        )
    }

    /// `T = t·√(2g/a)` for simulated time `t`.
    pub fn t_star(&self, t: f64, g: f64) -> f64 {
        t * (2.0 * g / self.a as f64).sqrt()
    }
}

/// Runs a dam-break scene for `frames` steps and returns `(T, Z)` after each (and at
/// `t = 0` first), the front measured by [`Column::front`].
pub fn run_dam_break(scene: SceneParams, frames: u64) -> Result<Vec<(f64, f64)>, InvalidParam> {
    let column = Column::of(&scene)?;
    let g = glam::Vec3::from(scene.gravity).length() as f64;
    let spacing = scene.fluid.spacing;
    let mut world = World::new(scene)?;
    let front = |w: &World| {
        let x = column.front(&w.particles().pos, spacing);
        (column.t_star(w.time(), g), (x / column.a) as f64)
    };
    let mut out = vec![front(&world)];
    for _ in 0..frames {
        world.step();
        out.push(front(&world));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_front_ignores_a_few_splash_particles() {
        let mut pos: Vec<Vec3A> = (0..100)
            .map(|i| Vec3A::new(0.05 + 0.1 * (i % 10) as f32, 0.0, 0.05))
            .collect();
        // Three drops far ahead on the floor, one high above it.
        pos.extend([4.0, 4.1, 4.2].map(|x| Vec3A::new(x, 0.0, 0.0)));
        pos.push(Vec3A::new(3.0, 0.0, 1.0));
        let x = surge_front(&pos, 0.0, 0.0, 0.2, 0.1, 3);
        assert!((x - 1.0).abs() < 1e-6, "{x}");
        assert_eq!(surge_front(&[], 0.0, 0.0, 0.2, 0.1, 3), 0.0);
        // A single particle is its own front.
        let one = surge_front(&[Vec3A::new(0.3, 0.0, 0.0)], 0.0, 0.0, 0.2, 0.1, 3);
        assert!((one - 0.35).abs() < 1e-6);
    }

    #[test]
    fn the_front_leaves_out_the_same_water_at_every_spacing() {
        let column = Column {
            a: 1.0,
            x0: 0.0,
            z0: 0.0,
            volume: 1.2,
        };
        for spacing in [0.1f32, 0.05, 0.025] {
            // A sheet of water one particle deep reaching x = 2 across the 0.6 m tank.
            let n = |len: f32| (len / spacing).round() as usize;
            let mut pos: Vec<Vec3A> = (0..n(2.0) * n(0.6))
                .map(|k| {
                    let (i, j) = (k % n(2.0), k / n(2.0));
                    Vec3A::new((i as f32 + 0.5) * spacing, (j as f32 + 0.5) * spacing, 0.0)
                })
                .collect();
            // 0.003 m³ of spray ahead of it (0.25 % of the column): three particles at
            // spacing 0.1, twenty-four at 0.05.
            let spray = (0.003 / spacing.powi(3)).round() as usize;
            pos.extend((0..spray).map(|k| Vec3A::new(3.0 + 1e-4 * k as f32, 0.3, 0.0)));
            let front = column.front(&pos, spacing);
            assert!(
                (front - 2.0).abs() < 1e-4,
                "spacing {spacing}: front {front}"
            );
            // With as much again further ahead, the first is water the front reaches.
            pos.extend((0..spray).map(|k| Vec3A::new(3.5 + 1e-4 * k as f32, 0.3, 0.0)));
            let front = column.front(&pos, spacing);
            assert!(
                (3.0..3.1).contains(&front),
                "spacing {spacing}: front {front}"
            );
        }
    }

    #[test]
    fn interpolation_and_deviation() {
        let s = [(0.0, 1.0), (1.0, 2.0), (2.0, 4.0)];
        assert_eq!(interpolate(&s, 0.5), Some(1.5));
        assert_eq!(interpolate(&s, 2.0), Some(4.0));
        assert_eq!(interpolate(&s, 0.0), Some(1.0));
        assert_eq!(interpolate(&s, 2.5), None);
        assert_eq!(interpolate(&s, -1.0), None);
        let (rms, n) = rms_deviation(&s, &[(0.5, 1.0), (1.5, 3.0), (9.0, 0.0)]);
        assert_eq!(n, 2);
        assert!((rms - (0.125f64).sqrt()).abs() < 1e-12, "{rms}");
        let d = deviations(&s, &[(0.5, 1.0), (9.0, 0.0), (1.5, 4.0)]);
        assert_eq!(
            d,
            [
                Deviation {
                    t: 0.5,
                    z: 1.5,
                    z_exp: 1.0
                },
                Deviation {
                    t: 1.5,
                    z: 3.0,
                    z_exp: 4.0
                },
            ]
        );
        assert_eq!((d[0].relative(), d[1].relative()), (0.5, -0.25));
        assert_eq!(mean_relative(&d), 0.125);
        assert_eq!(mean_relative(&[]), 0.0);
    }

    #[test]
    fn the_experiments_are_monotonic() {
        for w in MARTIN_MOYCE_N2_2
            .windows(2)
            .chain(KOSHIZUKA_OKA_1996.windows(2))
        {
            assert!(w[1].0 > w[0].0 && w[1].1 > w[0].1);
        }
    }
}
