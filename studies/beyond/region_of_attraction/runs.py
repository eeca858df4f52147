"""The region-of-attraction study's closed-loop runs (a task function of
studies.engine.run_engine): the planar benchmark from a given initial error,
the bounded robust controller behind torque limits with a fixed or the
adaptive level, or (30) without limits, and what the convergence argument
predicts along each run.

From the logged samples each run recomputes the law at every sample (the
controller's M*, C* v at the logged q, v and its logged deltahat): the level
(A, or the adaptive 2 min_i s_i / M*_ii) and whether the unscaled command
tau_0 + M* u is within the limits (lambda = 1). The entry time is the first
sample from which, to the end, |P(q_e,i)| and |D(v_e,i)| stay below the level
with lambda = 1: from there the law is (17) itself, and Theorem 1's fixed-time
convergence applies from the entry state (its time computed with the scalar
(18) of each coordinate, `ArrivalFrom`).
"""

import math

import numpy as np

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import OverrideScenario, Scenario
from models import PLANAR_NOMINAL_SDF
from studies.beyond.region_of_attraction.bound import Energy, SaturationPoint
from studies.beyond.settling.theory import (
    ARRIVAL_RATIO,
    FirstHittingTime,
    ScalarLaw,
    SimulateScalarError,
)
from systems.bounded_robust_laws import (
    CalcBoundedAcceleration,
    PositionPart,
    SaturationLevel,
    ScaleFactor,
    VelocityPart,
)
from systems.fixed_time_laws import FixedTimePDParameters
from systems.reduced_dynamics import ReducedDynamics

__all__ = [
    "THRESHOLD",
    "OBSERVER_TOLERANCE",
    "TRACE_PERIOD",
    "TASK_FUNCTION",
    "RunScenario",
    "LawAlongRun",
    "EntryIndex",
    "TimeLowerBound",
    "ArrivalFrom",
    "ClosedLoopRun",
]

#: The settling threshold on |q_e| (rad), as in the Monte Carlo study.
THRESHOLD = 1e-3
#: |deltahat - delta| (rad/s^2) whose first crossing is reported (the error
#: has spikes of about 1e-2 later, where the command's slope jumps).
OBSERVER_TOLERANCE = 1e-2
#: The period (s) of the trajectory kept for the figures.
TRACE_PERIOD = 0.02
TASK_FUNCTION = "studies.beyond.region_of_attraction.runs:ClosedLoopRun"


def RunScenario(*, q0, v0, controller: str, limits, fixed_level: float,
                duration: float) -> Scenario:  # fmt: skip
    """The default (Section 4) scenario from (q0, v0) with `controller`
    ("bounded_robust" or "sampled_robust"), torque limits (None: none) and the
    bounded design's fixed level (0: adaptive)."""
    overrides = {
        "controller": controller,
        "duration": duration,
        "q0": [float(x) for x in q0],
        "v0": [float(x) for x in v0],
    }
    if limits is not None:
        overrides["actuator"] = {"torque_limit": [float(x) for x in limits]}
    scenario = OverrideScenario(Scenario(), overrides)
    if controller == "bounded_robust":
        scenario = OverrideScenario(
            scenario, {"controller": {"design": {"fixed_level": fixed_level}}}
        )
    return scenario


def LawAlongRun(p: FixedTimePDParameters, signals: dict, *, limits,
                fixed_level: float, level_factor: float = 2.0) -> dict:  # fmt: skip
    """Per logged sample: the level, whether (17)'s parts are within it and
    whether the unscaled command is within the limits (lambda = 1), from the
    controller's model at the logged state and deltahat (a_d = 0)."""
    nominal = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
    q = np.asarray(signals["q"])
    q_e = q - np.asarray(signals["q_d"])
    v = np.asarray(signals["v"])
    v_e = v - np.asarray(signals["v_d"])
    deltahat = np.asarray(signals["deltahat"])
    limits = np.asarray(limits, float)
    count = len(q_e)
    level = np.zeros(count)
    unscaled = np.zeros(count, bool)
    for k in range(count):
        M, bias = nominal.CalcMassMatrixAndBiasTerm(q[k], v[k])
        feedforward = -M @ deltahat[k] + bias
        slack = limits - np.abs(feedforward)
        level[k] = SaturationLevel(M, slack, level_factor, fixed_level or None)
        feedback = M @ CalcBoundedAcceleration(p, q_e[k], v_e[k], level[k])
        unscaled[k] = (
            slack.min() > 0.0 and ScaleFactor(feedforward, feedback, limits) == 1.0
        )
    within = (np.abs(PositionPart(p, q_e)).max(axis=1) < level) & (
        np.abs(VelocityPart(p, v_e)).max(axis=1) < level
    )
    return {"level": level, "unscaled": unscaled, "within_level": within}


def EntryIndex(flags: np.ndarray) -> int | None:
    """The first index from which `flags` stay True to the end (None if the
    last is False)."""
    flags = np.asarray(flags, bool)
    if not flags[-1]:
        return None
    false = np.flatnonzero(~flags)
    return 0 if len(false) == 0 else int(false[-1]) + 1


