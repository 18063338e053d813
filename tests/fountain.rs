//! The pump throws water up out of the faucet, it falls back, and a faster pump throws
//! it higher.

use fountain::config::load_scene;
use fountain::frame::Frame;
use fountain::sim::World;

/// Runs the small scene at a constant pump speed; returns the highest particle seen and
/// the number of particles that were above 1 m and are back below 0.6 m at the end.
fn jet(speed: f32, steps: u64) -> (f32, usize) {
    let mut scene = load_scene("config/small.toml").unwrap().sim;
    scene.fountain.speed = speed;
    scene.fountain.jitter = 0.0;
    scene.fluid.blocks.truncate(1); // just the pool
    let mut world = World::new(scene).unwrap();
    let mut frame = Frame::default();
    let mut highest = 0.0f32;
    let mut was_high = vec![false; world.len()];
    for _ in 0..steps {
        world.step();
        frame.capture(&world);
        for (i, p) in frame.particles.iter().enumerate() {
            highest = highest.max(p.z);
            was_high[i] |= p.z > 1.0;
        }
    }
    let fell_back = frame
        .particles
        .iter()
        .zip(&was_high)
        .filter(|(p, h)| **h && p.z < 0.6)
        .count();
    (highest, fell_back)
}

#[test]
fn the_jet_rises_above_the_faucet_and_falls_back() {
    let (highest, fell_back) = jet(6.0, 90);
    assert!(highest > 1.0, "the jet reached only {highest} m");
    assert!(
        fell_back > 10,
        "only {fell_back} particles fell back into the pool"
    );
}

#[test]
fn a_faster_pump_throws_water_higher() {
    let (low, _) = jet(4.0, 60);
    let (high, _) = jet(7.0, 60);
    assert!(
        high > low + 0.5,
        "7 m/s reached {high} m, 4 m/s reached {low} m"
    );
}

#[test]
fn with_the_pump_off_the_pool_stays_low() {
    let mut scene = load_scene("config/small.toml").unwrap().sim;
    scene.fountain.enabled = false;
    scene.fluid.blocks.truncate(1);
    let mut world = World::new(scene).unwrap();
    for _ in 0..30 {
        world.step();
    }
    let top = world
        .particles()
        .pos
        .iter()
        .map(|p| p.z)
        .fold(0.0, f32::max);
    assert!(top < 0.6, "without the pump the pool's top is at {top} m");
    assert_eq!(world.diagnostics().pump_speed, 0.0);
}
