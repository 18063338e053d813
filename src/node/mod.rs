//! The long-running loop behind `fountain run`, transport-agnostic: it owns the
//! [`World`], keeps time with an injected [`NodeClock`], applies validated [`Input`]s from
//! an [`Inbox`], and fans each step's [`Frame`] out to every [`Sink`].
//!
//! Real-time pacing: step `k` (counted from the last pacing origin) is due at wall time
//! `origin + k·dt`. When a step finishes late by more than one step, the node does not
//! burst to catch up: it re-anchors the origin (simulated time falls behind the wall
//! clock), reports the real-time factor in every frame's status and warns.

pub mod inputs;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

pub use inputs::{Input, Rejection};

use crate::config::node::{GovernorConfig, PacingConfig};
use crate::frame::Frame;
use crate::music::{self, Conductor};
use crate::sim::governor::{Choice, Governor, GovernorParams, Span, solve_rungs};
use crate::sim::{Pump, World};

/// Wall time for the loop (pacing, step timing and idle waits): the crate's one clock
/// trait. Tests inject a [`MockClock`].
pub use crate::sim::Clock as NodeClock;
/// The process's monotonic clock.
pub use crate::sim::MonotonicClock as SystemClock;

/// A clock that moves only when told to (or when the node sleeps on it).
#[derive(Clone, Debug, Default)]
pub struct MockClock(Arc<std::sync::Mutex<Duration>>);

impl MockClock {
    /// Moves time forward by `d` (e.g. from a test sink, to make a step "cost" time).
    pub fn advance(&self, d: Duration) {
        *self.0.lock().expect("mock clock") += d;
    }
}

impl NodeClock for MockClock {
    fn now(&self) -> Duration {
        *self.0.lock().expect("mock clock")
    }
    fn sleep(&self, d: Duration) {
        self.advance(d);
    }
}

/// Who is driving the pump.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PumpMode {
    /// Notes set the speed (PumpCommand `MODE_MUSIC`, the default).
    Music,
    /// A held manual setting (PumpCommand `MODE_MANUAL`).
    Manual,
}

/// What sinks can know about the node besides the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Status {
    /// Whether stepping is paused.
    pub paused: bool,
    /// Steps taken since start or reset.
    pub steps_taken: u64,
    /// Simulated seconds per wall second, smoothed over about a second (1 when not paced
    /// and not measured yet).
    pub real_time_factor: f32,
    /// Inputs refused since start.
    pub rejected_inputs: u32,
    /// The refused inputs by source and kind of reason (e.g. `/fountain/pump: malformed`),
    /// for `/diagnostics`; their sum is `rejected_inputs`.
    pub rejected_by_reason: BTreeMap<String, u32>,
    /// Inputs accepted and inputs lost before the node read them, per input, from the
    /// transports that can tell (iceoryx2 and ROS 2 pump commands and notes).
    pub inputs: InputCounts,
    /// The pump's driver.
    pub pump_mode: PumpMode,
    /// Points publish rate, simulated Hz (0 = every step).
    pub points_rate_hz: f64,
    /// Times the node warned it could not keep up.
    pub behind_warnings: u32,
    /// Whether the loop is paced to real time.
    pub real_time: bool,
    /// Sinks that stopped for good (e.g. a recording after a write error), with why;
    /// the simulation goes on without them and `/diagnostics` reports each as an error.
    pub failed_sinks: Vec<SinkFailure>,
    /// The real-time governor, when it is on.
    pub governor: Option<GovernorStatus>,
}

/// What the transports counted of their inputs besides the rejections: how many passed
/// validation, and how many were lost before the node read them (issue 17). A transport
/// knows what it lost from per-writer sequence numbers: the DDS sequence number of each
/// sample (ROS 2), the [`InputHeader`](crate::transport::iox2::InputHeader) sequence of
/// each sample (iceoryx2). For an input that counts, accepted + rejected + dropped is
/// what its writers sent from the first sample the node read from each (see
/// `docs/ROS2.md`, "Inputs the node never read", and the README's iceoryx2 section).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct InputCounts {
    /// Inputs that passed validation, by source (`/fountain/pump`, `fountain/note`).
    pub accepted: BTreeMap<String, u64>,
    /// Inputs lost before the node read them, by source and reason
    /// (`/fountain/pump: sequence gap`, `fountain/note: queue overflow`).
    pub dropped_by_reason: BTreeMap<String, u64>,
    /// The sum of `dropped_by_reason`.
    pub dropped: u64,
}

