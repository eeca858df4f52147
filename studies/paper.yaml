# The paper's Section 4 scenario (the defaults of diagrams.scenario.Scenario).
# Copy and edit it for python -m studies --config FILE.yaml; keys left out keep
# these values. The studies set controller, q0 and v0 per run.
plant_model: planar_free_flyer_actual.sdf
controller_model: planar_free_flyer_nominal.sdf
base_joint: planar
mode: free_flying
base_pose0: []
# The controller, a tagged variant: !Robust (the default, integrated exactly
# with these tolerances), !RobustContinuous {}, !SampledRobust
# {sampling_period: 0.001}, !PdLike {} or !SlidingMode {}.
controller: !Robust
  event_driven:
    entry_tolerance: 1.0e-06
    arrival_position_band: 1.0e-10
    arrival_velocity_band: 1.0e-06
    arrival_damping_rate: 20.0
    rate_time_step: 1.0e-06
fixed_time_pd:
  k1: 0.4
  k2: 0.8
  h1: 0.1
  h2: 0.2
  alpha1: 0.3333333333333333
observer:
  mu1: 18.0
  mu2: 27.0
  gamma: 1.0
sliding_mode:
  mu: 2.0
  k: 1.0
  eta: 0.1
  epsilon: 0.01
q0: [0.2, -0.3, 0.4]
v0: [0.04, 0.02, -0.03]
disturbance:
  enabled: true
  amplitude: [0.4, 0.2, 0.1]
  frequency: [1.2, 0.8, 0.9]
  offset: [0.1, 0.1, 0.1]
desired:
  offset: []
  amplitude: []
  frequency: []
  phase: []
  goal: []
  move_start: 0.0
  move_duration: 10.0
logging_period: 0.0
duration: 30.0
simulator_config:
  integration_scheme: runge_kutta3
  max_step_size: 0.1
  accuracy: 1.0e-05
  use_error_control: true
  start_time: 0.0
  target_realtime_rate: 0.0
  publish_every_time_step: false
