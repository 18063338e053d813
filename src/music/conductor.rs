//! The conductor: plays a scene's score into the pump, one step at a time.

use super::{Mapping, MusicParams, Note, NoteRejected, Slew, validate_note};
use crate::sim::{Pump, SceneParams};

/// The note sounding at time `t` in a score sorted by time: the last note that started
/// at or before `t`, unless it is a rest or its `duration` (when not `0`) is over.
/// `None` means silence.
pub fn note_at(notes: &[Note], t: f64) -> Option<&Note> {
    let k = notes.partition_point(|n| n.time <= t);
    let n = notes.get(k.checked_sub(1)?)?;
    let over = n.duration > 0.0 && t >= n.time + n.duration as f64;
    (!n.is_rest() && !over).then_some(n)
}

/// Turns a score into pump settings: call [`Conductor::advance`] once before each step
/// with the simulation time at the start of that step. The note is a pure function of
/// the time; the speed is that note's target through a slew-rate limiter, so the same
/// score and the same step times give the same speeds, bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct Conductor {
    notes: Vec<Note>,
    mapping: Mapping,
    slew: Slew,
    jitter: f32,
    dt: f32,
    /// Time of the last `advance`, s.
    now: f64,
}

impl Conductor {
    /// A conductor for `notes` (sorted by time), starting from the idle speed.
    /// `dt` is the step length, s; `jitter` the pump's random variation, m/s.
    pub fn new(notes: Vec<Note>, mapping: Mapping, slew_rate: f32, jitter: f32, dt: f32) -> Self {
        Self {
            slew: Slew::new(slew_rate, mapping.idle_speed),
            notes,
            mapping,
            jitter,
            dt,
            now: f64::NEG_INFINITY,
        }
    }

    /// The conductor of a score `music` for the simulation `scene`, or `None` when
    /// there are no notes (a MIDI path must have been loaded into `music.notes` by the
    /// scene loader).
    pub fn from_scene(music: &MusicParams, scene: &SceneParams) -> Option<Self> {
        (!music.notes.is_empty()).then(|| Self::for_scene(music, scene))
    }

    /// A conductor with the mapping, slew rate and score of `music` (possibly empty: then
    /// [`push`](Self::push) live notes into it), and the jitter and step of `scene`.
    pub fn for_scene(music: &MusicParams, scene: &SceneParams) -> Self {
        let m = music;
        Self::new(
            m.notes.clone(),
            m.mapping(),
            m.slew_rate,
            scene.fountain.jitter,
            scene.time.dt,
        )
    }

    /// The score.
    pub fn notes(&self) -> &[Note] {
        &self.notes
    }

    /// The note sounding at `t`, s (`None`: silence or a rest).
    pub fn note_at(&self, t: f64) -> Option<&Note> {
        note_at(&self.notes, t)
    }

    /// Adds a note from a live source (the node's note inputs), with `time` on the
    /// simulation clock (e.g. the time it arrived). It is checked by [`validate_note`]
    /// first; a rejected note changes nothing. Notes stay in order of time; the ones
    /// that can no longer sound (superseded before the last [`advance`](Self::advance))
    /// are dropped, so a long live session does not grow the score.
    pub fn push(&mut self, note: Note) -> Result<(), NoteRejected> {
        validate_note(&note)?;
        let sounding = self.notes.partition_point(|n| n.time <= self.now);
        self.notes.drain(..sounding.saturating_sub(1));
        let at = self.notes.partition_point(|n| n.time <= note.time);
        self.notes.insert(at, note);
        Ok(())
    }

    /// The pump setting for the step that starts at `t`: the speed moves one step's
    /// worth of slew towards the target of the note sounding at `t`.
    pub fn advance(&mut self, t: f64) -> Pump {
        self.now = t;
        let target = self.mapping.target(note_at(&self.notes, t));
        Pump {
            speed: self.slew.advance(target, self.dt),
            jitter: self.jitter,
        }
    }

    /// The speed the last [`advance`](Self::advance) returned (before the first: the
    /// idle speed), m/s.
    pub fn speed(&self) -> f32 {
        self.slew.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn n(time: f64, pitch: f32, duration: f32) -> Note {
        Note {
            time,
            pitch,
            loudness: 1.0,
            duration,
        }
    }

    #[test]
    fn the_note_at_a_time_follows_starts_durations_and_rests() {
        let s = [
            n(0.5, 60.0, 0.0),
            n(1.0, 62.0, 0.5),
            n(2.0, -1.0, 0.0),
            n(3.0, 64.0, 0.0),
        ];
        let p = |t| note_at(&s, t).map(|n| n.pitch);
        assert_eq!(p(0.0), None, "before the first note");
        assert_eq!(p(0.5), Some(60.0));
        assert_eq!(p(0.99), Some(60.0), "duration 0 lasts until the next note");
        assert_eq!(p(1.0), Some(62.0));
        assert_eq!(p(1.49), Some(62.0));
        assert_eq!(p(1.5), None, "its duration is over");
        assert_eq!(p(2.5), None, "a rest");
        assert_eq!(p(1e9), Some(64.0));
        assert_eq!(note_at(&[], 1.0), None);
    }

    #[test]
    fn live_notes_are_checked_kept_in_order_and_pruned() {
        let mapping = Mapping::default();
        let mut c = Conductor::new(Vec::new(), mapping, 1e6, 0.0, 0.1);
        assert_eq!(c.advance(0.0).speed, mapping.idle_speed);
        c.push(n(0.05, 84.0, 0.0)).unwrap();
        assert!(c.push(n(0.06, f32::NAN, 0.0)).is_err());
        assert!(c.push(n(0.06, 130.0, 0.0)).is_err());
        assert_eq!(c.notes().len(), 1, "rejected notes change nothing");
        assert_eq!(c.advance(0.1).speed, mapping.speed_high);
        for k in 2..100 {
            c.push(n(k as f64 * 0.1, 48.0 + (k % 2) as f32, 0.0))
                .unwrap();
            c.advance(k as f64 * 0.1);
        }
        assert!(c.notes().len() <= 2, "{} notes kept", c.notes().len());
        c.push(n(20.0, 60.0, 0.0)).unwrap();
        c.push(n(15.0, -1.0, 0.0)).unwrap(); // late: sorted into place
        let times: Vec<f64> = c.notes().iter().map(|n| n.time).collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
        assert_eq!(c.advance(16.0).speed, mapping.idle_speed);
        assert_eq!(c.advance(20.0).speed, mapping.pitch_speed(60.0));
    }

    #[test]
    fn the_conductor_is_deterministic_and_follows_the_melody() {
        let notes: Vec<_> = (0..8)
            .map(|i| n(i as f64, 60.0 + 2.0 * i as f32, 0.0))
            .collect();
        let mapping = Mapping::default();
        let run = || {
            let mut c = Conductor::new(notes.clone(), mapping, 60.0, 0.0, 1.0 / 60.0);
            (0..480)
                .map(|k| c.advance(k as f64 / 60.0).speed)
                .collect::<Vec<_>>()
        };
        let a = run();
        assert_eq!(a, run());
        for i in 0..8 {
            // the last step of each note: the target has been reached
            let held = a[i * 60 + 59];
            assert_eq!(held, mapping.pitch_speed(60.0 + 2.0 * i as f32));
        }
        for w in a.windows(2) {
            assert!((w[1] - w[0]).abs() <= 1.0001);
        }
        assert!(
            (a[0] - 2.0).abs() < 1e-6,
            "one step of slew from the idle speed (1) towards 7.33: {}",
            a[0]
        );
    }
}
