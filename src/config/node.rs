//! Node settings (`fountain run`): strict TOML, every key documented in
//! `config/node.toml`, every value validated. Command-line flags override the file.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Default node name.
pub const DEFAULT_NODE_NAME: &str = "fountain";
/// Default points publish rate, Hz.
pub const DEFAULT_POINTS_RATE_HZ: f64 = 30.0;
/// Real-time factor under which the node warns that it cannot keep up.
pub const DEFAULT_WARN_BELOW_RTF: f32 = 0.9;

/// Everything `fountain run` reads from its node file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeConfig {
    /// Pacing of the loop.
    pub pacing: PacingConfig,
    /// The `/fountain/points` cloud.
    pub points: PointsConfig,
    /// The ROS 2 adapter.
    pub ros2: Ros2Config,
    /// The iceoryx2 shared-memory adapter.
    pub iox2: Iox2Config,
    /// The real-time governor.
    pub governor: GovernorConfig,
    /// The web view (`--web`).
    pub web: WebConfig,
}

/// How the loop keeps time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PacingConfig {
    /// Pace simulated time to the wall clock (default: `true`); `false` steps as fast as
    /// possible (`--as-fast-as-possible`).
    pub real_time: bool,
    /// Warn when the real-time factor falls below this (default: `0.9`), `0..=1`.
    pub warn_below_rtf: f32,
    /// At most one "cannot keep up" warning per this many wall seconds (default: `5`).
    pub warn_period: f64,
}

impl Default for PacingConfig {
    fn default() -> Self {
        Self {
            real_time: true,
            warn_below_rtf: DEFAULT_WARN_BELOW_RTF,
            warn_period: 5.0,
        }
    }
}

/// The point cloud's rate and size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PointsConfig {
    /// Publish rate in simulated Hz (default: `30`); `0` = every step.
    pub rate_hz: f64,
    /// Publish every `decimation`-th particle (default: `1`, all of them), `1..=1000`.
    pub decimation: u32,
}

impl Default for PointsConfig {
    fn default() -> Self {
        Self {
            rate_hz: DEFAULT_POINTS_RATE_HZ,
            decimation: 1,
        }
    }
}

/// Which networks the DDS participant may use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DiscoveryRange {
    /// 127.0.0.1 only (the default).
    #[default]
    Localhost,
    /// Every interface (multicast discovery on the local subnet).
    Subnet,
}

/// The ROS 2 adapter's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// Start the ROS 2 adapter (default: `true`).
    pub enabled: bool,
    /// Node name (default: `"fountain"`); topics are `/<namespace>/<name>/points`, ...
    pub name: String,
    /// Node namespace (default: `"/"`).
    pub namespace: String,
    /// `frame_id` of every header (default: `"map"`).
    pub frame_id: String,
    /// DDS domain (default: none = `ROS_DOMAIN_ID`, else 0), `0..=232`.
    pub domain_id: Option<u16>,
    /// Networks the participant uses (default: `localhost`). `ROS_AUTOMATIC_DISCOVERY_RANGE`
    /// may narrow it to `LOCALHOST`, never widen it.
    pub discovery_range: DiscoveryRange,
    /// `/diagnostics` rate, simulated Hz (default: `1`), `> 0`.
    pub diagnostics_rate_hz: f64,
    /// `/fountain/markers` rate, simulated Hz (default: `1`), `> 0`.
    pub markers_rate_hz: f64,
    /// Keep-last depth of every publisher (default: `2`), `1..=100`. Small, so a slow
    /// reader costs memory for two samples at most.
    pub depth: usize,
    /// Topic and service remap rules from `--ros-args -r FROM:=TO` (never from the file);
    /// `__node` and `__ns` rules are applied to `name` and `namespace` instead.
    #[serde(skip)]
    pub remaps: Vec<crate::ros_args::Remap>,
    /// Start values of the node's parameters from `--ros-args -p` and `--params-file`
    /// (never from the file), already validated.
    #[serde(skip)]
    pub parameters: Vec<(String, ros2_client::ParameterValue)>,
}

