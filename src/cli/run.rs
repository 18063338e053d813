//! `fountain run`: the node, paced to real time, publishing on ROS 2, iceoryx2 and the web view.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;

use fountain::ros_args::RosArgs;
use fountain::sim::World;

use super::{
    RecordArgs, WebArgs, WorldArgs, apply_ros_names, global_pool, load_world, points_rate,
    recorder, start_node_process,
};

#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub world: WorldArgs,
    /// Stop after this many steps (default: run until SIGINT/SIGTERM).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Start paused (step with the /fountain/step service, go on with /fountain/resume).
    #[arg(long)]
    pub paused: bool,
    /// Step as fast as possible instead of at real time.
    #[arg(long)]
    pub as_fast_as_possible: bool,
    /// Node settings (TOML; see config/node.toml). Default: built-in defaults.
    #[arg(long, value_name = "FILE")]
    pub node_config: Option<PathBuf>,
    /// Override points.rate_hz (Hz in simulated time; 0 = every step).
    #[arg(long, value_parser = points_rate)]
    pub points_rate: Option<f64>,
    /// Override ros2.namespace.
    #[arg(long)]
    pub namespace: Option<String>,
    /// Turn the iceoryx2 shared-memory adapter off (iox2.enabled = false).
    #[arg(long)]
    pub no_iox2: bool,
    /// Keep real time by letting the governor lower the substeps, stop the solve at a
    /// target, over-relax its steps and lower the solver iterations when a step
    /// overruns, and raise them with slack (governor.enabled = true; see config/node.toml).
    #[arg(long, conflicts_with = "as_fast_as_possible")]
    pub governor: bool,
    /// Override iox2.prefix (service names `<prefix>/particles`, ...).
    #[arg(long, value_name = "PREFIX")]
    pub iox2_prefix: Option<String>,
    /// Record the run (outputs and applied inputs, wall-time stamps) to this MCAP file, or,
    /// for a path without `.mcap`, to a new rosbag2 bag directory (`DIR/DIR_0.mcap` beside
    /// `metadata.yaml`, as `ros2 bag record -s mcap -o DIR` writes).
    #[arg(long, value_name = "FILE.mcap|DIR")]
    pub record: Option<PathBuf>,
    #[command(flatten)]
    pub record_options: RecordArgs,
    #[command(flatten)]
    pub web: WebArgs,
}

pub(super) fn run(args: RunArgs, ros: RosArgs) -> Result<()> {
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
    let (world, music) = load_world(&args.world)?;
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
        music: music.clone(),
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
            let options = fountain::transport::mcap::RecorderOptions::for_node(&config);
            // A path without `.mcap` is a rosbag2 bag directory, as `ros2 bag record -o`.
            let bag = fountain::transport::bag::is_bag_path(path);
            let rec = recorder(
                path,
                &args.world,
                &world,
                &music,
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
                ", real time, governor on ({}..={} iterations, substeps {}{}{})",
                g.floor,
                g.ceiling,
                super::substep_range(&g),
                match g.target_error {
                    Some(_) => format!(
                        ", a solve target of {} % before an iteration",
                        config.governor.target_error
                    ),
                    None => String::new(),
                },
                match g.over_relaxation {
                    Some(_) => format!(
                        ", then over-relaxed steps (ω = {})",
                        config.governor.over_relaxation
                    ),
                    None => String::new(),
                }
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
            "governor: {} steps at {:.2} iterations on average ({}..={}) and {:.2} substeps ({}), {}, {}, lowered {} times, raised {} times, {} steps behind at the floor; now {} iterations",
            g.observed.0,
            g.mean_iterations(),
            g.floor,
            g.ceiling,
            g.mean_substeps(),
            super::substep_range(g),
            super::target_use(g),
            super::relaxation_use(g),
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
pub(super) fn web_sink(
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
