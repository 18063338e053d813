//! Recording to MCAP the way `ros2 bag record -s mcap` does (profile `ros2`, schema
//! encoding `ros2msg` with the full concatenated definition, message encoding `cdr`,
//! `offered_qos_profiles` on every channel), plus what exact re-simulation needs: every
//! applied input on `/fountain/inputs` (a `std_msgs/msg/String` line per input) and the
//! scene text, seed and version in the `fountain` metadata record.
//!
//! Every message's MCAP `sequence` is the index of the frame it belongs to (frames
//! published since the recording started; inputs carry the index of the frame they come
//! before), so a re-simulation can line frames up even across a reset.
//!
//! Crash safety: chunks are written straight to the file (the writer seeks back to fill in
//! a chunk's lengths when it closes, which flushes the buffer), so a SIGKILL loses only the
//! chunk being written; [`Recording::open`] reads such a file by scanning and stops at the
//! torn record.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::frame::Frame;
use crate::msgs::Schema;
use crate::msgs::build::{density_message, diagnostics_message, markers_message, point_cloud};
use crate::msgs::{
    self, Clock, DensityDiagnostics, DiagnosticArray, Header, MarkerArray, PointCloud2, RosMessage,
    Time,
};
use crate::node::{Input, Sink, SinkError, Status, unless_failed};
use crate::sim::params::EffectRate;
use crate::sim::simd::Path as SimdPath;
use crate::sim::{SceneParams, World};
use crate::transport::bag::{self, BagInfo, BagTopic};

/// Default chunk size, bytes (uncompressed): about one 96k-particle cloud, so a crash
/// loses about one cloud.
pub const DEFAULT_CHUNK_SIZE: u64 = 4 << 20;
/// The metadata record that holds the scene, seed and version.
pub const METADATA_NAME: &str = "fountain";
/// The topic the applied inputs go to.
pub const INPUTS_TOPIC: &str = "/fountain/inputs";

/// `std_msgs/msg/String`: one applied input in words (see [`input_to_text`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InputLine {
    /// The input, e.g. `manual speed=1.5 jitter=0.1`.
    pub data: String,
}

impl RosMessage for InputLine {
    const PACKAGE: &'static str = "std_msgs";
    const NAME: &'static str = "String";
}
impl Schema for InputLine {
    const TEXT: &'static str = "string data\n";
}

/// Which clock stamps the messages' log and publish times.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeBase {
    /// Simulation time (offline runs): a frame's stamp.
    Simulation,
    /// Wall time (live runs): nanoseconds since the Unix epoch when written.
    Wall,
}

/// How a recording's chunks are compressed. Point clouds of `f32`s compress little
/// (zstd: ~1.3×), so on a large cloud the codec is mostly a question of time per frame;
/// `cargo run --release --example record_bench` measures the three on the 96k cube.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ChunkCompression {
    /// zstd (level 3), the usual MCAP codec: the smallest files.
    #[default]
    Zstd,
    /// lz4: faster than zstd, larger files.
    Lz4,
    /// Uncompressed: the fastest, the largest.
    None,
}

impl ChunkCompression {
    fn codec(self) -> Option<mcap::Compression> {
        match self {
            Self::Zstd => Some(mcap::Compression::Zstd),
            Self::Lz4 => Some(mcap::Compression::Lz4),
            Self::None => None,
        }
    }
}

/// What a recording writes, and how.
#[derive(Clone, Debug, PartialEq)]
pub struct RecorderOptions {
    /// Uncompressed bytes per chunk (default [`DEFAULT_CHUNK_SIZE`]).
    pub chunk_size: u64,
    /// Chunk codec (default zstd).
    pub compression: ChunkCompression,
    /// Topic prefix of the node's own topics (default `/fountain`).
    pub topic_prefix: String,
    /// Prefix of `/diagnostics` and `/clock` (default empty: the root namespace).
    pub root_prefix: String,
    /// `frame_id` of every header (default `map`).
    pub frame_id: String,
    /// Keep every n-th particle in `/fountain/points` (default 1).
    pub decimation: usize,
    /// `/diagnostics` rate, simulated Hz (default 1).
    pub diagnostics_rate_hz: f64,
    /// `/fountain/markers` rate, simulated Hz (default 1).
    pub markers_rate_hz: f64,
    /// Log-time clock (default simulation time).
    pub time_base: TimeBase,
    /// `/diagnostics` warns below this real-time factor (default
    /// [`DEFAULT_WARN_BELOW_RTF`](crate::config::node::DEFAULT_WARN_BELOW_RTF); the node
    /// passes its `pacing.warn_below_rtf`).
    pub warn_below_rtf: f32,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            chunk_size: DEFAULT_CHUNK_SIZE,
            compression: ChunkCompression::Zstd,
            topic_prefix: "/fountain".into(),
            root_prefix: String::new(),
            frame_id: "map".into(),
            decimation: 1,
            diagnostics_rate_hz: 1.0,
            markers_rate_hz: 1.0,
            time_base: TimeBase::Simulation,
            warn_below_rtf: crate::config::node::DEFAULT_WARN_BELOW_RTF,
        }
    }
}

impl RecorderOptions {
    /// The node's names and rates (`config`'s topic prefix, frame, decimation and the
    /// `/diagnostics` and `/fountain/markers` rates), stamped with wall time as
    /// `ros2 bag record` would.
    pub fn for_node(config: &crate::config::NodeConfig) -> Self {
        let r = &config.ros2;
        let ns = r.namespace.trim_end_matches('/').to_string();
        Self {
            topic_prefix: format!("{ns}/{}", r.name),
            root_prefix: ns,
            frame_id: r.frame_id.clone(),
            decimation: config.points.decimation as usize,
            diagnostics_rate_hz: r.diagnostics_rate_hz,
            markers_rate_hz: r.markers_rate_hz,
            time_base: TimeBase::Wall,
            warn_below_rtf: config.pacing.warn_below_rtf,
            ..Default::default()
        }
    }
}

/// What makes a recording reproducible.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingInfo {
    /// The scene file's text (with the seed overridden below).
    pub scene_text: String,
    /// Where the scene came from (for people).
    pub scene_path: String,
    /// The seed the world ran with.
    pub seed: u64,
    /// The implementation of the neighbour sums the world ran on
    /// ([`Path::name`](crate::sim::simd::Path::name)): the paths sum in different orders,
    /// so a re-simulation reproduces the frames bit for bit only on the same one.
    pub simd_path: String,
}

