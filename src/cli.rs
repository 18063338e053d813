//! The command line.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};
use fountain::transport::mcap::ChunkCompression;

/// Fountain: a Position Based Fluids musical fountain.
#[derive(Debug, Parser)]
#[command(name = "fountain", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Refuse a scene that would need more than this many particles' memory, before
    /// allocating it (default: half the machine's memory at 512 B a particle; the
    /// FOUNTAIN_MAX_PARTICLES environment variable sets it too).
    #[arg(long, global = true, value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..))]
    pub max_particles: Option<u64>,
}

/// A positive, finite number (a spacing, m).
fn positive_f32(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a positive number, got `{s}`")),
    }
}

/// Simulated seconds for a bench run: `0 < s ≤ 3600`.
fn bench_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v <= 3600.0 => Ok(v),
        _ => Err(format!("expected 0 < seconds ≤ 3600, got `{s}`")),
    }
}

/// A points rate: 0..=1000 Hz (0 = every step), as the node's `points.rate_hz`.
fn points_rate(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if (0.0..=1000.0).contains(&v) => Ok(v),
        _ => Err(format!("expected 0..=1000 Hz (0 = every step), got `{s}`")),
    }
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// The node: step a scene paced to real time and publish it on ROS 2.
    Run(RunArgs),
    /// Step a scene headless, as fast as possible, and write what it produced.
    Simulate(SimulateArgs),
    /// Measure the solver's speed.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Draw particles as a PNG, numbered PNGs or an animated GIF (headless).
    Render(RenderArgs),
    /// Plot the density per frame, the density error and the solver iterations as a PNG.
    Plot(PlotArgs),
    /// Play a music or voice source as notes (`--dry-run`: print them as JSON lines).
    Notes(NotesArgs),
    /// Republish a recording on ROS 2 and iceoryx2, or re-simulate it and check it bit for bit.
    Replay(ReplayArgs),
    /// Topics, message counts, duration, scene and seed of a recording.
    Info(InfoArgs),
}

#[derive(Debug, Args)]
pub struct NotesArgs {
    #[command(subcommand)]
    pub source: NotesSource,
    /// Print the notes as JSON lines, as fast as possible, instead of publishing them.
    #[arg(long, global = true)]
    pub dry_run: bool,
    /// Where to publish: `ros2` (/fountain/note), `iox2` (fountain/note, shared memory),
    /// or both (`ros2,iox2`).
    #[arg(
        long,
        global = true,
        value_enum,
        value_delimiter = ',',
        default_value = "ros2"
    )]
    pub transport: Vec<NoteTransportArg>,
    /// The node's iox2.prefix: notes go on `<prefix>/note` (with `--transport iox2`).
    #[arg(long, global = true, value_name = "PREFIX")]
    pub iox2_prefix: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum NoteTransportArg {
    /// ROS 2 topic `/fountain/note`.
    Ros2,
    /// iceoryx2 service `fountain/note`.
    Iox2,
}

#[derive(Debug, Subcommand)]
pub enum NotesSource {
    /// A standard MIDI file: the melody is the highest sounding note.
    Midi {
        /// The file (.mid).
        file: PathBuf,
        /// Play only this track (0-based; default: every track).
        #[arg(long)]
        track: Option<usize>,
    },
    /// A WAV file, or `-`: raw signed 16-bit little-endian mono PCM on standard input
    /// (`arecord -f S16_LE -r 16000 -c 1 | fountain notes audio -`).
    Audio(AudioArgs),
    /// A hand-written score: TOML with `[[notes]]` tables (time, pitch, loudness, duration).
    Score {
        /// The file (.toml).
        file: PathBuf,
    },
}

#[derive(Debug, Args)]
pub struct AudioArgs {
    /// The WAV file, or `-` for raw PCM on standard input.
    pub file: PathBuf,
    /// Sample rate of the raw PCM on standard input, Hz (a WAV file says its own).
    #[arg(long, default_value_t = 16000)]
    pub rate: u32,
    /// Analysis window, s (must hold two periods of --fmin).
    #[arg(long, default_value_t = 0.04)]
    pub window: f32,
    /// Hop between windows, s: one note per hop.
    #[arg(long, default_value_t = 0.01)]
    pub hop: f32,
    /// Lowest pitch looked for, Hz.
    #[arg(long, default_value_t = 60.0)]
    pub fmin: f32,
    /// Highest pitch looked for, Hz.
    #[arg(long, default_value_t = 1000.0)]
    pub fmax: f32,
    /// YIN threshold (lower: fewer, surer voiced windows).
    #[arg(long, default_value_t = 0.15)]
    pub threshold: f32,
    /// Windows quieter than this (RMS, dBFS) are rests.
    #[arg(long, default_value_t = -50.0, allow_negative_numbers = true)]
    pub silence_db: f32,
}

