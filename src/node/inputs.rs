//! The node's inputs and the one validation path every transport uses (ROS 2 here,
//! iceoryx2 and MCAP replay later): a raw command in, a validated [`Input`] or a
//! [`Rejection`] with its reason out. Nothing reaches the world without passing here.

use crate::sim::params::{MAX_PUMP_SPEED, check_iterations, check_pump};

/// Highest MIDI note number a note may carry.
pub const MAX_PITCH: f32 = 127.0;
/// Longest note, s.
pub const MAX_NOTE_DURATION: f32 = 3600.0;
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

/// Validates a note: pitch finite and `≤ 127` (negative = rest), loudness in `0..=1`,
/// duration in `0..=3600 s`.
pub fn validate_note(
    source: &str,
    pitch: f32,
    loudness: f32,
    duration: f32,
) -> Result<Input, Rejection> {
    let bad = |what: &str, v: f32, allowed: &str| {
        Err(Rejection::new(
            source,
            format!("{what} = {v} is outside {allowed}"),
        ))
    };
    if !pitch.is_finite() || pitch > MAX_PITCH {
        return bad("pitch", pitch, "0..=127 (or < 0 for a rest)");
    }
    if !(loudness.is_finite() && (0.0..=1.0).contains(&loudness)) {
        return bad("loudness", loudness, "0..=1");
    }
    if !(duration.is_finite() && (0.0..=MAX_NOTE_DURATION).contains(&duration)) {
        return bad("duration", duration, "0..=3600 s");
    }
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

/// The pitch → pump speed rule until the music module's mapping replaces it: one octave
/// up doubles the jet's kinetic energy (speed × √2), middle C (60) gives the scene's
/// base speed, and loudness scales it between half (silent) and full (1). Monotone in
/// pitch, clamped to the pump's range.
pub fn pitch_to_speed(pitch: f32, loudness: f32, base_speed: f32) -> f32 {
    let octaves = (pitch - 60.0) / 12.0;
    let speed = base_speed * 2f32.powf(octaves * 0.5) * (0.5 + 0.5 * loudness);
    speed.clamp(0.0, MAX_PUMP_SPEED)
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

    #[test]
    fn higher_pitch_is_a_faster_jet() {
        let mut last = -1.0;
        for p in 0..=127 {
            let s = pitch_to_speed(p as f32, 1.0, 10.0);
            assert!(s > last, "pitch {p}: {s} <= {last}");
            last = s;
        }
        assert_eq!(pitch_to_speed(60.0, 1.0, 10.0), 10.0);
    }
}
