//! Publish-to-receive latency and frames per second of a whole frame, iceoryx2 against
//! ROS 2, measured the same way in one run; prints a table and the ratios.
//!
//! ```text
//! cargo run --release --example transport_bench -- [--frames N] [--warmup W]
//!     [--domain D] [SCENE.toml ...]
//! ```
//! Defaults: 200 frames after 10 warm-up frames, `ROS_DOMAIN_ID` 200 + pid % 30 (its own,
//! away from a running node's), scenes `config/falling_cube.toml` (96,000 particles, 3 MB
//! a frame) and `config/small.toml` (about 3,000).
//!
//! Each scene is stepped once; then the same frame is published N times through the
//! node's own sinks, as `fountain run` publishes a step:
//! - iceoryx2: [`Iox2Sink`] on its own prefix `fountain_bench_<pid>`: the particles
//!   written straight into the loaned sample, sent, `density` sent, `frame_ready`
//!   notified. The reader (its own iceoryx2 node, on another thread) blocks on a WaitSet
//!   attached to `frame_ready`, takes the sample and reads every particle's z.
//! - ROS 2: [`Ros2Sink`] with `/fountain/points` at every step, every particle: the cloud
//!   built, serialised and sent over RustDDS (plus `/fountain/density` and `/clock`). The
//!   reader (another participant built by the node's own [`ros2::context`]: its domain,
//!   127.0.0.1 only, on another thread) blocks on the subscription, takes the
//!   deserialised cloud and reads every point's z.
//!
//! Latency is wall time (one monotonic clock: same process) from just before the sink's
//! `publish` to the reader having read the frame. One frame is in flight at a time (the
//! next goes out once the reader has read the last), so no queueing is counted; frames
//! per second is frames over that loop's total time, i.e. one over the round trip.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use fountain::config::NodeConfig;
use fountain::frame::{Frame, Particle};
use fountain::msgs::{PointCloud2, RosMessage};
use fountain::node::{PumpMode, Sink, Status};
use fountain::sim::World;
use fountain::transport::iox2::{FrameHeader, Iox2Sink, ServiceNames};
use fountain::transport::ros2::{self, Ros2Sink};
use iceoryx2::prelude::*;
use ros2_client::{
    MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
    qos::{History, Reliability, WhenFull},
};

type BoxError = Box<dyn std::error::Error>;

/// How long the publisher waits for the reader to get a frame before giving up.
const FRAME_TIMEOUT: Duration = Duration::from_secs(10);

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("transport_bench: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

struct Options {
    frames: usize,
    warmup: usize,
    domain: u16,
    scenes: Vec<String>,
}

fn options() -> Result<Options, BoxError> {
    let mut o = Options {
        frames: 200,
        warmup: 10,
        domain: 200 + (std::process::id() % 30) as u16,
        scenes: Vec::new(),
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--frames" => o.frames = value("--frames")?.parse()?,
            "--warmup" => o.warmup = value("--warmup")?.parse()?,
            "--domain" => o.domain = value("--domain")?.parse()?,
            s if s.starts_with("--") => return Err(format!("unknown flag {s}").into()),
            s => o.scenes.push(s.to_string()),
        }
    }
    if o.frames == 0 {
        return Err("--frames must be at least 1".into());
    }
    if o.domain > 232 {
        return Err(format!("--domain {} is not in 0..=232", o.domain).into());
    }
    if o.scenes.is_empty() {
        o.scenes = vec![
            "config/falling_cube.toml".into(),
            "config/small.toml".into(),
        ];
    }
    Ok(o)
}

/// What the reader thread reports: frames read so far, and when each was read.
struct Probe {
    epoch: Instant,
    received: AtomicU64,
    read_at_ns: Vec<AtomicU64>,
    ready: AtomicBool,
    stop: AtomicBool,
}

impl Probe {
    fn new(frames: usize) -> Arc<Self> {
        Arc::new(Self {
            epoch: Instant::now(),
            received: AtomicU64::new(0),
            read_at_ns: (0..frames).map(|_| AtomicU64::new(0)).collect(),
            ready: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        })
    }

