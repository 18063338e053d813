//! The loop driven step by step with a mock clock.

use std::cell::RefCell;
use std::rc::Rc;

use super::*;
use crate::sim::SceneParams;
use crate::sim::params::{Block, EffectRate};

/// A 0.3 m block with the faucet at its corner, in a 1 m box: the smallest fountain (the
/// web view's tests use it too).
pub(crate) fn world() -> World {
    let mut scene = SceneParams::default();
    scene.basin.max = [1.0, 1.0, 1.0];
    scene.fluid.blocks.push(Block {
        min: [0.0; 3],
        max: [0.3, 0.3, 0.3],
    });
    scene.fountain.enabled = true;
    scene.fountain.center = Some([0.15, 0.15]);
    World::new(scene).unwrap()
}

/// Records what it was given and hands out queued inputs; can make publishing "cost"
/// mock time.
#[derive(Default)]
struct Probe {
    published: Vec<(u64, f32, Status)>,
    queued: Vec<Result<Input, Rejection>>,
    cost: Duration,
    clock: Option<MockClock>,
}

struct ProbeSink(Rc<RefCell<Probe>>);

impl Sink for ProbeSink {
    fn name(&self) -> &'static str {
        "probe"
    }
    fn publish(&mut self, frame: &Frame, status: &Status) -> Result<(), SinkError> {
        let mut p = self.0.borrow_mut();
        p.published.push((
            frame.diagnostics.step,
            frame.diagnostics.pump_speed,
            status.clone(),
        ));
        if let Some(c) = &p.clock {
            c.advance(p.cost);
        }
        Ok(())
    }
    fn poll(&mut self, inbox: &mut Inbox, _: &Status) {
        for r in self.0.borrow_mut().queued.drain(..) {
            inbox.offer(r);
        }
    }
}

fn node(options: NodeOptions) -> (Node<MockClock>, Rc<RefCell<Probe>>, MockClock) {
    let clock = MockClock::default();
    let probe = Rc::new(RefCell::new(Probe {
        clock: Some(clock.clone()),
        ..Default::default()
    }));
    let mut n = Node::new(world(), clock.clone(), options);
    n.add_sink(Box::new(ProbeSink(probe.clone())));
    (n, probe, clock)
}

fn turns(n: &mut Node<MockClock>, k: usize) {
    for _ in 0..k {
        assert!(n.turn());
    }
}

#[test]
fn paused_node_steps_only_when_asked() {
    let (mut n, probe, _) = node(NodeOptions {
        start_paused: true,
        ..Default::default()
    });
    turns(&mut n, 50);
    assert_eq!(n.status().steps_taken, 0);
    probe.borrow_mut().queued.push(Ok(Input::Step));
    turns(&mut n, 50);
    assert_eq!(n.status().steps_taken, 1, "one step, then paused again");
    probe.borrow_mut().queued.push(Ok(Input::Resume));
    turns(&mut n, 200);
    let after_resume = n.status().steps_taken;
    assert!(after_resume > 5, "{after_resume}");
    probe.borrow_mut().queued.push(Ok(Input::Pause));
    turns(&mut n, 200);
    assert_eq!(n.status().steps_taken, after_resume);
    // A step while running is ignored (it would otherwise be an extra step).
    probe.borrow_mut().queued.push(Ok(Input::Resume));
    probe.borrow_mut().queued.push(Ok(Input::Step));
    turns(&mut n, 1);
    assert!(!n.step_once);
}

#[test]
fn reset_returns_to_step_zero_with_the_initial_state() {
    let (mut n, probe, _) = node(NodeOptions {
        pacing: PacingConfig {
            real_time: false,
            ..Default::default()
        },
        ..Default::default()
    });
    let initial = n.world().positions_by_id();
    turns(&mut n, 10);
    assert_eq!(n.status().steps_taken, 10);
    probe.borrow_mut().queued.push(Ok(Input::Reset));
    n.poll_inputs();
    assert_eq!(n.status().steps_taken, 0);
    assert_eq!(n.world().positions_by_id(), initial);
    turns(&mut n, 1);
    assert_eq!(probe.borrow().published.last().unwrap().0, 0);
}

