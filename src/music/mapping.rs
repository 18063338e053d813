//! Note → pump: the paper's rule (higher pitch, faster jet), a loudness scale, an idle
//! speed for rests, and a slew-rate limit so the jet never jumps unphysically.
//!
//! Pure: no clock, no I/O. Time is simulation time, passed in.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{Note, validate_note};
use crate::sim::params::{InvalidParam, MAX_PUMP_SPEED};

/// The `[music]` table of a scene: how notes drive the pump, and the score to play.
///
/// The pump's base speed is `speed_low` at `pitch_low` and below, `speed_high` at
/// `pitch_high` and above, linear in pitch (in semitones) between. Loudness `l`
/// multiplies it by `1 − loudness_scale·(1 − l)`. A rest (or no note) sets
/// `idle_speed`. The speed the pump gets then moves towards that target by at most
/// `slew_rate · dt` per step. The jitter is the scene's `fountain.jitter`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MusicParams {
    /// MIDI note number that gets `speed_low`, `0..=127` (default: `48`, C3).
    pub pitch_low: f32,
    /// MIDI note number that gets `speed_high`, above `pitch_low` (default: `84`, C6).
    pub pitch_high: f32,
    /// Pump speed at `pitch_low`, m/s (default: `4`).
    pub speed_low: f32,
    /// Pump speed at `pitch_high`, m/s, at least `speed_low` (default: `14`).
    pub speed_high: f32,
    /// How much loudness matters, `0..=1` (default: `0`, not at all): `1` scales the
    /// speed by the loudness itself, `0.5` halves the speed of a silent note.
    pub loudness_scale: f32,
    /// Pump speed during a rest or when no note sounds, m/s (default: `1`).
    pub idle_speed: f32,
    /// Largest change of the pump speed per second of simulation time, m/s²
    /// (default: `60`, i.e. 1 m/s per 60 Hz step: a semitone in the default range is
    /// 0.28 m/s, reached in one step; the whole range in 10 steps).
    pub slew_rate: f32,
    /// A standard MIDI file to play instead of `notes`, relative to the scene file
    /// (default: none). Loading the scene replaces it by its melody in `notes`.
    pub midi: Option<PathBuf>,
    /// Which track of `midi` to play, 0-based (default: every track).
    pub track: Option<usize>,
    /// The score: notes in order of `time` (default: none, no music). Each is
    /// `{ time = s, pitch = MIDI number or negative for a rest, loudness = 0..1
    /// (default 1), duration = s (default 0, until the next note) }`.
    pub notes: Vec<Note>,
}

impl Default for MusicParams {
    fn default() -> Self {
        Self {
            pitch_low: 48.0,
            pitch_high: 84.0,
            speed_low: 4.0,
            speed_high: 14.0,
            loudness_scale: 0.0,
            idle_speed: 1.0,
            slew_rate: 60.0,
            midi: None,
            track: None,
            notes: Vec::new(),
        }
    }
}

