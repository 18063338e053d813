//! Where the notes of `fountain notes` go: printed as JSON lines (`--dry-run`), or, once
//! the transports exist, published on `/fountain/note` (ROS 2) and `fountain/note`
//! (iceoryx2) in real time.

use std::io::Write;

use super::Note;

/// Why a note could not be delivered.
#[derive(Debug, thiserror::Error)]
pub enum SinkError {
    /// Writing to the output failed (e.g. a closed pipe).
    #[error("cannot write notes: {0}")]
    Io(#[from] std::io::Error),
    /// The transport is not available in this build.
    #[error(
        "publishing notes to /fountain/note (ROS 2) and fountain/note (iceoryx2) is not available yet: \
         the transports are not built; use --dry-run to print the notes as JSON lines"
    )]
    Unavailable,
}

/// A consumer of notes, in order of time. A publisher paces itself (sleeps until each
/// note's `time` from its start); a printer does not.
pub trait NoteSink {
    /// Delivers one note.
    fn send(&mut self, note: &Note) -> Result<(), SinkError>;
    /// Flushes whatever is buffered; called once after the last note.
    fn finish(&mut self) -> Result<(), SinkError>;
}

/// `--dry-run`: one JSON object a line, `{"time": s, "pitch": p, "loudness": l,
/// "duration": d}`, as fast as it can.
pub struct JsonLines<W: Write> {
    out: W,
}

impl<W: Write> JsonLines<W> {
    /// Prints to `out` (buffer it: one write per note otherwise).
    pub fn new(out: W) -> Self {
        Self { out }
    }
}

impl<W: Write> NoteSink for JsonLines<W> {
    fn send(&mut self, note: &Note) -> Result<(), SinkError> {
        serde_json::to_writer(&mut self.out, note).map_err(std::io::Error::from)?;
        self.out.write_all(b"\n")?;
        Ok(())
    }

    fn finish(&mut self) -> Result<(), SinkError> {
        self.out.flush()?;
        Ok(())
    }
}

/// Opens the real-time publisher. Not built yet: always [`SinkError::Unavailable`], so
/// no one mistakes a silent run for a published one.
pub fn publisher() -> Result<Box<dyn NoteSink>, SinkError> {
    Err(SinkError::Unavailable)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_lines_have_the_four_fields() {
        let mut buf = Vec::new();
        let mut s = JsonLines::new(&mut buf);
        s.send(&Note {
            time: 1.5,
            pitch: 60.0,
            loudness: 0.5,
            duration: 0.25,
        })
        .unwrap();
        s.send(&Note::rest(2.0, 0.0)).unwrap();
        s.finish().unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert_eq!(
            text,
            "{\"time\":1.5,\"pitch\":60.0,\"loudness\":0.5,\"duration\":0.25}\n\
             {\"time\":2.0,\"pitch\":-1.0,\"loudness\":0.0,\"duration\":0.0}\n"
        );
    }

    #[test]
    fn publishing_says_it_is_not_available() {
        let e = publisher().err().unwrap().to_string();
        assert!(
            e.contains("/fountain/note") && e.contains("--dry-run"),
            "{e}"
        );
    }
}
