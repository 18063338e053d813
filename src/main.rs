//! The `fountain` binary: a thin front end over the library.

mod cli;

use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

use cli::{BenchCommand, BenchDambreakArgs, BenchStepArgs, Cli, Command, SimulateArgs, WorldArgs};
use fountain::offline::{DiagnosticsCsv, write_positions};
use fountain::sim::{MonotonicClock, World};

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Simulate(args) => simulate(args),
        Command::Bench(BenchCommand::Step(args)) => bench_step(args),
        Command::Bench(BenchCommand::Dambreak(args)) => bench_dambreak(args),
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

fn bench_dambreak(args: BenchDambreakArgs) -> Result<()> {
    use fountain::validation::{MARTIN_MOYCE_N2_2, rms_deviation, run_dam_break};
    let scene = fountain::config::load_scene(&args.scene)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let series = run_dam_break(scene.clone(), args.frames)?;
    let csv_path = args.out.join("dambreak.csv");
    let mut csv = String::from("T,Z\n");
    for (t, z) in &series {
        csv += &format!("{t:.4},{z:.4}\n");
    }
    std::fs::write(&csv_path, csv)
        .with_context(|| format!("cannot write {}", csv_path.display()))?;
    let (rms, n) = rms_deviation(&series, &MARTIN_MOYCE_N2_2);
    println!(
        "{}: {} particles, {} frames; surge front vs Martin & Moyce (1952), n² = 2: RMS ΔZ = {rms:.3} over {n} of {} points; wrote {}",
        scene.name,
        World::new(scene.clone())?.len(),
        args.frames,
        MARTIN_MOYCE_N2_2.len(),
        csv_path.display()
    );
    println!();
    println!(
        "| iterations | spacing (m) | particles | RMS ΔZ | Z at T≈2 (exp. 2.33 at 1.98) | wall s |"
    );
    println!("|---|---|---|---|---|---|");
    let mut variants: Vec<(u32, f32)> = args
        .iterations
        .iter()
        .map(|&i| (i, scene.fluid.spacing))
        .collect();
    variants.extend(
        args.spacings
            .iter()
            .filter(|&&s| s != scene.fluid.spacing)
            .map(|&s| (scene.solver.iterations, s)),
    );
    let bar = ProgressBar::new(variants.len() as u64);
    for (it, spacing) in variants {
        let mut s = scene.clone();
        s.solver.iterations = it;
        s.fluid.spacing = spacing;
        let n = World::new(s.clone())?.len();
        let t0 = std::time::Instant::now();
        let series = run_dam_break(s, args.frames)?;
        let wall = t0.elapsed().as_secs_f64();
        let (rms, _) = rms_deviation(&series, &MARTIN_MOYCE_N2_2);
        let z2 = fountain::validation::interpolate(&series, 1.98).unwrap_or(f64::NAN);
        bar.suspend(|| println!("| {it} | {spacing} | {n} | {rms:.3} | {z2:.2} | {wall:.1} |"));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(())
}
