//! The real-time governor: keeps a paced run in real time by trading solver work for
//! speed. Pure: it is given each step's wall time and answers with the setting for the
//! next step, so a test drives it with synthetic timings and the node loop (or
//! `fountain simulate --governor`) with measured ones.
//!
//! Its ladder, from the most accurate rung down: the scene's effects rate, substeps,
//! solve and the ceiling's iterations; then, for a scene whose vorticity or XSPH act
//! every substep, the same with the effects once a step (`time.effects = "step"`, which
//! the physics tests show costs no accuracy the laws can see: docs/SOLVER.md); then fewer
//! substeps, down to the substep floor; then, for a scene whose solve has no target (or a
//! tighter one), a solve that stops at a target mean compression (`solver.target_error`,
//! [`TargetRung`]); then, for a solve that stops at a target with plain steps,
//! over-relaxed ones (`solver.over_relaxation`, [`RelaxRung`]); then fewer iterations,
//! down to the floor. Raising climbs back the same way. Over-relaxed steps go after the
//! target because they save only where a solve stops at one (they meet it in fewer
//! corrections: the default fountain's pool at 2 substeps mostly in 2 instead of the cap
//! of 4, docs/SOLVER.md, "Over-relaxed steps"), and before the iterations because they
//! keep the converged answer where a lower cap does not. The target goes before the
//! iterations because it takes only the iterations the water does not need: it saves
//! where the target is met (shallow water: the default fountain's solve 1.45–1.49×
//! faster) and costs no more accuracy than the target itself
//! (docs/SOLVER.md, "Stopping at a target"), where a lower cap takes iterations from
//! every substep, met or not. Substeps go before iterations because they are the better
//! buy:
//! `fountain bench converge` measures 4 iterations at 2 substeps of a 1/60 s frame
//! cheaper than 1 iteration at 4 (2.1 against 2.6 wall s) and closer to physics (a
//! resting column loses 1.7 % of its volume, not 2.5 %; the jets stay within 1 % of
//! ballistic): docs/BENCHMARKS.md, "The real-time governor". The CFL limit still adds
//! substeps where the fastest particle needs them (`time.max_cfl`), so the rung lowers
//! only the count a step starts from.
//!
//! Lowering is immediate (an overrun is late already), raising needs `patience`
//! consecutive steps of slack: the band between `slack` and `overrun` of the budget is
//! the hysteresis that stops it oscillating between two counts.
//!
//! The node loop (`fountain run --governor`, or `[governor] enabled` in the node config)
//! and `fountain simulate --governor` call [`Governor::observe`] after each step and
//! [`World::set_iterations`](super::World::set_iterations) with the answer.

use std::time::Duration;

use super::params::{EffectRate, SolverParams, TimeParams};

/// How the governor decides.
#[derive(Clone, Debug, PartialEq)]
pub struct GovernorParams {
    /// Wall time a step may take: the simulated `dt` for real time.
    pub budget: Duration,
    /// Fewest iterations it will go down to (default: `1`).
    pub floor: u32,
    /// Most iterations it will go up to (default: the scene's `solver.iterations`).
    pub ceiling: u32,
    /// A step slower than this fraction of the budget lowers the iterations (default:
    /// `0.9`, leaving room for publishing).
    pub overrun: f32,
    /// A step faster than this fraction of the budget counts as slack (default: `0.6`).
    pub slack: f32,
    /// Consecutive slack steps before it raises by one (default: `10`).
    pub patience: u32,
    /// Whether the effects rate is a rung above the iterations: the scene runs vorticity
    /// or XSPH every substep, so once a step is a saving (default: `false`).
    pub effects_rung: bool,
    /// The substeps it may take away before an iteration, from the scene's count (where
    /// it starts) down to a floor; `None` (the default) where the scene's count stands.
    pub substeps: Option<Span>,
    /// The target it may stop the solve at before it takes an iteration; `None` (the
    /// default) where the scene's solve stands.
    pub target: Option<TargetRung>,
    /// The over-relaxation it may take, once the solve stops at a target, before it
    /// takes an iteration; `None` (the default) where the scene's steps stand.
    pub relaxation: Option<RelaxRung>,
}

