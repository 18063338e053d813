//! Timing helpers shared by `fountain bench` commands.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::config::node::PacingConfig;
use crate::frame::Frame;
use crate::node::{Inbox, Input, Node, NodeOptions, Sink, SinkError, Status, SystemClock};
use crate::physics::Observables;
use crate::sim::params::EffectRate;
use crate::sim::{SceneParams, StageTimes, World};

/// What a timed run measured.
#[derive(Clone, Debug, Default)]
pub struct StepTiming {
    /// Timed steps.
    pub steps: u64,
    /// Wall time of the timed steps.
    pub wall: Duration,
    /// Stage times summed over the timed steps.
    pub stages: StageTimes,
    /// Mean neighbours per particle over the timed steps.
    pub mean_neighbours: f64,
}

impl StepTiming {
    /// Steps per wall second.
    pub fn steps_per_second(&self) -> f64 {
        self.steps as f64 / self.wall.as_secs_f64().max(1e-12)
    }
}

/// Runs `warmup` untimed steps, then times `steps` more.
pub fn time_steps(world: &mut World, warmup: u64, steps: u64) -> StepTiming {
    for _ in 0..warmup {
        world.step();
    }
    let mut t = StepTiming {
        steps,
        ..Default::default()
    };
    let mut pairs = 0u64;
    let start = Instant::now();
    for _ in 0..steps {
        let d = world.step();
        t.stages += &d.stages;
        pairs += d.neighbour_pairs;
    }
    t.wall = start.elapsed();
    t.mean_neighbours = pairs as f64 / (steps.max(1) as f64 * world.len().max(1) as f64);
    t
}

/// What `fountain bench realtime` measured for one scene: the node's own loop, as fast
/// as possible, with its sinks (ROS 2, iceoryx2) publishing.
#[derive(Clone, Debug, Default)]
pub struct RealtimeRun {
    /// The scene's name.
    pub scene: String,
    /// Particles in the scene.
    pub particles: usize,
    /// Steps taken.
    pub steps: u64,
    /// Simulated seconds.
    pub sim_seconds: f64,
    /// Wall time of the loop (stepping, publishing, polling inputs).
    pub wall: Duration,
    /// The solver's stage times, summed over the steps.
    pub stages: StageTimes,
    /// Wall time each sink took (publishing and polling), by name, summed.
    pub sinks: Vec<(&'static str, Duration)>,
    /// Frames and bytes a reader of the web view received (`--web-client`).
    pub web: Option<(u64, u64)>,
    /// Resident memory of the process before the scene was built, once the world was
    /// built (before its first step) and after the run, bytes.
    pub rss: [u64; 3],
    /// Bytes the solver's own buffers held after the run ([`World::buffer_bytes`]).
    pub buffers: usize,
    /// The mean share of particles awake over the published frames (1 where the scene
    /// lets no water sleep).
    pub awake: f64,
}

impl RealtimeRun {
    /// Simulated seconds per wall second over the whole run.
    pub fn real_time_factor(&self) -> f64 {
        self.sim_seconds / self.wall.as_secs_f64().max(1e-12)
    }

    /// Frames (steps) per wall second.
    pub fn frames_per_second(&self) -> f64 {
        self.steps as f64 / self.wall.as_secs_f64().max(1e-12)
    }

    /// The Markdown header of [`RealtimeRun::row`].
    pub const HEADER: &'static str = "| scene | particles | steps | real-time factor | frames/s | particles awake (mean) | share of the loop: solver stages (solve / neighbours / vorticity+XSPH / other) | share of the loop: sinks (ms per frame) | memory per particle: the world built / after the run (the sinks', the solver's buffers), of which the solver's buffers |\n|---|---|---|---|---|---|---|---|---|";

