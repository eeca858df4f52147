# Named scenarios: each name maps to Scenario overrides (the keys of
# diagrams.scenario.Scenario, as in studies/paper.yaml), applied to the defaults
# (the paper's) or to a --config file. Use them as
#   python -m studies.verify --scenario case2
#   python -m studies.run --scenario sampled_1kHz --set observer.mu2=30
# (or studies.engine.scenarios.LoadNamedScenario(name)). The paper's studies set
# controller, q0 and v0 per run and refuse a scenario that changes them, so the
# case scenarios are for where one scenario is run as given (studies.run,
# studies.verify, LoadNamedScenario).

# The paper's Section 4.1 benchmark: the defaults.
paper: {}

# The paper's four initial conditions (Section 4.2); tests/test_named_scenarios
# checks them against diagrams.scenario.PAPER_CASES.
case1:
  q0: [0.2, -0.3, 0.4]
  v0: [0.04, 0.02, -0.03]
case2:
  q0: [-0.3, 0.4, -0.2]
  v0: [0.05, -0.03, 0.04]
case3:
  q0: [-0.1, -0.2, 0.2]
  v0: [-0.01, -0.02, 0.03]
case4:
  q0: [0.4, -0.1, -0.3]
  v0: [0.03, 0.04, -0.01]

# Case 1 tracking a moving reference q_d,i = amplitude_i sin(frequency_i t)
# (rad, rad/s) instead of regulating to q_d = 0.
moving_reference:
  q0: [0.2, -0.3, 0.4]
  v0: [0.04, 0.02, -0.03]
  desired:
    amplitude: [0.1, 0.15, 0.2]
    frequency: [0.5, 0.7, 0.9]

# The robust controller as a flight computer runs it: torque held for 1 ms.
sampled_1kHz:
  controller: !SampledRobust {sampling_period: 0.001}