/// The solve's stopping target as a rung: from the scene's `solver.target_error` (none,
/// or a tighter one), where the governor starts, to `governed`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetRung {
    /// The scene's own target, mean compression in %; `None`: every iteration runs.
    pub scene: Option<f32>,
    /// The target the rung sets, mean compression in %.
    pub governed: f32,
}

impl TargetRung {
    /// The rung from the scene's target to `governed`, or `None` where that saves
    /// nothing: `governed` is 0 (the rung is off), or the scene stops its solve at
    /// `governed` or a looser target already.
    pub fn new(scene: Option<f32>, governed: f32) -> Option<Self> {
        (governed > 0.0 && scene.is_none_or(|s| s < governed)).then_some(Self { scene, governed })
    }
}

/// Over-relaxed steps as a rung: from the scene's `solver.over_relaxation`, where the
/// governor starts, to `governed`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelaxRung {
    /// The scene's own ω (1: plain steps).
    pub scene: f32,
    /// The ω the rung sets.
    pub governed: f32,
}

impl RelaxRung {
    /// The rung from the scene's ω to `governed`, or `None` where that saves nothing:
    /// `governed` is 1 (the rung is off) or no more than the scene's, or no target will
    /// stop the solve at this rung (`targeted`: the scene has one, or the governor's
    /// [`TargetRung`] sets one), so that every iteration runs whatever the steps.
    pub fn new(scene: f32, governed: f32, targeted: bool) -> Option<Self> {
        (targeted && governed > 1.0 && scene < governed).then_some(Self { scene, governed })
    }
}

/// The solve's two rungs for a scene solving as `scene`: the target the governor may
/// stop it at (`governor.target_error`, %) and the over-relaxation it may then give its
/// steps (`governor.over_relaxation`), the second only where a target stops the solve
/// at that rung (the scene's own, or the first rung's).
pub fn solve_rungs(
    scene: &SolverParams,
    target_error: f32,
    over_relaxation: f32,
) -> (Option<TargetRung>, Option<RelaxRung>) {
    let target = TargetRung::new(scene.target_error, target_error);
    let targeted = target.is_some() || scene.target_error.is_some();
    let relaxation = RelaxRung::new(scene.over_relaxation, over_relaxation, targeted);
    (target, relaxation)
}

/// A range of counts a rung moves over: `floor..=ceiling`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Span {
    /// The fewest.
    pub floor: u32,
    /// The most, and where it starts.
    pub ceiling: u32,
}

impl Span {
    /// `floor..=ceiling`, or `None` where that leaves nothing to take away (a floor at
    /// or above the ceiling).
    pub fn new(floor: u32, ceiling: u32) -> Option<Self> {
        let floor = floor.max(1);
        (floor < ceiling).then_some(Self { floor, ceiling })
    }

    /// The substeps a scene stepping as `time` may move over: from its `time.substeps`
    /// down to the fewest that keep a substep within `longest` seconds
    /// (`governor.longest_substep`); `None` for `longest = 0`, or where its substeps are
    /// that short already.
    pub fn within(longest: f32, time: &TimeParams) -> Option<Self> {
        if longest <= 0.0 {
            return None;
        }
        // The slack keeps 1/60 s over 1/120 s at 2 whichever way f32 rounds them.
        let fewest = (time.dt / longest - 1e-3).ceil().max(1.0) as u32;
        Self::new(fewest, time.substeps)
    }
}

impl GovernorParams {
    /// The defaults for a scene stepping `dt` s at up to `ceiling` iterations.
    pub fn new(budget: Duration, ceiling: u32) -> Self {
        Self {
            budget,
            floor: 1,
            ceiling: ceiling.max(1),
            overrun: 0.9,
            slack: 0.6,
            patience: 10,
            effects_rung: false,
            substeps: None,
            target: None,
            relaxation: None,
        }
    }
}

/// What the governor chose after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Choice {
    /// Keep the iterations.
    Hold,
    /// The step overran: the effects once a step, the solve stopped at a target, fewer
    /// substeps or fewer iterations.
    Lower,
    /// Enough slack for long enough: one more iteration, one more substep, the scene's
    /// solve, or the effects every substep.
    Raise,
    /// The step overran at the floor: it cannot keep real time.
    Behind,
}

