//! `--web`: the fountain in a browser. One page (embedded in the binary, no CDN) and one
//! WebSocket, served by a small server on its own threads, never in the step's path.
//!
//! The node's [`WebSink`] encodes the latest frame (positions, speed and density, 16
//! bytes a particle, see [`encode_frame`]) into a "latest value" slot at `web.rate_hz`
//! (simulated Hz) while a page is attached, and nothing while none is; each client's
//! thread sends whatever is newest when its socket can take it, so a slow or dead
//! browser drops frames, never steps. A socket that takes bytes is not yet a page that
//! takes frames: the kernel's buffers on both ends hold megabytes, seconds of frames
//! behind a busy page. So the page acknowledges each message it has handled
//! (`{"op": "ack", "received": N}`, its count of messages since the hello, which is
//! the first), and to a page that does the server sends no more than [`WINDOW`]
//! messages ahead of its last acknowledgement (a refusal's notice aside): what it shows
//! is never more than that behind.
//! A client that never acknowledges is sent to as fast as its socket takes bytes.
//! The page's controls come back as JSON text
//! messages ([`Command`]) that pass the same validation as the ROS 2 inputs
//! ([`crate::node::inputs`]) and go to the node through a bounded queue; anything
//! refused (garbage, too large, out of range, too many) is a [`Rejection`], counted in
//! `rejected_inputs` like any other.
//!
//! Safe by default: the server binds loopback unless told otherwise
//! ([`WebConfig::allow_remote`]), answers only requests whose `Host` is this host (no DNS
//! rebinding), takes a WebSocket only from a page of its own origin (the `Origin` header),
//! serves at most [`WebConfig::max_clients`] sockets and a few more connections, and
//! bounds every message and header it reads.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tungstenite::protocol::{Role, WebSocketConfig};
use tungstenite::{Bytes, Message, Utf8Bytes, WebSocket};

use crate::config::node::WebConfig;
use crate::frame::Frame;
use crate::msgs::DensityDiagnostics;
use crate::node::inputs::{self, Input, Rejection};
use crate::node::{Inbox, PumpMode, Sink, SinkError, Status};
use crate::sim::StepDiagnostics;
use crate::sim::World;
use crate::sim::params::SceneParams;

/// The page: HTML, CSS and JavaScript in one file.
pub const PAGE: &str = include_str!("web/page.html");

/// Largest message the page may send, bytes (a command is well under 200).
pub const MAX_MESSAGE_BYTES: usize = 1024;
/// Largest request head the server reads, bytes.
pub const MAX_HEAD_BYTES: usize = 8 * 1024;
/// Inputs queued for the node, from every page together; more are refused.
pub const QUEUE: usize = 256;
/// Messages one page may send per second (a live microphone sends 100 notes a second).
pub const MAX_MESSAGES_PER_SECOND: u32 = 400;
/// Refusals a page is told of per second (the rest are only counted).
const NOTICES_PER_SECOND: u32 = 20;
/// Connections besides the WebSockets (page loads), at most.
const EXTRA_CONNECTIONS: usize = 8;
/// A client that cannot take a byte for this long is dropped.
const STALL: Duration = Duration::from_secs(10);
/// Messages (diagnostics, frames, notices) the server sends a page that acknowledges
/// ahead of its last acknowledgement. Four frames and their diagnostics: a tenth of a
/// second at 30 frames/s, and room to keep the page busy while its acks travel.
pub const WINDOW: u64 = 8;
/// Bytes of a frame message before the particles.
pub const FRAME_HEADER: usize = 24;
/// Bytes per particle in a frame message.
pub const PARTICLE_BYTES: usize = 16;
/// The first four bytes of a frame message.
pub const FRAME_MAGIC: &[u8; 4] = b"FTNF";
/// Where each refused page input is counted from.
pub const SOURCE: &str = "web";

/// Why the web view could not start.
#[derive(Debug, thiserror::Error)]
pub enum WebError {
    /// `web.address` is not `IP:PORT`.
    #[error("web address {0:?} is not IP:PORT (e.g. 127.0.0.1:8080)")]
    Address(String),
    /// A non-loopback address without `allow_remote`.
    #[error(
        "web address {0} is not a loopback address: anyone who can reach it could drive the \
         fountain; pass --web-allow-remote (web.allow_remote = true) to serve it anyway"
    )]
    Remote(SocketAddr),
    /// The socket could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// What the OS said.
        source: std::io::Error,
    },
}

