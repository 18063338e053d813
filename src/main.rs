//! The `fountain` binary: a thin front end over the library.

mod cli;

use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

use cli::{
    BenchCommand, BenchConvergeArgs, BenchDambreakArgs, BenchRealtimeArgs, BenchStepArgs,
    BenchTradeArgs, Cli, Command, InfoArgs, NotesArgs, NotesSource, PathChoice, PlotArgs,
    RecordArgs, RenderArgs, ReplayArgs, RunArgs, SimulateArgs, WorldArgs,
};
use fountain::music::{self, Conductor, NoteSink};
use fountain::offline::{DiagnosticsCsv, write_positions};
use fountain::ros_args::RosArgs;
use fountain::sim::simd::Path;
use fountain::sim::{MonotonicClock, World};

fn main() -> std::process::ExitCode {
    // rcl's rule: `--ros-args` starts ROS arguments, a `--` ends them; clap sees the rest.
    let (mut plain, ros) = fountain::ros_args::split_command_line(std::env::args_os());
    // `ros2 run fountain fountain --ros-args ...` (nothing but ROS arguments) is the node.
    if plain.len() == 1 && ros.is_some() {
        plain.push("run".into());
    }
    let cli = Cli::parse_from(plain);
    let ros = match ros_args(&cli.command, ros) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("Error: {}", error_text(&e));
            return std::process::ExitCode::FAILURE;
        }
    };
    if let Err(e) = set_particle_budget(cli.max_particles) {
        eprintln!("Error: {}", error_text(&e));
        return std::process::ExitCode::FAILURE;
    }
    // The one place the exit code is set; errors are printed once each (a cause whose
    // text its context already quotes is not repeated).
    match dispatch(cli.command, ros) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {}", error_text(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// An error and its causes, each cause on its own line unless the text before already
/// contains it (thiserror messages quote their source).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    let causes: Vec<String> = e
        .chain()
        .skip(1)
        .map(|c| c.to_string())
        .filter(|c| !c.is_empty())
        .collect();
    let mut shown = text.clone();
    let mut extra = Vec::new();
    for c in causes {
        if !shown.contains(&c) {
            shown.push_str(&c);
            extra.push(c);
        }
    }
    if !extra.is_empty() {
        text.push_str("\n\nCaused by:");
        for c in extra {
            text.push_str("\n    ");
            text.push_str(&c);
        }
    }
    text
}

/// The particle budget: `--max-particles`, else `FOUNTAIN_MAX_PARTICLES`, else half the
/// machine's memory.
fn set_particle_budget(flag: Option<u64>) -> Result<()> {
    use fountain::sim::budget;
    let n = match flag {
        Some(n) => n,
        None => match std::env::var("FOUNTAIN_MAX_PARTICLES") {
            Ok(v) => v
                .trim()
                .parse::<u64>()
                .ok()
                .filter(|&n| n > 0)
                .with_context(|| {
                    format!("FOUNTAIN_MAX_PARTICLES must be a positive whole number, not {v:?}")
                })?,
            Err(_) => match fountain::limits::machine_memory() {
                Some(m) => budget::default_max_particles(m),
                None => budget::DEFAULT_MAX_PARTICLES,
            },
        },
    };
    budget::set_max_particles(n);
    Ok(())
}

/// The parsed `--ros-args` (empty without them); refused on commands that start no node.
fn ros_args(command: &Command, ros: Option<Vec<String>>) -> Result<RosArgs> {
    let Some(ros) = ros else {
        return Ok(RosArgs::default());
    };
    if !matches!(command, Command::Run(_) | Command::Replay(_)) {
        anyhow::bail!(
            "--ros-args is taken by `fountain run` and `fountain replay` only (the commands that start a ROS 2 node)"
        );
    }
    RosArgs::parse(&ros).context("invalid --ros-args")
}

fn dispatch(command: Command, ros: RosArgs) -> Result<()> {
    match command {
        Command::Run(args) => run(args, ros),
        Command::Simulate(args) => simulate(args),
        Command::Bench(BenchCommand::Step(args)) => bench_step(args),
        Command::Bench(BenchCommand::Dambreak(args)) => bench_dambreak(args),
        Command::Bench(BenchCommand::Trade(args)) => bench_trade(args),
        Command::Bench(BenchCommand::Converge(args)) => bench_converge(args),
        Command::Bench(BenchCommand::Realtime(args)) => bench_realtime(args),
        Command::Render(args) => render(args),
        Command::Plot(args) => plot(args),
        Command::Notes(args) => notes(args),
        Command::Replay(args) => replay(args, ros),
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
    bag: bool,
) -> Result<fountain::transport::mcap::Recorder> {
    use fountain::transport::mcap::{Recorder, RecordingInfo};
    let raw = fountain::limits::read_bounded_text(
        &world_args.scene,
        fountain::limits::MAX_TOML_BYTES,
        "a scene file",
    )
    .with_context(|| format!("cannot read {}", world_args.scene.display()))?;
    // A recording is self-contained: a scene that names a MIDI file is recorded as the
    // scene it resolved to (the melody in `music.notes`), so no reader opens a file the
    // recording names.
    let names_file =
        toml::from_str::<fountain::sim::SceneParams>(&raw).is_ok_and(|s| s.music.midi.is_some());
    let scene_text = if names_file {
        toml::to_string(world.params()).context("cannot write the resolved scene")?
    } else {
        raw
    };
    options.chunk_size = record.chunk_size.max(1);
    options.compression = record.chunk_compression();
    let info = RecordingInfo {
        scene_text,
        scene_path: world_args.scene.display().to_string(),
        seed: world.params().seed,
    };
    Ok(if bag {
        Recorder::create_bag(path, &info, options)?
    } else {
        Recorder::create(path, &info, options)?
    })
}

fn thread_pool(threads: Option<u32>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        b = b.num_threads(t as usize);
    }
    b.build().context("cannot start the worker threads")
}

