//! Offline runs: the sinks `fountain simulate` gives the node's loop (the diagnostics
//! CSV, the run's summary, the jet log of a score), and the positions file it writes.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::frame::Frame;
use crate::music::{Conductor, MusicParams};
use crate::node::{Sink, SinkError, Status, unless_failed};
use crate::sim::{Health, SceneParams, StepDiagnostics};

/// Why an offline output could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct OutputError {
    /// The file.
    pub path: PathBuf,
    /// What the OS said.
    pub source: std::io::Error,
}

/// The columns of a diagnostics CSV, in order: [`CSV_HEADER_V2`], then the particles
/// asleep after the step.
pub const CSV_HEADER: &str = "step,time,particles,mean_density,max_density,mean_error,max_error,iterations,max_speed,kinetic_energy,pump_speed,step_ms,signed_error,volume,substeps,clamped,limited,asleep";

/// The columns before sleeping water (still read by `fountain plot`): [`CSV_HEADER_V1`],
/// then the signed density error (%), the filled volume (m³), the substeps, and the CFL
/// limit's clamped velocities and cut displacements of the step.
pub const CSV_HEADER_V2: &str = "step,time,particles,mean_density,max_density,mean_error,max_error,iterations,max_speed,kinetic_energy,pump_speed,step_ms,signed_error,volume,substeps,clamped,limited";

/// The columns the first release wrote (still read by `fountain plot`).
pub const CSV_HEADER_V1: &str = "step,time,particles,mean_density,max_density,mean_error,max_error,iterations,max_speed,kinetic_energy,pump_speed,step_ms";

/// Writes one row of diagnostics per step (see [`CSV_HEADER`]).
/// A [`Sink`] of the node: one row per published frame; after a failed write it writes
/// nothing more and reports the error at [`finish`](Sink::finish).
pub struct DiagnosticsCsv {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
    failed: Option<String>,
}

impl DiagnosticsCsv {
    /// Creates (or truncates) the file and writes the header row.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, OutputError> {
        let path = path.as_ref().to_path_buf();
        let file = std::fs::File::create(&path).map_err(|source| OutputError {
            path: path.clone(),
            source,
        })?;
        let mut csv = Self {
            path,
            out: BufWriter::new(file),
            failed: None,
        };
        csv.write(format_args!("{CSV_HEADER}\n"))?;
        Ok(csv)
    }

    fn write(&mut self, args: std::fmt::Arguments) -> Result<(), OutputError> {
        self.out.write_fmt(args).map_err(|source| OutputError {
            path: self.path.clone(),
            source,
        })
    }

    /// Appends the row of one step.
    pub fn row(&mut self, d: &StepDiagnostics) -> Result<(), OutputError> {
        self.write(format_args!(
            "{},{:.6},{},{},{},{},{},{},{},{},{},{:.4},{},{},{},{},{},{}\n",
            d.step,
            d.time,
            d.particles,
            d.mean_density,
            d.max_density,
            d.mean_error,
            d.max_error,
            d.iterations,
            d.max_speed,
            d.kinetic_energy,
            d.pump_speed,
            d.step_time.as_secs_f64() * 1e3,
            d.signed_error,
            d.volume,
            d.substeps,
            d.clamped,
            d.limited,
            d.asleep,
        ))
    }

    /// Flushes the file.
    pub fn flush(&mut self) -> Result<(), OutputError> {
        self.out.flush().map_err(|source| OutputError {
            path: self.path.clone(),
            source,
        })
    }
}

impl Sink for DiagnosticsCsv {
    fn name(&self) -> &'static str {
        "csv"
    }
    fn publish(&mut self, frame: &Frame, _: &Status) -> Result<(), SinkError> {
        unless_failed("csv", self.failed.is_some(), || {
            self.row(&frame.diagnostics)
                .inspect_err(|e| self.failed = Some(e.to_string()))
        })
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        if let Some(message) = &self.failed {
            return Err(SinkError::new("csv", message.clone()));
        }
        self.flush().map_err(csv_error)
    }
    fn failure(&self) -> Option<String> {
        self.failed.clone()
    }
}

fn csv_error(e: OutputError) -> SinkError {
    SinkError::new("csv", e)
}

/// What a run's frames said, for its summary: blow-ups, the CFL limit's work and the
/// iterations the steps ran with. A [`Sink`] of the node.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    /// Frames seen.
    pub steps: u64,
    /// Steps that blew up ([`Health::Blowup`]).
    pub blowups: u64,
    /// The first of them: its step and why.
    pub first_blowup: Option<(u64, String)>,
    /// The most substeps a step took.
    pub most_substeps: u32,
    /// Steps whose speeds or moves the CFL limit clamped.
    pub clamped_steps: u64,
    /// Sum, least and most of the iterations the steps ran with.
    pub iterations: (u64, u32, u32),
}