/// A command from the page (a JSON text message, `{"op": "pause"}`, ...). The services
/// are empty struct variants so that an unknown key is refused for them too.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(tag = "op", rename_all = "lowercase", deny_unknown_fields)]
pub enum Command {
    /// The pause service.
    Pause {},
    /// The resume service.
    Resume {},
    /// The step service.
    Step {},
    /// The reset service.
    Reset {},
    /// A PumpCommand (`mode` 0 = music, 1 = manual).
    Pump {
        /// `MODE_MUSIC` (0) or `MODE_MANUAL` (1).
        mode: u32,
        /// m/s.
        #[serde(default)]
        speed: f32,
        /// m/s.
        #[serde(default)]
        jitter: f32,
    },
    /// The `solver_iterations` parameter.
    Iterations {
        /// Iterations per substep.
        value: i64,
    },
    /// A Note (pitch < 0 is a rest).
    Note {
        /// MIDI note number.
        pitch: f32,
        /// 0..1.
        loudness: f32,
        /// s (0 = until the next note).
        #[serde(default)]
        duration: f32,
    },
    /// Flow control, not an input: the page has handled `received` messages since the
    /// hello (the hello included). The server's client thread takes it ([`WINDOW`]).
    Ack {
        /// Messages handled.
        received: u64,
    },
}

/// Validates one message from the page, as the ROS 2 adapter validates its inputs.
pub fn parse_command(text: &str) -> Result<Input, Rejection> {
    read_command(text).and_then(input_of)
}

/// One message from the page as a command, bounded in size; not yet validated.
fn read_command(text: &str) -> Result<Command, Rejection> {
    if text.len() > MAX_MESSAGE_BYTES {
        return Err(Rejection::new(
            SOURCE,
            format!("oversized: a message is at most {MAX_MESSAGE_BYTES} bytes"),
        ));
    }
    serde_json::from_str(text).map_err(|e| Rejection::new(SOURCE, format!("malformed: {e}")))
}

/// The node's input a command stands for, validated as the ROS 2 inputs are.
fn input_of(cmd: Command) -> Result<Input, Rejection> {
    match cmd {
        Command::Pause {} => Ok(Input::Pause),
        Command::Resume {} => Ok(Input::Resume),
        Command::Step {} => Ok(Input::Step),
        Command::Reset {} => Ok(Input::Reset),
        Command::Pump {
            mode,
            speed,
            jitter,
        } => inputs::validate_pump("web/pump", mode, speed, jitter),
        Command::Iterations { value } => inputs::validate_iterations("web/iterations", value),
        Command::Note {
            pitch,
            loudness,
            duration,
        } => inputs::validate_note("web/note", pitch, loudness, duration),
        Command::Ack { .. } => Err(Rejection::new(
            SOURCE,
            "an ack is the page's flow control, not an input for the node",
        )),
    }
}

/// What the page learns first: the scene's geometry and settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Hello {
    /// `"live"` (a running node: controls work) or `"replay"` (controls off).
    pub mode: &'static str,
    /// The scene's name.
    pub scene: String,
    /// Drawn particle radius, m.
    pub radius: f32,
    /// Basin corners, m.
    pub basin_min: [f32; 3],
    /// Basin corners, m.
    pub basin_max: [f32; 3],
    /// Faucet: centre `[x, y]`, diameter and height, m (none when the pump is off).
    pub faucet: Option<([f32; 2], f32, f32)>,
    /// ρ0, kg/m³.
    pub rest_density: f32,
    /// The scene's solver iterations.
    pub iterations: u32,
    /// The scene's pump speed and jitter, m/s.
    pub pump_speed: f32,
    /// m/s.
    pub jitter: f32,
    /// Fastest pump speed an input may ask for, m/s.
    pub max_pump_speed: f32,
}

impl Hello {
    /// The hello of a scene.
    pub fn of(p: &SceneParams, mode: &'static str) -> Self {
        Self {
            mode,
            scene: p.name.clone(),
            radius: 0.75 * p.fluid.spacing,
            basin_min: p.basin.min,
            basin_max: p.basin.max,
            faucet: p
                .fountain
                .enabled
                .then(|| (p.faucet_center(), p.fountain.diameter, p.fountain.height)),
            rest_density: p.fluid.rest_density,
            iterations: p.solver.iterations,
            pump_speed: p.fountain.speed,
            jitter: p.fountain.jitter,
            max_pump_speed: crate::sim::params::MAX_PUMP_SPEED,
        }
    }

    fn to_json(&self) -> String {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        v["kind"] = "hello".into();
        v.to_string()
    }
}