/// A sink that stopped for good.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SinkFailure {
    /// The sink's name ([`Sink::name`]).
    pub sink: &'static str,
    /// Why it stopped.
    pub message: String,
}

/// What the real-time governor chose, as of the step being published: the iterations
/// that step ran with were chosen after the step before it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GovernorStatus {
    /// Iterations it chose for the next step.
    pub iterations: u32,
    /// Fewest iterations it goes down to.
    pub floor: u32,
    /// Most iterations it goes up to.
    pub ceiling: u32,
    /// The effects rate it chose for the next step; `None` where the scene's stands
    /// (its effects act once a step already, or it has none).
    pub effects: Option<crate::sim::params::EffectRate>,
    /// The substeps it chose for the next step to start from, and the span it moves
    /// them over; `None` where the scene's count stands (`governor.longest_substep`).
    pub substeps: Option<(u32, Span)>,
    /// The target it chose for the next step's solve (`Some(None)`: every iteration);
    /// `None` where the scene's solve stands (`governor.target_error`).
    pub target_error: Option<Option<f32>>,
    /// The over-relaxation it chose for the next step's solve (1: plain steps); `None`
    /// where the scene's steps stand (`governor.over_relaxation`).
    pub over_relaxation: Option<f32>,
    /// The observed steps that ran with the solve stopped at the governor's target.
    pub targeted_steps: u64,
    /// The observed steps that ran with the governor's over-relaxed steps.
    pub relaxed_steps: u64,
    /// Its last choice.
    pub choice: Choice,
    /// The last observed step's wall time (publishing included) over the budget `dt`.
    pub load: f32,
    /// Times it lowered the iterations.
    pub lowered: u32,
    /// Times it raised them.
    pub raised: u32,
    /// Steps that overran at the floor (it could not keep real time).
    pub behind: u64,
    /// Steps it observed, and the sum of the iterations they ran with (for the mean).
    pub observed: (u64, u64),
    /// The sum of the substeps the observed steps ran (the CFL limit's included).
    pub observed_substeps: u64,
}

impl GovernorStatus {
    /// Mean iterations of the observed steps (0 before the first).
    pub fn mean_iterations(&self) -> f64 {
        self.observed.1 as f64 / self.observed.0.max(1) as f64
    }

    /// Mean substeps the observed steps ran, the CFL limit's included (0 before the
    /// first).
    pub fn mean_substeps(&self) -> f64 {
        self.observed_substeps as f64 / self.observed.0.max(1) as f64
    }
}

/// Where sinks and adapters put what they received: validated inputs, and rejections
/// (counted and logged here, in one place).
#[derive(Debug, Default)]
pub struct Inbox {
    inputs: Vec<Input>,
    rejected: Vec<Rejection>,
    /// Accepted inputs by source, in runs (consecutive inputs of one source, one entry).
    accepted: Vec<(String, u64)>,
    /// Inputs lost before they were read: (source, reason, how many).
    dropped: Vec<(String, &'static str, u64)>,
}

impl Inbox {
    /// Queues a validated input.
    pub fn push(&mut self, input: Input) {
        self.inputs.push(input);
    }
    /// Records a refused input.
    pub fn reject(&mut self, r: Rejection) {
        self.rejected.push(r);
    }
    /// Queues the outcome of a `validate_*` call.
    pub fn offer(&mut self, r: Result<Input, Rejection>) {
        match r {
            Ok(i) => self.push(i),
            Err(e) => self.reject(e),
        }
    }
    /// Queues the outcome of a `validate_*` call on an input of `source` whose losses are
    /// counted too ([`Inbox::dropped`]), counting it as accepted when it passed.
    pub fn offer_counted(&mut self, source: &str, r: Result<Input, Rejection>) {
        if r.is_ok() {
            match self.accepted.last_mut() {
                Some((s, n)) if s == source => *n += 1,
                _ => self.accepted.push((source.to_string(), 1)),
            }
        }
        self.offer(r);
    }
    /// Records `n` inputs of `source` lost before the node read them, for `reason` (a
    /// short fixed phrase: it is the key they are counted and rate-limited under).
    pub fn dropped(&mut self, source: &str, reason: &'static str, n: u64) {
        if n > 0 {
            self.dropped.push((source.to_string(), reason, n));
        }
    }
}

/// A sink failed; the node logs it and goes on.
#[derive(Debug, thiserror::Error)]
#[error("sink {sink}: {source}")]
pub struct SinkError {
    /// The sink's name.
    pub sink: &'static str,
    /// What went wrong: the adapter's error (a message alone when there is none below).
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl SinkError {
    /// Sink `sink` failed with `source` (an error, or a message that is the whole story).
    pub fn new(
        sink: &'static str,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        Self {
            sink,
            source: source.into(),
        }
    }
}

/// What a sink that writes nothing more after its first failure (the diagnostics CSV, the
/// MCAP recorder) does with a frame: nothing once it has `failed` (that failure was
/// reported already, and [`Sink::failure`] keeps saying it), else `write`, whose error
/// becomes sink `sink`'s.
pub fn unless_failed<E: std::error::Error + Send + Sync + 'static>(
    sink: &'static str,
    failed: bool,
    write: impl FnOnce() -> Result<(), E>,
) -> Result<(), SinkError> {
    if failed {
        return Ok(());
    }
    write().map_err(|e| SinkError::new(sink, e))
}

