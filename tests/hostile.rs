//! Hostile inputs and faults (issue 17): each test is one reproduction from the issue, a
//! file, option or peer that used to crash, hang or bloat the process. Every command runs
//! with a timeout (killed by pid) so a hang fails the test instead of stalling the suite;
//! the allocation cases run under an address-space limit, so a reader that sizes an
//! allocation from a header field aborts here instead of quietly reserving gigabytes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use fountain::transport::mcap::Recording;

const SCENE: &str = "config/small.toml";

/// This test's scratch folder, emptied first.
fn dir(test: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("hostile")
        .join(test);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `fountain args`, killed after `timeout`; `vm_kb` limits its address space.
fn fountain_with(args: &[&str], vm_kb: Option<u64>, env: &[(&str, &str)], timeout: u64) -> Output {
    let bin = env!("CARGO_BIN_EXE_fountain");
    let mut cmd = match vm_kb {
        Some(kb) => {
            let mut c = Command::new("sh");
            c.arg("-c")
                .arg(format!("ulimit -v {kb} && exec \"$0\" \"$@\""))
                .arg(bin);
            c
        }
        None => Command::new(bin),
    };
    cmd.args(args)
        .env("RUST_BACKTRACE", "0")
        .env("ROS_DOMAIN_ID", "231")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let child = cmd.spawn().expect("start fountain");
    let pid = child.id().to_string();
    let (done, wait) = std::sync::mpsc::channel::<()>();
    let watchdog = std::thread::spawn(move || {
        if wait.recv_timeout(Duration::from_secs(timeout)).is_err() {
            let _ = Command::new("kill").args(["-KILL", &pid]).status();
        }
    });
    let out = child.wait_with_output().expect("wait for fountain");
    let _ = done.send(());
    let _ = watchdog.join();
    out
}

fn fountain(args: &[&str]) -> Output {
    fountain_with(args, None, &[], 90)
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

/// Exits with `code` (no signal, no panic) and says `what` on stderr.
fn refused(out: &Output, code: i32, what: &str) {
    let all = text(out);
    assert_eq!(out.status.code(), Some(code), "{all}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{all}");
    assert!(err.contains(what), "expected {what:?}: {all}");
}

fn record(d: &Path, name: &str, steps: &str, extra: &[&str]) -> PathBuf {
    let f = d.join(name);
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

// ---- MCAP surgery -------------------------------------------------------------------

/// `(offset, opcode, body range)` of every top-level record.
fn records(buf: &[u8]) -> Vec<(usize, u8, std::ops::Range<usize>)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= buf.len() {
        let len = u64::from_le_bytes(buf[at + 1..at + 9].try_into().unwrap()) as usize;
        if at + 9 + len > buf.len() {
            break;
        }
        out.push((at, buf[at], at + 9..at + 9 + len));
        at += 9 + len;
    }
    out
}

fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A zstd frame of raw (stored) blocks: what a compressor emits for incompressible data.
fn zstd_stored(data: &[u8]) -> Vec<u8> {
    let mut f = vec![0x28, 0xB5, 0x2F, 0xFD, 0xA0];
    f.extend((data.len() as u32).to_le_bytes());
    let blocks: Vec<&[u8]> = data.chunks(1 << 16).collect();
    for (i, b) in blocks.iter().enumerate() {
        let last = (i + 1 == blocks.len()) as u32;
        let h = last | ((b.len() as u32) << 3);
        f.extend(&h.to_le_bytes()[..3]);
        f.extend(*b);
    }
    f
}

/// The records inside the `n`-th chunk of an uncompressed recording, and the chunk's
/// top-level record.
fn chunk_records(buf: &[u8], n: usize) -> (usize, std::ops::Range<usize>, Vec<u8>) {
    let (at, _, body) = records(buf)
        .into_iter()
        .filter(|r| r.1 == 0x06)
        .nth(n)
        .expect("enough chunks");
    let b = &buf[body.clone()];
    let clen = u32::from_le_bytes(b[28..32].try_into().unwrap()) as usize;
    assert_eq!(clen, 0, "an uncompressed recording");
    let data = b[32 + 8..].to_vec();
    (at, body, data)
}

/// Replaces the `n`-th chunk with one holding `inner` (compressed as `codec`, `""` or
/// `"zstd"`), its CRC computed (`fix_crc`) or kept from the original.
fn rechunk(buf: &[u8], n: usize, inner: &[u8], codec: &str, fix_crc: bool) -> Vec<u8> {
    let (at, body, _) = chunk_records(buf, n);
    let b = &buf[body.clone()];
    let old_crc = u32::from_le_bytes(b[24..28].try_into().unwrap());
    let data = if codec == "zstd" {
        zstd_stored(inner)
    } else {
        inner.to_vec()
    };
    let mut nb = b[..16].to_vec();
    nb.extend((inner.len() as u64).to_le_bytes());
    nb.extend(if fix_crc { crc32(inner) } else { old_crc }.to_le_bytes());
    nb.extend((codec.len() as u32).to_le_bytes());
    nb.extend(codec.as_bytes());
    nb.extend((data.len() as u64).to_le_bytes());
    nb.extend(&data);
    let mut out = buf[..at].to_vec();
    out.push(0x06);
    out.extend((nb.len() as u64).to_le_bytes());
    out.extend(nb);
    out.extend(&buf[body.end..]);
    out
}

fn readers(f: &Path, d: &Path) -> Vec<Vec<String>> {
    let f = f.to_str().unwrap().to_string();
    let png = d.join("r.png").to_str().unwrap().to_string();
    let plot = d.join("p.png").to_str().unwrap().to_string();
    vec![
        vec!["info".into(), f.clone()],
        vec![
            "render".into(),
            "--mcap".into(),
            f.clone(),
            "--size".into(),
            "64x48".into(),
            "-o".into(),
            png,
        ],
        vec![
            "plot".into(),
            "--mcap".into(),
            f.clone(),
            "--size".into(),
            "320x240".into(),
            "-o".into(),
            plot,
        ],
        vec!["replay".into(), "--resimulate".into(), f],
    ]
}

/// Runs every reader on `f` with at most 2 GB of address space: none may die of a signal
/// or a panic; each says `what` (on either stream).
fn every_reader_survives(f: &Path, d: &Path, what: &str) {
    for cmd in readers(f, d) {
        let args: Vec<&str> = cmd.iter().map(String::as_str).collect();
        let out = fountain_with(&args, Some(2 << 20), &[], 90);
        let all = text(&out);
        assert!(matches!(out.status.code(), Some(0 | 1)), "{cmd:?}: {all}");
        assert!(
            !all.contains("panicked") && !all.contains("memory allocation"),
            "{cmd:?}: {all}"
        );
        assert!(all.contains(what), "{cmd:?}: expected {what:?}: {all}");
    }
}

#[test]
fn issue_17_case_1_a_record_length_of_2_60_inside_a_compressed_chunk_is_damage() {
    let d = dir("case1");
    let f = record(
        &d,
        "a.mcap",
        "6",
        &["--compression", "none", "--chunk-size", "20000"],
    );
    let buf = std::fs::read(&f).unwrap();
    let (_, _, mut inner) = chunk_records(&buf, 2);
    inner[1..9].copy_from_slice(&(1u64 << 60).to_le_bytes());
    // The CRC matches the edited records: only the length is wrong.
    let bad = rechunk(&buf, 2, &inner, "zstd", true);
    let g = d.join("bad.mcap");
    std::fs::write(&g, &bad).unwrap();
    let rec = Recording::parse(&bad, &g).unwrap();
    let damage = rec.damage.as_deref().expect("named damage");
    assert!(damage.starts_with("chunk 2 (at byte "), "{damage}");
    let before = Recording::open(&f).unwrap();
    let first_chunk = before
        .messages
        .iter()
        .take_while(|m| rec.messages.iter().any(|n| n == *m))
        .count();
    assert!(
        first_chunk > 0 && rec.messages.len() == first_chunk,
        "what precedes is kept: {first_chunk} of {} ({damage})",
        rec.messages.len()
    );
    every_reader_survives(&g, &d, "chunk 2");
}

#[test]
fn issue_17_case_2_a_flipped_byte_in_an_uncompressed_chunk_fails_its_crc() {
    let d = dir("case2");
    let f = record(
        &d,
        "a.mcap",
        "6",
        &["--compression", "none", "--chunk-size", "20000"],
    );
    let mut buf = std::fs::read(&f).unwrap();
    let (_, body, inner) = chunk_records(&buf, 2);
    // A byte in the middle of the chunk's records (a point of a cloud).
    let at = body.start + 40 + inner.len() / 2;
    buf[at] ^= 0x01;
    let g = d.join("flipped.mcap");
    std::fs::write(&g, &buf).unwrap();
    let rec = Recording::parse(&buf, &g).unwrap();
    let damage = rec.damage.as_deref().expect("named damage");
    assert!(
        damage.starts_with("chunk 2 (at byte ") && damage.contains("CRC"),
        "{damage}"
    );
    let info = ok(&fountain(&["info", g.to_str().unwrap()]));
    assert!(info.contains("state:     damaged: chunk 2"), "{info}");
    every_reader_survives(&g, &d, "chunk 2");
    // What precedes the damage still re-simulates, frame for frame.
    let out = fountain(&["replay", "--resimulate", g.to_str().unwrap()]);
    assert!(ok(&out).contains("identical"), "{}", text(&out));
}

#[test]
fn issue_17_case_10_length_fields_in_records_are_checked_before_allocating() {
    let d = dir("case10");
    let f = record(&d, "a.mcap", "3", &["--compression", "none"]);
    let buf = std::fs::read(&f).unwrap();
    // The compression name's length of the first chunk: 0xFFFFFFFF.
    let (_, body, _) = chunk_records(&buf, 0);
    let mut a = buf.clone();
    a[body.start + 28..body.start + 32].copy_from_slice(&u32::MAX.to_le_bytes());
    let g = d.join("codec.mcap");
    std::fs::write(&g, &a).unwrap();
    let out = fountain_with(&["info", g.to_str().unwrap()], Some(2 << 20), &[], 60);
    refused(&out, 1, "chunk 0 (at byte");
    // The metadata record's name length: 0xFFFFFFF0.
    let (_, _, meta) = records(&buf).into_iter().find(|r| r.1 == 0x0C).unwrap();
    let mut b = buf.clone();
    b[meta.start..meta.start + 4].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let h = d.join("meta.mcap");
    std::fs::write(&h, &b).unwrap();
    let out = fountain_with(&["info", h.to_str().unwrap()], Some(2 << 20), &[], 60);
    refused(&out, 1, "metadata name length says 4294967280 bytes");
}

/// Writes `rec` back as a `ros2` MCAP file with `edit` applied to each message's
/// sequence, and `meta` to the metadata.
fn rewrite(
    rec: &Recording,
    to: &Path,
    mut seq: impl FnMut(&str, u32, bool) -> u32,
    meta: impl FnOnce(&mut BTreeMap<String, String>),
) {
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(std::fs::File::create(to).unwrap()))
        .unwrap();
    let mut ids = BTreeMap::new();
    let mut metadata = rec.metadata.clone();
    meta(&mut metadata);
    for m in &rec.messages {
        if !ids.contains_key(&m.topic) {
            let s = w.add_schema(&m.type_name, "ros2msg", b"").unwrap();
            let c = w.add_channel(s, &m.topic, "cdr", &BTreeMap::new()).unwrap();
            ids.insert(m.topic.clone(), c);
        }
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "fountain".into(),
        metadata,
    })
    .unwrap();
    let n = rec.messages.len();
    for (i, m) in rec.messages.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: ids[&m.topic],
            sequence: seq(&m.topic, m.sequence, i + 1 == n),
            log_time: m.log_time,
            publish_time: m.log_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn issue_17_case_3_resimulation_is_bounded_by_the_frames_recorded() {
    let d = dir("case3");
    let f = record(&d, "a.mcap", "4", &[]);
    let rec = Recording::open(&f).unwrap();
    let last_density = rec
        .messages
        .iter()
        .rposition(|m| m.topic == "/fountain/density")
        .unwrap();
    let g = d.join("forged.mcap");
    let mut i = 0;
    rewrite(
        &rec,
        &g,
        |_, s, _| {
            let r = if i == last_density { u32::MAX } else { s };
            i += 1;
            r
        },
        |_| {},
    );
    let out = fountain_with(
        &["replay", "--resimulate", g.to_str().unwrap()],
        None,
        &[],
        60,
    );
    refused(
        &out,
        1,
        "has no message for frame 3, but the recording goes on to frame 4294967295",
    );
}

/// A format 0 MIDI file: C4 for a beat, E4 for a beat, at 96 ticks a beat.
fn two_notes() -> Vec<u8> {
    let body = [
        0x00, 0x90, 60, 100, 0x60, 0x80, 60, 0, 0x00, 0x90, 64, 127, 0x60, 0x80, 64, 0, 0x00, 0xff,
        0x2f, 0x00,
    ];
    let mut f = b"MThd".to_vec();
    f.extend([0, 0, 0, 6, 0, 0, 0, 1, 0, 96]);
    f.extend(b"MTrk");
    f.extend((body.len() as u32).to_be_bytes());
    f.extend(body);
    f
}

#[test]
fn issue_17_case_9_a_recording_never_makes_a_reader_open_a_file() {
    let d = dir("case9");
    let midi = d.join("tune.mid");
    std::fs::write(&midi, two_notes()).unwrap();
    // A recording whose scene names a file: refused, not opened.
    let f = record(&d, "a.mcap", "3", &[]);
    let rec = Recording::open(&f).unwrap();
    let g = d.join("names-a-file.mcap");
    rewrite(
        &rec,
        &g,
        |_, s, _| s,
        |m| {
            let scene = m.get_mut("scene").unwrap();
            *scene = scene.replace("[music]", "");
            scene.push_str(&format!("\n[music]\nmidi = {:?}\n", midi.to_str().unwrap()));
        },
    );
    let out = fountain(&["replay", "--resimulate", g.to_str().unwrap()]);
    refused(&out, 1, "`music.midi`");
    refused(&out, 1, "no file in a recorded scene");
    // A recorded scene is held to a scene file's size limit too.
    let huge = d.join("huge-scene.mcap");
    rewrite(
        &rec,
        &huge,
        |_, s, _| s,
        |m| {
            m.insert("scene".into(), "#".repeat(17 << 20));
        },
    );
    let out = fountain(&["replay", "--resimulate", huge.to_str().unwrap()]);
    refused(
        &out,
        1,
        "longer than 16777216 bytes, the limit for a scene file",
    );
    // A scene that plays a MIDI file records the melody, so its recording stands alone.
    let base = std::fs::read_to_string("config/musical_fountain.toml").unwrap();
    let without_notes = base.split("[[music.notes]]").next().unwrap();
    let scene = d.join("dance.toml");
    std::fs::write(&scene, format!("{without_notes}midi = \"tune.mid\"\n")).unwrap();
    let r = d.join("dance.mcap");
    ok(&fountain(&[
        "simulate",
        "--scene",
        scene.to_str().unwrap(),
        "--steps",
        "40",
        "--quiet",
        "-o",
        r.to_str().unwrap(),
    ]));
    std::fs::remove_file(&midi).unwrap();
    let out = ok(&fountain(&["replay", "--resimulate", r.to_str().unwrap()]));
    assert!(out.contains("identical: 40 frames"), "{out}");
    let recorded = Recording::open(&r).unwrap().metadata["scene"].clone();
    assert!(!recorded.contains("midi"), "{recorded}");
}

#[test]
fn issue_17_case_9_dev_zero_is_refused_at_a_size_limit() {
    let d = dir("devzero");
    let png = d.join("p.png");
    for (args, what) in [
        (
            vec!["simulate", "--scene", "/dev/zero", "--steps", "1"],
            "longer than 16777216 bytes, the limit for a scene file",
        ),
        (
            vec![
                "plot",
                "--diagnostics",
                "/dev/zero",
                "-o",
                png.to_str().unwrap(),
            ],
            "the limit for a diagnostics CSV",
        ),
        (vec!["info", "/dev/zero"], "is not an MCAP file"),
        (
            vec!["notes", "midi", "/dev/zero", "--dry-run"],
            "the limit for a MIDI file",
        ),
        (
            vec!["run", "--node-config", "/dev/zero", "--steps", "1"],
            "the limit for a node file",
        ),
    ] {
        // 256 MB of address space: reading to the end would not fit.
        let out = fountain_with(&args, Some(1 << 20), &[], 60);
        refused(&out, 1, what);
    }
}

#[test]
fn issue_17_case_4_a_scene_over_the_particle_budget_is_refused_before_allocation() {
    let d = dir("case4");
    let big = d.join("big.toml");
    std::fs::write(
        &big,
        "[basin]\nmin = [0.0, 0.0, 0.0]\nmax = [2.0, 2.0, 2.0]\n[fluid]\nspacing = 0.01\n\
         [[fluid.blocks]]\nmin = [0.0, 0.0, 0.0]\nmax = [100.0, 100.0, 100.0]\n",
    )
    .unwrap();
    let b = big.to_str().unwrap();
    let png = d.join("r.png");
    for args in [
        vec!["simulate", "--scene", b, "--steps", "1"],
        vec![
            "render",
            "--scene",
            b,
            "--steps",
            "1",
            "-o",
            png.to_str().unwrap(),
        ],
        vec![
            "run",
            "--scene",
            b,
            "--steps",
            "1",
            "--no-iox2",
            "--as-fast-as-possible",
        ],
    ] {
        let out = fountain_with(&args, Some(2 << 20), &[], 60);
        refused(
            &out,
            1,
            "1000000000000 particles (about 256000000000000 bytes), above the particle budget",
        );
    }
    // 100,000 one-particle blocks on one point: few particles, 10¹⁰ neighbour pairs.
    let point = d.join("point.toml");
    let mut s = String::from(
        "[basin]\nmin = [0.0, 0.0, 0.0]\nmax = [2.0, 2.0, 2.0]\n[fluid]\nspacing = 0.1\n",
    );
    for _ in 0..100_000 {
        s.push_str("[[fluid.blocks]]\nmin = [1.0, 1.0, 1.0]\nmax = [1.1, 1.1, 1.1]\n");
    }
    std::fs::write(&point, s).unwrap();
    let out = fountain_with(
        &[
            "simulate",
            "--scene",
            point.to_str().unwrap(),
            "--steps",
            "1",
        ],
        None,
        &[],
        90,
    );
    refused(&out, 1, "100000 particles with at least");
    refused(&out, 1, "neighbour pairs at the start");
    // The budget is the user's: a flag or the environment.
    let out = fountain(&[
        "simulate",
        "--scene",
        SCENE,
        "--steps",
        "1",
        "--max-particles",
        "1000",
    ]);
    refused(&out, 1, "2600 particles");
    let out = fountain_with(
        &["simulate", "--scene", SCENE, "--steps", "1"],
        None,
        &[("FOUNTAIN_MAX_PARTICLES", "1000")],
        60,
    );
    refused(&out, 1, "above the particle budget of 1000 particles");
    ok(&fountain(&[
        "simulate",
        "--scene",
        SCENE,
        "--steps",
        "1",
        "--quiet",
        "--max-particles",
        "2600",
    ]));
    // The same scene in a recording's metadata.
    let f = record(&d, "a.mcap", "2", &[]);
    let rec = Recording::open(&f).unwrap();
    let g = d.join("big-scene.mcap");
    let big_text = std::fs::read_to_string(&big).unwrap();
    rewrite(
        &rec,
        &g,
        |_, s, _| s,
        |m| {
            m.insert("scene".into(), big_text.clone());
        },
    );
    let out = fountain_with(
        &["replay", "--resimulate", g.to_str().unwrap()],
        Some(2 << 20),
        &[],
        60,
    );
    refused(&out, 1, "above the particle budget");
    // bench trade's finest spacing on a far-flung block.
    let far = d.join("far.toml");
    std::fs::write(
        &far,
        "[basin]\nmin = [0.0, 0.0, 0.0]\nmax = [50.0, 50.0, 50.0]\n[fluid]\nspacing = 0.1\n\
         [[fluid.blocks]]\nmin = [0.0, 0.0, 0.0]\nmax = [50.0, 50.0, 10.0]\n[fountain]\nenabled = false\n",
    )
    .unwrap();
    let out = fountain_with(
        &[
            "bench",
            "trade",
            "--scene",
            far.to_str().unwrap(),
            "--spacings",
            "0.005",
            "--out",
            d.join("t").to_str().unwrap(),
            "--max-particles",
            "5000000",
        ],
        Some(2 << 20),
        &[],
        60,
    );
    refused(&out, 1, "above the particle budget of 5000000 particles");
}

fn wav(path: &Path, spec: hound::WavSpec, samples: &[f32]) {
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        match spec.sample_format {
            hound::SampleFormat::Float => w.write_sample(s).unwrap(),
            hound::SampleFormat::Int => w.write_sample((s * 32767.0) as i16).unwrap(),
        }
    }
    w.finalize().unwrap();
}

