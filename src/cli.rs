//! The command line.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Fountain: a Position Based Fluids musical fountain.
#[derive(Debug, Parser)]
#[command(name = "fountain", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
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
    /// Republish a recording on ROS 2, or re-simulate it and check it bit for bit.
    Replay(ReplayArgs),
    /// Topics, message counts, duration, scene and seed of a recording.
    Info(InfoArgs),
}

/// Recording options shared by `run` and `simulate`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Uncompressed bytes per MCAP chunk (a crash loses at most one chunk).
    #[arg(long, default_value_t = fountain::transport::mcap::DEFAULT_CHUNK_SIZE)]
    pub chunk_size: u64,
    /// Write uncompressed chunks instead of zstd.
    #[arg(long)]
    pub no_compression: bool,
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording.
    pub file: PathBuf,
    /// Re-simulate from the recorded scene, seed and inputs and compare every frame.
    #[arg(long)]
    pub resimulate: bool,
    /// Playback speed factor (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Start over at the end.
    #[arg(long = "loop")]
    pub looping: bool,
    /// Skip the first S seconds of the recording.
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// Only these topics (default: every recorded output).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Node settings for the ROS 2 publishers (domain, discovery range).
    #[arg(long, value_name = "FILE")]
    pub node_config: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The recording.
    pub file: PathBuf,
    /// Also print the recorded scene text.
    #[arg(long)]
    pub scene: bool,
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
    /// Record every step to this MCAP file (simulation-time stamps).
    #[arg(long, short = 'o', value_name = "FILE.mcap")]
    pub output: Option<PathBuf>,
    /// `/fountain/points` rate in the recording, simulated Hz (0 = every step).
    #[arg(long, default_value_t = 0.0)]
    pub points_rate: f64,
    #[command(flatten)]
    pub record: RecordArgs,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Particle-steps per second and time per stage, at each thread count.
    Step(BenchStepArgs),
}

#[derive(Debug, Args)]
pub struct BenchStepArgs {
    /// Scenes to measure.
    #[arg(long = "scene", default_values = ["config/falling_cube.toml", "config/fountain.toml"])]
    pub scenes: Vec<PathBuf>,
    /// Thread counts to measure at.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub threads: Vec<u32>,
    /// Untimed steps before measuring (lets the scene settle).
    #[arg(long, default_value_t = 10)]
    pub warmup: u64,
    /// Timed steps.
    #[arg(long, default_value_t = 20)]
    pub steps: u64,
    /// Override the constraint iterations.
    #[arg(long)]
    pub iterations: Option<u32>,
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
    #[arg(long)]
    pub points_rate: Option<f64>,
    /// Override ros2.namespace.
    #[arg(long)]
    pub namespace: Option<String>,
    /// Record the run (outputs and applied inputs) to this MCAP file (wall-time stamps).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    #[command(flatten)]
    pub record_options: RecordArgs,
}
