# DensityDiagnostics.msg: the density solver's health after one step (topic /fountain/density).

# header.stamp = simulation time at the end of the step; header.frame_id = the node's frame.
std_msgs/Header header
# Index of the step these figures describe, counted from 0 at start or reset.
uint64 step
# Number of live particles in the step.
uint32 particle_count
# Rest density rho0 of the fluid, in kg/m^3.
float32 rest_density
# Mean particle density over all particles, in kg/m^3.
float32 mean_density
# Largest particle density, in kg/m^3.
float32 max_density
# Mean density error in %, compression only: mean over particles of max(rho/rho0 - 1, 0) * 100.
float32 mean_error
# Largest density error in %, compression only: max over particles of max(rho/rho0 - 1, 0) * 100.
float32 max_error
# Number of density-constraint iterations the solver ran in this step.
uint32 solver_iterations
# Pump speed applied in this step at the faucet mouth, in m/s.
float32 pump_speed
# Wall-clock time the step took to compute, in seconds.
float32 step_time
# Real-time factor: simulated seconds per wall-clock second (1 = real time).
float32 real_time_factor
# Number of inputs (commands, notes) refused since start.
uint32 rejected_inputs

# Added in 0.2 (readers of older recordings see them as 0):
# Mean signed density error in %: mean over particles of (rho/rho0 - 1) * 100. Negative where
# water is spread (a free surface, spray); unlike mean_error it cannot hide a deficit.
float32 signed_error
# Volume the water fills, in m^3: particles counted on cubes of the neighbour grid, each cube
# holding at most its own volume, so water squeezed together counts less than N * spacing^3.
float32 volume
# Solver substeps the step took (more than configured where the CFL limit split it).
uint32 substeps
# Health of the solve: HEALTH_WARN when displacements were cut or density passed 1.5 rho0,
# HEALTH_ERROR on a blow-up (velocities clamped at the substep cap, water more than 4 times as
# fast as a fall across the basin and the pump allow, or density beyond 3 rho0).
uint8 HEALTH_OK=0
uint8 HEALTH_WARN=1
uint8 HEALTH_ERROR=2
uint8 health

# Added with sleeping water (readers of older recordings see it as 0):
# Particles asleep after the step: bodies of water at rest, held and not solved until an
# awake particle comes within reach or the pump changes (docs/SOLVER.md, "Sleeping water");
# 0 where the scene lets no water sleep.
uint32 asleep_count
