//! Where the frames to draw come from: a simulation run now, or (later) a recording.

use std::path::{Path, PathBuf};

use super::camera::Aabb;
use crate::frame::Frame;
use crate::sim::World;

/// A stream of frames in step order: what the renderer draws.
///
/// A simulation ([`SimulationFrames`]) is one; an MCAP reader of `/fountain/points`
/// will be another.
pub trait FrameSource {
    /// The basin the particles live in (drawn as lines; the camera orbits its centre).
    fn basin(&self) -> Aabb;

    /// How many frames the stream holds, if known.
    fn len_hint(&self) -> Option<u64>;

    /// The next frame, or `None` at the end of the stream.
    fn next_frame(&mut self) -> Result<Option<&Frame>, SourceError>;
}

/// Why a frame source could not give its next frame.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// MCAP recordings cannot be read yet.
    #[error(transparent)]
    McapNotAvailable(#[from] McapNotAvailable),
}

/// Reading MCAP recordings is not implemented yet: it waits for the MCAP recorder, whose
/// format it will read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "cannot read {}: reading MCAP recordings is not available yet (it comes with MCAP recording, issue 5); \
     use --scene FILE --steps N to render a run, or --diagnostics FILE.csv (from `fountain simulate --diagnostics`) to plot one",
    path.display()
)]
pub struct McapNotAvailable {
    /// The recording asked for.
    pub path: PathBuf,
}

/// Opens the frames of a recording: not available yet (see [`McapNotAvailable`]).
pub fn open_mcap_frames(path: &Path) -> Result<Box<dyn FrameSource>, McapNotAvailable> {
    Err(McapNotAvailable { path: path.into() })
}

/// The frames of a simulation, stepped as they are asked for.
pub struct SimulationFrames {
    world: World,
    frame: Frame,
    steps: u64,
    taken: u64,
}

impl SimulationFrames {
    /// `steps` frames of `world`, from its current state on.
    pub fn new(world: World, steps: u64) -> Self {
        Self {
            world,
            frame: Frame::default(),
            steps,
            taken: 0,
        }
    }

    /// The world, as the last step left it.
    pub fn world(&self) -> &World {
        &self.world
    }
}

impl FrameSource for SimulationFrames {
    fn basin(&self) -> Aabb {
        let b = &self.world.params().basin;
        Aabb {
            min: b.min,
            max: b.max,
        }
    }

    fn len_hint(&self) -> Option<u64> {
        Some(self.steps)
    }

    fn next_frame(&mut self) -> Result<Option<&Frame>, SourceError> {
        if self.taken == self.steps {
            return Ok(None);
        }
        self.world.step();
        self.taken += 1;
        self.frame.capture(&self.world);
        Ok(Some(&self.frame))
    }
}

/// Which frames of a stream to draw, by step index (`Frame::diagnostics.step`: 0 is the
/// frame after the first step).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Selection {
    /// The last frame of the stream.
    Last,
    /// The frame of this step.
    Step(u64),
    /// Every frame whose step is a multiple of this (≥ 1): 0, K, 2K, …
    Every(u64),
}

impl Selection {
    /// Whether the frame of `step` is drawn (for [`Selection::Last`]: not known until the end).
    pub fn wants(&self, step: u64) -> bool {
        match *self {
            Selection::Last => false,
            Selection::Step(k) => step == k,
            Selection::Every(k) => step.is_multiple_of(k.max(1)),
        }
    }

    /// How many frames a stream of `frames` frames from step 0 gives.
    pub fn count(&self, frames: u64) -> u64 {
        match *self {
            Selection::Last => frames.min(1),
            Selection::Step(k) => u64::from(k < frames),
            Selection::Every(k) => frames.div_ceil(k.max(1)),
        }
    }
}