/// The governor's state.
#[derive(Clone, Debug, PartialEq)]
pub struct Governor {
    params: GovernorParams,
    iterations: u32,
    effects: EffectRate,
    /// The substeps chosen, within [`GovernorParams::substeps`] (unused without it).
    substeps: u32,
    /// Whether the solve stops at [`TargetRung::governed`] (unused without the rung).
    targeted: bool,
    /// Whether the steps are [`RelaxRung::governed`] (unused without the rung).
    relaxed: bool,
    slack_steps: u32,
    last: Choice,
}

impl Governor {
    /// Starts at the ceiling.
    pub fn new(params: GovernorParams) -> Self {
        let floor = params.floor.clamp(1, params.ceiling.max(1));
        let params = GovernorParams { floor, ..params };
        Self {
            iterations: params.ceiling.max(floor),
            effects: EffectRate::Substep,
            substeps: params.substeps.map_or(0, |s| s.ceiling),
            targeted: false,
            relaxed: false,
            params,
            slack_steps: 0,
            last: Choice::Hold,
        }
    }

    /// Iterations for the next step.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// The effects rate for the next step, where [`GovernorParams::effects_rung`] lets
    /// it choose; `None` where the scene's own rate stands.
    pub fn effects(&self) -> Option<EffectRate> {
        self.params.effects_rung.then_some(self.effects)
    }

    /// The substeps the next step starts from, where [`GovernorParams::substeps`] lets it
    /// choose; `None` where the scene's count stands.
    pub fn substeps(&self) -> Option<u32> {
        self.substep_span().map(|(n, _)| n)
    }

    /// The solve's target for the next step (`solver.target_error`: `Some(None)`, every
    /// iteration), where [`GovernorParams::target`] lets it choose; `None` where the
    /// scene's solve stands.
    pub fn target_error(&self) -> Option<Option<f32>> {
        (self.params.target).map(|t| {
            if self.targeted {
                Some(t.governed)
            } else {
                t.scene
            }
        })
    }

    /// The over-relaxation of the next step's solve (`solver.over_relaxation`), where
    /// [`GovernorParams::relaxation`] lets it choose; `None` where the scene's stands.
    pub fn over_relaxation(&self) -> Option<f32> {
        (self.params.relaxation).map(|r| if self.relaxed { r.governed } else { r.scene })
    }

    /// [`Governor::substeps`] with the span it moves them over.
    pub fn substep_span(&self) -> Option<(u32, Span)> {
        self.params.substeps.map(|span| (self.substeps, span))
    }

    /// The last choice.
    pub fn last_choice(&self) -> Choice {
        self.last
    }

    /// The parameters.
    pub fn params(&self) -> &GovernorParams {
        &self.params
    }

