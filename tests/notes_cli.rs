//! `fountain notes ... --dry-run` on real inputs: tones from sox, speech from espeak-ng,
//! a MIDI file written here, a score file; and broken inputs get clear errors.
//! (`tests/run.sh` installs sox and espeak-ng.)

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use fountain::music::{Note, pitch_to_hz};

/// A scratch folder for one test.
fn dir(test: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("notes_cli")
        .join(test);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs a command to completion, killing it (by its pid) after 60 s.
fn run(cmd: &mut Command, stdin: Option<Vec<u8>>) -> Output {
    let mut child = cmd
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {cmd:?}: {e}"));
    let feeder = stdin.map(|bytes| {
        let mut pipe = child.stdin.take().unwrap();
        std::thread::spawn(move || {
            let _ = pipe.write_all(&bytes);
        })
    });
    let (mut out, mut err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let reader = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut out, &mut v).unwrap();
        v
    });
    let err_reader = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut err, &mut v).unwrap();
        v
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{cmd:?} did not finish in 60 s");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if let Some(f) = feeder {
        f.join().unwrap();
    }
    Output {
        status,
        stdout: reader.join().unwrap(),
        stderr: err_reader.join().unwrap(),
    }
}

fn fountain_notes(args: &[&str], stdin: Option<Vec<u8>>) -> Output {
    run(
        Command::new(env!("CARGO_BIN_EXE_fountain"))
            .arg("notes")
            .args(args),
        stdin,
    )
}

/// The notes a dry run prints; fails the test if it failed.
fn dry_run(args: &[&str], stdin: Option<Vec<u8>>) -> Vec<Note> {
    let mut a = args.to_vec();
    a.push("--dry-run");
    let out = fountain_notes(&a, stdin);
    assert!(
        out.status.success(),
        "fountain notes {a:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l:?}: {e}")))
        .collect()
}

/// The error a failing run prints; fails the test if it succeeded or panicked.
fn failure(args: &[&str]) -> String {
    let out = fountain_notes(args, None);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "fountain notes {args:?} succeeded");
    assert!(
        !err.contains("panicked"),
        "fountain notes {args:?} panicked: {err}"
    );
    err
}

