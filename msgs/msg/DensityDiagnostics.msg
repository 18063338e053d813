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
