//! `fountain bench trade`, `fountain bench dambreak`, `simulate --quality` and
//! `simulate --governor` as a user runs them, on tiny sweeps: the documented files and
//! columns, and clear errors for bad flags.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Runs the binary; kills it by pid if it outlives `limit` (a hang, not a speed check).
/// Its DDS domain is this file's own (`bench realtime` publishes on ROS 2).
fn fountain(args: &[&str], limit: Duration) -> (bool, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_fountain"))
        .args(args)
        .env("ROS_DOMAIN_ID", "227")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start fountain");
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            break;
        }
        if start.elapsed() > limit {
            child.kill().expect("kill");
            child.wait().expect("reap");
            panic!("fountain {args:?} still running after {limit:?}: killed");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().expect("output");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// A fresh directory for `name` (emptied first: process ids repeat, and an earlier
/// process's files must not count as this run's).
fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fountain-bench-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const LIMIT: Duration = Duration::from_secs(300);

#[test]
fn trade_writes_the_documented_csv_table_and_plot() {
    let out = tmp("trade");
    let (ok, stdout, stderr) = fountain(
        &[
            "bench",
            "trade",
            "--out",
            out.to_str().unwrap(),
            "--iterations",
            "1,2",
            "--rates",
            "120,60",
            "--spacings",
            "0.2",
            "--duration",
            "0.1",
            "--no-effects",
        ],
        LIMIT,
    );
    assert!(ok, "{stderr}");
    let csv = std::fs::read_to_string(out.join("trade.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "iterations,dt,spacing,particles,ms_per_sim_second,particle_steps_per_s,mean_error,max_error,observable_error"
    );
    assert_eq!(lines.len(), 5, "{csv}");
    for line in &lines[1..] {
        let cols: Vec<f64> = line.split(',').map(|c| c.parse().unwrap()).collect();
        assert_eq!(cols.len(), 9);
        assert!(cols.iter().all(|c| c.is_finite()), "{line}");
        assert!(cols[4] > 0.0 && cols[5] > 0.0, "{line}");
        assert_eq!(cols[2], 0.2);
    }
    assert!(stdout.contains("| iterations |") && stdout.contains("jet height"));
    let md = std::fs::read_to_string(out.join("trade.md")).unwrap();
    assert!(md.contains('*'), "a Pareto front is marked: {md}");
    let png = std::fs::read(out.join("trade.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn dambreak_writes_t_and_z_per_frame_and_the_deviation() {
    let out = tmp("dam");
    let (ok, stdout, stderr) = fountain(
        &[
            "bench",
            "dambreak",
            "--out",
            out.to_str().unwrap(),
            "--frames",
            "20",
            "--iterations",
            "1",
            "--spacings",
            "0.2",
        ],
        LIMIT,
    );
    assert!(ok, "{stderr}");
    let csv = std::fs::read_to_string(out.join("dambreak.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "T,Z");
    assert_eq!(lines.len(), 1 + 21, "t = 0 and 20 frames: {csv}");
    let rows: Vec<(f64, f64)> = lines[1..]
        .iter()
        .map(|l| {
            let (t, z) = l.split_once(',').unwrap();
            (t.parse().unwrap(), z.parse().unwrap())
        })
        .collect();
    assert_eq!(rows[0], (0.0, 1.0), "the column's front starts at Z = 1");
    assert!(rows.windows(2).all(|w| w[1].0 > w[0].0));
    assert!(rows[20].1 > 1.2, "the front moved: {rows:?}");
    assert!(
        stdout.contains("Martin & Moyce") && stdout.contains("RMS"),
        "{stdout}"
    );
}

#[test]
fn simulate_with_the_governor_and_a_preset_reports_iterations() {
    let csv = tmp("gov").join("d.csv");
    let (ok, _, stderr) = fountain(
        &[
            "simulate",
            "--scene",
            "config/fountain_small.toml",
            "--steps",
            "6",
            "--quality",
            "fast",
            "--governor",
            "--diagnostics",
            csv.to_str().unwrap(),
        ],
        LIMIT,
    );
    assert!(ok, "{stderr}");
    assert!(stderr.contains("governor: real-time factor"), "{stderr}");
    let text = std::fs::read_to_string(&csv).unwrap();
    for line in text.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        let it: u32 = cols[7].parse().unwrap();
        assert!(
            (1..=2).contains(&it),
            "fast runs at most 2 iterations: {line}"
        );
    }
    assert!(
        stderr.contains("(2 substeps each)"),
        "fast takes 2 substeps: {stderr}"
    );
    // 2 substeps of 1/60 s are the governor's longest already: it keeps them.
    assert!(stderr.contains("substeps fixed (mean 2.00)"), "{stderr}");
}

#[test]
fn bad_bench_flags_get_a_clear_error() {
    let cases: [(&[&str], &str); 13] = [
        (
            &["simulate", "--steps", "1", "--quality", "fastest"],
            "fast, balanced, accurate",
        ),
        (
            &[
                "simulate",
                "--steps",
                "1",
                "--governor",
                "--governor-longest-substep",
                "0.5",
            ],
            "0..=0.1",
        ),
        (
            &[
                "simulate",
                "--steps",
                "1",
                "--governor",
                "--governor-target-error=-1",
            ],
            "0..=100 %",
        ),
        (
            &["simulate", "--steps", "1", "--governor-target-error", "0.1"],
            "--governor",
        ),
        (
            &[
                "simulate",
                "--steps",
                "1",
                "--governor",
                "--governor-over-relaxation",
                "1.6",
            ],
            "1..=1.5",
        ),
        (
            &[
                "simulate",
                "--steps",
                "1",
                "--governor-over-relaxation",
                "1.5",
            ],
            "--governor",
        ),
        (&["bench", "trade", "--rates", "5"], "--rates"),
        (&["bench", "trade", "--duration=-1"], "--duration"),
        (&["bench", "realtime", "--seconds", "0"], "--seconds"),
        (&["bench", "realtime", "--seconds", "nan"], "--seconds"),
        (&["bench", "realtime", "--threads", "0"], "--threads"),
        (
            &["bench", "realtime", "--scene", "config/no-such.toml"],
            "config/no-such.toml",
        ),
        (
            &["bench", "dambreak", "--scene", "config/no-such.toml"],
            "config/no-such.toml",
        ),
    ];
    for (args, want) in cases {
        let (ok, _, stderr) = fountain(args, LIMIT);
        assert!(!ok, "{args:?} succeeded");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

/// Runs `bench realtime` on `config/small.toml` with `extra` flags; returns stdout and the
/// scene's row, split into its cells.
fn realtime_row(name: &str, extra: &[&str]) -> (String, Vec<String>) {
    let out = tmp(name);
    let mut args = vec!["bench", "realtime", "--scene", "config/small.toml"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    let (ok, stdout, stderr) = fountain(&args, LIMIT);
    assert!(ok, "{stderr}");
    let table = std::fs::read_to_string(out.join("realtime.md")).unwrap();
    assert!(stdout.contains(&table), "stdout is the table: {stdout}");
    let row = table
        .lines()
        .find(|l| l.starts_with("| small |"))
        .unwrap_or_else(|| panic!("no row for the scene: {table}"));
    let cells = row
        .trim_matches('|')
        .split('|')
        .map(|c| c.trim().to_string())
        .collect();
    (stdout, cells)
}

#[test]
fn realtime_reports_the_node_loop_with_both_transports_publishing() {
    let (table, cells) = realtime_row("realtime", &["--seconds", "0.5", "--threads", "1"]);
    assert!(
        table.contains("ROS 2 on, iceoryx2 on, points at 30 Hz"),
        "{table}"
    );
    let row = cells.join(" | ");
    assert_eq!(cells.len(), 9, "{row}");
    // 0.5 s at 60 Hz.
    assert_eq!(cells[2], "30", "{row}");
    let rtf: f64 = cells[3].parse().unwrap();
    let fps: f64 = cells[4].parse().unwrap();
    assert!(rtf > 0.0 && fps > 0.0, "{row}");
    // One step is 1/60 s, so frames/s is 60 × the real-time factor (to rounding).
    assert!((fps / (60.0 * rtf) - 1.0).abs() < 0.05, "{row}");
    // Both sinks were timed, and they published (a sink's time is not zero).
    for sink in ["ros2", "iox2"] {
        assert!(cells[7].contains(sink), "{row}");
    }
    assert!(!cells[7].contains("(0.00 ms)"), "{row}");
    // small.toml lets no water sleep: all of it is awake.
    assert_eq!(cells[5], "100.0 %", "{row}");
    // The memory column ends with the solver's own buffers per particle.
    let buffers: f64 = cells[8]
        .rsplit(", ")
        .next()
        .and_then(|b| b.strip_suffix(" B"))
        .and_then(|b| b.parse().ok())
        .unwrap_or_else(|| panic!("no buffer figure: {row}"));
    assert!((48.0..=512.0).contains(&buffers), "{row}");
    // small.toml runs no saving: its accuracy row says so, and is its own reference.
    let accuracy = savings_row(&table, "small");
    assert_eq!(accuracy[1], "none (the full solve)", "{accuracy:?}");
    assert!(accuracy[3].contains("(+0.000 %)"), "{accuracy:?}");
}

/// The cells of the accuracy table's row for `scene` in `bench realtime`'s output.
fn savings_row(table: &str, scene: &str) -> Vec<String> {
    let (_, accuracy) = table
        .split_once("against the same scene's full solve")
        .unwrap_or_else(|| panic!("no accuracy table: {table}"));
    let row = accuracy
        .lines()
        .find(|l| l.starts_with(&format!("| {scene} |")))
        .unwrap_or_else(|| panic!("no accuracy row for {scene}: {table}"));
    row.trim_matches('|')
        .split('|')
        .map(|c| c.trim().to_string())
        .collect()
}

#[test]
fn realtime_measures_the_savings_against_the_full_solve() {
    let dir = tmp("realtime-savings");
    let scene = dir.join("small_step.toml");
    let text = std::fs::read_to_string("config/small.toml")
        .unwrap()
        .replacen("[time]\n", "[time]\neffects = \"step\"\n", 1);
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("out");
    let args = [
        "bench",
        "realtime",
        "--scene",
        scene.to_str().unwrap(),
        "--seconds",
        "0.5",
        "--no-ros2",
        "--no-iox2",
        "--threads",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    let (ok, stdout, stderr) = fountain(&args, LIMIT);
    assert!(ok, "{stderr}");
    let cells = savings_row(&stdout, "small");
    assert_eq!(cells[1], "effects once a step", "{cells:?}");
    // A faucet: a jet and no dam-break front; each within the savings' budget of the
    // full solve (issue 15: jet 2 %, volume 1 %, mean error 0.05 points).
    let diff = |cell: &str| -> f64 {
        cell.rsplit_once('(')
            .and_then(|(_, d)| d.split(' ').next())
            .and_then(|d| d.parse().ok())
            .unwrap_or_else(|| panic!("no difference in {cell:?}"))
    };
    assert_eq!(cells[5], "–", "{cells:?}");
    assert!(diff(&cells[2]).abs() < 2.0, "{cells:?}");
    assert!(diff(&cells[3]).abs() < 1.0, "{cells:?}");
    assert!(diff(&cells[4]).abs() < 0.05, "{cells:?}");
}

#[test]
fn realtime_with_a_web_client_counts_the_frames_the_page_would_get() {
    let (stdout, cells) = realtime_row(
        "realtime-web",
        &["--seconds", "1", "--no-ros2", "--no-iox2", "--web-client"],
    );
    assert!(
        stdout.contains("the web view serving one reader"),
        "{stdout}"
    );
    let row = cells.join(" | ");
    let rtf: f64 = cells[3].parse().unwrap();
    // "a web client received F frames/s": the web view sends at 30 simulated Hz, so at
    // most 30 × the real-time factor, and the reader got some of them.
    let f: f64 = cells[7]
        .split("a web client received ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no web client figure: {row}"));
    assert!(f > 0.0, "{row}");
    assert!(
        f <= 30.0 * rtf * 1.1 + 1.0,
        "more than the node made: {row}"
    );
}
