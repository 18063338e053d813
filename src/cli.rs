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
