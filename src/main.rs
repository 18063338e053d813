//! The `fountain` binary: a thin front end over the library.

mod cli;

use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

use cli::{
    BenchCommand, BenchStepArgs, Cli, Command, PlotArgs, RenderArgs, SimulateArgs, WorldArgs,
};
use fountain::offline::{DiagnosticsCsv, write_positions};
use fountain::sim::{MonotonicClock, World};

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Simulate(args) => simulate(args),
        Command::Bench(BenchCommand::Step(args)) => bench_step(args),
        Command::Render(args) => render(args),
        Command::Plot(args) => plot(args),
    }
}

fn thread_pool(threads: Option<u32>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        b = b.num_threads(t as usize);
    }
    b.build().context("cannot start the worker threads")
}

fn load_world(args: &WorldArgs) -> Result<World> {
    let mut scene = fountain::config::load_scene(&args.scene)?;
    if let Some(seed) = args.seed {
        scene.seed = seed;
    }
    Ok(World::new(scene)?.with_clock(Arc::new(MonotonicClock::default())))
}

fn progress_bar(len: u64, quiet: bool) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(len)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {msg} [{bar:30}] {pos}/{len} steps, {per_sec}, eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar
}

fn simulate(args: SimulateArgs) -> Result<()> {
    let pool = thread_pool(args.world.threads)?;
    let mut world = load_world(&args.world)?;
    let mut csv = args
        .diagnostics
        .as_ref()
        .map(DiagnosticsCsv::create)
        .transpose()?;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(args.steps)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {msg} [{bar:30}] {pos}/{len} steps, {per_sec}, eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_message(world.params().name.clone());
    let started = std::time::Instant::now();
    pool.install(|| -> Result<()> {
        for _ in 0..args.steps {
            let d = world.step();
            if let Some(csv) = csv.as_mut() {
                csv.row(d)?;
            }
            bar.inc(1);
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    if let Some(csv) = csv {
        csv.finish()?;
    }
    if let Some(path) = &args.positions {
        write_positions(path, &world.positions_by_id())?;
    }
    if !args.quiet {
        let d = world.diagnostics();
        let wall = started.elapsed().as_secs_f64();
        eprintln!(
            "{}: {} steps of {} particles in {:.2} s ({:.0} particle-steps/s); t = {:.3} s, mean density {:.1} (error {:.3} %), max speed {:.2} m/s",
            world.params().name,
            args.steps,
            world.len(),
            wall,
            (args.steps as f64 * world.len() as f64) / wall,
            d.time,
            d.mean_density,
            d.mean_error,
            d.max_speed,
        );
    }
    Ok(())
}

fn bench_step(args: BenchStepArgs) -> Result<()> {
    println!(
        "| scene | particles | threads | iterations | steps/s | particle-steps/s | ns/particle/iteration | neighbours | stage ms per step |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for scene in &args.scenes {
        for &threads in &args.threads {
            let pool = thread_pool(Some(threads))?;
            let world_args = WorldArgs {
                scene: scene.clone(),
                seed: None,
                threads: Some(threads),
            };
            let mut world = load_world(&world_args)?;
            if let Some(it) = args.iterations {
                world.set_iterations(it)?;
            }
            let r =
                pool.install(|| fountain::bench::time_steps(&mut world, args.warmup, args.steps));
            let n = world.len() as f64;
            let stages = r
                .stages
                .named()
                .iter()
                .map(|(name, d)| format!("{name} {:.1}", d.as_secs_f64() * 1e3 / args.steps as f64))
                .collect::<Vec<_>>()
                .join(", ");
            let substeps = world.params().time.substeps as f64;
            let iterations = world.params().solver.iterations as f64;
            println!(
                "| {} | {} | {} | {} | {:.2} | {:.3e} | {:.0} | {:.1} | {} |",
                world.params().name,
                world.len(),
                threads,
                world.params().solver.iterations,
                r.steps_per_second(),
                r.steps_per_second() * n,
                r.stages.solve.as_secs_f64() * 1e9
                    / (args.steps as f64 * substeps * iterations * n.max(1.0)),
                r.mean_neighbours,
                stages,
            );
        }
    }
    Ok(())
}

fn render(args: RenderArgs) -> Result<()> {
    use fountain::render::{
        FrameWriter, RenderOptions, Renderer, Selection, SimulationFrames, open_mcap_frames,
        render_frames,
    };
    if let Some(path) = &args.mcap {
        open_mcap_frames(path)?;
    }
    let (Some(scene), Some(steps)) = (args.scene.clone(), args.steps) else {
        anyhow::bail!("give --scene FILE --steps N (or --mcap FILE.mcap)");
    };
    let selection = match (args.frame, args.every) {
        (Some(k), _) => Selection::Step(k),
        (None, Some(k)) => Selection::Every(k),
        (None, None) => Selection::Last,
    };
    if let Selection::Step(k) = selection
        && k >= steps
    {
        anyhow::bail!(
            "--frame {k} is beyond the run: --steps {steps} gives frames 0 to {}",
            steps - 1
        );
    }
    let pool = thread_pool(args.threads)?;
    let world = load_world(&WorldArgs {
        scene,
        seed: args.seed,
        threads: args.threads,
    })?;
    let spacing = world.params().fluid.spacing;
    let dt = world.params().time.dt as f64;
    let name = world.params().name.clone();
    let particles = world.len();
    let mut source = SimulationFrames::new(world, steps);
    let mut opts = RenderOptions::new(fountain::render::FrameSource::basin(&source));
    opts.size = args.size;
    opts.camera = fountain::render::Camera {
        azimuth_deg: args.azimuth,
        elevation_deg: args.elevation,
        zoom: args.zoom,
    };
    opts.color_by = args.color_by;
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
    let run_steps = match selection {
        Selection::Step(k) => k + 1,
        _ => steps,
    };
    let bar = progress_bar(run_steps, args.quiet);
    bar.set_message(name.clone());
    let times = pool.install(|| {
        render_frames(&mut source, selection, &mut renderer, &mut out, |_| {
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

fn plot(args: PlotArgs) -> Result<()> {
    use fountain::plot::{PlotOptions, plot_to_png, read_csv, read_mcap};
    let (series, input) = match (&args.mcap, &args.diagnostics) {
        (Some(path), _) => (read_mcap(path)?, path),
        (None, Some(path)) => (read_csv(path, args.rest_density)?, path),
        (None, None) => anyhow::bail!("give --diagnostics FILE.csv (or --mcap FILE.mcap)"),
    };
    let title = args.title.clone().unwrap_or_else(|| {
        input
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "density".into())
    });
    let opts = PlotOptions {
        size: args.size,
        title,
    };
    plot_to_png(&series, &opts, &args.output)?;
    Ok(())
}
