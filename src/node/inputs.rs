//! The node's inputs and the one validation path every transport uses (ROS 2 here,
//! iceoryx2 and MCAP replay later): a raw command in, a validated [`Input`] or a
//! [`Rejection`] with its reason out. Nothing reaches the world without passing here.

use crate::sim::params::{check_iterations, check_pump};

/// Fastest points publish rate a parameter may ask for, Hz.
pub const MAX_PUBLISH_RATE: f64 = 1000.0;

/// A validated input, ready to apply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Input {
    /// Hold this pump setting (PumpCommand `MODE_MANUAL`).
    Manual {
        /// Base speed, m/s.
        speed: f32,
        /// Random variation, m/s.
        jitter: f32,
    },
    /// Hand the pump back to the notes (PumpCommand `MODE_MUSIC`).
    Music,
    /// A note (pitch ≥ 0) or a rest (`pitch: None`).
    Note {
        /// MIDI note number, `0..=127`; `None` for a rest.
        pitch: Option<f32>,
        /// 0..1.
        loudness: f32,
        /// s; 0 = until the next note.
        duration: f32,
    },
    /// Stop stepping.
    Pause,
    /// Go on stepping.
    Resume,
    /// One step while paused.
    Step,
    /// Back to the initial state.
    Reset,
    /// Constraint iterations per substep.
    SetIterations(u32),
    /// Points publish rate, Hz (0 = every step).
    SetPublishRate(f64),
}

/// Why an input was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{source_name}: {reason}")]
pub struct Rejection {
    /// Where it came from, e.g. `/fountain/pump`.
    pub source_name: String,
    /// Why, in words.
    pub reason: String,
}

impl Rejection {
    /// A rejection from `source_name` for `reason`.
    pub fn new(source_name: impl Into<String>, reason: impl std::fmt::Display) -> Self {
        Self {
            source_name: source_name.into(),
            reason: reason.to_string(),
        }
    }
}

/// Validates a pump command (`mode` as in `PumpCommand.msg`).
pub fn validate_pump(source: &str, mode: u32, speed: f32, jitter: f32) -> Result<Input, Rejection> {
    match mode {
        0 => Ok(Input::Music),
        1 => check_pump(speed, jitter)
            .map(|()| Input::Manual { speed, jitter })
            .map_err(|e| Rejection::new(source, e)),
        m => Err(Rejection::new(
            source,
            format!("mode {m} is neither MODE_MUSIC (0) nor MODE_MANUAL (1)"),
        )),
    }
}

/// Validates a note by [`music::validate_note`](crate::music::validate_note), the one
/// check every note source goes through: pitch finite and `≤ 127` (negative = rest),
/// loudness in `0..=1`, duration finite and `≥ 0`.
pub fn validate_note(
    source: &str,
    pitch: f32,
    loudness: f32,
    duration: f32,
) -> Result<Input, Rejection> {
    let note = crate::music::Note {
        time: 0.0,
        pitch,
        loudness,
        duration,
    };
    crate::music::validate_note(&note).map_err(|e| Rejection::new(source, e))?;
    Ok(Input::Note {
        pitch: (pitch >= 0.0).then_some(pitch),
        loudness,
        duration,
    })
}

/// Validates a solver-iterations setting.
pub fn validate_iterations(source: &str, iterations: i64) -> Result<Input, Rejection> {
    u32::try_from(iterations)
        .map_err(|_| Rejection::new(source, format!("iterations = {iterations} is not a u32")))
        .and_then(|n| check_iterations(n).map_err(|e| Rejection::new(source, e)))
        .map(Input::SetIterations)
}

/// Validates a points publish rate, Hz (0 = every step).
pub fn validate_publish_rate(source: &str, hz: f64) -> Result<Input, Rejection> {
    if hz.is_finite() && (0.0..=MAX_PUBLISH_RATE).contains(&hz) {
        Ok(Input::SetPublishRate(hz))
    } else {
        Err(Rejection::new(
            source,
            format!("publish rate {hz} Hz is outside 0..={MAX_PUBLISH_RATE}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_pumps_are_rejected_with_the_reason() {
        let e = validate_pump("t", 1, f32::NAN, 0.0).unwrap_err();
        assert!(e.reason.contains("speed"), "{e}");
        assert!(validate_pump("t", 1, -1.0, 0.0).is_err());
        assert!(validate_pump("t", 1, 1.0, f32::INFINITY).is_err());
        assert!(validate_pump("t", 7, 1.0, 0.0).is_err());
        assert_eq!(validate_pump("t", 0, f32::NAN, 0.0), Ok(Input::Music));
        assert_eq!(
            validate_pump("t", 1, 3.0, 0.5),
            Ok(Input::Manual {
                speed: 3.0,
                jitter: 0.5
            })
        );
    }

    #[test]
    fn bad_notes_are_rejected() {
        assert!(validate_note("t", 128.0, 1.0, 0.0).is_err());
        assert!(validate_note("t", f32::NAN, 1.0, 0.0).is_err());
        assert!(validate_note("t", 60.0, 1.5, 0.0).is_err());
        assert!(validate_note("t", 60.0, 1.0, -1.0).is_err());
        assert!(matches!(
            validate_note("t", -1.0, 1.0, 0.0),
            Ok(Input::Note { pitch: None, .. })
        ));
    }
}
