"""Checks a scenario's integration against brute force: reruns its first seconds
with the raw right-hand side (the printed equations, sgn evaluated directly: for
the event-driven robust controller, Robust, the continuous RobustContinuous) at
fixed steps, and reports the largest deviation of q and v
from the scenario's own integration.

A fixed-step integration of the discontinuous observer is only first-order
accurate (its error halves with the step), so the brute force runs at steps h,
2h and 4h: Richardson extrapolation of the first two (2 x(h) - x(2h)) is the
reference, and the same extrapolation from 2h and 4h estimates the reference's
own error, below which a deviation means nothing.

The studies check each run so with --verify; python -m studies.verify checks a
scenario and adds it to verify.json in the output folder (one entry per
scenario checked).
"""

import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import SimulatorConfig

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.past_condition import AllowedError
from diagrams.scenario import Robust, RobustContinuous, Scenario
from studies.engine.progress import FormatSeconds
from studies.engine.run_store import Dumps, Locked, ReadJson, WriteAtomically
from studies.engine.simulation import ProgressReporter
from systems.arguments import IsFinitePositive

__all__ = [
    "SECONDS",
    "STEP",
    "BRUTE_FORCE_STEPS",
    "VerifyScenario",
    "Describe",
    "RecordVerification",
]


#: Default seconds checked and brute-force step (s).
SECONDS = 1.0
STEP = 1e-5


def _BruteForce(scenario: Scenario, seconds: float, step: float) -> Scenario:
    changes = dict(
        duration=seconds,
        logging_period=0.0,
        simulator_config=SimulatorConfig(
            integration_scheme="runge_kutta2",
            max_step_size=step,
            use_error_control=False,
            start_time=scenario.simulator_config.start_time,
        ),
    )
    if isinstance(scenario.controller, Robust):
        changes["controller"] = RobustContinuous()
    with warnings.catch_warnings():
        # Fixed-step integration is what this check is for.
        warnings.simplefilter("ignore", UserWarning)
        return dataclasses.replace(scenario, **changes)


def _Simulate(scenario: Scenario, *, phase: tuple[str, str] | None = None):
    """`scenario` simulated, its warnings silenced; with a `phase` (what it is,
    a short name), announced and its progress reported on stderr
    (`ProgressReporter`)."""
    monitor = None
    if phase is not None:
        what, short = phase
        print(f"verify: {what}", file=sys.stderr, flush=True)
        monitor = ProgressReporter(short, scenario.duration)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return SimulateClosedLoop(MakeClosedLoop(scenario), monitor=monitor)


def _At(result, t: np.ndarray, signal: str) -> np.ndarray:
    """`signal` of a (dense, fixed-step) result interpolated linearly at t."""
    x = result[signal]
    return np.column_stack([np.interp(t, result.t, x[:, i]) for i in range(x.shape[1])])


#: The brute force's steps, in multiples of the step h, in the order they run:
#: the cheapest first, so that its wall time estimates the others' (a step
#: half as long costs about twice as much).
BRUTE_FORCE_STEPS = (4, 2, 1)


