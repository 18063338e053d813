//! `fountain render`: draw particles as PNGs or a GIF.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::{WorldArgs, load_world, progress_bar, thread_pool};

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

pub(super) fn render(args: RenderArgs) -> Result<()> {
    use fountain::render::{
        FrameSource, FrameWriter, RecordingFrames, RenderOptions, Renderer, Selection,
        SimulationFrames, render_frames,
    };
    let selection = match (args.frame, args.every) {
        (Some(k), _) => Selection::Step(k),
        (None, Some(k)) => Selection::Every(k),
        (None, None) => Selection::Last,
    };
    let pool = thread_pool(args.threads)?;
    // What the picture needs besides the frames: spacing (the default radius), dt (the
    // GIF's delay), a name, the particle count, and the frames the run holds.
    let (mut source, spacing, dt, name, particles, run_steps): (
        Box<dyn FrameSource + Send>,
        f32,
        f64,
        String,
        usize,
        u64,
    ) = if let Some(path) = &args.mcap {
        let rec = RecordingFrames::open(path)?;
        if let Some(d) = rec.damage() {
            eprintln!(
                "warning: {}: {d}; drawing the frames before it",
                path.display()
            );
        } else if rec.unfinished() {
            eprintln!(
                "warning: {} was not finished (its recorder stopped hard): drawing the frames up to its last complete chunk",
                path.display()
            );
        }
        let frames = rec.len_hint().unwrap_or(0);
        if let Selection::Step(k) = selection {
            let steps = rec.steps();
            if !steps.contains(&k) {
                anyhow::bail!(
                    "--frame {k} is not in {}: its {} point cloud(s) hold steps {} to {}",
                    path.display(),
                    steps.len(),
                    steps.iter().min().unwrap_or(&0),
                    steps.iter().max().unwrap_or(&0),
                );
            }
        }
        let (spacing, dt, name) = match rec.scene() {
            // A decimated cloud keeps one particle in `decimation`: bigger spheres fill
            // the same volume.
            Some(s) => (
                s.fluid.spacing * (rec.decimation() as f32).cbrt(),
                s.time.dt as f64,
                s.name.clone(),
            ),
            None if args.radius.is_some() => (0.0, 1.0 / 60.0, path.display().to_string()),
            None => anyhow::bail!(
                "{} holds no readable scene, so the particle size is unknown: give --radius M",
                path.display()
            ),
        };
        (Box::new(rec), spacing, dt, name, 0, frames)
    } else {
        let (Some(scene), Some(steps)) = (args.scene.clone(), args.steps) else {
            anyhow::bail!("give --scene FILE --steps N (or --mcap FILE.mcap)");
        };
        if let Selection::Step(k) = selection
            && k >= steps
        {
            anyhow::bail!(
                "--frame {k} is beyond the run: --steps {steps} gives frames 0 to {}",
                steps - 1
            );
        }
        let (world, _) = load_world(&WorldArgs {
            scene,
            seed: args.seed,
            threads: args.threads,
        })?;
        let spacing = world.params().fluid.spacing;
        let dt = world.params().time.dt as f64;
        let name = world.params().name.clone();
        let particles = world.len();
        let run_steps = match selection {
            Selection::Step(k) => k + 1,
            _ => steps,
        };
        (
            Box::new(SimulationFrames::new(world, steps)),
            spacing,
            dt,
            name,
            particles,
            run_steps,
        )
    };
    let mut opts = RenderOptions::new(source.basin());
    opts.size = args.size;
    opts.camera = fountain::render::Camera {
        azimuth_deg: args.azimuth,
        elevation_deg: args.elevation,
        zoom: args.zoom,
    };
    opts.color_by = args.color_by;
    opts.look = args.look;
    opts.color_range = args.color_range;
    opts.particle_radius = args.radius.unwrap_or(0.75 * spacing);
    opts.draw_basin = !args.no_basin;
    let mut renderer = Renderer::new(opts).context("invalid render option")?;
    let every = args.every.unwrap_or(1);
    let delay_cs = (dt * every as f64 * 100.0).round().clamp(2.0, 65535.0) as u16;
    let mut out = FrameWriter::create(
        &args.output,
        args.size,
        matches!(selection, Selection::Every(_)),
        delay_cs,
    )?;
    let bar = progress_bar(run_steps, args.quiet);
    bar.set_message(name.clone());
    let mut particles = particles;
    let times = pool.install(|| {
        render_frames(source.as_mut(), selection, &mut renderer, &mut out, |f| {
            particles = f.particles.len();
            bar.inc(1)
        })
    })?;
    bar.finish_and_clear();
    let written = out.finish()?;
    if !args.quiet {
        let per = |d: std::time::Duration| d.as_secs_f64() * 1e3 / times.frames.max(1) as f64;
        eprintln!(
            "{name}: {} frame(s) of {particles} particles at {} drawn in {:.1} ms/frame, written in {:.1} ms/frame; {} file(s) at {}",
            times.frames,
            args.size,
            per(times.draw),
            per(times.write),
            written.len(),
            args.output.display(),
        );
    }
    Ok(())
}