/// A recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Writing failed (disk full, I/O error).
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: mcap::McapError,
    },
    /// An earlier write failed; the recorder refuses to go on.
    #[error("recording to {path} stopped after an earlier error: {message}")]
    Stopped {
        /// The file.
        path: PathBuf,
        /// The first error.
        message: String,
    },
    /// A message could not be encoded.
    #[error("cannot encode a message: {0}")]
    Encode(#[from] msgs::CdrError),
    /// The scene to record is not one a reader could re-simulate.
    #[error(transparent)]
    Scene(#[from] crate::config::SceneError),
    /// The bag directory could not be made or its metadata written.
    #[error(transparent)]
    Bag(#[from] bag::BagError),
}

/// rosbag2's `offered_qos_profiles` for a reliable keep-last publisher.
fn qos_yaml(depth: usize, transient_local: bool) -> String {
    let inf = "    sec: 9223372036\n    nsec: 854775807\n";
    format!(
        "- history: keep_last\n  depth: {depth}\n  reliability: reliable\n  durability: {}\n  deadline:\n{inf}  lifespan:\n{inf}  liveliness: automatic\n  liveliness_lease_duration:\n{inf}  avoid_ros_namespace_conventions: false\n",
        if transient_local {
            "transient_local"
        } else {
            "volatile"
        }
    )
}

#[derive(Clone, Copy, Debug)]
struct Channels {
    points: u16,
    density: u16,
    diagnostics: u16,
    markers: u16,
    clock: u16,
    inputs: u16,
}

/// What a recorder writes to: a file, or (tests) any seekable writer.
pub trait RecordTarget: Write + Seek + Send {}
impl<T: Write + Seek + Send> RecordTarget for T {}

/// Writes a recording; a [`Sink`] of the node. Finishes the file (summary, footer) on
/// [`finish`](Recorder::finish_file) or on drop; after the first failed write it writes
/// nothing more and reports the error instead.
pub struct Recorder {
    writer: Option<mcap::Writer<Box<dyn RecordTarget>>>,
    path: PathBuf,
    options: RecorderOptions,
    channels: Channels,
    failed: Option<String>,
    /// Frames published so far (the next frame's index).
    frames: u32,
    last_points: Option<f64>,
    last_diagnostics: Option<f64>,
    last_markers: Option<f64>,
    last_log_time: u64,
    bytes_in: u64,
    /// Channel ids in the order of `topics`.
    channel_ids: [u16; 6],
    /// The channels as a bag's metadata names them, with their message counts.
    topics: Vec<BagTopic>,
    /// First and last log time written, ns.
    log_span: Option<(u64, u64)>,
    /// The bag directory, when recording one.
    bag_dir: Option<PathBuf>,
    /// The recorded scene, for the markers (the basin and the faucet).
    scene: SceneParams,
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

impl Recorder {
    /// Creates `path`, writes the header, schemas, channels and the `fountain` metadata, and
    /// flushes them, so an unwritable path or a full disk fails here.
    pub fn create(
        path: impl AsRef<Path>,
        info: &RecordingInfo,
        options: RecorderOptions,
    ) -> Result<Self, RecordError> {
        let path = path.as_ref().to_path_buf();
        // Refused before the file exists.
        crate::config::parse_recorded_scene(&info.scene_text)?;
        let file = File::create(&path).map_err(|source| RecordError::Create {
            path: path.clone(),
            source,
        })?;
        Self::create_on(BufWriter::new(file), path, info, options)
    }

    /// Like [`create`](Self::create), onto `target`; `path` names it in messages.
    pub fn create_on(
        target: impl RecordTarget + 'static,
        path: impl Into<PathBuf>,
        info: &RecordingInfo,
        options: RecorderOptions,
    ) -> Result<Self, RecordError> {
        let path = path.into();
        let scene = crate::config::parse_recorded_scene(&info.scene_text)?.sim;
        let werr = |source: mcap::McapError| RecordError::Write {
            path: path.clone(),
            source,
        };
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("fountain {}", env!("CARGO_PKG_VERSION")))
            .compression(options.compression.codec())
            .chunk_size(Some(options.chunk_size))
            .create(Box::new(target) as Box<dyn RecordTarget>)
            .map_err(werr)?;
        let add = |w: &mut mcap::Writer<_>,
                   topic: String,
                   name: String,
                   def: String,
                   latched: bool|
         -> Result<u16, RecordError> {
            let schema = w
                .add_schema(&name, "ros2msg", def.as_bytes())
                .map_err(werr)?;
            let meta = BTreeMap::from([(
                "offered_qos_profiles".to_string(),
                qos_yaml(if latched { 1 } else { 2 }, latched),
            )]);
            w.add_channel(schema, &topic, "cdr", &meta).map_err(werr)
        };
        fn ty<T: Schema>() -> (String, String) {
            (msgs::type_name::<T>(), T::definition())
        }
        let p = &options.topic_prefix;
        let r = &options.root_prefix;
        // In channel order: points, density, diagnostics, markers (latched), clock, inputs.
        let specs = [
            (format!("{p}/points"), ty::<PointCloud2>(), false),
            (format!("{p}/density"), ty::<DensityDiagnostics>(), false),
            (format!("{r}/diagnostics"), ty::<DiagnosticArray>(), false),
            (format!("{p}/markers"), ty::<MarkerArray>(), true),
            (format!("{r}/clock"), ty::<Clock>(), false),
            (format!("{p}/inputs"), ty::<InputLine>(), false),
        ];
        let mut ids = [0u16; 6];
        let mut topics = Vec::with_capacity(specs.len());
        for (k, (topic, (name, def), latched)) in specs.into_iter().enumerate() {
            ids[k] = add(&mut w, topic.clone(), name.clone(), def, latched)?;
            topics.push(BagTopic {
                name: topic,
                type_name: name,
                qos_yaml: qos_yaml(if latched { 1 } else { 2 }, latched),
                count: 0,
            });
        }
        let channels = Channels {
            points: ids[0],
            density: ids[1],
            diagnostics: ids[2],
            markers: ids[3],
            clock: ids[4],
            inputs: ids[5],
        };
        let meta = BTreeMap::from([
            ("scene".to_string(), info.scene_text.clone()),
            ("scene_path".to_string(), info.scene_path.clone()),
            ("seed".to_string(), info.seed.to_string()),
            ("simd_path".to_string(), info.simd_path.clone()),
            (
                "fountain_version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            ),
            (
                "time_base".to_string(),
                match options.time_base {
                    TimeBase::Simulation => "simulation",
                    TimeBase::Wall => "wall",
                }
                .to_string(),
            ),
            ("frame_id".to_string(), options.frame_id.clone()),
            ("decimation".to_string(), options.decimation.to_string()),
            ("topic_prefix".to_string(), options.topic_prefix.clone()),
        ]);
        w.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.into(),
            metadata: meta,
        })
        .map_err(werr)?;
        w.flush().map_err(werr)?;
        Ok(Self {
            writer: Some(w),
            path,
            options,
            channels,
            failed: None,
            frames: 0,
            last_points: None,
            last_diagnostics: None,
            last_markers: None,
            last_log_time: 0,
            bytes_in: 0,
            channel_ids: ids,
            topics,
            log_span: None,
            bag_dir: None,
            scene,
        })
    }

    /// Like [`create`](Self::create), as a rosbag2 bag directory `dir` (see
    /// [`bag`](crate::transport::bag)): `dir/NAME_0.mcap` beside a `metadata.yaml` written
    /// now (no messages yet, so a killed recorder leaves a bag readers open) and again,
    /// with the counts, when the recording finishes.
    pub fn create_bag(
        dir: impl AsRef<Path>,
        info: &RecordingInfo,
        options: RecorderOptions,
    ) -> Result<Self, RecordError> {
        let dir = dir.as_ref().to_path_buf();
        let file = bag::create_dir(&dir)?;
        let mut r = Self::create(&file, info, options)?;
        r.bag_dir = Some(dir);
        r.write_bag_metadata()?;
        Ok(r)
    }

    /// What this recording's `metadata.yaml` says now.
    pub fn bag_info(&self) -> BagInfo {
        let (start_ns, end) = self.log_span.unwrap_or((0, 0));
        BagInfo {
            file: self
                .path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            topics: self.topics.clone(),
            start_ns,
            duration_ns: end - start_ns,
        }
    }

    fn write_bag_metadata(&self) -> Result<(), RecordError> {
        match &self.bag_dir {
            Some(dir) => Ok(self.bag_info().write(dir)?),
            None => Ok(()),
        }
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Uncompressed message bytes written so far.
    pub fn bytes_written(&self) -> u64 {
        self.bytes_in
    }

    /// The first write error, if recording stopped.
    pub fn failure(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    fn log_time(&mut self, stamp_ns: u64) -> u64 {
        let t = match self.options.time_base {
            TimeBase::Simulation => stamp_ns,
            TimeBase::Wall => now_ns(),
        };
        self.last_log_time = t;
        t
    }

    fn write<M: Serialize>(
        &mut self,
        channel: u16,
        log_time: u64,
        msg: &M,
    ) -> Result<(), RecordError> {
        if let Some(m) = &self.failed {
            return Err(RecordError::Stopped {
                path: self.path.clone(),
                message: m.clone(),
            });
        }
        let bytes = msgs::encode(msg)?;
        let Some(w) = self.writer.as_mut() else {
            return Err(RecordError::Stopped {
                path: self.path.clone(),
                message: "already finished".into(),
            });
        };
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.frames,
            log_time,
            publish_time: log_time,
        };
        if let Err(source) = w.write_to_known_channel(&header, &bytes) {
            self.failed = Some(source.to_string());
            // Nothing more goes in; dropping the writer makes its own last attempt at a
            // summary, whose errors it ignores.
            drop(self.writer.take());
            return Err(RecordError::Write {
                path: self.path.clone(),
                source,
            });
        }
        self.bytes_in += bytes.len() as u64;
        if let Some(k) = self.channel_ids.iter().position(|&id| id == channel) {
            self.topics[k].count += 1;
        }
        self.log_span = Some(match self.log_span {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        Ok(())
    }

    /// Records one frame: `/clock` and `/fountain/density` always, the others when due.
    pub fn record(&mut self, frame: &Frame, status: &Status) -> Result<(), RecordError> {
        let t = frame.diagnostics.time;
        let stamp = frame.sim_time_ns();
        let header = Header {
            stamp: Time::from_nanos(stamp),
            frame_id: self.options.frame_id.clone(),
        };
        let lt = self.log_time(stamp);
        let c = self.channels;
        self.write(
            c.clock,
            lt,
            &Clock {
                clock: header.stamp,
            },
        )?;
        self.write(
            c.density,
            lt,
            &density_message(frame, status, header.clone()),
        )?;
        let points_period = if status.points_rate_hz > 0.0 {
            1.0 / status.points_rate_hz
        } else {
            0.0
        };
        if due(&mut self.last_points, t, points_period) {
            let cloud = point_cloud(&frame.particles, self.options.decimation, header.clone());
            self.write(c.points, lt, &cloud)?;
        }
        if due(
            &mut self.last_diagnostics,
            t,
            1.0 / self.options.diagnostics_rate_hz,
        ) {
            let msg =
                diagnostics_message(frame, status, self.options.warn_below_rtf, header.clone());
            self.write(c.diagnostics, lt, &msg)?;
        }
        if due(
            &mut self.last_markers,
            t,
            1.0 / self.options.markers_rate_hz,
        ) {
            let markers = markers_message(&self.scene, header);
            self.write(c.markers, lt, &markers)?;
        }
        self.frames += 1;
        Ok(())
    }

    /// Records an input about to be applied, before the next frame.
    pub fn record_input(&mut self, input: &Input) -> Result<(), RecordError> {
        let lt = match self.options.time_base {
            TimeBase::Simulation => self.last_log_time,
            TimeBase::Wall => now_ns(),
        };
        let line = InputLine {
            data: input_to_text(input),
        };
        self.write(self.channels.inputs, lt, &line)
    }

    /// Writes the summary and footer. Idempotent; an error if recording had failed.
    pub fn finish_file(&mut self) -> Result<(), RecordError> {
        if let Some(m) = &self.failed {
            return Err(RecordError::Stopped {
                path: self.path.clone(),
                message: m.clone(),
            });
        }
        if let Some(mut w) = self.writer.take() {
            let r = w
                .finish()
                .and_then(|_| w.into_inner().flush().map_err(mcap::McapError::from));
            if let Err(source) = r {
                self.failed = Some(source.to_string());
                return Err(RecordError::Write {
                    path: self.path.clone(),
                    source,
                });
            }
            self.write_bag_metadata()?;
        }
        Ok(())
    }
}

fn due(last: &mut Option<f64>, t: f64, period: f64) -> bool {
    // Half a microsecond of slack so a rate that divides the step rate stays exact.
    let d = last.is_none_or(|l| t < l || t - l >= period - 1e-6);
    if d {
        *last = Some(t);
    }
    d
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Err(e) = self.finish_file()
            && self.failed.is_none()
        {
            log::error!("{e}");
        }
    }
}

impl Sink for Recorder {
    fn name(&self) -> &'static str {
        "mcap"
    }
    fn publish(&mut self, frame: &Frame, status: &Status) -> Result<(), SinkError> {
        // After a failure the simulation goes on without the recording.
        unless_failed("mcap", self.failed.is_some(), || self.record(frame, status))
    }
    fn applied(&mut self, input: &Input) {
        if self.failed.is_none()
            && let Err(e) = self.record_input(input)
        {
            log::error!("{e}");
        }
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        self.finish_file().map_err(sink_err)
    }
    fn failure(&self) -> Option<String> {
        self.failed
            .as_ref()
            .map(|m| format!("recording to {} stopped: {m}", self.path.display()))
    }
}

fn sink_err(e: RecordError) -> SinkError {
    SinkError::new("mcap", e)
}

/// One input as a line of words; floats in Rust's shortest round-trip form, so
/// [`input_from_text`] gives back the same bits.
pub fn input_to_text(input: &Input) -> String {
    match *input {
        Input::Manual { speed, jitter } => format!("manual {speed} {jitter}"),
        Input::Music => "music".into(),
        Input::Note {
            pitch,
            loudness,
            duration,
        } => match pitch {
            Some(p) => format!("note {p} {loudness} {duration}"),
            None => format!("rest {loudness} {duration}"),
        },
        Input::Pause => "pause".into(),
        Input::Resume => "resume".into(),
        Input::Step => "step".into(),
        Input::Reset => "reset".into(),
        Input::SetIterations(n) => format!("iterations {n}"),
        Input::SetSubsteps(n) => format!("substeps {n}"),
        Input::SetPublishRate(hz) => format!("points_rate {hz}"),
        Input::SetEffects(EffectRate::Substep) => "effects substep".into(),
        Input::SetEffects(EffectRate::Step) => "effects step".into(),
        Input::SetTargetError(Some(t)) => format!("target_error {t}"),
        Input::SetTargetError(None) => "target_error none".into(),
        Input::SetOverRelaxation(w) => format!("over_relaxation {w}"),
    }
}

/// A line that [`input_from_text`] cannot read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum InputTextError {
    /// Fewer words than the input takes.
    #[error("{line:?}: missing argument {index}")]
    MissingArgument {
        /// The line.
        line: String,
        /// The argument (1 for the first after the input's name).
        index: usize,
    },
    /// Another number of words than the input takes.
    #[error("{line:?}: expected {words} words")]
    WordCount {
        /// The line.
        line: String,
        /// The words the input takes, its name included.
        words: usize,
    },
    /// An argument that is not a number.
    #[error("{line:?}: {source}")]
    BadFloat {
        /// The line.
        line: String,
        /// Why it does not parse.
        #[source]
        source: std::num::ParseFloatError,
    },
    /// An argument that is not a whole number.
    #[error("{line:?}: {source}")]
    BadInteger {
        /// The line.
        line: String,
        /// Why it does not parse.
        #[source]
        source: std::num::ParseIntError,
    },
    /// No input of that name.
    #[error("unknown input {line:?}")]
    Unknown {
        /// The line.
        line: String,
    },
}

/// Parses a line written by [`input_to_text`].
pub fn input_from_text(line: &str) -> Result<Input, InputTextError> {
    let w: Vec<&str> = line.split_whitespace().collect();
    let bad_float = |source| InputTextError::BadFloat {
        line: line.into(),
        source,
    };
    let f = |i: usize| -> Result<f32, InputTextError> {
        w.get(i)
            .ok_or_else(|| InputTextError::MissingArgument {
                line: line.into(),
                index: i,
            })?
            .parse::<f32>()
            .map_err(bad_float)
    };
    let n = |k: usize| {
        if w.len() == k {
            Ok(())
        } else {
            Err(InputTextError::WordCount {
                line: line.into(),
                words: k,
            })
        }
    };
    Ok(match w.first().copied() {
        Some("manual") => {
            n(3)?;
            Input::Manual {
                speed: f(1)?,
                jitter: f(2)?,
            }
        }
        Some("music") => Input::Music,
        Some("note") => {
            n(4)?;
            Input::Note {
                pitch: Some(f(1)?),
                loudness: f(2)?,
                duration: f(3)?,
            }
        }
        Some("rest") => {
            n(3)?;
            Input::Note {
                pitch: None,
                loudness: f(1)?,
                duration: f(2)?,
            }
        }
        Some("pause") => Input::Pause,
        Some("resume") => Input::Resume,
        Some("step") => Input::Step,
        Some("reset") => Input::Reset,
        Some("iterations") => {
            n(2)?;
            Input::SetIterations(w[1].parse().map_err(|source| InputTextError::BadInteger {
                line: line.into(),
                source,
            })?)
        }
        Some("substeps") => {
            n(2)?;
            Input::SetSubsteps(w[1].parse().map_err(|source| InputTextError::BadInteger {
                line: line.into(),
                source,
            })?)
        }
        Some("points_rate") => {
            n(2)?;
            Input::SetPublishRate(w[1].parse().map_err(bad_float)?)
        }
        Some("effects") => {
            n(2)?;
            match w[1] {
                "substep" => Input::SetEffects(EffectRate::Substep),
                "step" => Input::SetEffects(EffectRate::Step),
                _ => return Err(InputTextError::Unknown { line: line.into() }),
            }
        }
        Some("target_error") => {
            n(2)?;
            Input::SetTargetError(match w[1] {
                "none" => None,
                _ => Some(f(1)?),
            })
        }
        Some("over_relaxation") => {
            n(2)?;
            Input::SetOverRelaxation(f(1)?)
        }
        _ => return Err(InputTextError::Unknown { line: line.into() }),
    })
}

/// A recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// A directory that is not a bag of one MCAP file.
    #[error(transparent)]
    Bag(#[from] bag::BagError),
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not an MCAP file at all.
    #[error("{path} is not an MCAP file (no MCAP magic at its start)")]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// MCAP, but not a ROS 2 recording.
    #[error("{path} has profile {profile:?}, not \"ros2\": not a ROS 2 recording")]
    WrongProfile {
        /// The file.
        path: PathBuf,
        /// Its profile.
        profile: String,
    },
    /// Damaged before any message could be read.
    #[error("{path} is damaged: {message}")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        message: String,
    },
    /// No `/fountain/...` topics.
    #[error("{path} has no fountain topics (topics: {topics})")]
    NoFountainTopics {
        /// The file.
        path: PathBuf,
        /// The topics it has.
        topics: String,
    },
    /// No message on the topic a reader needs.
    #[error("{path} has no {topic} messages (topics: {topics})")]
    MissingTopic {
        /// The file.
        path: PathBuf,
        /// The topic wanted.
        topic: String,
        /// The topics it has.
        topics: String,
    },
    /// A message that cannot be decoded, or does not hold what its topic should.
    #[error("{path}: the {topic} message of frame {sequence} cannot be read: {source}")]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its frame index (MCAP sequence).
        sequence: u32,
        /// What is wrong with it.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// One recorded message.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedMessage {
    /// Topic name.
    pub topic: String,
    /// Type, `package/msg/Name`.
    pub type_name: String,
    /// Frame index (see the module docs).
    pub sequence: u32,
    /// Log time, ns.
    pub log_time: u64,
    /// The CDR bytes.
    pub data: Vec<u8>,
}

