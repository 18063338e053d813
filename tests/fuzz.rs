//! The fuzz harness (issue 17): real recordings, scenes, node files, scores, WAV and MIDI
//! files, mutated (truncations, byte flips, length fields set to extremes, spliced
//! blocks), fed to the readers the commands use. Every mutant must give a value or an
//! error: never a panic, an abort or a hang.
//!
//! The budget is `FOUNTAIN_FUZZ_CASES` cases per target (default 48, well under a minute
//! for the whole file on the 2-core machine); a long run is e.g.
//! `FOUNTAIN_FUZZ_CASES=20000 cargo nextest run --test fuzz`. proptest keeps any failing
//! case in `tests/fuzz.proptest-regressions` and replays it first.

use std::path::Path;
use std::sync::OnceLock;

use proptest::prelude::*;

use fountain::node::{MockClock, Node, NodeOptions};
use fountain::sim::World;
use fountain::transport::mcap::{Recorder, RecorderOptions, Recording, RecordingInfo, resimulate};

fn cases() -> u32 {
    std::env::var("FOUNTAIN_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(48)
}

/// Mutants stay small and fast: no scene may grow past a few thousand particles.
fn small_budget() {
    fountain::sim::budget::set_max_particles(20_000);
}

/// A real recording of `config/small.toml`: 4 frames in small uncompressed or zstd
/// chunks, made once.
fn recording(zstd: bool) -> &'static [u8] {
    static PLAIN: OnceLock<Vec<u8>> = OnceLock::new();
    static ZSTD: OnceLock<Vec<u8>> = OnceLock::new();
    let cell = if zstd { &ZSTD } else { &PLAIN };
    cell.get_or_init(|| {
        let text = std::fs::read_to_string("config/small.toml").unwrap();
        let scene = fountain::config::parse_scene(&text, Path::new("small"))
            .unwrap()
            .sim;
        let path =
            std::env::temp_dir().join(format!("fountain-fuzz-{}-{zstd}.mcap", std::process::id()));
        let info = RecordingInfo {
            scene_text: text,
            scene_path: "config/small.toml".into(),
            seed: scene.seed,
            simd_path: fountain::sim::simd::Path::detect().name().into(),
        };
        let options = RecorderOptions {
            chunk_size: 30_000,
            compression: if zstd {
                fountain::transport::mcap::ChunkCompression::Zstd
            } else {
                fountain::transport::mcap::ChunkCompression::None
            },
            ..Default::default()
        };
        let recorder = Recorder::create(&path, &info, options).unwrap();
        let mut node_options = NodeOptions::default();
        node_options.pacing.real_time = false;
        node_options.max_steps = Some(4);
        let mut node = Node::new(
            World::new(scene).unwrap(),
            MockClock::default(),
            node_options,
        );
        node.add_sink(Box::new(recorder));
        assert!(
            node.run(&std::sync::atomic::AtomicBool::new(false))
                .is_empty()
        );
        drop(node);
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        bytes
    })
}

#[derive(Clone, Debug)]
enum Mutation {
    /// Keep the first fraction of the bytes.
    Truncate(f64),
    /// XOR the byte at a fraction of the length.
    Flip(f64, u8),
    /// Write a 4- or 8-byte little-endian value at a fraction of the length (a length
    /// field, an id, a size).
    Field(f64, u64, bool),
    /// Copy a block from one place over another.
    Splice(f64, f64, f64),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let extreme = prop_oneof![
        Just(0u64),
        Just(1),
        Just(0xFF),
        Just(0xFFFF_FFFF),
        Just(0xFFFF_FFF0),
        Just(1 << 60),
        Just(u64::MAX),
        any::<u64>(),
    ];
    prop_oneof![
        (0.0..1.0f64).prop_map(Mutation::Truncate),
        (0.0..1.0f64, 1u8..=255).prop_map(|(a, b)| Mutation::Flip(a, b)),
        (0.0..1.0f64, extreme, any::<bool>()).prop_map(|(a, v, w)| Mutation::Field(a, v, w)),
        (0.0..1.0f64, 0.0..1.0f64, 0.0..0.05f64).prop_map(|(a, b, l)| Mutation::Splice(a, b, l)),
    ]
}