/// One frame's numbers for the page's plot and readouts.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Diag {
    /// Steps taken since start or reset.
    pub steps: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Particles.
    pub particles: u32,
    /// ρ0, kg/m³.
    pub rest: f32,
    /// Mean density, kg/m³.
    pub mean: f32,
    /// Largest density, kg/m³.
    pub max: f32,
    /// Pump speed applied, m/s.
    pub pump: f32,
    /// Solver iterations the step ran with.
    pub iterations: u32,
    /// Real-time factor.
    pub rtf: f32,
    /// Whether stepping is paused.
    pub paused: bool,
    /// Inputs refused since start.
    pub rejected: u32,
    /// `"music"` or `"manual"`.
    pub pump_mode: &'static str,
    /// Share of the particles awake, 0..1, when the diagnostics carry it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub awake: Option<f32>,
}

impl Diag {
    /// What the step's diagnostics `d` say; the node's part as a recording has it (not
    /// paused, music, nothing refused).
    fn of_step(d: &StepDiagnostics) -> Self {
        Self {
            steps: d.step + 1,
            time: d.time,
            particles: d.particles,
            rest: d.rest_density,
            mean: d.mean_density,
            max: d.max_density,
            pump: d.pump_speed,
            iterations: d.iterations,
            rtf: 0.0,
            paused: false,
            rejected: 0,
            pump_mode: "music",
            awake: None,
        }
    }

    fn of(d: &StepDiagnostics, s: &Status) -> Self {
        Self {
            steps: s.steps_taken,
            rtf: s.real_time_factor,
            paused: s.paused,
            rejected: s.rejected_inputs,
            pump_mode: match s.pump_mode {
                PumpMode::Music => "music",
                PumpMode::Manual => "manual",
            },
            ..Self::of_step(d)
        }
    }

    fn of_recorded(d: &DensityDiagnostics) -> Self {
        Self {
            rtf: d.real_time_factor,
            rejected: d.rejected_inputs,
            ..Self::of_step(&StepDiagnostics::from(d))
        }
    }

    fn to_json(&self) -> String {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        v["kind"] = "diag".into();
        v.to_string()
    }
}

/// Encodes particles for the page: [`FRAME_MAGIC`], the count (u32), the step (u64) and
/// the simulated time (f64), then per particle x, y, z (f32), speed in cm/s and density
/// in tenths of kg/m³ (u16 each, saturating), all little-endian.
pub fn encode_frame(
    step: u64,
    time: f64,
    particles: impl ExactSizeIterator<Item = ([f32; 3], f32, f32)>,
) -> Vec<u8> {
    let mut out = Vec::with_capacity(FRAME_HEADER + PARTICLE_BYTES * particles.len());
    out.extend_from_slice(FRAME_MAGIC);
    out.extend_from_slice(&(particles.len() as u32).to_le_bytes());
    out.extend_from_slice(&step.to_le_bytes());
    out.extend_from_slice(&time.to_le_bytes());
    let q = |v: f32, scale: f32| (v * scale).round().clamp(0.0, 65535.0) as u16;
    for (x, speed, density) in particles {
        for c in x {
            out.extend_from_slice(&c.to_le_bytes());
        }
        out.extend_from_slice(&q(speed, 100.0).to_le_bytes());
        out.extend_from_slice(&q(density, 10.0).to_le_bytes());
    }
    out
}

fn encode(frame: &Frame, steps: u64) -> Vec<u8> {
    encode_frame(
        steps,
        frame.diagnostics.time,
        frame.particles.iter().map(|p| {
            let speed = (p.vx * p.vx + p.vy * p.vy + p.vz * p.vz).sqrt();
            ([p.x, p.y, p.z], speed, p.density)
        }),
    )
}

/// What the server threads share.
struct Shared {
    latest: Mutex<Latest>,
    news: Condvar,
    /// WebSocket clients attached now.
    clients: AtomicUsize,
    /// Connections open now (WebSockets and page loads).
    connections: AtomicUsize,
    /// Inputs refused because the queue was full, not yet told to the node.
    overflow: AtomicU32,
    stop: AtomicBool,
    policy: Policy,
    max_clients: usize,
    /// Frames handed to clients' sockets, over all clients (for measurements).
    frames_sent: AtomicU32,
}

#[derive(Default)]
struct Latest {
    hello: String,
    frame: Option<(u64, Bytes)>,
    diag: Option<(u64, Utf8Bytes)>,
    seq: u64,
}

/// Which requests the server answers.
#[derive(Clone, Debug)]
struct Policy {
    port: u16,
    allow_remote: bool,
}

impl Policy {
    /// Whether a request's `Host` header names this server: with loopback only, one of
    /// localhost, 127.0.0.1 or [::1] at our port (a page of another site that resolves
    /// its name to 127.0.0.1, DNS rebinding, is refused).
    fn host_ok(&self, host: &str) -> bool {
        if self.allow_remote {
            return !host.is_empty();
        }
        let port = format!(":{}", self.port);
        let Some(name) = host.strip_suffix(&port) else {
            return false;
        };
        matches!(name, "localhost" | "127.0.0.1" | "[::1]")
    }