#[test]
fn real_time_pacing_takes_one_step_per_dt() {
    let (mut n, _, clock) = node(NodeOptions::default());
    let dt = n.world().params().time.dt as f64;
    n.repace();
    let mut guard = 0;
    while clock.now() < Duration::from_secs(2) {
        n.turn();
        guard += 1;
        assert!(guard < 100_000);
    }
    let expected = (2.0 / dt) as i64;
    let got = n.status().steps_taken as i64;
    assert!(
        (got - expected).abs() <= 1,
        "{got} steps in 2 s, expected {expected}"
    );
    assert!((n.status().real_time_factor - 1.0).abs() < 0.05);
    assert_eq!(n.status().behind_warnings, 0);
}

#[test]
fn a_slow_step_is_reported_not_hidden() {
    let (mut n, probe, clock) = node(NodeOptions::default());
    let dt = n.world().params().time.dt as f64;
    // Publishing costs three frames' worth of wall time: the node can reach 1/3 real time.
    probe.borrow_mut().cost = Duration::from_secs_f64(3.0 * dt);
    n.repace();
    while clock.now() < Duration::from_secs(10) {
        n.turn();
    }
    let rtf = n.status().real_time_factor;
    assert!((rtf - 1.0 / 3.0).abs() < 0.05, "rtf {rtf}");
    assert!(n.status().behind_warnings >= 1);
    // It fell behind rather than bursting: about one step per 3 dt.
    let steps = n.status().steps_taken as f64;
    assert!((steps - 10.0 / (3.0 * dt)).abs() < 3.0, "{steps}");
}

#[test]
fn as_fast_as_possible_never_sleeps() {
    let (mut n, _, clock) = node(NodeOptions {
        pacing: PacingConfig {
            real_time: false,
            ..Default::default()
        },
        max_steps: Some(20),
        ..Default::default()
    });
    let stop = AtomicBool::new(false);
    assert!(n.run(&stop).is_empty());
    assert_eq!(n.status().steps_taken, 20);
    assert_eq!(clock.now(), Duration::ZERO);
}

#[test]
fn rejections_are_counted_and_never_reach_the_world() {
    let (mut n, probe, _) = node(NodeOptions::default());
    let before = n.world().pump();
    for r in [
        inputs::validate_pump("test", 1, f32::NAN, 0.0),
        inputs::validate_note("test", 200.0, 1.0, 0.0),
        inputs::validate_pump("test", 9, 1.0, 0.0),
        Err(Rejection::new("test", "truncated CDR")),
    ] {
        probe.borrow_mut().queued.push(r);
    }
    n.poll_inputs();
    assert_eq!(n.status().rejected_inputs, 4);
    assert_eq!(n.world().pump(), before);
}

/// Steps until the pump stops moving (the music's slew limit spreads a change over a
/// few steps), returning the speed it settled at.
fn settle(n: &mut Node<MockClock>) -> f32 {
    let mut last = f32::NAN;
    for _ in 0..100 {
        n.step();
        let s = n.world().pump().speed;
        if s == last {
            return s;
        }
        last = s;
    }
    panic!("the pump never settled: {last}");
}

#[test]
fn a_scene_without_a_score_keeps_its_pump_until_a_note_comes() {
    let (mut n, probe, _) = node(NodeOptions::default());
    let base = n.world().params().fountain.speed;
    for _ in 0..3 {
        n.step();
    }
    assert_eq!(n.world().pump().speed, base);
    probe
        .borrow_mut()
        .queued
        .push(inputs::validate_note("t", 84.0, 1.0, 0.0));
    n.poll_inputs();
    let mapping = n.music().mapping();
    assert_eq!(settle(&mut n), mapping.pitch_speed(84.0));
}