/// A recording read back whole, tolerating a missing summary (a killed recorder).
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// The `fountain` metadata (scene, seed, ...); empty if the file has none.
    pub metadata: BTreeMap<String, String>,
    /// Every message, in file order.
    pub messages: Vec<RecordedMessage>,
    /// Whether the file ended without its summary and footer (it was not finished).
    pub unfinished: bool,
    /// The file's length, bytes.
    pub file_len: u64,
    /// What the summary section says, for a finished file.
    pub summary: Option<SummaryCounts>,
    /// The codecs of the chunks read, as MCAP names them (`zstd`, `lz4`, `""` for none).
    pub chunk_compression: BTreeSet<String>,
    /// The damaged chunk reading stopped at (a bad CRC, a length its chunk cannot hold, an
    /// undecodable record), named by index and offset; the messages before it are kept.
    pub damage: Option<String>,
}

/// The statistics of a finished file's summary section.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SummaryCounts {
    /// Messages in the file.
    pub messages: u64,
    /// Chunks in the file.
    pub chunks: u32,
    /// Channels in the file.
    pub channels: u32,
}

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Why a record (or a chunk) cannot be read: what [`Recording::damage`] says after where.
#[derive(Debug, thiserror::Error)]
enum Damage {
    #[error("record too short ({have} bytes where {need} are needed)")]
    TooShort { have: usize, need: usize },
    #[error("record too short for the {0} length")]
    NoLength(&'static str),
    #[error("the {what} length says {says} bytes where the record holds {holds}")]
    Length {
        what: &'static str,
        says: usize,
        holds: usize,
    },
    #[error("a schema with the invalid id 0")]
    SchemaZero,
    #[error("channel {channel} names schema {schema}, which is not defined")]
    NoSchema { channel: u16, schema: u16 },
    #[error("a message on channel {0}, which is not defined")]
    NoChannel(u16),
    #[error("not a chunk")]
    NotChunk,
    #[error("it says it holds {0} bytes, above the limit of {limit}", limit = crate::limits::MAX_MCAP_RECORD_BYTES)]
    ChunkTooBig(u64),
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
}

/// Schemas and channels seen so far, to name each message's topic and type.
#[derive(Default)]
struct Links {
    schemas: std::collections::HashMap<u16, String>,
    channels: std::collections::HashMap<u16, (String, String)>,
}

impl Links {
    /// Takes a schema or channel in; turns a message into a [`RecordedMessage`].
    fn take(
        &mut self,
        record: mcap::records::Record<'_>,
    ) -> Result<Option<RecordedMessage>, Damage> {
        use mcap::records::Record;
        match record {
            Record::Schema { header, .. } => {
                if header.id == 0 {
                    return Err(Damage::SchemaZero);
                }
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let ty = match c.schema_id {
                    0 => String::new(),
                    id => self.schemas.get(&id).cloned().ok_or(Damage::NoSchema {
                        channel: c.id,
                        schema: id,
                    })?,
                };
                self.channels.insert(c.id, (c.topic, ty));
            }
            Record::Message { header, data } => {
                let (topic, ty) = self
                    .channels
                    .get(&header.channel_id)
                    .ok_or(Damage::NoChannel(header.channel_id))?;
                return Ok(Some(RecordedMessage {
                    topic: topic.clone(),
                    type_name: ty.clone(),
                    sequence: header.sequence,
                    log_time: header.log_time,
                    data: data.into_owned(),
                }));
            }
            _ => {}
        }
        Ok(None)
    }
}

/// Checks that every length prefix in a record's fixed layout fits in the record, so the
/// parser never reserves memory for a string the record cannot hold.
fn check_layout(opcode: u8, body: &[u8]) -> Result<(), Damage> {
    use mcap::records::op;
    struct Cursor<'a>(&'a [u8]);
    impl Cursor<'_> {
        fn skip(&mut self, n: usize) -> Result<(), Damage> {
            if self.0.len() < n {
                return Err(Damage::TooShort {
                    have: self.0.len(),
                    need: n,
                });
            }
            self.0 = &self.0[n..];
            Ok(())
        }
        fn prefixed(&mut self, what: &'static str) -> Result<usize, Damage> {
            let Some(b) = self.0.get(..4) else {
                return Err(Damage::NoLength(what));
            };
            let n = u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize;
            self.0 = &self.0[4..];
            if n > self.0.len() {
                return Err(Damage::Length {
                    what,
                    says: n,
                    holds: self.0.len(),
                });
            }
            Ok(n)
        }
        fn string(&mut self, what: &'static str) -> Result<(), Damage> {
            let n = self.prefixed(what)?;
            self.0 = &self.0[n..];
            Ok(())
        }
        fn map(&mut self, what: &'static str) -> Result<(), Damage> {
            let n = self.prefixed(what)?;
            let mut m = Cursor(&self.0[..n]);
            while !m.0.is_empty() {
                m.string(what)?;
                m.string(what)?;
            }
            self.0 = &self.0[n..];
            Ok(())
        }
    }
    let mut c = Cursor(body);
    match opcode {
        op::HEADER => {
            c.string("profile")?;
            c.string("library")
        }
        op::SCHEMA => {
            c.skip(2)?;
            c.string("schema name")?;
            c.string("schema encoding")?;
            c.string("schema data")
        }
        op::CHANNEL => {
            c.skip(4)?;
            c.string("topic")?;
            c.string("message encoding")?;
            c.map("channel metadata")
        }
        op::MESSAGE => c.skip(22),
        op::METADATA => {
            c.string("metadata name")?;
            c.map("metadata")
        }
        op::CHUNK => {
            c.skip(8 + 8 + 8 + 4)?;
            c.string("compression name")?;
            c.skip(8)
        }
        _ => Ok(()),
    }
}