fn invalid(key: &str, value: impl std::fmt::Display, allowed: &str) -> InvalidParam {
    InvalidParam {
        key: format!("music.{key}"),
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

impl MusicParams {
    /// Whether the scene has a score to play.
    pub fn has_score(&self) -> bool {
        !self.notes.is_empty() || self.midi.is_some()
    }

    /// Checks every value; `jitter` is the scene's pump jitter, which the highest speed
    /// plus must stay within the pump's limit.
    pub fn validate(&self, jitter: f32) -> Result<(), InvalidParam> {
        let pitch = |key, v: f32| {
            if v.is_finite() && (0.0..=super::MAX_PITCH).contains(&v) {
                Ok(())
            } else {
                Err(invalid(key, v, "0..=127 (a MIDI note number)"))
            }
        };
        pitch("pitch_low", self.pitch_low)?;
        pitch("pitch_high", self.pitch_high)?;
        if self.pitch_high <= self.pitch_low {
            return Err(invalid(
                "pitch_high",
                self.pitch_high,
                "greater than music.pitch_low",
            ));
        }
        let range = format!("0..={MAX_PUMP_SPEED} m/s, plus fountain.jitter");
        for (key, v) in [
            ("speed_low", self.speed_low),
            ("speed_high", self.speed_high),
            ("idle_speed", self.idle_speed),
        ] {
            if !(v.is_finite() && v >= 0.0 && v + jitter <= MAX_PUMP_SPEED) {
                return Err(invalid(key, v, &range));
            }
        }
        if self.speed_high < self.speed_low {
            return Err(invalid(
                "speed_high",
                self.speed_high,
                "at least music.speed_low (higher pitch, faster jet)",
            ));
        }
        let s = self.loudness_scale;
        if !(s.is_finite() && (0.0..=1.0).contains(&s)) {
            return Err(invalid("loudness_scale", s, "0..=1"));
        }
        let r = self.slew_rate;
        if !(r.is_finite() && r > 0.0 && r <= 1e6) {
            return Err(invalid("slew_rate", r, "0 < slew_rate ≤ 1e6 m/s²"));
        }
        if let Some(midi) = &self.midi
            && !self.notes.is_empty()
        {
            return Err(invalid(
                "midi",
                format!("{midi:?}"),
                "either music.midi or music.notes, not both",
            ));
        }
        if let (None, Some(track)) = (&self.midi, self.track) {
            return Err(invalid("track", track, "only with music.midi"));
        }
        let mut last = 0.0f64;
        for (i, n) in self.notes.iter().enumerate() {
            validate_note(n).map_err(|e| {
                let f = e.field();
                let v = match f {
                    "time" => n.time.to_string(),
                    "pitch" => n.pitch.to_string(),
                    "loudness" => n.loudness.to_string(),
                    _ => n.duration.to_string(),
                };
                invalid(&format!("notes[{i}].{f}"), v, &e.to_string())
            })?;
            if n.time < last {
                let allowed = if i == 0 {
                    "at least 0 s (from the start of the piece)".to_string()
                } else {
                    format!("at least the previous note's time ({last} s): notes in order")
                };
                return Err(invalid(&format!("notes[{i}].time"), n.time, &allowed));
            }
            last = n.time;
        }
        Ok(())
    }

    /// The mapping part of these parameters.
    pub fn mapping(&self) -> Mapping {
        Mapping {
            pitch_low: self.pitch_low,
            pitch_high: self.pitch_high,
            speed_low: self.speed_low,
            speed_high: self.speed_high,
            loudness_scale: self.loudness_scale,
            idle_speed: self.idle_speed,
        }
    }
}

/// Note → target pump speed (before smoothing). See [`MusicParams`] for the rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mapping {
    /// MIDI note number that gets `speed_low`.
    pub pitch_low: f32,
    /// MIDI note number that gets `speed_high`.
    pub pitch_high: f32,
    /// Speed at and below `pitch_low`, m/s.
    pub speed_low: f32,
    /// Speed at and above `pitch_high`, m/s.
    pub speed_high: f32,
    /// How much loudness scales the speed, `0..=1`.
    pub loudness_scale: f32,
    /// Speed during a rest, m/s.
    pub idle_speed: f32,
}

impl Default for Mapping {
    fn default() -> Self {
        MusicParams::default().mapping()
    }
}

impl Mapping {
    /// Base speed of a pitch (MIDI note number), m/s, clamped to the range.
    pub fn pitch_speed(&self, pitch: f32) -> f32 {
        let u = ((pitch - self.pitch_low) / (self.pitch_high - self.pitch_low)).clamp(0.0, 1.0);
        self.speed_low + u * (self.speed_high - self.speed_low)
    }

    /// Target pump speed for the note sounding now (`None`, or a rest: the idle speed),
    /// m/s. Loudness is clamped to `0..=1`; a note should have passed
    /// [`validate_note`](super::validate_note) before it gets here.
    pub fn target(&self, note: Option<&Note>) -> f32 {
        match note {
            Some(n) if !n.is_rest() => {
                let l = n.loudness.clamp(0.0, 1.0);
                self.pitch_speed(n.pitch) * (1.0 - self.loudness_scale * (1.0 - l))
            }
            _ => self.idle_speed,
        }
    }
}

/// A slew-rate limiter: the pump speed follows its target at a bounded rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slew {
    /// Largest change per second, m/s².
    pub rate: f32,
    /// The current output, m/s.
    pub value: f32,
}

impl Slew {
    /// A limiter at `value` m/s changing at most `rate` m/s² (`rate > 0`).
    pub fn new(rate: f32, value: f32) -> Self {
        Self { rate, value }
    }