#[test]
fn manual_mode_holds_and_music_mode_hands_back_to_notes() {
    let (mut n, probe, _) = node(NodeOptions::default());
    let mapping = n.music().mapping();
    let note = |p| inputs::validate_note("t", p, 1.0, 0.0);
    probe.borrow_mut().queued.push(note(72.0));
    n.poll_inputs();
    let high = settle(&mut n);
    assert_eq!(high, mapping.pitch_speed(72.0));
    probe
        .borrow_mut()
        .queued
        .extend([inputs::validate_pump("t", 1, 3.0, 0.0), note(90.0)]);
    n.poll_inputs();
    assert_eq!(settle(&mut n), 3.0, "manual holds against notes");
    probe
        .borrow_mut()
        .queued
        .extend([inputs::validate_pump("t", 0, 0.0, 0.0), note(48.0)]);
    n.poll_inputs();
    let low = settle(&mut n);
    assert_eq!(low, mapping.pitch_speed(48.0));
    assert!(low < high && low != 3.0, "{low}");
    assert_eq!(probe.borrow().published.last().unwrap().1, low);
}

#[test]
fn a_note_with_a_duration_ends() {
    let (mut n, probe, _) = node(NodeOptions::default());
    let mapping = n.music().mapping();
    probe
        .borrow_mut()
        .queued
        .push(inputs::validate_note("t", 84.0, 1.0, 0.05));
    n.poll_inputs();
    n.step();
    assert!(n.world().pump().speed > mapping.idle_speed);
    for _ in 0..100 {
        n.step();
    }
    assert_eq!(n.world().pump().speed, mapping.idle_speed, "back to idle");
}

/// A sink whose publishing costs `fixed + per_iteration · iterations + per_solve ·
/// iterations · substeps` of mock time (the cost of a step that is mostly solve), and
/// which keeps every iteration and substep count it saw and every input it was told of.
#[derive(Default)]
struct Machine {
    fixed: Duration,
    per_iteration: Duration,
    per_solve: Duration,
    iterations: Vec<u32>,
    substeps: Vec<u32>,
    applied: Vec<Input>,
    statuses: Vec<Option<GovernorStatus>>,
}

struct MachineSink(Rc<RefCell<Machine>>, MockClock);

impl Sink for MachineSink {
    fn name(&self) -> &'static str {
        "machine"
    }
    fn publish(&mut self, frame: &Frame, status: &Status) -> Result<(), SinkError> {
        let mut m = self.0.borrow_mut();
        let (its, subs) = (frame.diagnostics.iterations, frame.diagnostics.substeps);
        m.iterations.push(its);
        m.substeps.push(subs);
        m.statuses.push(status.governor);
        self.1
            .advance(m.fixed + m.per_iteration * its + m.per_solve * its * subs);
        Ok(())
    }
    fn applied(&mut self, input: &Input) {
        self.0.borrow_mut().applied.push(*input);
    }
}

fn governed(governor: GovernorConfig) -> (Node<MockClock>, Rc<RefCell<Machine>>) {
    governed_with(NodeOptions {
        governor,
        ..Default::default()
    })
}

/// A governed node over [`world`] with its effects once a step already and the
/// scene's substeps and solve kept, so that the governor's only knob is the iterations.
fn governed_with(mut options: NodeOptions) -> (Node<MockClock>, Rc<RefCell<Machine>>) {
    let mut w = world();
    w.set_effects(EffectRate::Step).unwrap();
    options.governor.longest_substep = 0.0;
    options.governor.target_error = 0.0;
    governed_over(w, options)
}

fn governed_over(w: World, options: NodeOptions) -> (Node<MockClock>, Rc<RefCell<Machine>>) {
    let clock = MockClock::default();
    let machine = Rc::new(RefCell::new(Machine::default()));
    let mut n = Node::new(w, clock.clone(), options);
    n.add_sink(Box::new(MachineSink(machine.clone(), clock)));
    n.repace();
    (n, machine)
}

