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
    /// Draw particles as a PNG, numbered PNGs or an animated GIF (headless).
    Render(RenderArgs),
    /// Plot the density per frame, the density error and the solver iterations as a PNG.
    Plot(PlotArgs),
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
    /// Draw the frames of a recording instead (not available yet).
    #[arg(long, value_name = "FILE.mcap")]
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
    /// The /fountain/density messages of a recording instead (not available yet).
    #[arg(long, value_name = "FILE.mcap")]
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
