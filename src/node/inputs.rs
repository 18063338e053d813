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
    /// Substeps a step starts from (the governor's rung above the iterations).
    SetSubsteps(u32),
    /// How often vorticity confinement and XSPH act (the governor's first rung).
    SetEffects(crate::sim::params::EffectRate),
    /// The mean compression, %, at which a substep's solve stops (`None`: every
    /// iteration runs; the governor's rung above the substeps).
    SetTargetError(Option<f32>),
    /// The over-relaxation ω of a substep's second, fourth, … Jacobi step, `1..=2`
    /// (`solver.over_relaxation`; the governor's rung after the target).
    SetOverRelaxation(f32),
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

/// Most writers [`SequenceGaps`] remembers; past it, the one heard from longest ago is
/// forgotten (its next sample then starts it afresh, so at worst that writer's losses
/// before it are not counted). A peer that makes writers without end costs no memory.
pub const MAX_TRACKED_WRITERS: usize = 1024;

/// Counts the samples each writer sent that the node never read, from the sequence
/// numbers of the samples it did read: a writer numbers its samples one by one, so the
/// gap between two read samples of one writer is what was lost between them (overwritten
/// in a full queue, skipped by the writer). This is DDS's "sample lost" rule, applied
/// where the node reads.
#[derive(Clone, Debug)]
pub struct SequenceGaps<K> {
    /// Per writer: the next sequence number expected, and when it was last heard from.
    next: std::collections::BTreeMap<K, (u64, u64)>,
    /// A counter of samples seen, for "heard from longest ago".
    clock: u64,
}

impl<K> Default for SequenceGaps<K> {
    fn default() -> Self {
        Self {
            next: Default::default(),
            clock: 0,
        }
    }
}

/// A sample's sequence number repeats or goes back: (what came, the least expected).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutOfSequence(pub u64, pub u64);

impl<K: Ord + Clone> SequenceGaps<K> {
    /// Counts sample `seq` of `writer`: how many of its samples were lost since the last
    /// one read. For a writer not seen before, `first` is where its numbering starts if
    /// every sample it sent was meant for this reader (the losses before its first read
    /// sample count too), or `None` when some may have gone before the reader was there
    /// (its first read sample only sets where counting starts). A number that repeats or
    /// goes back is an error (an honest writer never sends one) and changes nothing.
    pub fn observe(
        &mut self,
        writer: &K,
        seq: u64,
        first: Option<u64>,
    ) -> Result<u64, OutOfSequence> {
        self.clock += 1;
        let clock = self.clock;
        if let Some((next, heard)) = self.next.get_mut(writer) {
            if seq < *next {
                return Err(OutOfSequence(seq, *next));
            }
            let lost = seq - *next;
            (*next, *heard) = (seq.saturating_add(1), clock);
            return Ok(lost);
        }
        let lost = match first {
            Some(f) if seq >= f => seq - f,
            Some(f) => return Err(OutOfSequence(seq, f)),
            None => 0,
        };
        if self.next.len() >= MAX_TRACKED_WRITERS
            && let Some(oldest) = self
                .next
                .iter()
                .min_by_key(|(_, (_, heard))| *heard)
                .map(|(k, _)| k.clone())
        {
            self.next.remove(&oldest);
        }
        self.next
            .insert(writer.clone(), (seq.saturating_add(1), clock));
        Ok(lost)
    }

    /// Forgets the writers for which `keep` is false (writers that went away).
    pub fn retain(&mut self, mut keep: impl FnMut(&K) -> bool) {
        self.next.retain(|k, _| keep(k));
    }

    /// Whether `writer` is remembered.
    pub fn knows(&self, writer: &K) -> bool {
        self.next.contains_key(writer)
    }

    /// Writers remembered.
    pub fn len(&self) -> usize {
        self.next.len()
    }

    /// Whether no writer is remembered.
    pub fn is_empty(&self) -> bool {
        self.next.is_empty()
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

    #[test]
    fn gaps_between_read_samples_are_the_lost_ones() {
        let mut g = SequenceGaps::default();
        // A writer counted from its first sample (0): 0 and 1 were lost before 2.
        assert_eq!(g.observe(&"a", 2, Some(0)), Ok(2));
        assert_eq!(g.observe(&"a", 3, Some(0)), Ok(0));
        assert_eq!(g.observe(&"a", 10, Some(0)), Ok(6));
        // Repeats and steps back are refused and change nothing.
        assert_eq!(g.observe(&"a", 10, Some(0)), Err(OutOfSequence(10, 11)));
        assert_eq!(g.observe(&"a", 4, Some(0)), Err(OutOfSequence(4, 11)));
        assert_eq!(g.observe(&"a", 11, Some(0)), Ok(0));
        // A writer that may have sent before the reader was there starts at its first.
        assert_eq!(g.observe(&"b", 500, None), Ok(0));
        assert_eq!(g.observe(&"b", 502, None), Ok(1));
        // Huge jumps saturate instead of overflowing.
        assert_eq!(g.observe(&"b", u64::MAX, None), Ok(u64::MAX - 503));
        assert_eq!(g.observe(&"b", u64::MAX, None), Ok(0));
        g.retain(|k| *k == "b");
        assert_eq!(g.len(), 1);
    }

    #[test]
    fn endless_writers_are_forgotten_oldest_first() {
        let mut g = SequenceGaps::default();
        for w in 0..(MAX_TRACKED_WRITERS as u64 + 10) {
            g.observe(&w, 0, Some(0)).unwrap();
        }
        assert_eq!(g.len(), MAX_TRACKED_WRITERS);
        // The first ten are gone: their next sample starts them afresh.
        assert_eq!(g.observe(&0, 5, None), Ok(0));
        assert_eq!(g.observe(&(MAX_TRACKED_WRITERS as u64 + 9), 5, None), Ok(4));
    }
}