/// Reads one chunk record (opcode, length and body): checks its sizes and its CRC before
/// taking any of its records, and returns its codec and messages.
fn read_chunk(record: &[u8], links: &mut Links) -> Result<(String, Vec<RecordedMessage>), Damage> {
    use crate::limits::MAX_MCAP_RECORD_BYTES;
    use mcap::records::{Record, op};
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let body = &record[9..];
    check_layout(op::CHUNK, body)?;
    let header = match mcap::parse_record(op::CHUNK, body) {
        Ok(Record::Chunk { header, .. }) => header,
        Ok(_) => return Err(Damage::NotChunk),
        Err(e) => return Err(e.into()),
    };
    if header.uncompressed_size > MAX_MCAP_RECORD_BYTES as u64 {
        return Err(Damage::ChunkTooBig(header.uncompressed_size));
    }
    // A record in the chunk can be no longer than the chunk's contents; the chunk record
    // itself is at most what the file holds.
    let limit = (header.uncompressed_size as usize).max(record.len());
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_emit_chunks(false)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut src = record;
    let mut messages = Vec::new();
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(src.len());
                reader.insert(n).copy_from_slice(&src[..n]);
                reader.notify_read(n);
                src = &src[n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                check_layout(opcode, data)?;
                let rec = mcap::parse_record(opcode, data)?;
                if let Some(m) = links.take(rec)? {
                    messages.push(m);
                }
            }
        }
    }
    Ok((header.compression, messages))
}

