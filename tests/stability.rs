//! Stability at the extremes: small scenes at the edges of every parameter, each stepped
//! with the invariants checked after every step (every particle field and diagnostic
//! finite, every particle inside the box, speed and density error bounded, the run
//! completes). Values the solver cannot support are rejected by the scene check instead;
//! each rejection has its own test at the end.

use fountain::frame::{Frame, Particle};
use fountain::sim::params::Block;
use fountain::sim::{SceneParams, StepDiagnostics, World};

/// A 1 × 1 × 2 m box with a 0.3 m pool (300 particles), a 0.5 m cube falling into it
/// (125) and a pumped faucet: every effect on.
fn base() -> SceneParams {
    let mut s = SceneParams {
        name: "edge".into(),
        ..Default::default()
    };
    s.basin.max = [1.0, 1.0, 2.0];
    s.fluid.blocks = vec![
        Block {
            min: [0.0; 3],
            max: [1.0, 1.0, 0.3],
        },
        Block {
            min: [0.2, 0.2, 1.0],
            max: [0.7, 0.7, 1.5],
        },
    ];
    s.fountain.enabled = true;
    s.fountain.diameter = 0.3;
    s.fountain.speed = 5.0;
    s.fountain.jitter = 1.0;
    s
}

/// What a run saw.
#[derive(Debug, Default)]
struct Seen {
    steps: u64,
    max_speed: f32,
    max_error: f32,
    substeps: u32,
    clamped: u32,
}

/// The fastest a particle can physically move in `s`: falling the box's whole extent
/// (`√(2|g|L)`, L the box diagonal) after leaving the pump at its top speed. Pressure can
/// add what the compressed start stores, so compressed starts pass their own bound.
fn free_fall_bound(s: &SceneParams) -> f32 {
    let g = glam::Vec3::from(s.gravity).length();
    let l = (glam::Vec3::from(s.basin.max) - glam::Vec3::from(s.basin.min)).length();
    let pump = if s.fountain.enabled {
        s.fountain.speed + s.fountain.jitter
    } else {
        0.0
    };
    (pump * pump + 2.0 * g * l).sqrt()
}

/// The speed a PBF substep can hand a particle beyond the forces: a position correction
/// of at most one kernel radius per substep, `h / (dt/substeps)`, at the scene's own
/// substep count (`run` raises it for a step the CFL limit split further).
fn correction_bound(s: &SceneParams) -> f32 {
    s.fluid.h() * s.time.substeps as f32 / s.time.dt
}

fn check_diagnostics(d: &StepDiagnostics, n: usize, what: &str) {
    let floats = [
        d.mean_density,
        d.max_density,
        d.mean_error,
        d.max_error,
        d.max_speed,
        d.rest_density,
        d.pump_speed,
        d.speed_limit,
    ];
    assert!(
        floats.iter().all(|v| v.is_finite()) && d.kinetic_energy.is_finite() && d.time.is_finite(),
        "{what}: a diagnostic is not finite: {d:?}"
    );
    assert_eq!(d.particles as usize, n, "{what}");
    assert!(d.substeps >= 1, "{what}: {d:?}");
    assert!(d.iterations >= 1 || n == 0, "{what}: {d:?}");
}

fn check_particle(p: &Particle, s: &SceneParams, what: &str, step: u64) {
    let f = [p.x, p.y, p.z, p.density, p.vx, p.vy, p.vz];
    assert!(
        f.iter().all(|v| v.is_finite()),
        "{what}: step {step}: a particle field is not finite: {p:?}"
    );
    let x = [p.x, p.y, p.z];
    for (a, &c) in x.iter().enumerate() {
        assert!(
            c >= s.basin.min[a] && c <= s.basin.max[a],
            "{what}: step {step}: particle outside the box: {p:?}"
        );
    }
    assert!(p.density >= 0.0, "{what}: step {step}: {p:?}");
}

