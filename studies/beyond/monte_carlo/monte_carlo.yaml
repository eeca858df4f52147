# The default distributions of the Monte Carlo study (python -m studies.monte_carlo).
#
# A distribution is a number (a constant), {uniform: [low, high]},
# {log_uniform: [low, high]} (0 < low < high), {normal: [mean, std]} or
# {choice: [value, ...]} (optionally with weights: [w, ...]). A per-coordinate
# input takes a list of one distribution per reduced coordinate (base attitude,
# joint 1, joint 2), or one distribution drawn independently for each
# coordinate. Every run draws every input in the same order
# (studies.beyond.monte_carlo.sampling.SampleInputs), whether or not it is
# used, so that changing one probability does not move the other inputs' draws.

# Scenario overrides (YAML keys of diagrams.scenario.Scenario) applied to the
# defaults (the paper's) before sampling, e.g. gains or integrator settings.
scenario: {}

# Simulated seconds per run: the paper's horizon, and --quick's.
horizon: {full: 30.0, quick: 12.0}

# Wall-clock seconds a run may take before it is stopped and recorded as
# failed ("wall limit").
max_wall: 600.0

# The ACTUAL plant: factors on the NOMINAL parameters (models/parameters.py;
# the controller keeps the nominal model). The ranges hold the paper's own
# actual/nominal ratios (m0 1.07, m1 1.20, m2 1.12, mt 1.60, I0 1.10, I1 1.28,
# I2 1.28, It 1.35, a3 1.24): the base and links are known to within -20%/+30%
# to +40%, the captured target far less well (half to twice its nominal mass
# and inertia). qt_offset (rad) is added to the target's mounting angle.
plant:
  m0: {uniform: [0.8, 1.3]}
  m1: {uniform: [0.8, 1.4]}
  m2: {uniform: [0.8, 1.4]}
  mt: {uniform: [0.5, 2.0]}
  I0: {uniform: [0.8, 1.3]}
  I1: {uniform: [0.8, 1.4]}
  I2: {uniform: [0.8, 1.4]}
  It: {uniform: [0.5, 2.0]}
  a3: {uniform: [0.7, 1.4]}
  qt_offset: {uniform: [-0.1, 0.1]}

# Initial reduced state: the paper's four cases lie within +-0.4 rad and
# +-0.05 rad/s.
initial:
  q0: {uniform: [-0.4, 0.4]}
  v0: {uniform: [-0.05, 0.05]}

# d_i(t) = amplitude_i cos(frequency_i t) + offset_i (N m, rad/s): up to twice
# the paper's amplitudes and offsets (0.4, 0.2, 0.1 and 0.1 N m), frequencies
# around the paper's 0.8-1.2 rad/s.
disturbance:
  amplitude: [{uniform: [0.0, 0.8]}, {uniform: [0.0, 0.4]}, {uniform: [0.0, 0.2]}]
  frequency: {log_uniform: [0.4, 2.4]}
  offset: {uniform: [-0.2, 0.2]}

# Actuators (sampled_robust only). With probability saturation_probability a
# run has torque limits (N m), drawn around case 1's peak torques (93, 68 and
# 39 N m): from well below (saturated for most of the transient) to above
# (never reached); with rate_limit_probability a rate limit (N m/s).
actuator:
  saturation_probability: 0.5
  torque_limit: [{uniform: [40.0, 150.0]}, {uniform: [30.0, 110.0]}, {uniform: [15.0, 60.0]}]
  rate_limit_probability: 0.3
  rate_limit: {log_uniform: [200.0, 5000.0]}

# Sensors (sampled_robust only): white noise std (rad, rad/s) of an
# encoder/star-tracker grade measurement; quanta, one draw for every
# coordinate (0: none; 9.6e-5 rad and 6.0e-6 rad are 16- and 20-bit encoders);
# a delay of whole 1 ms samples.
sensor:
  q_noise_std: {log_uniform: [1.0e-6, 1.0e-4]}
  v_noise_std: {log_uniform: [1.0e-5, 1.0e-3]}
  q_quantization: {choice: [0.0, 6.0e-6, 9.6e-5]}
  v_quantization: {choice: [0.0, 1.0e-5, 1.0e-4]}
  delay_samples: {choice: [0, 1, 2]}

# Actuator faults (sampled_robust only): with probability `probability` one
# coordinate's actuator fails at start_time (s): it loses effectiveness (keeps
# a fraction of its torque), gains a bias (N m) or sticks (holds its torque of
# start_time).
fault:
  probability: 0.2
  kind: {choice: [effectiveness, bias, stuck]}
  coordinate: {choice: [0, 1, 2]}
  start_time: {uniform: [0.0, 10.0]}
  effectiveness: {uniform: [0.3, 0.9]}
  bias: {uniform: [-2.0, 2.0]}

# How a run is judged.
metrics:
  # The observer has converged once max_i |deltahat_i - delta_i| stays below
  # this (the lumped disturbance's units, N m) ...
  observer_tolerance: 0.05
  # ... averaged over the last observer_window s: the sampled observer's
  # estimate chatters around delta (by ~0.03 N m at 1 kHz), the event-driven
  # one does not (the average then changes little).
  observer_window: 0.1
  # A run whose max_i |q_e,i| exceeds this (rad) at any step, or whose state is
  # not finite, is "diverged" and stopped there.
  divergence_bound: 3.14