impl Recording {
    /// Reads `path` by scanning it from the start (so a crashed file reads up to its last
    /// complete chunk). A file that does not start with the MCAP magic is refused before
    /// the rest is read, and a file longer than half this machine's memory is refused
    /// (a recording is held in memory whole).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        use std::io::Read;
        // A bag directory stands for its MCAP file.
        let path = bag::mcap_of(path.as_ref())?;
        let io = |source| ReadError::Io {
            path: path.clone(),
            source,
        };
        let mut head = Vec::with_capacity(MAGIC.len());
        std::fs::File::open(&path)
            .map_err(io)?
            .take(MAGIC.len() as u64)
            .read_to_end(&mut head)
            .map_err(io)?;
        if head != MAGIC {
            return Err(ReadError::NotMcap { path });
        }
        let limit = crate::limits::machine_memory().unwrap_or(8 << 30) / 2;
        let buf =
            crate::limits::read_bounded(&path, limit, "a recording (half this machine's memory)")
                .map_err(io)?;
        Self::parse(&buf, &path)
    }

    /// Reads a recording from bytes; `path` is for messages.
    ///
    /// Every record's length is checked against what the file (or, inside a chunk, what the
    /// chunk) holds and against [`MAX_MCAP_RECORD_BYTES`](crate::limits::MAX_MCAP_RECORD_BYTES)
    /// before anything is allocated for it, and every chunk's CRC is checked before its
    /// messages are taken. Reading stops at the first torn record (a killed recorder:
    /// [`unfinished`](Self::unfinished)) or damaged chunk ([`damage`](Self::damage) names it);
    /// the messages before it are kept.
    pub fn parse(buf: &[u8], path: &Path) -> Result<Self, ReadError> {
        use mcap::records::{Record, op};
        let path = path.to_path_buf();
        if buf.len() < MAGIC.len() || &buf[..MAGIC.len()] != MAGIC {
            return Err(ReadError::NotMcap { path });
        }
        let mut out = Recording {
            file_len: buf.len() as u64,
            unfinished: true,
            ..Default::default()
        };
        let mut links = Links::default();
        let mut saw_header = false;
        let mut chunk_no = 0u32;
        let mut stats = None;
        let mut pos = MAGIC.len();
        let stop: Option<String> = loop {
            let rest = &buf[pos..];
            if rest.is_empty() {
                break None;
            }
            if rest.len() < 9 {
                break Some(format!("torn record at byte {pos}"));
            }
            let opcode = rest[0];
            let len = u64::from_le_bytes(rest[1..9].try_into().expect("8 bytes"));
            if len > (rest.len() - 9) as u64 {
                break Some(format!(
                    "torn record at byte {pos}: its length {len} runs past the end of the file"
                ));
            }
            let body = &rest[9..9 + len as usize];
            let next = pos + 9 + len as usize;
            if !saw_header && opcode != op::HEADER {
                break Some(format!(
                    "the first record (opcode {opcode:#04x}) is not a header"
                ));
            }
            match opcode {
                op::CHUNK => {
                    let at = pos;
                    match read_chunk(&rest[..9 + len as usize], &mut links) {
                        Ok((compression, messages)) => {
                            out.chunk_compression.insert(compression);
                            out.messages.extend(messages);
                        }
                        Err(e) => {
                            out.damage =
                                Some(format!("chunk {chunk_no} (at byte {at}) is damaged: {e}"));
                            break None;
                        }
                    }
                    chunk_no += 1;
                }
                op::FOOTER => {
                    out.unfinished = &buf[next..] != MAGIC;
                    break None;
                }
                op::HEADER
                | op::SCHEMA
                | op::CHANNEL
                | op::MESSAGE
                | op::METADATA
                | op::STATISTICS => {
                    let rec = match check_layout(opcode, body)
                        .and_then(|()| Ok(mcap::parse_record(opcode, body)?))
                    {
                        Ok(r) => r,
                        Err(e) => break Some(format!("the record at byte {pos} is damaged: {e}")),
                    };
                    match rec {
                        Record::Header(h) => {
                            saw_header = true;
                            if h.profile != "ros2" {
                                return Err(ReadError::WrongProfile {
                                    path,
                                    profile: h.profile,
                                });
                            }
                        }
                        Record::Metadata(m) if m.name == METADATA_NAME => out.metadata = m.metadata,
                        Record::Statistics(st) => stats = Some(st),
                        r => match links.take(r) {
                            Ok(Some(m)) => out.messages.push(m),
                            Ok(None) => {}
                            Err(e) => {
                                break Some(format!("the record at byte {pos} is damaged: {e}"));
                            }
                        },
                    }
                }
                // Indexes, attachments, the summary offsets: nothing a reader here needs.
                _ => {}
            }
            pos = next;
        };
        if !saw_header {
            return Err(ReadError::Damaged {
                path,
                message: stop.unwrap_or_else(|| "no header record".into()),
            });
        }
        if let Some(why) = stop {
            log::debug!("{}: scan stopped: {why}", path.display());
            // A torn record is where a killed recorder stopped; anything else is damage.
            if !why.starts_with("torn record") {
                out.damage = Some(why);
            }
        }
        if out.damage.is_some() {
            out.unfinished = true;
        }
        if !out.unfinished {
            out.summary = stats.map(|st| SummaryCounts {
                messages: st.message_count,
                chunks: st.chunk_count,
                channels: st.channel_count,
            });
        }
        Ok(out)
    }

    /// Fails unless the recording has topics under the fountain prefix.
    pub fn require_fountain_topics(&self, path: &Path) -> Result<(), ReadError> {
        let prefix = self.prefix();
        if self
            .messages
            .iter()
            .any(|m| m.topic.starts_with(&format!("{prefix}/")))
        {
            return Ok(());
        }
        if let Some(damage) = &self.damage {
            // Nothing readable came before the damage: say what is damaged, not what is
            // missing.
            return Err(ReadError::Damaged {
                path: path.to_path_buf(),
                message: damage.clone(),
            });
        }
        let topics: std::collections::BTreeSet<&str> =
            self.messages.iter().map(|m| m.topic.as_str()).collect();
        Err(ReadError::NoFountainTopics {
            path: path.to_path_buf(),
            topics: if topics.is_empty() {
                "none".into()
            } else {
                topics.into_iter().collect::<Vec<_>>().join(", ")
            },
        })
    }

    /// The messages of `topic`, in file order; an error naming the recorded topics if
    /// there are none.
    pub fn require_topic(
        &self,
        topic: &str,
        path: &Path,
    ) -> Result<Vec<&RecordedMessage>, ReadError> {
        let found: Vec<&RecordedMessage> =
            self.messages.iter().filter(|m| m.topic == topic).collect();
        if !found.is_empty() {
            return Ok(found);
        }
        let topics = self.topics();
        Err(ReadError::MissingTopic {
            path: path.to_path_buf(),
            topic: topic.into(),
            topics: if topics.is_empty() {
                "none".into()
            } else {
                topics.into_keys().collect::<Vec<_>>().join(", ")
            },
        })
    }

    /// Decodes every message of `topic` as `M`, with its frame index; an error names the
    /// first that does not decode.
    pub fn decode_topic<M: for<'de> Deserialize<'de>>(
        &self,
        topic: &str,
        path: &Path,
    ) -> Result<Vec<(u32, M)>, ReadError> {
        self.require_topic(topic, path)?
            .into_iter()
            .map(|m| {
                msgs::decode(&m.data)
                    .map(|d| (m.sequence, d))
                    .map_err(|e| ReadError::BadMessage {
                        path: path.to_path_buf(),
                        topic: topic.into(),
                        sequence: m.sequence,
                        source: e.into(),
                    })
            })
            .collect()
    }

    /// The recorded topic prefix (default `/fountain`).
    pub fn prefix(&self) -> String {
        self.metadata
            .get("topic_prefix")
            .cloned()
            .unwrap_or_else(|| "/fountain".into())
    }

    /// What a bag's `metadata.yaml` says of this recording as the MCAP file `file`
    /// (`fountain info --reindex`): every topic with a message, with the QoS profiles the
    /// node's publishers offer.
    pub fn bag_info(&self, file: String) -> BagInfo {
        let topics = self.topics();
        let start_ns = topics.values().map(|t| t.2).min().unwrap_or(0);
        let end = topics.values().map(|t| t.3).max().unwrap_or(0);
        BagInfo {
            file,
            topics: topics
                .into_iter()
                .map(|(name, (type_name, count, _, _))| {
                    let latched = type_name == msgs::type_name::<MarkerArray>();
                    BagTopic {
                        name,
                        type_name,
                        qos_yaml: qos_yaml(if latched { 1 } else { 2 }, latched),
                        count,
                    }
                })
                .collect(),
            start_ns,
            duration_ns: end.saturating_sub(start_ns),
        }
    }

    /// Per topic: type, message count, first and last log time.
    pub fn topics(&self) -> BTreeMap<String, (String, u64, u64, u64)> {
        let mut t: BTreeMap<String, (String, u64, u64, u64)> = BTreeMap::new();
        for m in &self.messages {
            let e = t
                .entry(m.topic.clone())
                .or_insert((m.type_name.clone(), 0, u64::MAX, 0));
            e.1 += 1;
            e.2 = e.2.min(m.log_time);
            e.3 = e.3.max(m.log_time);
        }
        t
    }
}