    fn now_ns(&self) -> u64 {
        self.epoch.elapsed().as_nanos() as u64
    }

    /// The reader has read one more frame.
    fn read_one(&self) {
        let t = self.now_ns();
        let k = self.received.load(Ordering::Relaxed) as usize;
        if let Some(slot) = self.read_at_ns.get(k) {
            slot.store(t, Ordering::Relaxed);
        }
        self.received.store(k as u64 + 1, Ordering::Release);
    }
}

struct Figures {
    latencies_us: Vec<f64>,
    fps: f64,
}

impl Figures {
    fn percentile(&self, p: f64) -> f64 {
        let l = &self.latencies_us;
        l[((l.len() - 1) as f64 * p).round() as usize]
    }
}

/// Publishes `warmup + frames` frames one at a time, each once the reader has read the
/// previous one; the figures are over the last `frames`.
fn ping_pong(
    probe: &Probe,
    warmup: usize,
    frames: usize,
    mut publish: impl FnMut() -> Result<(), BoxError>,
) -> Result<Figures, BoxError> {
    let base = probe.received.load(Ordering::Acquire) as usize;
    let total = warmup + frames;
    if base + total > probe.read_at_ns.len() {
        return Err("probe too small".into());
    }
    let mut sent_at = vec![0u64; total];
    let mut start = Instant::now();
    for (k, sent) in sent_at.iter_mut().enumerate() {
        if k == warmup {
            start = Instant::now();
        }
        *sent = probe.now_ns();
        publish()?;
        let wait = Instant::now();
        while (probe.received.load(Ordering::Acquire) as usize) < base + k + 1 {
            if wait.elapsed() > FRAME_TIMEOUT {
                return Err(
                    format!("the reader did not get frame {k} within {FRAME_TIMEOUT:?}").into(),
                );
            }
            std::hint::spin_loop();
        }
    }
    let elapsed = start.elapsed();
    let mut latencies_us: Vec<f64> = (warmup..total)
        .map(|k| {
            let read = probe.read_at_ns[base + k].load(Ordering::Relaxed);
            read.saturating_sub(sent_at[k]) as f64 / 1e3
        })
        .collect();
    latencies_us.sort_by(f64::total_cmp);
    Ok(Figures {
        latencies_us,
        fps: frames as f64 / elapsed.as_secs_f64(),
    })
}

fn status() -> Status {
    Status {
        paused: false,
        steps_taken: 1,
        real_time_factor: 1.0,
        rejected_inputs: 0,
        rejected_by_reason: Default::default(),
        inputs: Default::default(),
        pump_mode: PumpMode::Music,
        points_rate_hz: 0.0,
        behind_warnings: 0,
        real_time: false,
        failed_sinks: Vec::new(),
        governor: None,
    }
}

fn max_z(z: impl Iterator<Item = f32>) -> f32 {
    z.fold(f32::NEG_INFINITY, f32::max)
}

