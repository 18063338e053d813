//! Music: notes drive the pump (the paper's §3.2, "the fountain dances to the music").
//!
//! A [`Note`] (pitch, loudness, duration, at a time) comes from a score in the scene,
//! a MIDI file ([`midi`]), or live audio and voice ([`audio`]). [`mapping`] turns the
//! note sounding at a moment into a pump speed, smoothed so the jet never jumps;
//! [`Conductor`] does that for a scene's score, as a pure function of simulation time.
//! Every note from outside goes through [`validate_note`] first.
//!
//! The mapping and the conductor are pure (the simulation core relies on them); the
//! sources and sinks ([`midi`], [`audio`], [`score`], [`sink`]) read files and streams.

pub mod audio;
pub mod conductor;
pub mod mapping;
pub mod midi;
pub mod score;
pub mod sink;

use serde::{Deserialize, Serialize};

pub use conductor::Conductor;
pub use mapping::{Mapping, MusicParams, Slew};
pub use sink::{Fanout, JsonLines, NoteSink, Paced, SinkError};

/// Highest MIDI note number.
pub const MAX_PITCH: f32 = 127.0;

/// Pitch of a rest as the sources write it (any negative pitch is a rest).
pub const REST: f32 = -1.0;

/// One musical event: the same fields as `fountain_msgs/msg/Note`, with the stamp as
/// seconds from the start of the piece.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Note {
    /// When the note starts, s from the start of the piece (or the source's clock).
    pub time: f64,
    /// MIDI note number (60 = middle C), fractional for voice; negative = rest.
    pub pitch: f32,
    /// Loudness, `0..=1` (default: `1`).
    #[serde(default = "full_loudness")]
    pub loudness: f32,
    /// Length, s; `0` = until the next note (default: `0`).
    #[serde(default)]
    pub duration: f32,
}

fn full_loudness() -> f32 {
    1.0
}

impl Note {
    /// A rest starting at `time` and lasting `duration` s (`0` = until the next note).
    pub fn rest(time: f64, duration: f32) -> Self {
        Self {
            time,
            pitch: REST,
            loudness: 0.0,
            duration,
        }
    }

    /// Whether this note is a rest (a negative pitch).
    pub fn is_rest(&self) -> bool {
        self.pitch < 0.0
    }
}

/// Why a note was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NoteRejected {
    /// A field is NaN or infinite.
    #[error("note {field} is {value}: not a finite number")]
    NotFinite {
        /// `time`, `pitch`, `loudness` or `duration`.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// The pitch is above the highest MIDI note.
    #[error(
        "note pitch {0} is out of range: allowed 0..=127 (a MIDI note number), or negative for a rest"
    )]
    PitchOutOfRange(f32),
    /// The loudness is outside `0..=1`.
    #[error("note loudness {0} is out of range: allowed 0..=1")]
    LoudnessOutOfRange(f32),
    /// The duration is negative.
    #[error("note duration {0} s is out of range: allowed 0 (until the next note) or more")]
    NegativeDuration(f32),
}

impl NoteRejected {
    /// The field that broke the rule: `time`, `pitch`, `loudness` or `duration`.
    pub fn field(&self) -> &'static str {
        match self {
            Self::NotFinite { field, .. } => field,
            Self::PitchOutOfRange(_) => "pitch",
            Self::LoudnessOutOfRange(_) => "loudness",
            Self::NegativeDuration(_) => "duration",
        }
    }
}

/// Checks a note from any source: the one check that scene scores, score files, and the
/// ROS 2 and iceoryx2 note inputs all go through. A note that fails it must not reach the
/// pump.
pub fn validate_note(note: &Note) -> Result<(), NoteRejected> {
    let finite = |field, value: f64| {
        if value.is_finite() {
            Ok(())
        } else {
            Err(NoteRejected::NotFinite { field, value })
        }
    };
    finite("time", note.time)?;
    finite("pitch", note.pitch as f64)?;
    finite("loudness", note.loudness as f64)?;
    finite("duration", note.duration as f64)?;
    if note.pitch > MAX_PITCH {
        return Err(NoteRejected::PitchOutOfRange(note.pitch));
    }
    if !(0.0..=1.0).contains(&note.loudness) {
        return Err(NoteRejected::LoudnessOutOfRange(note.loudness));
    }
    if note.duration < 0.0 {
        return Err(NoteRejected::NegativeDuration(note.duration));
    }
    Ok(())
}

/// The MIDI note number of a frequency: `69 + 12·log2(f/440)` (A4 = 440 Hz = 69).
/// Fractional for frequencies between semitones; not finite for `f ≤ 0`.
pub fn hz_to_pitch(hz: f64) -> f64 {
    69.0 + 12.0 * (hz / 440.0).log2()
}

/// The frequency of a MIDI note number, Hz: the inverse of [`hz_to_pitch`].
pub fn pitch_to_hz(pitch: f64) -> f64 {
    440.0 * ((pitch - 69.0) / 12.0).exp2()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn note(pitch: f32, loudness: f32, duration: f32) -> Note {
        Note {
            time: 0.0,
            pitch,
            loudness,
            duration,
        }
    }

    #[test]
    fn good_notes_and_rests_pass() {
        for n in [
            note(0.0, 0.0, 0.0),
            note(127.0, 1.0, 2.5),
            note(60.37, 0.5, 0.0),
            note(-1.0, 0.0, 0.0),
            note(-1000.0, 0.3, 1.0),
        ] {
            assert_eq!(validate_note(&n), Ok(()), "{n:?}");
        }
    }

    #[test]
    fn bad_notes_are_rejected_with_the_reason() {
        let cases = [
            (note(f32::NAN, 1.0, 0.0), "pitch"),
            (note(60.0, f32::INFINITY, 0.0), "loudness"),
            (note(60.0, 1.0, f32::NEG_INFINITY), "duration"),
            (note(127.01, 1.0, 0.0), "pitch"),
            (note(60.0, 1.01, 0.0), "loudness"),
            (note(60.0, -0.01, 0.0), "loudness"),
            (note(60.0, 1.0, -0.5), "duration"),
            (
                Note {
                    time: f64::NAN,
                    ..note(60.0, 1.0, 0.0)
                },
                "time",
            ),
        ];
        for (n, field) in cases {
            let e = validate_note(&n).unwrap_err();
            assert_eq!(e.field(), field, "{n:?}: {e}");
            assert!(e.to_string().contains(field), "{e}");
        }
    }

    #[test]
    fn frequencies_map_to_midi_numbers() {
        assert_eq!(hz_to_pitch(440.0), 69.0);
        assert!((hz_to_pitch(261.625_565) - 60.0).abs() < 1e-6);
        assert!((hz_to_pitch(880.0) - 81.0).abs() < 1e-12);
        for p in [20.0, 45.5, 60.0, 100.25] {
            assert!((hz_to_pitch(pitch_to_hz(p)) - p).abs() < 1e-9);
        }
        assert!(!hz_to_pitch(0.0).is_finite());
    }
}