/// A frame of a re-simulation differed from the recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// Frame index.
    pub frame: u32,
    /// Topic.
    pub topic: String,
    /// What differed.
    pub detail: String,
}

/// What a re-simulation checked.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ResimReport {
    /// Frames stepped.
    pub frames: u32,
    /// Inputs applied.
    pub inputs: u32,
    /// Density messages compared (all identical unless `divergence`).
    pub density_checked: u32,
    /// Point clouds compared.
    pub points_checked: u32,
    /// The first difference, if any.
    pub divergence: Option<Divergence>,
}

/// Re-simulation could not start.
#[derive(Debug, thiserror::Error)]
pub enum ResimError {
    /// The recording lacks what re-simulation needs.
    #[error("the recording cannot be re-simulated: {0}")]
    Missing(String),
    /// A recorded input message that does not decode.
    #[error("the recording cannot be re-simulated: bad input message: {0}")]
    InputMessage(#[source] msgs::CdrError),
    /// A recorded input line that does not parse.
    #[error("the recording cannot be re-simulated: {0}")]
    Input(#[from] InputTextError),
    /// The recorded scene is invalid.
    #[error("the recorded scene: {0}")]
    Scene(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// The recording ran on an implementation of the neighbour sums this CPU lacks.
    #[error(
        "the recording ran on the {recorded:?} neighbour sums, which this CPU does not have \
         (it has {}): they sum in another order, so its frames cannot be reproduced bit for \
         bit here; re-simulate it on a machine with {recorded:?}",
        available.join(", ")
    )]
    Path {
        /// The recorded `simd_path`.
        recorded: String,
        /// The paths this CPU has.
        available: Vec<&'static str>,
    },
}

/// Rebuilds the world from the recorded scene and seed, applies the recorded inputs before
/// the frames they were recorded before, and compares every recorded `/fountain/density`
/// (deterministic fields, bitwise) and `/fountain/points` (CDR bytes) frame. Stops at the
/// first divergence.
pub fn resimulate(rec: &Recording) -> Result<ResimReport, ResimError> {
    use crate::node::{MockClock, Node, NodeOptions};
    let md = |k: &str| {
        rec.metadata
            .get(k)
            .ok_or_else(|| ResimError::Missing(format!("no {k:?} in the fountain metadata")))
    };
    let text = md("scene")?;
    let seed: u64 = md("seed")?
        .parse()
        .map_err(|e| ResimError::Missing(format!("bad seed: {e}")))?;
    let decimation: usize = md("decimation")?
        .parse()
        .map_err(|e| ResimError::Missing(format!("bad decimation: {e}")))?;
    let prefix = rec.prefix();
    let mut scene =
        crate::config::parse_recorded_scene(text).map_err(|e| ResimError::Scene(e.into()))?;
    scene.sim.seed = seed;
    // A recording from before the key existed ran on the fastest path of its machine.
    let path = match rec.metadata.get("simd_path") {
        None => SimdPath::detect(),
        Some(name) => SimdPath::available_named(name).ok_or_else(|| ResimError::Path {
            recorded: name.clone(),
            available: SimdPath::available_names(),
        })?,
    };
    let world = World::new(scene.sim)
        .map_err(|e| ResimError::Scene(e.into()))?
        .with_simd_path(path);
    let mut options = NodeOptions {
        music: scene.music,
        ..NodeOptions::default()
    };
    options.pacing.real_time = false;
    let mut node = Node::new(world, MockClock::default(), options);

    let (points_t, density_t, inputs_t) = (
        format!("{prefix}/points"),
        format!("{prefix}/density"),
        format!("{prefix}/inputs"),
    );
    let mut inputs: BTreeMap<u32, Vec<Input>> = BTreeMap::new();
    let mut density: BTreeMap<u32, &[u8]> = BTreeMap::new();
    let mut points: BTreeMap<u32, &[u8]> = BTreeMap::new();
    for m in &rec.messages {
        if m.topic == inputs_t {
            let line: InputLine = msgs::decode(&m.data).map_err(ResimError::InputMessage)?;
            let i = input_from_text(&line.data)?;
            inputs.entry(m.sequence).or_default().push(i);
        } else if m.topic == density_t {
            density.insert(m.sequence, &m.data);
        } else if m.topic == points_t {
            points.insert(m.sequence, &m.data);
        }
    }
    let last = density.keys().chain(points.keys()).max().copied();
    let Some(last) = last else {
        return Err(ResimError::Missing("no recorded frames".into()));
    };
    // Every frame has its density message, so the frames to step are bounded by what the
    // recording holds: a frame index past them is a gap or a forged sequence, not a
    // reason to step for hours.
    if let Some(gap) = (0..=last).find(|f| !density.contains_key(f)) {
        return Err(ResimError::Missing(format!(
            "{density_t} has no message for frame {gap}, but the recording goes on to frame {last} \
             ({} density messages)",
            density.len()
        )));
    }
    let mut report = ResimReport::default();
    let diverge = |report: &mut ResimReport, frame, topic: &str, detail: String| {
        report.divergence = Some(Divergence {
            frame,
            topic: topic.into(),
            detail,
        });
    };
    for f in 0..=last {
        for i in inputs.get(&f).into_iter().flatten() {
            node.apply(*i);
            report.inputs += 1;
        }
        node.step();
        report.frames += 1;
        let frame = node.frame();
        if let Some(bytes) = density.get(&f) {
            let want: DensityDiagnostics = match msgs::decode(bytes) {
                Ok(m) => m,
                Err(e) => {
                    diverge(&mut report, f, &density_t, format!("undecodable: {e}"));
                    return Ok(report);
                }
            };
            let got = density_message(frame, node.status(), want.header.clone());
            if let Some(d) = density_difference(&want, &got) {
                diverge(&mut report, f, &density_t, d);
                return Ok(report);
            }
            report.density_checked += 1;
        }
        if let Some(bytes) = points.get(&f) {
            let want: PointCloud2 = match msgs::decode(bytes) {
                Ok(m) => m,
                Err(e) => {
                    diverge(&mut report, f, &points_t, format!("undecodable: {e}"));
                    return Ok(report);
                }
            };
            let got = point_cloud(&frame.particles, decimation, want.header.clone());
            if got != want {
                let detail = if got.width != want.width {
                    format!("width {} recorded, {} re-simulated", want.width, got.width)
                } else {
                    let at = got
                        .data
                        .iter()
                        .zip(&want.data)
                        .position(|(a, b)| a != b)
                        .unwrap_or(0);
                    let p = at / 32;
                    format!(
                        "point {p} (byte {} of 32) differs: recorded {:02x?}, re-simulated {:02x?}",
                        at % 32,
                        &want.data[p * 32..(p * 32 + 32).min(want.data.len())],
                        &got.data[p * 32..(p * 32 + 32).min(got.data.len())],
                    )
                };
                diverge(&mut report, f, &points_t, detail);
                return Ok(report);
            }
            report.points_checked += 1;
        }
    }
    Ok(report)
}

/// The deterministic fields of two density messages, compared bitwise; `None` if equal.
/// Timing (`step_time`, `real_time_factor`) and transport counters are not compared.
fn density_difference(want: &DensityDiagnostics, got: &DensityDiagnostics) -> Option<String> {
    let f = [
        ("rest_density", want.rest_density, got.rest_density),
        ("mean_density", want.mean_density, got.mean_density),
        ("max_density", want.max_density, got.max_density),
        ("mean_error", want.mean_error, got.mean_error),
        ("max_error", want.max_error, got.max_error),
        ("pump_speed", want.pump_speed, got.pump_speed),
    ];
    if want.step != got.step {
        return Some(format!(
            "step {} recorded, {} re-simulated",
            want.step, got.step
        ));
    }
    if want.particle_count != got.particle_count || want.solver_iterations != got.solver_iterations
    {
        return Some(format!(
            "particles/iterations {}/{} recorded, {}/{} re-simulated",
            want.particle_count, want.solver_iterations, got.particle_count, got.solver_iterations
        ));
    }
    f.iter()
        .find(|(_, a, b)| a.to_bits() != b.to_bits())
        .map(|(n, a, b)| format!("{n} {a:?} recorded, {b:?} re-simulated"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_round_trip_through_text_bit_for_bit() {
        let all = [
            Input::Manual {
                speed: 1.0 / 3.0,
                jitter: 0.1,
            },
            Input::Music,
            Input::Note {
                pitch: Some(61.5),
                loudness: 0.7,
                duration: 0.25,
            },
            Input::Note {
                pitch: None,
                loudness: 0.0,
                duration: 0.0,
            },
            Input::Pause,
            Input::Resume,
            Input::Step,
            Input::Reset,
            Input::SetIterations(7),
            Input::SetSubsteps(3),
            Input::SetPublishRate(12.5),
            Input::SetEffects(EffectRate::Step),
            Input::SetEffects(EffectRate::Substep),
            Input::SetTargetError(Some(0.05)),
            Input::SetTargetError(Some(1.0 / 3.0)),
            Input::SetTargetError(None),
            Input::SetOverRelaxation(1.45),
            Input::SetOverRelaxation(1.0),
        ];
        for i in all {
            assert_eq!(input_from_text(&input_to_text(&i)), Ok(i));
        }
        assert!(input_from_text("manual 1").is_err());
        assert!(input_from_text("bogus").is_err());
        assert!(input_from_text("effects often").is_err());
        assert!(input_from_text("effects").is_err());
        assert!(input_from_text("substeps").is_err());
        assert!(input_from_text("substeps -1").is_err());
        assert!(input_from_text("substeps 2 3").is_err());
        assert!(input_from_text("target_error").is_err());
        assert!(input_from_text("target_error often").is_err());
        assert!(input_from_text("target_error 0.05 0.1").is_err());
        assert!(input_from_text("over_relaxation").is_err());
        assert!(input_from_text("over_relaxation much").is_err());
        assert!(input_from_text("over_relaxation 1.5 2").is_err());
    }
}
