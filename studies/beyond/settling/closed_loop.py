"""Settling time of the full closed loop (30) against the size of the initial
error (the settling-time study, part 3).

The paper's evidence of fixed-time convergence is four initial conditions within
0.4 rad. A fixed-time law's settling time must stay bounded as the initial error
grows; this study measures the robust controller's (the PD-like law (17) plus the
fixed-time observer (27), event-driven exact integration) settling-time function
on the planar benchmark of Section 4 (`Scenario()`), from initial errors
(q_e(0), v_e(0)) of norm RADII (1e-2 to 1e2, two per decade) along DIRECTIONS of
the 2n-dimensional error space (coordinate axes, diagonals, seeded random unit
vectors), with the observer started as in Section 4 (vhat_e(0) = v_e(0),
deltahat(0) = 0) and far from the disturbance (deltahat(0) = FAR_FACTORS times
the disturbance's size, vhat_e(0) offset from v_e(0)); the full set adds a few
runs on the spatial models (studies.spatial's capture move, free-floating n = 7
and free-flying n = 10).

Each run (`ClosedLoopRun`, a task of studies.engine.run_engine) reports two settling
notions, the threshold one (`settling_time_1e-4` of diagrams.analysis.AnalyzeRun)
and the exact arrival (the event-driven loop's logged `arrived` flags: the first
logged step from which every coordinate stays arrived at zero), the observer's
convergence time t_obs (every coordinate of the observer sliding, deltahat =
delta exactly, from then on; and a threshold version), T - t_obs, max |tau|, the
final errors, integrator steps and wall time. `SummarizeClosedLoop` gives the
worst times per radius and the supremum estimate; `PlotClosedLoop` and
`MarkdownTable` present them (studies.beyond.settling.closed_loop_report).
python -m studies.settling_time runs this part with parts 1-2; this command
runs it alone:

    python -m studies.settling_closed_loop [--quick] [--out output/settling_closed_loop]
"""

import copy
import dataclasses
import math
import time
import zlib

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from diagrams.analysis import AnalyzeRun, ReadLogs, ReadTrackingIntegrals
from diagrams.closed_loop import AdvanceInPhases, MakeClosedLoop
from diagrams.scenario import Scenario
from studies.engine.run_engine import Task
from studies.engine.run_store import Jsonable
from studies.engine.simulation import DETAIL
from systems.event_driven.arrival_modes import ArrivalBands

__all__ = [
    "MODELS",
    "RADII",
    "FAR_FACTORS",
    "VHAT_OFFSET_PER_FACTOR",
    "HORIZON",
    "RANDOM_DIRECTIONS",
    "OBSERVER_THRESHOLD",
    "TASK_FUNCTION",
    "RandomDirection",
    "Directions",
    "ModelScenario",
    "PLANAR_DISTURBANCE_SIZE",
    "ConvergenceTimes",
    "ClosedLoopRun",
    "ClosedLoopTasks",
]

#: The models of the sweep: "planar" is Section 4's benchmark (Scenario()); the
#: spatial ones are studies.spatial's capture move in each mode.
MODELS = ("planar", "free_floating", "free_flying")
#: Initial-error norms |(q_e(0), v_e(0))| (rad, rad/s): 1e-2 to 1e2, two per decade.
RADII = tuple(float(10.0**k) for k in np.arange(-2.0, 2.01, 0.5))
#: deltahat(0) of the far observer starts, in units of the disturbance's size
#: (`PLANAR_DISTURBANCE_SIZE`); vhat_e(0) = v_e(0) + VHAT_OFFSET_PER_FACTOR * factor.
FAR_FACTORS = (10.0, -10.0, 100.0, -100.0)
VHAT_OFFSET_PER_FACTOR = 0.01  # rad/s: 0.1 rad/s at 10x, 1 rad/s at 100x
#: Simulated time (s): Section 4's 30 s plus margin, since errors of 1e2 settle
#: after 26 to 29 s (measured); unsettled runs are flagged, not dropped.
HORIZON = 40.0
#: Random directions per model, seeded by their own key.
RANDOM_DIRECTIONS = 4
#: Observer convergence threshold (rad/s^2 for deltahat - delta, rad/s for
#: vhat_e - v_e) of the threshold notion of t_obs.
OBSERVER_THRESHOLD = 1e-6
TASK_FUNCTION = "studies.beyond.settling.closed_loop:ClosedLoopRun"


