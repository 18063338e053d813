//! The loop driven step by step with a mock clock.

use std::cell::RefCell;
use std::rc::Rc;

use super::*;
use crate::sim::SceneParams;
use crate::sim::params::Block;

fn world() -> World {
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
    fn publish(&mut self, frame: &Frame, status: &Status, _: &World) -> Result<(), SinkError> {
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
    let mapping = n.world().params().music.mapping();
    assert_eq!(settle(&mut n), mapping.pitch_speed(84.0));
}

#[test]
fn manual_mode_holds_and_music_mode_hands_back_to_notes() {
    let (mut n, probe, _) = node(NodeOptions::default());
    let mapping = n.world().params().music.mapping();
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
    let mapping = n.world().params().music.mapping();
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
