"""How a study simulates a run: its options (not part of any result), the
detail phase, the progress monitor, and the arrays and record kept of it."""

import dataclasses
import math
import sys
import time

import numpy as np
from pydrake.systems.framework import EventStatus

from diagrams.closed_loop import SimulationResult
from diagrams.scenario import DumpScenario, Scenario
from studies.engine.progress import FormatSeconds
from studies.engine.workers import CouldNotRunError
from systems.arguments import IsFinitePositive

__all__ = [
    "RUN_ARRAYS",
    "DETAIL",
    "RunOptions",
    "DEFAULT_OPTIONS",
    "RunStoppedError",
    "ProgressReporter",
    "RunArrays",
    "MetricsRecord",
]

#: npz array name -> logged signal name.
RUN_ARRAYS = {
    "q": "q",
    "v": "v",
    "tau": "tau",
    "delta": "delta",
    "delta_hat": "deltahat",
    "q_d": "q_d",
    "v_d": "v_d",
    "d": "d",
    "observer_sliding": "observer_sliding",
    "arrived": "arrived",
    "base_pose": "base_pose",
}

#: The first DETAIL[0] s of every study run (the observer's transient) are
#: integrated with steps of at most DETAIL[1] s (or the scenario's max_step_size,
#: if smaller), so that the figures resolve it.
DETAIL = (0.3, 1e-3)


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How a study runs its simulations (not part of any result)."""

    progress: bool = True
    #: Wall-clock seconds a single run may take; None: no limit.
    max_wall: float | None = None
    #: Seconds of each run to check against brute force
    #: (studies.engine.verification); None: no check.
    verify: float | None = None
    #: Print what a simulation warns about (it is recorded in its metrics
    #: either way).
    warn: bool = True
    #: Write each run's Meshcat animation, OUT/animations/<run>.html
    #: (studies.engine.animation).
    animate: bool = False
    #: End the study with its one-line summary of the observer's condition
    #: (ReportExpected); the main job says it once for all its studies.
    summary: bool = True

    def __post_init__(self):
        for name in ("max_wall", "verify"):
            value = getattr(self, name)
            if value is not None and not IsFinitePositive(value):
                raise ValueError(f"{name}={value!r} must be a number of seconds > 0")


#: Progress on stderr, no wall-clock limit.
DEFAULT_OPTIONS = RunOptions()


class RunStoppedError(CouldNotRunError, RuntimeError):
    """A run hit its wall-clock limit; what it computed was kept. A limit met on
    a busy machine says nothing of the run's inputs: the run engine never
    stores it as a result (CouldNotRunError), and the next study runs it again."""


class ProgressReporter:
    """A Simulator monitor: reports each tenth of the horizon (and, on a slow run,
    after its first second and then every `interval` wall seconds) on stderr with
    an estimate of the wall time left, and stops the simulation once it has taken
    `max_wall` seconds."""

    def __init__(
        self,
        name: str,
        duration: float,
        *,
        enabled: bool = True,
        max_wall: float | None = None,
        interval: float = 10.0,
    ):
        self._name, self._duration, self._enabled = name, duration, enabled
        self._max_wall, self._interval = max_wall, interval
        self._next = 0.1
        self._start = self._last = None

    def __call__(self, context):
        now = time.perf_counter()
        if self._start is None:
            # The first slow-run report comes after one second.
            self._start, self._last = now, now + 1.0 - self._interval
        t = context.get_time()
        elapsed = now - self._start
        if self._enabled and (
            t >= self._next * self._duration or now - self._last >= self._interval
        ):
            left = elapsed * (self._duration - t) / t if t > 0 else math.inf
            print(
                f"  {self._name}: t = {t:6.2f} / {self._duration:g} s, "
                f"{elapsed:.1f} s wall, about {FormatSeconds(left)} left",
                file=sys.stderr,
                flush=True,
            )
            self._last = now
            while self._next * self._duration <= t:
                self._next += 0.1
        if self._max_wall is not None and elapsed > self._max_wall:
            return EventStatus.ReachedTermination(
                None,
                f"stopped at t = {t:g} s of {self._duration:g} s after "
                f"{elapsed:.1f} s wall (--max-wall {self._max_wall:g})",
            )
        return EventStatus.Succeeded()


def RunArrays(result: SimulationResult) -> dict[str, np.ndarray]:
    """t (N,), the integrator's step times, and (N, n) arrays in reduced
    coordinates, SI units; delta_hat is NaN for controllers without an observer."""
    arrays = {"t": result.t}
    for key, signal in RUN_ARRAYS.items():
        if signal in result.signals:
            arrays[key] = result.signals[signal]
    if "delta_hat" not in arrays:
        arrays["delta_hat"] = np.full_like(result.signals["q"], np.nan)
    return arrays


def MetricsRecord(result: SimulationResult, scenario: Scenario) -> dict:
    """The metrics of one run, with its integrator statistics, wall time, the
    scenario that made it and whether it ran to the end."""
    return {
        **result.metrics,
        "integrator": dict(result.integrator),
        "wall_seconds": result.wall_seconds,
        "complete": result.complete,
        "stopped": result.stopped,
        "scenario": DumpScenario(scenario),
    }
