//! Scene files: strict TOML mapped onto a [`Scene`] (the simulation's [`SceneParams`]
//! and the [`MusicParams`] that drive its pump), validated.
//!
//! Every error names the file; a parse error gives the line and the key, a value out of
//! range gives the key and the allowed range.

pub mod node;

pub use node::{NodeConfig, NodeConfigError, load_node_config, parse_node_config};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::music::MusicParams;
use crate::sim::params::{
    BasinParams, FluidParams, FountainParams, SleepParams, SolverParams, TensileParams, TimeParams,
    ViscosityParams, VorticityParams,
};
use crate::sim::{InvalidParam, SceneParams};

/// What a scene file describes: the simulation (the core's [`SceneParams`], which knows
/// no music) and the music that drives its pump.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// Everything the simulation core takes.
    pub sim: SceneParams,
    /// How notes drive the pump, and the score to play (`[music]`; default: no score).
    pub music: MusicParams,
}

impl Scene {
    /// Checks every value against its allowed range (the simulation's, then the music's
    /// against the pump's jitter); the error names the key.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        self.sim.validate()?;
        self.music.validate(self.sim.fountain.jitter)
    }
}

/// A scene file's tables as written: [`SceneParams`]'s tables and `[music]` side by side
/// (each documented on its struct), so one strict parse gives the line and key of a bad
/// value.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct SceneFile {
    name: String,
    seed: u64,
    gravity: [f32; 3],
    time: TimeParams,
    basin: BasinParams,
    fluid: FluidParams,
    solver: SolverParams,
    tensile: TensileParams,
    vorticity: VorticityParams,
    viscosity: ViscosityParams,
    fountain: FountainParams,
    sleep: SleepParams,
    music: MusicParams,
}

impl Default for SceneFile {
    fn default() -> Self {
        Scene::default().into()
    }
}

impl From<SceneFile> for Scene {
    fn from(f: SceneFile) -> Self {
        Self {
            sim: SceneParams {
                name: f.name,
                seed: f.seed,
                gravity: f.gravity,
                time: f.time,
                basin: f.basin,
                fluid: f.fluid,
                solver: f.solver,
                tensile: f.tensile,
                vorticity: f.vorticity,
                viscosity: f.viscosity,
                fountain: f.fountain,
                sleep: f.sleep,
            },
            music: f.music,
        }
    }
}

impl From<Scene> for SceneFile {
    fn from(s: Scene) -> Self {
        let p = s.sim;
        Self {
            name: p.name,
            seed: p.seed,
            gravity: p.gravity,
            time: p.time,
            basin: p.basin,
            fluid: p.fluid,
            solver: p.solver,
            tensile: p.tensile,
            vorticity: p.vorticity,
            viscosity: p.viscosity,
            fountain: p.fountain,
            sleep: p.sleep,
            music: s.music,
        }
    }
}

/// Parses scene TOML into a [`Scene`] (not validated).
fn from_toml(text: &str) -> Result<Scene, toml::de::Error> {
    toml::from_str::<SceneFile>(text).map(Scene::from)
}

/// The scene as scene-file TOML.
pub fn scene_to_toml(scene: &Scene) -> Result<String, toml::ser::Error> {
    toml::to_string(&SceneFile::from(scene.clone()))
}

/// Why a scene file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file is not valid TOML, or has an unknown or mistyped key.
    #[error("scene file {path} is malformed: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The TOML parser's description, with line, column and key.
        message: String,
    },
    /// A value is outside what the solver supports.
    #[error("scene file {path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key, the value and the allowed range.
        source: InvalidParam,
    },
    /// The resolved scene could not be written back as TOML.
    #[error("scene file {path}: cannot write the resolved scene: {source}")]
    Write {
        /// The scene file.
        path: PathBuf,
        /// What the TOML writer said.
        source: toml::ser::Error,
    },
    /// The MIDI file named by `music.midi` could not be played.
    #[error("scene file {path}: music.midi: {source}")]
    Midi {
        /// The scene file.
        path: PathBuf,
        /// What went wrong with the MIDI file.
        source: crate::music::midi::MidiError,
    },
}

/// Parses a scene from TOML text; `path` names the file in error messages, and a
/// relative `music.midi` is resolved against its folder. A `music.midi` file is read
/// here and its melody replaces the path in `music.notes`, so the simulation core
/// never touches a file.
pub fn parse_scene(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let mut scene = from_toml(text).map_err(|e| SceneError::Parse {
        path: path.into(),
        message: e.to_string().trim_end().into(),
    })?;
    scene.validate().map_err(|source| SceneError::Invalid {
        path: path.into(),
        source,
    })?;
    if let Some(midi) = scene.music.midi.take() {
        let file = path.parent().unwrap_or(Path::new("")).join(midi);
        scene.music.notes = crate::music::midi::load_midi(&file, scene.music.track.take())
            .map_err(|source| SceneError::Midi {
                path: path.into(),
                source,
            })?;
        scene.validate().map_err(|source| SceneError::Invalid {
            path: path.into(),
            source,
        })?;
    }
    Ok(scene)
}

/// Parses a scene stored in a recording's metadata. It is checked as a scene file is, and
/// may not name a file: a recording is self-contained, so `music.midi` (which would make a
/// reader open a file of the recording's choosing) is refused; the recorder stores a MIDI
/// melody as `music.notes`.
pub fn parse_recorded_scene(text: &str) -> Result<Scene, SceneError> {
    let path = Path::new("(recorded scene)");
    let limit = crate::limits::MAX_TOML_BYTES;
    if text.len() as u64 > limit {
        return Err(SceneError::Read {
            path: path.into(),
            source: std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("longer than {limit} bytes, the limit for a scene file"),
            ),
        });
    }
    let scene = from_toml(text).map_err(|e| SceneError::Parse {
        path: path.into(),
        message: e.to_string().trim_end().into(),
    })?;
    if let Some(midi) = &scene.music.midi {
        return Err(SceneError::Invalid {
            path: path.into(),
            source: InvalidParam {
                key: "music.midi".into(),
                value: format!("{midi:?}"),
                allowed:
                    "no file in a recorded scene (a recording stores the melody as music.notes)"
                        .into(),
            },
        });
    }
    parse_scene(text, path)
}

/// The scene text a recording stores for `scene`, loaded from `path`: the file's own text,
/// or, when the file names a MIDI file, the scene it resolved to (the melody in
/// `music.notes`), so that a recording is self-contained and no reader opens a file it
/// names.
pub fn recorded_scene_text(path: &Path, scene: &Scene) -> Result<String, SceneError> {
    let raw = crate::limits::read_bounded_text(path, crate::limits::MAX_TOML_BYTES, "a scene file")
        .map_err(|source| SceneError::Read {
            path: path.into(),
            source,
        })?;
    let names_file = from_toml(&raw).is_ok_and(|s| s.music.midi.is_some());
    if !names_file {
        return Ok(raw);
    }
    scene_to_toml(scene).map_err(|source| SceneError::Write {
        path: path.into(),
        source,
    })
}

/// Reads, parses and validates a scene file (at most
/// [`MAX_TOML_BYTES`](crate::limits::MAX_TOML_BYTES)).
pub fn load_scene(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
    let path = path.as_ref();
    let text =
        crate::limits::read_bounded_text(path, crate::limits::MAX_TOML_BYTES, "a scene file")
            .map_err(|source| SceneError::Read {
                path: path.into(),
                source,
            })?;
    parse_scene(&text, path)
}
