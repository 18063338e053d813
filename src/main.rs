//! The `fountain` binary: a thin front end over the library.

mod cli;

use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

use cli::{BenchCommand, BenchStepArgs, Cli, Command, PathChoice, SimulateArgs, WorldArgs};
use fountain::offline::{DiagnosticsCsv, write_positions};
use fountain::sim::simd::Path;
use fountain::sim::{MonotonicClock, World};

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Simulate(args) => simulate(args),
        Command::Bench(BenchCommand::Step(args)) => bench_step(args),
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
        "| scene | particles | threads | path | iterations | frames/s | solver steps/s | particle-steps/s | ns/particle/iteration | neighbours | ms per solver step: stages |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for scene in &args.scenes {
        for &choice in &args.paths {
            for &threads in &args.threads {
                let pool = thread_pool(Some(threads))?;
                let world_args = WorldArgs {
                    scene: scene.clone(),
                    seed: None,
                    threads: Some(threads),
                };
                let mut world = load_world(&world_args)?;
                if choice == PathChoice::Portable {
                    world = world.with_simd_path(Path::Portable);
                }
                if let Some(it) = args.iterations {
                    world.set_iterations(it)?;
                }
                let r = pool
                    .install(|| fountain::bench::time_steps(&mut world, args.warmup, args.steps));
                let n = world.len() as f64;
                let substeps = world.params().time.substeps as f64;
                let solver_steps = args.steps as f64 * substeps;
                let per_step = |d: std::time::Duration| d.as_secs_f64() * 1e3 / solver_steps;
                let stages = r
                    .stages
                    .named()
                    .iter()
                    .map(|(name, d)| format!("{name} {:.1}", per_step(*d)))
                    .collect::<Vec<_>>()
                    .join(", ");
                let iterations = world.params().solver.iterations as f64;
                println!(
                    "| {} | {} | {} | {:?} | {} | {:.2} | {:.2} | {:.3e} | {:.0} | {:.1} | {:.1}: {} |",
                    world.params().name,
                    world.len(),
                    threads,
                    world.simd_path(),
                    world.params().solver.iterations,
                    r.steps_per_second(),
                    r.steps_per_second() * substeps,
                    r.steps_per_second() * substeps * n,
                    r.stages.solve.as_secs_f64() * 1e9 / (solver_steps * iterations * n.max(1.0)),
                    r.mean_neighbours,
                    per_step(r.wall),
                    stages,
                );
            }
        }
    }
    Ok(())
}