/// Steps the node (paced, on the mock clock) until it has taken `steps` more.
/// The value of `key` in the node's `/diagnostics` message now.
fn diagnostic(n: &Node<MockClock>, key: &str) -> Option<String> {
    let d = crate::msgs::build::diagnostics_message(n.frame(), n.status(), 0.0, Default::default());
    (d.status.iter().flat_map(|s| &s.values))
        .find(|kv| kv.key == key)
        .map(|kv| kv.value.clone())
}

fn run_steps(n: &mut Node<MockClock>, steps: u64) {
    let end = n.status().steps_taken + steps;
    let mut guard = 0;
    while n.status().steps_taken < end {
        assert!(n.turn());
        guard += 1;
        assert!(guard < 1_000_000);
    }
}

#[test]
fn the_governor_takes_the_effects_to_once_a_step_before_it_takes_an_iteration() {
    let w = world();
    assert_eq!(w.params().time.effects, EffectRate::Substep);
    let options = NodeOptions {
        governor: GovernorConfig {
            enabled: true,
            floor: 2,
            ceiling: Some(4),
            longest_substep: 0.0,
            target_error: 0.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let (mut n, m) = governed_over(w, options);
    let dt = Duration::from_secs_f64(n.world().params().time.dt as f64);
    m.borrow_mut().per_iteration = dt;
    run_steps(&mut n, 3);
    {
        let m = m.borrow();
        // Step 1 overran: the effects went once a step, the iterations stayed; step 2
        // overran too: the iterations went to the floor.
        assert_eq!(m.iterations[..3], [4, 4, 2], "{:?}", m.iterations);
        // (The ceiling is the scene's count, so no starting count is announced.)
        assert_eq!(
            m.applied,
            [Input::SetEffects(EffectRate::Step), Input::SetIterations(2)]
        );
    }
    assert_eq!(n.world().params().time.effects, EffectRate::Step);
    assert_eq!(n.status().governor.unwrap().effects, Some(EffectRate::Step));
    // Cheap steps: the iterations climb back first, the effects return last.
    m.borrow_mut().per_iteration = Duration::from_micros(10);
    run_steps(&mut n, 60);
    let m = m.borrow();
    assert_eq!(
        m.applied[2..],
        [
            Input::SetIterations(3),
            Input::SetIterations(4),
            Input::SetEffects(EffectRate::Substep)
        ]
    );
    assert_eq!(n.world().params().time.effects, EffectRate::Substep);
}

#[test]
fn the_governor_takes_substeps_after_the_effects_and_before_the_iterations() {
    // A pump slow enough that the CFL limit never adds a substep: what runs is what
    // the governor chose.
    let mut w = world();
    w.set_pump(Pump {
        speed: 1.0,
        jitter: 0.0,
    })
    .unwrap();
    let p = w.params();
    assert_eq!((p.time.substeps, p.time.effects), (4, EffectRate::Substep));
    assert!((p.time.dt - 1.0 / 60.0).abs() < 1e-6);
    let options = NodeOptions {
        governor: GovernorConfig {
            enabled: true,
            ceiling: Some(4),
            target_error: 0.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let (mut n, m) = governed_over(w, options);
    let dt = Duration::from_secs_f64(n.world().params().time.dt as f64);
    // 4 iterations of 4 substeps cost two budgets, of 2 substeps one, and 3 of 2
    // three quarters (in the band: it holds).
    m.borrow_mut().per_solve = dt / 8;
    run_steps(&mut n, 20);
    {
        let m = m.borrow();
        // Step 1 overran: the effects went; step 2: the substeps, to the floor of
        // 1/120 s (4 · 0.9/2 → 2); step 3 (one budget): an iteration.
        assert_eq!(m.substeps[..4], [4, 4, 2, 2], "{:?}", m.substeps);
        assert_eq!(m.iterations[..4], [4, 4, 4, 3], "{:?}", m.iterations);
        assert!(m.substeps[3..].iter().all(|&s| s == 2), "{:?}", m.substeps);
        assert_eq!(
            m.applied,
            [
                Input::SetEffects(EffectRate::Step),
                Input::SetSubsteps(2),
                Input::SetIterations(3)
            ]
        );
    }
    let g = n.status().governor.unwrap();
    let span = Span {
        floor: 2,
        ceiling: 4,
    };
    assert_eq!((g.iterations, g.substeps), (3, Some((2, span))));
    assert!(
        (2.0..2.3).contains(&g.mean_substeps()),
        "{}",
        g.mean_substeps()
    );
    assert_eq!(n.world().params().time.substeps, 2);
    // Cheap steps: the iterations climb back first, then the substeps, the effects last.
    m.borrow_mut().per_solve = Duration::from_micros(1);
    run_steps(&mut n, 60);
    let m = m.borrow();
    assert_eq!(
        m.applied[3..],
        [
            Input::SetIterations(4),
            Input::SetSubsteps(3),
            Input::SetSubsteps(4),
            Input::SetEffects(EffectRate::Substep)
        ]
    );
    let p = n.world().params();
    assert_eq!((p.time.substeps, p.time.effects), (4, EffectRate::Substep));
}

#[test]
fn the_governor_stops_the_solve_at_its_target_after_the_substeps_before_the_iterations() {
    // A slow pump (no CFL substeps) over the resting block: its solve meets the target
    // in fewer iterations than the cap, so a step with the target costs less.
    let mut w = world();
    w.set_pump(Pump {
        speed: 1.0,
        jitter: 0.0,
    })
    .unwrap();
    w.set_effects(EffectRate::Step).unwrap();
    assert_eq!(w.params().solver.target_error, None);
    let options = NodeOptions {
        governor: GovernorConfig {
            enabled: true,
            ceiling: Some(4),
            ..Default::default()
        },
        ..Default::default()
    };
    let (mut n, m) = governed_over(w, options);
    assert_eq!(n.status().governor.unwrap().target_error, Some(None));
    let dt = Duration::from_secs_f64(n.world().params().time.dt as f64);
    // An iteration of a substep costs an eighth of the budget: 4 of 4 substeps two
    // budgets, 4 of 2 one.
    m.borrow_mut().per_solve = dt / 8;
    run_steps(&mut n, 3);
    {
        let m = m.borrow();
        // Step 1 overran: the substeps went to the floor of 1/120 s (4 · 0.9/2 → 2);
        // step 2 overran at the floor: the solve stops at the target, no iteration went.
        assert_eq!(m.substeps, [4, 2, 2], "{:?}", m.substeps);
        assert_eq!(
            m.applied,
            [Input::SetSubsteps(2), Input::SetTargetError(Some(0.05))]
        );
        // Step 3 ran with the target: the resting block met it before the cap.
        assert_eq!(m.iterations[..2], [4, 4]);
        assert!(m.iterations[2] < 4, "{:?}", m.iterations);
    }
    assert_eq!(n.world().params().solver.target_error, Some(0.05));
    let g = n.status().governor.unwrap();
    assert_eq!((g.target_error, g.targeted_steps), (Some(Some(0.05)), 1));
    // `/diagnostics` names it.
    assert_eq!(
        diagnostic(&n, "governor_target_error").as_deref(),
        Some("0.05 %")
    );
    assert_eq!(
        diagnostic(&n, "governor_over_relaxation").as_deref(),
        Some("1")
    );
    // An overrun with the target in force over-relaxes the steps, before an iteration.
    m.borrow_mut().per_solve = dt / 2;
    run_steps(&mut n, 1);
    assert_eq!(m.borrow().applied[2..], [Input::SetOverRelaxation(1.45)]);
    assert_eq!(n.world().params().solver.over_relaxation, 1.45);
    // The next overrun takes iterations, down to the floor.
    run_steps(&mut n, 1);
    assert_eq!(m.borrow().applied[3..], [Input::SetIterations(2)]);
    let g = n.status().governor.unwrap();
    assert_eq!((g.iterations, g.relaxed_steps), (2, 1));
    assert_eq!(
        diagnostic(&n, "governor_over_relaxation").as_deref(),
        Some("1.45")
    );
    // Cheap steps: the iterations come back first, then the scene's steps, the
    // scene's solve, then the substeps.
    m.borrow_mut().per_solve = Duration::from_micros(1);
    run_steps(&mut n, 80);
    let m = m.borrow();
    assert_eq!(
        m.applied[4..],
        [
            Input::SetIterations(3),
            Input::SetIterations(4),
            Input::SetOverRelaxation(1.0),
            Input::SetTargetError(None),
            Input::SetSubsteps(3),
            Input::SetSubsteps(4),
        ]
    );
    let p = &n.world().params().solver;
    assert_eq!((p.target_error, p.over_relaxation), (None, 1.0));
}

#[test]
fn a_longest_substep_no_longer_than_the_scenes_keeps_its_substeps() {
    for longest in [0.0, 1.0 / 60.0 / 4.0, 1.0 / 60.0 / 8.0] {
        let options = NodeOptions {
            governor: GovernorConfig {
                enabled: true,
                longest_substep: longest,
                ..Default::default()
            },
            ..Default::default()
        };
        let (mut n, m) = governed_over(world(), options);
        assert_eq!(n.status().governor.unwrap().substeps, None, "{longest}");
        let dt = Duration::from_secs_f64(n.world().params().time.dt as f64);
        m.borrow_mut().per_solve = dt;
        run_steps(&mut n, 5);
        assert!(m.borrow().substeps.iter().all(|&s| s == 4), "{longest}");
        assert_eq!(n.world().params().time.substeps, 4);
    }
}

#[test]
fn the_governor_lowers_iterations_to_the_floor_on_overrun_and_raises_them_with_slack() {
    let (mut n, m) = governed(GovernorConfig {
        enabled: true,
        floor: 2,
        ceiling: Some(8),
        ..Default::default()
    });
    let dt = Duration::from_secs_f64(n.world().params().time.dt as f64);
    assert_eq!(
        n.world().params().solver.iterations,
        8,
        "it starts at the ceiling"
    );
    // A machine where even one iteration costs more than the budget.
    m.borrow_mut().per_iteration = dt;
    run_steps(&mut n, 10);
    {
        let m = m.borrow();
        assert_eq!(m.iterations[0], 8);
        // 8 iterations took 8 budgets: 8 · 0.9 / 8 → the floor at once, then it stays.
        assert!(
            m.iterations[1..].iter().all(|&i| i == 2),
            "{:?}",
            m.iterations
        );
        let g = n.status().governor.unwrap();
        assert_eq!((g.iterations, g.floor, g.ceiling), (2, 2, 8));
        assert_eq!(g.choice, Choice::Behind);
        assert_eq!((g.lowered, g.behind), (1, 9));
        assert!(g.load > 1.9, "{}", g.load);
        // The starting count (the ceiling, not the scene's) and the change went to the
        // sinks as inputs (a recorder logs them).
        assert_eq!(
            m.applied,
            [Input::SetIterations(8), Input::SetIterations(2)]
        );
        // Every frame's status says what the governor chose after the step before.
        let first = m.statuses[0].unwrap();
        assert_eq!((first.iterations, first.choice), (8, Choice::Hold));
        assert_eq!(m.statuses[1].unwrap().iterations, 2);
    }
    // Now steps are cheap: one more iteration per `patience` (10) slack steps, up to
    // the ceiling and no further.
    m.borrow_mut().per_iteration = Duration::from_micros(10);
    let start = m.borrow().iterations.len();
    run_steps(&mut n, 100);
    let m = m.borrow();
    let seen = &m.iterations[start..];
    for k in 0..6 {
        assert!(
            seen[10 * k..10 * k + 10].iter().all(|&i| i == 2 + k as u32),
            "{k}: {seen:?}"
        );
    }
    assert!(seen[60..].iter().all(|&i| i == 8), "{seen:?}");
    let g = n.status().governor.unwrap();
    assert_eq!((g.iterations, g.raised, g.choice), (8, 6, Choice::Hold));
    assert_eq!(m.applied.len(), 8);
    assert_eq!(m.applied.last(), Some(&Input::SetIterations(8)));
}

#[test]
fn the_governor_settles_where_a_step_fits_the_budget() {
    let (mut n, m) = governed(GovernorConfig {
        enabled: true,
        ceiling: Some(16),
        ..Default::default()
    });
    let dt = n.world().params().time.dt as f64;
    // 0.05 dt fixed and 0.1 dt per iteration: 16 iterations take 1.65 dt (16 · 0.9 /
    // 1.65 → 8), 8 take 0.85 dt (between slack 0.6 and overrun 0.9: it holds), 9 would
    // take 0.95 dt. It settles at 8 at once and stays.
    {
        let mut m = m.borrow_mut();
        m.fixed = Duration::from_secs_f64(0.05 * dt);
        m.per_iteration = Duration::from_secs_f64(dt / 10.0);
    }
    run_steps(&mut n, 300);
    let m = m.borrow();
    assert_eq!(m.iterations[0], 16);
    assert!(
        m.iterations[1..].iter().all(|&i| i == 8),
        "{:?}",
        &m.iterations[..60]
    );
    let g = n.status().governor.unwrap();
    assert_eq!((g.iterations, g.lowered, g.raised), (8, 1, 0));
    // It kept real time: 300 steps in about 300 dt of (mock) wall time.
    assert!((n.status().real_time_factor - 1.0).abs() < 0.05);
}

#[test]
fn without_the_governor_or_without_pacing_the_iterations_never_change() {
    for pacing in [true, false] {
        let (mut n, m) = governed_with(NodeOptions {
            pacing: PacingConfig {
                real_time: pacing,
                ..Default::default()
            },
            governor: GovernorConfig {
                enabled: !pacing,
                ..Default::default()
            },
            max_steps: Some(20),
            ..Default::default()
        });
        assert!(n.status().governor.is_none());
        let scene = n.world().params().solver.iterations;
        m.borrow_mut().per_iteration = Duration::from_millis(100);
        assert!(n.run(&AtomicBool::new(false)).is_empty());
        assert_eq!(n.status().steps_taken, 20);
        assert!(m.borrow().iterations.iter().all(|&i| i == scene));
        assert!(m.borrow().applied.is_empty());
    }
}

#[test]
fn a_user_iteration_count_becomes_the_governors_ceiling() {
    let (mut n, m) = governed(GovernorConfig {
        enabled: true,
        floor: 3,
        ceiling: Some(6),
        ..Default::default()
    });
    n.apply(Input::SetIterations(12));
    let g = n.status().governor.unwrap();
    assert_eq!((g.iterations, g.floor, g.ceiling), (12, 3, 12));
    run_steps(&mut n, 1);
    assert_eq!(m.borrow().iterations, [12]);
    // Below the floor: the floor follows it down.
    n.apply(Input::SetIterations(2));
    let g = n.status().governor.unwrap();
    assert_eq!((g.floor, g.ceiling), (2, 2));
}

/// The governor's choices depend on wall time, so a recording must carry them: each is
/// recorded as an input and a re-simulation replays the run bit for bit.
#[test]
fn a_governed_run_recorded_to_mcap_resimulates_exactly() {
    use crate::transport::mcap::{Recorder, RecorderOptions, Recording, RecordingInfo, resimulate};
    let text = std::fs::read_to_string("config/small.toml").unwrap();
    let scene = crate::config::parse_scene(&text, std::path::Path::new("small"))
        .unwrap()
        .sim;
    let clock = MockClock::default();
    let machine = Rc::new(RefCell::new(Machine::default()));
    let mut n = Node::new(
        World::new(scene.clone()).unwrap(),
        clock.clone(),
        NodeOptions {
            governor: GovernorConfig {
                enabled: true,
                floor: 2,
                ceiling: Some(6),
                patience: 3,
                ..Default::default()
            },
            ..Default::default()
        },
    );
    n.add_sink(Box::new(MachineSink(machine.clone(), clock)));
    let path = std::env::temp_dir().join(format!("fountain-governed-{}.mcap", std::process::id()));
    let info = RecordingInfo {
        scene_text: text,
        scene_path: "config/small.toml".into(),
        seed: scene.seed,
        simd_path: crate::sim::simd::Path::detect().name().into(),
    };
    n.add_sink(Box::new(
        Recorder::create(&path, &info, RecorderOptions::default()).unwrap(),
    ));
    n.repace();
    let dt = Duration::from_secs_f64(scene.time.dt as f64);
    machine.borrow_mut().per_iteration = dt;
    run_steps(&mut n, 4);
    machine.borrow_mut().per_iteration = Duration::ZERO;
    run_steps(&mut n, 24);
    assert!(n.finish().is_empty());
    let changes = machine.borrow().applied.len();
    assert!(changes >= 3, "{:?}", machine.borrow().iterations);
    // The solve's target went on and came off again among them (small.toml has none).
    let applied = machine.borrow().applied.clone();
    assert!(
        applied.contains(&Input::SetTargetError(Some(0.05)))
            && applied.contains(&Input::SetTargetError(None)),
        "{applied:?}"
    );
    let report = resimulate(&Recording::open(&path).unwrap()).unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(report.divergence, None);
    // The starting ceiling (not the scene's 4) is recorded before frame 0; a change made
    // after the last step has no frame to precede, so re-simulation does not need it.
    assert_eq!(report.frames, 28);
    assert!(
        (changes as u32 - 1..=changes as u32).contains(&report.inputs),
        "{report:?}"
    );
    assert_eq!(report.density_checked, 28);
}

#[test]
fn a_solve_target_out_of_range_is_refused_and_changes_nothing() {
    // What a damaged recording could replay: the world keeps its solve.
    let (mut n, probe, _) = node(NodeOptions::default());
    assert_eq!(n.world().params().solver.target_error, None);
    let bad = [0.0, -0.05, 100.5, f32::NAN, f32::INFINITY];
    for (k, t) in bad.into_iter().enumerate() {
        probe
            .borrow_mut()
            .queued
            .push(Ok(Input::SetTargetError(Some(t))));
        n.poll_inputs();
        assert_eq!(n.world().params().solver.target_error, None, "{t}");
        assert_eq!(n.status().rejected_inputs, k as u32 + 1, "{t}");
    }
    probe
        .borrow_mut()
        .queued
        .push(Ok(Input::SetTargetError(Some(0.1))));
    n.poll_inputs();
    assert_eq!(n.world().params().solver.target_error, Some(0.1));
    probe
        .borrow_mut()
        .queued
        .push(Ok(Input::SetTargetError(None)));
    n.poll_inputs();
    assert_eq!(n.world().params().solver.target_error, None);
    assert_eq!(n.status().rejected_inputs, bad.len() as u32);
}

#[test]
fn a_substep_count_the_scene_cannot_take_is_refused_and_changes_nothing() {
    let mut scene = world().params().clone();
    // XSPH every substep at c = 0.3 pulls 0.3 · (1/60)/(1/240) = 1.2 of the way to the
    // neighbours' mean in a single substep of the frame: past it.
    scene.viscosity.c = 0.3;
    assert_eq!(scene.time.substeps, 4);
    let clock = MockClock::default();
    let probe = Rc::new(RefCell::new(Probe::default()));
    let w = World::new(scene).unwrap();
    let mut n = Node::new(w, clock, NodeOptions::default());
    n.add_sink(Box::new(ProbeSink(probe.clone())));
    for (k, bad) in [0, 1, 1001].into_iter().enumerate() {
        probe.borrow_mut().queued.push(Ok(Input::SetSubsteps(bad)));
        n.poll_inputs();
        assert_eq!(n.world().params().time.substeps, 4, "{bad} substeps");
        assert_eq!(n.status().rejected_inputs, k as u32 + 1, "{bad} substeps");
    }
    probe.borrow_mut().queued.push(Ok(Input::SetSubsteps(2)));
    n.poll_inputs();
    assert_eq!(n.world().params().time.substeps, 2);
    assert_eq!(n.status().rejected_inputs, 3);
}