def RandomDirection(name: str, size: int) -> np.ndarray:
    """A unit vector of `size` drawn from a generator seeded by `name` alone (so
    that a direction is the same in every task list, worker and radius)."""
    rng = np.random.default_rng(zlib.crc32(name.encode("utf-8")))
    vector = rng.standard_normal(size)
    return vector / np.linalg.norm(vector)


def Directions(model: str, n: int) -> dict[str, list[float]]:
    """The deterministic direction set of the 2n-dimensional (q_e, v_e) space:
    the coordinate axes (pos_q0, neg_q0, ..., neg_v<n-1>), the diagonals
    (pos_diag, neg_diag: +-(1, ..., 1); pos_alt, neg_alt: +-(1, -1, ...)) and
    RANDOM_DIRECTIONS seeded random unit vectors (rand0, ...); name -> unit
    vector (names are safe in run-engine keys)."""
    size = 2 * n
    directions = {}
    for k in range(size):
        axis = f"{'q' if k < n else 'v'}{k % n}"
        for sign, label in ((1.0, "pos"), (-1.0, "neg")):
            vector = np.zeros(size)
            vector[k] = sign
            directions[f"{label}_{axis}"] = vector
    ones = np.ones(size) / math.sqrt(size)
    alternating = ones * (-1.0) ** np.arange(size)
    diagonals = {"pos_diag": ones, "neg_diag": -ones,
                 "pos_alt": alternating, "neg_alt": -alternating}  # fmt: skip
    directions.update(diagonals)
    for j in range(RANDOM_DIRECTIONS):
        name = f"rand{j}"
        directions[name] = RandomDirection(f"{model}/{name}", size)
    return {name: [float(x) for x in vector] for name, vector in directions.items()}


def ModelScenario(model: str) -> Scenario:
    """The base scenario of `model` (its q_d(0) is where the errors start from)."""
    if model == "planar":
        return Scenario()
    if model in MODELS:
        from studies.beyond.spatial import SpatialScenario

        return SpatialScenario(Scenario(), model, "robust")
    raise ValueError(f"model={model!r} is not one of {MODELS}")


def _ModelSize(model: str) -> int:
    return {"planar": 3, "free_floating": 7, "free_flying": 10}[model]


#: The size of the planar benchmark's lumped disturbance delta (rad/s^2): max_t
#: |delta_i(t)| on Section 4's case 1 run (its model error dominates the external
#: d, whose own size |amplitude_i| + |offset_i| over M*_ii is 2e-3 to 5e-3). The
#: far observer starts are multiples of it (a test recomputes it).
PLANAR_DISTURBANCE_SIZE = (0.03962, 0.09927, 0.4706)


def _StayingFrom(t: np.ndarray, ok: np.ndarray) -> tuple[float | None, float | None]:
    """(first logged time from which `ok` holds to the end, the logged time just
    before it): None, None if `ok` fails at the last sample."""
    if not ok[-1]:
        return None, None
    bad = np.flatnonzero(~ok)
    if len(bad) == 0:
        return float(t[0]), float(t[0])
    k = bad[-1] + 1
    return float(t[k]), float(t[k - 1])


