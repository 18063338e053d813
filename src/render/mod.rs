//! Pictures of a run without a viewer: a headless software renderer of the particles.
//!
//! Particles are drawn as shaded spheres (sphere impostors in a z-buffer) seen by an orbit
//! [`Camera`] around the basin centre, coloured by the paper's rainbow by id or through a
//! colour map by height, speed or density ([`ColorBy`]); the basin's edges are drawn as
//! depth-tested lines over a neutral background. Frames come from a [`FrameSource`] (a
//! simulation now, a recording later) and go to a [`FrameWriter`] (one PNG, numbered PNGs
//! or an animated GIF). The output is deterministic: same frames and options, same pixels,
//! at any thread count.
//!
//! ```
//! use fountain::frame::Particle;
//! use fountain::render::{Aabb, RenderOptions, Renderer, Size};
//!
//! let mut opts = RenderOptions::new(Aabb { min: [0.0; 3], max: [2.0, 2.0, 2.0] });
//! opts.size = Size { width: 64, height: 48 };
//! opts.particle_radius = 0.3;
//! let p = Particle { x: 1.0, y: 1.0, z: 1.0, rgb: 0xff0000, ..Particle::default() };
//! let img = Renderer::new(opts).unwrap().render(&[p]);
//! assert_eq!(img.dimensions(), (64, 48));
//! assert!(img.get_pixel(32, 24)[0] > 100); // the red particle sits at the centre
//! ```

mod camera;
mod colour;
mod output;
mod raster;
mod source;

pub use camera::{Aabb, Camera, FIELD_OF_VIEW_DEG, NEAR, View};
pub use colour::{ColorBy, UnknownColorMode, colour_map, unpack_rgb};
pub use output::{FrameWriter, WriteError, write_png};
pub use raster::{
    BACKGROUND, BASIN_LINE, DEFAULT_PARTICLE_RADIUS, InvalidSize, Look, MAX_SIDE, RenderOptions,
    Renderer, Size,
};
pub use source::{FrameSource, RecordingFrames, Selection, SimulationFrames, SourceError};

use crate::frame::Frame;

/// Why rendering a stream of frames stopped.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The source failed.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// The output failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The frame asked for is not in the stream.
    #[error("frame {wanted} is not in the input: {}", match last { Some(l) => format!("its frames end at {l}"), None => "it holds no frames".into() })]
    FrameNotFound {
        /// The step asked for.
        wanted: u64,
        /// The last step the stream held, if any.
        last: Option<u64>,
    },
}

/// Time spent per stage of [`render_frames`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RenderTimes {
    /// Frames drawn.
    pub frames: u64,
    /// Wall time drawing them.
    pub draw: std::time::Duration,
    /// Wall time encoding and writing them.
    pub write: std::time::Duration,
}

/// Draws the selected frames of `source` into `out`. `progress` sees every frame the
/// source gives, drawn or not. Stops reading once a [`Selection::Step`] is drawn.
pub fn render_frames(
    source: &mut dyn FrameSource,
    selection: Selection,
    renderer: &mut Renderer,
    out: &mut FrameWriter,
    mut progress: impl FnMut(&Frame),
) -> Result<RenderTimes, RenderError> {
    let size = renderer.options().size;
    let mut img = image::RgbImage::new(size.width, size.height);
    let mut times = RenderTimes::default();
    let mut last: Option<Frame> = None;
    let mut last_step = None;
    let mut draw = |frame: &Frame, times: &mut RenderTimes| -> Result<(), WriteError> {
        let t = std::time::Instant::now();
        renderer.render_into(&frame.particles, &mut img);
        let t2 = std::time::Instant::now();
        out.write(frame.diagnostics.step, &img)?;
        times.draw += t2 - t;
        times.write += t2.elapsed();
        times.frames += 1;
        Ok(())
    };
    while let Some(frame) = source.next_frame()? {
        progress(frame);
        let step = frame.diagnostics.step;
        last_step = Some(step);
        match selection {
            Selection::Last => match &mut last {
                Some(l) => l.clone_from(frame),
                None => last = Some(frame.clone()),
            },
            _ if selection.wants(step) => {
                draw(frame, &mut times)?;
                if matches!(selection, Selection::Step(_)) {
                    return Ok(times);
                }
            }
            _ => {}
        }
    }
    match (selection, last) {
        (Selection::Last, Some(frame)) => draw(&frame, &mut times)?,
        (Selection::Last, None) => {
            return Err(RenderError::FrameNotFound {
                wanted: 0,
                last: None,
            });
        }
        (Selection::Step(wanted), _) => {
            return Err(RenderError::FrameNotFound {
                wanted,
                last: last_step,
            });
        }
        _ => {}
    }
    Ok(times)
}
