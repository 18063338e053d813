//! `fountain replay`: republish a recording, or re-simulate it and compare it bit for bit.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use fountain::ros_args::RosArgs;

use super::{WebArgs, apply_ros_names, start_node_process};

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording: an MCAP file or a rosbag2 bag directory.
    pub file: PathBuf,
    /// Re-simulate from the recorded scene, seed and inputs and compare every frame.
    #[arg(long)]
    pub resimulate: bool,
    /// Playback speed factor (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Start over at the end, until SIGINT/SIGTERM.
    #[arg(long = "loop")]
    pub looping: bool,
    /// Skip the first S seconds of the recording.
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// Only these topics, comma-separated (default: every recorded output; the recorded
    /// inputs are never republished).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Node settings for the publishers (ROS 2 domain, discovery range, depth; iceoryx2
    /// prefix), as for `fountain run`. Default: built-in defaults (127.0.0.1 only).
    #[arg(long, value_name = "FILE")]
    pub node_config: Option<PathBuf>,
    /// Before playing, wait until every republished ROS 2 topic has a subscriber.
    #[arg(long)]
    pub wait_for_subscribers: bool,
    /// Do not republish on iceoryx2 (iox2.enabled = false).
    #[arg(long)]
    pub no_iox2: bool,
    /// Override iox2.prefix (service names `<prefix>/particles`, ...).
    #[arg(long, value_name = "PREFIX")]
    pub iox2_prefix: Option<String>,
    /// Show the replay in the web view (the controls are off: a recording takes no
    /// inputs).
    #[command(flatten)]
    pub web: WebArgs,
}

pub(super) fn replay(args: ReplayArgs, ros: RosArgs) -> Result<()> {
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
            .and_then(|t| fountain::config::parse_recorded_scene(t).ok())
            .map(|s| s.sim);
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
        r.wait_for_subscribers(&stop, |missing| {
            if !args.quiet {
                eprintln!("waiting for subscribers on {}", missing.join(", "));
            }
        });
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
    if let (Some(r), false) = (&ros2, stats.stopped) {
        r.linger(&stop);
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