#[test]
fn issue_17_case_5_a_hop_longer_than_the_window_steps_past_it() {
    let d = dir("case5");
    let f = d.join("tone.wav");
    let rate = 16_000;
    let tone: Vec<f32> = (0..rate)
        .map(|i| (i as f32 * 440.0 * std::f32::consts::TAU / rate as f32).sin() * 0.5)
        .collect();
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    wav(&f, spec, &tone);
    for hop in ["1.5", "0.3", "0.05"] {
        let out = fountain(&[
            "notes",
            "audio",
            f.to_str().unwrap(),
            "--hop",
            hop,
            "--dry-run",
        ]);
        let stdout = ok(&out);
        let hop: f64 = hop.parse().unwrap();
        // Windows of 40 ms start at 0, hop, 2·hop, ... while they fit in the second.
        let windows = ((1.0 - 0.04) / hop).floor() as usize + 1;
        let notes = stdout.lines().filter(|l| l.contains("\"pitch\"")).count();
        assert!(
            notes >= windows,
            "hop {hop}: {notes} notes for {windows} windows: {stdout}"
        );
    }
    // In pieces, the same: the hop spans the pieces.
    let params = fountain::music::audio::AnalysisParams {
        hop: 0.05,
        ..Default::default()
    };
    let mut t = fountain::music::audio::PitchTracker::new(params, rate).unwrap();
    let mut times = Vec::new();
    for piece in tone.chunks(333) {
        t.push(piece, &mut |n: fountain::music::Note| {
            times.push(n.time);
            Ok::<(), ()>(())
        })
        .unwrap();
    }
    let want: Vec<f64> = (0..times.len()).map(|i| i as f64 * 0.05).collect();
    assert_eq!(times.len(), 20);
    for (a, b) in times.iter().zip(&want) {
        assert!((a - b).abs() < 1e-9, "{times:?}");
    }
}