/// Recording options shared by `run` and `simulate`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Uncompressed bytes per MCAP chunk (a crash loses at most one chunk).
    #[arg(long, default_value_t = fountain::transport::mcap::DEFAULT_CHUNK_SIZE)]
    pub chunk_size: u64,
    /// Chunk compression: zstd (smallest), lz4 (faster), none (fastest). zstd takes
    /// ~45 ms to write a 96k-particle frame, longer than a 60 Hz frame lasts (README).
    #[arg(long, value_enum, default_value_t = ChunkCompression::Zstd)]
    pub compression: ChunkCompression,
    /// The same as `--compression none`.
    #[arg(long, conflicts_with = "compression")]
    pub no_compression: bool,
}

impl RecordArgs {
    /// The codec these flags ask for.
    pub fn chunk_compression(&self) -> ChunkCompression {
        if self.no_compression {
            ChunkCompression::None
        } else {
            self.compression
        }
    }
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording: an MCAP file or a rosbag2 bag directory.
    pub file: PathBuf,
    /// Re-simulate from the recorded scene, seed and inputs and compare every frame.
    #[arg(long)]
    pub resimulate: bool,
    /// Playback speed factor (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Start over at the end, until SIGINT/SIGTERM.
    #[arg(long = "loop")]
    pub looping: bool,
    /// Skip the first S seconds of the recording.
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// Only these topics, comma-separated (default: every recorded output; the recorded
    /// inputs are never republished).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Node settings for the publishers (ROS 2 domain, discovery range, depth; iceoryx2
    /// prefix), as for `fountain run`. Default: built-in defaults (127.0.0.1 only).
    #[arg(long, value_name = "FILE")]
    pub node_config: Option<PathBuf>,
    /// Before playing, wait until every republished ROS 2 topic has a subscriber.
    #[arg(long)]
    pub wait_for_subscribers: bool,
    /// Do not republish on iceoryx2 (iox2.enabled = false).
    #[arg(long)]
    pub no_iox2: bool,
    /// Override iox2.prefix (service names `<prefix>/particles`, ...).
    #[arg(long, value_name = "PREFIX")]
    pub iox2_prefix: Option<String>,
    /// Show the replay in the web view (the controls are off: a recording takes no
    /// inputs).
    #[command(flatten)]
    pub web: WebArgs,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The recording: an MCAP file or a rosbag2 bag directory.
    pub file: PathBuf,
    /// Also print the recorded scene text.
    #[arg(long)]
    pub scene: bool,
    /// Rewrite a bag directory's metadata.yaml from what its MCAP file holds (after a
    /// crash; as `ros2 bag reindex`).
    #[arg(long)]
    pub reindex: bool,
}