    /// Whether a WebSocket's `Origin` is the page this server served: `http://` + Host.
    fn origin_ok(&self, host: &str, origin: Option<&str>) -> bool {
        self.host_ok(host) && origin.is_some_and(|o| o == format!("http://{host}"))
    }
}

/// The running server. Dropping it stops accepting and closes every client.
pub struct WebServer {
    shared: Arc<Shared>,
    addr: SocketAddr,
    inputs: Option<Receiver<Result<Input, Rejection>>>,
}

impl WebServer {
    /// Binds `config.address` (checked: loopback unless `allow_remote`) and starts the
    /// accepting thread. `hello` is what every page gets first.
    pub fn start(config: &WebConfig, hello: &Hello) -> Result<Self, WebError> {
        let addr: SocketAddr = config
            .address
            .parse()
            .map_err(|_| WebError::Address(config.address.clone()))?;
        if !addr.ip().is_loopback() {
            if !config.allow_remote {
                return Err(WebError::Remote(addr));
            }
            log::warn!(
                "web view on {addr}, not loopback: anyone who can reach it can pause, reset \
                 and drive the fountain"
            );
        }
        let listener = TcpListener::bind(addr).map_err(|source| WebError::Bind { addr, source })?;
        let addr = listener
            .local_addr()
            .map_err(|source| WebError::Bind { addr, source })?;
        let (tx, rx) = std::sync::mpsc::sync_channel(QUEUE);
        let shared = Arc::new(Shared {
            latest: Mutex::new(Latest {
                hello: hello.to_json(),
                ..Default::default()
            }),
            news: Condvar::new(),
            clients: AtomicUsize::new(0),
            connections: AtomicUsize::new(0),
            overflow: AtomicU32::new(0),
            stop: AtomicBool::new(false),
            policy: Policy {
                port: addr.port(),
                allow_remote: config.allow_remote,
            },
            max_clients: config.max_clients,
            frames_sent: AtomicU32::new(0),
        });
        let s = shared.clone();
        std::thread::Builder::new()
            .name("web-accept".into())
            .spawn(move || accept_loop(listener, s, tx))
            .map_err(|source| WebError::Bind { addr, source })?;
        Ok(Self {
            shared,
            addr,
            inputs: Some(rx),
        })
    }

    /// The address it listens on (the port the OS chose for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's URL.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// WebSocket clients attached now.
    pub fn clients(&self) -> usize {
        self.shared.clients.load(Ordering::Relaxed)
    }

    /// Frames handed to the clients' sockets since start, over all clients.
    pub fn frames_sent(&self) -> u32 {
        self.shared.frames_sent.load(Ordering::Relaxed)
    }

    /// Hands a frame message to every client (they take the newest when they can).
    pub fn offer_frame(&self, bytes: Vec<u8>) {
        self.offer(|l, seq| l.frame = Some((seq, Bytes::from(bytes))));
    }

    /// Hands a diagnostics message to every client.
    pub fn offer_diag(&self, diag: &Diag) {
        let text = diag.to_json();
        self.offer(|l, seq| l.diag = Some((seq, Utf8Bytes::from(text))));
    }

    fn offer(&self, f: impl FnOnce(&mut Latest, u64)) {
        if let Ok(mut l) = self.shared.latest.lock() {
            l.seq += 1;
            let seq = l.seq;
            f(&mut l, seq);
        }
        self.shared.news.notify_all();
    }

    /// Moves the page's inputs (and the refusals) into `inbox`, without blocking.
    pub fn drain(&self, inbox: &mut Inbox) {
        if let Some(rx) = &self.inputs {
            for r in rx.try_iter().take(QUEUE) {
                inbox.offer(r);
            }
        }
        let over = self.shared.overflow.swap(0, Ordering::Relaxed);
        for _ in 0..over.min(QUEUE as u32) {
            inbox.reject(Rejection::new(
                SOURCE,
                format!("queue full: more than {QUEUE} inputs waiting"),
            ));
        }
    }

    /// Stops taking inputs: they are refused at the page (a replay has no node).
    pub fn without_inputs(mut self) -> Self {
        self.inputs = None;
        self
    }
}

impl Drop for WebServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.shared.news.notify_all();
        // Wakes the accepting thread.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_millis(200));
    }
}