impl Ros2Config {
    /// The name the node gives its topic or service `full` (absolute) under [`Self::remaps`].
    pub fn resolve(&self, full: &str) -> String {
        crate::ros_args::remap_name(&self.remaps, full, &self.namespace, &self.name)
    }

    /// The start value of parameter `name` from `--ros-args`, if any.
    pub fn parameter(&self, name: &str) -> Option<&ros2_client::ParameterValue> {
        self.parameters
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
    }
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            enabled: true,
            name: DEFAULT_NODE_NAME.into(),
            namespace: "/".into(),
            frame_id: "map".into(),
            domain_id: None,
            discovery_range: DiscoveryRange::Localhost,
            diagnostics_rate_hz: 1.0,
            markers_rate_hz: 1.0,
            depth: 2,
            remaps: Vec::new(),
            parameters: Vec::new(),
        }
    }
}

/// The iceoryx2 shared-memory adapter's settings (`[iox2]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Iox2Config {
    /// Start the adapter (default: `true`).
    pub enabled: bool,
    /// Prefix of every service name (default: `"fountain"`): `<prefix>/particles`,
    /// `<prefix>/density`, `<prefix>/frame_ready`, `<prefix>/pump`, `<prefix>/note`.
    /// Two nodes with different prefixes never see each other's samples.
    pub prefix: String,
    /// Most concurrent readers of each output service (default: `8`), `1..=64`.
    pub max_readers: usize,
    /// Frames a reader may have queued and not yet taken (default: `2`), `1..=16`. When
    /// it is full the oldest frame is dropped (safe overflow): a slow reader never blocks
    /// the node, it sees a gap in `FrameHeader::step`.
    pub reader_buffer: usize,
    /// Most concurrent writers of `pump` and `note` (default: `8`), `1..=64`.
    pub max_writers: usize,
}

impl Default for Iox2Config {
    fn default() -> Self {
        Self {
            enabled: true,
            prefix: "fountain".into(),
            max_readers: 8,
            reader_buffer: 2,
            max_writers: 8,
        }
    }
}

/// The real-time governor (`[governor]`): with it on, a paced node that overruns its
/// step budget (the scene's `time.dt` of wall time per step, publishing included)
/// lowers the substeps, down to those of `longest_substep`, then stops the solve at
/// `target_error`, then over-relaxes its steps to `over_relaxation`, then lowers the
/// solver iterations, down to `floor`, and raises them again, up to `ceiling`, the
/// scene's steps, solve and substeps, when there is slack (see [`crate::sim::governor`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GovernorConfig {
    /// Let the governor choose the substeps and iterations (default: `false`;
    /// `--governor` turns it on). Needs `pacing.real_time`: without pacing there is no
    /// budget to keep.
    pub enabled: bool,
    /// Fewest iterations it goes down to (default: [`DEFAULT_FLOOR`] = `2`), `1..=1000`.
    pub floor: u32,
    /// Most iterations it goes up to, and where it starts (default: none = the scene's
    /// `solver.iterations`), `floor..=1000`. The `solver_iterations` parameter sets it
    /// live.
    pub ceiling: Option<u32>,
    /// A step (with its publishing) longer than this share of the budget lowers the
    /// iterations (default: `0.9`), `slack < overrun <= 1`.
    pub overrun: f32,
    /// A step shorter than this share of the budget counts as slack (default: `0.6`),
    /// `0 < slack < overrun`.
    pub slack: f32,
    /// Consecutive slack steps before it raises the iterations by one (default: `10`),
    /// `1..=100000`.
    pub patience: u32,
    /// The longest substep it may go to, s, before it takes an iteration (default:
    /// [`DEFAULT_LONGEST_SUBSTEP`], 1/120 s: 2 substeps of a 1/60 s frame), `0..=0.1`; `0`
    /// keeps the scene's substeps. It lowers the substeps from the scene's
    /// `time.substeps` to the fewest that keep a substep this short, and raises them back
    /// before the effects (see [`crate::sim::governor`]).
    pub longest_substep: f32,
    /// The mean compression, %, it may stop a substep's solve at before it takes an
    /// iteration (default: [`DEFAULT_TARGET_ERROR`], 0.05 %), `0..=100`; `0` keeps the
    /// scene's solve, and so does a scene whose `solver.target_error` is this loose
    /// already. Raised back before the substeps (see [`crate::sim::governor`]).
    pub target_error: f32,
    /// The over-relaxation ω it may give the solve's steps once the solve stops at a
    /// target, before it takes an iteration (default: [`DEFAULT_OVER_RELAXATION`],
    /// 1.45), `1..=1.5`; `1` keeps the scene's steps, and so does a scene whose
    /// `solver.over_relaxation` is this high already, or one whose solve runs every
    /// iteration (`solver.target_error` none and `target_error = 0`): over-relaxed steps
    /// save only where a target stops the solve. Restored before the target.
    pub over_relaxation: f32,
}