/// Runs `steps` steps of `scene`, checking the invariants after each; `speed_bound`
/// and `error_bound` (%) are the case's limits.
fn run(scene: SceneParams, steps: u64, speed_bound: f32, error_bound: f32, what: &str) -> Seen {
    let mut world = World::new(scene.clone()).unwrap_or_else(|e| panic!("{what}: {e}"));
    let n = world.len();
    let mut frame = Frame::default();
    let mut seen = Seen::default();
    for step in 0..steps {
        let d = *world.step();
        check_diagnostics(&d, n, what);
        // A step the CFL limit split into more substeps may correct by up to one kernel
        // radius in each of them.
        let speed_bound = speed_bound
            .max(free_fall_bound(&scene) + scene.fluid.h() * d.substeps as f32 / scene.time.dt);
        frame.capture(&world);
        for p in &frame.particles {
            check_particle(p, &scene, what, step);
            let v = (p.vx * p.vx + p.vy * p.vy + p.vz * p.vz).sqrt();
            assert!(
                v <= speed_bound,
                "{what}: step {step}: a particle moves at {v} m/s, bound {speed_bound}: {d:?}"
            );
        }
        assert!(
            d.max_error <= error_bound,
            "{what}: step {step}: density error {} %, bound {error_bound} %",
            d.max_error
        );
        seen.steps += 1;
        seen.max_speed = seen.max_speed.max(d.max_speed);
        seen.max_error = seen.max_error.max(d.max_error);
        seen.substeps = seen.substeps.max(d.substeps);
        seen.clamped += d.clamped;
    }
    assert_eq!(seen.steps, steps, "{what}: the run did not complete");
    eprintln!("{what}: {seen:?}");
    seen
}

/// The default bounds: free fall plus a kernel radius per substep; the density error a
/// settling pool and an impact reach in this scene (it is below 40 % in every case).
fn run_default(scene: SceneParams, steps: u64, what: &str) -> Seen {
    let bound = free_fall_bound(&scene) + correction_bound(&scene);
    run(scene, steps, bound, 100.0, what)
}

#[test]
fn the_base_scene_holds() {
    let seen = run_default(base(), 30, "base");
    assert_eq!(seen.clamped, 0);
    assert_eq!(seen.substeps, 4, "the base scene needs no CFL substeps");
}

#[test]
fn a_tiny_time_step_holds() {
    let mut s = base();
    s.time.dt = 1e-5;
    s.time.substeps = 1;
    let seen = run_default(s, 30, "dt = 1e-5 s");
    assert_eq!(seen.substeps, 1);
}

#[test]
fn a_thirtieth_of_a_second_in_one_substep_is_cfl_substepped() {
    let mut s = base();
    s.time.dt = 1.0 / 30.0;
    s.time.substeps = 1;
    let seen = run_default(s, 30, "dt = 1/30 s, 1 substep");
    // The 6 m/s pump alone moves 0.2 m = h in 1/30 s: the CFL limit (h/2) splits it.
    assert!(seen.substeps >= 2, "{seen:?}");
    assert_eq!(seen.clamped, 0);
}

#[test]
fn one_and_a_hundred_iterations_hold() {
    for it in [1, 100] {
        let mut s = base();
        s.solver.iterations = it;
        run_default(s, 20, &format!("{it} iterations"));
    }
}

#[test]
fn tiny_and_huge_relaxation_hold() {
    for eps in [1e-4, 0.1, 10.0] {
        let mut s = base();
        s.solver.relaxation = eps;
        run_default(s, 20, &format!("relaxation {eps}"));
    }
}

#[test]
fn plain_and_fully_over_relaxed_steps_hold() {
    // ω = 1.5, the most the scene accepts, at one iteration (a half step only), two (the
    // pair) and a hundred.
    for (omega, it) in [(1.0, 100), (1.5, 1), (1.5, 2), (1.5, 100)] {
        let mut s = base();
        s.solver.over_relaxation = omega;
        s.solver.iterations = it;
        run_default(s, 20, &format!("over_relaxation {omega}, {it} iterations"));
    }
}