#[test]
fn issue_17_case_10_a_wav_claiming_4_gb_and_a_nan_wav_are_clear_errors() {
    let d = dir("wav");
    let f = d.join("claims.wav");
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 16_000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    wav(&f, spec, &vec![0.1; 250]);
    let mut b = std::fs::read(&f).unwrap();
    let data = b.windows(4).position(|w| w == b"data").unwrap();
    b[data + 4..data + 8].copy_from_slice(&0xFFFF_FFFCu32.to_le_bytes());
    std::fs::write(&f, &b).unwrap();
    let out = fountain_with(
        &["notes", "audio", f.to_str().unwrap(), "--dry-run"],
        Some(2 << 20),
        &[],
        60,
    );
    refused(&out, 1, "truncated");
    let n = d.join("nan.wav");
    let mut s = vec![0.1f32; 8000];
    s[1234] = f32::NAN;
    wav(&n, spec, &s);
    let out = fountain(&["notes", "audio", n.to_str().unwrap(), "--dry-run"]);
    refused(&out, 1, "sample 1234 is NaN, not a finite number");
}

#[test]
fn issue_17_case_12_a_midi_meta_event_longer_than_its_track_is_an_error() {
    let d = dir("midi");
    let mut m = two_notes();
    // Replace the end-of-track meta with a text meta event announcing 2²⁸ − 1 bytes.
    let n = m.len();
    m.truncate(n - 4);
    m.extend([0x00, 0xff, 0x01, 0xff, 0xff, 0xff, 0x7f, b'x']);
    let len = (m.len() - 22) as u32;
    m[18..22].copy_from_slice(&len.to_be_bytes());
    let f = d.join("meta.mid");
    std::fs::write(&f, &m).unwrap();
    let out = fountain(&["notes", "midi", f.to_str().unwrap(), "--dry-run"]);
    refused(
        &out,
        1,
        "the meta event at byte 38 announces 268435455 bytes, the track holds 1 more",
    );
}