fn apply(bytes: &[u8], muts: &[Mutation]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for m in muts {
        let at =
            |f: f64, b: &Vec<u8>| ((f * b.len() as f64) as usize).min(b.len().saturating_sub(1));
        match *m {
            Mutation::Truncate(f) => b.truncate((f * b.len() as f64) as usize),
            Mutation::Flip(f, x) if !b.is_empty() => {
                let i = at(f, &b);
                b[i] ^= x;
            }
            Mutation::Field(f, v, wide) => {
                let w = if wide { 8 } else { 4 };
                if b.len() >= w {
                    let i = at(f, &b).min(b.len() - w);
                    b[i..i + w].copy_from_slice(&v.to_le_bytes()[..w]);
                }
            }
            Mutation::Splice(from, to, len) if !b.is_empty() => {
                let (i, j) = (at(from, &b), at(to, &b));
                let n = ((len * b.len() as f64) as usize)
                    .min(b.len() - i)
                    .min(b.len() - j);
                let block = b[i..i + n].to_vec();
                b[j..j + n].copy_from_slice(&block);
            }
            _ => {}
        }
    }
    b
}

fn muts() -> impl Strategy<Value = Vec<Mutation>> {
    proptest::collection::vec(mutation(), 1..4)
}

/// What the commands do with a recording: read it, decode its topics, re-simulate it.
fn read_recording(bytes: &[u8]) {
    let path = Path::new("(fuzzed recording)");
    let Ok(rec) = Recording::parse(bytes, path) else {
        return;
    };
    let _ = rec.require_fountain_topics(path);
    let _ = rec.decode_topic::<fountain::msgs::DensityDiagnostics>("/fountain/density", path);
    let _ = rec.decode_topic::<fountain::msgs::PointCloud2>("/fountain/points", path);
    let _ = resimulate(&rec);
}

fn scratch(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = std::env::temp_dir().join(format!("fountain-fuzz-{}-{name}", std::process::id()));
    std::fs::write(&p, bytes).unwrap();
    p
}

fn tone_wav(float: bool) -> Vec<u8> {
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 8000,
        bits_per_sample: if float { 32 } else { 16 },
        sample_format: if float {
            hound::SampleFormat::Float
        } else {
            hound::SampleFormat::Int
        },
    };
    let mut cur = std::io::Cursor::new(Vec::new());
    {
        let mut w = hound::WavWriter::new(&mut cur, spec).unwrap();
        for i in 0..4000 {
            let s = (i as f32 * 0.2).sin() * 0.5;
            for _ in 0..2 {
                if float {
                    w.write_sample(s).unwrap();
                } else {
                    w.write_sample((s * 30000.0) as i16).unwrap();
                }
            }
        }
        w.finalize().unwrap();
    }
    cur.into_inner()
}

fn midi() -> Vec<u8> {
    let body = [
        0x00, 0xff, 0x51, 0x03, 0x07, 0xa1, 0x20, 0x00, 0x90, 60, 100, 0x60, 0x80, 60, 0, 0x00,
        0x90, 64, 127, 0x30, 0x40, 0x00, 0x30, 0x80, 64, 0, 0x00, 0xff, 0x2f, 0x00,
    ];
    let mut f = b"MThd".to_vec();
    f.extend([0, 0, 0, 6, 0, 1, 0, 2, 0, 96]);
    for _ in 0..2 {
        f.extend(b"MTrk");
        f.extend((body.len() as u32).to_be_bytes());
        f.extend(body);
    }
    f
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn fuzz_uncompressed_recordings(m in muts()) {
        small_budget();
        read_recording(&apply(recording(false), &m));
    }

    #[test]
    fn fuzz_zstd_recordings(m in muts()) {
        small_budget();
        read_recording(&apply(recording(true), &m));
    }

    #[test]
    fn fuzz_scene_and_node_files(file in 0usize..64, m in muts()) {
        small_budget();
        let mut files: Vec<_> = std::fs::read_dir("config").unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        files.sort();
        let f = &files[file % files.len()];
        let text = String::from_utf8_lossy(&apply(&std::fs::read(f).unwrap(), &m)).into_owned();
        if let Ok(scene) = fountain::config::parse_scene(&text, f) {
            let _ = World::new(scene.sim);
        }
        let _ = fountain::config::parse_node_config(&text, f);
        let _ = fountain::music::score::parse_score(&text, f);
        let _ = fountain::config::parse_recorded_scene(&text);
    }

    #[test]
    fn fuzz_wav_files(float in any::<bool>(), m in muts()) {
        let p = scratch(&format!("w{float}.wav"), &apply(&tone_wav(float), &m));
        if let Ok((samples, rate)) = fountain::music::audio::read_wav(&p)
            && let Ok(mut t) = fountain::music::audio::PitchTracker::new(Default::default(), rate)
        {
            let mut notes = 0;
            t.push(&samples, &mut |_| { notes += 1; Ok::<(), ()>(()) }).unwrap();
        }
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn fuzz_midi_files(m in muts()) {
        let b = apply(&midi(), &m);
        let _ = fountain::music::midi::parse_midi(&b, None, Path::new("(fuzzed midi)"));
        let _ = fountain::music::midi::parse_midi(&b, Some(1), Path::new("(fuzzed midi)"));
    }
}