fn accept_loop(
    listener: TcpListener,
    shared: Arc<Shared>,
    tx: SyncSender<Result<Input, Rejection>>,
) {
    for stream in listener.incoming() {
        if shared.stop.load(Ordering::Relaxed) {
            break;
        }
        let Ok(mut stream) = stream else { continue };
        let open = shared.connections.fetch_add(1, Ordering::AcqRel);
        if open >= shared.max_clients + EXTRA_CONNECTIONS {
            shared.connections.fetch_sub(1, Ordering::AcqRel);
            let _ = stream.set_write_timeout(Some(Duration::from_millis(100)));
            let _ = respond(
                &mut stream,
                "503 Service Unavailable",
                "text/plain",
                b"busy\n",
            );
            continue;
        }
        let (s, tx) = (shared.clone(), tx.clone());
        let spawned = std::thread::Builder::new()
            .name("web-client".into())
            .spawn(move || {
                connection(stream, &s, tx);
                s.connections.fetch_sub(1, Ordering::AcqRel);
            });
        if spawned.is_err() {
            shared.connections.fetch_sub(1, Ordering::AcqRel);
        }
    }
}

/// A parsed request head.
#[derive(Debug, Default, PartialEq)]
struct Head {
    method: String,
    path: String,
    headers: Vec<(String, String)>,
}

impl Head {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// Reads a request head (up to the blank line), at most [`MAX_HEAD_BYTES`].
fn read_head(stream: &mut TcpStream) -> Result<Head, &'static str> {
    let mut buf = Vec::with_capacity(1024);
    let mut byte = [0u8; 512];
    // A whole head within this, however slowly it trickles in.
    let deadline = Instant::now() + Duration::from_secs(5);
    let end = loop {
        if Instant::now() > deadline {
            return Err("408 Request Timeout");
        }
        if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break i;
        }
        if buf.len() > MAX_HEAD_BYTES {
            return Err("431 Request Header Fields Too Large");
        }
        // A browser sends nothing after the head before our 101: what a read brings past
        // the blank line is only ever a misbehaving client's, dropped.
        let n = stream.read(&mut byte).map_err(|_| "408 Request Timeout")?;
        if n == 0 {
            return Err("400 Bad Request");
        }
        buf.extend_from_slice(&byte[..n]);
    };
    let text = std::str::from_utf8(&buf[..end]).map_err(|_| "400 Bad Request")?;
    let mut lines = text.split("\r\n");
    let mut first = lines.next().unwrap_or_default().split(' ');
    let (Some(method), Some(path), Some(version)) = (first.next(), first.next(), first.next())
    else {
        return Err("400 Bad Request");
    };
    if !version.starts_with("HTTP/1.") {
        return Err("400 Bad Request");
    }
    let mut head = Head {
        method: method.into(),
        path: path.into(),
        headers: Vec::new(),
    };
    for line in lines {
        let (n, v) = line.split_once(':').ok_or("400 Bad Request")?;
        if head.headers.len() >= 64 {
            return Err("431 Request Header Fields Too Large");
        }
        head.headers.push((n.trim().into(), v.trim().into()));
    }
    Ok(head)
}

fn respond(stream: &mut TcpStream, status: &str, ty: &str, body: &[u8]) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {ty}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n\
         Content-Security-Policy: default-src 'self'; script-src 'unsafe-inline'; \
         style-src 'unsafe-inline'; connect-src 'self'; img-src 'self' data:\r\n\
         Connection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes())?;
    stream.write_all(body)?;
    stream.flush()
}

/// One connection: a page load, or a WebSocket after its handshake.
fn connection(mut stream: TcpStream, shared: &Shared, tx: SyncSender<Result<Input, Rejection>>) {
    let _ = stream.set_read_timeout(Some(Duration::from_secs(5)));
    let _ = stream.set_write_timeout(Some(Duration::from_secs(5)));
    let _ = stream.set_nodelay(true);
    let head = match read_head(&mut stream) {
        Ok(h) => h,
        Err(status) => {
            let _ = respond(&mut stream, status, "text/plain", b"");
            return;
        }
    };
    let host = head.header("host").unwrap_or_default().to_string();
    if !shared.policy.host_ok(&host) {
        let _ = respond(
            &mut stream,
            "403 Forbidden",
            "text/plain",
            b"unknown host\n",
        );
        return;
    }
    if head.method != "GET" {
        let _ = respond(&mut stream, "405 Method Not Allowed", "text/plain", b"");
        return;
    }
    let path = head.path.split('?').next().unwrap_or_default();
    match path {
        "/favicon.ico" => {
            let _ = respond(&mut stream, "204 No Content", "text/plain", b"");
        }
        "/" | "/index.html" => {
            let _ = respond(
                &mut stream,
                "200 OK",
                "text/html; charset=utf-8",
                PAGE.as_bytes(),
            );
        }
        "/ws" => websocket(stream, &head, &host, shared, tx),
        _ => {
            let _ = respond(&mut stream, "404 Not Found", "text/plain", b"not found\n");
        }
    }
}