/// Options every command that builds a world shares.
#[derive(Debug, Args)]
pub struct WorldArgs {
    /// Scene file (TOML; see config/).
    #[arg(long, default_value = "config/fountain.toml")]
    pub scene: PathBuf,
    /// Override the scene's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: Option<u32>,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    /// Steps to take.
    #[arg(long)]
    pub steps: u64,
    /// Write one CSV row of diagnostics per step.
    #[arg(long, value_name = "FILE.csv")]
    pub diagnostics: Option<PathBuf>,
    /// Write the final positions as little-endian f32 triples in particle-id order.
    #[arg(long, value_name = "FILE")]
    pub positions: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Quality preset: fast, balanced or accurate (substeps and iterations; overrides
    /// the scene's).
    #[arg(long)]
    pub quality: Option<fountain::sim::Quality>,
    /// Pace to real time (one step per `time.dt` of wall time) and let the real-time
    /// governor lower the solver iterations when a step overruns and raise them again
    /// with slack; the diagnostics CSV's `iterations` column shows its choice.
    #[arg(long)]
    pub governor: bool,
    /// The fewest iterations the governor may go down to.
    #[arg(long, default_value_t = 1, requires = "governor",
          value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub governor_floor: u32,
    /// Record every step to this MCAP file (simulation-time stamps).
    #[arg(long, short = 'o', value_name = "FILE.mcap")]
    pub output: Option<PathBuf>,
    /// `/fountain/points` rate in the recording, simulated Hz (0 = every step).
    #[arg(long, default_value_t = 0.0, value_parser = points_rate)]
    pub points_rate: f64,
    #[command(flatten)]
    pub record: RecordArgs,
    /// Exit with an error (status 1) if any step blew up: velocities clamped at the
    /// substep cap's speed limit, or a density beyond 3 ρ0 (without it: a warning).
    #[arg(long)]
    pub strict: bool,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Particle-steps per second and time per stage, at each thread count.
    Step(BenchStepArgs),
    /// Dam break against Martin & Moyce (1952): surge front Z = x/a over T = t·√(2g/a).
    Dambreak(BenchDambreakArgs),
    /// Speed against accuracy: sweep iterations, time step and spacing; cost, errors and
    /// the Pareto front (trade.csv, trade.md, trade.png), and what each effect costs.
    Trade(BenchTradeArgs),
    /// Convergence to physics: a resting column, the 6 and 10 m/s jets, the dam break
    /// and a closed box's energy, as iterations rise, the substep shrinks and the spacing
    /// shrinks, each against its physical reference (converge.md in --out).
    Converge(BenchConvergeArgs),
    /// The node's own loop as fast as possible, with ROS 2 and iceoryx2 publishing (points
    /// at 30 Hz): real-time factor, frames/s, the stages' and the sinks' shares of the
    /// loop, memory per particle (realtime.md in --out).
    Realtime(BenchRealtimeArgs),
}

#[derive(Debug, Args)]
pub struct BenchRealtimeArgs {
    /// Scenes to run, one after the other.
    #[arg(long = "scene", default_values = ["config/fountain.toml"])]
    pub scenes: Vec<PathBuf>,
    /// Simulated seconds per scene.
    #[arg(long, default_value_t = 10.0, value_parser = bench_seconds)]
    pub seconds: f64,
    /// Directory for realtime.md (created if missing).
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Leave ROS 2 off (only the loop and iceoryx2).
    #[arg(long)]
    pub no_ros2: bool,
    /// Leave iceoryx2 off.
    #[arg(long)]
    pub no_iox2: bool,
    /// Also serve the web view (on 127.0.0.1, a free port) with one reader attached that
    /// counts the frames it receives, as a page that draws nothing.
    #[arg(long)]
    pub web_client: bool,
    /// Worker threads (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: Option<u32>,
}

#[derive(Debug, Args)]
pub struct BenchConvergeArgs {
    /// Directory for converge.md (created if missing).
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Only the ends of each axis (1 and 16 iterations, 2 and 8 substeps, spacing 0.05).
    #[arg(long)]
    pub quick: bool,
}

#[derive(Debug, Args)]
pub struct BenchTradeArgs {
    /// Scene to sweep: a fountain (observable: jet height) or, with the pump off, a dam
    /// break (observable: surge front).
    #[arg(long, default_value = "config/fountain_small.toml")]
    pub scene: PathBuf,
    /// Directory for trade.csv, trade.md, trade.png (created if missing).
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Constraint iterations to sweep.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16")]
    pub iterations: Vec<u32>,
    /// Substep rates to sweep, Hz (the time step is 1/rate).
    #[arg(long, value_delimiter = ',', default_value = "240,120,60,30")]
    pub rates: Vec<u32>,
    /// Particle spacings to sweep, m.
    #[arg(long, value_delimiter = ',', default_value = "0.2,0.14,0.1", value_parser = positive_f32)]
    pub spacings: Vec<f32>,
    /// Simulated seconds per run (default: 1 for a fountain, 0.75 for a dam break).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Skip the cost of each effect.
    #[arg(long)]
    pub no_effects: bool,
    /// Runs per point; the fastest is kept (the machine may be shared). The effects'
    /// costs always take the fastest of at least 3.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=20))]
    pub repeat: u32,
}

#[derive(Debug, Args)]
pub struct BenchDambreakArgs {
    /// The dam-break scene (its first block is the column, a wide and 2a high).
    #[arg(long, default_value = "config/dam_break.toml")]
    pub scene: PathBuf,
    /// Directory for dambreak.csv (created if missing).
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Frames (steps) to simulate; 50 frames of 1/60 s reach T = 3.7 for a = 1 m.
    #[arg(long, default_value_t = 50)]
    pub frames: u64,
    /// Solver iterations to compare (at the scene's spacing).
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8")]
    pub iterations: Vec<u32>,
    /// Particle spacings to compare, m (at the scene's iterations).
    #[arg(long, value_delimiter = ',', default_value = "0.1,0.075,0.05", value_parser = positive_f32)]
    pub spacings: Vec<f32>,
}

#[derive(Debug, Args)]
pub struct BenchStepArgs {
    /// Scenes to measure.
    #[arg(long = "scene", default_values = ["config/falling_cube.toml", "config/fountain.toml"])]
    pub scenes: Vec<PathBuf>,
    /// Thread counts to measure at.
    #[arg(long, value_delimiter = ',', default_value = "1,2",
          value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: Vec<u32>,
    /// Untimed steps before measuring (lets the scene settle).
    #[arg(long, default_value_t = 10)]
    pub warmup: u64,
    /// Timed steps.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: u64,
    /// Override the constraint iterations.
    #[arg(long)]
    pub iterations: Option<u32>,
    /// Implementations of the neighbour sums to measure: `native` (the fastest this CPU
    /// has) and/or `portable`.
    #[arg(long, value_delimiter = ',', default_value = "native,portable")]
    pub paths: Vec<PathChoice>,
}

/// An implementation of the neighbour sums, as the command line names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PathChoice {
    /// The fastest this CPU supports (AVX-512 where present).
    Native,
    /// The portable scalar loops.
    Portable,
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["scene", "mcap"])))]
pub struct RenderArgs {
    /// Simulate this scene (TOML; see config/) and draw its frames.
    #[arg(long, requires = "steps")]
    pub scene: Option<PathBuf>,
    /// Steps to simulate; frame K is the state after step K (0-based).
    #[arg(long, requires = "scene", value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: Option<u64>,
    /// Draw the /fountain/points clouds of a recording instead (from `simulate -o` or
    /// `run --record`; an MCAP file or a bag directory).
    #[arg(long, value_name = "FILE.mcap|DIR")]
    pub mcap: Option<PathBuf>,
    /// Override the scene's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: one per core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub threads: Option<u32>,
    /// Draw only the frame of step K (default: the last frame).
    #[arg(long, value_name = "K", conflicts_with = "every")]
    pub frame: Option<u64>,
    /// Draw every K-th frame (steps 0, K, 2K, ...): to numbered PNGs in a folder or one GIF.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    pub every: Option<u64>,
    /// Image size, pixels.
    #[arg(long, default_value = "1280x720", value_name = "WxH")]
    pub size: fountain::render::Size,
    /// Camera azimuth, degrees anticlockwise about z (0: from the -y side, looking at +y).
    #[arg(
        long,
        default_value_t = 30.0,
        allow_negative_numbers = true,
        value_name = "DEG"
    )]
    pub azimuth: f32,
    /// Camera elevation above the horizontal, degrees (-90 to 90).
    #[arg(
        long,
        default_value_t = 20.0,
        allow_negative_numbers = true,
        value_name = "DEG"
    )]
    pub elevation: f32,
    /// Zoom (1: the basin fills the image's shorter side; 2: twice as close).
    #[arg(
        long,
        default_value_t = 1.0,
        allow_negative_numbers = true,
        value_name = "Z"
    )]
    pub zoom: f32,
    /// What the colour shows: id (the rainbow by particle id), height, speed or density.
    #[arg(long, default_value = "id", value_name = "MODE")]
    pub color_by: fountain::render::ColorBy,
    /// Values at the two ends of the colour map (default: each frame's own range).
    #[arg(long, value_name = "LO,HI", value_parser = parse_range, allow_negative_numbers = true)]
    pub color_range: Option<(f32, f32)>,
    /// Particle radius, m (default: 0.75 x the scene's particle spacing).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub radius: Option<f32>,
    /// Leave out the basin's edges.
    #[arg(long)]
    pub no_basin: bool,
    /// particles (shaded spheres) or surface (water: screen-space fluid rendering, as the
    /// web view's Surface look).
    #[arg(long, default_value = "particles", value_name = "LOOK")]
    pub look: fountain::render::Look,
    /// Output: OUT.png (one frame), OUT.gif (an animation) or a folder (numbered PNGs).
    #[arg(long, short, value_name = "OUT")]
    pub output: PathBuf,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