def VerifyScenario(
    scenario: Scenario,
    *,
    seconds: float = SECONDS,
    step: float = STEP,
    progress: bool = False,
) -> dict:
    """Integrates the first `seconds` of `scenario` as configured and by brute
    force (raw right-hand side, fixed steps 4h, 2h, h = `step`; with
    `progress`, each phase and the wall time left are reported on stderr,
    see `BRUTE_FORCE_STEPS`); returns, per
    signal (q rad, v rad/s) and coordinate, the largest deviation from the
    extrapolated brute force and that reference's error estimate, and whether
    they are consistent: the deviation within three error estimates plus ten
    times the scenario's integrator accuracy (relative to the signals' size)."""
    for name, value in (("seconds", seconds), ("step", step)):
        if not IsFinitePositive(value):
            raise ValueError(f"{name}={value!r} must be a finite number > 0")
    seconds = min(seconds, scenario.duration)
    if 4 * step > seconds:
        raise ValueError(f"step={step!r} must be at most seconds / 4 = {seconds / 4}")

    def Phase(what: str, short: str) -> tuple[str, str] | None:
        return (what, short) if progress else None

    own = _Simulate(
        dataclasses.replace(scenario, duration=seconds),
        phase=Phase(f"the scenario's own integration of {seconds:g} s", "own"),
    )
    runs, first = {}, None
    for number, k in enumerate(BRUTE_FORCE_STEPS, start=1):
        what = (
            f"brute force {number} of {len(BRUTE_FORCE_STEPS)}, fixed step "
            f"{k * step:g} s"
        )
        if first is not None:
            # The wall time goes as the number of steps, 1 / step.
            left = sum(first * BRUTE_FORCE_STEPS[0] / j
                       for j in BRUTE_FORCE_STEPS[number - 1:])  # fmt: skip
            what += f" (about {FormatSeconds(left)} left in all)"
        runs[k] = _Simulate(
            _BruteForce(scenario, seconds, k * step),
            phase=Phase(what, f"step {k * step:g} s"),
        )
        first = runs[k].wall_seconds if first is None else first
    result = _Compare(own, [runs[k] for k in (1, 2, 4)], scenario)
    result.update(seconds=seconds, step=step)
    result["wall_seconds"] = own.wall_seconds + sum(
        b.wall_seconds for b in runs.values()
    )
    result["own_wall_seconds"] = own.wall_seconds
    if "past_condition_refinement" in own.metrics:
        # Past the observer's condition the own run may be integrated finer.
        result["past_condition_refinement"] = own.metrics["past_condition_refinement"]
    return result


def _Compare(own, brute: list, scenario: Scenario) -> dict:
    """The deviations of `own` from the extrapolation of the brute force's runs
    at h, 2h, 4h (`brute`), the reference's error, and the verdict."""
    t = own.t[own.t <= min(b.t[-1] for b in brute)]
    result = {}
    for signal in ("q", "v"):
        h, h2, h4 = (_At(b, t, signal) for b in brute)
        reference = 2 * h - h2
        deviation = np.abs(own[signal][: len(t)] - reference).max(axis=0)
        error = np.abs(reference - (2 * h2 - h4)).max(axis=0)
        result[f"max_abs_{signal}_deviation"] = deviation.tolist()
        result[f"reference_{signal}_error"] = error.tolist()
    for key in ("deviation", "error"):
        names = ("max_abs_q_deviation", "max_abs_v_deviation") if key == (
            "deviation") else ("reference_q_error", "reference_v_error")  # fmt: skip
        result[f"max_{key}"] = max(max(result[name]) for name in names)
    # What the scenario's own integration may deviate by (10 accuracy relative
    # to the signals' size), plus the reference's error.
    accuracy = scenario.simulator_config.accuracy
    result["allowed_deviation"] = 3.0 * result["max_error"] + AllowedError(
        accuracy, own
    )
    result["consistent"] = result["max_deviation"] <= result["allowed_deviation"]
    return result


def Describe(result: dict) -> str:
    verdict = "consistent" if result["consistent"] else "NOT consistent"
    return (
        f"first {result['seconds']:g} s against brute force (raw right-hand side, "
        f"fixed steps from {result['step']:g} s, extrapolated): largest deviation "
        f"q {max(result['max_abs_q_deviation']):.2e} rad, "
        f"v {max(result['max_abs_v_deviation']):.2e} rad/s; the brute force's own "
        f"error is about {result['max_error']:.2e} (allowed with the scenario's "
        f"accuracy: {result['allowed_deviation']:.2e}): {verdict}"
        + _DescribeRefinement(result.get("past_condition_refinement"))
    )


def _DescribeRefinement(refinement: dict | None) -> str:
    if refinement is None:
        return ""
    return (
        f"; past the observer's condition the scenario's own run was integrated "
        f"at accuracy {refinement['accuracy']:g} (configured "
        f"{refinement['configured_accuracy']:g}"
        + ("" if refinement["resolved"] else ", not resolved there")
        + ")"
    )


def RecordVerification(out: Path, name: str, result: dict) -> None:
    """Adds `result` as entry `name` of out/verify.json (locked, atomic)."""
    with Locked(out, ".verify.lock"):
        entries = ReadJson(out / "verify.json")
        entries = entries if isinstance(entries, dict) else {}
        entries[name] = result
        WriteAtomically(out / "verify.json", (Dumps(entries) + "\n").encode())
