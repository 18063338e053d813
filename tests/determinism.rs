//! Same scene and seed give bit-identical particles at any thread count, and twice.

use fountain::config::load_scene;
use fountain::frame::Frame;
use fountain::sim::World;

fn run(threads: usize, steps: u64, seed: u64) -> Frame {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut scene = load_scene("config/small.toml").unwrap();
    scene.seed = seed;
    let mut world = World::new(scene).unwrap();
    pool.install(|| {
        for _ in 0..steps {
            world.step();
        }
    });
    let mut frame = Frame::default();
    frame.capture(&world);
    frame
}

fn bits(f: &Frame) -> Vec<[u32; 8]> {
    f.particles
        .iter()
        .map(|p| {
            [
                p.x,
                p.y,
                p.z,
                p.density,
                p.vx,
                p.vy,
                p.vz,
                f32::from_bits(p.rgb),
            ]
            .map(f32::to_bits)
        })
        .collect()
}

#[test]
fn frames_are_bit_identical_at_one_two_and_four_threads() {
    let one = run(1, 40, 3);
    assert!(
        one.particles.iter().any(|p| p.z > 0.6),
        "the pump must have thrown water up (a real test)"
    );
    for threads in [2, 4] {
        let other = run(threads, 40, 3);
        assert!(
            bits(&one) == bits(&other),
            "{threads} threads differ from 1"
        );
        assert_eq!(
            one.diagnostics.mean_density.to_bits(),
            other.diagnostics.mean_density.to_bits()
        );
        assert_eq!(
            one.diagnostics.kinetic_energy.to_bits(),
            other.diagnostics.kinetic_energy.to_bits()
        );
    }
    assert!(bits(&one) == bits(&run(1, 40, 3)), "a second run differs");
}

#[test]
fn the_seed_changes_the_jet() {
    assert!(bits(&run(2, 20, 3)) != bits(&run(2, 20, 4)));
}
