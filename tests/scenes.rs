//! Every scene in config/ loads; every broken scene gets an error that names the file,
//! the key and what is allowed, and nothing panics.

use std::path::Path;

use fountain::config::{SceneError, load_scene, parse_scene};
use fountain::sim::World;

#[test]
fn every_scene_in_config_loads_and_builds() {
    let mut seen = 0;
    for entry in std::fs::read_dir("config").unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") && !path.ends_with("node.toml") {
            let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
            World::new(scene.sim).unwrap();
            seen += 1;
        }
    }
    assert!(seen >= 6, "only {seen} scenes found");
}

#[test]
fn the_paper_scenes_have_the_papers_numbers() {
    let cube = World::new(load_scene("config/falling_cube.toml").unwrap().sim).unwrap();
    assert_eq!(cube.len(), 96_000);
    let f = load_scene("config/fountain.toml").unwrap().sim;
    assert_eq!(
        (
            f.basin.max[0] - f.basin.min[0],
            f.basin.max[1] - f.basin.min[1]
        ),
        (9.45, 5.85)
    );
    assert_eq!(
        (f.fountain.diameter, f.fountain.speed, f.fountain.jitter),
        (0.15, 10.0, 5.0)
    );
    assert_eq!(f.faucet_center(), [4.725, 2.925]);
    let c = load_scene("config/fountain_constant.toml").unwrap().sim;
    assert_eq!((c.fountain.speed, c.fountain.jitter), (15.0, 0.0));
    let dam = load_scene("config/dam_break.toml").unwrap().sim;
    let col = &dam.fluid.blocks[0];
    assert_eq!(
        col.max[2] - col.min[2],
        2.0 * (col.max[0] - col.min[0]),
        "the column is a wide and 2a high"
    );
    // The scene the physics tests build by hand is the shipped one.
    let built = fountain::physics::dam_break_scene();
    assert_eq!(
        (dam.basin.clone(), dam.fluid.blocks.clone()),
        (built.basin, built.fluid.blocks)
    );
}

fn error_of(text: &str) -> String {
    let err = parse_scene(text, Path::new("scenes/broken.toml")).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("scenes/broken.toml"),
        "the error must name the file: {msg}"
    );
    msg
}

#[test]
fn an_unknown_key_is_named() {
    let msg = error_of("[solver]\niteration = 4\n");
    assert!(
        msg.contains("iteration") && msg.contains("unknown field"),
        "{msg}"
    );
}

#[test]
fn a_mistyped_value_is_named() {
    let msg = error_of("[solver]\niterations = \"four\"\n");
    assert!(
        msg.contains("iterations") && msg.contains("line 2"),
        "{msg}"
    );
}

#[test]
fn malformed_toml_is_an_error_not_a_panic() {
    let msg = error_of("[solver\niterations = 4\n");
    assert!(msg.contains("malformed"), "{msg}");
}

#[test]
fn out_of_range_values_name_the_key_and_the_range() {
    let cases = [
        (
            "[solver]\niterations = 0\n",
            "solver.iterations",
            "1..=1000",
        ),
        ("[time]\ndt = -0.1\n", "time.dt", "0 < dt"),
        ("[time]\nsubsteps = 0\n", "time.substeps", "1..=1000"),
        (
            "[basin]\nmax = [0.0, 1.0, 1.0]\n",
            "basin.max",
            "greater than basin.min",
        ),
        ("[basin]\nrestitution = 1.5\n", "basin.restitution", "0..=1"),
        (
            "[basin]\nviscosity = -1e-6\n",
            "basin.viscosity",
            "0..=1 m²/s",
        ),
        (
            "[basin]\nviscosity = nan\n",
            "basin.viscosity",
            "0..=1 m²/s",
        ),
        ("[fluid]\nspacing = 0.0\n", "fluid.spacing", "0.001..=10"),
        ("[fluid]\nspacing = 0.001\n", "fluid.spacing", "cells"),
        ("[tensile]\nk = 0.5\n", "tensile.k", "0..=0.1"),
        (
            "[time]\neffects = \"step\"\n[viscosity]\nenabled = true\nc = 0.5\n",
            "viscosity.c",
            "≤ 1",
        ),
        // An unknown rate names itself and the two there are (`substep` or `step`).
        ("[time]\neffects = \"often\"\n", "substep", "often"),
        ("[fountain]\nspeed = 500.0\n", "fountain.speed", "0..=200"),
        ("[fountain]\nspeed = nan\n", "fountain.speed", "0..=200"),
        ("gravity = [0.0, 0.0, inf]\n", "gravity", "finite"),
        (
            "[solver]\ntarget_error = 0.0\n",
            "solver.target_error",
            "0 < target_error",
        ),
        (
            "[solver]\nover_relaxation = 0.5\n",
            "solver.over_relaxation",
            "1..=1.5",
        ),
        (
            "[solver]\nover_relaxation = 1.65\n",
            "solver.over_relaxation",
            "grows a mode",
        ),
        (
            "[solver]\nover_relaxation = nan\n",
            "solver.over_relaxation",
            "1..=1.5",
        ),
        (
            "[[fluid.blocks]]\nmin = [1.0, 0.0, 0.0]\nmax = [0.0, 1.0, 1.0]\n",
            "fluid.blocks[0].max",
            "at least",
        ),
        ("[sleep]\nspeed = 0.0\n", "sleep.speed", "0 < speed ≤ 1 m/s"),
        ("[sleep]\nspeed = nan\n", "sleep.speed", "0 < speed ≤ 1 m/s"),
        (
            "[sleep]\nerror = 200.0\n",
            "sleep.error",
            "0 < error ≤ 100 %",
        ),
        ("[sleep]\nafter = 0.0\n", "sleep.after", "0 < after ≤ 600 s"),
        ("[sleep]\nafter = inf\n", "sleep.after", "0 < after ≤ 600 s"),
    ];
    for (text, key, allowed) in cases {
        let msg = error_of(text);
        assert!(
            msg.contains(&format!("`{key}`")) && msg.contains(allowed),
            "{text:?} gave: {msg}"
        );
    }
}

#[test]
fn a_missing_file_is_a_read_error() {
    let err = load_scene("config/no-such-scene.toml").unwrap_err();
    assert!(matches!(err, SceneError::Read { .. }));
    assert!(err.to_string().contains("config/no-such-scene.toml"));
}

#[test]
fn the_pump_refuses_bad_settings_and_keeps_the_old_one() {
    let mut world = World::new(load_scene("config/small.toml").unwrap().sim).unwrap();
    let before = world.pump();
    for (speed, jitter) in [
        (f32::NAN, 0.0),
        (f32::INFINITY, 0.0),
        (-1.0, 0.0),
        (300.0, 0.0),
        (150.0, 60.0),
        (5.0, f32::NAN),
    ] {
        assert!(
            world
                .set_pump(fountain::sim::Pump { speed, jitter })
                .is_err(),
            "{speed} {jitter}"
        );
        assert_eq!(world.pump(), before);
    }
    world
        .set_pump(fountain::sim::Pump {
            speed: 12.0,
            jitter: 1.0,
        })
        .unwrap();
    assert_eq!(world.pump().speed, 12.0);
}
