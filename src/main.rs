//! The `fountain` binary: a thin front end over the library.

mod cli;

use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

use cli::{BenchCommand, BenchStepArgs, Cli, Command, RunArgs, SimulateArgs, WorldArgs};
use fountain::offline::{DiagnosticsCsv, write_positions};
use fountain::sim::{MonotonicClock, World};

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(args) => run(args),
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

fn run(args: RunArgs) -> Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};

    use fountain::config::{NodeConfig, load_node_config};
    use fountain::node::{Node, NodeOptions, SystemClock};
    use fountain::transport::ros2::Ros2Sink;

    env_logger::Builder::from_env(
        env_logger::Env::default().default_filter_or("warn,rustdds=error,fountain=info"),
    )
    .init();
    let mut config = match &args.node_config {
        Some(path) => load_node_config(path)?,
        None => NodeConfig::default(),
    };
    if args.as_fast_as_possible {
        config.pacing.real_time = false;
    }
    if let Some(hz) = args.points_rate {
        config.points.rate_hz = hz;
    }
    if let Some(ns) = &args.namespace {
        config.ros2.namespace = ns.clone();
    }
    if args.no_iox2 {
        config.iox2.enabled = false;
    }
    if let Some(p) = &args.iox2_prefix {
        config.iox2.prefix = p.clone();
    }
    config
        .validate(std::path::Path::new("(command line)"))
        .context("invalid node settings")?;
    // The global pool: the node's sinks need not be Send, so the loop runs on this thread.
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = args.world.threads {
        pool = pool.num_threads(t as usize);
    }
    pool.build_global()
        .context("cannot start the worker threads")?;
    let world = load_world(&args.world)?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("cannot install the SIGINT/SIGTERM handler")?;
    }
    let options = NodeOptions {
        pacing: config.pacing.clone(),
        max_steps: args.steps,
        start_paused: args.paused,
        points_rate_hz: config.points.rate_hz,
        ..Default::default()
    };
    let sink = if config.ros2.enabled {
        Some(Ros2Sink::create(&config, &world).context("cannot start the ROS 2 node")?)
    } else {
        None
    };
    let iox2 = if config.iox2.enabled {
        Some(
            fountain::transport::iox2::Iox2Sink::create(&config, &world)
                .context("cannot start the iceoryx2 adapter")?,
        )
    } else {
        None
    };
    let mut node = Node::new(world, SystemClock::default(), options);
    if let Some(sink) = sink {
        node.add_sink(Box::new(sink));
    }
    if let Some(sink) = iox2 {
        node.add_sink(Box::new(sink));
    }
    log::info!(
        "running {} ({} particles){}",
        node.world().params().name,
        node.world().len(),
        if config.pacing.real_time {
            ", real time"
        } else {
            ", as fast as possible"
        }
    );
    let errors = node.run(&stop);
    for e in &errors {
        log::error!("{e}");
    }
    let s = node.status();
    log::info!(
        "stopped after {} steps (real-time factor {:.2}, {} inputs rejected)",
        s.steps_taken,
        s.real_time_factor,
        s.rejected_inputs
    );
    if let Some(e) = errors.into_iter().next() {
        return Err(e.into());
    }
    Ok(())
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
