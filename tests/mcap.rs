//! Recording and replay from the outside: `fountain simulate -o`, `fountain run --record`,
//! `fountain info`, `fountain replay` (with and without `--resimulate`) on good, broken,
//! killed and tampered files, and a recording whose disk fails mid-run.
//!
//! Every process a test starts is killed by pid when the test ends, pass or fail.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fountain::node::{MockClock, Node, NodeOptions, Sink, SinkError, Status};
use fountain::transport::mcap::{
    ChunkCompression, Recorder, RecorderOptions, Recording, RecordingInfo, resimulate,
};

const SCENE: &str = "config/small.toml";
/// Each test that may open a DDS participant gets its own domain.
static DOMAIN: AtomicU16 = AtomicU16::new(0);

fn domain() -> String {
    (170 + DOMAIN.fetch_add(1, Ordering::Relaxed) + 20 * (std::process::id() % 3) as u16)
        .to_string()
}

fn fountain(args: &[&str]) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_fountain"))
        .args(args)
        .env("ROS_DOMAIN_ID", domain())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("RUST_BACKTRACE", "0")
        .env("RUST_LIB_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start fountain");
    // Bounded, so a hang fails the test instead of stalling the suite.
    let pid = child.id().to_string();
    let (done, timeout) = std::sync::mpsc::channel::<()>();
    let watchdog = std::thread::spawn(move || {
        if timeout.recv_timeout(Duration::from_secs(120)).is_err() {
            let _ = Command::new("kill").args(["-KILL", &pid]).status();
        }
    });
    let out = child.wait_with_output().expect("wait for fountain");
    let _ = done.send(());
    let _ = watchdog.join();
    out
}