#[test]
fn issue_17_case_8_a_replay_rate_of_1e_30_is_refused() {
    let d = dir("case8");
    let f = record(&d, "a.mcap", "2", &[]);
    for rate in ["1e-30", "1e30", "0", "nan"] {
        let out = fountain(&[
            "replay",
            f.to_str().unwrap(),
            "--rate",
            rate,
            "--no-iox2",
            "-q",
        ]);
        refused(&out, 1, "the rate must be a number within 0.001..=1000000");
    }
}

#[test]
fn issue_17_case_12_small_cli_items_are_refused_clearly() {
    let d = dir("cli");
    for rate in ["nan", "-5", "inf"] {
        let flag = format!("--points-rate={rate}");
        let out = fountain(&["simulate", "--scene", SCENE, "--steps", "1", &flag]);
        refused(&out, 2, "expected 0..=1000 Hz");
    }
    let out = fountain(&["bench", "step", "--scene", SCENE, "--threads", "0"]);
    refused(&out, 2, "--threads");
    let out = fountain(&["bench", "step", "--scene", SCENE, "--steps", "0"]);
    refused(&out, 2, "--steps");
    let out = fountain(&[
        "bench",
        "dambreak",
        "--scene",
        "config/fountain_small.toml",
        "--frames",
        "2",
        "--out",
        d.to_str().unwrap(),
    ]);
    refused(&out, 1, "fountain.enabled");
    let out = fountain(&[
        "bench",
        "trade",
        "--spacings",
        "nan",
        "--out",
        d.to_str().unwrap(),
    ]);
    refused(&out, 2, "expected a positive number, got `nan`");
    let jpg = d.join("out/r.jpg");
    let out = fountain(&[
        "render",
        "--scene",
        SCENE,
        "--steps",
        "1",
        "-o",
        jpg.to_str().unwrap(),
    ]);
    refused(&out, 1, "only .png and .gif are written");
    assert!(!jpg.exists(), "no folder named r.jpg");
    // An error is printed once.
    let out = fountain(&["simulate", "--scene", "no-such-scene.toml", "--steps", "1"]);
    refused(&out, 1, "No such file");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
}

