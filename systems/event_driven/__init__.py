"""Event-driven integration of the robust closed loop: devices for integrating
it exactly (the plant's acceleration map is an input), not controllers to deploy.

- integration.py: `EventDrivenIntegration` (tolerances), supported accuracies.
- observer_modes.py: the observer's modes (27), events and transitions.
- arrival_modes.py: the fixed-time law's arrival and departure modes.
- robust_loop.py: `EventDrivenRobustLoop`, the law (30) with both mode logics.

Shared with the other systems: systems/last_value.py (`LastValue`, results
reused when Drake recomputes a cache entry at unchanged inputs) and
systems/small_linalg.py (numpy.linalg.inv and solve of small matrices without
the wrappers' overhead, the same results).
"""
