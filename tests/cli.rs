//! `fountain simulate` as a user runs it: outputs, determinism across thread counts, and
//! clear errors for bad flags and files.

use std::path::PathBuf;
use std::process::{Command, Output};

fn fountain(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fountain"))
        .args(args)
        .output()
        .expect("run fountain")
}

/// `name` in this process's scratch directory. The directory is emptied on first use:
/// process ids repeat, and a file left by an earlier process with this id (a recording a
/// test waits to see grow, a file a test expects to be absent) would fool a test.
fn tmp(name: &str) -> PathBuf {
    static FRESH: std::sync::Once = std::sync::Once::new();
    let dir = std::env::temp_dir().join(format!("fountain-cli-{}", std::process::id()));
    FRESH.call_once(|| {
        let _ = std::fs::remove_dir_all(&dir);
    });
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn simulate_writes_the_documented_csv_and_positions() {
    let (csv, pos) = (tmp("d.csv"), tmp("p.bin"));
    let out = fountain(&[
        "simulate",
        "--scene",
        "config/small.toml",
        "--steps",
        "5",
        "--quiet",
        "--diagnostics",
        csv.to_str().unwrap(),
        "--positions",
        pos.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        "step,time,particles,mean_density,max_density,mean_error,max_error,iterations,max_speed,kinetic_energy,pump_speed,step_ms,signed_error,volume,substeps,clamped,limited,asleep"
    );
    assert_eq!(lines.len(), 6);
    for (k, line) in lines[1..].iter().enumerate() {
        let cols: Vec<&str> = line.split(',').collect();
        assert_eq!(cols.len(), 18, "{line}");
        assert_eq!(cols[0], k.to_string());
        let time: f64 = cols[1].parse().unwrap();
        assert!((time - (k + 1) as f64 / 60.0).abs() < 1e-5, "{line}");
        assert_eq!(cols[2], "2600");
        assert_eq!(cols[7], "4");
        assert_eq!(cols[10], "5");
        for c in &cols {
            assert!(c.parse::<f64>().unwrap().is_finite(), "{line}");
        }
    }
    assert_eq!(std::fs::metadata(&pos).unwrap().len(), 2600 * 12);
}

#[test]
fn positions_are_identical_at_one_two_and_four_threads_and_across_runs() {
    let run = |threads: &str, name: &str| {
        let p = tmp(name);
        let out = fountain(&[
            "simulate",
            "--scene",
            "config/small.toml",
            "--steps",
            "30",
            "--quiet",
            "--threads",
            threads,
            "--positions",
            p.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read(p).unwrap()
    };
    let one = run("1", "t1.bin");
    assert_eq!(one, run("2", "t2.bin"));
    assert_eq!(one, run("4", "t4.bin"));
    assert_eq!(one, run("1", "t1b.bin"));
    let seeded = fountain(&[
        "simulate",
        "--scene",
        "config/small.toml",
        "--steps",
        "30",
        "-q",
        "--seed",
        "99",
        "--positions",
        tmp("s.bin").to_str().unwrap(),
    ]);
    assert!(seeded.status.success());
    assert_ne!(
        one,
        std::fs::read(tmp("s.bin")).unwrap(),
        "--seed must change the jet"
    );
}

#[test]
fn bad_input_gets_a_clear_error_and_a_failing_exit() {
    let cases: [(&[&str], &str); 5] = [
        (
            &["simulate", "--scene", "config/nope.toml", "--steps", "1"],
            "cannot read scene file config/nope.toml",
        ),
        (&["simulate", "--scene", "config/small.toml"], "--steps"),
        (
            &["simulate", "--scene", "config/small.toml", "--steps", "x"],
            "invalid value 'x'",
        ),
        (
            &[
                "simulate",
                "--scene",
                "config/small.toml",
                "--steps",
                "1",
                "--threads",
                "0",
            ],
            "--threads",
        ),
        (
            &[
                "simulate",
                "--scene",
                "config/small.toml",
                "--steps",
                "1",
                "--diagnostics",
                "/nonexistent/dir/d.csv",
            ],
            "cannot write /nonexistent/dir/d.csv",
        ),
    ];
    for (args, needle) in cases {
        let out = fountain(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let broken = tmp("broken.toml");
    std::fs::write(&broken, "[solver]\niterations = 0\n").unwrap();
    let out = fountain(&[
        "simulate",
        "--scene",
        broken.to_str().unwrap(),
        "--steps",
        "1",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("`solver.iterations` = 0")
            && err.contains("broken.toml"),
        "{err}"
    );
}

#[test]
fn a_blow_up_is_a_warning_and_with_strict_an_error() {
    // A 200 m/s pump with one substep allowed: the CFL limit must clamp the jet's
    // velocities, which the step reports as a blow-up.
    let scene = tmp("blowup.toml");
    std::fs::write(
        &scene,
        r#"name = "blowup"
[time]
substeps = 1
max_substeps = 1
[basin]
max = [1.0, 1.0, 2.0]
[[fluid.blocks]]
min = [0.0, 0.0, 0.0]
max = [1.0, 1.0, 0.3]
[fountain]
enabled = true
diameter = 0.3
speed = 200.0
jitter = 0.0
"#,
    )
    .unwrap();
    let csv = tmp("blowup.csv");
    let args = [
        "simulate",
        "--scene",
        scene.to_str().unwrap(),
        "--steps",
        "3",
        "--diagnostics",
        csv.to_str().unwrap(),
    ];
    let out = fountain(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning: the solve blew up in 3 of 3 steps, first at step 0"),
        "{err}"
    );
    assert!(err.contains("clamped"), "{err}");
    // The CSV says so too: the `clamped` column.
    let text = std::fs::read_to_string(&csv).unwrap();
    let row: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
    assert!(row[15].parse::<u32>().unwrap() > 0, "{text}");
    let mut strict = args.to_vec();
    strict.push("--strict");
    let out = fountain(&strict);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--strict: the solve blew up"), "{err}");
    // A healthy scene passes --strict.
    let out = fountain(&[
        "simulate",
        "--scene",
        "config/small.toml",
        "--steps",
        "3",
        "--quiet",
        "--strict",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_governed_simulation_re_simulates_bit_for_bit() {
    // The default fountain at 4 plain substeps (so that the governor has substeps to
    // take above the CFL limit's 2 for its 15 m/s jet) cannot hold real time here, so
    // the governor lowers the substeps, over-relaxes the steps of the scene's solve
    // (which stops at a target) and then lowers the iterations; each change is recorded,
    // and the re-simulation applies it again.
    let (mcap, csv) = (tmp("gov.mcap"), tmp("gov.csv"));
    let text = std::fs::read_to_string("config/fountain.toml").unwrap();
    let four = text
        .replacen("\nsubsteps = 2 ", "\nsubsteps = 4 ", 1)
        .replacen("\nover_relaxation = ", "\n# over_relaxation = ", 1);
    assert_eq!(
        four.lines().filter(|l| !text.contains(*l)).count(),
        2,
        "config/fountain.toml has no `substeps = 2` or `over_relaxation` line"
    );
    let scene = tmp("gov_fountain.toml");
    std::fs::write(&scene, four).unwrap();
    let out = fountain(&[
        "simulate",
        "--scene",
        scene.to_str().unwrap(),
        "--steps",
        "30",
        "--governor",
        "-o",
        mcap.to_str().unwrap(),
        "--diagnostics",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("over-relaxed steps on "),
        "the governor never over-relaxed the steps: {stderr}"
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let column = |k: usize| -> Vec<u32> {
        (text.lines().skip(1))
            .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
            .collect()
    };
    // `iterations` and `substeps` (the CFL limit may add to the governor's count, but
    // never takes a step below 1/120 s: 2 substeps of the 1/60 s frame).
    let (iterations, substeps) = (column(7), column(14));
    assert!(
        iterations.iter().any(|&i| i != iterations[0]),
        "the governor never changed the iterations: {iterations:?}"
    );
    assert!(
        substeps[0] >= 4 && substeps.iter().any(|&s| s < 4) && substeps.iter().all(|&s| s >= 2),
        "the governor did not take the substeps first: {substeps:?}"
    );
    let out = fountain(&["replay", "--resimulate", mcap.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.starts_with("identical: 30 frames"),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn web_refuses_a_remote_address_without_the_flag_and_a_bad_address() {
    let small = "config/fountain_small.toml";
    for (address, why) in [
        ("0.0.0.0:0", "--web-allow-remote"),
        ("localhost", "IP:PORT"),
    ] {
        let out = fountain(&["run", "--scene", small, "--steps", "1", "--web", address]);
        assert!(!out.status.success(), "--web {address} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("web.address") && err.contains(why), "{err}");
    }
    let out = fountain(&["replay", "nothing.mcap", "--web", "10.0.0.1:80"]);
    assert!(!out.status.success());
}
