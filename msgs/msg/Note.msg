# Note.msg: one musical event from an external source (MIDI player, audio analyser, voice)
# (topic /fountain/note). A higher pitch drives a faster jet.

# Source time of the note's start (seconds + nanoseconds in the source's clock).
builtin_interfaces/Time stamp
# Pitch as a MIDI note number (60 = middle C), fractional for voice; < 0 means a rest.
float32 pitch
# Loudness (amplitude), dimensionless, 0 (silent) .. 1 (loudest).
float32 loudness
# Duration in seconds; 0 means the note lasts until the next note.
float32 duration