/// Something that takes the node's frames and may feed it inputs (a transport adapter
/// or a recorder).
pub trait Sink {
    /// Short name, for logs.
    fn name(&self) -> &'static str;
    /// Called after every step with the frame of that step: all a sink learns of the
    /// simulation (what it needs of the scene it takes when it is made). Must not block
    /// on a slow reader.
    fn publish(&mut self, frame: &Frame, status: &Status) -> Result<(), SinkError>;
    /// Moves whatever inputs arrived into `inbox` (non-blocking). `status` is the state
    /// before these inputs apply.
    fn poll(&mut self, _inbox: &mut Inbox, _status: &Status) {}
    /// Called with every input just before the node applies it, so a recorder can log
    /// it at the frame it precedes.
    fn applied(&mut self, _input: &Input) {}
    /// Flushes and closes; called once when the node stops.
    fn finish(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
    /// Why the sink stopped for good, if it did (a recorder after a failed write); the
    /// node then reports it in [`Status::failed_sinks`].
    fn failure(&self) -> Option<String> {
        None
    }
}

/// A sink the caller keeps a handle to, to read what it gathered once the node stopped
/// (the summary of `fountain simulate`, a jet log).
impl<S: Sink + ?Sized> Sink for std::rc::Rc<std::cell::RefCell<S>> {
    fn name(&self) -> &'static str {
        self.borrow().name()
    }
    fn publish(&mut self, frame: &Frame, status: &Status) -> Result<(), SinkError> {
        self.borrow_mut().publish(frame, status)
    }
    fn poll(&mut self, inbox: &mut Inbox, status: &Status) {
        self.borrow_mut().poll(inbox, status)
    }
    fn applied(&mut self, input: &Input) {
        self.borrow_mut().applied(input)
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        self.borrow_mut().finish()
    }
    fn failure(&self) -> Option<String> {
        self.borrow().failure()
    }
}

/// How the loop runs.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeOptions {
    /// Pacing and its warnings.
    pub pacing: PacingConfig,
    /// Stop after this many steps (default: never).
    pub max_steps: Option<u64>,
    /// Start paused.
    pub start_paused: bool,
    /// Points publish rate, simulated Hz (0 = every step).
    pub points_rate_hz: f64,
    /// Longest idle wait while paused (so inputs are seen quickly).
    pub idle_poll: Duration,
    /// The real-time governor (default: off). Only a paced node uses it.
    pub governor: GovernorConfig,
    /// The scene's music: the score played into the pump and the mapping live notes go
    /// through (default: no score, the default mapping).
    pub music: music::MusicParams,
}

impl Default for NodeOptions {
    fn default() -> Self {
        Self {
            pacing: PacingConfig::default(),
            max_steps: None,
            start_paused: false,
            points_rate_hz: crate::config::node::DEFAULT_POINTS_RATE_HZ,
            idle_poll: Duration::from_millis(5),
            governor: GovernorConfig::default(),
            music: music::MusicParams::default(),
        }
    }
}