impl RunSummary {
    /// Adds one step.
    pub fn add(&mut self, d: &StepDiagnostics) {
        if let (Health::Blowup, why) = d.health() {
            self.blowups += 1;
            self.first_blowup.get_or_insert((d.step, why));
        }
        self.steps += 1;
        self.most_substeps = self.most_substeps.max(d.substeps);
        self.clamped_steps += u64::from(d.clamped + d.limited > 0);
        let (sum, min, max) = &mut self.iterations;
        *sum += u64::from(d.iterations);
        *min = if self.steps == 1 {
            d.iterations
        } else {
            (*min).min(d.iterations)
        };
        *max = (*max).max(d.iterations);
    }

    /// Mean iterations a step ran with (0 before the first).
    pub fn mean_iterations(&self) -> f64 {
        self.iterations.0 as f64 / self.steps.max(1) as f64
    }
}

impl Sink for RunSummary {
    fn name(&self) -> &'static str {
        "summary"
    }
    fn publish(&mut self, frame: &Frame, _: &Status) -> Result<(), SinkError> {
        self.add(&frame.diagnostics);
        Ok(())
    }
}

/// One note of a [`JetLog`].
#[derive(Clone, Debug, PartialEq)]
struct JetRow {
    /// When it started, s.
    time: f64,
    /// Its pitch (-1: rest or silence).
    pitch: f32,
    /// The pump speed at its end, m/s.
    speed: f32,
    /// Per step, the jet top before that step, m.
    tops: Vec<f32>,
}

/// The jet's height during each note of a score: what `simulate` prints so a run shows
/// the fountain following the melody. A [`Sink`] of the node: it follows the score with
/// a conductor of its own (the same score and step times give the node's pump speeds,
/// bit for bit).
#[derive(Clone, Debug)]
pub struct JetLog {
    conductor: Conductor,
    /// The faucet's axis and the floor, m.
    axis: [f32; 2],
    floor: f32,
    rows: Vec<JetRow>,
    /// The note of the last step (`Some(None)`: silence).
    note: Option<Option<crate::music::Note>>,
    /// Time and jet top of the state the next step starts from.
    before: (f64, f32),
}

impl JetLog {
    /// A log of the score `music` played on `scene`, starting from `start` (the frame before the first step);
    /// `None` when the scene has no score.
    pub fn new(music: &MusicParams, scene: &SceneParams, start: &Frame) -> Option<Self> {
        let conductor = Conductor::from_scene(music, scene)?;
        let (axis, floor) = (scene.faucet_center(), scene.basin.min[2]);
        Some(Self {
            conductor,
            axis,
            floor,
            rows: Vec::new(),
            note: None,
            before: (start.diagnostics.time, jet_top(start, axis, floor)),
        })
    }

    /// Adds the jet top before a step run at `speed`.
    fn record(rows: &mut [JetRow], top: f32, speed: f32) {
        if let Some(r) = rows.last_mut() {
            r.speed = speed;
            r.tops.push(top);
        }
    }

    /// The table: per note, its start, pitch, pump speed and the highest jet top of its
    /// second half (the state after the last step included).
    pub fn table(&self) -> String {
        let mut rows = self.rows.clone();
        Self::record(&mut rows, self.before.1, self.conductor.speed());
        let mut out = String::from(
            "  time s | pitch | pump m/s | jet top m | rising top m   (second half of each note)\n",
        );
        for r in &rows {
            let pitch = if r.pitch < 0.0 {
                "rest".to_string()
            } else {
                format!("{:.1}", r.pitch)
            };
            let half = &r.tops[r.tops.len() / 2..];
            let top = half.iter().copied().fold(f32::MIN, f32::max);
            out += &format!(
                "{:>8.3} | {pitch:>5} | {:>8.2} | {top:>9.2}\n",
                r.time, r.speed
            );
        }
        out
    }
}

impl Sink for JetLog {
    fn name(&self) -> &'static str {
        "jet log"
    }
    fn publish(&mut self, frame: &Frame, _: &Status) -> Result<(), SinkError> {
        let (t, top) = self.before;
        let note = self.conductor.note_at(t).copied();
        if self.note != Some(note) {
            let pitch = note.map_or(-1.0, |n| n.pitch);
            self.rows.push(JetRow {
                time: t,
                pitch,
                speed: 0.0,
                tops: Vec::new(),
            });
            self.note = Some(note);
        }
        let speed = self.conductor.advance(t).speed;
        Self::record(&mut self.rows, top, speed);
        self.before = (
            frame.diagnostics.time,
            jet_top(frame, self.axis, self.floor),
        );
        Ok(())
    }
}

/// The jet's height in `frame` above the floor at `floor`, m
/// ([`jet_height`](crate::sim::fountain::jet_height) around the faucet's axis `axis`).
fn jet_top(frame: &Frame, axis: [f32; 2], floor: f32) -> f32 {
    let points = frame.particles.iter().map(|p| [p.x, p.y, p.z]);
    crate::sim::fountain::jet_height(points, axis, floor) as f32
}

/// Writes positions as little-endian `f32` triples, in particle-id order.
pub fn write_positions(
    path: impl AsRef<Path>,
    positions: &[glam::Vec3A],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    let mut bytes = Vec::with_capacity(positions.len() * 12);
    for p in positions {
        for c in [p.x, p.y, p.z] {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    std::fs::write(path, bytes).map_err(|source| OutputError {
        path: path.into(),
        source,
    })
}
