//! Same scene and seed give bit-identical particles at any thread count, and twice.

use fountain::config::load_scene;
use fountain::frame::Frame;
use fountain::sim::World;
use fountain::sim::simd::Path;

fn run(threads: usize, steps: u64, seed: u64) -> Frame {
    run_with(Path::detect(), threads, steps, seed)
}

fn run_on(path: Path, threads: usize, steps: u64) -> Frame {
    run_with(path, threads, steps, 7)
}

fn run_with(path: Path, threads: usize, steps: u64, seed: u64) -> Frame {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut scene = load_scene("config/small.toml").unwrap().sim;
    scene.seed = seed;
    let mut world = World::new(scene).unwrap().with_simd_path(path);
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

#[test]
fn every_path_is_deterministic_at_any_thread_count_too() {
    // The native path is checked above; here every other one this CPU has.
    for path in Path::available().into_iter().skip(1) {
        let one = run_on(path, 1, 30);
        for threads in [2, 4] {
            assert!(
                bits(&one) == bits(&run_on(path, threads, 30)),
                "{path:?}: {threads} threads differ from 1"
            );
        }
    }
}

#[test]
fn the_simd_and_portable_paths_agree_to_rounding() {
    // One step: the paths sum in different orders, so they agree to rounding, not bits
    // (chaotic flow amplifies that over many steps). Every lane path this CPU has.
    let portable = run_on(Path::Portable, 2, 1);
    for path in Path::available() {
        let simd = run_on(path, 2, 1);
        for (a, b) in simd.particles.iter().zip(&portable.particles) {
            let d = glam::Vec3::new(a.x - b.x, a.y - b.y, a.z - b.z).length();
            assert!(
                d < 1e-5,
                "{path:?}: positions differ by {d} m: {a:?} vs {b:?}"
            );
            assert!(
                (a.density - b.density).abs() < 1e-2 * a.density.abs().max(1.0),
                "{path:?}: {a:?} vs {b:?}"
            );
        }
    }
}