/// The `Sec-WebSocket-Accept` of a key (RFC 6455, 4.2.2).
pub fn accept_key(key: &str) -> String {
    use base64::Engine as _;
    let mut sha = sha1_smol::Sha1::new();
    sha.update(key.as_bytes());
    sha.update(b"258EAFA5-E914-47DA-95CA-C5AB0DC85B11");
    base64::engine::general_purpose::STANDARD.encode(sha.digest().bytes())
}

fn websocket(
    mut stream: TcpStream,
    head: &Head,
    host: &str,
    shared: &Shared,
    tx: SyncSender<Result<Input, Rejection>>,
) {
    let upgrade = head
        .header("upgrade")
        .is_some_and(|u| u.eq_ignore_ascii_case("websocket"));
    let (Some(key), true, Some("13")) = (
        head.header("sec-websocket-key"),
        upgrade,
        head.header("sec-websocket-version"),
    ) else {
        let _ = respond(
            &mut stream,
            "400 Bad Request",
            "text/plain",
            b"not a WebSocket\n",
        );
        return;
    };
    if !shared.policy.origin_ok(host, head.header("origin")) {
        log::warn!(
            "web: refused a WebSocket from origin {:?} (host {host:?})",
            head.header("origin").unwrap_or("(none)")
        );
        let _ = respond(
            &mut stream,
            "403 Forbidden",
            "text/plain",
            b"origin not allowed\n",
        );
        return;
    }
    if shared.clients.fetch_add(1, Ordering::AcqRel) >= shared.max_clients {
        shared.clients.fetch_sub(1, Ordering::AcqRel);
        let _ = respond(
            &mut stream,
            "503 Service Unavailable",
            "text/plain",
            b"too many pages\n",
        );
        return;
    }
    let ok = format!(
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Accept: {}\r\n\r\n",
        accept_key(key)
    );
    if stream.write_all(ok.as_bytes()).is_ok() && stream.set_nonblocking(true).is_ok() {
        let config = WebSocketConfig::default()
            .max_message_size(Some(MAX_MESSAGE_BYTES))
            .max_frame_size(Some(MAX_MESSAGE_BYTES))
            // One frame of the largest scene a budget allows and its diagnostics; we
            // write a frame only once the last one is out.
            .max_write_buffer_size(32 << 20);
        let ws = WebSocket::from_raw_socket(stream, Role::Server, Some(config));
        Client {
            ws,
            shared,
            tx,
            window: (Instant::now(), 0),
            sent: 0,
            acked: None,
        }
        .run();
    }
    shared.clients.fetch_sub(1, Ordering::AcqRel);
}

struct Client<'a> {
    ws: WebSocket<TcpStream>,
    shared: &'a Shared,
    tx: SyncSender<Result<Input, Rejection>>,
    /// Start of this second and the messages in it.
    window: (Instant, u32),
    /// Data messages (text and binary) handed to the socket, the hello included.
    sent: u64,
    /// The page's last acknowledgement ([`WINDOW`]); `None` until its first, and for a
    /// client that never sends one.
    acked: Option<u64>,
}

enum Flow {
    /// Nothing read.
    Go,
    /// Messages read: something may wait to be flushed.
    Wrote,
    /// The connection is over.
    Stop,
}

fn would_block(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(e) if e.kind() == std::io::ErrorKind::WouldBlock)
}

/// Whether a write handed its message to the socket: sent, or queued behind what the
/// socket could not take yet.
fn taken(r: &Result<(), tungstenite::Error>) -> bool {
    r.as_ref().map_or_else(would_block, |()| true)
}