def ConvergenceTimes(t: np.ndarray, signals: dict[str, np.ndarray]) -> dict:
    """The exact and threshold times of the loop's arrival and of the observer's
    convergence from the logs of an event-driven robust run.

    - arrival_time: the first logged step from which every coordinate's
      `arrived` flag stays 1 (the loop sets it at a step start once the
      observer coordinate slides and |q_e,i|, |v_e,i| are within the arrival
      bands, from where the exact solution is zero); the arrival lies in
      (arrival_time_lower, arrival_time], one step;
    - observer_time: likewise for `observer_sliding` (deltahat = delta and
      vhat_e = v_e exactly from then on);
    - observer_time_threshold: the first logged step from which
      |deltahat - delta| <= OBSERVER_THRESHOLD and |vhat_e - v_e| <=
      OBSERVER_THRESHOLD in every coordinate;
    - observer_first_entry: the first logged step with every coordinate sliding
      (an exit afterwards, where the observer's condition fails, is the
      difference with observer_time)."""
    arrived = np.all(signals["arrived"] > 0.5, axis=1)
    sliding = np.all(signals["observer_sliding"] > 0.5, axis=1)
    v_e = signals["v"] - signals["v_d"]
    close = np.all(
        (np.abs(signals["deltahat"] - signals["delta"]) <= OBSERVER_THRESHOLD)
        & (np.abs(signals["vhat_e"] - v_e) <= OBSERVER_THRESHOLD),
        axis=1,
    )
    arrival, arrival_lower = _StayingFrom(t, arrived)
    observer, observer_lower = _StayingFrom(t, sliding)
    threshold, _ = _StayingFrom(t, close)
    entries = np.flatnonzero(sliding)
    return {
        "arrival_time": arrival,
        "arrival_time_lower": arrival_lower,
        "observer_time": observer,
        "observer_time_lower": observer_lower,
        "observer_time_threshold": threshold,
        "observer_first_entry": float(t[entries[0]]) if len(entries) else None,
    }


def _Simulate(closed_loop, *, deltahat0, vhat_offset, duration: float):
    """SimulateClosedLoop's integration (same SimulatorConfig, accuracy and
    DETAIL phase) with the observer's estimate set after the scenario's initial
    conditions: (t, signals, integrals, integrator statistics, wall s)."""
    scenario = closed_loop.scenario
    config = scenario.simulator_config
    simulator = Simulator(closed_loop.diagram)
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    context.SetTime(config.start_time)
    context.SetAccuracy(config.accuracy)
    closed_loop.SetInitialConditions(context)
    controller_context = closed_loop.controller.GetMyMutableContextFromRoot(context)
    n = closed_loop.nominal.num_reduced()
    if deltahat0 is not None or vhat_offset != 0.0:
        # Section 4's start (set above) is vhat_e(0) = v_e(0), deltahat(0) = 0.
        x = controller_context.get_continuous_state_vector().CopyToVector()
        closed_loop.controller.SetInitialEstimate(
            controller_context,
            vhat_e=x[:n] + vhat_offset,
            deltahat=np.zeros(n) if deltahat0 is None else np.asarray(deltahat0),
        )
    start = time.perf_counter()
    AdvanceInPhases(simulator, end=config.start_time + duration,
                    max_step_size=config.max_step_size, detail=DETAIL)  # fmt: skip
    wall = time.perf_counter() - start
    integrator = simulator.get_integrator()
    stats = {
        "steps": integrator.get_num_steps_taken(),
        "derivative_evaluations": integrator.get_num_derivative_evaluations(),
        "smallest_adapted_step_size": integrator.get_smallest_adapted_step_size_taken(),
    }
    t, signals = ReadLogs(closed_loop, context)
    return t, signals, ReadTrackingIntegrals(closed_loop, context), stats, wall