/// Default [`GovernorConfig::floor`]: 2 iterations. Below it, at substeps of 1/120 s,
/// `fountain bench converge` measures a resting column losing 10.9 % of its volume and a
/// closed tank's frame gaining energy (2 iterations: 3.4 %, and none gains).
pub const DEFAULT_FLOOR: u32 = 2;

/// The values [`GovernorConfig::longest_substep`] takes (the config file and
/// `simulate --governor-longest-substep` check the same range), and how errors name it.
pub const LONGEST_SUBSTEPS: std::ops::RangeInclusive<f32> = 0.0..=0.1;
/// [`LONGEST_SUBSTEPS`] in words.
pub const LONGEST_SUBSTEPS_TEXT: &str = "0..=0.1 s (0 keeps the scene's substeps)";

/// Default [`GovernorConfig::target_error`]: 0.05 %, the shipped fountain's
/// `solver.target_error`, where `fountain bench realtime` measures its solve 1.45–1.49×
/// faster with its volume unchanged and its mean compression within 0.035 percentage
/// points of the full solve's (docs/BENCHMARKS.md, "Real time").
pub const DEFAULT_TARGET_ERROR: f32 = 0.05;

/// The values [`GovernorConfig::target_error`] takes (the config file and
/// `simulate --governor-target-error` check the same range), and how errors name it.
pub const TARGET_ERRORS: std::ops::RangeInclusive<f32> = 0.0..=100.0;
/// [`TARGET_ERRORS`] in words.
pub const TARGET_ERRORS_TEXT: &str = "0..=100 % (0 keeps the scene's solve)";

/// Default [`GovernorConfig::over_relaxation`]: 1.45, the shipped fountain's
/// `solver.over_relaxation`, where at 2 substeps and a target of 0.05 % the solve mostly
/// meets its target in 2 corrections instead of the cap of 4, a margin inside the bound
/// of 1.5 (docs/SOLVER.md, "Over-relaxed steps").
pub const DEFAULT_OVER_RELAXATION: f32 = 1.45;

/// The values [`GovernorConfig::over_relaxation`] takes (the config file and
/// `simulate --governor-over-relaxation` check the same range), and how errors name it.
pub const OVER_RELAXATIONS: std::ops::RangeInclusive<f32> =
    1.0..=crate::sim::params::MAX_OVER_RELAXATION;
/// [`OVER_RELAXATIONS`] in words.
pub const OVER_RELAXATIONS_TEXT: &str = "1..=1.5 (1 keeps the scene's steps)";

/// Default [`GovernorConfig::longest_substep`]: 1/120 s, where `fountain bench converge`
/// measures the jets within 1 % of ballistic at 4 iterations.
pub const DEFAULT_LONGEST_SUBSTEP: f32 = 1.0 / 120.0;

impl Default for GovernorConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            floor: DEFAULT_FLOOR,
            ceiling: None,
            overrun: 0.9,
            slack: 0.6,
            patience: 10,
            longest_substep: DEFAULT_LONGEST_SUBSTEP,
            target_error: DEFAULT_TARGET_ERROR,
            over_relaxation: DEFAULT_OVER_RELAXATION,
        }
    }
}

/// Default address of the web view.
pub const DEFAULT_WEB_ADDRESS: &str = "127.0.0.1:8080";

