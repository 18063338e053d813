//! Sleeping water (docs/SOLVER.md, "Sleeping water"): a body of water at rest sleeps as
//! a whole and keeps its volume, changes nothing before it sleeps, wakes when the pump
//! changes and then throws a ballistic jet, and does all of it the same at any thread
//! count.

use fountain::physics::{self, ballistic_apex, column_scene, jet_frames, jet_height, jet_scene};
use fountain::sim::simd::Path;
use fountain::sim::{Pump, SceneParams, World};

/// `scene` with sleeping on, at its defaults.
fn sleepy(mut scene: SceneParams) -> SceneParams {
    scene.sleep.enabled = true;
    scene
}

/// [`jet_scene`]'s pool and faucet, pump off, in a 1 × 1 m basin: 400 particles.
fn small_pool() -> SceneParams {
    let mut s = jet_scene(0.0);
    s.basin.max[..2].copy_from_slice(&[1.0, 1.0]);
    s.fluid.blocks[0].max[..2].copy_from_slice(&[1.0, 1.0]);
    s
}

/// Steps `world` until every particle sleeps; the steps it took. Panics after `cap`.
fn step_until_asleep(world: &mut World, cap: u64) -> u64 {
    for s in 1..=cap {
        world.step();
        if world.asleep() as usize == world.len() {
            return s;
        }
    }
    panic!(
        "{} of {} particles asleep after {cap} steps",
        world.asleep(),
        world.len()
    );
}

fn position_bits(world: &World) -> Vec<[u32; 3]> {
    world
        .positions_by_id()
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

/// A resting column sleeps as a whole once it is at rest, with the volume it has
/// without sleeping (both within 2 % of the 2 m it was poured at), and while asleep
/// nothing moves and no energy appears. Until then every step is the one sleeping off
/// takes, bit for bit.
#[test]
fn a_resting_column_sleeps_whole_and_keeps_its_height() {
    let mut awake = World::new(column_scene()).unwrap();
    let mut world = World::new(sleepy(column_scene())).unwrap();
    let mut first = None;
    for s in 1..=1800u64 {
        awake.step();
        world.step();
        if world.asleep() > 0 {
            first = Some(s);
            break;
        }
        assert_eq!(
            position_bits(&world),
            position_bits(&awake),
            "step {s}: no water sleeps yet, so the step is the full solve's"
        );
    }
    let first = first.expect("the column came to rest within 30 s");
    assert_eq!(
        world.asleep() as usize,
        world.len(),
        "one body of water sleeps as a whole"
    );
    eprintln!("the column fell asleep after {first} steps");
    let height = |w: &World| {
        let pos = w.positions_by_id();
        2.0 * pos.iter().map(|p| p.z as f64).sum::<f64>() / pos.len() as f64
    };
    let (asleep, full) = (height(&world), height(&awake));
    assert!(
        (asleep / full - 1.0).abs() < 0.01,
        "fill height {asleep} m asleep, {full} m awake"
    );
    assert!((asleep / 2.0 - 1.0).abs() < 0.02, "fill height {asleep} m");
    let before = position_bits(&world);
    let energy = physics::energy(&world).total();
    let time = world.time();
    for _ in 0..60 {
        world.step();
    }
    assert_eq!(position_bits(&world), before, "asleep, nothing moves");
    assert!(
        (world.time() - time - 1.0).abs() < 1e-6,
        "the clock runs on"
    );
    assert_eq!(
        world.diagnostics().substeps,
        0,
        "a world asleep runs no substep"
    );
    assert_eq!(physics::energy(&world).kinetic, 0.0);
    assert!(physics::energy(&world).total() <= energy);
    assert_eq!(world.diagnostics().asleep as usize, world.len());
    assert_eq!(
        world.diagnostics().neighbour_pairs,
        0,
        "a sleeper is not listed"
    );
}

/// A scene whose water never rests (the jet) never sleeps, and runs bit for bit as it
/// does with sleeping off.
#[test]
fn water_that_never_rests_runs_as_without_sleeping() {
    let mut awake = World::new(jet_scene(6.0)).unwrap();
    let mut world = World::new(sleepy(jet_scene(6.0))).unwrap();
    for s in 0..120 {
        awake.step();
        world.step();
        assert_eq!(world.asleep(), 0, "step {s}");
    }
    assert_eq!(position_bits(&world), position_bits(&awake));
}

/// A pool with the pump off falls asleep; turning the pump on wakes it at once (the
/// faucet's water is in it), and the jet it then throws stands at the ballistic height
/// within 5 %, as a jet from an awake pool does.
#[test]
fn the_pump_wakes_a_sleeping_pool_and_its_jet_is_ballistic() {
    let mut world = World::new(sleepy(jet_scene(0.0))).unwrap();
    let slept = step_until_asleep(&mut world, 3600);
    eprintln!("the pool fell asleep after {slept} steps");
    // Setting the same pump again changes nothing it feels: the pool sleeps on.
    world.set_pump(world.pump()).unwrap();
    assert_eq!(world.asleep() as usize, world.len());
    world
        .set_pump(Pump {
            speed: 6.0,
            jitter: 0.0,
        })
        .unwrap();
    assert_eq!(world.asleep(), 0, "the pump change wakes the pool");
    let frames = jet_frames(6.0);
    let window = physics::JET_WINDOW;
    let mut sum = 0.0;
    for f in 0..frames {
        world.step();
        if f + window >= frames {
            sum += jet_height(&world);
        }
    }
    let apex = sum / window as f64;
    let ballistic = ballistic_apex(&jet_scene(6.0));
    eprintln!("apex {apex:.3} m, ballistic {ballistic:.3} m");
    assert!(
        (apex / ballistic - 1.0).abs() < 0.05,
        "apex {apex} m against ballistic {ballistic} m"
    );
}

/// Falling asleep and waking are the same at one and two threads, on the portable sums
/// and on every lane path this CPU has (the paths sum in different orders, so they agree
/// with each other to rounding, not bits).
#[test]
fn sleeping_and_waking_are_bit_identical_at_any_thread_count_and_path() {
    let run = |threads: usize, path: Path| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut world = World::new(sleepy(small_pool()))
                .unwrap()
                .with_simd_path(path);
            let slept = step_until_asleep(&mut world, 3600);
            world
                .set_pump(Pump {
                    speed: 6.0,
                    jitter: 0.0,
                })
                .unwrap();
            for _ in 0..40 {
                world.step();
            }
            (slept, position_bits(&world))
        })
    };
    for path in Path::available() {
        let one = run(1, path);
        assert!(run(2, path) == one, "{path:?}: two threads differ from one");
    }
}