impl Client<'_> {
    /// Writes a data message, counting it as sent once the socket's buffer has it.
    fn write(&mut self, m: Message) -> Result<(), tungstenite::Error> {
        let r = self.ws.write(m);
        if taken(&r) {
            self.sent += 1;
        }
        r
    }

    /// Whether a page that acknowledges lacks room for a round (diagnostics and a
    /// frame) within [`WINDOW`] messages of its last acknowledgement.
    fn window_full(&self) -> bool {
        self.acked.is_some_and(|a| self.sent + 2 > a + WINDOW)
    }

    /// Takes an acknowledgement: never of more than was sent, never backwards.
    fn ack(&mut self, received: u64) {
        let received = received.min(self.sent);
        self.acked = Some(self.acked.map_or(received, |a| a.max(received)));
    }

    fn run(mut self) {
        let hello = self
            .shared
            .latest
            .lock()
            .map(|l| l.hello.clone())
            .unwrap_or_default();
        match self.write(Message::text(hello)) {
            Err(e) if !would_block(&e) => return,
            _ => {}
        }
        let (mut seen, mut pending, mut stalled_since) = (0u64, true, None::<Instant>);
        loop {
            if self.shared.stop.load(Ordering::Relaxed) {
                let _ = self.ws.close(None);
                let _ = self.ws.flush();
                break;
            }
            // Whatever the socket can take of what is queued; only then something newer.
            if pending {
                match self.ws.flush() {
                    Ok(()) => (pending, stalled_since) = (false, None),
                    Err(e) if would_block(&e) => {
                        let since = *stalled_since.get_or_insert_with(Instant::now);
                        if since.elapsed() > STALL {
                            break;
                        }
                    }
                    Err(_) => break,
                }
            }
            // Nothing new goes out while the socket holds what is queued or the page
            // has a window's worth to acknowledge: then the wait is short, for the
            // socket or the page's ack, and news does not cut it short.
            let hold = pending || self.window_full();
            let news = {
                let Ok(l) = self.shared.latest.lock() else {
                    break;
                };
                let wait = if hold {
                    Duration::from_millis(2)
                } else {
                    Duration::from_millis(20)
                };
                let Ok((l, _)) = self.shared.news.wait_timeout_while(l, wait, |l| {
                    (hold || l.seq == seen) && !self.shared.stop.load(Ordering::Relaxed)
                }) else {
                    break;
                };
                if hold || l.seq == seen {
                    None
                } else {
                    let diag = l.diag.as_ref().filter(|(s, _)| *s > seen);
                    let frame = l.frame.as_ref().filter(|(s, _)| *s > seen);
                    let out = (diag.map(|d| d.1.clone()), frame.map(|f| f.1.clone()));
                    seen = l.seq;
                    Some(out)
                }
            };
            if let Some((diag, frame)) = news {
                let mut sent = Ok(());
                if let Some(d) = diag {
                    sent = self.write(Message::Text(d));
                }
                if let Some(f) = frame
                    && sent.is_ok()
                {
                    sent = self.write(Message::Binary(f));
                    if taken(&sent) {
                        self.shared.frames_sent.fetch_add(1, Ordering::Relaxed);
                    }
                }
                match sent {
                    Ok(()) => pending = true,
                    Err(e) if would_block(&e) => pending = true,
                    Err(_) => break,
                }
            }
            match self.read() {
                Flow::Stop => break,
                // A refusal, a pong: written, to be flushed.
                Flow::Wrote => pending = true,
                Flow::Go => {}
            }
        }
    }

    /// Reads what the page sent; stops at the first error that ends the connection.
    fn read(&mut self) -> Flow {
        let mut flow = Flow::Go;
        for _ in 0..64 {
            let m = self.ws.read();
            if m.is_ok() {
                flow = Flow::Wrote;
            }
            match m {
                // An ack is the client's to take; anything else goes to the node.
                Ok(Message::Text(t)) => match read_command(t.as_str()) {
                    Ok(Command::Ack { received }) => self.ack(received),
                    command => self.take(command.and_then(input_of)),
                },
                Ok(Message::Binary(_)) => self.take(Err(Rejection::new(
                    SOURCE,
                    "malformed: a binary message (commands are JSON text)",
                ))),
                Ok(Message::Close(_)) => {
                    let _ = self.ws.flush();
                    return Flow::Stop;
                }
                Ok(_) => {}
                Err(e) if would_block(&e) => return flow,
                Err(tungstenite::Error::Capacity(e)) => {
                    self.take(Err(Rejection::new(SOURCE, format!("oversized: {e}"))));
                    return Flow::Stop;
                }
                Err(_) => return Flow::Stop,
            }
        }
        flow
    }

    /// Queues a validated input or a refusal for the node, and tells the page a refusal.
    fn take(&mut self, r: Result<Input, Rejection>) {
        let now = Instant::now();
        if now.duration_since(self.window.0) >= Duration::from_secs(1) {
            self.window = (now, 0);
        }
        self.window.1 += 1;
        let r = if self.window.1 > MAX_MESSAGES_PER_SECOND {
            Err(Rejection::new(
                SOURCE,
                format!("too many messages: at most {MAX_MESSAGES_PER_SECOND} a second"),
            ))
        } else {
            r
        };
        // The page hears why, for the first few refusals a second (a flood of garbage
        // does not fill the socket's buffer with answers).
        if let Err(e) = &r
            && self.window.1 <= NOTICES_PER_SECOND
        {
            let text = serde_json::json!({"kind": "rejected", "reason": e.to_string()});
            let _ = self.write(Message::text(text.to_string()));
        }
        match self.tx.try_send(r) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                self.shared.overflow.fetch_add(1, Ordering::Relaxed);
            }
            // A replay: no node takes inputs.
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
}

