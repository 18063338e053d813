//! The paper's §5.1 at reduced size: a block falls onto the floor. The density settles
//! near rest within a few frames, peaks at the impact and recovers; nothing leaves the
//! box and no value is ever NaN or infinite.

use fountain::config::load_scene;
use fountain::frame::Frame;
use fountain::sim::params::Block;
use fountain::sim::{Basin, World};

fn check_frame(world: &World, basin: &Basin, frame: &mut Frame) {
    frame.capture(world);
    let step = frame.diagnostics.step;
    for p in &frame.particles {
        let values = [p.x, p.y, p.z, p.density, p.vx, p.vy, p.vz];
        assert!(
            values.iter().all(|v| v.is_finite()),
            "step {step}: non-finite particle {p:?}"
        );
        assert!(
            basin.contains(glam::Vec3A::new(p.x, p.y, p.z)),
            "step {step}: particle left the box: {p:?}"
        );
    }
    let d = &frame.diagnostics;
    assert!(d.mean_density.is_finite() && d.kinetic_energy.is_finite() && d.max_speed.is_finite());
}

#[test]
fn a_falling_block_settles_at_rest_density_and_stays_in_the_box() {
    let mut scene = load_scene("config/falling_cube.toml").unwrap().sim;
    // 16 × 16 × 16 particles, 0.7 m above the floor of a smaller basin.
    scene.basin.max = [3.0, 3.0, 3.0];
    scene.fluid.blocks = vec![Block {
        min: [0.7, 0.7, 0.7],
        max: [2.3, 2.3, 2.3],
    }];
    let basin = Basin {
        min: scene.basin.min.into(),
        max: scene.basin.max.into(),
        restitution: 0.3,
    };
    let rho0 = scene.fluid.rest_density;
    let mut world = World::new(scene).unwrap();
    assert_eq!(world.len(), 4096);
    let initial_mean = world.diagnostics().mean_density;
    let mut frame = Frame::default();
    let mut history = Vec::new();
    // 2.5 s: the splash rises to 2.8 m and has fallen back by then (at 2 s it was still
    // coming down, its 99th percentile at 0.99 m on the portable loops and 1.006 m on
    // the AVX2 lanes, which round differently; at 2.5 s 0.57 m on both).
    for _ in 0..150 {
        world.step();
        check_frame(&world, &basin, &mut frame);
        history.push(*world.diagnostics());
    }
    let rel = |d: &fountain::sim::StepDiagnostics| d.mean_density / rho0;
    // In free fall, until just before the impact (~0.4 s): the block keeps the density
    // it started with (its surface particles have fewer neighbours, so the mean sits
    // 4 % below ρ0), neither swelling nor pulled together.
    let start = initial_mean / rho0;
    assert!((0.9..0.97).contains(&start), "initial ρ/ρ0 = {start}");
    for d in &history[..20] {
        assert!(
            (rel(d) - start).abs() < 0.002,
            "step {}: ρ/ρ0 = {}, started at {start}",
            d.step,
            rel(d)
        );
    }
    let peak = history.iter().map(|d| d.max_error).fold(0.0, f32::max);
    let impact = history.iter().position(|d| d.max_error == peak).unwrap();
    assert!(
        impact > 20,
        "the density should peak at the impact, not at step {impact}"
    );
    let last = history.last().unwrap();
    assert!(
        last.mean_error < 1.0,
        "the settled error {} % should be below 1 %",
        last.mean_error
    );
    assert!(
        last.max_error < peak,
        "the density should recover after the impact"
    );
    // It keeps its volume: the filled volume (squeezed water counts less) is within 2 %
    // of the block's, 1.6³ m³.
    let block = 1.6f32.powi(3);
    assert!(
        (last.volume / block - 1.0).abs() < 0.02,
        "settled volume {} m³ of {block} m³ (ρ/ρ0 = {})",
        last.volume,
        rel(last)
    );
    // The water came down onto the floor (a few drops of the splash may still fly):
    // 99 % of it is below 1 m, with a 0.46 m pool.
    let mut zs: Vec<f32> = frame.particles.iter().map(|p| p.z).collect();
    let k = zs.len() * 99 / 100;
    let top = *zs.select_nth_unstable_by(k, f32::total_cmp).1;
    assert!(
        top < 1.0,
        "the settled pool should be low, its 99th percentile is at {top} m"
    );
}