    /// Takes the wall time of the step just run (at [`Governor::iterations`]) and
    /// returns the iterations for the next one. An overrun first moves the effects to
    /// once a step (where [`GovernorParams::effects_rung`]), then scales the substeps
    /// (where [`GovernorParams::substeps`]) by the budget's share of the step time (the
    /// solve is most of a step, so cost is about proportional to either), by at least
    /// one, down to their floor, then stops the solve at the target (where
    /// [`GovernorParams::target`]), then over-relaxes its steps (where
    /// [`GovernorParams::relaxation`]), then scales the iterations as the substeps. Slack
    /// raises the iterations to the ceiling, then the scene's steps, then the scene's
    /// solve, then the substeps, then the effects back to every substep, one rung per
    /// `patience` steps.
    pub fn observe(&mut self, step_wall: Duration) -> u32 {
        let p = &self.params;
        let budget = p.budget.as_secs_f64().max(1e-9);
        let load = step_wall.as_secs_f64() / budget;
        let effects_rung = p.effects_rung;
        let target_rung = p.target.is_some();
        let relax_rung = p.relaxation.is_some();
        // At least one fewer, at most in proportion to the overrun, never below `floor`.
        let scaled = |n: u32, floor: u32| {
            let s = (n as f64 * p.overrun as f64 / load).floor() as u32;
            s.min(n - 1).max(floor)
        };
        self.last = if load > p.overrun as f64 {
            self.slack_steps = 0;
            if effects_rung && self.effects == EffectRate::Substep {
                self.effects = EffectRate::Step;
                Choice::Lower
            } else if let Some(span) = p.substeps
                && self.substeps > span.floor
            {
                self.substeps = scaled(self.substeps, span.floor);
                Choice::Lower
            } else if target_rung && !self.targeted {
                self.targeted = true;
                Choice::Lower
            } else if relax_rung && !self.relaxed {
                self.relaxed = true;
                Choice::Lower
            } else if self.iterations <= p.floor {
                Choice::Behind
            } else {
                self.iterations = scaled(self.iterations, p.floor);
                Choice::Lower
            }
        } else if load < p.slack as f64 {
            self.slack_steps += 1;
            if self.slack_steps < p.patience {
                Choice::Hold
            } else if self.iterations < p.ceiling {
                self.slack_steps = 0;
                self.iterations += 1;
                Choice::Raise
            } else if self.relaxed {
                self.slack_steps = 0;
                self.relaxed = false;
                Choice::Raise
            } else if self.targeted {
                self.slack_steps = 0;
                self.targeted = false;
                Choice::Raise
            } else if let Some(span) = p.substeps
                && self.substeps < span.ceiling
            {
                self.slack_steps = 0;
                self.substeps += 1;
                Choice::Raise
            } else if effects_rung && self.effects == EffectRate::Step {
                self.slack_steps = 0;
                self.effects = EffectRate::Substep;
                Choice::Raise
            } else {
                Choice::Hold
            }
        } else {
            self.slack_steps = 0;
            Choice::Hold
        };
        self.iterations
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: f64) -> Duration {
        Duration::from_secs_f64(v * 1e-3)
    }

    /// A machine whose step costs `fixed + per_iteration · iterations` ms.
    fn simulate(g: &mut Governor, fixed: f64, per_it: f64, steps: usize) -> Vec<u32> {
        (0..steps)
            .map(|_| {
                let wall = ms(fixed + per_it * g.iterations() as f64);
                g.observe(wall)
            })
            .collect()
    }

    /// 100 steps with plenty of slack: every state `state` reads on the way back up.
    fn climb<S: PartialEq>(g: &mut Governor, state: impl Fn(&Governor) -> S) -> Vec<S> {
        let mut raises = Vec::new();
        for _ in 0..100 {
            let before = state(g);
            g.observe(ms(1.0));
            if state(g) != before {
                raises.push(state(g));
            }
        }
        raises
    }

    #[test]
    fn an_overrun_lowers_and_slack_raises_after_patience() {
        let mut g = Governor::new(GovernorParams::new(ms(16.0), 8));
        assert_eq!(g.iterations(), 8);
        // 32 ms at 8 iterations: twice the budget. 8 · 0.9/2 = 3.6 → 3.
        assert_eq!(g.observe(ms(32.0)), 3);
        assert_eq!(g.last_choice(), Choice::Lower);
        // A slight overrun still lowers by at least one.
        assert_eq!(g.observe(ms(15.0)), 2);
        // Slack: nothing for patience − 1 steps, then one more.
        for _ in 0..9 {
            assert_eq!(g.observe(ms(2.0)), 2);
            assert_eq!(g.last_choice(), Choice::Hold);
        }
        assert_eq!(g.observe(ms(2.0)), 3);
        assert_eq!(g.last_choice(), Choice::Raise);
    }

    #[test]
    fn the_band_between_slack_and_overrun_holds_and_resets_patience() {
        let mut g = Governor::new(GovernorParams::new(ms(10.0), 6));
        g.observe(ms(20.0)); // 6 → 2
        assert_eq!(g.iterations(), 2);
        for _ in 0..9 {
            g.observe(ms(1.0));
        }
        g.observe(ms(7.0)); // in the band: patience starts over
        for _ in 0..9 {
            assert_eq!(g.observe(ms(1.0)), 2);
        }
        assert_eq!(g.observe(ms(1.0)), 3);
    }

    #[test]
    fn it_never_goes_below_the_floor_or_above_the_ceiling() {
        let mut p = GovernorParams::new(ms(10.0), 4);
        p.floor = 2;
        let mut g = Governor::new(p);
        for _ in 0..5 {
            assert!(g.observe(ms(100.0)) >= 2);
        }
        assert_eq!(g.iterations(), 2);
        assert_eq!(g.last_choice(), Choice::Behind);
        for _ in 0..100 {
            assert!(g.observe(ms(0.1)) <= 4);
        }
        assert_eq!(g.iterations(), 4);
    }