    /// One Markdown row.
    pub fn row(&self) -> String {
        let wall = self.wall.as_secs_f64().max(1e-12);
        let share = |d: Duration| 100.0 * d.as_secs_f64() / wall;
        let s = &self.stages;
        let other = s
            .total()
            .saturating_sub(s.solve + s.neighbours + s.vorticity + s.viscosity);
        let sinks = if self.sinks.is_empty() {
            "none".to_string()
        } else {
            self.sinks
                .iter()
                .map(|(name, d)| {
                    format!(
                        "{name} {:.1} % ({:.2} ms)",
                        share(*d),
                        d.as_secs_f64() * 1e3 / self.steps.max(1) as f64
                    )
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let per = |b: u64| b.saturating_sub(self.rss[0]) as f64 / self.particles.max(1) as f64;
        let sinks = match self.web {
            Some((frames, bytes)) => format!(
                "{sinks}; a web client received {:.1} frames/s ({:.1} MB/s)",
                frames as f64 / wall,
                bytes as f64 / wall / 1e6
            ),
            None => sinks,
        };
        format!(
            "| {} | {} | {} | {:.2} | {:.1} | {:.1} % | {:.0} % ({:.0} / {:.0} / {:.0} / {:.0}) | {} | {:.0} B / {:.0} B, {:.0} B |",
            self.scene,
            self.particles,
            self.steps,
            self.real_time_factor(),
            self.frames_per_second(),
            100.0 * self.awake,
            share(s.total()),
            share(s.solve),
            share(s.neighbours),
            share(s.vorticity + s.viscosity),
            share(other),
            sinks,
            per(self.rss[1]),
            per(self.rss[2]),
            self.buffers as f64 / self.particles.max(1) as f64,
        )
    }
}

/// The header of [`savings_row`]'s table.
pub const SAVINGS_HEADER: &str = "| scene | savings on | jet height: with / full solve | filled volume | mean compression error | dam-break front |\n|---|---|---|---|---|---|";

/// One row of `bench realtime`'s accuracy table: `with` the scene's savings against
/// `full`, its [`SceneParams::full_solve`](crate::sim::SceneParams::full_solve).
pub fn savings_row(scene: &SceneParams, with: &Observables, full: &Observables) -> String {
    let mut savings = Vec::new();
    if scene.time.effects == EffectRate::Step {
        savings.push("effects once a step".to_string());
    }
    if let Some(e) = scene.solver.target_error {
        savings.push(format!("target_error {e} %"));
    }
    if scene.solver.over_relaxation > 1.0 {
        savings.push(format!("over_relaxation {}", scene.solver.over_relaxation));
    }
    if scene.sleep.enabled {
        savings.push("sleeping water".to_string());
    }
    let savings = if savings.is_empty() {
        "none (the full solve)".to_string()
    } else {
        savings.join(", ")
    };
    let rel = |a: f64, b: f64| 100.0 * (a / b - 1.0);
    let pair = |a: Option<f64>, b: Option<f64>, unit: &str| match (a, b) {
        (Some(a), Some(b)) => format!("{a:.3} / {b:.3} {unit} ({:+.2} %)", rel(a, b)),
        _ => "–".to_string(),
    };
    format!(
        "| {} | {savings} | {} | {:.3} / {:.3} m³ ({:+.3} %) | {:.4} / {:.4} % ({:+.4} pp) | {} |",
        scene.name,
        pair(with.jet, full.jet, "m"),
        with.volume,
        full.volume,
        rel(with.volume, full.volume),
        with.mean_error,
        full.mean_error,
        with.mean_error - full.mean_error,
        pair(with.front, full.front, "m"),
    )
}

/// Resident memory of this process, bytes (Linux `/proc/self/status`; 0 elsewhere).
pub fn resident_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// A sink that times another one (its `publish`, `poll` and `finish`): the bench's
/// share of each sink, `simulate`'s write cost of a recording.
pub struct TimedSink {
    inner: Box<dyn Sink>,
    spent: Arc<Mutex<Duration>>,
}

impl TimedSink {
    /// Wraps `inner`; its time adds up in the returned handle.
    pub fn new(inner: Box<dyn Sink>) -> (Self, Arc<Mutex<Duration>>) {
        let spent = Arc::new(Mutex::new(Duration::ZERO));
        (
            Self {
                inner,
                spent: spent.clone(),
            },
            spent,
        )
    }

    fn timed<T>(&mut self, f: impl FnOnce(&mut dyn Sink) -> T) -> T {
        let start = Instant::now();
        let r = f(self.inner.as_mut());
        *self.spent.lock().expect("bench timer") += start.elapsed();
        r
    }
}

impl Sink for TimedSink {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn publish(&mut self, frame: &Frame, status: &Status) -> Result<(), SinkError> {
        self.timed(|s| s.publish(frame, status))
    }
    fn poll(&mut self, inbox: &mut Inbox, status: &Status) {
        self.timed(|s| s.poll(inbox, status))
    }
    fn applied(&mut self, input: &Input) {
        self.inner.applied(input)
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        self.timed(|s| s.finish())
    }
    fn failure(&self) -> Option<String> {
        self.inner.failure()
    }
}

/// Sums the stage times of every frame the node publishes.
struct StageSum(Arc<Mutex<(StageTimes, Awake)>>);

/// The share of particles awake, summed over frames.
#[derive(Clone, Copy, Debug, Default)]
struct Awake {
    sum: f64,
    frames: u64,
}

impl Sink for StageSum {
    fn name(&self) -> &'static str {
        "stages"
    }
    fn publish(&mut self, frame: &Frame, _: &Status) -> Result<(), SinkError> {
        let d = &frame.diagnostics;
        let mut sums = self.0.lock().expect("bench stages");
        sums.0 += &d.stages;
        sums.1.sum += 1.0 - d.asleep as f64 / d.particles.max(1) as f64;
        sums.1.frames += 1;
        Ok(())
    }
}

/// Runs `world` (with the scene's `music`) in the node's own loop ([`Node`]) as fast as possible for `seconds` of
/// simulated time, publishing to `sinks`, and measures it. `rss` is the resident memory
/// before the world was built and once it was.
pub fn realtime(
    world: World,
    music: crate::music::MusicParams,
    sinks: Vec<Box<dyn Sink>>,
    seconds: f64,
    rss: [u64; 2],
) -> Result<RealtimeRun, Vec<SinkError>> {
    let steps = (seconds / world.params().time.dt as f64).ceil().max(1.0) as u64;
    let mut run = RealtimeRun {
        scene: world.params().name.clone(),
        particles: world.len(),
        ..Default::default()
    };
    let options = NodeOptions {
        pacing: PacingConfig {
            real_time: false,
            ..Default::default()
        },
        max_steps: Some(steps),
        music,
        ..Default::default()
    };
    let mut node = Node::new(world, SystemClock::default(), options);
    let mut timers = Vec::new();
    for sink in sinks {
        let name = sink.name();
        let (timed, spent) = TimedSink::new(sink);
        node.add_sink(Box::new(timed));
        timers.push((name, spent));
    }
    let stages = Arc::new(Mutex::new((StageTimes::default(), Awake::default())));
    node.add_sink(Box::new(StageSum(stages.clone())));
    let start = Instant::now();
    let errors = node.run(&AtomicBool::new(false));
    run.wall = start.elapsed();
    if !errors.is_empty() {
        return Err(errors);
    }
    run.steps = node.status().steps_taken;
    run.sim_seconds = node.world().time();
    let (times, awake) = *stages.lock().expect("bench stages");
    run.stages = times;
    run.awake = awake.sum / awake.frames.max(1) as f64;
    run.sinks = timers
        .into_iter()
        .map(|(name, spent)| (name, *spent.lock().expect("bench timer")))
        .collect();
    run.rss = [rss[0], rss[1], resident_bytes()];
    run.buffers = node.world().buffer_bytes();
    Ok(run)
}

/// A reader of the web view's WebSocket, as a page that draws nothing: it counts the
/// frames the server delivers and acknowledges every message, as the page does
/// (`fountain bench realtime --web-client`).
pub struct WebClient {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<std::io::Result<(u64, u64)>>>,
}

impl WebClient {
    /// Connects to the web view at `addr` from its own page's origin and starts reading.
    pub fn connect(addr: std::net::SocketAddr) -> std::io::Result<Self> {
        use std::io::{Read, Write};
        let mut s = std::net::TcpStream::connect(addr)?;
        s.set_read_timeout(Some(Duration::from_millis(200)))?;
        let host = format!("127.0.0.1:{}", addr.port());
        write!(
            s,
            "GET /ws HTTP/1.1\r\nHost: {host}\r\nOrigin: http://{host}\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
             Sec-WebSocket-Version: 13\r\n\r\n"
        )?;
        let mut head = Vec::new();
        let mut byte = [0u8; 1];
        let deadline = Instant::now() + Duration::from_secs(5);
        while !head.ends_with(b"\r\n\r\n") {
            match s.read(&mut byte) {
                Ok(1) => head.push(byte[0]),
                Ok(_) => return Err(std::io::Error::other("the web view closed the handshake")),
                Err(e) if Instant::now() < deadline && is_timeout(&e) => {}
                Err(e) => return Err(e),
            }
            if head.len() > 8192 {
                return Err(std::io::Error::other("the web view's answer is too long"));
            }
        }
        if !head.starts_with(b"HTTP/1.1 101") {
            let line = String::from_utf8_lossy(&head)
                .lines()
                .next()
                .unwrap_or("")
                .to_string();
            return Err(std::io::Error::other(format!(
                "the web view refused: {line}"
            )));
        }
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut ws = tungstenite::WebSocket::from_raw_socket(
                s,
                tungstenite::protocol::Role::Client,
                None,
            );
            let (mut frames, mut bytes, mut received) = (0u64, 0u64, 0u64);
            while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                let message = ws.read();
                if let Ok(tungstenite::Message::Binary(_) | tungstenite::Message::Text(_)) =
                    &message
                {
                    // Acknowledged as the page does (transport::web::WINDOW). A socket
                    // that closed meanwhile is the next read's to report.
                    received += 1;
                    let ack = format!("{{\"op\":\"ack\",\"received\":{received}}}");
                    let _ = ws.send(tungstenite::Message::text(ack));
                }
                match message {
                    Ok(tungstenite::Message::Binary(b)) => {
                        frames += 1;
                        bytes += b.len() as u64;
                    }
                    Ok(tungstenite::Message::Close(_)) => break,
                    Ok(_) => {}
                    Err(tungstenite::Error::Io(e)) if is_timeout(&e) => {}
                    // The node stopped and its server said goodbye.
                    Err(
                        tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed,
                    ) => {
                        break;
                    }
                    Err(e) => return Err(std::io::Error::other(e)),
                }
            }
            Ok((frames, bytes))
        });
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    /// Stops reading; returns the frames and bytes received.
    pub fn finish(mut self) -> std::io::Result<(u64, u64)> {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread
            .take()
            .expect("joined once")
            .join()
            .map_err(|_| std::io::Error::other("the web client's thread panicked"))?
    }
}

fn is_timeout(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    )
}