/// Captures the warnings the library logs (this test binary's only logger).
struct Capture(std::sync::Mutex<Vec<String>>);
impl log::Log for Capture {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= log::Level::Warn
    }
    fn log(&self, r: &log::Record) {
        if r.level() <= log::Level::Warn && r.args().to_string().contains("rejected input") {
            self.0.lock().unwrap().push(r.args().to_string());
        }
    }
    fn flush(&self) {}
}
static CAPTURE: Capture = Capture(std::sync::Mutex::new(Vec::new()));

/// A peer flooding the node with bad pump commands and bad notes, a batch per poll.
struct Flood(u32);
impl fountain::node::Sink for Flood {
    fn name(&self) -> &'static str {
        "flood"
    }
    fn publish(
        &mut self,
        _: &fountain::frame::Frame,
        _: &fountain::node::Status,
    ) -> Result<(), fountain::node::SinkError> {
        Ok(())
    }
    fn poll(&mut self, inbox: &mut fountain::node::Inbox, _: &fountain::node::Status) {
        use fountain::node::inputs::{validate_note, validate_pump};
        for i in 0..self.0 {
            inbox.offer(validate_pump("/fountain/pump", 1, f32::NAN, i as f32));
            inbox.offer(validate_note("/fountain/note", 200.0 + i as f32, 1.0, 0.0));
            inbox.reject(fountain::node::Rejection::new(
                "/fountain/pump",
                "malformed: short",
            ));
        }
    }
}