def ClosedLoopRun(
    *,
    model: str,
    error: list,
    start: str = "paper",
    deltahat_factor: float = 0.0,
    vhat_offset: float = 0.0,
    duration: float = HORIZON,
    accuracy: float | None = None,
    radius: float | None = None,
    direction: str | None = None,
) -> dict:
    """One run of the robust closed loop (30) of `model` (one of MODELS) from the
    initial error `error` = (q_e(0), v_e(0)) (2n numbers, from q_d(0), v_d(0)),
    with deltahat(0) = `deltahat_factor` x PLANAR_DISTURBANCE_SIZE (0: Section
    4's start; planar only)
    and vhat_e(0) = v_e(0) + `vhat_offset` (rad/s, every coordinate), for
    `duration` s at the model's SimulatorConfig (its accuracy replaced by
    `accuracy` if given). `start`, `radius` and `direction` only label the run.
    Returns JSON-able metrics (see the module docstring); the settling times are
    None when the error is not settled at the horizon (`settled` False)."""
    base = ModelScenario(model)
    n = _ModelSize(model)
    error = np.asarray(error, float)
    if error.shape != (2 * n,) or not np.all(np.isfinite(error)):
        raise ValueError(
            f"error={error.tolist()!r} must be {2 * n} finite numbers (q_e(0), "
            f"v_e(0)) for model {model!r} (n = {n})"
        )
    scenario = _StartScenario(base, n, error, duration=duration, accuracy=accuracy)
    if deltahat_factor != 0.0 and model != "planar":
        raise ValueError(
            f"deltahat_factor={deltahat_factor!r}: the far observer starts are "
            f"defined on the planar model only, not {model!r}"
        )
    closed_loop = MakeClosedLoop(scenario)
    deltahat0 = None
    if deltahat_factor != 0.0:
        deltahat0 = deltahat_factor * np.asarray(PLANAR_DISTURBANCE_SIZE)
    t, signals, integrals, stats, wall = _Simulate(
        closed_loop,
        deltahat0=deltahat0,
        vhat_offset=float(vhat_offset),
        duration=float(duration),
    )
    labels = {
        "model": model,
        "n": n,
        "start": start,
        "radius": float(np.linalg.norm(error)) if radius is None else float(radius),
        "direction": direction,
        "error": error.tolist(),
        "deltahat_factor": float(deltahat_factor),
    }
    return _RunRecord(
        scenario,
        labels,
        vhat_offset=float(vhat_offset),
        duration=float(duration),
        run=(t, signals, integrals, stats, wall),
    )


def _StartScenario(
    base: Scenario, n: int, error: np.ndarray, *, duration, accuracy
) -> Scenario:
    """`base` started at q_d(0) + q_e(0), v_e(0) for `duration` s, its accuracy
    replaced by `accuracy` if given."""
    q_d0 = np.asarray(base.desired.Resized(n).offset, float)
    config = copy.copy(base.simulator_config)
    if accuracy is not None:
        config.accuracy = float(accuracy)
    # q_d starts at rest (the capture move too), so v_d(0) = 0.
    return dataclasses.replace(
        base,
        q0=(q_d0 + error[:n]).tolist(),
        v0=error[n:].tolist(),
        duration=float(duration),
        simulator_config=config,
    )


def _RunRecord(
    scenario: Scenario, labels: dict, *, vhat_offset: float, duration: float, run
) -> dict:
    """The JSON-able metrics of `ClosedLoopRun` from its labels and its run
    (t, signals, integrals, integrator statistics, wall s)."""
    t, signals, integrals, stats, wall = run
    config = scenario.simulator_config
    metrics = AnalyzeRun(t, signals, integrals)
    times = ConvergenceTimes(t, signals)
    settling = metrics["settling_time_1e-4"]
    observer = times["observer_time"]
    violations = metrics.get("observer_condition_violations", {})
    v_e0 = signals["v"][0] - signals["v_d"][0]
    bands = ArrivalBands(
        scenario.fixed_time_pd, scenario.controller.event_driven, config.accuracy
    )
    return Jsonable({
        **labels,
        "deltahat0": signals["deltahat"][0].tolist(),
        "vhat_tilde0": (signals["vhat_e"][0] - v_e0).tolist(),
        "vhat_offset": vhat_offset,
        "duration": duration,
        "accuracy": config.accuracy,
        "settled": settling is not None,
        "settling_time_1e-3": metrics["settling_time_1e-3"],
        "settling_time_1e-4": settling,
        **times,
        "settling_minus_observer": (
            None if settling is None or observer is None else settling - observer
        ),
        "arrival_bands": list(bands),
        "max_abs_tau": max(metrics["max_abs_tau"]),
        "max_abs_delta": np.abs(signals["delta"]).max(axis=0).tolist(),
        "final_abs_q_error": max(metrics["final_abs_q_error"]),
        "final_abs_v_error": float(np.abs(signals["v"][-1] - signals["v_d"][-1]).max()),
        "observer_condition_violation_time": sum(
            v["total_time"] for v in violations.values()
        ),
        "steps": stats["steps"],
        "derivative_evaluations": stats["derivative_evaluations"],
        "samples": len(t),
        "wall_seconds": wall,
    })  # fmt: skip