def TimeLowerBound(p: FixedTimePDParameters, q_e, v_e, level: float) -> float:
    """A lower bound on the settling time (|q_e,i| <= THRESHOLD) of q'' =
    -sat_A(P(q)) - sat_A(D(v)) from (q_e, v_e): while |q| > q_A (P(q_A) = A)
    the position part is saturated, so the acceleration toward zero is -A +
    min(|D(v)|, A) >= 0 only while the speed toward zero is below v_A (D(v_A)
    = A), and 0 above it: the speed toward zero never exceeds max(v_A, its
    initial value), and a coordinate moving away first only adds time. Needs
    THRESHOLD > q_A; 0 for a coordinate already within THRESHOLD."""
    q_a = SaturationPoint(lambda x: PositionPart(p, x), level)
    v_a = SaturationPoint(lambda x: VelocityPart(p, x), level)
    if q_a >= THRESHOLD:
        return 0.0
    bound = 0.0
    for q, v in zip(np.asarray(q_e, float), np.asarray(v_e, float), strict=True):
        distance = abs(q) - THRESHOLD
        if distance <= 0.0:
            continue
        toward = -v * math.copysign(1.0, q)
        speed = max(v_a, toward)
        bound = max(bound, distance / speed)
    return float(bound)


def ArrivalFrom(q_e: float, v_e: float) -> float:
    """(18)'s exact arrival time from (q_e, v_e), one coordinate: the settling
    study's criterion (studies.beyond.settling.theory) with balls relative to
    the starting size N0, N <= N0 10^-k for k = 1..7, so that a start already
    inside its fixed balls is resolved too: the last hitting time plus the
    geometric tail with the homogeneous ratio 10^d (inf if the measured ratio
    of the last two increments is not below ARRIVAL_RATIO)."""
    law = ScalarLaw("fixed_time")
    x0 = np.array([q_e, v_e], float)
    size = float(law.Norm(x0))
    if size == 0.0:
        return 0.0
    run = SimulateScalarError(law, x0, accuracy=1e-8, stop_radius=size * 1e-8,
                              max_time=1e4)  # fmt: skip
    hits = [FirstHittingTime(law, run, size * 10.0**-k) for k in range(1, 8)]
    _, _, degree = law.Weights(True)
    predicted = 10.0**degree
    increments = np.diff(hits)
    if not (math.isfinite(hits[-1]) and increments[-2] > 0.0):
        return math.inf
    if increments[-1] / increments[-2] >= ARRIVAL_RATIO:
        return math.inf
    return float(hits[-1] + increments[-1] * predicted / (1.0 - predicted))


def _ArrivalFrom(q_e, v_e) -> float:
    """max_i of `ArrivalFrom` over the coordinates."""
    return float(max(ArrivalFrom(q, v) for q, v in zip(q_e, v_e, strict=True)))


def ClosedLoopRun(*, q0, v0, controller: str, limits, fixed_level: float,
                  duration: float, energy_level: float) -> dict:  # fmt: skip
    """One run and its measurements: settling time, peak |tau_i| / L_i, the
    fraction of samples with lambda = 1, the entry time and Theorem 1's
    arrival from the entry state, the first time |deltahat - delta| <=
    OBSERVER_TOLERANCE and its largest value after, V (with
    `energy_level`) along the run, and a trace every TRACE_PERIOD."""
    p = FixedTimePDParameters()
    scenario = RunScenario(q0=q0, v0=v0, controller=controller, limits=limits,
                           fixed_level=fixed_level, duration=duration)  # fmt: skip
    result = SimulateClosedLoop(MakeClosedLoop(scenario))
    t, signals = np.asarray(result.t), result.signals
    q_e = np.asarray(signals["q"]) - np.asarray(signals["q_d"])
    v_e = np.asarray(signals["v"]) - np.asarray(signals["v_d"])
    tau = np.asarray(signals["tau"])
    error = np.abs(np.asarray(signals["deltahat"]) - signals["delta"]).max(axis=1)
    within = np.flatnonzero(error <= OBSERVER_TOLERANCE)
    V = Energy(p, q_e, v_e, energy_level).sum(axis=1)
    record = {
        "settling_time": result.metrics["settling_time_1e-3"],
        "final_abs_q_error": float(np.abs(q_e[-1]).max()),
        "max_abs_tau": np.abs(tau).max(axis=0).tolist(),
        "complete": bool(result.complete),
        "observer_within_tolerance": float(t[within[0]]) if len(within) else None,
        "observer_error_after": float(error[within[0] :].max())
        if len(within)
        else None,
        "energy_start": float(V[0]),
        "energy_end": float(V[-1]),
        "energy_max_increase": float(np.diff(V).max()),
        "max_abs_v_error": float(np.abs(v_e).max()),
        "wall_seconds": float(result.wall_seconds),
    }
    if limits is not None:
        limits_array = np.asarray(limits, float)
        record["max_tau_over_limit"] = float((np.abs(tau) / limits_array).max())
        law = LawAlongRun(p, signals, limits=limits_array, fixed_level=fixed_level)
        entry = EntryIndex(law["unscaled"] & law["within_level"])
        record["unscaled_fraction"] = float(law["unscaled"].mean())
        record["level_min"] = float(law["level"].min())
        record["entry_time"] = None if entry is None else float(t[entry])
        record["arrival_after_entry"] = (
            None if entry is None else _ArrivalFrom(q_e[entry], v_e[entry])
        )
    if controller == "bounded_robust" and fixed_level > 0.0:
        record["time_lower_bound"] = TimeLowerBound(p, q_e[0], v_e[0], fixed_level)
    step = max(1, int(round(TRACE_PERIOD / max(t[1] - t[0], 1e-12))))
    record["trace"] = {
        "t": t[::step].tolist(),
        "max_abs_q_error": np.abs(q_e[::step]).max(axis=1).tolist(),
        "energy": V[::step].tolist(),
    }
    return record
