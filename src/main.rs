//! The `fountain` binary: a thin front end over the library.

mod cli;

use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

use cli::{
    BenchCommand, BenchStepArgs, Cli, Command, InfoArgs, RecordArgs, ReplayArgs, RunArgs,
    SimulateArgs, WorldArgs,
};
use fountain::offline::{DiagnosticsCsv, write_positions};
use fountain::sim::{MonotonicClock, World};

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(args) => run(args),
        Command::Simulate(args) => simulate(args),
        Command::Bench(BenchCommand::Step(args)) => bench_step(args),
        Command::Replay(args) => replay(args),
        Command::Info(args) => info(args),
    }
}

/// Opens a recorder for a world built from `args`, with the scene text and seed it needs
/// to be re-simulated.
fn recorder(
    path: &std::path::Path,
    world_args: &WorldArgs,
    world: &World,
    record: &RecordArgs,
    mut options: fountain::transport::mcap::RecorderOptions,
) -> Result<fountain::transport::mcap::Recorder> {
    use fountain::transport::mcap::{Recorder, RecordingInfo};
    let scene_text = std::fs::read_to_string(&world_args.scene)
        .with_context(|| format!("cannot read {}", world_args.scene.display()))?;
    options.chunk_size = record.chunk_size.max(1);
    options.compress = !record.no_compression;
    let info = RecordingInfo {
        scene_text,
        scene_path: world_args.scene.display().to_string(),
        seed: world.params().seed,
    };
    Ok(Recorder::create(path, &info, options)?)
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
    let recording = match &args.record {
        Some(path) => {
            let r = &config.ros2;
            let ns = r.namespace.trim_end_matches('/').to_string();
            let options = fountain::transport::mcap::RecorderOptions {
                topic_prefix: format!("{ns}/{}", r.name),
                root_prefix: ns,
                frame_id: r.frame_id.clone(),
                decimation: config.points.decimation as usize,
                diagnostics_rate_hz: r.diagnostics_rate_hz,
                markers_rate_hz: r.markers_rate_hz,
                time_base: fountain::transport::mcap::TimeBase::Wall,
                ..Default::default()
            };
            let rec = recorder(path, &args.world, &world, &args.record_options, options)?;
            log::info!("recording to {}", path.display());
            Some(rec)
        }
        None => None,
    };
    let mut node = Node::new(world, SystemClock::default(), options);
    if let Some(sink) = sink {
        node.add_sink(Box::new(sink));
    }
    if let Some(rec) = recording {
        node.add_sink(Box::new(rec));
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
    let recording = match &args.output {
        Some(path) => Some(recorder(
            path,
            &args.world,
            &world,
            &args.record,
            Default::default(),
        )?),
        None => None,
    };
    if let Some(mut rec) = recording {
        // The status a node stepping as fast as possible would report.
        let status = fountain::node::Status {
            paused: false,
            steps_taken: 0,
            real_time_factor: 1.0,
            rejected_inputs: 0,
            pump_mode: fountain::node::PumpMode::Music,
            points_rate_hz: args.points_rate,
            behind_warnings: 0,
            real_time: false,
        };
        let rec_path = rec.path().to_path_buf();
        let mut frame = fountain::frame::Frame::default();
        let mut write_cost = std::time::Duration::ZERO;
        pool.install(|| -> Result<()> {
            for _ in 0..args.steps {
                let d = world.step();
                if let Some(csv) = csv.as_mut() {
                    csv.row(d)?;
                }
                frame.capture(&world);
                let t0 = std::time::Instant::now();
                rec.record(&frame, &status, &world)?;
                write_cost += t0.elapsed();
                bar.inc(1);
            }
            Ok(())
        })?;
        let t0 = std::time::Instant::now();
        rec.finish_file()?;
        write_cost += t0.elapsed();
        if !args.quiet {
            let len = std::fs::metadata(&rec_path).map(|m| m.len()).unwrap_or(0);
            eprintln!(
                "recorded {}: {} bytes ({:.2} MB) from {} message bytes (ratio {:.2}), write cost {:.2} ms per frame",
                rec_path.display(),
                len,
                len as f64 / 1e6,
                rec.bytes_written(),
                rec.bytes_written() as f64 / len.max(1) as f64,
                write_cost.as_secs_f64() * 1e3 / args.steps.max(1) as f64,
            );
        }
    } else {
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
    }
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

fn info(args: InfoArgs) -> Result<()> {
    use fountain::transport::mcap::Recording;
    let rec = Recording::open(&args.file)?;
    rec.require_fountain_topics(&args.file)?;
    let topics = rec.topics();
    let (t0, t1) = topics
        .values()
        .fold((u64::MAX, 0), |(a, b), t| (a.min(t.2), b.max(t.3)));
    println!("file:      {}", args.file.display());
    println!("size:      {} bytes", rec.file_len);
    println!(
        "state:     {}",
        if rec.unfinished {
            "unfinished (no summary: read by scanning; the last chunk may be lost)"
        } else {
            "complete"
        }
    );
    let md = |k: &str| rec.metadata.get(k).map(String::as_str).unwrap_or("?");
    println!("scene:     {}", md("scene_path"));
    println!("seed:      {}", md("seed"));
    println!("version:   fountain {}", md("fountain_version"));
    println!("time base: {}", md("time_base"));
    println!("messages:  {}", rec.messages.len());
    if t1 >= t0 {
        println!("duration:  {:.3} s", (t1 - t0) as f64 * 1e-9);
    }
    println!("topics:");
    for (topic, (ty, n, _, _)) in &topics {
        println!("  {topic:<24} {n:>8} msgs  {ty}");
    }
    if args.scene {
        println!("--- scene ---\n{}", md("scene"));
    }
    Ok(())
}

fn replay(args: ReplayArgs) -> Result<()> {
    use fountain::transport::mcap::{Recording, resimulate};
    let rec = Recording::open(&args.file)?;
    rec.require_fountain_topics(&args.file)?;
    if rec.unfinished && !args.quiet {
        eprintln!(
            "{}: unfinished recording (no summary); reading what was written",
            args.file.display()
        );
    }
    if args.resimulate {
        let report = resimulate(&rec)?;
        match &report.divergence {
            None => {
                println!(
                    "identical: {} frames re-simulated, {} inputs applied, {} density and {} points frames bit-identical",
                    report.frames, report.inputs, report.density_checked, report.points_checked
                );
                Ok(())
            }
            Some(d) => {
                println!(
                    "DIVERGED at frame {} on {}: {} (after {} density and {} points frames identical)",
                    d.frame, d.topic, d.detail, report.density_checked, report.points_checked
                );
                std::process::exit(1);
            }
        }
    } else {
        replay_ros2(&args, &rec)
    }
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

fn replay_ros2(_args: &ReplayArgs, _rec: &fountain::transport::mcap::Recording) -> Result<()> {
    anyhow::bail!("ROS 2 republishing is not built yet")
}