    /// Moves towards `target` over `dt` s and returns the new value, which differs from
    /// the old by at most `rate · dt`.
    pub fn advance(&mut self, target: f32, dt: f32) -> f32 {
        let max = self.rate * dt;
        let diff = target - self.value;
        // Land exactly on the target: `v + (t − v)` need not equal `t` in floating point.
        self.value = if diff.abs() <= max {
            target
        } else {
            self.value + max.copysign(diff)
        };
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn n(pitch: f32, loudness: f32) -> Note {
        Note {
            time: 0.0,
            pitch,
            loudness,
            duration: 0.0,
        }
    }

    #[test]
    fn speed_is_monotone_in_pitch_and_clamped_to_the_range() {
        let m = Mapping::default();
        let mut last = f32::NEG_INFINITY;
        for i in 0..=1270 {
            let s = m.target(Some(&n(i as f32 / 10.0, 1.0)));
            assert!(s >= last, "pitch {} gave {s} < {last}", i as f32 / 10.0);
            assert!((m.speed_low..=m.speed_high).contains(&s));
            last = s;
        }
        assert_eq!(m.pitch_speed(0.0), m.speed_low);
        assert_eq!(m.pitch_speed(48.0), m.speed_low);
        assert_eq!(m.pitch_speed(84.0), m.speed_high);
        assert_eq!(m.pitch_speed(127.0), m.speed_high);
        assert_eq!(m.pitch_speed(66.0), 9.0);
        assert!(m.pitch_speed(61.0) > m.pitch_speed(60.0));
    }

    #[test]
    fn a_rest_or_silence_gives_the_idle_speed() {
        let m = Mapping {
            idle_speed: 2.5,
            ..Mapping::default()
        };
        assert_eq!(m.target(None), 2.5);
        assert_eq!(m.target(Some(&Note::rest(0.0, 0.0))), 2.5);
        assert_eq!(m.target(Some(&n(-0.001, 1.0))), 2.5);
    }

    #[test]
    fn loudness_scales_the_speed_as_configured() {
        let off = Mapping::default();
        assert_eq!(off.target(Some(&n(66.0, 0.1))), 9.0);
        let full = Mapping {
            loudness_scale: 1.0,
            ..off
        };
        assert_eq!(full.target(Some(&n(66.0, 1.0))), 9.0);
        assert_eq!(full.target(Some(&n(66.0, 0.5))), 4.5);
        assert_eq!(full.target(Some(&n(66.0, 0.0))), 0.0);
        let half = Mapping {
            loudness_scale: 0.5,
            ..off
        };
        assert_eq!(half.target(Some(&n(66.0, 0.0))), 4.5);
        let mut last = 0.0;
        for i in 0..=100 {
            let s = half.target(Some(&n(70.0, i as f32 / 100.0)));
            assert!(s >= last);
            last = s;
        }
    }

    #[test]
    fn the_slew_limit_bounds_every_change_and_reaches_the_target() {
        let dt = 1.0 / 60.0;
        let mut s = Slew::new(60.0, 1.0);
        let targets = [14.0, 14.0, 3.0, 3.5, 200.0, 0.0, 7.0];
        let mut prev = s.value;
        let mut reached = 0;
        for &t in &targets {
            for _ in 0..400 {
                let v = s.advance(t, dt);
                assert!((v - prev).abs() <= 60.0 * dt * 1.0001, "{prev} -> {v}");
                prev = v;
            }
            if s.value == t {
                reached += 1;
            }
        }
        assert_eq!(
            reached,
            targets.len(),
            "every target held long enough is reached"
        );
        let mut s = Slew::new(60.0, 4.0);
        assert_eq!(s.advance(4.5, dt), 4.5, "a small change lands in one step");
        let mut s = Slew::new(60.0, 4.0);
        assert_eq!(s.advance(14.0, dt), 5.0);
    }

    #[test]
    fn the_defaults_are_valid_and_bad_values_name_the_key() {
        MusicParams::default().validate(5.0).unwrap();
        let bad = [
            (
                MusicParams {
                    pitch_high: 40.0,
                    ..Default::default()
                },
                "music.pitch_high",
            ),
            (
                MusicParams {
                    pitch_low: f32::NAN,
                    ..Default::default()
                },
                "music.pitch_low",
            ),
            (
                MusicParams {
                    speed_high: 199.0,
                    ..Default::default()
                },
                "music.speed_high",
            ),
            (
                MusicParams {
                    speed_high: 3.0,
                    ..Default::default()
                },
                "music.speed_high",
            ),
            (
                MusicParams {
                    idle_speed: -1.0,
                    ..Default::default()
                },
                "music.idle_speed",
            ),
            (
                MusicParams {
                    slew_rate: 0.0,
                    ..Default::default()
                },
                "music.slew_rate",
            ),
            (
                MusicParams {
                    loudness_scale: 2.0,
                    ..Default::default()
                },
                "music.loudness_scale",
            ),
            (
                MusicParams {
                    notes: vec![n(60.0, 1.0), n(200.0, 1.0)],
                    ..Default::default()
                },
                "music.notes[1].pitch",
            ),
            (
                MusicParams {
                    notes: vec![
                        Note {
                            time: 1.0,
                            ..n(60.0, 1.0)
                        },
                        n(62.0, 1.0),
                    ],
                    ..Default::default()
                },
                "music.notes[1].time",
            ),
            (
                MusicParams {
                    notes: vec![Note {
                        time: -1.0,
                        ..n(60.0, 1.0)
                    }],
                    ..Default::default()
                },
                "music.notes[0].time",
            ),
            (
                MusicParams {
                    track: Some(1),
                    ..Default::default()
                },
                "music.track",
            ),
        ];
        for (p, key) in bad {
            let e = p.validate(5.0).unwrap_err();
            assert_eq!(e.key, key, "{e}");
        }
    }
}
