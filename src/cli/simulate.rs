//! `fountain simulate`: the node's own loop ([`Node`]), headless, as fast as possible (or
//! paced to real time with `--governor`), with the CSV writer, the recorder, the jet log
//! and the progress bar as its sinks: what `run` records of a governed run, this records
//! too.

use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::atomic::AtomicBool;

use anyhow::Result;
use clap::Args;
use indicatif::ProgressBar;

use fountain::bench::TimedSink;
use fountain::frame::Frame;
use fountain::node::{Node, NodeOptions, Sink, SinkError, Status, SystemClock};
use fountain::offline::{DiagnosticsCsv, JetLog, RunSummary, write_positions};
use fountain::sim::World;

use super::{
    RecordArgs, WorldArgs, global_pool, load_world_at, points_rate, progress_bar, recorder,
};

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
    /// Quality preset: fast, balanced or accurate (substeps and iterations; overrides
    /// the scene's).
    #[arg(long)]
    pub quality: Option<fountain::sim::Quality>,
    /// Pace to real time (one step per `time.dt` of wall time) and let the real-time
    /// governor lower the substeps, stop the solve at a target, over-relax its steps and
    /// lower the solver iterations when a step overruns and raise them again with slack; the diagnostics CSV's `substeps` and
    /// `iterations` columns show what each step ran.
    #[arg(long)]
    pub governor: bool,
    /// The fewest iterations the governor may go down to.
    #[arg(long, default_value_t = fountain::config::node::DEFAULT_FLOOR, requires = "governor",
          value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub governor_floor: u32,
    /// The longest substep the governor may go to before it takes an iteration, s (0
    /// keeps the scene's substeps): it lowers the substeps first, down to the fewest
    /// that keep a substep this short.
    #[arg(long, value_name = "S", requires = "governor",
          default_value_t = fountain::config::node::DEFAULT_LONGEST_SUBSTEP,
          value_parser = longest_substep)]
    pub governor_longest_substep: f32,
    /// The mean compression, %, at which the governor may stop a substep's solve before
    /// it takes an iteration (0 keeps the scene's solve, as does a scene whose
    /// `solver.target_error` is this loose already).
    #[arg(long, value_name = "PERCENT", requires = "governor",
          default_value_t = fountain::config::node::DEFAULT_TARGET_ERROR,
          value_parser = target_error)]
    pub governor_target_error: f32,
    /// The over-relaxation ω the governor may give the solve's steps once the solve
    /// stops at a target, before it takes an iteration (1 keeps the scene's steps, as does
    /// a scene whose `solver.over_relaxation` is this high already).
    #[arg(long, value_name = "OMEGA", requires = "governor",
          default_value_t = fountain::config::node::DEFAULT_OVER_RELAXATION,
          value_parser = over_relaxation)]
    pub governor_over_relaxation: f32,
    /// Record every step to this MCAP file (simulation-time stamps).
    #[arg(long, short = 'o', value_name = "FILE.mcap")]
    pub output: Option<PathBuf>,
    /// `/fountain/points` rate in the recording, simulated Hz (0 = every step).
    #[arg(long, default_value_t = 0.0, value_parser = points_rate)]
    pub points_rate: f64,
    #[command(flatten)]
    pub record: RecordArgs,
    /// Exit with an error (status 1) if any step blew up: velocities clamped at the
    /// substep cap's speed limit, water more than 4 times as fast as a fall across the
    /// basin and the pump allow, or a density beyond 3 ρ0 (without it: a warning).
    #[arg(long)]
    pub strict: bool,
}

pub(super) fn simulate(args: SimulateArgs) -> Result<()> {
    global_pool(args.world.threads)?;
    let (world, music) = load_world_at(&args.world, args.quality)?;
    // Open the outputs before the first step, so a bad path fails at once.
    let csv = args
        .diagnostics
        .as_ref()
        .map(DiagnosticsCsv::create)
        .transpose()?;
    let recording = match &args.output {
        Some(path) => Some(recorder(
            path,
            &args.world,
            &world,
            &music,
            &args.record,
            Default::default(),
            false,
        )?),
        None => None,
    };
    let mut options = NodeOptions {
        max_steps: Some(args.steps),
        points_rate_hz: args.points_rate,
        music,
        ..Default::default()
    };
    // Without the governor: as fast as possible. With it: paced to real time, as the node.
    options.pacing.real_time = args.governor;
    options.governor.enabled = args.governor;
    options.governor.floor = args.governor_floor;
    options.governor.longest_substep = args.governor_longest_substep;
    options.governor.target_error = args.governor_target_error;
    options.governor.over_relaxation = args.governor_over_relaxation;
    let mut node = Node::new(world, SystemClock::default(), options);
    let summary = Rc::new(RefCell::new(RunSummary::default()));
    node.add_sink(Box::new(summary.clone()));
    if let Some(csv) = csv {
        node.add_sink(Box::new(csv));
    }
    let mut recorded = None;
    if let Some(rec) = recording {
        let path = rec.path().to_path_buf();
        let rec = Rc::new(RefCell::new(rec));
        let (timed, write_cost) = TimedSink::new(Box::new(rec.clone()));
        node.add_sink(Box::new(timed));
        recorded = Some((path, rec, write_cost));
    }
    let jet = JetLog::new(node.music(), node.world().params(), node.frame())
        .map(|j| Rc::new(RefCell::new(j)));
    if let Some(jet) = &jet {
        node.add_sink(Box::new(jet.clone()));
    }
    let bar = progress_bar(args.steps, args.quiet);
    bar.set_message(node.world().params().name.clone());
    node.add_sink(Box::new(Progress(
        bar.clone(),
        node.world().params().name.clone(),
    )));
    let started = std::time::Instant::now();
    let errors = node.run(&AtomicBool::new(false));
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    if let Some(e) = errors.into_iter().next() {
        return Err(e.into());
    }
    let world = node.world();
    if let (Some((path, rec, write_cost)), false) = (&recorded, args.quiet) {
        let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        let bytes = rec.borrow().bytes_written();
        let write_cost = *write_cost.lock().expect("write cost");
        eprintln!(
            "recorded {}: {} bytes ({:.2} MB) from {} message bytes (ratio {:.2}), write cost {:.2} ms per frame",
            path.display(),
            len,
            len as f64 / 1e6,
            bytes,
            bytes as f64 / len.max(1) as f64,
            write_cost.as_secs_f64() * 1e3 / args.steps.max(1) as f64,
        );
    }
    if let Some(path) = &args.positions {
        write_positions(path, &world.positions_by_id())?;
    }
    if let (Some(jet), false) = (&jet, args.quiet) {
        eprint!("{}", jet.borrow().table());
    }
    let summary = summary.borrow();
    if let Some((step, why)) = &summary.first_blowup {
        let what = format!(
            "the solve blew up in {} of {} steps, first at step {step}: {why}",
            summary.blowups, args.steps
        );
        anyhow::ensure!(!args.strict, "--strict: {what}");
        if !args.quiet {
            eprintln!("warning: {what}; the outputs were written, but they are not physics");
        }
    }
    if !args.quiet {
        report(&args, world, node.status(), &summary, wall);
    }
    Ok(())
}

