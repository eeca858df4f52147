"""The benchmark's timed runs: one run of a scenario timed as the studies run
it, the scenarios several sections share, and the comparisons of their
metrics and costs."""

import dataclasses
import math
import time

import numpy as np
from pydrake.systems.analysis import SimulatorConfig

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import Scenario
from studies.engine.scenarios import CaseScenario, LoadNamedScenario
from studies.paper import comparison, fixed_time

__all__ = [
    "METRICS",
    "ErrorControlledConfig",
    "TimedRun",
    "MetricError",
    "WallPerSimulatedSecond",
    "Section4Scenarios",
    "SampledScenario",
]

METRICS = ("iae_q", "iae_v", "itae_q", "itae_v")


def ErrorControlledConfig(scheme: str, accuracy: float) -> SimulatorConfig:
    """Drake's error-controlled `scheme` at `accuracy`, steps of at most 0.1 s."""
    return SimulatorConfig(
        integration_scheme=scheme, accuracy=accuracy, max_step_size=0.1
    )


def TimedRun(scenario: Scenario, *, detail=None, profile=None) -> dict:
    """One run of `scenario`, timed (wall: building the diagram and simulating);
    with a `profile` (anything with enable() and disable(), e.g. a
    cProfile.Profile), the simulation runs under it."""
    start = time.perf_counter()
    loop = MakeClosedLoop(scenario)
    if profile is not None:
        profile.enable()
    try:
        result = SimulateClosedLoop(loop, detail=detail)
    finally:
        if profile is not None:
            profile.disable()
    wall = time.perf_counter() - start
    settled = result.metrics["settling_time_1e-4"]
    after = result.t >= (settled + 1.0 if settled is not None else math.inf)
    return {
        "metrics": {key: result.metrics[key] for key in METRICS},
        "wall_seconds": wall,
        "simulation_seconds": result.wall_seconds,
        "steps": result.integrator["steps"],
        "derivative_evaluations": result.integrator["derivative_evaluations"],
        "horizon": scenario.duration,
        "max_abs_q_error_after_settling": (
            float(np.abs(result["q"][after]).max()) if after.any() else None
        ),
    }


def MetricError(metrics: dict | None, reference: dict) -> float | None:
    """The largest relative deviation of `metrics` from `reference` over the
    METRICS and their coordinates (None without metrics)."""
    if metrics is None:
        return None
    return max(
        abs(value - expected) / abs(expected)
        for key in METRICS
        for value, expected in zip(metrics[key], reference[key], strict=True)
    )


def WallPerSimulatedSecond(row: dict) -> float:
    """Wall seconds per simulated second of a run (up to where it got)."""
    return row["wall_seconds"] / row.get("reached", row["horizon"])


def Section4Scenarios(base: Scenario, horizon: float) -> dict[str, Scenario]:
    """The paper's Section 4 runs on `base`, `horizon` s each: case 1 with the
    three controllers (studies.comparison), cases 2-4 robust (studies.fixed_time)."""
    return {
        name: dataclasses.replace(
            CaseScenario(base, case, controller), duration=horizon
        )
        for name, (case, controller) in {
            **{n: ("case1", c) for n, c in comparison.RUNS.items()},
            **{n: (c, "robust") for n, c in fixed_time.RUNS.items()},
        }.items()
    }


def SampledScenario(base: Scenario) -> Scenario:
    """Case 1 with the sampled-data robust controller at 1 kHz (the named
    scenario sampled_1kHz on `base`)."""
    sampled = LoadNamedScenario("sampled_1kHz", base=base)
    return CaseScenario(sampled, "case1", "sampled_robust")
