//! What recording a frame costs the node loop, per chunk codec: zstd, lz4, none.
//!
//! ```text
//! cargo run --release --example record_bench -- [--frames N] [--rounds R] [SCENE.toml]
//! ```
//! Defaults: 8 frames, 5 rounds, `config/falling_cube.toml` (96,000 particles, a 3 MB
//! cloud a frame).
//!
//! The scene is stepped N times through the node (mock clock), keeping each frame and
//! status; then, R rounds, each codec in turn records those N frames with every output
//! (`/fountain/points` every frame, as `--points-rate 0`) to a fresh file in the
//! temporary directory, through the recorder `fountain run --record` uses, on the same
//! thread, as the node does. Time per frame is `Recorder::record` plus the final
//! `finish_file`, over N; the table prints the median round, the input rate, the file
//! size against the uncompressed messages, and each codec's time over uncompressed.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use fountain::frame::Frame;
use fountain::node::{MockClock, Node, NodeOptions, Sink, SinkError, Status};
use fountain::sim::World;
use fountain::transport::mcap::{ChunkCompression, Recorder, RecorderOptions, RecordingInfo};

type BoxError = Box<dyn std::error::Error>;

/// Keeps a copy of every frame and status the node publishes.
struct Keep(Arc<Mutex<Vec<(Frame, Status)>>>);

impl Sink for Keep {
    fn name(&self) -> &'static str {
        "keep"
    }
    fn publish(&mut self, frame: &Frame, status: &Status) -> Result<(), SinkError> {
        self.0.lock().unwrap().push((frame.clone(), status.clone()));
        Ok(())
    }
}

struct Options {
    frames: u64,
    rounds: usize,
    scene: String,
}

fn options() -> Result<Options, BoxError> {
    let mut o = Options {
        frames: 8,
        rounds: 5,
        scene: "config/falling_cube.toml".into(),
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| {
            args.next()
                .ok_or_else(|| format!("{name} needs a value"))
                .and_then(|v| v.parse::<u64>().map_err(|e| format!("{name} {v}: {e}")))
                .and_then(|v| {
                    (v > 0)
                        .then_some(v)
                        .ok_or_else(|| format!("{name} must be at least 1"))
                })
        };
        match a.as_str() {
            "--frames" => o.frames = value("--frames")?,
            "--rounds" => o.rounds = value("--rounds")? as usize,
            s if s.starts_with("--") => return Err(format!("unknown option {s}").into()),
            s => o.scene = s.into(),
        }
    }
    Ok(o)
}

/// One recording of `frames`: seconds per frame, uncompressed bytes, file bytes.
fn record(
    frames: &[(Frame, Status)],
    info: &RecordingInfo,
    compression: ChunkCompression,
) -> Result<(f64, u64, u64), BoxError> {
    let path = std::env::temp_dir().join(format!(
        "fountain_record_bench_{}_{compression:?}.mcap",
        std::process::id()
    ));
    let options = RecorderOptions {
        compression,
        ..Default::default()
    };
    let mut rec = Recorder::create(&path, info, options)?;
    let t = Instant::now();
    for (frame, status) in frames {
        rec.record(frame, status)?;
    }
    rec.finish_file()?;
    let per_frame = t.elapsed().as_secs_f64() / frames.len() as f64;
    let bytes_in = rec.bytes_written();
    let bytes_out = std::fs::metadata(&path)?.len();
    std::fs::remove_file(&path)?;
    Ok((per_frame, bytes_in, bytes_out))
}

fn main() -> Result<(), BoxError> {
    let o = options()?;
    let scene = fountain::config::load_scene(&o.scene)?.sim;
    let info = RecordingInfo {
        scene_text: std::fs::read_to_string(&o.scene)?,
        scene_path: o.scene.clone(),
        seed: scene.seed,
        simd_path: fountain::sim::simd::Path::detect().name().into(),
    };
    let kept = Arc::new(Mutex::new(Vec::new()));
    let mut node = Node::new(
        World::new(scene)?,
        MockClock::default(),
        NodeOptions {
            max_steps: Some(o.frames),
            points_rate_hz: 0.0,
            ..Default::default()
        },
    );
    node.add_sink(Box::new(Keep(kept.clone())));
    eprintln!("stepping {} frames of {} ...", o.frames, o.scene);
    node.run(&std::sync::atomic::AtomicBool::new(false));
    let frames = std::mem::take(&mut *kept.lock().unwrap());
    let world = node.world();

    let codecs = [
        ChunkCompression::Zstd,
        ChunkCompression::Lz4,
        ChunkCompression::None,
    ];
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); codecs.len()];
    let mut sizes = vec![(0, 0); codecs.len()];
    for round in 0..o.rounds {
        eprintln!("round {}/{}", round + 1, o.rounds);
        for (i, &c) in codecs.iter().enumerate() {
            let (t, bytes_in, bytes_out) = record(&frames, &info, c)?;
            times[i].push(t);
            sizes[i] = (bytes_in, bytes_out);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let medians: Vec<f64> = times.iter_mut().map(median).collect();
    let none = medians[codecs.len() - 1];
    println!(
        "{} particles, {} frames, median of {} rounds",
        world.len(),
        o.frames,
        o.rounds
    );
    println!(
        "{:<6} {:>10} {:>10} {:>10} {:>8} {:>9}",
        "codec", "ms/frame", "MB/s in", "file MB", "ratio", "vs none"
    );
    for (i, c) in codecs.iter().enumerate() {
        let (bytes_in, bytes_out) = sizes[i];
        let mb_in = bytes_in as f64 / 1e6 / o.frames as f64;
        println!(
            "{:<6} {:>10.1} {:>10.0} {:>10.1} {:>8.2} {:>8.1}×",
            format!("{c:?}").to_lowercase(),
            medians[i] * 1e3,
            mb_in / medians[i],
            bytes_out as f64 / 1e6,
            bytes_in as f64 / bytes_out as f64,
            medians[i] / none
        );
    }
    Ok(())
}