fn bench_iox2(world: &World, frame: &Frame, o: &Options) -> Result<Figures, BoxError> {
    let mut config = NodeConfig::default();
    config.iox2.prefix = format!("fountain_bench_{}", std::process::id());
    config.ros2.enabled = false;
    let names = ServiceNames::new(&config.iox2.prefix);
    let mut sink = Iox2Sink::create(&config, world)?;
    let probe = Probe::new(o.warmup + o.frames);
    let reader = {
        let probe = probe.clone();
        std::thread::spawn(move || -> Result<f32, String> {
            let e = |x: &dyn std::fmt::Debug| format!("iceoryx2 reader: {x:?}");
            let node = NodeBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .map_err(|x| e(&x))?;
            let sub = node
                .service_builder(&ServiceName::new(&names.particles).map_err(|x| e(&x))?)
                .publish_subscribe::<[Particle]>()
                .user_header::<FrameHeader>()
                .open()
                .map_err(|x| e(&x))?
                .subscriber_builder()
                .create()
                .map_err(|x| e(&x))?;
            let listener = node
                .service_builder(&ServiceName::new(&names.frame_ready).map_err(|x| e(&x))?)
                .event()
                .open()
                .map_err(|x| e(&x))?
                .listener_builder()
                .create()
                .map_err(|x| e(&x))?;
            let ws = WaitSetBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .map_err(|x| e(&x))?;
            let _guard = ws.attach_notification(&listener).map_err(|x| e(&x))?;
            probe.ready.store(true, Ordering::Release);
            let mut height = f32::NEG_INFINITY;
            let mut failure = None;
            while !probe.stop.load(Ordering::Acquire) && failure.is_none() {
                ws.wait_and_process_once_with_timeout(
                    |_| {
                        let _ = listener.try_wait(|_| {});
                        loop {
                            match sub.receive() {
                                Ok(Some(s)) => {
                                    height = max_z(s.payload().iter().map(|p| p.z));
                                    probe.read_one();
                                }
                                Ok(None) => break,
                                Err(x) => {
                                    failure = Some(e(&x));
                                    break;
                                }
                            }
                        }
                        CallbackProgression::Continue
                    },
                    Duration::from_millis(100),
                )
                .map_err(|x| e(&x))?;
            }
            failure.map_or(Ok(height), Err)
        })
    };
    while !probe.ready.load(Ordering::Acquire) {
        if reader.is_finished() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let status = status();
    let mut frame = frame.clone();
    let figures = ping_pong(&probe, o.warmup, o.frames, || {
        frame.diagnostics.step += 1;
        sink.publish(&frame, &status)?;
        Ok(())
    });
    probe.stop.store(true, Ordering::Release);
    let height = reader
        .join()
        .map_err(|_| "the iceoryx2 reader panicked")??;
    let figures = figures?;
    check_height(height, world)?;
    sink.finish()?;
    Ok(figures)
}

fn bench_ros2(world: &World, frame: &Frame, o: &Options) -> Result<Figures, BoxError> {
    let mut config = NodeConfig::default();
    config.ros2.domain_id = Some(o.domain);
    config.points.rate_hz = 0.0;
    config.points.decimation = 1;
    config.iox2.enabled = false;
    let mut sink = Ros2Sink::create(&config, world)?;
    let topic = format!(
        "{}/{}/points",
        config.ros2.namespace.trim_end_matches('/'),
        config.ros2.name
    );
    // The discovery frames and the ones a late match may duplicate need slots too.
    let probe = Probe::new(o.warmup + o.frames + 1000);
    let reader = {
        let probe = probe.clone();
        let config = config.clone();
        std::thread::spawn(move || -> Result<f32, String> {
            let e = |x: &dyn std::fmt::Debug| format!("ROS 2 reader: {x:?}");
            // The node's own participant construction: its domain, 127.0.0.1 only.
            let (context, _, _) = ros2::context(&config).map_err(|x| e(&x))?;
            let mut node = context
                .new_node(
                    NodeName::new("/", "transport_bench_reader").map_err(|x| e(&x))?,
                    NodeOptions::new().enable_rosout(false),
                )
                .map_err(|x| e(&x))?;
            let qos = QosProfile::subscription_default()
                .reliability(Reliability::Reliable {
                    when_full: WhenFull::Fail,
                })
                .history(History::KeepLast { depth: 2 });
            let t = node
                .create_topic(
                    &Name::parse(&topic).map_err(|x| e(&x))?,
                    MessageTypeName::new(PointCloud2::PACKAGE, PointCloud2::NAME),
                    &qos,
                )
                .map_err(|x| e(&x))?;
            let sub = node
                .create_subscription::<PointCloud2>(&t, None)
                .map_err(|x| e(&x))?;
            probe.ready.store(true, Ordering::Release);
            let mut height = f32::NEG_INFINITY;
            while !probe.stop.load(Ordering::Acquire) {
                match sub.take() {
                    Ok(Some((cloud, _))) => {
                        let step = cloud.point_step as usize;
                        height = max_z(
                            cloud
                                .data
                                .chunks_exact(step)
                                .map(|p| f32::from_le_bytes([p[8], p[9], p[10], p[11]])),
                        );
                        probe.read_one();
                    }
                    // No wake-up to block on outside an async executor: a short sleep
                    // (tens of µs, against milliseconds a cloud takes).
                    Ok(None) => std::thread::sleep(Duration::from_micros(20)),
                    Err(x) => return Err(e(&x)),
                }
            }
            Ok(height)
        })
    };
    let status = status();
    // Discovery: publish until the reader has read one, then let stragglers arrive.
    let t = Instant::now();
    while probe.received.load(Ordering::Acquire) == 0 {
        if t.elapsed() > Duration::from_secs(30) || reader.is_finished() {
            probe.stop.store(true, Ordering::Release);
            let r = reader.join().map_err(|_| "the ROS 2 reader panicked")?;
            return Err(match r {
                Err(e) => e.into(),
                Ok(_) => "the ROS 2 reader never matched".into(),
            });
        }
        sink.publish(frame, &status)?;
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(500));
    let figures = ping_pong(&probe, o.warmup, o.frames, || {
        sink.publish(frame, &status)?;
        Ok(())
    });
    probe.stop.store(true, Ordering::Release);
    let height = reader.join().map_err(|_| "the ROS 2 reader panicked")??;
    let figures = figures?;
    check_height(height, world)?;
    sink.finish()?;
    Ok(figures)
}

/// The reader really read the frame: its highest z is the world's.
fn check_height(height: f32, world: &World) -> Result<(), BoxError> {
    let mut p = vec![Particle::default(); world.len()];
    fountain::frame::write_particles(world, &mut p);
    let want = max_z(p.iter().map(|p| p.z));
    if height.to_bits() != want.to_bits() {
        return Err(format!("the reader saw a jet height of {height} m, not {want} m").into());
    }
    Ok(())
}

fn run() -> Result<(), BoxError> {
    let o = options()?;
    println!(
        "{:<9} {:<16} {:>9} {:>9} {:>6} {:>11} {:>11} {:>11} {:>9}",
        "transport",
        "scene",
        "particles",
        "KiB/frame",
        "frames",
        "median µs",
        "p99 µs",
        "max µs",
        "frames/s"
    );
    let mut ratios = Vec::new();
    for scene in &o.scenes {
        let mut world = World::new(fountain::config::load_scene(scene)?.sim)?;
        world.step();
        let mut frame = Frame::default();
        frame.capture(&world);
        let name = std::path::Path::new(scene)
            .file_stem()
            .map_or(scene.clone(), |s| s.to_string_lossy().into_owned());
        let row = |t: &str, f: &Figures| {
            println!(
                "{:<9} {:<16} {:>9} {:>9} {:>6} {:>11.1} {:>11.1} {:>11.1} {:>9.0}",
                t,
                name,
                world.len(),
                world.len() * 32 / 1024,
                o.frames,
                f.percentile(0.5),
                f.percentile(0.99),
                f.percentile(1.0),
                f.fps
            );
        };
        let iox2 = bench_iox2(&world, &frame, &o)?;
        row("iceoryx2", &iox2);
        let dds = bench_ros2(&world, &frame, &o)?;
        row("ROS 2", &dds);
        ratios.push((name.clone(), iox2, dds));
    }
    println!();
    println!(
        "ratio ROS 2 / iceoryx2 (latency: how many times slower; frames/s: how many times fewer)"
    );
    for (name, iox2, dds) in &ratios {
        println!(
            "  {name}: median latency {:.0}x, p99 latency {:.0}x, frames/s {:.0}x",
            dds.percentile(0.5) / iox2.percentile(0.5),
            dds.percentile(0.99) / iox2.percentile(0.99),
            iox2.fps / dds.fps
        );
    }
    Ok(())
}