/// `name` in this process's scratch directory. The directory is emptied on first use:
/// process ids repeat, and a file left by an earlier process with this id (a recording a
/// test waits to see grow, a file a test expects to be absent) would fool a test.
fn tmp(name: &str) -> PathBuf {
    static FRESH: std::sync::Once = std::sync::Once::new();
    let dir = std::env::temp_dir().join(format!("fountain-mcap-{}", std::process::id()));
    FRESH.call_once(|| {
        let _ = std::fs::remove_dir_all(&dir);
    });
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn text(out: &Output) -> String {
    format!(
        "status {:?}\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "{}", text(out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Fails cleanly (an exit code, not a panic or a signal) and says `what` on stderr.
fn clear_error(out: &Output, what: &str) {
    let all = text(out);
    assert_eq!(out.status.code(), Some(1), "{all}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{all}");
    assert!(err.contains(what), "expected {what:?}: {all}");
}

fn record(name: &str, steps: &str, extra: &[&str]) -> PathBuf {
    let f = tmp(name);
    let mut args = vec![
        "simulate",
        "--scene",
        SCENE,
        "--steps",
        steps,
        "--quiet",
        "-o",
        f.to_str().unwrap(),
    ];
    args.extend(extra);
    ok(&fountain(&args));
    f
}

/// Kills a child on drop, so a failing test leaves no process behind.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_exit(child: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if let Some(s) = child.try_wait().unwrap() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

#[test]
fn simulate_recording_has_every_topic_and_resimulates_bit_for_bit() {
    let f = record("sim.mcap", "12", &[]);
    let rec = Recording::open(&f).unwrap();
    assert!(!rec.unfinished);
    let topics = rec.topics();
    for (t, n) in [
        ("/fountain/points", 12),
        ("/fountain/density", 12),
        ("/clock", 12),
    ] {
        assert_eq!(topics.get(t).map(|x| x.1), Some(n), "{t}: {topics:?}");
    }
    assert!(topics.contains_key("/diagnostics"));
    assert!(topics.contains_key("/fountain/markers"));
    assert_eq!(
        rec.metadata.get("time_base").map(String::as_str),
        Some("simulation")
    );
    assert_eq!(
        rec.metadata["scene"],
        std::fs::read_to_string(SCENE).unwrap()
    );
    let out = ok(&fountain(&["replay", "--resimulate", f.to_str().unwrap()]));
    assert!(out.contains("identical: 12 frames"), "{out}");
    let info = ok(&fountain(&["info", f.to_str().unwrap()]));
    assert!(info.contains("complete"), "{info}");
    let sums = fountain::sim::simd::Path::detect().name();
    assert_eq!(rec.metadata["simd_path"], sums);
    assert!(info.contains(&format!("sums:      {sums} ")), "{info}");
    assert!(info.contains("sensor_msgs/msg/PointCloud2"), "{info}");
    let n = rec.messages.len();
    assert!(
        info.contains(&format!("summary:   {n} messages")),
        "the summary counts what a scan finds: {info}"
    );
}

#[test]
fn each_codec_records_the_same_messages_and_says_which_it_used() {
    let files = [
        ("zstd", record("codec-zstd.mcap", "4", &[])),
        (
            "lz4",
            record("codec-lz4.mcap", "4", &["--compression", "lz4"]),
        ),
        (
            "",
            record("codec-none.mcap", "4", &["--compression", "none"]),
        ),
        ("", record("codec-no.mcap", "4", &["--no-compression"])),
    ];
    let recs: Vec<Recording> = files
        .iter()
        .map(|(_, f)| Recording::open(f).unwrap())
        .collect();
    // Every message at the same time on the same topic; the clouds byte for byte (the
    // density and diagnostics carry each run's wall-clock step time).
    let messages = |r: &Recording| -> Vec<(String, u64, Option<Vec<u8>>)> {
        r.messages
            .iter()
            .map(|m| {
                let cloud = (m.topic == "/fountain/points").then(|| m.data.clone());
                (m.topic.clone(), m.log_time, cloud)
            })
            .collect()
    };
    for ((codec, f), rec) in files.iter().zip(&recs) {
        assert_eq!(
            rec.chunk_compression,
            BTreeSet::from([codec.to_string()]),
            "{}",
            f.display()
        );
        assert!(messages(rec) == messages(&recs[0]), "{}", f.display());
    }
    let [zstd, lz4, none, _] = [0, 1, 2, 3].map(|i| recs[i].file_len);
    assert!(
        zstd < lz4 && lz4 < none,
        "zstd {zstd}, lz4 {lz4}, none {none} bytes"
    );
    let info = ok(&fountain(&["info", files[1].1.to_str().unwrap()]));
    assert!(info.contains("chunks:    lz4 compression"), "{info}");
    let info = ok(&fountain(&["info", files[2].1.to_str().unwrap()]));
    assert!(info.contains("chunks:    none compression"), "{info}");

    // A codec that does not exist, or two flags that disagree: usage errors, no file.
    let out = tmp("codec-bad.mcap");
    let o = out.to_str().unwrap();
    let sim = [
        "simulate", "--scene", SCENE, "--steps", "1", "--quiet", "-o", o,
    ];
    let bad = fountain(&[&sim[..], &["--compression", "gzip"]].concat());
    assert_eq!(bad.status.code(), Some(2), "{}", text(&bad));
    assert!(
        text(&bad).contains("possible values: zstd, lz4, none"),
        "{}",
        text(&bad)
    );
    let both = fountain(&[&sim[..], &["--compression", "lz4", "--no-compression"]].concat());
    assert_eq!(both.status.code(), Some(2), "{}", text(&both));
    assert!(
        text(&both).contains("cannot be used with"),
        "{}",
        text(&both)
    );
    assert!(!out.exists());
}

#[test]
fn a_changed_seed_diverges_at_the_first_frame() {
    let f = record("seed.mcap", "3", &[]);
    let mut rec = Recording::open(&f).unwrap();
    let seed: u64 = rec.metadata["seed"].parse().unwrap();
    rec.metadata.insert("seed".into(), (seed + 1).to_string());
    let report = resimulate(&rec).unwrap();
    let d = report.divergence.expect("a different seed must diverge");
    assert_eq!(d.frame, 0, "{d:?}");
}

/// Writes `rec` (read from `src`) back as a `ros2` MCAP file, with `edit` applied to
/// each message's bytes.
fn rewrite(src: &Path, rec: &Recording, to: &Path, mut edit: impl FnMut(&str, u32, &mut Vec<u8>)) {
    let src = std::fs::read(src).unwrap();
    let summary = mcap::Summary::read(&src).unwrap().unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(std::fs::File::create(to).unwrap()))
        .unwrap();
    let mut ids = BTreeMap::new();
    for ch in summary.channels.values() {
        let s = ch.schema.as_ref().unwrap();
        let schema = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
        let c = w
            .add_channel(schema, &ch.topic, &ch.message_encoding, &ch.metadata)
            .unwrap();
        ids.insert(ch.topic.clone(), c);
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "fountain".into(),
        metadata: rec.metadata.clone(),
    })
    .unwrap();
    for m in &rec.messages {
        let mut data = m.data.clone();
        edit(&m.topic, m.sequence, &mut data);
        let header = mcap::records::MessageHeader {
            channel_id: ids[&m.topic],
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.log_time,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn a_tampered_recording_reports_its_first_divergence() {
    let f = record("tamper-src.mcap", "8", &[]);
    let rec = Recording::open(&f).unwrap();
    // An untouched rewrite still re-simulates: the rewriting is not what diverges.
    let same = tmp("tamper-same.mcap");
    rewrite(&f, &rec, &same, |_, _, _| {});
    let out = ok(&fountain(&[
        "replay",
        "--resimulate",
        same.to_str().unwrap(),
    ]));
    assert!(out.contains("identical: 8 frames"), "{out}");
    // Frame 5's mean density, one bit off. DensityDiagnostics in CDR: encapsulation (4),
    // stamp (8), frame_id (4 + "map\0" = 8), step (u64 at body offset 16), count (u32),
    // rest_density (f32), mean_density (f32 at body offset 32).
    let bad = tmp("tamper-bad.mcap");
    rewrite(&f, &rec, &bad, |topic, seq, data| {
        if topic == "/fountain/density" && seq == 5 {
            data[4 + 32] ^= 1;
        }
    });
    let out = fountain(&["replay", "--resimulate", bad.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    assert!(
        stdout.contains("DIVERGED at frame 5 on /fountain/density: mean_density"),
        "{stdout}"
    );
    assert!(
        stdout.contains("after 5 density and 5 points frames identical"),
        "{stdout}"
    );
    // A changed point: the divergence names the point.
    let bad = tmp("tamper-point.mcap");
    rewrite(&f, &rec, &bad, |topic, seq, data| {
        if topic == "/fountain/points" && seq == 2 {
            // The points end one byte before the message (is_dense follows them).
            let n = data.len() - 1;
            data[n - 32 * 7 + 4] ^= 0x10; // point 2600 - 7, y
        }
    });
    let out = fountain(&["replay", "--resimulate", bad.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    assert!(
        stdout
            .contains("DIVERGED at frame 2 on /fountain/points: point 2593 (byte 4 of 32) differs"),
        "{stdout}"
    );
}

#[test]
fn truncated_files_read_up_to_the_torn_chunk_and_never_panic() {
    // Small chunks: many of them, so truncation loses only the last.
    let f = record("trunc.mcap", "6", &["--chunk-size", "20000"]);
    let bytes = std::fs::read(&f).unwrap();
    let full = Recording::open(&f).unwrap().messages.len();
    let cut = tmp("cut.mcap");
    let mut best = 0;
    let lens: Vec<usize> = (0..bytes.len()).step_by(bytes.len() / 13 + 1).collect();
    for (i, &len) in lens.iter().enumerate() {
        std::fs::write(&cut, &bytes[..len]).unwrap();
        match Recording::open(&cut) {
            Ok(r) => {
                assert!(r.unfinished || len == bytes.len());
                assert!(r.messages.len() <= full);
                best = best.max(r.messages.len());
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
        // Every command either works on what is readable or says why; none panics.
        let c = cut.to_str().unwrap();
        let cmds: Vec<Vec<&str>> = match i % 3 {
            0 => vec![vec!["info", c]],
            1 => vec![vec!["replay", "--resimulate", c]],
            _ => vec![vec!["replay", "--rate", "50", "--no-iox2", "-q", c]],
        };
        for cmd in cmds {
            let out = fountain(&cmd);
            let all = text(&out);
            assert!(
                matches!(out.status.code(), Some(0 | 1)),
                "len {len}, {cmd:?}: {all}"
            );
            assert!(!all.contains("panicked"), "len {len}: {all}");
            if out.status.code() == Some(1) {
                assert!(
                    all.contains("Error: "),
                    "len {len}, {cmd:?}: a failure says why: {all}"
                );
            }
        }
    }
    assert!(best > 0);
    // Half the file still re-simulates, frame for frame, as far as it goes.
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let r = Recording::open(&cut).unwrap();
    assert!(r.unfinished && !r.messages.is_empty());
    let out = ok(&fountain(&[
        "replay",
        "--resimulate",
        cut.to_str().unwrap(),
    ]));
    assert!(out.contains("identical"), "{out}");
    let info = ok(&fountain(&["info", cut.to_str().unwrap()]));
    assert!(info.contains("unfinished"), "{info}");
}

fn replays(f: &Path) -> [Vec<String>; 3] {
    let f = f.to_str().unwrap().to_string();
    [
        vec!["info".into(), f.clone()],
        vec!["replay".into(), "--no-iox2".into(), f.clone()],
        vec!["replay".into(), "--resimulate".into(), f],
    ]
}

fn each_command(f: &Path, what: &str) {
    for cmd in replays(f) {
        let args: Vec<&str> = cmd.iter().map(String::as_str).collect();
        clear_error(&fountain(&args), what);
    }
}

#[test]
fn not_mcap_wrong_profile_and_no_fountain_topics_are_clear_errors() {
    let f = tmp("not.mcap");
    std::fs::write(&f, b"hello, this is not a recording").unwrap();
    each_command(&f, "is not an MCAP file");
    let e = tmp("empty.mcap");
    std::fs::write(&e, b"").unwrap();
    each_command(&e, "is not an MCAP file");
    each_command(&tmp("missing.mcap"), "cannot read");
    // MCAP magic, then garbage.
    let g = tmp("garbage.mcap");
    std::fs::write(&g, b"\x89MCAP0\r\n\x01\xff\xff\xff\xff\xff\xff\xff\xffjunk").unwrap();
    each_command(&g, "is damaged");

    let p = tmp("profile.mcap");
    {
        let mut w = mcap::WriteOptions::new()
            .profile("x-other")
            .create(std::io::BufWriter::new(std::fs::File::create(&p).unwrap()))
            .unwrap();
        w.finish().unwrap();
    }
    each_command(&p, "has profile \"x-other\", not \"ros2\"");

    // A ROS 2 bag of someone else's topics.
    let h = tmp("other-ros2.mcap");
    {
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(std::io::BufWriter::new(std::fs::File::create(&h).unwrap()))
            .unwrap();
        let s = w
            .add_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
            .unwrap();
        let c = w
            .add_channel(s, "/chatter", "cdr", &BTreeMap::new())
            .unwrap();
        let msg = [0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0];
        let header = mcap::records::MessageHeader {
            channel_id: c,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        };
        w.write_to_known_channel(&header, &msg).unwrap();
        w.finish().unwrap();
    }
    each_command(&h, "has no fountain topics (topics: /chatter)");
}

#[test]
fn replay_options_are_checked_before_anything_is_published() {
    let f = record("opts.mcap", "3", &[]);
    let f = f.to_str().unwrap();
    for (args, what) in [
        (
            vec!["--rate", "0"],
            "rate must be a number within 0.001..=1000000",
        ),
        (
            vec!["--rate=-2"],
            "rate must be a number within 0.001..=1000000",
        ),
        (vec!["--start", "100"], "past the end of the recording"),
        (
            vec!["--topics", "/fountain/inputs"],
            "is not a recorded output topic",
        ),
        (vec!["--topics", "/nope"], "is not a recorded output topic"),
    ] {
        let mut cmd = vec!["replay", f];
        cmd.extend(args);
        clear_error(&fountain(&cmd), what);
    }
}

#[test]
fn an_unwritable_path_or_a_full_disk_fails_at_start() {
    let out = fountain(&[
        "simulate",
        "--scene",
        SCENE,
        "--steps",
        "1",
        "-o",
        "/nonexistent-dir/x.mcap",
    ]);
    clear_error(&out, "cannot create /nonexistent-dir/x.mcap");
    let c = node_config_without_ros2();
    let out = fountain(&[
        "run",
        "--scene",
        SCENE,
        "--steps",
        "1",
        "--no-iox2",
        "--node-config",
        c.to_str().unwrap(),
        "--record",
        "/nonexistent-dir/x.mcap",
    ]);
    clear_error(&out, "cannot create /nonexistent-dir/x.mcap");
    // /dev/full: opening works, the first flush finds the disk full.
    if Path::new("/dev/full").exists() {
        let out = fountain(&[
            "simulate",
            "--scene",
            SCENE,
            "--steps",
            "1",
            "-o",
            "/dev/full",
        ]);
        clear_error(&out, "cannot write /dev/full");
    }
}

fn node_config_without_ros2() -> PathBuf {
    let c = tmp("node.toml");
    std::fs::write(&c, "[ros2]\nenabled = false\n").unwrap();
    c
}

fn start_run(file: &Path) -> Guard {
    let c = node_config_without_ros2();
    Guard(
        Command::new(env!("CARGO_BIN_EXE_fountain"))
            .args([
                "run",
                "--scene",
                SCENE,
                "--as-fast-as-possible",
                "--no-iox2",
                "--node-config",
                c.to_str().unwrap(),
                "--chunk-size",
                "20000",
                "--record",
                file.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

fn frames_in(file: &Path) -> u64 {
    Recording::open(file)
        .ok()
        .and_then(|r| r.topics().get("/fountain/density").map(|t| t.1))
        .unwrap_or(0)
}

fn wait_for_frames(file: &Path, n: u64) {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        if frames_in(file) >= n {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("no {n} frames in {} after 60 s", file.display());
}

/// The end of the last whole record after the magic (opcode u8, length u64 LE, body):
/// an independent walk of the file's framing, no MCAP reader involved.
fn whole_records_end(bytes: &[u8]) -> usize {
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        match (at + 9).checked_add(len) {
            Some(end) if end <= bytes.len() => at = end,
            _ => break,
        }
    }
    at
}

#[test]
fn sigkill_during_recording_loses_at_most_the_last_chunk() {
    let f = tmp("killed.mcap");
    let chunk = 20_000usize;
    let g = Guard(
        Command::new(env!("CARGO_BIN_EXE_fountain"))
            .args([
                "simulate",
                "--scene",
                SCENE,
                "--steps",
                "100000",
                "--quiet",
                "--chunk-size",
                &chunk.to_string(),
                "-o",
                f.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_for_frames(&f, 15);
    // SIGKILL: no handler runs, nothing is finished.
    let pid = g.0.id().to_string();
    Command::new("kill").args(["-KILL", &pid]).status().unwrap();
    drop(g);
    let bytes = std::fs::read(&f).unwrap();
    let r = Recording::open(&f).unwrap();
    assert!(r.unfinished);
    // What was readable before the kill is all still there.
    let frames = r.topics()["/fountain/density"].1;
    assert!(frames >= 15, "{frames}");
    // Only the chunk being written is torn: at most one chunk (its uncompressed size
    // plus the one message that overflowed it, a 2600-point cloud, plus framing) lies
    // past the last whole record.
    let tail = bytes.len() - whole_records_end(&bytes);
    let cloud = 32 * 2600 + 200;
    assert!(
        tail <= chunk + cloud + 4096,
        "{tail} bytes past the last whole record (file {} bytes)",
        bytes.len()
    );
    // And the reader reads every whole record: cutting the torn tail off changes nothing.
    let whole = Recording::parse(&bytes[..whole_records_end(&bytes)], &f).unwrap();
    assert_eq!(whole.messages.len(), r.messages.len());
    let info = ok(&fountain(&["info", f.to_str().unwrap()]));
    assert!(info.contains("unfinished"), "{info}");
    assert!(info.contains(&format!("{frames} msgs")), "{info}");
    let out = ok(&fountain(&["replay", "--resimulate", f.to_str().unwrap()]));
    assert!(
        out.contains(&format!("identical: {frames} frames")),
        "{out}"
    );
}

#[cfg(unix)]
fn signal_finishes_the_file(sig: &str) {
    let f = tmp(&format!("sig{sig}.mcap"));
    let mut g = start_run(&f);
    wait_for_frames(&f, 10);
    let pid = g.0.id().to_string();
    Command::new("kill")
        .args([&format!("-{sig}"), &pid])
        .status()
        .unwrap();
    let status = wait_exit(&mut g.0, Duration::from_secs(30)).expect("stops on the signal");
    assert!(status.success(), "{sig}: {status:?}");
    let r = Recording::open(&f).unwrap();
    assert!(!r.unfinished, "a {sig}'d recording has its summary");
    let sm = r.summary.expect("summary statistics");
    assert_eq!(sm.messages, r.messages.len() as u64);
    assert_eq!(sm.channels, 6);
    let info = ok(&fountain(&["info", f.to_str().unwrap()]));
    assert!(info.contains("state:     complete"), "{info}");
    assert!(
        info.contains(&format!("summary:   {} messages", r.messages.len())),
        "{info}"
    );
    assert_eq!(
        r.metadata.get("time_base").map(String::as_str),
        Some("wall")
    );
    let out = ok(&fountain(&["replay", "--resimulate", f.to_str().unwrap()]));
    assert!(out.contains("identical"), "{out}");
}

#[cfg(unix)]
#[test]
fn sigterm_finishes_the_file_with_its_summary() {
    signal_finishes_the_file("TERM");
}

#[cfg(unix)]
#[test]
fn sigint_finishes_the_file_with_its_summary() {
    signal_finishes_the_file("INT");
}

/// A disk that fills up after `budget` bytes; what reached it stays readable.
#[derive(Clone)]
struct FillingDisk {
    data: Arc<Mutex<std::io::Cursor<Vec<u8>>>>,
    budget: Arc<Mutex<usize>>,
}

impl Write for FillingDisk {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut left = self.budget.lock().unwrap();
        if *left == 0 {
            return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
        }
        let n = buf.len().min(*left);
        *left -= n;
        self.data.lock().unwrap().write(&buf[..n])
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for FillingDisk {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.data.lock().unwrap().seek(pos)
    }
}

/// Keeps every status the node hands its sinks.
struct StatusLog(Arc<Mutex<Vec<Status>>>);

impl Sink for StatusLog {
    fn name(&self) -> &'static str {
        "status-log"
    }
    fn publish(&mut self, _: &fountain::frame::Frame, status: &Status) -> Result<(), SinkError> {
        self.0.lock().unwrap().push(status.clone());
        Ok(())
    }
}

#[test]
fn a_write_failure_mid_run_stops_the_recording_with_an_error_while_the_simulation_goes_on() {
    let scene = fountain::config::load_scene(SCENE).unwrap().sim;
    let world = fountain::sim::World::new(scene).unwrap();
    let disk = FillingDisk {
        data: Default::default(),
        // Header, schemas and metadata fit; the disk fills during the third or so cloud
        // (2600 points, 83 kB each uncompressed).
        budget: Arc::new(Mutex::new(200_000)),
    };
    let info = RecordingInfo {
        scene_text: std::fs::read_to_string(SCENE).unwrap(),
        scene_path: SCENE.into(),
        seed: 7,
        simd_path: fountain::sim::simd::Path::detect().name().into(),
    };
    let options = RecorderOptions {
        chunk_size: 30_000,
        compression: ChunkCompression::None,
        ..Default::default()
    };
    let rec = Recorder::create_on(disk.clone(), "full-disk.mcap", &info, options).unwrap();
    let clock = MockClock::default();
    let mut node = Node::new(
        world,
        clock.clone(),
        NodeOptions {
            max_steps: Some(12),
            points_rate_hz: 0.0,
            ..Default::default()
        },
    );
    let log = Arc::new(Mutex::new(Vec::new()));
    node.add_sink(Box::new(rec));
    node.add_sink(Box::new(StatusLog(log.clone())));
    let stop = std::sync::atomic::AtomicBool::new(false);
    let errors = node.run(&stop);
    // The simulation went on to the end.
    assert_eq!(node.status().steps_taken, 12);
    let log = log.lock().unwrap();
    assert_eq!(log.len(), 12, "every frame reached the other sinks");
    // The recorder reports it stopped, from the failing frame on, in every status.
    let first = log
        .iter()
        .position(|s| !s.failed_sinks.is_empty())
        .expect("the failure reaches the status");
    assert!(first > 0 && first < 11, "failed at frame {first}");
    assert!(log[first..].iter().all(|s| s.failed_sinks.len() == 1));
    let f = &log[first].failed_sinks[0];
    assert_eq!(f.sink, "mcap");
    assert!(
        f.message.contains("recording to full-disk.mcap stopped"),
        "{}",
        f.message
    );
    // /diagnostics carries it as an ERROR status.
    let frame = node.frame().clone();
    let d =
        fountain::msgs::build::diagnostics_message(&frame, node.status(), 0.9, Default::default());
    let s = d
        .status
        .iter()
        .find(|s| s.name == "fountain: mcap")
        .expect("a status for the recording");
    assert_eq!(s.level, fountain::msgs::DiagnosticStatus::ERROR);
    assert!(s.message.contains("stopped"), "{}", s.message);
    // Finishing reports the error instead of pretending the file is whole.
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(errors[0].to_string().contains("stopped"), "{}", errors[0]);
    // What reached the disk reads as an unfinished recording of the first frames.
    let bytes = disk.data.lock().unwrap().get_ref().clone();
    let r = Recording::parse(&bytes, Path::new("full-disk.mcap")).unwrap();
    assert!(r.unfinished);
    let frames = r
        .topics()
        .get("/fountain/density")
        .map(|t| t.1)
        .unwrap_or(0);
    assert!(
        frames < first as u64 + 1,
        "{frames} frames for failure at {first}"
    );
}

/// Records `steps` frames of the small scene on the neighbour-sum path `path`, in this
/// process, to `name` in the scratch directory.
fn record_on(path: fountain::sim::simd::Path, name: &str, steps: u64) -> PathBuf {
    let scene = fountain::config::load_scene(SCENE).unwrap().sim;
    let world = fountain::sim::World::new(scene)
        .unwrap()
        .with_simd_path(path);
    let info = RecordingInfo {
        scene_text: std::fs::read_to_string(SCENE).unwrap(),
        scene_path: SCENE.into(),
        seed: world.params().seed,
        simd_path: world.simd_path().name().into(),
    };
    let f = tmp(name);
    let rec = Recorder::create(&f, &info, RecorderOptions::default()).unwrap();
    let mut node = Node::new(
        world,
        MockClock::default(),
        NodeOptions {
            max_steps: Some(steps),
            ..Default::default()
        },
    );
    node.add_sink(Box::new(rec));
    let errors = node.run(&std::sync::atomic::AtomicBool::new(false));
    assert!(errors.is_empty(), "{errors:?}");
    f
}

#[test]
fn a_recording_resimulates_on_the_neighbour_sums_it_ran_on() {
    use fountain::sim::simd::Path as SimdPath;
    // On the portable loops, whatever this CPU's fastest path is: the re-simulation must
    // choose them again (on a CPU with AVX2 or AVX-512 lanes, the fastest path sums in
    // another order and the frames would differ).
    let f = record_on(SimdPath::Portable, "portable.mcap", 8);
    let rec = Recording::open(&f).unwrap();
    assert_eq!(rec.metadata["simd_path"], "portable");
    let report = resimulate(&rec).unwrap();
    assert_eq!(report.divergence, None, "{report:?}");
    assert_eq!(report.density_checked, 8);
    // Every path this CPU has reproduces its own recording.
    for path in SimdPath::available() {
        let f = record_on(path, &format!("{}.mcap", path.name()), 4);
        let rec = Recording::open(&f).unwrap();
        assert_eq!(rec.metadata["simd_path"], path.name());
        let report = resimulate(&rec).unwrap();
        assert_eq!(report.divergence, None, "{path:?}: {report:?}");
    }
}

#[test]
fn a_recording_made_on_neighbour_sums_this_cpu_lacks_is_refused_with_the_reason() {
    let f = record_on(fountain::sim::simd::Path::Portable, "lacks.mcap", 2);
    let mut rec = Recording::open(&f).unwrap();
    rec.metadata.insert("simd_path".into(), "avx1024".into());
    let e = resimulate(&rec).unwrap_err().to_string();
    assert!(e.contains("\"avx1024\""), "{e}");
    assert!(e.contains("this CPU does not have"), "{e}");
    assert!(e.contains("portable"), "the paths it has: {e}");
    // And from the command line, with a non-zero exit and nothing stepped: the file
    // itself names the path (the metadata record is rewritten in place).
    let bytes = std::fs::read(&f).unwrap();
    let forged = replace_once(&bytes, b"portable", b"avx1024\0");
    let g = tmp("lacks-forged.mcap");
    std::fs::write(&g, forged).unwrap();
    let out = fountain(&["replay", "--resimulate", g.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("this CPU does not have"), "{err}");
}

/// `bytes` with the one occurrence of `from` replaced by `to` (of the same length).
fn replace_once(bytes: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    assert_eq!(from.len(), to.len());
    let at: Vec<usize> = (0..=bytes.len() - from.len())
        .filter(|&i| &bytes[i..i + from.len()] == from)
        .collect();
    assert_eq!(at.len(), 1, "{} occurrences", at.len());
    let mut out = bytes.to_vec();
    out[at[0]..at[0] + to.len()].copy_from_slice(to);
    out
}