/// The node: world, clock, inbox and sinks.
pub struct Node<C: NodeClock> {
    world: World,
    clock: C,
    options: NodeOptions,
    sinks: Vec<Box<dyn Sink>>,
    frame: Frame,
    status: Status,
    /// A single step requested while paused.
    step_once: bool,
    /// Wall time and step count the pacing counts from.
    origin: (Duration, u64),
    /// Wall time of the end of the last step, for the real-time factor.
    last_step_end: Option<Duration>,
    last_warning: Option<Duration>,
    /// The music: the scene's score plus live notes, played into the pump before each
    /// step while the pump mode is `Music` and `music_on` holds.
    conductor: Conductor,
    /// Whether the music drives the pump: the scene has a score, or a live note came.
    /// Until then a scene without a score keeps its own pump setting.
    music_on: bool,
    /// The real-time governor, when on and paced.
    governor: Option<Governor>,
    /// An input made before any sink was added (the governor's starting count, when it
    /// is not the scene's), told to the sinks before the first step so a recording
    /// holds it.
    unannounced: Option<Input>,
    /// Per reason (as in `Status::rejected_by_reason`): when a rejection of it was last
    /// logged, and how many have gone unlogged since.
    rejection_log: BTreeMap<String, (Duration, u32)>,
}

/// A reason's rejections are logged at most once per this interval of the node's clock;
/// the line says how many went unlogged in between. A flood of bad samples otherwise
/// writes a line each (16,109 lines in 3 minutes, issue 17).
pub const REJECTION_LOG_INTERVAL: Duration = Duration::from_secs(1);

/// The kind of a rejection, for counting and rate-limiting: its source and the words of
/// its reason before any value (`/fountain/pump: malformed`, `/fountain/note: note pitch`).
pub fn rejection_kind(r: &Rejection) -> String {
    let mut words = Vec::new();
    for w in r.reason.split_whitespace().take(6) {
        let value = w.chars().any(|c| c.is_ascii_digit())
            || ["=", "NaN", "nan", "inf", "-inf", "is", "not"].contains(&w)
            || w.starts_with('(');
        if value {
            break;
        }
        if let Some(w) = w.strip_suffix(':') {
            words.push(w);
            break;
        }
        words.push(w);
    }
    format!("{}: {}", r.source_name, words.join(" "))
}

/// Whether the governor may take the effects to once a step before it takes iterations:
/// the scene runs vorticity or XSPH every substep, and may run them once a step.
fn effects_rung(scene: &crate::sim::SceneParams) -> bool {
    use crate::sim::params::EffectRate;
    let mut once = scene.clone();
    once.time.effects = EffectRate::Step;
    scene.time.effects == EffectRate::Substep
        && (scene.vorticity.enabled || scene.viscosity.enabled)
        && once.validate().is_ok()
}

/// A setting the governor changes, as it goes to the world and to the sinks.
#[derive(Clone, Copy, Debug)]
enum Setting {
    Iterations(u32),
    Substeps(u32),
    Effects(crate::sim::params::EffectRate),
    TargetError(Option<f32>),
    OverRelaxation(f32),
}

impl Setting {
    fn input(self) -> Input {
        match self {
            Setting::Iterations(n) => Input::SetIterations(n),
            Setting::Substeps(n) => Input::SetSubsteps(n),
            Setting::Effects(r) => Input::SetEffects(r),
            Setting::TargetError(t) => Input::SetTargetError(t),
            Setting::OverRelaxation(w) => Input::SetOverRelaxation(w),
        }
    }

    fn apply(self, world: &mut World) -> Result<(), crate::sim::InvalidParam> {
        match self {
            Setting::Iterations(n) => world.set_iterations(n),
            Setting::Substeps(n) => world.set_substeps(n),
            Setting::Effects(r) => world.set_effects(r),
            Setting::TargetError(t) => world.set_target_error(t),
            Setting::OverRelaxation(w) => world.set_over_relaxation(w),
        }
    }
}

