//! `fountain notes`: play a music or voice source as notes.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};

use std::path::PathBuf;

use fountain::music::{self as music, NoteSink};
use fountain::transport::notes::{NoteTransport, note_publisher};

#[derive(Debug, Args)]
pub struct NotesArgs {
    #[command(subcommand)]
    pub source: NotesSource,
    /// Print the notes as JSON lines, as fast as possible, instead of publishing them.
    #[arg(long, global = true)]
    pub dry_run: bool,
    /// Where to publish: `ros2` (/fountain/note), `iox2` (fountain/note, shared memory),
    /// or both (`ros2,iox2`).
    #[arg(
        long,
        global = true,
        value_enum,
        value_delimiter = ',',
        default_value = "ros2"
    )]
    pub transport: Vec<NoteTransportArg>,
    /// The node's iox2.prefix: notes go on `<prefix>/note` (with `--transport iox2`).
    #[arg(long, global = true, value_name = "PREFIX")]
    pub iox2_prefix: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum NoteTransportArg {
    /// ROS 2 topic `/fountain/note`.
    Ros2,
    /// iceoryx2 service `fountain/note`.
    Iox2,
}

#[derive(Debug, Subcommand)]
pub enum NotesSource {
    /// A standard MIDI file: the melody is the highest sounding note.
    Midi {
        /// The file (.mid).
        file: PathBuf,
        /// Play only this track (0-based; default: every track).
        #[arg(long)]
        track: Option<usize>,
    },
    /// A WAV file, or `-`: raw signed 16-bit little-endian mono PCM on standard input
    /// (`arecord -f S16_LE -r 16000 -c 1 | fountain notes audio -`).
    Audio(AudioArgs),
    /// A hand-written score: TOML with `[[notes]]` tables (time, pitch, loudness, duration).
    Score {
        /// The file (.toml).
        file: PathBuf,
    },
}

#[derive(Debug, Args)]
pub struct AudioArgs {
    /// The WAV file, or `-` for raw PCM on standard input.
    pub file: PathBuf,
    /// Sample rate of the raw PCM on standard input, Hz (a WAV file says its own).
    #[arg(long, default_value_t = 16000)]
    pub rate: u32,
    /// Analysis window, s (must hold two periods of --fmin).
    #[arg(long, default_value_t = 0.04)]
    pub window: f32,
    /// Hop between windows, s: one note per hop.
    #[arg(long, default_value_t = 0.01)]
    pub hop: f32,
    /// Lowest pitch looked for, Hz.
    #[arg(long, default_value_t = 60.0)]
    pub fmin: f32,
    /// Highest pitch looked for, Hz.
    #[arg(long, default_value_t = 1000.0)]
    pub fmax: f32,
    /// YIN threshold (lower: fewer, surer voiced windows).
    #[arg(long, default_value_t = 0.15)]
    pub threshold: f32,
    /// Windows quieter than this (RMS, dBFS) are rests.
    #[arg(long, default_value_t = -50.0, allow_negative_numbers = true)]
    pub silence_db: f32,
}

pub(super) fn notes(args: NotesArgs) -> Result<()> {
    let mut sink: Box<dyn NoteSink> = if args.dry_run {
        Box::new(music::JsonLines::new(std::io::BufWriter::new(
            std::io::stdout().lock(),
        )))
    } else {
        // The publishers say whom they found (or warn that nobody listens). RustDDS and
        // ros2-client are quiet: they log errors for the normal wait for a match
        // (subscription counts of a writer not yet in the graph) and for leaving
        // multicast groups on loopback.
        env_logger::Builder::from_env(
            env_logger::Env::default()
                .default_filter_or("warn,rustdds=off,ros2_client=off,fountain=info"),
        )
        .init();
        let mut config = fountain::config::NodeConfig::default();
        if let Some(p) = &args.iox2_prefix {
            config.iox2.prefix = p.clone();
        }
        config
            .validate(std::path::Path::new("(command line)"))
            .context("invalid --iox2-prefix")?;
        let transports: Vec<_> = args
            .transport
            .iter()
            .map(|t| match t {
                NoteTransportArg::Ros2 => NoteTransport::Ros2,
                NoteTransportArg::Iox2 => NoteTransport::Iox2,
            })
            .collect();
        note_publisher(&config, &transports)?
    };
    let result = play(args.source, sink.as_mut());
    let finished = sink.finish();
    match result {
        // A closed pipe (`| head`) ends the listing, it is not a failure.
        Err(e) if is_broken_pipe(&e) => Ok(()),
        Err(e) => Err(e),
        Ok(()) => match finished {
            Err(music::SinkError::Io(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
            other => Ok(other?),
        },
    }
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    matches!(e.downcast_ref::<music::SinkError>(),
        Some(music::SinkError::Io(io)) if io.kind() == std::io::ErrorKind::BrokenPipe)
}

fn play(source: NotesSource, sink: &mut dyn NoteSink) -> Result<()> {
    let mut send = |n: music::Note| sink.send(&n);
    match source {
        NotesSource::Midi { file, track } => {
            for n in music::midi::load_midi(&file, track)? {
                send(n)?;
            }
        }
        NotesSource::Score { file } => {
            for n in music::score::load_score(&file)? {
                send(n)?;
            }
        }
        NotesSource::Audio(a) => {
            let params = music::audio::AnalysisParams {
                window: a.window,
                hop: a.hop,
                fmin: a.fmin,
                fmax: a.fmax,
                threshold: a.threshold,
                silence_db: a.silence_db,
                ..Default::default()
            };
            if a.file.as_os_str() == "-" {
                let mut tracker = music::audio::PitchTracker::new(params, a.rate)?;
                music::audio::track_pcm_stream(
                    std::io::stdin().lock(),
                    "standard input",
                    &mut tracker,
                    &mut send,
                )??;
            } else {
                let (samples, rate) = music::audio::read_wav(&a.file)?;
                let mut tracker = music::audio::PitchTracker::new(params, rate)?;
                tracker.push(&samples, &mut send)?;
            }
        }
    }
    Ok(())
}