/// The global pool, for the node's loop (`run`, `bench realtime`): its sinks need not be
/// Send, so the loop runs on this thread and the solver on the pool's workers.
fn global_pool(threads: Option<u32>) -> Result<()> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        pool = pool.num_threads(t as usize);
    }
    pool.build_global()
        .context("cannot start the worker threads")
}

fn load_world(args: &WorldArgs) -> Result<World> {
    load_world_at(args, None)
}

/// The scene of `args`, at a quality preset if one is given.
fn load_world_at(args: &WorldArgs, quality: Option<fountain::sim::Quality>) -> Result<World> {
    let mut scene = fountain::config::load_scene(&args.scene)?;
    if let Some(seed) = args.seed {
        scene.seed = seed;
    }
    if let Some(q) = quality {
        q.apply(&mut scene);
    }
    Ok(World::new(scene)?.with_clock(Arc::new(MonotonicClock::default())))
}

/// What `run` and `replay` (onto ROS 2) start with: the node's log filter, and the node
/// config from `path` (the defaults without one).
fn start_node_process(
    path: Option<&std::path::Path>,
    ros: &RosArgs,
    node_name: Option<&str>,
) -> Result<fountain::config::NodeConfig> {
    let config = match path {
        Some(path) => fountain::config::load_node_config(path)?,
        None => fountain::config::NodeConfig::default(),
    };
    let (node_name, _) = ros.node_name(node_name.unwrap_or(&config.ros2.name), "/");
    let mut logger = env_logger::Builder::from_env(
        env_logger::Env::default().default_filter_or("warn,rustdds=error,fountain=info"),
    );
    // `--log-level LEVEL` is the node's own logger (the `fountain` crate); `NAME:=LEVEL`
    // names the node (or `fountain`) or a Rust target such as `rustdds`.
    for (name, level) in &ros.log_levels {
        let Some(level) = level.filter() else {
            continue;
        };
        let target = match name.as_deref() {
            None => "fountain",
            Some(n) if n == node_name || n == "fountain" => "fountain",
            Some(n) => n,
        };
        logger.filter_module(target, level);
    }
    logger.init();
    Ok(config)
}

/// Applies the `__node`, `__ns` and name remap rules of `ros` to `config` for a node
/// configured as `name`; returns the node's name and fully qualified name.
fn apply_ros_names(
    config: &mut fountain::config::NodeConfig,
    ros: &RosArgs,
    name: &str,
) -> (String, String) {
    let (new_name, ns) = ros.node_name(name, &config.ros2.namespace);
    config.ros2.namespace = ns;
    config.ros2.remaps = ros.name_remaps(name);
    let fqn = format!("{}/{new_name}", config.ros2.namespace.trim_end_matches('/'));
    (new_name, fqn)
}

fn run(args: RunArgs, ros: RosArgs) -> Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};

    use fountain::node::{Node, NodeOptions, SystemClock};
    use fountain::transport::ros2::Ros2Sink;

    // Which wins: built-in defaults < --node-config file < the scene (solver iterations,
    // pump speed) < flags < --ros-args.
    let mut config = start_node_process(args.node_config.as_deref(), &ros, None)?;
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
    if args.governor {
        config.governor.enabled = true;
    }
    if let Some(p) = &args.iox2_prefix {
        config.iox2.prefix = p.clone();
    }
    args.web.apply(&mut config.web);
    let original = config.ros2.name.clone();
    let (name, fqn) = apply_ros_names(&mut config, &ros, &original);
    config.ros2.name = name;
    config
        .validate(std::path::Path::new("(command line)"))
        .context("invalid node settings")?;
    let start_params = ros.parameters(&fqn).context("invalid --ros-args")?;
    global_pool(args.world.threads)?;
    let world = load_world(&args.world)?;
    // Start values of the parameters pass the live parameter services' checks, or the
    // node does not start.
    let mut start_inputs = Vec::new();
    for p in &start_params {
        let input = fountain::transport::ros2::start_parameter(
            &p.name,
            &p.value,
            world.params().fountain.jitter,
        )
        .map_err(|e| anyhow::anyhow!("parameter {} from {}: {}", p.name, p.origin, e.reason))?;
        log::info!("parameter {} = {:?} (from {})", p.name, p.value, p.origin);
        match input {
            Some(fountain::node::Input::SetPublishRate(hz)) => config.points.rate_hz = hz,
            Some(i) => start_inputs.push(i),
            None => {}
        }
        config
            .ros2
            .parameters
            .push((p.name.clone(), p.value.clone()));
    }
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
        governor: config.governor.clone(),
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
    let web = web_sink(&config, &world)?;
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
                warn_below_rtf: config.pacing.warn_below_rtf,
                ..Default::default()
            };
            // A path without `.mcap` is a rosbag2 bag directory, as `ros2 bag record -o`.
            let bag = fountain::transport::bag::is_bag_path(path);
            let rec = recorder(
                path,
                &args.world,
                &world,
                &args.record_options,
                options,
                bag,
            )?;
            log::info!(
                "recording to {}{}",
                rec.path().display(),
                if bag {
                    " (a rosbag2 bag directory)"
                } else {
                    ""
                }
            );
            Some(rec)
        }
        None => None,
    };
    let mut node = Node::new(world, SystemClock::default(), options);
    if let Some(sink) = sink {
        node.add_sink(Box::new(sink));
    }
    if let Some(sink) = iox2 {
        node.add_sink(Box::new(sink));
    }
    if let Some(rec) = recording {
        node.add_sink(Box::new(rec));
    }
    if let Some(web) = web {
        node.add_sink(Box::new(web));
    }
    // As if set through the parameter services before the first step (so a recording
    // holds them among its inputs): `pump_speed` holds the pump in manual mode.
    for input in start_inputs {
        node.apply(input);
    }
    log::info!(
        "running {} ({} particles){}",
        node.world().params().name,
        node.world().len(),
        match (config.pacing.real_time, node.status().governor) {
            (true, Some(g)) => format!(
                ", real time, governor on ({}..={} iterations)",
                g.floor, g.ceiling
            ),
            (true, None) => ", real time".into(),
            (false, _) => ", as fast as possible".into(),
        }
    );
    let started = std::time::Instant::now();
    let errors = node.run(&stop);
    let wall = started.elapsed().as_secs_f64();
    for e in &errors {
        log::error!("{e}");
    }
    let s = node.status();
    log::info!(
        "stopped after {} steps (real-time factor {:.2}, {} inputs rejected); {:.2} simulated s in {:.2} wall s",
        s.steps_taken,
        s.real_time_factor,
        s.rejected_inputs,
        node.world().time(),
        wall,
    );
    if let Some(g) = &s.governor {
        log::info!(
            "governor: {} steps at {:.2} iterations on average ({}..={}), lowered {} times, raised {} times, {} steps behind at the floor; now {} iterations",
            g.observed.0,
            g.mean_iterations(),
            g.floor,
            g.ceiling,
            g.lowered,
            g.raised,
            g.behind,
            g.iterations,
        );
    }
    if let Some(e) = errors.into_iter().next() {
        return Err(e.into());
    }
    Ok(())
}