fn sox(args: &[&str]) {
    let out = run(Command::new("sox").args(args), None);
    assert!(
        out.status.success(),
        "sox {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn tones_across_the_voice_range_are_detected_within_one_percent() {
    let d = dir("tones");
    // 16 kHz 16-bit mono, and 44.1 kHz 24-bit stereo (channels are averaged).
    for (rate, bits, channels) in [("16000", "16", "1"), ("44100", "24", "2")] {
        for f in [80.0, 98.0, 147.0, 220.0, 311.1, 440.0, 659.3, 880.0, 1000.0] {
            let wav = d.join(format!("tone_{f}_{rate}.wav"));
            let freq = format!("{f}");
            sox(&[
                "-n",
                "-r",
                rate,
                "-b",
                bits,
                "-c",
                channels,
                path_str(&wav),
                "synth",
                "0.5",
                "sine",
                &freq,
                "vol",
                "0.5",
            ]);
            let notes = dry_run(&["audio", path_str(&wav)], None);
            assert_eq!(notes.len(), 47, "0.5 s in 10 ms hops of 40 ms windows");
            for n in &notes {
                assert!(!n.is_rest(), "{f} Hz at {rate} Hz: a rest at {}", n.time);
                let got = pitch_to_hz(n.pitch as f64);
                assert!(
                    (got / f - 1.0).abs() < 0.01,
                    "{f} Hz at {rate} Hz: detected {got:.2} Hz at {} s",
                    n.time
                );
                assert!(
                    n.loudness > 0.8,
                    "a -9 dBFS tone has loudness {}",
                    n.loudness
                );
            }
        }
    }
}

#[test]
fn silence_gives_rests() {
    let d = dir("silence");
    let wav = d.join("silence.wav");
    sox(&[
        "-n",
        "-r",
        "16000",
        "-b",
        "16",
        "-c",
        "1",
        path_str(&wav),
        "trim",
        "0",
        "1",
    ]);
    let notes = dry_run(&["audio", path_str(&wav)], None);
    assert_eq!(notes.len(), 97);
    assert!(notes.iter().all(|n| n.is_rest() && n.loudness == 0.0));
    // and quiet noise below the silence gate (-50 dBFS) too
    let hiss = d.join("hiss.wav");
    sox(&[
        "-n",
        "-r",
        "16000",
        "-b",
        "16",
        "-c",
        "1",
        path_str(&hiss),
        "synth",
        "1",
        "whitenoise",
        "vol",
        "0.001",
    ]);
    let notes = dry_run(&["audio", path_str(&hiss)], None);
    assert!(
        notes.iter().all(|n| n.is_rest()),
        "{:?}",
        notes.iter().find(|n| !n.is_rest())
    );
}

#[test]
fn raw_pcm_on_standard_input_is_analysed_like_a_microphone_pipe() {
    let d = dir("stdin");
    let raw = d.join("tone.raw");
    // what `arecord -f S16_LE -r 16000 -c 1` writes: 0.3 s of silence then 0.5 s of 300 Hz
    sox(&[
        "-n",
        "-t",
        "raw",
        "-r",
        "16000",
        "-e",
        "signed",
        "-b",
        "16",
        "-c",
        "1",
        path_str(&raw),
        "synth",
        "0.5",
        "sine",
        "300",
        "vol",
        "0.5",
        "pad",
        "0.3",
        "0",
    ]);
    let bytes = std::fs::read(&raw).unwrap();
    assert_eq!(bytes.len(), 2 * 12_800);
    let notes = dry_run(&["audio", "-", "--rate", "16000"], Some(bytes));
    assert_eq!(notes.len(), (12_800 - 640) / 160 + 1);
    for n in &notes {
        if n.time + 0.04 <= 0.3 {
            assert!(n.is_rest(), "{n:?}");
        } else if n.time >= 0.3 {
            let got = pitch_to_hz(n.pitch as f64);
            assert!((got / 300.0 - 1.0).abs() < 0.01, "{n:?}: {got} Hz");
        }
    }
}

#[test]
fn speech_gives_human_pitches_and_its_pauses_give_rests() {
    let d = dir("speech");
    let said = d.join("said.wav");
    let out = run(
        Command::new("espeak-ng").args([
            "-w",
            path_str(&said),
            "The fountain dances when you sing to it. Hello there, how are you?",
        ]),
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // the sentence, a pause of 0.6 s of silence, and the sentence again
    let mut r = hound::WavReader::open(&said).unwrap();
    let spec = r.spec();
    let speech: Vec<i16> = r.samples::<i16>().map(Result::unwrap).collect();
    let rate = spec.sample_rate as usize;
    let pause = (0.6 * rate as f64) as usize;
    let wav = d.join("speech.wav");
    let mut w = hound::WavWriter::create(&wav, spec).unwrap();
    for &s in speech.iter().chain(&vec![0; pause]).chain(&speech) {
        w.write_sample(s).unwrap();
    }
    w.finalize().unwrap();

    let notes = dry_run(&["audio", path_str(&wav)], None);
    let speech_s = speech.len() as f64 / rate as f64;
    let (pause_start, pause_end) = (speech_s, speech_s + 0.6);
    let mut voiced = 0;
    for n in &notes {
        let inside_pause = n.time >= pause_start && n.time + 0.04 <= pause_end;
        if inside_pause {
            assert!(n.is_rest(), "a window inside the pause is voiced: {n:?}");
        }
        if !n.is_rest() {
            voiced += 1;
            let hz = pitch_to_hz(n.pitch as f64);
            assert!((60.0..=500.0).contains(&hz), "{hz:.1} Hz at {} s", n.time);
        }
    }
    // espeak-ng's own pause at the full stop: a run of rests of at least 0.25 s between
    // voiced windows of the first sentence
    let first: Vec<&Note> = notes.iter().filter(|n| n.time + 0.04 <= speech_s).collect();
    let voiced_at: Vec<usize> = (0..first.len()).filter(|&i| !first[i].is_rest()).collect();
    let (v0, v1) = (voiced_at[0], *voiced_at.last().unwrap());
    let longest_inner_pause = first[v0..=v1]
        .split(|n| !n.is_rest())
        .map(|run| run.len())
        .max()
        .unwrap();
    assert!(
        longest_inner_pause >= 25,
        "the sentence's pause gave only {longest_inner_pause} rests in a row"
    );
    let rests = notes.len() - voiced;
    assert!(
        voiced * 5 > notes.len(),
        "only {voiced} of {} windows voiced",
        notes.len()
    );
    assert!(rests > 60, "{rests} rests: the pause alone has 56 windows");
}

/// A variable-length quantity, as MIDI files write delta times.
fn vlq(mut v: u32) -> Vec<u8> {
    let mut out = vec![(v & 0x7f) as u8];
    v >>= 7;
    while v > 0 {
        out.insert(0, (v & 0x7f) as u8 | 0x80);
        v >>= 7;
    }
    out
}

/// An MTrk chunk from `(absolute tick, event bytes)`.
fn track(events: &[(u32, Vec<u8>)]) -> Vec<u8> {
    let mut body = Vec::new();
    let mut last = 0;
    for (tick, ev) in events {
        body.extend(vlq(tick - last));
        body.extend(ev);
        last = *tick;
    }
    body.extend([0x00, 0xff, 0x2f, 0x00]); // end of track
    let mut chunk = b"MTrk".to_vec();
    chunk.extend((body.len() as u32).to_be_bytes());
    chunk.extend(body);
    chunk
}

fn on(key: u8, vel: u8) -> Vec<u8> {
    vec![0x90, key, vel]
}

fn off(key: u8) -> Vec<u8> {
    vec![0x80, key, 0x40]
}

fn tempo(us: u32) -> Vec<u8> {
    let b = us.to_be_bytes();
    vec![0xff, 0x51, 0x03, b[1], b[2], b[3]]
}

/// Format 1, 480 ticks a beat. Track 0: 120 bpm, then 60 bpm from tick 960 (1.0 s).
/// Track 1, the tune: C4 (vel 100) for a beat; then E4 (64) and G4 (127) together, G4
/// released a beat later, E4 a beat after that (at 60 bpm: 2.0 s); a beat of silence;
/// D4 (80) for a beat, to 4.0 s. Track 2, the bass: C2 (vel 50) from 0 to 4.0 s.
fn test_midi() -> Vec<u8> {
    let mut f = b"MThd".to_vec();
    f.extend([0, 0, 0, 6, 0, 1, 0, 3, 0x01, 0xe0]);
    f.extend(track(&[(0, tempo(500_000)), (960, tempo(1_000_000))]));
    f.extend(track(&[
        (0, on(60, 100)),
        (480, off(60)),
        (480, on(64, 64)),
        (480, on(67, 127)),
        (960, off(67)),
        (1440, on(64, 0)), // note-on at velocity 0 is a note-off
        (1920, on(62, 80)),
        (2400, off(62)),
    ]));
    f.extend(track(&[(0, vec![0x91, 36, 50]), (2400, vec![0x81, 36, 0])]));
    f
}

fn summary(notes: &[Note]) -> Vec<(f64, f32, f32, f32)> {
    notes
        .iter()
        .map(|n| {
            let r = |x: f64| (x * 1e6).round() / 1e6;
            (
                r(n.time),
                n.pitch,
                (n.loudness * 127.0).round(),
                r(n.duration as f64) as f32,
            )
        })
        .collect()
}

#[test]
fn a_midi_file_plays_its_highest_line_on_the_tempo_map() {
    let d = dir("midi");
    let mid = d.join("tune.mid");
    std::fs::write(&mid, test_midi()).unwrap();
    let all = dry_run(&["midi", path_str(&mid)], None);
    assert_eq!(
        summary(&all),
        vec![
            (0.0, 60.0, 100.0, 0.5),
            (0.5, 67.0, 127.0, 0.5), // the chord: its top note
            (1.0, 64.0, 64.0, 1.0),  // G4 released, E4 still sounds; a beat is 1 s now
            (2.0, 36.0, 50.0, 1.0),  // only the bass is left
            (3.0, 62.0, 80.0, 1.0),
            (4.0, -1.0, 0.0, 0.0), // the end
        ]
    );
    let tune = dry_run(&["midi", path_str(&mid), "--track", "1"], None);
    assert_eq!(
        summary(&tune),
        vec![
            (0.0, 60.0, 100.0, 0.5),
            (0.5, 67.0, 127.0, 0.5),
            (1.0, 64.0, 64.0, 1.0),
            (2.0, -1.0, 0.0, 1.0), // without the bass: a rest
            (3.0, 62.0, 80.0, 1.0),
            (4.0, -1.0, 0.0, 0.0),
        ]
    );
    let bass = dry_run(&["midi", path_str(&mid), "--track", "2"], None);
    assert_eq!(
        summary(&bass),
        vec![(0.0, 36.0, 50.0, 4.0), (4.0, -1.0, 0.0, 0.0)]
    );
    let err = failure(&["midi", path_str(&mid), "--track", "3", "--dry-run"]);
    assert!(
        err.contains("no track 3") && err.contains("3 track"),
        "{err}"
    );
}

#[test]
fn a_score_file_plays_as_written() {
    let d = dir("score");
    let score = d.join("tune.toml");
    std::fs::write(
        &score,
        "[[notes]]\ntime = 0.0\npitch = 60\nduration = 0.5\n\n\
         [[notes]]\ntime = 0.5\npitch = 64.5\nloudness = 0.25\n\n\
         [[notes]]\ntime = 1.5\npitch = -1\n",
    )
    .unwrap();
    let notes = dry_run(&["score", path_str(&score)], None);
    assert_eq!(
        notes,
        vec![
            Note {
                time: 0.0,
                pitch: 60.0,
                loudness: 1.0,
                duration: 0.5
            },
            Note {
                time: 0.5,
                pitch: 64.5,
                loudness: 0.25,
                duration: 0.0
            },
            Note {
                time: 1.5,
                pitch: -1.0,
                loudness: 1.0,
                duration: 0.0
            },
        ]
    );
}

#[test]
fn publishing_with_a_bad_domain_is_refused_clearly() {
    // Publishing itself is tested end to end against the node in tests/peers; here the
    // transport's own error path: a ROS_DOMAIN_ID that is no domain stops it before any
    // participant starts.
    let d = dir("publish");
    let score = d.join("tune.toml");
    std::fs::write(&score, "[[notes]]\ntime = 0.0\npitch = 60\n").unwrap();
    let out = run(
        Command::new(env!("CARGO_BIN_EXE_fountain"))
            .env("ROS_DOMAIN_ID", "999")
            .args(["notes", "score", path_str(&score)]),
        None,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "published on domain 999: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("ROS_DOMAIN_ID") && err.contains("999"),
        "{err}"
    );
}

#[test]
fn broken_inputs_get_clear_errors_and_never_a_panic() {
    let d = dir("broken");
    let not_midi = d.join("not.mid");
    std::fs::write(&not_midi, "this is not a MIDI file\n").unwrap();
    let err = failure(&["midi", path_str(&not_midi), "--dry-run"]);
    assert!(
        err.contains("not.mid") && err.contains("not a valid standard MIDI file"),
        "{err}"
    );

    let mut cut = test_midi();
    cut.truncate(30);
    let short_mid = d.join("short.mid");
    std::fs::write(&short_mid, cut).unwrap();
    let err = failure(&["midi", path_str(&short_mid), "--dry-run"]);
    assert!(
        err.contains("short.mid") && err.contains("truncated"),
        "{err}"
    );

    let wav = d.join("whole.wav");
    sox(&[
        "-n",
        "-r",
        "16000",
        "-b",
        "16",
        "-c",
        "1",
        path_str(&wav),
        "synth",
        "0.5",
        "sine",
        "440",
    ]);
    let bytes = std::fs::read(&wav).unwrap();
    let cut = d.join("cut.wav");
    std::fs::write(&cut, &bytes[..bytes.len() / 2 + 1]).unwrap();
    let err = failure(&["audio", path_str(&cut), "--dry-run"]);
    assert!(
        err.contains("cut.wav") && err.contains("truncated: the header announces 8000 samples"),
        "{err}"
    );
    let header_only = d.join("header_only.wav");
    std::fs::write(&header_only, &bytes[..20]).unwrap();
    let err = failure(&["audio", path_str(&header_only), "--dry-run"]);
    assert!(
        err.contains("header_only.wav") && err.contains("inside its header"),
        "{err}"
    );
    let err = failure(&["audio", path_str(&not_midi), "--dry-run"]);
    assert!(err.contains("not a usable WAV file"), "{err}");

    let missing = d.join("missing.wav");
    let err = failure(&["audio", path_str(&missing), "--dry-run"]);
    assert!(
        err.contains("missing.wav") && err.contains("cannot read"),
        "{err}"
    );

    let bad = d.join("bad.toml");
    for (text, needle) in [
        ("[[notes]]\ntime = 0.0\npitch = 300\n", "notes[0].pitch"),
        (
            "[[notes]]\ntime = 0.0\npitch = 60\nloudness = nan\n",
            "notes[0].loudness",
        ),
        (
            "[[notes]]\ntime = 1.0\npitch = 60\n[[notes]]\ntime = 0.5\npitch = 62\n",
            "notes[1].time",
        ),
        (
            "[[notes]]\ntime = 0.0\npitch = 60\nvelocity = 3\n",
            "velocity",
        ),
        ("[[notes]\ntime = 0.0\n", "malformed"),
    ] {
        std::fs::write(&bad, text).unwrap();
        let err = failure(&["score", path_str(&bad), "--dry-run"]);
        assert!(
            err.contains("bad.toml") && err.contains(needle),
            "{text:?}: {err}"
        );
    }

    let err = failure(&["audio", path_str(&wav), "--window", "0.005", "--dry-run"]);
    assert!(err.contains("window"), "{err}");
}