/// The largest growth per substep, over the modes `μ` in `[0, 2]`, of a solve that ends
/// on the pair (½, ω): the spectral radius of `e' = p (2e − e_prev)`, with
/// `p = (1 − μ/2)(1 − ωμ)`.
fn lone_pair_growth(omega: f32) -> f64 {
    (0..=2000)
        .map(|k| {
            let mu = k as f64 / 1000.0;
            let p = (1.0 - mu / 2.0) * (1.0 - omega as f64 * mu);
            if p >= 0.0 {
                p.sqrt() // complex roots: |λ|² = p
            } else {
                (p - (p * p - p).sqrt()).abs()
            }
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_scene_takes_no_over_relaxation_whose_lone_pair_grows() {
    use fountain::sim::params::MAX_OVER_RELAXATION as MAX;
    for k in 0..=50 {
        let omega = 1.0 + (MAX - 1.0) * k as f32 / 50.0;
        let g = lone_pair_growth(omega);
        assert!(g <= 1.0 + 1e-6, "ω = {omega}: a mode grows {g} a substep");
    }
    // Just past the bound a mode grows, and the scene refuses it.
    assert!(lone_pair_growth(MAX + 0.02) > 1.01);
    let mut s = base();
    s.solver.over_relaxation = MAX + 0.01;
    let e = World::new(s).unwrap_err().to_string();
    assert!(e.contains("solver.over_relaxation"), "{e}");
}

#[test]
fn pump_off_and_at_a_hundred_metres_per_second_hold() {
    let mut s = base();
    s.fountain.speed = 0.0;
    s.fountain.jitter = 0.0;
    run_default(s, 20, "pump 0 m/s");

    let mut s = base();
    s.fountain.speed = 100.0;
    s.fountain.jitter = 0.0;
    s.basin.max[2] = 4.0;
    let seen = run_default(s, 20, "pump 100 m/s");
    // 100 m/s moves 0.42 m = 2 h per 1/240 s substep: the CFL limit needs ≥ 9 substeps.
    assert!(seen.substeps >= 9, "{seen:?}");
}

#[test]
fn a_faucet_wider_than_the_basin_holds() {
    let mut s = base();
    s.fountain.diameter = 5.0;
    run_default(s, 20, "faucet 5 m wide");
}

#[test]
fn zero_and_tenfold_gravity_hold() {
    let mut s = base();
    s.gravity = [0.0; 3];
    run_default(s, 20, "zero gravity");

    let mut s = base();
    s.gravity = [0.0, 0.0, -98.1];
    run_default(s, 20, "gravity x10");
}

#[test]
fn no_one_and_two_particles_hold() {
    for (blocks, n) in [
        (vec![], 0),
        (
            vec![Block {
                min: [0.4, 0.4, 1.0],
                max: [0.5, 0.5, 1.1],
            }],
            1,
        ),
        (
            vec![Block {
                min: [0.4, 0.4, 1.0],
                max: [0.6, 0.5, 1.1],
            }],
            2,
        ),
    ] {
        let mut s = base();
        s.fluid.blocks = blocks;
        assert_eq!(World::new(s.clone()).unwrap().len(), n);
        run_default(s, 30, &format!("{n} particles"));
    }
}

#[test]
fn particles_at_one_point_separate_without_exploding() {
    let mut s = base();
    s.fountain.enabled = false;
    // Fifty one-particle blocks at the same place: fifty particles on one point.
    s.fluid.blocks = vec![
        Block {
            min: [0.4, 0.4, 0.0],
            max: [0.5, 0.5, 0.1],
        };
        50
    ];
    let world = World::new(s.clone()).unwrap();
    assert_eq!(world.len(), 50);
    let start = world.diagnostics().max_error;
    let bound = free_fall_bound(&s) + correction_bound(&s);
    let seen = run(s, 30, bound, start, "50 particles on one point");
    assert!(seen.max_error < start, "{seen:?}: they never separated");
}

#[test]
fn twice_the_rest_density_expands_without_exploding() {
    let mut s = base();
    s.fountain.enabled = false;
    // Two lattices offset by half a spacing on every axis: a body-centred packing at
    // twice the rest density.
    s.fluid.blocks = vec![
        Block {
            min: [0.2, 0.2, 0.0],
            max: [0.8, 0.8, 0.6],
        },
        Block {
            min: [0.25, 0.25, 0.05],
            max: [0.85, 0.85, 0.65],
        },
    ];
    let world = World::new(s.clone()).unwrap();
    let start = world.diagnostics();
    // Twice the particles in the volume; the spiky estimate reads less than twice ρ0,
    // since a particle's own share of it (about 60 % at h = 2·spacing) does not double.
    let packed = world.len() as f32 * s.fluid.spacing.powi(3) / (0.6f32 * 0.6 * 0.6);
    assert!(packed > 1.9, "{packed} times the water the volume holds");
    assert!(start.max_density > 1.7 * start.rest_density, "{start:?}");
    let bound = free_fall_bound(&s) + correction_bound(&s);
    run(s, 30, bound, start.max_error, "twice the rest density");
}

#[test]
fn a_box_smaller_than_the_kernel_radius_holds() {
    let mut s = base();
    s.basin.max = [0.15, 0.15, 0.15]; // h = 0.2
    s.fluid.blocks = vec![Block {
        min: [0.0; 3],
        max: [0.15, 0.15, 0.15],
    }];
    s.fountain.diameter = 0.1;
    let world = World::new(s.clone()).unwrap();
    assert!(world.len() >= 8);
    let start = world.diagnostics().max_error.max(100.0);
    let bound = free_fall_bound(&s) + correction_bound(&s);
    run(s, 30, bound, start, "box smaller than h");
}

#[test]
fn a_scene_beyond_the_substep_cap_is_clamped_and_says_so() {
    let mut s = base();
    s.time.dt = 0.1;
    s.time.substeps = 1;
    s.time.max_substeps = 4;
    s.fountain.speed = 100.0;
    s.fountain.jitter = 0.0;
    s.basin.max[2] = 4.0;
    // Four substeps hold 0.5·h·4/0.1 = 4 m/s: the 100 m/s pump must be clamped to it.
    let limit = 0.5 * s.fluid.h() * 4.0 / 0.1;
    let mut world = World::new(s.clone()).unwrap();
    let d = *world.step();
    assert_eq!(d.substeps, 4, "{d:?}");
    assert!(d.clamped > 0, "{d:?}");
    assert!((d.speed_limit - limit).abs() < 1e-4, "{d:?}");
    let bound = limit + correction_bound(&s) * 4.0;
    let seen = run(s, 20, bound, 100.0, "clamped at the cap");
    assert!(seen.clamped > 0);
}

#[test]
fn without_the_cfl_limit_the_step_count_is_fixed() {
    let mut s = base();
    s.time.max_cfl = 0.0;
    s.fountain.speed = 100.0;
    s.fountain.jitter = 0.0;
    let mut world = World::new(s).unwrap();
    let d = world.step();
    assert_eq!((d.substeps, d.clamped), (4, 0));
}

#[test]
fn cfl_substepping_is_deterministic_across_threads() {
    let mut s = base();
    s.fountain.speed = 60.0;
    s.basin.max[2] = 4.0;
    let frame = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut world = World::new(s.clone()).unwrap();
        let mut subs = Vec::new();
        pool.install(|| {
            for _ in 0..15 {
                subs.push(world.step().substeps);
            }
        });
        let mut f = Frame::default();
        f.capture(&world);
        let bits: Vec<u32> = f
            .particles
            .iter()
            .flat_map(|p| [p.x, p.y, p.z, p.vx, p.vy, p.vz].map(f32::to_bits))
            .collect();
        (subs, bits)
    };
    let (subs, one) = frame(1);
    assert!(subs.iter().any(|&n| n > 4), "{subs:?}");
    assert!(frame(2) == (subs, one));
}

#[test]
fn particles_starting_outside_the_box_start_on_its_walls_and_hold() {
    let mut s = base();
    // Half of this block lies beyond the x = 1 wall and above the lid: its particles start
    // on the walls, spread apart where several would share a point.
    s.fluid.blocks.push(Block {
        min: [0.6, 0.3, 1.6],
        max: [1.4, 0.7, 2.4],
    });
    let world = World::new(s.clone()).unwrap();
    let mut seen = std::collections::HashSet::new();
    for p in &world.particles().pos {
        assert!(
            seen.insert([p.x, p.y, p.z].map(f32::to_bits)),
            "two particles start on {p}"
        );
    }
    run_default(s, 30, "particles outside the box");
}

/// The scene check's message for `scene`.
fn rejection(scene: SceneParams) -> String {
    let e = World::new(scene).unwrap_err();
    e.to_string()
}

#[test]
fn a_cfl_number_outside_its_range_is_rejected() {
    for cfl in [0.01, 3.0, f32::NAN, -0.5] {
        let mut s = base();
        s.time.max_cfl = cfl;
        let msg = rejection(s);
        assert!(
            msg.contains("`time.max_cfl`") && msg.contains("0.05..=2"),
            "{msg}"
        );
    }
}

#[test]
fn a_substep_cap_outside_its_range_is_rejected() {
    for cap in [0, 1001] {
        let mut s = base();
        s.time.max_substeps = cap;
        let msg = rejection(s);
        assert!(
            msg.contains("`time.max_substeps`") && msg.contains("1..=1000"),
            "{msg}"
        );
    }
    // A cap below the fixed substeps is not an error: the fixed count wins.
    let mut s = base();
    s.time.substeps = 8;
    s.time.max_substeps = 2;
    assert_eq!(World::new(s).unwrap().step().substeps, 8);
}