/// The web view's sink, when `[web]` or `--web` asks for it.
fn web_sink(
    config: &fountain::config::NodeConfig,
    world: &World,
) -> Result<Option<fountain::transport::web::WebSink>> {
    if !config.web.enabled {
        return Ok(None);
    }
    let web = fountain::transport::web::WebSink::create(&config.web, world)
        .context("cannot start the web view")?;
    log::info!("web view at {}", web.server().url());
    Ok(Some(web))
}

fn simulate(args: SimulateArgs) -> Result<()> {
    use fountain::sim::governor::{Governor, GovernorParams};
    use std::time::{Duration, Instant};
    let pool = thread_pool(args.world.threads)?;
    let mut world = load_world_at(&args.world, args.quality)?;
    let mut csv = args
        .diagnostics
        .as_ref()
        .map(DiagnosticsCsv::create)
        .transpose()?;
    let mut recording = match &args.output {
        Some(path) => Some(recorder(
            path,
            &args.world,
            &world,
            &args.record,
            Default::default(),
            false,
        )?),
        None => None,
    };
    // The status a node stepping as fast as possible would report, for the recorder.
    let status = fountain::node::Status {
        paused: false,
        steps_taken: 0,
        real_time_factor: 1.0,
        rejected_inputs: 0,
        rejected_by_reason: Default::default(),
        inputs: Default::default(),
        pump_mode: fountain::node::PumpMode::Music,
        points_rate_hz: args.points_rate,
        behind_warnings: 0,
        real_time: false,
        failed_sinks: Vec::new(),
        governor: None,
    };
    let mut frame = fountain::frame::Frame::default();
    let mut write_cost = Duration::ZERO;
    let bar = progress_bar(args.steps, args.quiet);
    bar.set_message(world.params().name.clone());
    let dt = Duration::from_secs_f64(world.params().time.dt as f64);
    let mut governor = args.governor.then(|| {
        let mut p = GovernorParams::new(dt, world.params().solver.iterations);
        p.floor = args.governor_floor;
        Governor::new(p)
    });
    let (mut late, mut it_sum, mut it_min, mut it_max) = (0u64, 0u64, u32::MAX, 0u32);
    // What the CFL limit did: the most substeps a step took, and the steps it clamped.
    let (mut most_substeps, mut clamped_steps) = (0u32, 0u64);
    let mut conductor = Conductor::from_scene(world.params());
    let mut jet = conductor.as_ref().map(|_| JetLog::default());
    let started = Instant::now();
    let mut blowups = 0u64;
    let mut first_blowup: Option<(u64, String)> = None;
    pool.install(|| -> Result<()> {
        // Real-time schedule (with --governor): step k ends no earlier than
        // `anchor + (k − anchor_k)·dt`. A step that finishes more than one dt late
        // re-anchors the schedule instead of racing to catch up.
        let (mut anchor, mut anchor_k) = (Instant::now(), 0u64);
        for k in 0..args.steps {
            if let Some(c) = conductor.as_mut() {
                let t = world.time();
                world.set_pump(c.advance(t))?;
                if let Some(log) = jet.as_mut() {
                    log.step(c, &world);
                }
            }
            let t0 = Instant::now();
            let d = *world.step();
            let wall = t0.elapsed();
            if let Some(csv) = csv.as_mut() {
                csv.row(&d)?;
            }
            if let Some(rec) = recording.as_mut() {
                frame.capture(&world);
                let t0 = Instant::now();
                rec.record(&frame, &status, &world)?;
                write_cost += t0.elapsed();
            }
            if let (fountain::sim::Health::Blowup, why) = d.health() {
                blowups += 1;
                first_blowup.get_or_insert((d.step, why));
            }
            most_substeps = most_substeps.max(d.substeps);
            clamped_steps += u64::from(d.clamped + d.limited > 0);
            it_sum += d.iterations as u64;
            it_min = it_min.min(d.iterations);
            it_max = it_max.max(d.iterations);
            if let Some(g) = governor.as_mut() {
                let (before, next) = (g.iterations(), g.observe(wall));
                if next != before
                    && let Some(rec) = recording.as_mut()
                {
                    // As the node does: a recorded change, so that `replay --resimulate`
                    // applies it before the same step.
                    rec.record_input(&fountain::node::Input::SetIterations(next))?;
                }
                world.set_iterations(next)?;
                let due = anchor + dt * (k + 1 - anchor_k) as u32;
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                } else {
                    late += 1;
                    if now - due > dt {
                        (anchor, anchor_k) = (now, k + 1);
                    }
                }
                bar.set_message(format!("{} ({} it)", world.params().name, g.iterations()));
            }
            bar.inc(1);
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    if let Some(csv) = csv {
        csv.finish()?;
    }
    if let Some(mut rec) = recording {
        let t0 = Instant::now();
        rec.finish_file()?;
        write_cost += t0.elapsed();
        if !args.quiet {
            let len = std::fs::metadata(rec.path()).map(|m| m.len()).unwrap_or(0);
            eprintln!(
                "recorded {}: {} bytes ({:.2} MB) from {} message bytes (ratio {:.2}), write cost {:.2} ms per frame",
                rec.path().display(),
                len,
                len as f64 / 1e6,
                rec.bytes_written(),
                rec.bytes_written() as f64 / len.max(1) as f64,
                write_cost.as_secs_f64() * 1e3 / args.steps.max(1) as f64,
            );
        }
    }
    if let Some(path) = &args.positions {
        write_positions(path, &world.positions_by_id())?;
    }
    if let (Some(log), false) = (jet, args.quiet) {
        log.print(&world);
    }
    if let Some((step, why)) = &first_blowup {
        let what = format!(
            "the solve blew up in {blowups} of {} steps, first at step {step}: {why}",
            args.steps
        );
        anyhow::ensure!(!args.strict, "--strict: {what}");
        if !args.quiet {
            eprintln!("warning: {what}; the outputs were written, but they are not physics");
        }
    }
    if !args.quiet {
        let d = world.diagnostics();
        eprintln!(
            "{}: {} steps ({} substeps each) of {} particles in {:.2} s ({:.0} particle-steps/s); t = {:.3} s, mean density {:.1} (error {:.3} %), max speed {:.2} m/s",
            world.params().name,
            args.steps,
            world.params().time.substeps,
            world.len(),
            wall,
            (args.steps as f64 * world.len() as f64) / wall,
            d.time,
            d.mean_density,
            d.mean_error,
            d.max_speed,
        );
        if most_substeps > world.params().time.substeps {
            eprintln!(
                "CFL limit: up to {most_substeps} substeps a step (the scene asks for {})",
                world.params().time.substeps
            );
        }
        if clamped_steps > 0 {
            eprintln!(
                "warning: the CFL limit could not hold {clamped_steps} steps within time.max_substeps; their speeds or moves were clamped"
            );
        }
        if governor.is_some() && args.steps > 0 {
            eprintln!(
                "governor: real-time factor {:.3} (simulated s per wall s), {} of {} steps late, iterations {}..={} (mean {:.2})",
                d.time / wall,
                late,
                args.steps,
                it_min,
                it_max,
                it_sum as f64 / args.steps as f64,
            );
        }
    }
    Ok(())
}

fn info(args: InfoArgs) -> Result<()> {
    use fountain::transport::mcap::Recording;
    let rec = Recording::open(&args.file)?;
    rec.require_fountain_topics(&args.file)?;
    if args.reindex {
        // `ros2 bag reindex` for a bag whose recorder was killed: metadata.yaml again,
        // from what the MCAP file holds.
        if !args.file.is_dir() {
            anyhow::bail!(
                "--reindex rewrites a bag directory's metadata.yaml; {} is a file",
                args.file.display()
            );
        }
        let mcap = fountain::transport::bag::mcap_of(&args.file)?;
        let name = mcap
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let info = rec.bag_info(name);
        info.write(&args.file)?;
        println!(
            "wrote {} ({} topics, {} messages)",
            args.file
                .join(fountain::transport::bag::METADATA_FILE)
                .display(),
            info.topics.len(),
            info.topics.iter().map(|t| t.count).sum::<u64>()
        );
    }
    let topics = rec.topics();
    let (t0, t1) = topics
        .values()
        .fold((u64::MAX, 0), |(a, b), t| (a.min(t.2), b.max(t.3)));
    println!("file:      {}", args.file.display());
    println!("size:      {} bytes", rec.file_len);
    println!(
        "state:     {}",
        if let Some(d) = &rec.damage {
            format!("damaged: {d}; read up to it")
        } else if rec.unfinished {
            "unfinished (no summary: read by scanning; the last chunk may be lost)".into()
        } else {
            "complete".into()
        }
    );
    if args.file.is_dir() && !args.reindex {
        let holds = rec.messages.len() as u64;
        match fountain::transport::bag::stated_message_count(&args.file) {
            Some(n) if n == holds => println!("bag:       metadata.yaml lists {n} messages"),
            Some(n) => println!(
                "bag:       metadata.yaml lists {n} messages, the file holds {holds}: stale (a killed recorder?); `fountain info --reindex {}` rewrites it",
                args.file.display()
            ),
            None => println!("bag:       no readable metadata.yaml"),
        }
    }
    let md = |k: &str| rec.metadata.get(k).map(String::as_str).unwrap_or("?");
    println!("scene:     {}", md("scene_path"));
    println!("seed:      {}", md("seed"));
    println!("version:   fountain {}", md("fountain_version"));
    println!("time base: {}", md("time_base"));
    println!("messages:  {}", rec.messages.len());
    let codecs: Vec<&str> = rec
        .chunk_compression
        .iter()
        .map(|c| if c.is_empty() { "none" } else { c })
        .collect();
    println!("chunks:    {} compression", codecs.join(", "));
    if let Some(sm) = rec.summary {
        println!(
            "summary:   {} messages, {} chunks, {} channels",
            sm.messages, sm.chunks, sm.channels
        );
    }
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

fn replay(args: ReplayArgs, ros: RosArgs) -> Result<()> {
    use fountain::transport::mcap::{Recording, resimulate};
    let rec = Recording::open(&args.file)?;
    rec.require_fountain_topics(&args.file)?;
    if let Some(d) = &rec.damage {
        eprintln!("{}: {d}; using the messages before it", args.file.display());
    } else if rec.unfinished && !args.quiet {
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
                // Through main, so the exit code is set in one place and every
                // destructor runs.
                anyhow::bail!(
                    "{}: the re-simulation diverged from the recording",
                    args.file.display()
                )
            }
        }
    } else {
        replay_ros2(&args, &rec, &ros)
    }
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

fn bench_realtime(args: BenchRealtimeArgs) -> Result<()> {
    use fountain::bench::{RealtimeRun, realtime, resident_bytes};
    use fountain::node::Sink;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    global_pool(args.threads)?;
    // The node's defaults (DDS on 127.0.0.1), points at 30 Hz, and names of its own so
    // that a node running beside it is not disturbed.
    let mut config = fountain::config::NodeConfig::default();
    config.points.rate_hz = 30.0;
    config.ros2.enabled = !args.no_ros2;
    config.ros2.namespace = "/fountain_bench".into();
    config.iox2.enabled = !args.no_iox2;
    config.iox2.prefix = format!("fountain_bench_{}", std::process::id());
    if args.web_client {
        config.web.enabled = true;
        config.web.address = "127.0.0.1:0".into();
    }
    config
        .validate(std::path::Path::new("(bench realtime)"))
        .context("invalid node settings")?;
    let mut table = format!(
        "The node's loop as fast as possible on {} worker threads, {} s simulated per scene, ROS 2 {}, iceoryx2 {}, points at 30 Hz{}.\n\n{}\n",
        rayon::current_num_threads(),
        args.seconds,
        if args.no_ros2 { "off" } else { "on" },
        if args.no_iox2 { "off" } else { "on" },
        if args.web_client {
            ", the web view serving one reader"
        } else {
            ""
        },
        RealtimeRun::HEADER
    );
    for scene in &args.scenes {
        let rss = resident_bytes();
        let world = load_world(&WorldArgs {
            scene: scene.clone(),
            seed: None,
            threads: args.threads,
        })?;
        let rss = [rss, resident_bytes()];
        eprintln!(
            "{}: {} particles, {} simulated s ...",
            world.params().name,
            world.len(),
            args.seconds
        );
        let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
        if config.ros2.enabled {
            sinks.push(Box::new(
                fountain::transport::ros2::Ros2Sink::create(&config, &world)
                    .context("cannot start the ROS 2 node")?,
            ));
        }
        if config.iox2.enabled {
            sinks.push(Box::new(
                fountain::transport::iox2::Iox2Sink::create(&config, &world)
                    .context("cannot start the iceoryx2 adapter")?,
            ));
        }
        let mut client = None;
        if let Some(web) = web_sink(&config, &world)? {
            client = Some(
                fountain::bench::WebClient::connect(web.server().addr())
                    .context("cannot attach a reader to the web view")?,
            );
            sinks.push(Box::new(web));
        }
        let mut run = realtime(world, sinks, args.seconds, rss).map_err(|errors| {
            let all: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
            anyhow::anyhow!("a sink failed: {}", all.join("; "))
        })?;
        if let Some(client) = client {
            run.web = Some(client.finish().context("the web view's reader")?);
        }
        table += &run.row();
        table.push('\n');
    }
    let path = args.out.join("realtime.md");
    std::fs::write(&path, &table).with_context(|| format!("cannot write {}", path.display()))?;
    println!("{table}");
    eprintln!("wrote {}", path.display());
    Ok(())
}

fn bench_converge(args: BenchConvergeArgs) -> Result<()> {
    use fountain::physics::{CONVERGE_HEADER, converge_plan, converge_point, converge_row};
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let plan = converge_plan(args.quick);
    let bar = progress_bar(plan.len() as u64, false);
    let mut table = format!(
        "Every experiment against its physical reference (docs/PHYSICS.md): the resting column's volume (0), the jets' steady apex against height + v²/2g, the dam-break front against Martin & Moyce (1952), the largest energy gain of a frame in the closed tank (≤ 0).\n\n{CONVERGE_HEADER}\n"
    );
    for r in plan {
        bar.set_message(format!(
            "{} iterations, {} substeps, spacing {}",
            r.iterations, r.substeps, r.spacing
        ));
        let p = converge_point(r)?;
        table += &converge_row(&p);
        table.push('\n');
        bar.inc(1);
    }
    bar.finish_and_clear();
    let path = args.out.join("converge.md");
    std::fs::write(&path, &table).with_context(|| format!("cannot write {}", path.display()))?;
    println!("{table}");
    eprintln!("wrote {}", path.display());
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
    anyhow::ensure!(
        n > 0,
        "{}: the surge front never reached the experiment's range in {} frames; nothing to compare (is it a dam break?)",
        args.scene.display(),
        args.frames
    );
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

fn bench_trade(args: BenchTradeArgs) -> Result<()> {
    use fountain::trade::{Observable, TradePoint, configure, run};
    let scene = fountain::config::load_scene(&args.scene)?;
    let observable = Observable::of(&scene)?;
    let duration = args.duration.unwrap_or(match observable {
        Observable::JetHeight { .. } => 1.0,
        Observable::SurgeFront(_) => 0.75,
    });
    anyhow::ensure!(
        duration.is_finite() && duration > 0.0 && duration <= 60.0,
        "--duration must be within 0..=60 s, got {duration}"
    );
    anyhow::ensure!(
        !args.iterations.is_empty() && !args.rates.is_empty() && !args.spacings.is_empty(),
        "--iterations, --rates and --spacings need at least one value each"
    );
    anyhow::ensure!(
        args.rates.iter().all(|&r| (10..=100_000).contains(&r)),
        "--rates must be within 10..=100000 Hz"
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    // The reference: finer than any sweep point on every axis that is cheap to refine.
    let max_it = *args.iterations.iter().max().expect("checked non-empty");
    let max_rate = *args.rates.iter().max().expect("checked non-empty");
    let min_spacing = args.spacings.iter().copied().fold(f32::INFINITY, f32::min);
    let ref_scene = configure(&scene, 2 * max_it, 0.5 / max_rate as f32, min_spacing);
    let total = args.iterations.len() * args.rates.len() * args.spacings.len();
    let bar = ProgressBar::new(total as u64 + 1);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} runs, eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(format!("{}: reference", scene.name));
    let reference = run(ref_scene.clone(), duration)?;
    bar.inc(1);
    let mut points = Vec::new();
    for &spacing in &args.spacings {
        for &rate in &args.rates {
            for &it in &args.iterations {
                bar.set_message(format!("{}: {it} it, 1/{rate} s, {spacing} m", scene.name));
                let s = configure(&scene, it, 1.0 / rate as f32, spacing);
                let r = fastest_of(&s, duration, args.repeat)?;
                points.push(TradePoint::new(&s, &r, &reference));
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();

    let name = observable.name();
    let mut md = format!(
        "# Speed against accuracy: {}\n\n{duration} simulated s per run; observable: {name}, RMS deviation from a reference run ({} iterations, dt 1/{} s, spacing {min_spacing} m, {} particles) in % of its mean. Pareto front (cost against {name} error) marked *.\n\n",
        scene.name,
        2 * max_it,
        2 * max_rate,
        reference.particles,
    );
    md += &fountain::trade::markdown_table(&points, name);
    if !args.no_effects {
        md += &effects_table(&scene, &reference, duration, args.repeat.max(3))?;
    }
    let csv = args.out.join("trade.csv");
    fountain::trade::write_csv(&csv, &points)?;
    let md_path = args.out.join("trade.md");
    std::fs::write(&md_path, &md).with_context(|| format!("cannot write {}", md_path.display()))?;
    let png = args.out.join("trade.png");
    fountain::trade::plot_pareto(
        &png,
        &points,
        &format!("{}: cost against {name} error", scene.name),
        name,
    )?;
    println!("{md}");
    eprintln!(
        "wrote {}, {}, {}",
        csv.display(),
        md_path.display(),
        png.display()
    );
    Ok(())
}

/// The run with the least wall time of `repeat` (the results are identical: the step
/// is deterministic; only the timing varies on a shared machine).
fn fastest_of(
    scene: &fountain::sim::SceneParams,
    duration: f64,
    repeat: u32,
) -> Result<fountain::trade::Run> {
    let mut best: Option<fountain::trade::Run> = None;
    for _ in 0..repeat.max(1) {
        let r = fountain::trade::run(scene.clone(), duration)?;
        if best.as_ref().is_none_or(|b| r.wall < b.wall) {
            best = Some(r);
        }
    }
    Ok(best.expect("at least one run"))
}

/// What each effect costs: the scene's own point with every effect on, then with each
/// switched off in turn, then all off.
fn effects_table(
    scene: &fountain::sim::SceneParams,
    reference: &fountain::trade::Run,
    duration: f64,
    repeat: u32,
) -> Result<String> {
    use fountain::trade::{configure, observable_error};
    let base = configure(
        scene,
        scene.solver.iterations,
        scene.time.substep_dt(),
        scene.fluid.spacing,
    );
    let mut variants: Vec<(&str, fountain::sim::SceneParams)> = vec![("all on", base.clone())];
    let mut off = |name, f: fn(&mut fountain::sim::SceneParams)| {
        let mut s = base.clone();
        f(&mut s);
        variants.push((name, s));
    };
    off("s_corr off", |s| s.tensile.enabled = false);
    off("vorticity off", |s| s.vorticity.enabled = false);
    off("viscosity off", |s| s.viscosity.enabled = false);
    off("all three off", |s| {
        s.tensile.enabled = false;
        s.vorticity.enabled = false;
        s.viscosity.enabled = false;
    });
    let bar = ProgressBar::new(variants.len() as u64);
    let mut rows = Vec::new();
    let mut rows_stages = Vec::new();
    for (name, s) in variants {
        bar.set_message(name);
        let r = fastest_of(&s, duration, repeat)?;
        rows_stages.push(r.stages);
        rows.push((
            name,
            r.ms_per_sim_second(),
            r.mean_error,
            observable_error(&r.series, &reference.series),
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let all_on = rows[0].1;
    let shares = rows_stages.first().copied().unwrap_or_default();
    let mut md = format!(
        "\n## What each effect costs\n\nAt the scene's own point ({} iterations, dt 1/{:.0} s, spacing {} m), {duration} simulated s, fastest of {repeat} runs.\n\n| variant | ms per sim s | saved vs all on | mean error % | observable error % |\n|---|---|---|---|---|\n",
        scene.solver.iterations,
        1.0 / scene.time.substep_dt(),
        scene.fluid.spacing,
    );
    for (name, ms, mean, obs) in rows {
        md += &format!(
            "| {name} | {ms:.0} | {:.1} % | {mean:.3} | {obs:.2} |\n",
            100.0 * (all_on - ms) / all_on
        );
    }
    let total = shares.total().as_secs_f64().max(1e-12);
    md += "\nShare of each stage in the all-on run (one run, so robust to a busy machine; `s_corr` is inside `solve`, the density measurement inside `viscosity`):\n\n| stage | share |\n|---|---|\n";
    for (stage, d) in shares.named() {
        md += &format!("| {stage} | {:.1} % |\n", 100.0 * d.as_secs_f64() / total);
    }
    Ok(md)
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

fn render(args: RenderArgs) -> Result<()> {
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
        let world = load_world(&WorldArgs {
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

/// The jet's height during each note of a score: what `simulate` prints so a run shows
/// the fountain following the melody.
#[derive(Default)]
struct JetLog {
    /// Per note: start time, pitch (-1: rest), pump speed at its end, and per step the
    /// highest particle above the faucet (within 0.5 m of its axis).
    rows: Vec<(f64, f32, f32, Vec<f32>)>,
    /// The note of the last step (`Some(None)`: silence).
    note: Option<Option<music::Note>>,
}

impl JetLog {
    fn step(&mut self, c: &Conductor, world: &World) {
        let note = c.note_at(world.time()).copied();
        if self.note != Some(note) {
            let pitch = note.map_or(-1.0, |n| n.pitch);
            self.rows.push((world.time(), pitch, 0.0, Vec::new()));
            self.note = Some(note);
        }
        self.record(world, c.speed());
    }

    /// Measures the state before the step about to run (after the last one, at the end).
    fn record(&mut self, world: &World, speed: f32) {
        let [cx, cy] = world.params().faucet_center();
        let top = world
            .particles()
            .pos
            .iter()
            .filter(|x| (x.x - cx).hypot(x.y - cy) < 0.5)
            .map(|x| x.z)
            .fold(f32::MIN, f32::max);
        if let Some(r) = self.rows.last_mut() {
            r.2 = speed;
            r.3.push(top);
        }
    }

    fn print(mut self, world: &World) {
        let speed = world.pump().speed;
        self.record(world, speed);
        eprintln!(
            "  time s | pitch | pump m/s | jet top m | rising top m   (second half of each note)"
        );
        for (t, p, s, tops) in &self.rows {
            let pitch = if *p < 0.0 {
                "rest".to_string()
            } else {
                format!("{p:.1}")
            };
            let half = &tops[tops.len() / 2..];
            let top = half.iter().copied().fold(f32::MIN, f32::max);
            eprintln!("{t:>8.3} | {pitch:>5} | {s:>8.2} | {top:>9.2}");
        }
    }
}

fn notes(args: NotesArgs) -> Result<()> {
    let mut sink: Box<dyn NoteSink> = if args.dry_run {
        Box::new(music::JsonLines::new(std::io::BufWriter::new(
            std::io::stdout().lock(),
        )))
    } else {
        // The publishers say whom they found (or warn that nobody listens). RustDDS and
        // ros2-client are quiet: they log errors for the normal wait for a match
        // (subscription counts of a writer not yet in the graph) and for leaving
        // multicast groups on loopback.
        env_logger::Builder::from_env(
            env_logger::Env::default()
                .default_filter_or("warn,rustdds=off,ros2_client=off,fountain=info"),
        )
        .init();
        let mut config = fountain::config::NodeConfig::default();
        if let Some(p) = &args.iox2_prefix {
            config.iox2.prefix = p.clone();
        }
        config
            .validate(std::path::Path::new("(command line)"))
            .context("invalid --iox2-prefix")?;
        let transports: Vec<_> = args
            .transport
            .iter()
            .map(|t| match t {
                cli::NoteTransportArg::Ros2 => music::NoteTransport::Ros2,
                cli::NoteTransportArg::Iox2 => music::NoteTransport::Iox2,
            })
            .collect();
        music::sink::publisher(&config, &transports)?
    };
    let result = play(args.source, sink.as_mut());
    let finished = sink.finish();
    match result {
        // A closed pipe (`| head`) ends the listing, it is not a failure.
        Err(e) if is_broken_pipe(&e) => Ok(()),
        Err(e) => Err(e),
        Ok(()) => match finished {
            Err(music::SinkError::Io(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
            other => Ok(other?),
        },
    }
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    matches!(e.downcast_ref::<music::SinkError>(),
        Some(music::SinkError::Io(io)) if io.kind() == std::io::ErrorKind::BrokenPipe)
}

fn play(source: NotesSource, sink: &mut dyn NoteSink) -> Result<()> {
    let mut send = |n: music::Note| sink.send(&n);
    match source {
        NotesSource::Midi { file, track } => {
            for n in music::midi::load_midi(&file, track)? {
                send(n)?;
            }
        }
        NotesSource::Score { file } => {
            for n in music::score::load_score(&file)? {
                send(n)?;
            }
        }
        NotesSource::Audio(a) => {
            let params = music::audio::AnalysisParams {
                window: a.window,
                hop: a.hop,
                fmin: a.fmin,
                fmax: a.fmax,
                threshold: a.threshold,
                silence_db: a.silence_db,
                ..Default::default()
            };
            if a.file.as_os_str() == "-" {
                let mut tracker = music::audio::PitchTracker::new(params, a.rate)?;
                music::audio::track_pcm_stream(
                    std::io::stdin().lock(),
                    "standard input",
                    &mut tracker,
                    &mut send,
                )??;
            } else {
                let (samples, rate) = music::audio::read_wav(&a.file)?;
                let mut tracker = music::audio::PitchTracker::new(params, rate)?;
                tracker.push(&samples, &mut send)?;
            }
        }
    }
    Ok(())
}

/// The replay node's name before `-r __node:=`.
const REPLAY_NODE: &str = "fountain_replay";

fn replay_ros2(
    args: &ReplayArgs,
    rec: &fountain::transport::mcap::Recording,
    ros: &RosArgs,
) -> Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};

    use fountain::node::SystemClock;
    use fountain::transport::iox2::Iox2Republisher;
    use fountain::transport::replay::{Iox2Target, Kind, Plan, ReplayOptions, Target, play};
    use fountain::transport::ros2::Ros2Republisher;

    let mut config = start_node_process(args.node_config.as_deref(), ros, Some(REPLAY_NODE))?;
    if args.no_iox2 {
        config.iox2.enabled = false;
    }
    if let Some(p) = &args.iox2_prefix {
        config.iox2.prefix = p.clone();
    }
    args.web.apply(&mut config.web);
    let (node_name, fqn) = apply_ros_names(&mut config, ros, REPLAY_NODE);
    config
        .validate(std::path::Path::new("(command line)"))
        .context("invalid node settings")?;
    // The replay node declares only ros2-client's built-in use_sim_time.
    for p in ros.parameters(&fqn).context("invalid --ros-args")? {
        match (p.name.as_str(), &p.value) {
            ("use_sim_time", ros2_client::ParameterValue::Boolean(_)) => config
                .ros2
                .parameters
                .push((p.name.clone(), p.value.clone())),
            _ => anyhow::bail!(
                "parameter {} from {}: the replay node {fqn} declares only use_sim_time (a bool)",
                p.name,
                p.origin
            ),
        }
    }
    let options = ReplayOptions {
        rate: args.rate,
        looping: args.looping,
        start: args.start,
        topics: args.topics.clone(),
    };
    let plan = Plan::new(rec, &options)?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("cannot install the SIGINT/SIGTERM handler")?;
    }
    let mut ros2 = if config.ros2.enabled {
        Some(
            Ros2Republisher::create(&config, &node_name, &plan.topics)
                .context("cannot start the ROS 2 publishers")?,
        )
    } else {
        None
    };
    let (points, density) = (plan.plays(Kind::Points), plan.plays(Kind::Density));
    let mut iox2 = if config.iox2.enabled && (points || density) {
        // The largest cloud sizes the shared memory (32 bytes a point).
        let most = plan
            .items
            .iter()
            .filter(|p| p.kind == Kind::Points)
            .map(|p| rec.messages[p.index].data.len() / 32)
            .max()
            .unwrap_or(1);
        Some(
            Iox2Republisher::create(&config, most, (points, density))
                .context("cannot start the iceoryx2 publishers")?,
        )
    } else {
        None
    };
    let mut web = if config.web.enabled {
        let scene = rec
            .metadata
            .get("scene")
            .and_then(|t| fountain::config::parse_recorded_scene(t).ok());
        let w = fountain::transport::web::WebTarget::create(&config.web, scene.as_ref())
            .context("cannot start the web view")?;
        log::info!("web view at {}", w.server().url());
        Some(w)
    } else {
        None
    };
    if ros2.is_none() && iox2.is_none() && web.is_none() {
        anyhow::bail!("nothing to republish on: ROS 2, iceoryx2 and the web view are all off");
    }
    if args.wait_for_subscribers
        && let Some(r) = &ros2
    {
        let mut said = false;
        loop {
            let missing = r.unmatched();
            if missing.is_empty() || stop.load(Ordering::Relaxed) {
                break;
            }
            if !said && !args.quiet {
                eprintln!("waiting for subscribers on {}", missing.join(", "));
                said = true;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
    let total_ms = (plan.duration_ns / 1_000_000).max(1);
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        // Draws only on a terminal.
        ProgressBar::new(total_ms)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} replay x{msg} [{bar:30}] {pos}/{len} ms recorded, eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_message(format!("{}", args.rate));
    let mut iox2_target = iox2.as_mut().map(|i| Iox2Target::new(i.outputs()));
    let mut targets: Vec<&mut dyn Target> = Vec::new();
    if let Some(t) = iox2_target.as_mut() {
        targets.push(t);
    }
    if let Some(w) = web.as_mut() {
        targets.push(w);
    }
    if let Some(r) = ros2.as_mut() {
        targets.push(r);
    }
    let stats = play(
        rec,
        &plan,
        &options,
        &SystemClock::default(),
        &mut targets,
        &stop,
        |at| bar.set_position(at / 1_000_000),
    );
    bar.finish_and_clear();
    drop(targets);
    // ros2-client cannot wait for acknowledgements: give reliable readers a moment to get
    // the last samples (repair needs the participant alive) before it goes away.
    if ros2.is_some() && !stats.stopped {
        let until = std::time::Instant::now() + std::time::Duration::from_millis(500);
        while std::time::Instant::now() < until && !stop.load(Ordering::Relaxed) {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
    if !args.quiet {
        eprintln!(
            "replayed {} messages of {} topics ({:.3} s recorded, rate {}), {} pass{}{}; latest send {:.1} ms behind schedule{}{}{}",
            stats.sent,
            [
                &plan.topics.points,
                &plan.topics.density,
                &plan.topics.diagnostics,
                &plan.topics.markers,
                &plan.topics.clock
            ]
            .iter()
            .filter(|t| t.is_some())
            .count(),
            plan.duration_ns as f64 * 1e-9,
            args.rate,
            stats.passes,
            if stats.passes == 1 { "" } else { "es" },
            if stats.stopped { ", stopped" } else { "" },
            stats.max_late.as_secs_f64() * 1e3,
            match &ros2 {
                Some(r) => format!(", {} samples dropped for full ROS 2 readers", r.dropped()),
                None => String::new(),
            },
            if stats.undecodable > 0 {
                format!(", {} undecodable messages skipped", stats.undecodable)
            } else {
                String::new()
            },
            if stats.failed > 0 {
                format!(", {} sends failed", stats.failed)
            } else {
                String::new()
            },
        );
    }
    Ok(())
}
