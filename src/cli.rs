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
    /// Step a scene headless, as fast as possible, and write what it produced.
    Simulate(SimulateArgs),
    /// Measure the solver's speed.
    #[command(subcommand)]
    Bench(BenchCommand),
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
    #[arg(long, value_delimiter = ',', default_value = "0.2,0.14,0.1")]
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
    #[arg(long, value_delimiter = ',', default_value = "0.1,0.075,0.05")]
    pub spacings: Vec<f32>,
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
