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
    let mut scene = load_scene("config/falling_cube.toml").unwrap();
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
    let mut frame = Frame::default();
    let mut history = Vec::new();
    for _ in 0..120 {
        world.step();
        check_frame(&world, &basin, &mut frame);
        history.push(*world.diagnostics());
    }
    let rel = |d: &fountain::sim::StepDiagnostics| d.mean_density / rho0;
    // In free fall, from the fifth frame until just before the impact (~0.4 s):
    // the block keeps its density (its surface particles have fewer neighbours, so the
    // mean sits a little below ρ0).
    for d in &history[4..20] {
        assert!(
            (0.93..1.02).contains(&rel(d)),
            "step {}: ρ/ρ0 = {}",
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
    assert!(
        (0.93..1.02).contains(&rel(last)),
        "settled ρ/ρ0 = {}",
        rel(last)
    );
    // The water came to rest on the floor.
    let top = frame.particles.iter().map(|p| p.z).fold(0.0, f32::max);
    assert!(
        top < 1.2,
        "the settled pool should be low, its top is at {top} m"
    );
}