/// The web view (`[web]`, `--web [ADDR]`): a page and a WebSocket on their own threads
/// (see [`crate::transport::web`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WebConfig {
    /// Serve the web view (default: `false`; `--web` turns it on).
    pub enabled: bool,
    /// `IP:PORT` to listen on (default: `"127.0.0.1:8080"`; port 0: any free port, the
    /// log says which). Loopback only unless `allow_remote`.
    pub address: String,
    /// Allow an address other than loopback (default: `false`; `--web-allow-remote`).
    /// Anyone who can reach it can pause, reset and drive the fountain.
    pub allow_remote: bool,
    /// Most pages attached at once (default: `8`), `1..=64`; more are refused.
    pub max_clients: usize,
    /// Frames sent to the pages, simulated Hz (default: `30`), `1..=240`.
    pub rate_hz: f64,
}

impl Default for WebConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            address: DEFAULT_WEB_ADDRESS.into(),
            allow_remote: false,
            max_clients: 8,
            rate_hz: 30.0,
        }
    }
}

/// Why a node file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum NodeConfigError {
    /// The file could not be read.
    #[error("cannot read node file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Not valid TOML, or an unknown or mistyped key.
    #[error("node file {path} is malformed: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's description.
        message: String,
    },
    /// A value out of range.
    #[error("node file {path}: {key} = {value} is outside {allowed}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Dotted key.
        key: &'static str,
        /// The value given.
        value: String,
        /// The allowed range.
        allowed: &'static str,
    },
}