#[test]
fn issue_17_case_11_rejections_are_logged_at_most_once_a_second_per_reason_and_counted() {
    use fountain::node::{MockClock, Node, NodeOptions};
    log::set_logger(&CAPTURE).unwrap();
    log::set_max_level(log::LevelFilter::Warn);
    let scene = fountain::config::load_scene(SCENE).unwrap().sim;
    let clock = MockClock::default();
    let mut options = NodeOptions::default();
    options.pacing.real_time = false;
    let mut node = Node::new(
        fountain::sim::World::new(scene).unwrap(),
        clock.clone(),
        options,
    );
    node.add_sink(Box::new(Flood(100)));
    // Ten polls of 300 rejections, a quarter of a second apart: 2.5 s of flood.
    for _ in 0..10 {
        node.poll_inputs();
        clock.advance(Duration::from_millis(250));
    }
    let st = node.status();
    assert_eq!(st.rejected_inputs, 3000);
    let by: Vec<(&str, u32)> = st
        .rejected_by_reason
        .iter()
        .map(|(k, v)| (k.as_str(), *v))
        .collect();
    assert_eq!(
        by,
        vec![
            ("/fountain/note: note pitch", 1000),
            ("/fountain/pump: `speed`", 1000),
            ("/fountain/pump: malformed", 1000),
        ],
        "{by:?}"
    );
    let lines = CAPTURE.0.lock().unwrap().clone();
    // Three reasons, each logged at 0, 1 and 2 s: nine lines, not 3,000.
    assert_eq!(lines.len(), 9, "{lines:#?}");
    assert!(
        lines[3..]
            .iter()
            .any(|l| l.contains("399 more like it not logged")),
        "{lines:#?}"
    );
    // /diagnostics carries the count per reason.
    let m = fountain::msgs::build::diagnostics_message(
        node.frame(),
        st,
        0.9,
        fountain::msgs::Header::default(),
    );
    let values: Vec<(String, String)> = m
        .status
        .iter()
        .flat_map(|s| s.values.iter().map(|kv| (kv.key.clone(), kv.value.clone())))
        .collect();
    assert!(
        values.contains(&("rejected /fountain/pump: malformed".into(), "1000".into())),
        "{values:?}"
    );
}

#[test]
fn issue_17_case_12_a_node_start_logs_no_inconsistent_clock_topic() {
    // ros2-client's own /clock reader was typed builtin_interfaces/Time, the node's /clock
    // writer rosgraph_msgs/Clock: RustDDS logged an ERROR at every start.
    let out = fountain_with(
        &[
            "run",
            "--scene",
            SCENE,
            "--steps",
            "30",
            "--no-iox2",
            "--as-fast-as-possible",
        ],
        None,
        &[("ROS_DOMAIN_ID", "232")],
        90,
    );
    let all = text(&out);
    assert!(out.status.success(), "{all}");
    assert!(!all.contains("Inconsistent topic"), "{all}");
    assert!(!all.contains(" ERROR "), "{all}");
}
