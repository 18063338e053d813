//! Quality presets: named points of the measured speed/accuracy trade-off
//! (`fountain bench trade`; the table is in docs/BENCHMARKS.md). A preset sets the two knobs
//! that buy accuracy with time at a fixed resolution: the substeps of a 1/60 s frame
//! and the constraint iterations per substep. Resolution (the particle spacing) stays
//! with the scene, since it changes the scene itself.

use std::str::FromStr;

use super::SceneParams;

/// A named speed/accuracy setting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// 2 substeps of 1/120 s, 2 iterations: about a third of `balanced`'s wall time
    /// (`fountain_small`), the jets within 1 % of ballistic, but a resting 2 m column
    /// 3.4 % short of its volume (`fountain bench converge`; docs/BENCHMARKS.md,
    /// "Choosing speed or accuracy").
    Fast,
    /// 4 substeps of 1/240 s, 4 iterations: the shipped scenes' setting (the default
    /// fountain, shallow water, steps 2 over-relaxed substeps: docs/BENCHMARKS.md). The
    /// jets within 1.4 % of ballistic, the column 0.70 % short.
    Balanced,
    /// 4 substeps of 1/240 s, 16 iterations: the jets within 0.5 %, the column 0.46 %
    /// short, at about three times `balanced`'s wall time.
    Accurate,
}

impl Quality {
    /// Every preset, cheapest first.
    pub const ALL: [Quality; 3] = [Quality::Fast, Quality::Balanced, Quality::Accurate];

    /// The name a scene or a flag uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fast => "fast",
            Self::Balanced => "balanced",
            Self::Accurate => "accurate",
        }
    }

    /// `(substeps per 1/60 s, iterations per substep)`.
    pub fn setting(self) -> (u32, u32) {
        match self {
            Self::Fast => (2, 2),
            Self::Balanced => (4, 4),
            Self::Accurate => (4, 16),
        }
    }

    /// Applies the preset: substeps scaled to the scene's `time.dt` (so a 1/30 s step
    /// gets twice the substeps of a 1/60 s one, at least one), and the iterations, every
    /// one of them run as a plain step (no `target_error`, no `over_relaxation`), as
    /// the presets were measured.
    pub fn apply(self, scene: &mut SceneParams) {
        let (per_frame, iterations) = self.setting();
        let substeps = (per_frame as f32 * scene.time.dt * 60.0).round().max(1.0) as u32;
        scene.time.substeps = substeps.min(1000);
        scene.solver.iterations = iterations;
        scene.solver.run_every_iteration_plain();
    }
}

/// A name that is not a preset.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown quality preset `{0}`: allowed fast, balanced, accurate")]
pub struct UnknownQuality(pub String);

impl FromStr for Quality {
    type Err = UnknownQuality;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|q| q.name() == s)
            .ok_or_else(|| UnknownQuality(s.into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused() {
        for q in Quality::ALL {
            assert_eq!(q.name().parse::<Quality>(), Ok(q));
        }
        let e = "fastest".parse::<Quality>().unwrap_err();
        assert!(e.to_string().contains("fast, balanced, accurate"));
    }

    #[test]
    fn a_preset_runs_plain_steps_whatever_the_scene_saved() {
        let mut s = SceneParams::default();
        s.solver.target_error = Some(0.05);
        s.solver.over_relaxation = 1.45;
        Quality::Balanced.apply(&mut s);
        assert_eq!(s.solver.target_error, None);
        assert_eq!(s.solver.over_relaxation, 1.0);
    }

    #[test]
    fn presets_scale_substeps_with_the_step_and_stay_valid() {
        let mut s = SceneParams::default();
        Quality::Fast.apply(&mut s);
        assert_eq!((s.time.substeps, s.solver.iterations), (2, 2));
        s.time.dt = 1.0 / 30.0;
        Quality::Accurate.apply(&mut s);
        assert_eq!((s.time.substeps, s.solver.iterations), (8, 16));
        s.validate().unwrap();
        s.time.dt = 1e-4;
        Quality::Fast.apply(&mut s);
        assert_eq!(s.time.substeps, 1);
        // Cost order: more substeps × iterations for each step up.
        let work: Vec<u32> = Quality::ALL
            .iter()
            .map(|q| q.setting().0 * q.setting().1)
            .collect();
        assert!(work.windows(2).all(|w| w[1] > w[0]));
    }
}
