//! Scene files: strict TOML mapped onto [`SceneParams`], validated.
//!
//! Every error names the file; a parse error gives the line and the key, a value out of
//! range gives the key and the allowed range.

pub mod node;

pub use node::{NodeConfig, NodeConfigError, load_node_config, parse_node_config};
use std::path::{Path, PathBuf};

use crate::sim::{InvalidParam, SceneParams};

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
pub fn parse_scene(text: &str, path: &Path) -> Result<SceneParams, SceneError> {
    let mut scene: SceneParams = toml::from_str(text).map_err(|e| SceneError::Parse {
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
pub fn parse_recorded_scene(text: &str) -> Result<SceneParams, SceneError> {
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
    let scene: SceneParams = toml::from_str(text).map_err(|e| SceneError::Parse {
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
pub fn recorded_scene_text(path: &Path, scene: &SceneParams) -> Result<String, SceneError> {
    let raw = crate::limits::read_bounded_text(path, crate::limits::MAX_TOML_BYTES, "a scene file")
        .map_err(|source| SceneError::Read {
            path: path.into(),
            source,
        })?;
    let names_file = toml::from_str::<SceneParams>(&raw).is_ok_and(|s| s.music.midi.is_some());
    if !names_file {
        return Ok(raw);
    }
    toml::to_string(scene).map_err(|source| SceneError::Write {
        path: path.into(),
        source,
    })
}

/// Reads, parses and validates a scene file (at most
/// [`MAX_TOML_BYTES`](crate::limits::MAX_TOML_BYTES)).
pub fn load_scene(path: impl AsRef<Path>) -> Result<SceneParams, SceneError> {
    let path = path.as_ref();
    let text =
        crate::limits::read_bounded_text(path, crate::limits::MAX_TOML_BYTES, "a scene file")
            .map_err(|source| SceneError::Read {
                path: path.into(),
                source,
            })?;
    parse_scene(&text, path)
}
