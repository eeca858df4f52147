"""The convergence study's sets of runs and integration grids: the paper set
(every run of the comparison and fixed-time studies), the broader set
(BROAD_RUNS) and the spatial set (studies.spatial's runs)."""

import dataclasses

from diagrams.scenario import (
    DesiredTrajectory,
    ExternalDisturbance,
    PdLike,
    Scenario,
    SlidingMode,
)
from studies.beyond import spatial
from studies.engine.scenarios import CaseScenario
from studies.paper import comparison, fixed_time

__all__ = [
    "SCHEMES",
    "ACCURACIES",
    "BROAD_ACCURACIES",
    "REFERENCE",
    "RUNS",
    "MOVING_REFERENCE",
    "BROAD_RUNS",
    "SPATIAL_ACCURACIES",
    "SPATIAL_REFERENCE",
    "SETS",
    "BroadScenario",
    "SetScenarios",
    "SettingKey",
]

SCHEMES = ("runge_kutta3", "bogacki_shampine3", "runge_kutta5")
ACCURACIES = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
BROAD_ACCURACIES = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
REFERENCE = ("runge_kutta3", 1e-9)

RUNS = {
    **{name: ("case1", controller) for name, controller in comparison.RUNS.items()},
    **{name: (case, "robust") for name, case in fixed_time.RUNS.items()},
}

#: A moving reference within the arm's reach: 0.1-0.2 rad at 0.5-0.9 rad/s.
MOVING_REFERENCE = DesiredTrajectory(
    offset=[0.0, 0.0, 0.0],
    amplitude=[0.1, 0.15, 0.2],
    frequency=[0.5, 0.7, 0.9],
    phase=[0.0, 0.0, 0.0],
)
_CASE1 = ([0.2, -0.3, 0.4], [0.04, 0.02, -0.03])


def _Disturbance(amplitude: float) -> ExternalDisturbance:
    """amplitude cos(15 t) + 0.1 N m on every coordinate: at 5 N m the rate of the
    lumped disturbance stays below the observer's mu2 / 2 (but at the law's
    velocity-error crossings, as in Section 4); at 10 N m it exceeds it on q2 for
    most of every period."""
    return ExternalDisturbance(
        amplitude=[amplitude] * 3, frequency=[15.0] * 3, offset=[0.1] * 3
    )


#: The broader set: name -> (changes to the case-1 scenario, longest duration).
BROAD_RUNS = {
    "moving_reference_robust": (dict(desired=MOVING_REFERENCE), None),
    "moving_reference_pd_like": (
        dict(desired=MOVING_REFERENCE, controller=PdLike()), None),
    "moving_reference_sliding_mode": (
        dict(desired=MOVING_REFERENCE, controller=SlidingMode()), None),
    "tiny_initial_error_robust": (
        dict(q0=[x / 100 for x in _CASE1[0]], v0=[x / 100 for x in _CASE1[1]]), None),
    "large_initial_error_robust": (
        dict(q0=[x * 5 for x in _CASE1[0]], v0=[x * 5 for x in _CASE1[1]]), None),
    "near_observer_condition_robust": (dict(disturbance=_Disturbance(5.0)), None),
    # Past the condition the observer leaves and re-enters sliding every period
    # (tens of events per second): 3 s show it at a bearable cost.
    "past_observer_condition_robust": (dict(disturbance=_Disturbance(10.0)), 3.0),
}  # fmt: skip

#: The spatial set: the six runs of python -m studies.spatial (n = 10
#: free-flying, n = 7 free-floating), with the default scheme at
#: SPATIAL_ACCURACIES against SPATIAL_REFERENCE (each step of these runs costs
#: several times a planar one, so the reference is one decade looser than the
#: planar sets').
SPATIAL_ACCURACIES = (1e-5, 1e-6, 1e-7)
SPATIAL_REFERENCE = ("runge_kutta3", 1e-8)

SETS = ("paper", "broad", "spatial")


def BroadScenario(base: Scenario, name: str) -> Scenario:
    changes, longest = BROAD_RUNS[name]
    scenario = CaseScenario(base, "case1", changes.get("controller", "robust"))
    duration = scenario.duration if longest is None else min(longest, base.duration)
    return dataclasses.replace(scenario, **changes, duration=duration)


def SetScenarios(base: Scenario, which: str) -> dict[str, Scenario]:
    """The scenarios of set `which` (one of SETS) built on `base`."""
    if which == "paper":
        return {
            name: CaseScenario(base, case, controller)
            for name, (case, controller) in RUNS.items()
        }
    if which == "spatial":
        return {
            name: spatial.SpatialScenario(base, mode, controller)
            for name, (mode, controller) in spatial.RUNS.items()
        }
    return {name: BroadScenario(base, name) for name in BROAD_RUNS}


def SettingKey(scheme: str, accuracy: float) -> str:
    """The name of an integration setting, "scheme@accuracy"."""
    return f"{scheme}@{accuracy:g}"