impl<C: NodeClock> Node<C> {
    /// A node over `world`.
    pub fn new(mut world: World, clock: C, options: NodeOptions) -> Self {
        let conductor = Conductor::for_scene(&options.music, world.params());
        let scene_iterations = world.params().solver.iterations;
        let g = &options.governor;
        let governor = (g.enabled && options.pacing.real_time).then(|| {
            let dt = Duration::from_secs_f64(world.params().time.dt as f64);
            let ceiling = g.ceiling.unwrap_or(world.params().solver.iterations);
            let (target, relaxation) =
                solve_rungs(&world.params().solver, g.target_error, g.over_relaxation);
            let governor = Governor::new(GovernorParams {
                floor: g.floor,
                overrun: g.overrun,
                slack: g.slack,
                patience: g.patience,
                effects_rung: effects_rung(world.params()),
                substeps: Span::within(g.longest_substep, &world.params().time),
                target,
                relaxation,
                ..GovernorParams::new(dt, ceiling)
            });
            if let Err(e) = world.set_iterations(governor.iterations()) {
                // The config is validated: 1..=1000 is what the world takes.
                log::warn!("governor: {e}");
            }
            governor
        });
        let music_on = !conductor.notes().is_empty();
        let status = Status {
            paused: options.start_paused,
            steps_taken: world.steps_taken(),
            real_time_factor: 1.0,
            rejected_inputs: 0,
            rejected_by_reason: BTreeMap::new(),
            inputs: InputCounts::default(),
            pump_mode: PumpMode::Music,
            points_rate_hz: options.points_rate_hz,
            behind_warnings: 0,
            real_time: options.pacing.real_time,
            failed_sinks: Vec::new(),
            governor: governor.as_ref().map(|g| GovernorStatus {
                iterations: g.iterations(),
                floor: g.params().floor,
                ceiling: g.params().ceiling,
                effects: g.effects(),
                substeps: g.substep_span(),
                target_error: g.target_error(),
                over_relaxation: g.over_relaxation(),
                targeted_steps: 0,
                relaxed_steps: 0,
                choice: g.last_choice(),
                load: 0.0,
                lowered: 0,
                raised: 0,
                behind: 0,
                observed: (0, 0),
                observed_substeps: 0,
            }),
        };
        let mut frame = Frame::default();
        frame.capture(&world);
        Self {
            world,
            clock,
            options,
            sinks: Vec::new(),
            frame,
            status,
            step_once: false,
            origin: (Duration::ZERO, 0),
            last_step_end: None,
            last_warning: None,
            conductor,
            music_on,
            unannounced: governor
                .as_ref()
                .map(Governor::iterations)
                .filter(|&n| n != scene_iterations)
                .map(Input::SetIterations),
            governor,
            rejection_log: BTreeMap::new(),
        }
    }