/// The run's summary on standard error.
fn report(args: &SimulateArgs, world: &World, status: &Status, summary: &RunSummary, wall: f64) {
    let d = world.diagnostics();
    let scene = world.params();
    eprintln!(
        "{}: {} steps ({} substeps each) of {} particles in {:.2} s ({:.0} particle-steps/s); t = {:.3} s, mean density {:.1} (error {:.3} %), max speed {:.2} m/s",
        scene.name,
        args.steps,
        scene.time.substeps,
        world.len(),
        wall,
        (args.steps as f64 * world.len() as f64) / wall,
        d.time,
        d.mean_density,
        d.mean_error,
        d.max_speed,
    );
    if summary.most_substeps > scene.time.substeps {
        eprintln!(
            "CFL limit: up to {} substeps a step (the scene asks for {})",
            summary.most_substeps, scene.time.substeps
        );
    }
    if summary.clamped_steps > 0 {
        eprintln!(
            "warning: the CFL limit could not hold {} steps within time.max_substeps; their speeds or moves were clamped",
            summary.clamped_steps
        );
    }
    if let (Some(g), true) = (&status.governor, args.steps > 0) {
        let (_, least, most) = summary.iterations;
        eprintln!(
            "governor: real-time factor {:.3} (simulated s per wall s), {} of {} steps behind at the floor, iterations {least}..={most} (mean {:.2}), substeps {} (mean {:.2}), {}, {}, lowered {} times, raised {} times",
            d.time / wall,
            g.behind,
            args.steps,
            summary.mean_iterations(),
            super::substep_range(g),
            g.mean_substeps(),
            super::target_use(g),
            super::relaxation_use(g),
            g.lowered,
            g.raised,
        );
    }
}

/// `--governor-longest-substep`: the range the node config's `governor.longest_substep`
/// takes.
fn longest_substep(s: &str) -> Result<f32, String> {
    use fountain::config::node::{LONGEST_SUBSTEPS, LONGEST_SUBSTEPS_TEXT};
    f32_within(s, LONGEST_SUBSTEPS, LONGEST_SUBSTEPS_TEXT)
}

/// `--governor-target-error`: the range the node config's `governor.target_error` takes.
fn target_error(s: &str) -> Result<f32, String> {
    use fountain::config::node::{TARGET_ERRORS, TARGET_ERRORS_TEXT};
    f32_within(s, TARGET_ERRORS, TARGET_ERRORS_TEXT)
}

/// `--governor-over-relaxation`: the range the node config's `governor.over_relaxation`
/// takes.
fn over_relaxation(s: &str) -> Result<f32, String> {
    use fountain::config::node::{OVER_RELAXATIONS, OVER_RELAXATIONS_TEXT};
    f32_within(s, OVER_RELAXATIONS, OVER_RELAXATIONS_TEXT)
}

/// A flag's number, refused outside `range` (named `allowed` in the error; NaN is
/// outside every range).
fn f32_within(s: &str, range: std::ops::RangeInclusive<f32>, allowed: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("{e}"))?;
    if range.contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not in {allowed}"))
    }
}

/// The progress bar as a sink: a tick per frame, and the governor's iterations.
struct Progress(ProgressBar, String);

impl Sink for Progress {
    fn name(&self) -> &'static str {
        "progress"
    }
    fn publish(&mut self, _: &Frame, status: &Status) -> Result<(), SinkError> {
        if let Some(g) = &status.governor {
            self.0
                .set_message(format!("{} ({} it)", self.1, g.iterations));
        }
        self.0.inc(1);
        Ok(())
    }
}