fn parse_range(s: &str) -> Result<(f32, f32), String> {
    let bad = || format!("expected LO,HI (two numbers, LO < HI), e.g. 0,12; got `{s}`");
    let (lo, hi) = s.split_once(',').ok_or_else(bad)?;
    let (lo, hi): (f32, f32) = (
        lo.trim().parse().map_err(|_| bad())?,
        hi.trim().parse().map_err(|_| bad())?,
    );
    if lo.is_finite() && hi.is_finite() && lo < hi {
        Ok((lo, hi))
    } else {
        Err(bad())
    }
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["diagnostics", "mcap"])))]
pub struct PlotArgs {
    /// A diagnostics CSV, as `fountain simulate --diagnostics` writes it.
    #[arg(long, value_name = "FILE.csv")]
    pub diagnostics: Option<PathBuf>,
    /// The /fountain/density messages of a recording instead (they carry the rest
    /// density; an MCAP file or a bag directory).
    #[arg(long, value_name = "FILE.mcap|DIR")]
    pub mcap: Option<PathBuf>,
    /// Rest density the CSV's densities are measured against, kg/m^3 (the CSV does not
    /// hold it; every seed scene uses 1000).
    #[arg(long, default_value_t = 1000.0, value_name = "KG_M3")]
    pub rest_density: f32,
    /// Image size, pixels (at least 320x240).
    #[arg(long, default_value = "1200x900", value_name = "WxH")]
    pub size: fountain::render::Size,
    /// Title (default: the input's file name).
    #[arg(long)]
    pub title: Option<String>,
    /// The PNG to write.
    #[arg(long, short, value_name = "OUT.png")]
    pub output: PathBuf,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    /// Stop after this many steps (default: run until SIGINT/SIGTERM).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Start paused (step with the /fountain/step service, go on with /fountain/resume).
    #[arg(long)]
    pub paused: bool,
    /// Step as fast as possible instead of at real time.
    #[arg(long)]
    pub as_fast_as_possible: bool,
    /// Node settings (TOML; see config/node.toml). Default: built-in defaults.
    #[arg(long, value_name = "FILE")]
    pub node_config: Option<PathBuf>,
    /// Override points.rate_hz (Hz in simulated time; 0 = every step).
    #[arg(long, value_parser = points_rate)]
    pub points_rate: Option<f64>,
    /// Override ros2.namespace.
    #[arg(long)]
    pub namespace: Option<String>,
    /// Turn the iceoryx2 shared-memory adapter off (iox2.enabled = false).
    #[arg(long)]
    pub no_iox2: bool,
    /// Keep real time by letting the governor lower the solver iterations when a step
    /// overruns and raise them with slack (governor.enabled = true; see config/node.toml).
    #[arg(long, conflicts_with = "as_fast_as_possible")]
    pub governor: bool,
    /// Override iox2.prefix (service names `<prefix>/particles`, ...).
    #[arg(long, value_name = "PREFIX")]
    pub iox2_prefix: Option<String>,
    /// Record the run (outputs and applied inputs, wall-time stamps) to this MCAP file, or,
    /// for a path without `.mcap`, to a new rosbag2 bag directory (`DIR/DIR_0.mcap` beside
    /// `metadata.yaml`, as `ros2 bag record -s mcap -o DIR` writes).
    #[arg(long, value_name = "FILE.mcap|DIR")]
    pub record: Option<PathBuf>,
    #[command(flatten)]
    pub record_options: RecordArgs,
    #[command(flatten)]
    pub web: WebArgs,
}

/// The web view's flags, shared by `run` and `replay`.
#[derive(Debug, Args)]
pub struct WebArgs {
    /// Serve the web view (a live 3D view with the controls) at http://ADDR/ (default:
    /// web.address of the node file, 127.0.0.1:8080; port 0 = any free port). The log
    /// prints the URL.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "")]
    pub web: Option<String>,
    /// Let --web serve on an address other than loopback (web.allow_remote = true):
    /// anyone who can reach it can drive the fountain.
    #[arg(long)]
    pub web_allow_remote: bool,
}

impl WebArgs {
    /// Applies the flags to the node file's `[web]`.
    pub fn apply(&self, c: &mut fountain::config::node::WebConfig) {
        if let Some(a) = &self.web {
            c.enabled = true;
            if !a.is_empty() {
                c.address = a.clone();
            }
        }
        if self.web_allow_remote {
            c.allow_remote = true;
        }
    }
}