    /// Adds a sink.
    pub fn add_sink(&mut self, sink: Box<dyn Sink>) {
        self.sinks.push(sink);
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The node's status.
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// The last frame.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// Applies one input directly (as if it came through a sink). Returns what happened
    /// in words.
    pub fn apply(&mut self, input: Input) -> String {
        for s in &mut self.sinks {
            s.applied(&input);
        }
        match input {
            Input::Manual { speed, jitter } => {
                // Validated already; set_pump re-checks, so the state cannot see a bad value.
                match self.world.set_pump(Pump { speed, jitter }) {
                    Ok(()) => {
                        self.status.pump_mode = PumpMode::Manual;
                        format!("pump held at {speed} m/s (+{jitter})")
                    }
                    Err(e) => self.count_rejection(Rejection::new("pump", e)),
                }
            }
            Input::Music => {
                self.status.pump_mode = PumpMode::Music;
                "pump follows the notes".into()
            }
            Input::Note {
                pitch,
                loudness,
                duration,
            } => {
                // A live note starts now, on the simulation clock: the conductor plays it
                // from the next step on. In manual mode it is kept too, so handing the
                // pump back to the music (MODE_MUSIC) plays whatever note sounds then.
                let note = music::Note {
                    time: self.world.time(),
                    pitch: pitch.unwrap_or(music::REST),
                    loudness,
                    duration,
                };
                match self.conductor.push(note) {
                    Ok(()) => {
                        self.music_on = true;
                        match self.status.pump_mode {
                            PumpMode::Music => format!("note {pitch:?} at t = {:.3} s", note.time),
                            PumpMode::Manual => {
                                format!("note {pitch:?} kept: pump is in manual mode")
                            }
                        }
                    }
                    Err(e) => self.count_rejection(Rejection::new("note", e)),
                }
            }
            Input::Pause => {
                self.status.paused = true;
                format!("paused at step {}", self.status.steps_taken)
            }
            Input::Resume => {
                self.status.paused = false;
                self.repace();
                format!("resumed at step {}", self.status.steps_taken)
            }
            Input::Step => {
                if self.status.paused {
                    self.step_once = true;
                    format!("stepping once from step {}", self.status.steps_taken)
                } else {
                    "not paused: step ignored".into()
                }
            }
            Input::Reset => {
                self.world.reset();
                self.status.steps_taken = 0;
                self.conductor = Conductor::for_scene(&self.options.music, self.world.params());
                self.music_on = !self.conductor.notes().is_empty();
                self.status.pump_mode = PumpMode::Music;
                self.frame.capture(&self.world);
                self.repace();
                "reset to the initial state".into()
            }
            Input::SetIterations(n) => match self.world.set_iterations(n) {
                // Under the governor a user's count is its new ceiling (and where it
                // starts again): the governor may still lower it to keep real time.
                Ok(()) => match (&mut self.governor, &mut self.status.governor) {
                    (Some(g), Some(st)) => {
                        let floor = g.params().floor.min(n);
                        *g = Governor::new(GovernorParams {
                            ceiling: n,
                            floor,
                            ..g.params().clone()
                        });
                        (st.iterations, st.floor, st.ceiling) = (n, floor, n);
                        st.substeps = g.substep_span();
                        format!("solver iterations = {n} (the governor's ceiling)")
                    }
                    _ => format!("solver iterations = {n}"),
                },
                Err(e) => self.count_rejection(Rejection::new("iterations", e)),
            },
            Input::SetPublishRate(hz) => {
                self.status.points_rate_hz = hz;
                format!("points rate = {hz} Hz")
            }
            Input::SetEffects(rate) => match self.world.set_effects(rate) {
                Ok(()) => format!("effects every {rate:?}").to_lowercase(),
                Err(e) => self.count_rejection(Rejection::new("effects", e)),
            },
            Input::SetSubsteps(n) => match self.world.set_substeps(n) {
                Ok(()) => format!("substeps = {n}"),
                Err(e) => self.count_rejection(Rejection::new("substeps", e)),
            },
            Input::SetTargetError(t) => match self.world.set_target_error(t) {
                Ok(()) => match t {
                    Some(t) => format!("solve stops at a mean compression of {t} %"),
                    None => "solve runs every iteration".into(),
                },
                Err(e) => self.count_rejection(Rejection::new("target_error", e)),
            },
            Input::SetOverRelaxation(w) => match self.world.set_over_relaxation(w) {
                Ok(()) if w > 1.0 => format!("solve steps over-relaxed, ω = {w}"),
                Ok(()) => "solve takes plain steps".into(),
                Err(e) => self.count_rejection(Rejection::new("over_relaxation", e)),
            },
        }
    }

    fn count_rejection(&mut self, r: Rejection) -> String {
        self.status.rejected_inputs = self.status.rejected_inputs.saturating_add(1);
        let kind = rejection_kind(&r);
        let n = self
            .status
            .rejected_by_reason
            .entry(kind.clone())
            .or_insert(0);
        *n = n.saturating_add(1);
        let now = self.clock.now();
        match self.rejection_log.get_mut(&kind) {
            Some((last, unlogged)) if now.saturating_sub(*last) < REJECTION_LOG_INTERVAL => {
                *unlogged += 1;
            }
            entry => {
                let unlogged = entry.map_or(0, |e| e.1);
                let more = if unlogged > 0 {
                    format!("; {unlogged} more like it not logged")
                } else {
                    String::new()
                };
                log::warn!(
                    "rejected input from {r} ({} so far{more})",
                    self.status.rejected_inputs
                );
                self.rejection_log.insert(kind, (now, 0));
            }
        }
        format!("rejected: {r}")
    }

    /// Counts `n` inputs of `source` lost before the node read them, and logs them at
    /// most once per [`REJECTION_LOG_INTERVAL`] per source and reason, as rejections.
    fn count_dropped(&mut self, source: &str, reason: &str, n: u64) {
        let c = &mut self.status.inputs;
        c.dropped = c.dropped.saturating_add(n);
        let kind = format!("{source}: {reason}");
        let total = c.dropped_by_reason.entry(kind.clone()).or_insert(0);
        *total = total.saturating_add(n);
        let total = *total;
        let now = self.clock.now();
        let key = format!("dropped {kind}");
        // The line carries the running total, so one skipped in between loses nothing.
        let quiet = self
            .rejection_log
            .get(&key)
            .is_some_and(|(last, _)| now.saturating_sub(*last) < REJECTION_LOG_INTERVAL);
        if !quiet {
            log::warn!(
                "{n} input(s) on {source} lost before the node read them ({reason}; {total} so far)"
            );
            self.rejection_log.insert(key, (now, 0));
        }
    }

    fn repace(&mut self) {
        self.origin = (self.clock.now(), self.status.steps_taken);
        self.last_step_end = None;
    }

    /// Polls every sink for inputs and applies them.
    pub fn poll_inputs(&mut self) {
        let mut inbox = Inbox::default();
        for s in &mut self.sinks {
            s.poll(&mut inbox, &self.status);
        }
        for r in inbox.rejected {
            self.count_rejection(r);
        }
        for (source, n) in inbox.accepted {
            let a = self.status.inputs.accepted.entry(source).or_insert(0);
            *a = a.saturating_add(n);
        }
        for (source, reason, n) in inbox.dropped {
            self.count_dropped(&source, reason, n);
        }
        for i in inbox.inputs {
            let what = self.apply(i);
            log::info!("{what}");
        }
    }

    /// Publishes the current frame to every sink (a failing sink is logged, not fatal;
    /// one that stopped for good goes into the status, for the next frame's sinks).
    fn fan_out(&mut self) {
        for s in &mut self.sinks {
            if let Err(e) = s.publish(&self.frame, &self.status) {
                log::warn!("{e}");
            }
            if let Some(message) = s.failure() {
                let sink = s.name();
                if !self.status.failed_sinks.iter().any(|f| f.sink == sink) {
                    log::error!("{message}; the simulation goes on without {sink}");
                    self.status.failed_sinks.push(SinkFailure { sink, message });
                }
            }
        }
    }

    /// Whether the loop should take a step now (not paused, or a single step pending).
    fn wants_step(&self) -> bool {
        !self.status.paused || self.step_once
    }

    /// Wall time the next step is due (real-time pacing), if paced.
    pub fn next_due(&self) -> Option<Duration> {
        if !self.options.pacing.real_time || self.status.paused {
            return None;
        }
        let dt = self.world.params().time.dt as f64;
        let k = self.status.steps_taken - self.origin.1;
        Some(self.origin.0 + Duration::from_secs_f64(k as f64 * dt))
    }

    /// Takes one step now, publishes it, and updates timing and the real-time factor.
    pub fn step(&mut self) {
        self.step_once = false;
        if let Some(input) = self.unannounced.take() {
            for s in &mut self.sinks {
                s.applied(&input);
            }
        }
        if self.status.pump_mode == PumpMode::Music && self.music_on {
            self.play_music();
        }
        let start = self.clock.now();
        self.world.step();
        self.status.steps_taken = self.world.steps_taken();
        self.frame.capture(&self.world);
        // The step's own time, as the node's clock saw it (the world's profiling clock
        // may be off).
        self.frame.diagnostics.step_time = self.clock.now().saturating_sub(start);
        self.fan_out();
        let end = self.clock.now();
        self.update_rtf(end);
        self.govern(end.saturating_sub(start));
    }

    /// Lets the governor see what the step just taken cost (stepping and publishing:
    /// both must fit the budget) and applies its choice to the next step. A change goes
    /// to the sinks as an applied [`Input::SetIterations`], [`Input::SetSubsteps`],
    /// [`Input::SetTargetError`] or [`Input::SetEffects`], so a recording of a governed
    /// run re-simulates exactly.
    fn govern(&mut self, cost: Duration) {
        let (Some(g), Some(st)) = (&mut self.governor, &mut self.status.governor) else {
            return;
        };
        let ran = &self.frame.diagnostics;
        if let Some(rung) = g.params().target
            && self.world.params().solver.target_error == Some(rung.governed)
        {
            st.targeted_steps += 1;
        }
        if let Some(rung) = g.params().relaxation
            && self.world.params().solver.over_relaxation == rung.governed
        {
            st.relaxed_steps += 1;
        }
        let before = g.iterations();
        let next = g.observe(cost);
        st.choice = g.last_choice();
        st.iterations = next;
        st.load = (cost.as_secs_f64() / g.params().budget.as_secs_f64().max(1e-9)) as f32;
        st.observed.0 += 1;
        st.observed.1 += u64::from(ran.iterations);
        st.observed_substeps += u64::from(ran.substeps);
        match st.choice {
            Choice::Lower => st.lowered += 1,
            Choice::Raise => st.raised += 1,
            Choice::Behind => st.behind += 1,
            Choice::Hold => {}
        }
        st.effects = g.effects();
        st.substeps = g.substep_span();
        st.target_error = g.target_error();
        st.over_relaxation = g.over_relaxation();
        // The substeps, the target, the steps and the effects against the world's, not the
        // governor's last: a reset or a new ceiling starts the governor over at the top
        // of its ladder. The substeps go first: XSPH every substep is validated over the
        // substep.
        let time = &self.world.params().time;
        let target = self.world.params().solver.target_error;
        let omega = self.world.params().solver.over_relaxation;
        let settings = [
            (next != before).then_some(Setting::Iterations(next)),
            (g.substeps())
                .filter(|&n| n != time.substeps)
                .map(Setting::Substeps),
            (g.target_error())
                .filter(|&t| t != target)
                .map(Setting::TargetError),
            (g.over_relaxation())
                .filter(|&w| w != omega)
                .map(Setting::OverRelaxation),
            (g.effects())
                .filter(|&r| r != time.effects)
                .map(Setting::Effects),
        ];
        let (choice, load) = (st.choice, st.load);
        for setting in settings.into_iter().flatten() {
            log::debug!("governor: {choice:?} to {setting:?} (step load {load:.2})");
            let input = setting.input();
            for s in &mut self.sinks {
                s.applied(&input);
            }
            if let Err(e) = setting.apply(&mut self.world) {
                log::warn!("governor: {e}");
            }
        }
    }

    /// Sets the pump the conductor wants for the step that starts now.
    fn play_music(&mut self) {
        let pump: Pump = self.conductor.advance(self.world.time());
        if let Err(e) = self.world.set_pump(pump) {
            // The mapping is validated with the scene, so this is a bug, not bad input.
            log::warn!("music: {e}");
        }
    }

    /// The scene's music (its score and mapping).
    pub fn music(&self) -> &music::MusicParams {
        &self.options.music
    }

    /// The conductor (the scene's score and the live notes).
    pub fn conductor(&self) -> &Conductor {
        &self.conductor
    }

    fn update_rtf(&mut self, end: Duration) {
        let dt = self.world.params().time.dt as f64;
        if let Some(prev) = self.last_step_end {
            let wall = end.saturating_sub(prev).as_secs_f64().max(1e-9);
            let inst = (dt / wall) as f32;
            // Exponential smoothing over about one second of steps.
            let alpha = (wall as f32).clamp(0.02, 1.0);
            self.status.real_time_factor += alpha * (inst - self.status.real_time_factor);
        }
        self.last_step_end = Some(end);
        if !self.options.pacing.real_time {
            return;
        }
        // More than one step late: fall behind openly rather than burst to catch up.
        if let Some(due) = self.next_due()
            && end > due + Duration::from_secs_f64(dt)
        {
            self.origin = (end, self.status.steps_taken);
            let period = Duration::from_secs_f64(self.options.pacing.warn_period);
            let quiet = self.last_warning.is_some_and(|w| end < w + period);
            if self.status.real_time_factor < self.options.pacing.warn_below_rtf && !quiet {
                self.status.behind_warnings += 1;
                self.last_warning = Some(end);
                log::warn!(
                    "cannot keep up with real time: real-time factor {:.2} at step {} ({} particles, step took {:.1} ms)",
                    self.status.real_time_factor,
                    self.status.steps_taken,
                    self.world.len(),
                    self.frame.diagnostics.step_time.as_secs_f64() * 1e3,
                );
            }
        }
    }

    /// One turn of the loop: inputs, then a step if one is due (or a short idle wait).
    /// Returns `false` when `max_steps` is reached.
    pub fn turn(&mut self) -> bool {
        self.poll_inputs();
        if self
            .options
            .max_steps
            .is_some_and(|m| self.status.steps_taken >= m)
        {
            return false;
        }
        if !self.wants_step() {
            self.clock.sleep(self.options.idle_poll);
            return true;
        }
        if let Some(due) = self.next_due() {
            let now = self.clock.now();
            if now < due {
                // Wait in short slices so inputs stay responsive.
                self.clock.sleep((due - now).min(self.options.idle_poll));
                return true;
            }
        }
        self.step();
        true
    }

    /// Runs until `max_steps` or until `stop` is set, then finishes every sink.
    pub fn run(&mut self, stop: &AtomicBool) -> Vec<SinkError> {
        self.repace();
        while !stop.load(Ordering::Relaxed) && self.turn() {}
        self.finish()
    }

    /// Finishes every sink, returning the errors; logs what the counted inputs came to.
    pub fn finish(&mut self) -> Vec<SinkError> {
        let c = &self.status.inputs;
        if !c.accepted.is_empty() || c.dropped > 0 {
            log::info!(
                "inputs: {} accepted, {} rejected, {} lost before the node read them (accepted {:?}; lost {:?})",
                c.accepted.values().sum::<u64>(),
                self.status.rejected_inputs,
                c.dropped,
                c.accepted,
                c.dropped_by_reason,
            );
        }
        self.sinks
            .iter_mut()
            .filter_map(|s| s.finish().err())
            .collect()
    }
}

#[cfg(test)]
pub(crate) mod tests;