/// The node's sink for the web view: hands frames to the [`WebServer`] at most at
/// `rate_hz` simulated Hz while a page is attached, and the page's inputs to the node.
pub struct WebSink {
    server: WebServer,
    period: f64,
    next_time: f64,
    last: StepDiagnostics,
    told: Option<(bool, u64, u32, PumpMode)>,
    last_told: Option<Instant>,
}

impl WebSink {
    /// Starts the server for `world`'s scene.
    pub fn create(config: &WebConfig, world: &World) -> Result<Self, WebError> {
        let server = WebServer::start(config, &Hello::of(world.params(), "live"))?;
        Ok(Self {
            server,
            period: 1.0 / config.rate_hz,
            next_time: f64::NEG_INFINITY,
            last: *world.diagnostics(),
            told: None,
            last_told: None,
        })
    }

    /// The server.
    pub fn server(&self) -> &WebServer {
        &self.server
    }
}

impl Sink for WebSink {
    fn name(&self) -> &'static str {
        "web"
    }

    fn publish(&mut self, frame: &Frame, status: &Status) -> Result<(), SinkError> {
        self.last = frame.diagnostics;
        if self.server.clients() == 0 {
            return Ok(());
        }
        let t = frame.diagnostics.time;
        // A reset goes back in time: start again.
        if t + 1e-9 >= self.next_time || t + self.period < self.next_time - self.period {
            self.next_time = t + self.period - 1e-9;
            self.server.offer_frame(encode(frame, status.steps_taken));
            self.tell(status, true);
        } else if status.paused {
            // A single step while paused: every one is shown.
            self.server.offer_frame(encode(frame, status.steps_taken));
            self.tell(status, true);
        }
        Ok(())
    }

    fn poll(&mut self, inbox: &mut Inbox, status: &Status) {
        self.server.drain(inbox);
        if self.server.clients() > 0 {
            // While paused nothing is published: the page still learns the state.
            self.tell(status, false);
        }
    }
}

impl WebSink {
    fn tell(&mut self, status: &Status, always: bool) {
        let key = (
            status.paused,
            status.steps_taken,
            status.rejected_inputs,
            status.pump_mode,
        );
        let stale = self
            .last_told
            .is_none_or(|t| t.elapsed() > Duration::from_millis(250));
        if always || self.told != Some(key) || stale {
            self.server.offer_diag(&Diag::of(&self.last, status));
            self.told = Some(key);
            self.last_told = Some(Instant::now());
        }
    }
}

/// A replay's target for the web view: the recorded clouds and density messages.
pub struct WebTarget {
    server: WebServer,
    last: Option<(u64, f64)>,
}

impl WebTarget {
    /// Starts the server for a recording of `scene` (none: a recording without one).
    pub fn create(config: &WebConfig, scene: Option<&SceneParams>) -> Result<Self, WebError> {
        let hello = match scene {
            Some(p) => Hello::of(p, "replay"),
            None => Hello::of(&SceneParams::default(), "replay"),
        };
        Ok(Self {
            server: WebServer::start(config, &hello)?.without_inputs(),
            last: None,
        })
    }

    /// The server.
    pub fn server(&self) -> &WebServer {
        &self.server
    }
}

impl super::replay::Target for WebTarget {
    fn send(
        &mut self,
        _sequence: u32,
        msg: &super::ros2::Output,
    ) -> Result<(), super::replay::TargetError> {
        use super::ros2::Output;
        match msg {
            Output::Density(d) => {
                let diag = Diag::of_recorded(d);
                self.last = Some((diag.steps, diag.time));
                self.server.offer_diag(&diag);
            }
            Output::Points(c) if super::replay::fountain_layout(c) => {
                if self.server.clients() == 0 {
                    return Ok(());
                }
                let n = c.width as usize * c.height as usize;
                let (step, time) = self.last.unwrap_or((0, 0.0));
                let f = |b: &[u8], i: usize| {
                    f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]])
                };
                let bytes = encode_frame(
                    step,
                    time,
                    c.data[..32 * n].chunks_exact(32).map(|p| {
                        let (vx, vy, vz) = (f(p, 4), f(p, 5), f(p, 6));
                        (
                            [f(p, 0), f(p, 1), f(p, 2)],
                            (vx * vx + vy * vy + vz * vz).sqrt(),
                            f(p, 3),
                        )
                    }),
                );
                self.server.offer_frame(bytes);
            }
            Output::Points(_) => {
                return Err(super::replay::TargetError::NotFountainLayout("web"));
            }
            _ => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