    #[test]
    fn it_settles_without_oscillating_on_a_linear_cost_machine() {
        // 4 ms fixed + 1.5 ms per iteration, 16 ms budget: 7 iterations take 14.5 ms
        // (over 0.9 · 16 = 14.4), 6 take 13 ms (in the band). It must settle at 6.
        let mut g = Governor::new(GovernorParams::new(ms(16.0), 16));
        let its = simulate(&mut g, 4.0, 1.5, 200);
        assert!(its[100..].iter().all(|&i| i == 6), "{:?}", &its[..40]);
        // On a machine with lots of slack it climbs back to the ceiling.
        let mut g = Governor::new(GovernorParams::new(ms(16.0), 16));
        g.observe(ms(100.0));
        let its = simulate(&mut g, 0.5, 0.1, 400);
        assert_eq!(*its.last().unwrap(), 16);
    }

    #[test]
    fn the_effects_go_once_a_step_before_an_iteration_goes_and_come_back_last() {
        let mut p = GovernorParams::new(ms(10.0), 4);
        p.effects_rung = true;
        let mut g = Governor::new(p);
        assert_eq!(
            (g.iterations(), g.effects()),
            (4, Some(EffectRate::Substep))
        );
        // The first overrun takes the effects rung, whatever its size.
        assert_eq!(g.observe(ms(40.0)), 4);
        assert_eq!(
            (g.last_choice(), g.effects()),
            (Choice::Lower, Some(EffectRate::Step))
        );
        // The next lowers the iterations (4 · 0.9/2 = 1.8 → 1).
        assert_eq!(g.observe(ms(20.0)), 1);
        assert_eq!(g.effects(), Some(EffectRate::Step));
        // Slack: the iterations climb back to the ceiling first ...
        let raises = climb(&mut g, |g| (g.iterations(), g.effects()));
        let step = Some(EffectRate::Step);
        // ... and the effects return to every substep last.
        assert_eq!(
            raises,
            [
                (2, step),
                (3, step),
                (4, step),
                (4, Some(EffectRate::Substep))
            ]
        );
        assert_eq!(g.last_choice(), Choice::Hold);
    }

    #[test]
    fn substeps_go_after_the_effects_before_the_iterations_and_come_back_between_them() {
        let mut p = GovernorParams::new(ms(10.0), 4);
        p.effects_rung = true;
        p.substeps = Span::new(2, 4);
        let mut g = Governor::new(p);
        let (sub, step) = (Some(EffectRate::Substep), Some(EffectRate::Step));
        let state = |g: &Governor| (g.iterations(), g.substeps(), g.effects());
        assert_eq!(state(&g), (4, Some(4), sub));
        // The first overrun takes the effects rung, whatever its size.
        g.observe(ms(40.0));
        assert_eq!(state(&g), (4, Some(4), step));
        // A slight overrun takes one substep (4 · 0.9/0.95 = 3.8 → 3) ...
        g.observe(ms(9.5));
        assert_eq!(state(&g), (4, Some(3), step));
        // ... a large one as many as its size asks, down to the floor (3 · 0.9/4 → 2) ...
        g.observe(ms(40.0));
        assert_eq!(
            (state(&g), g.last_choice()),
            ((4, Some(2), step), Choice::Lower)
        );
        // ... and only then the iterations go (4 · 0.9/0.95 = 3.8 → 3).
        g.observe(ms(9.5));
        assert_eq!(state(&g), (3, Some(2), step));
        // Slack climbs back the same way: the iterations, the substeps, the effects.
        let raises = climb(&mut g, state);
        assert_eq!(
            raises,
            [
                (4, Some(2), step),
                (4, Some(3), step),
                (4, Some(4), step),
                (4, Some(4), sub)
            ]
        );
    }