impl NodeConfig {
    /// Checks every value; `path` is for the message.
    pub fn validate(&self, path: &Path) -> Result<(), NodeConfigError> {
        let bad = |key, value: String, allowed| {
            Err(NodeConfigError::Invalid {
                path: path.into(),
                key,
                value,
                allowed,
            })
        };
        let p = &self.pacing;
        if !(0.0..=1.0).contains(&p.warn_below_rtf) {
            return bad(
                "pacing.warn_below_rtf",
                p.warn_below_rtf.to_string(),
                "0..=1",
            );
        }
        if !(p.warn_period.is_finite() && p.warn_period > 0.0) {
            return bad("pacing.warn_period", p.warn_period.to_string(), "> 0 s");
        }
        let pts = &self.points;
        if !(pts.rate_hz.is_finite() && (0.0..=1000.0).contains(&pts.rate_hz)) {
            return bad("points.rate_hz", pts.rate_hz.to_string(), "0..=1000 Hz");
        }
        if !(1..=1000).contains(&pts.decimation) {
            return bad("points.decimation", pts.decimation.to_string(), "1..=1000");
        }
        let r = &self.ros2;
        if let Some(d) = r.domain_id
            && d > 232
        {
            return bad("ros2.domain_id", d.to_string(), "0..=232");
        }
        for (key, v) in [
            ("ros2.diagnostics_rate_hz", r.diagnostics_rate_hz),
            ("ros2.markers_rate_hz", r.markers_rate_hz),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1000.0) {
                return bad(key, v.to_string(), "0 < rate <= 1000 Hz");
            }
        }
        if !(1..=100).contains(&r.depth) {
            return bad("ros2.depth", r.depth.to_string(), "1..=100");
        }
        if ros2_client::NodeName::new(&r.namespace, &r.name).is_err() {
            return bad(
                "ros2.name/namespace",
                format!("{:?} in {:?}", r.name, r.namespace),
                "a valid ROS 2 node name and absolute namespace",
            );
        }
        if r.frame_id.is_empty() {
            return bad("ros2.frame_id", "\"\"".into(), "a non-empty frame name");
        }
        let g = &self.governor;
        if !(1..=1000).contains(&g.floor) {
            return bad("governor.floor", g.floor.to_string(), "1..=1000");
        }
        if let Some(c) = g.ceiling
            && !(g.floor..=1000).contains(&c)
        {
            return bad("governor.ceiling", c.to_string(), "governor.floor..=1000");
        }
        if !(g.overrun > 0.0 && g.overrun <= 1.0) {
            return bad(
                "governor.overrun",
                g.overrun.to_string(),
                "0 < overrun <= 1",
            );
        }
        if !(g.slack > 0.0 && g.slack < g.overrun) {
            return bad(
                "governor.slack",
                g.slack.to_string(),
                "0 < slack < governor.overrun",
            );
        }
        if !(1..=100_000).contains(&g.patience) {
            return bad("governor.patience", g.patience.to_string(), "1..=100000");
        }
        if !LONGEST_SUBSTEPS.contains(&g.longest_substep) {
            return bad(
                "governor.longest_substep",
                g.longest_substep.to_string(),
                LONGEST_SUBSTEPS_TEXT,
            );
        }
        if !TARGET_ERRORS.contains(&g.target_error) {
            return bad(
                "governor.target_error",
                g.target_error.to_string(),
                TARGET_ERRORS_TEXT,
            );
        }
        if !OVER_RELAXATIONS.contains(&g.over_relaxation) {
            return bad(
                "governor.over_relaxation",
                g.over_relaxation.to_string(),
                OVER_RELAXATIONS_TEXT,
            );
        }
        if g.enabled && !self.pacing.real_time {
            return bad(
                "governor.enabled",
                "true".into(),
                "pacing.real_time = true (the governor keeps real time; \
                 --as-fast-as-possible has no budget to keep)",
            );
        }
        let x = &self.iox2;
        for (key, v, max, allowed) in [
            ("iox2.max_readers", x.max_readers, 64, "1..=64"),
            ("iox2.reader_buffer", x.reader_buffer, 16, "1..=16"),
            ("iox2.max_writers", x.max_writers, 64, "1..=64"),
        ] {
            if !(1..=max).contains(&v) {
                return bad(key, v.to_string(), allowed);
            }
        }
        let w = &self.web;
        match w.address.parse::<std::net::SocketAddr>() {
            Err(_) => {
                return bad(
                    "web.address",
                    format!("{:?}", w.address),
                    "IP:PORT (e.g. 127.0.0.1:8080)",
                );
            }
            Ok(a) if !a.ip().is_loopback() && !w.allow_remote => {
                return bad(
                    "web.address",
                    format!("{:?}", w.address),
                    "a loopback address (127.0.0.1, ::1) unless web.allow_remote = true \
                     (--web-allow-remote)",
                );
            }
            Ok(_) => {}
        }
        if !(1..=64).contains(&w.max_clients) {
            return bad("web.max_clients", w.max_clients.to_string(), "1..=64");
        }
        if !(w.rate_hz.is_finite() && (1.0..=240.0).contains(&w.rate_hz)) {
            return bad("web.rate_hz", w.rate_hz.to_string(), "1..=240 Hz");
        }
        // iceoryx2 service names become file names: keep them to a portable set.
        let ok_prefix = !x.prefix.is_empty()
            && x.prefix.len() <= 200
            && x.prefix.split('/').all(|part| {
                !part.is_empty()
                    && part
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            });
        if !ok_prefix {
            return bad(
                "iox2.prefix",
                format!("{:?}", x.prefix),
                "non-empty `/`-separated words of [A-Za-z0-9_-], at most 200 bytes",
            );
        }
        Ok(())
    }
}

/// Parses and validates node settings from TOML text; `path` is for messages.
pub fn parse_node_config(text: &str, path: &Path) -> Result<NodeConfig, NodeConfigError> {
    let c: NodeConfig = toml::from_str(text).map_err(|e| NodeConfigError::Parse {
        path: path.into(),
        message: e.to_string().trim_end().into(),
    })?;
    c.validate(path)?;
    Ok(c)
}

/// Reads, parses and validates a node file.
pub fn load_node_config(path: impl AsRef<Path>) -> Result<NodeConfig, NodeConfigError> {
    let path = path.as_ref();
    let text = crate::limits::read_bounded_text(path, crate::limits::MAX_TOML_BYTES, "a node file")
        .map_err(|source| NodeConfigError::Read {
            path: path.into(),
            source,
        })?;
    parse_node_config(&text, path)
}