def _Task(model, start, direction, vector, radius, **arguments) -> Task:
    key = f"closed.{model}.{start}.{direction}.r{radius:.4g}"
    return Task(
        key=key,
        function=TASK_FUNCTION,
        arguments={
            "model": model,
            "error": [radius * x for x in vector],
            "start": start,
            "radius": radius,
            "direction": direction,
            **arguments,
        },
    )


def _FarStarts() -> dict[str, dict]:
    return {
        f"far_{'p' if factor > 0 else 'm'}{abs(factor):g}": {
            "deltahat_factor": factor,
            "vhat_offset": VHAT_OFFSET_PER_FACTOR * factor,
        }
        for factor in FAR_FACTORS
    }


def ClosedLoopTasks(*, quick: bool) -> list[Task]:
    """The runs of this part as run-engine Tasks (unique keys, deterministic).

    quick: six planar runs (errors 1e-2, 1 and 10 from Section 4's observer
    start, 1e-2 and 1 from a far start), about a minute on 2 cores. Full: the
    planar set, every direction at radii up to 10 and a subset above (a run
    from an error of 1e2 costs about 130,000 steps and 4 minutes, against 1,000
    steps and 1.5 s at 0.1), the far observer starts on four directions at three
    radii, and two spatial runs per mode (errors 0.1 and 1; 11 s and 40 s a run
    at Section 4's error in the free-floating and free-flying modes)."""
    planar = Directions("planar", 3)
    if quick:
        tasks = [
            _Task(
                "planar", "paper", "pos_q0", planar["pos_q0"], radius, duration=HORIZON
            )
            for radius in (1e-2, 1.0, 10.0)
        ]
        far = _FarStarts()
        tasks += [
            _Task("planar", name, "rand0", planar["rand0"], radius, **far[name],
                  duration=HORIZON)
            for name, radius in (("far_p100", 1e-2), ("far_m10", 1.0))
        ]  # fmt: skip
        tasks.append(
            _Task("planar", "paper", "rand0", planar["rand0"], 1e-2, duration=HORIZON)
        )
        return tasks
    tasks = []
    # The largest errors are costly: a subset of directions, fixed before the
    # sweep (so the worst there is over fewer runs; the summary counts them).
    large = {
        RADII[-2]: ("pos_v2", "pos_diag", "rand0"),
        RADII[-1]: ("pos_v2", "pos_q0"),
    }
    # The costliest runs first, so that two workers finish together.
    for radius in sorted(RADII, reverse=True):
        names = large.get(radius, tuple(planar))
        tasks += [
            _Task("planar", "paper", name, planar[name], radius, duration=HORIZON)
            for name in names
        ]
    for name, start in _FarStarts().items():
        for direction in ("pos_q0", "neg_v2", "pos_diag", "rand1"):
            for radius in (1e-2, 1.0, 10.0):
                tasks.append(
                    _Task("planar", name, direction, planar[direction], radius,
                          **start, duration=HORIZON)
                )  # fmt: skip
    for model in ("free_floating", "free_flying"):
        vector = Directions(model, _ModelSize(model))["rand0"]
        for radius in (1e-1, 1.0):
            tasks.append(_Task(model, "paper", "rand0", vector, radius, duration=30.0))
    return tasks