    #[test]
    fn the_target_goes_after_the_substeps_before_the_iterations_and_comes_back_between_them() {
        let mut p = GovernorParams::new(ms(10.0), 4);
        p.effects_rung = true;
        p.substeps = Span::new(2, 4);
        p.target = TargetRung::new(None, 0.05);
        let mut g = Governor::new(p);
        let (sub, step) = (Some(EffectRate::Substep), Some(EffectRate::Step));
        let (all, t) = (Some(None), Some(Some(0.05)));
        let state = |g: &Governor| (g.iterations(), g.substeps(), g.target_error(), g.effects());
        // It starts with the scene's solve: every iteration.
        assert_eq!(state(&g), (4, Some(4), all, sub));
        g.observe(ms(40.0));
        assert_eq!(state(&g), (4, Some(4), all, step));
        g.observe(ms(9.5));
        assert_eq!(state(&g), (4, Some(3), all, step));
        g.observe(ms(40.0));
        assert_eq!(state(&g), (4, Some(2), all, step));
        // At the substeps' floor the next overrun, whatever its size, stops the solve at
        // the target ...
        g.observe(ms(40.0));
        assert_eq!(
            (state(&g), g.last_choice()),
            ((4, Some(2), t, step), Choice::Lower)
        );
        // ... and only then do the iterations go.
        g.observe(ms(9.5));
        assert_eq!(state(&g), (3, Some(2), t, step));
        let raises = climb(&mut g, state);
        assert_eq!(
            raises,
            [
                (4, Some(2), t, step),
                (4, Some(2), all, step),
                (4, Some(3), all, step),
                (4, Some(4), all, step),
                (4, Some(4), all, sub)
            ]
        );
    }

    #[test]
    fn over_relaxed_steps_go_after_the_target_before_the_iterations_and_come_back_first() {
        let mut p = GovernorParams::new(ms(10.0), 4);
        p.substeps = Span::new(2, 3);
        p.target = TargetRung::new(None, 0.05);
        p.relaxation = RelaxRung::new(1.0, 1.45, true);
        let mut g = Governor::new(p);
        let (all, t) = (Some(None), Some(Some(0.05)));
        let (plain, relaxed) = (Some(1.0), Some(1.45));
        let state = |g: &Governor| {
            (
                g.iterations(),
                g.substeps(),
                g.target_error(),
                g.over_relaxation(),
            )
        };
        assert_eq!(state(&g), (4, Some(3), all, plain));
        g.observe(ms(40.0));
        assert_eq!(state(&g), (4, Some(2), all, plain));
        g.observe(ms(40.0));
        assert_eq!(state(&g), (4, Some(2), t, plain));
        // The next overrun, whatever its size, over-relaxes the steps ...
        g.observe(ms(40.0));
        assert_eq!(
            (state(&g), g.last_choice()),
            ((4, Some(2), t, relaxed), Choice::Lower)
        );
        // ... and only then do the iterations go.
        g.observe(ms(9.5));
        assert_eq!(state(&g), (3, Some(2), t, relaxed));
        let raises = climb(&mut g, state);
        assert_eq!(
            raises,
            [
                (4, Some(2), t, relaxed),
                (4, Some(2), t, plain),
                (4, Some(2), all, plain),
                (4, Some(3), all, plain)
            ]
        );
    }

    #[test]
    fn an_over_relaxation_rung_without_a_target_or_a_saving_is_none() {
        // No target at this rung: every iteration runs whatever the steps.
        assert_eq!(RelaxRung::new(1.0, 1.45, false), None);
        // Off, or the scene relaxes as much already.
        assert_eq!(RelaxRung::new(1.0, 1.0, true), None);
        assert_eq!(RelaxRung::new(1.45, 1.45, true), None);
        assert_eq!(RelaxRung::new(1.5, 1.45, true), None);
        let rung = RelaxRung::new(1.2, 1.45, true);
        assert_eq!(
            rung,
            Some(RelaxRung {
                scene: 1.2,
                governed: 1.45
            })
        );
        // A scene with a target of its own: the first overrun relaxes, the next takes
        // iterations.
        let mut p = GovernorParams::new(ms(10.0), 4);
        p.relaxation = rung;
        let mut g = Governor::new(p);
        assert_eq!((g.over_relaxation(), g.target_error()), (Some(1.2), None));
        assert_eq!(g.observe(ms(20.0)), 4);
        assert_eq!(g.over_relaxation(), Some(1.45));
        assert_eq!(g.observe(ms(20.0)), 1);
        // Without the rung the scene's steps stand.
        let g = Governor::new(GovernorParams::new(ms(10.0), 4));
        assert_eq!(g.over_relaxation(), None);
        // A scene's rungs: ω only where a target stops the solve, the scene's or the
        // governor's.
        let plain = SolverParams::default();
        assert_eq!(solve_rungs(&plain, 0.0, 1.45), (None, None));
        let (t, r) = solve_rungs(&plain, 0.05, 1.45);
        assert!(t.is_some() && r.is_some());
        let targeted = SolverParams {
            target_error: Some(0.05),
            ..Default::default()
        };
        assert_eq!(
            solve_rungs(&targeted, 0.0, 1.45),
            (None, RelaxRung::new(1.0, 1.45, true))
        );
    }

