//! The `fountain` binary: a thin front end over the library.

mod cli;

use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

use cli::{
    BenchCommand, BenchStepArgs, Cli, Command, NotesArgs, NotesSource, RunArgs, SimulateArgs,
    WorldArgs,
};
use fountain::music::{self, Conductor, NoteSink};
use fountain::offline::{DiagnosticsCsv, write_positions};
use fountain::sim::{MonotonicClock, World};

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(args) => run(args),
        Command::Simulate(args) => simulate(args),
        Command::Bench(BenchCommand::Step(args)) => bench_step(args),
        Command::Notes(args) => notes(args),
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
    let mut node = Node::new(world, SystemClock::default(), options);
    if let Some(sink) = sink {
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
    let mut conductor = Conductor::from_scene(world.params());
    let mut jet = conductor.as_ref().map(|_| JetLog::default());
    let started = std::time::Instant::now();
    pool.install(|| -> Result<()> {
        for _ in 0..args.steps {
            if let Some(c) = conductor.as_mut() {
                let t = world.time();
                world.set_pump(c.advance(t))?;
                if let Some(log) = jet.as_mut() {
                    log.step(c, &world);
                }
            }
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
    if let (Some(log), false) = (jet, args.quiet) {
        log.print(&world);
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
        music::sink::publisher()?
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
