"""Event-driven integration of the robust closed loop: devices for integrating
it exactly (the plant's acceleration map is an input), not controllers to deploy.

- integration.py: `EventDrivenIntegration` (tolerances), supported accuracies.
- observer_modes.py: the observer's modes (27), guards and transitions.
- observer_events.py: `ObserverModeLogic`, the observer's events on a host.
- exact_sliding_observer.py: `ExactSlidingDisturbanceObserver`, the observer
  (27) alone with exact sliding (open loop).
- plant_acceleration_model.py: `PlantAccelerationModel`, the simulated plant's
  affine acceleration map.
- filippov_solve.py: the closed loop's Filippov solution, plain functions.
- arrival_modes.py: the fixed-time law's arrival and departure modes.
- loop_events.py: the loop's modes and its motion on the observer's sliding set.
- robust_loop.py: `EventDrivenRobustLoop`, the law (30) with both mode logics.
- witnesses.py: `MakeEventWitnesses`, a mode logic's witness functions, and
  `ModesSlot`, where a host keeps its modes.
- isolation.py: `WitnessIsolationStepLimit`, a witness isolation as a bisection.

Shared with the other systems: systems/last_value.py (`LastValue`, results
reused when Drake recomputes a cache entry at unchanged inputs) and
systems/small_linalg.py (numpy.linalg.inv and solve of small matrices without
the wrappers' overhead, the same results).
"""