    #[test]
    fn a_target_rung_that_saves_nothing_is_none_and_a_tighter_scene_target_is_loosened() {
        assert_eq!(TargetRung::new(None, 0.0), None);
        assert_eq!(TargetRung::new(Some(0.05), 0.05), None);
        assert_eq!(TargetRung::new(Some(0.1), 0.05), None);
        let rung = TargetRung::new(Some(0.01), 0.05);
        assert_eq!(
            rung,
            Some(TargetRung {
                scene: Some(0.01),
                governed: 0.05
            })
        );
        let mut p = GovernorParams::new(ms(10.0), 4);
        p.target = rung;
        let mut g = Governor::new(p);
        assert_eq!(g.target_error(), Some(Some(0.01)));
        // Without effects or substep rungs the first overrun takes the target, the
        // next the iterations.
        assert_eq!(g.observe(ms(20.0)), 4);
        assert_eq!(g.target_error(), Some(Some(0.05)));
        assert_eq!(g.observe(ms(20.0)), 1);
        // Without the rung the scene's solve stands.
        let g = Governor::new(GovernorParams::new(ms(10.0), 4));
        assert_eq!(g.target_error(), None);
    }

    #[test]
    fn the_longest_substep_sets_the_fewest_substeps() {
        let time = |dt: f32, substeps: u32| TimeParams {
            dt,
            substeps,
            ..Default::default()
        };
        let span = |floor, ceiling| Some(Span { floor, ceiling });
        let frame = 0.016666667;
        assert_eq!(Span::within(1.0 / 120.0, &time(frame, 4)), span(2, 4));
        assert_eq!(Span::within(0.008333334, &time(frame, 4)), span(2, 4));
        assert_eq!(Span::within(0.05, &time(frame, 4)), span(1, 4));
        assert_eq!(Span::within(1.0 / 120.0, &time(0.02, 10)), span(3, 10));
        assert_eq!(Span::within(0.0, &time(frame, 4)), None);
        assert_eq!(Span::within(1.0 / 240.0, &time(frame, 4)), None);
        assert_eq!(Span::within(1.0 / 120.0, &time(frame, 2)), None);
    }

    #[test]
    fn a_substep_floor_at_or_above_the_scenes_count_is_no_rung() {
        assert_eq!(Span::new(4, 4), None);
        assert_eq!(Span::new(6, 4), None);
        assert_eq!(
            Span::new(0, 3),
            Some(Span {
                floor: 1,
                ceiling: 3
            })
        );
        let mut p = GovernorParams::new(ms(10.0), 4);
        p.substeps = Span::new(4, 4);
        let mut g = Governor::new(p);
        assert_eq!(g.substeps(), None);
        // Without the rung an overrun goes straight to the iterations.
        assert_eq!(g.observe(ms(20.0)), 1);
        assert_eq!(g.substeps(), None);
    }

    #[test]
    fn without_the_rung_the_effects_are_the_scenes() {
        let mut g = Governor::new(GovernorParams::new(ms(10.0), 4));
        assert_eq!(g.effects(), None);
        assert_eq!(g.observe(ms(40.0)), 1);
        assert_eq!(g.effects(), None);
    }

    #[test]
    fn a_floor_above_the_ceiling_is_clamped() {
        let mut p = GovernorParams::new(ms(10.0), 3);
        p.floor = 9;
        let g = Governor::new(p);
        assert_eq!((g.iterations(), g.params().floor), (3, 3));
    }
}
