# PumpCommand.msg: direct control of the faucet (topic /fountain/pump).

# mode: follow the notes; speed and jitter are ignored (the default).
uint8 MODE_MUSIC=0
# mode: hold the speed and jitter given here, ignore notes.
uint8 MODE_MANUAL=1

# One of the MODE_* constants above; any other value is rejected.
uint8 mode
# Base exit speed of the water at the faucet mouth, upward, in m/s (finite, >= 0).
float32 speed
# Amplitude of the random variation added to speed, in m/s (finite, >= 0);
# each particle in the faucet gets speed + jitter * rand() with rand() in [0, 1).
float32 jitter
