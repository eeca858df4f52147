"""Benchmark: the project's default configuration (event-driven integration of
the robust closed loop, RK3 at the accuracy the convergence study chose; or the
settings of --config) against

(a) the naive configuration: Drake's error-controlled RK3 on the plain
    right-hand side (RobustFixedTimeController, sgn evaluated directly), and
(b) a hand-written NumPy/SciPy script: the closed-form planar model and the same
    controller integrated by scipy.integrate.solve_ivp (RK45),

all in one process. The default is timed as the studies run it (the first 0.3 s
with steps of at most 1 ms for the figures). The naive baselines cannot run the
30 s case in minutes, so
all three are compared on a short horizon by cost per simulated second and by
the metric error against the tightest converged run (event-driven, RK3 at 1e-9)
on that same horizon; the default is also timed on the full Section 4 (six 30 s
runs), and on 30 s against 120 s (cost linear in the horizon).

The section "cost against n" times one run of the robust controller for each
model size, n = 3 (case 1, planar), 7 (spatial, free-floating) and 10 (spatial,
free-flying, both along `studies.spatial`'s capture move), per integrator step
and per derivative evaluation, next to the cost of the model evaluations one
derivative evaluation needs (M* and C* v of the nominal and the actual reduced
models; Drake's M and C v of the full plant): the ratios to n = 3 and power fits
~ n^p show whether the step cost grows like the multibody computations or
faster. `--only cost_against_n` runs this section alone.

Every run is timed in seconds and in yardsticks (`studies.yardstick`: a fixed
compiled workload, a fixed-step RK4 integration of the raw closed loop of case
1, timed in the same process), so that the figures in yardsticks mean the same
on a busier machine. The section "yardstick" prints it and its IAE against the
exact (event-driven) run's; the section "profile" shows where the time of a
case 1 run goes (cProfile's own time, grouped by module into witness functions,
solves, model evaluations, small linear algebra, the integrator and framework,
and the rest), for the exact run and for the sampled-data controller at 1 kHz.

Prints a table with the ratios and writes benchmark.json into the output folder.
"""

import contextlib
import cProfile
import dataclasses
import json
import math
import pstats
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import SimulatorConfig

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import RobustContinuous, Scenario
from models import ResolveModelPath
from models.parameters import ACTUAL_PARAMETERS, NOMINAL_PARAMETERS
from models.planar_reference import PlanarReferenceModel
from studies import yardstick
from studies.beyond import spatial
from studies.engine.command_line import DEFAULT_OUT, AddScenarioArguments, StudyParser
from studies.engine.run_store import Jsonable, WriteAtomically
from studies.engine.scenarios import CaseScenario, LoadNamedScenario, LoadStudyScenario
from studies.engine.simulation import DETAIL
from studies.paper import comparison, fixed_time
from systems.reduced_model_factory import LoadReducedModel

__all__ = [
    "METRICS",
    "SECTIONS",
    "HandWrittenSolveIvp",
    "MetricError",
    "CostScenarios",
    "ModelEvaluationCost",
    "PowerFitExponent",
    "COST_MEASURES",
    "CostAgainstN",
    "YardstickSection",
    "PROFILE_CATEGORIES",
    "REST",
    "ProfileCategory",
    "WhereTheTimeGoes",
    "ProfileRun",
    "ProfileScenarios",
    "SampledScenario",
    "WithoutTheSampledArithmetic",
    "ArithmeticReplay",
    "ReplayingTheExactArithmetic",
    "Section4Scenarios",
    "ReplayedRun",
    "ExactFloor",
    "SampledFloor",
    "FloorSection",
    "InYardsticks",
    "run",
    "PrintYardstick",
    "Print",
    "PrintFloor",
    "PrintProfile",
    "PrintCostAgainstN",
    "main",
]

METRICS = ("iae_q", "iae_v", "itae_q", "itae_v")
#: The benchmark's sections, each of which `--only` may run alone.
SECTIONS = (
    "yardstick",
    "section4",
    "short_horizon",
    "cost_against_n",
    "profile",
    "floor",
)


def _Config(scheme: str, accuracy: float) -> SimulatorConfig:
    return SimulatorConfig(
        integration_scheme=scheme, accuracy=accuracy, max_step_size=0.1
    )


def _Drake(scenario: Scenario, *, detail=None, profile=None) -> dict:
    """One run of `scenario`, timed (wall: building the diagram and simulating);
    with a cProfile.Profile `profile`, the simulation runs under it."""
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


class _WallLimitError(Exception):
    pass


def HandWrittenSolveIvp(
    scenario: Scenario, *, horizon: float, rtol: float, wall_limit: float
) -> dict:
    """The script a researcher would write: the closed-form planar model (actual
    parameters for the plant, nominal for the controller), the laws (17), (27),
    (30) with sgn evaluated directly, and solve_ivp's RK45, with the gains,
    disturbance and initial state of `scenario` (the planar benchmark with a
    constant q_d). IAE/ITAE are integrated as extra states, like the Drake runs.
    Stops (and reports how far it got) after `wall_limit` seconds."""
    from scipy.integrate import solve_ivp

    defaults = Scenario()
    if (scenario.plant_model, scenario.controller_model) != (
        defaults.plant_model,
        defaults.controller_model,
    ) or not scenario.desired.is_constant():
        raise ValueError(
            "the hand-written baseline models the planar benchmark "
            f"({defaults.plant_model}, {defaults.controller_model}) with a constant "
            "desired position only"
        )
    actual = PlanarReferenceModel(ACTUAL_PARAMETERS)
    nominal = PlanarReferenceModel(NOMINAL_PARAMETERS)
    pd, observer, disturbance = (
        scenario.fixed_time_pd,
        scenario.observer,
        (scenario.disturbance),
    )
    k1, k2, h1, h2 = pd.k1, pd.k2, pd.h1, pd.h2
    a1, a2, b1, b2 = pd.Exponents()
    mu1, mu2, g = observer.mu1, observer.mu2, observer.gamma
    amplitude, frequency, offset = (
        np.array(x, float) * disturbance.enabled
        for x in (disturbance.amplitude, disturbance.frequency, disturbance.offset)
    )
    # An empty desired offset (the default) is zeros, one per coordinate.
    q_d = np.array(scenario.desired.Resized(3).offset, float)
    q0, v0 = np.array(scenario.q0, float), np.array(scenario.v0, float)

    def sig(x, a):
        return np.abs(x) ** a * np.sign(x)

    def rhs(t, x):
        if time.perf_counter() > deadline:
            raise _WallLimitError(t)
        q, v, vhat, dhat = x[0:3], x[3:6], x[6:9], x[9:12]
        d = amplitude * np.cos(frequency * t) + offset
        q_e = q - q_d
        Mn, Cn = nominal.CalcMassMatrix(q), nominal.CalcBiasTerm(q, v)
        u = -(k1 * sig(q_e, a1) + k2 * sig(v, a2) + h1 * sig(q_e, b1) + h2 * sig(v, b2))
        tau_c = Mn @ u + Cn - Mn @ dhat
        vdot = np.linalg.solve(
            actual.CalcMassMatrix(q), tau_c + d - actual.CalcBiasTerm(q, v)
        )
        e = vhat - v
        vhat_dot = (
            np.linalg.solve(Mn, tau_c - Cn)
            + dhat
            - mu1 * (sig(e, 0.5) + g * sig(e, 1.5))
        )
        dhat_dot = -mu2 * (0.5 * np.sign(e) + 2 * g * e + 1.5 * g * g * sig(e, 2))
        errors = np.concatenate([np.abs(q_e), np.abs(v)])
        return np.concatenate([v, vdot, vhat_dot, dhat_dot, errors, t * errors])

    x0 = np.concatenate([q0, v0, v0, np.zeros(3), np.zeros(12)])
    start = time.perf_counter()
    deadline = start + wall_limit
    try:
        solution = solve_ivp(
            rhs, (0.0, horizon), x0, method="RK45", rtol=rtol, atol=rtol
        )
        reached, finished = horizon, True
        final = solution.y[:, -1]
        evaluations, steps = solution.nfev, len(solution.t) - 1
    except _WallLimitError as stop:
        reached, finished, final = float(stop.args[0]), False, None
        evaluations = steps = None
    wall = time.perf_counter() - start
    metrics = None
    if final is not None:
        i = final[12:24].reshape(2, 2, 3)  # [iae, itae] x [q, v] x coordinates
        metrics = {
            "iae_q": i[0, 0].tolist(),
            "iae_v": i[0, 1].tolist(),
            "itae_q": i[1, 0].tolist(),
            "itae_v": i[1, 1].tolist(),
        }
    return {
        "metrics": metrics,
        "wall_seconds": wall,
        "steps": steps,
        "derivative_evaluations": evaluations,
        "horizon": horizon,
        "reached": reached,
        "finished": finished,
    }


def MetricError(metrics: dict | None, reference: dict) -> float | None:
    if metrics is None:
        return None
    return max(
        abs(value - expected) / abs(expected)
        for key in METRICS
        for value, expected in zip(metrics[key], reference[key], strict=True)
    )


def _PerSecond(row: dict) -> float:
    return row["wall_seconds"] / row.get("reached", row["horizon"])


def CostScenarios(base: Scenario) -> dict[int, tuple[str, Scenario]]:
    """n -> (label, scenario): the robust controller on the planar benchmark's
    case 1 (n = 3) and on the spatial benchmark's capture move, free-floating
    (n = 7) and free-flying (n = 10)."""
    return {
        3: ("planar, case 1", CaseScenario(base, "case1", "robust")),
        7: (
            "spatial, free-floating",
            spatial.SpatialScenario(base, "free_floating", "robust"),
        ),
        10: (
            "spatial, free-flying",
            spatial.SpatialScenario(base, "free_flying", "robust"),
        ),
    }


def _MeanSeconds(evaluate, states) -> float:
    """Mean wall seconds of `evaluate(state)` over `states`, after a few
    untimed calls (first-call allocations and caches are not the steady cost)."""
    for state in states[:10]:
        evaluate(state)
    start = time.perf_counter()
    for state in states:
        evaluate(state)
    return (time.perf_counter() - start) / len(states)


def ModelEvaluationCost(scenario: Scenario, *, calls: int = 2000, seed=0) -> dict:
    """Mean seconds per call of the model terms of `scenario` at random states
    near its initial state: (M*, C* v) of the nominal and the actual reduced
    models (the unchecked calls the systems make), and Drake's CalcMassMatrix +
    CalcBiasTerm on the full (actual) plant."""
    rng = np.random.default_rng(seed)
    nominal, actual = (
        LoadReducedModel(
            ResolveModelPath(path), mode=scenario.mode, base_joint=scenario.base_joint
        )
        for path in (scenario.controller_model, scenario.plant_model)
    )
    n = nominal.num_reduced()
    # Near q0 (and away from the rpy singularity at pitch = +-pi/2).
    q = np.asarray(scenario.q0, float) + rng.uniform(-0.2, 0.2, (calls, n))
    v = rng.uniform(-0.5, 0.5, (calls, n))
    reduced = list(zip(q, v, strict=True))

    def Reduced(model):
        return lambda state: model.CalcMassMatrixAndBiasTermUnchecked(*state)

    plant = actual.plant()
    context = plant.CreateDefaultContext()
    # A full plant state from each reduced one, so the plant sees states like
    # the simulation's (the rpy base's angles stay small).
    full = [actual.PlantStateFromReducedState(*state) for state in reduced]

    def FullPlant(x):
        plant.SetPositionsAndVelocities(context, x)
        plant.CalcMassMatrix(context)
        plant.CalcBiasTerm(context)

    cost = {
        "n": n,
        "calls": calls,
        "nominal_reduced_seconds": _MeanSeconds(Reduced(nominal), reduced),
        "actual_reduced_seconds": _MeanSeconds(Reduced(actual), reduced),
        "full_plant_seconds": _MeanSeconds(FullPlant, full),
        "full_plant_nv": plant.num_velocities(),
    }
    cost["reduced_models_seconds"] = (
        cost["nominal_reduced_seconds"] + cost["actual_reduced_seconds"]
    )
    return cost


def PowerFitExponent(n, values) -> float:
    """p of the least-squares fit log(value) = p log(n) + c."""
    return float(np.polyfit(np.log(n), np.log(values), 1)[0])


#: What the cost-against-n section compares across n: per-step and
#: per-evaluation simulation cost, and the model computations per evaluation.
COST_MEASURES = (
    "wall_per_step_us",
    "wall_per_evaluation_us",
    "reduced_models_us",
    "full_plant_us",
)


def CostAgainstN(
    base: Scenario, *, horizon: float, calls: int = 2000, say=lambda message: None
) -> dict:
    """One run of `horizon` s (with the studies' DETAIL) per n of
    `CostScenarios(base)`, the model evaluation costs per n, their ratios to the
    smallest n and power-fit exponents across n, all measured in this process."""
    rows = {}
    for n, (label, scenario) in CostScenarios(base).items():
        say(f"  n = {n} ({label}): {horizon:g} s run, then {calls} model calls")
        run = _Drake(dataclasses.replace(scenario, duration=horizon), detail=DETAIL)
        cost = ModelEvaluationCost(scenario, calls=calls)
        if cost["n"] != n:
            raise AssertionError(f"{label}: the model has n = {cost['n']}, not {n}")
        simulation = run["simulation_seconds"]
        rows[n] = {
            "label": label,
            **run,
            "wall_per_step_us": 1e6 * simulation / run["steps"],
            "wall_per_evaluation_us": 1e6 * simulation / run["derivative_evaluations"],
            "reduced_models_us": 1e6 * cost["reduced_models_seconds"],
            "full_plant_us": 1e6 * cost["full_plant_seconds"],
            "model_cost": cost,
        }
    smallest = rows[min(rows)]
    for row in rows.values():
        row["ratio_to_smallest_n"] = {
            key: row[key] / smallest[key] for key in COST_MEASURES
        }
    sizes = sorted(rows)
    return {
        "horizon": horizon,
        "detail": list(DETAIL),
        "rows": rows,
        "power_fit_exponent": {
            key: PowerFitExponent(sizes, [rows[n][key] for n in sizes])
            for key in COST_MEASURES
        },
    }


def YardstickSection(
    base: Scenario, ruler: dict | None, *, say=lambda message: None
) -> dict:
    """The yardstick `ruler` (from `yardstick.Measure`) against the exact run of
    the same closed loop: case 1 (robust, event-driven, with the studies'
    DETAIL) over the yardstick's horizon; relative metric deviations per metric
    (the largest over the coordinates)."""
    case1 = CaseScenario(base, "case1", "robust")
    horizon = 30.0 if ruler is None else ruler["horizon"]
    say(f"  exact run: case 1, robust, {horizon:g} s")
    exact = _Drake(dataclasses.replace(case1, duration=horizon), detail=DETAIL)
    section = {"exact_run": exact}
    if ruler is not None:
        section["metric_deviation"] = {
            key: max(
                abs(value - expected) / abs(expected)
                for value, expected in zip(
                    ruler["metrics"][key], exact["metrics"][key], strict=True
                )
            )
            for key in METRICS
        }
    return section


#: Where the time goes: each category's module files (systems/ and
#: systems/event_driven/ stems) and, for functions without a Python file (C++
#: methods of pydrake, NumPy), patterns of their names. A function belongs to
#: the first category that matches; grouping by file keeps the categories
#: right when functions are renamed or added.
PROFILE_CATEGORIES = {
    "witness functions": {
        "files": ("observer_modes", "arrival_modes"),
        "names": (),
    },
    "solves (loop, controllers, observer)": {
        "files": (
            "robust_loop",
            "sampled_robust_controller",
            "robust_controller",
            "disturbance_observer",
            "fixed_time_laws",
            "lumped_disturbance",
            "tracking_controllers",
        ),
        "names": (),
    },
    "model evaluations": {
        "files": (
            "reduced_dynamics",
            "rpy_reduced_dynamics",
            "free_floating_dynamics",
            "reduced_model",
            "reduced_model_factory",
            "plant_acceleration_model",
            "nominal_terms",
            "free_flying_plant",
            "reduced_plant_interface",
        ),
        "names": ("CalcMassMatrix", "CalcBiasTerm", "CalcInverseDynamics"),
    },
    "small linear algebra (numpy.linalg)": {
        "folders": ("numpy/linalg",),
        "files": (),
        "names": ("numpy.linalg", "_umath_linalg"),
    },
    "other NumPy (array helpers, ufunc methods)": {
        "folders": ("numpy/",),
        "files": (),
        "names": ("numpy",),
    },
    "integrator and framework (AdvanceTo, Eval, ports)": {
        "folders": ("pydrake",),
        "files": ("ports", "integration"),
        "names": ("pydrake",),
    },
}
REST = "the rest"


def ProfileCategory(function: tuple[str, int, str]) -> str:
    """The PROFILE_CATEGORIES name (or REST) of a pstats key (file, line,
    name)."""
    filename, _, name = function
    path = Path(filename)
    in_project = "systems" in path.parts
    for category, rule in PROFILE_CATEGORIES.items():
        if in_project and path.stem in rule["files"]:
            return category
        if any(
            folder in filename.replace("\\", "/") for folder in rule.get("folders", ())
        ):
            return category
        if filename == "~" and any(pattern in name for pattern in rule["names"]):
            return category
    return REST


def _FunctionLabel(function: tuple[str, int, str]) -> str:
    filename, line, name = function
    if filename == "~":
        return name
    return f"{Path(filename).parent.name}/{Path(filename).name}:{line}({name})"


def WhereTheTimeGoes(stats: pstats.Stats, *, top: int = 3) -> dict:
    """Own time (tottime) per PROFILE_CATEGORIES category, summed over every
    profiled function (so the categories add up to the total), with each
    category's `top` functions."""
    seconds = dict.fromkeys([*PROFILE_CATEGORIES, REST], 0.0)
    functions = {category: [] for category in seconds}
    for function, (_, calls, own, _, _) in stats.stats.items():
        category = ProfileCategory(function)
        seconds[category] += own
        functions[category].append((own, calls, _FunctionLabel(function)))
    total = sum(seconds.values())
    return {
        "total_own_seconds": total,
        "categories": {
            category: {
                "seconds": seconds[category],
                "fraction": seconds[category] / total if total else 0.0,
                "top_functions": [
                    {"function": label, "own_seconds": own, "calls": calls}
                    for own, calls, label in sorted(functions[category], reverse=True)[
                        :top
                    ]
                ],
            }
            for category in seconds
        },
    }


def ProfileRun(scenario: Scenario) -> dict:
    """One run of `scenario` (with the studies' DETAIL), its simulation under
    cProfile (the diagram is built outside it): the run's record (its times
    include the profiler's overhead) and WhereTheTimeGoes."""
    profile = cProfile.Profile()
    run = _Drake(scenario, detail=DETAIL, profile=profile)
    return {"run": run, **WhereTheTimeGoes(pstats.Stats(profile))}


def ProfileScenarios(base: Scenario, horizon: float) -> dict[str, Scenario]:
    """The profiled runs: case 1 exact (robust, event-driven) and case 1 with
    the sampled-data controller at 1 kHz, `horizon` s each."""
    return {
        "case1 exact": dataclasses.replace(
            CaseScenario(base, "case1", "robust"), duration=horizon
        ),
        "case1 sampled 1 kHz": dataclasses.replace(
            SampledScenario(base), duration=horizon
        ),
    }


def SampledScenario(base: Scenario) -> Scenario:
    """Case 1 with the sampled-data robust controller at 1 kHz (the named
    scenario sampled_1kHz on `base`)."""
    return CaseScenario(
        LoadNamedScenario("sampled_1kHz", base=base), "case1", "sampled_robust"
    )


@contextlib.contextmanager
def WithoutTheSampledArithmetic():
    """Within: the sampled-data controller's update keeps its discrete state
    (the initial torque is held, the estimate does not move) and the
    lumped-disturbance monitor outputs zeros. The diagram, its ports, events,
    loggers, plant and Python callbacks stay; only the project's per-sample
    arithmetic (the observer step, the law, the nominal model, the monitor's
    solve) is gone. A measuring device of the section "floor", never used to
    compute a result; the methods are restored on exit."""
    from pydrake.systems.framework import EventStatus

    from systems.lumped_disturbance import LumpedDisturbanceMonitor
    from systems.sampled_robust_controller import SampledRobustFixedTimeController

    sample = SampledRobustFixedTimeController._Sample
    delta = LumpedDisturbanceMonitor._CalcDelta

    def KeepTheState(self, context, discrete_state):
        return EventStatus.Succeeded()

    def Zeros(self, context, output):
        output.SetFromVector(np.zeros(output.size()))

    SampledRobustFixedTimeController._Sample = KeepTheState
    LumpedDisturbanceMonitor._CalcDelta = Zeros
    try:
        yield
    finally:
        SampledRobustFixedTimeController._Sample = sample
        LumpedDisturbanceMonitor._CalcDelta = delta


class ArithmeticReplay:
    """The results of the event-driven loop's arithmetic, recorded in the order
    one run computes them and handed back in that order in a second run of the
    same scenario (`ReplayingTheExactArithmetic`). The second run makes the same
    calls in the same order, so it needs no key: `replayed` counts what it took,
    and `Complete()` says whether it took exactly what was recorded (with its
    same metrics, the check that it followed the same trajectory)."""

    def __init__(self):
        self.results = []
        self.replaying = False
        self.replayed = 0

    def Get(self, kind: str, compute):
        """compute() (recording), or the next recorded result, which must be of
        the same `kind` (replaying; a RuntimeError names the mismatch)."""
        if not self.replaying:
            value = compute()
            self.results.append((kind, value))
            return value
        if self.replayed >= len(self.results):
            raise RuntimeError(
                f"the replay asked for result {self.replayed} ({kind}), but the "
                f"recording holds {len(self.results)}: the runs differ"
            )
        recorded_kind, value = self.results[self.replayed]
        if recorded_kind != kind:
            raise RuntimeError(
                f"the replay asked for result {self.replayed} as {kind}, but it "
                f"was recorded as {recorded_kind}: the runs differ"
            )
        self.replayed += 1
        return value

    def Complete(self) -> bool:
        return self.replaying and self.replayed == len(self.results)


@contextlib.contextmanager
def ReplayingTheExactArithmetic(replay: ArithmeticReplay):
    """Within: the event-driven robust loop's solution (the law, the sliding
    solve and the torque), its free observer rates, the plant acceleration
    model's affine map and the lumped-disturbance monitor's value come from
    `replay`: computed and recorded in a first run, handed back in the same
    order in a second run of the same scenario in a fresh diagram. The second
    run follows the same trajectory bit for bit, and costs what the diagram
    costs without that arithmetic: Drake's steps, the plant, the loggers, the
    calls into the Python systems and their input evaluations, the witness
    functions' and the rate's few vector operations. A measuring device of the
    section "floor", never used to compute a result; the methods are restored
    on exit."""
    from systems.event_driven import observer_modes
    from systems.event_driven.robust_loop import EventDrivenRobustLoop
    from systems.lumped_disturbance import LumpedDisturbanceMonitor
    from systems.nominal_terms import EvalFiniteInput
    from systems.plant_acceleration_model import PlantAccelerationModel

    solve = EventDrivenRobustLoop._Solve
    rates = observer_modes.CalcFreeObserverRates
    affine = PlantAccelerationModel._AffineUnchecked
    delta = LumpedDisturbanceMonitor._CalcDelta

    def Solve(self, *arguments):
        return replay.Get("solve", lambda: solve(self, *arguments))

    def Rates(*arguments):
        return replay.Get("rates", lambda: rates(*arguments))

    def Affine(self, *arguments):
        return replay.Get("affine", lambda: affine(self, *arguments))

    def Delta(self, context, output):
        # The inputs are read as the monitor reads them.
        n = EvalFiniteInput(self, self._q, context).size
        EvalFiniteInput(self, self._v, context)
        self._tau.Eval(context), self._vdot.Eval(context)

        def Compute():
            buffer = _Buffer(n)
            delta(self, context, buffer)
            return buffer.value

        output.SetFromVector(replay.Get("delta", Compute))

    EventDrivenRobustLoop._Solve = Solve
    observer_modes.CalcFreeObserverRates = Rates
    PlantAccelerationModel._AffineUnchecked = Affine
    LumpedDisturbanceMonitor._CalcDelta = Delta
    try:
        yield replay
    finally:
        EventDrivenRobustLoop._Solve = solve
        observer_modes.CalcFreeObserverRates = rates
        PlantAccelerationModel._AffineUnchecked = affine
        LumpedDisturbanceMonitor._CalcDelta = delta


class _Buffer:
    """An output stand-in that keeps what SetFromVector writes."""

    def __init__(self, size: int):
        self.value = np.empty(size)

    def SetFromVector(self, value) -> None:
        self.value[:] = value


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


def ReplayedRun(scenario: Scenario, *, detail=None) -> dict:
    """`scenario` as run, then recorded and replayed in fresh diagrams
    (`ReplayingTheExactArithmetic`): the replayed run's cost is the diagram's
    framework work and callbacks alone, below which no change to the loop's
    arithmetic can bring the run."""
    full = _Drake(scenario, detail=detail)
    replay = ArithmeticReplay()
    with ReplayingTheExactArithmetic(replay):
        _Drake(scenario, detail=detail)  # records
        replay.replaying = True
        floor = _Drake(scenario, detail=detail)
    return {
        "as_run": full,
        "framework_floor": floor,
        "floor_share": floor["simulation_seconds"] / full["simulation_seconds"],
        "replayed_results": replay.replayed,
        "replay_complete": replay.Complete(),
        "same_metrics": floor["metrics"] == full["metrics"],
        "same_steps": floor["steps"] == full["steps"],
    }


def ExactFloor(base: Scenario, horizon: float) -> dict:
    """`ReplayedRun` of case 1 robust as a sweep runs it (event-driven, no
    detail phase) and of Section 4's six runs as the studies run them (with
    DETAIL), `horizon` s each, with Section 4's totals."""
    case1 = dataclasses.replace(CaseScenario(base, "case1", "robust"),
                                duration=horizon)  # fmt: skip
    section4 = {
        name: ReplayedRun(scenario, detail=DETAIL)
        for name, scenario in Section4Scenarios(base, horizon).items()
    }
    totals = {
        kind: sum(run[kind]["simulation_seconds"] for run in section4.values())
        for kind in ("as_run", "framework_floor")
    }
    return {
        "horizon": horizon,
        "case1_robust_no_detail": ReplayedRun(case1),
        "section4_runs": section4,
        "section4_simulation_seconds": totals["as_run"],
        "section4_floor_simulation_seconds": totals["framework_floor"],
        "section4_floor_share": totals["framework_floor"] / totals["as_run"],
    }


def SampledFloor(base: Scenario, horizon: float) -> dict:
    """Case 1 sampled at 1 kHz for `horizon` s as the studies run it, then the
    same diagram WithoutTheSampledArithmetic: the second is the cost of the
    diagram's per-sample framework work alone (Drake's steps, the plant, the
    loggers, the calls into the Python systems), below which no change to the
    project's arithmetic can bring the run."""
    scenario = dataclasses.replace(SampledScenario(base), duration=horizon)
    full = _Drake(scenario, detail=DETAIL)
    with WithoutTheSampledArithmetic():
        floor = _Drake(scenario, detail=DETAIL)
    return {
        "sampled_1kHz": full,
        "framework_floor": floor,
        "floor_share": floor["simulation_seconds"] / full["simulation_seconds"],
    }


def FloorSection(base: Scenario, horizon: float, *, say=print) -> dict:
    """The section "floor": `SampledFloor` and `ExactFloor`, `horizon` s runs."""
    say(f"floor: case 1 sampled at 1 kHz, {horizon:g} s, with and without the "
        "per-sample arithmetic")  # fmt: skip
    sampled = SampledFloor(base, horizon)
    say(f"floor: case 1 exact and Section 4, {horizon:g} s each, as run and "
        "with the loop's arithmetic replayed")  # fmt: skip
    return {"horizon": horizon, "sampled": sampled, "exact": ExactFloor(base, horizon)}


def InYardsticks(summary, unit: float | None):
    """Adds, next to every wall time in `summary` (keys "wall_seconds",
    "*simulation*seconds" and "*wall*seconds"), the
    same time in yardsticks (key with "yardsticks" for "seconds"; None without a
    yardstick). The yardstick's own record is left alone."""
    if isinstance(summary, dict):
        for key in list(summary):
            value = summary[key]
            if key == "yardstick":
                continue
            if (
                isinstance(key, str)
                and key.endswith("seconds")
                and ("wall" in key or "simulation" in key)
            ):
                if isinstance(value, int | float):
                    summary[key.removesuffix("seconds") + "yardsticks"] = (
                        None if unit is None else value / unit
                    )
            else:
                InYardsticks(value, unit)
    elif isinstance(summary, list):
        for item in summary:
            InYardsticks(item, unit)
    return summary


def run(
    *,
    scenario: Scenario | None = None,
    out: Path,
    short_horizon: float = 0.5,
    full_horizon: float = 30.0,
    raw_accuracies=(1e-3, 3e-4, 1e-4),
    solve_ivp_rtols=(1e-3, 1e-6),
    wall_limit: float = 60.0,
    model_calls: int = 2000,
    only: str | None = None,
    progress: bool = True,
    yardstick_steps: int | None = None,
    yardstick_kind: str = "auto",
    profile_horizon: float | None = None,
) -> dict:
    """Runs the benchmark's SECTIONS (or only the section `only`), prints the
    table and writes benchmark.json into `out`; `full_horizon` is the horizon
    of the Section 4 runs and of the cost-against-n runs, `profile_horizon`
    (default: `full_horizon`) that of the profiled runs. The yardstick is
    measured first, whatever the sections: `yardstick_steps` (default
    yardstick.STEPS) RK4 steps, `yardstick_kind` "auto" (compiled if a C
    compiler is available, else pure Python), "c" or "python"."""

    def say(message):
        if progress:
            print(message, file=sys.stderr, flush=True)

    if only is not None and only not in SECTIONS:
        raise ValueError(f"only={only!r} is not one of {SECTIONS}")

    def wanted(section):
        return only is None or only == section

    base = Scenario() if scenario is None else scenario
    default_config = base.simulator_config
    scheme, accuracy = default_config.integration_scheme, default_config.accuracy
    case1 = CaseScenario(base, "case1", "robust")
    summary = {"default": {"scheme": scheme, "accuracy": accuracy}}

    say("yardstick: a fixed workload, the raw closed loop of case 1 (min of 3)")
    try:
        ruler = yardstick.Measure(steps=yardstick_steps, kind=yardstick_kind)
    except (OSError, RuntimeError, subprocess.CalledProcessError) as error:
        say(f"  no yardstick ({error}); times are reported in seconds only")
        ruler = None
    summary["yardstick"] = ruler
    if wanted("yardstick"):
        summary["yardstick_check"] = YardstickSection(base, ruler, say=say)

    if wanted("section4"):
        say("default configuration on the paper's Section 4 (six runs)")
        section4 = {
            name: _Drake(scenario, detail=DETAIL)
            for name, scenario in Section4Scenarios(base, full_horizon).items()
        }
        long = _Drake(
            dataclasses.replace(case1, duration=4 * full_horizon), detail=DETAIL
        )
        # As a sweep or a Monte Carlo study runs it: no figures, so no detail
        # phase (its steps of at most 1 ms are there for the transient's plots).
        say("case 1 robust without the figures' detail phase (as sweeps run it)")
        sweep = _Drake(dataclasses.replace(case1, duration=full_horizon))
        sweep["metric_deviation_from_detailed"] = MetricError(
            sweep["metrics"], section4["case1_robust"]["metrics"]
        )
        say("case 1, sampled-data robust controller at 1 kHz")
        sampled = _Drake(
            dataclasses.replace(SampledScenario(base), duration=full_horizon),
            detail=DETAIL,
        )
        summary.update({
            "section4_wall_seconds": sum(r["wall_seconds"] for r in section4.values()),
            "section4_runs": section4,
            "case1_robust_30s_wall_seconds": section4["case1_robust"]["wall_seconds"],
            "case1_robust_120s_wall_seconds": long["wall_seconds"],
            "horizon_cost_ratio_120_over_30": long["wall_seconds"]
            / section4["case1_robust"]["wall_seconds"],
            "case1_sampled_1kHz": sampled,
            "case1_robust_no_detail": sweep,
        })  # fmt: skip

    if wanted("short_horizon"):
        say(f"short horizon: {short_horizon:g} s, case 1, robust controller")
        short = dataclasses.replace(case1, duration=short_horizon)
        reference = _Drake(
            dataclasses.replace(short, simulator_config=_Config(scheme, 1e-9))
        )
        rows = {"default (event-driven)": _Drake(short)}
        for raw_accuracy in raw_accuracies:
            say(f"  naive: raw right-hand side, {scheme} at {raw_accuracy:g}")
            rows[f"naive raw, {scheme} {raw_accuracy:g}"] = _Drake(
                dataclasses.replace(
                    short,
                    controller=RobustContinuous(),
                    simulator_config=_Config(scheme, raw_accuracy),
                )
            )
        for rtol in solve_ivp_rtols:
            say(f"  hand-written solve_ivp RK45, rtol {rtol:g}")
            rows[f"hand-written solve_ivp RK45 {rtol:g}"] = HandWrittenSolveIvp(
                short, horizon=short_horizon, rtol=rtol, wall_limit=wall_limit
            )
        for row in rows.values():
            row["metric_error"] = MetricError(row["metrics"], reference["metrics"])
        default_row = rows["default (event-driven)"]
        for row in rows.values():
            row["cost_ratio_per_simulated_second"] = _PerSecond(row) / _PerSecond(
                default_row
            )
        summary.update({
            "short_horizon": short_horizon,
            "reference_short": reference,
            "short_horizon_rows": rows,
        })  # fmt: skip

    if wanted("cost_against_n"):
        say(f"cost against n: one {full_horizon:g} s robust run per n")
        summary["cost_against_n"] = CostAgainstN(
            base, horizon=full_horizon, calls=model_calls, say=say
        )
    if wanted("profile"):
        horizon = full_horizon if profile_horizon is None else profile_horizon
        summary["profile"] = {}
        for name, scenario in ProfileScenarios(base, horizon).items():
            say(f"profile: {name}, {horizon:g} s under cProfile")
            summary["profile"][name] = ProfileRun(scenario)
    if wanted("floor"):
        summary["floor"] = FloorSection(base, full_horizon, say=say)
    if ruler is not None:
        # Measured again after the sections: how much the machine's load moved
        # during the run (the unit stays the first measurement).
        again = yardstick.Measure(steps=ruler["steps"], kind=ruler["kind"])
        ruler["after_sections_wall_seconds"] = again["wall_seconds"]
        ruler["drift_after_sections"] = again["wall_seconds"] / ruler["wall_seconds"]
    InYardsticks(summary, None if ruler is None else ruler["wall_seconds"])
    out.mkdir(parents=True, exist_ok=True)
    WriteAtomically(
        out / "benchmark.json", json.dumps(Jsonable(summary), indent=2).encode()
    )
    Print(summary)
    return summary


def _Format(value, spec):
    return "n/a" if value is None else format(value, spec)


def _Yardsticks(value) -> str:
    return _Format(value, ".2f") + " yd"


def PrintYardstick(ruler: dict | None, check: dict | None) -> None:
    if ruler is None:
        print("yardstick: none (see the message above); times in seconds only")
        return
    print(
        f"yardstick (1 yd): {ruler['label']}, the raw closed loop of case 1: "
        f"{ruler['wall_seconds']:.3f} s wall (min of {ruler['repeats']}: "
        + ", ".join(f"{w:.3f}" for w in ruler["all_wall_seconds"])
        + ")"
    )
    if "after_sections_wall_seconds" in ruler:
        print(
            f"  measured again after the sections: "
            f"{ruler['after_sections_wall_seconds']:.3f} s "
            f"({ruler['drift_after_sections']:.2f} x: the machine's load during the "
            "run moved the unit by that much)"
        )
    if check is None:
        return
    exact = check["exact_run"]
    print(
        f"  its metrics against the exact run (case 1, event-driven, "
        f"{exact['horizon']:g} s, {exact['wall_seconds']:.2f} s = "
        f"{_Yardsticks(exact['wall_yardsticks'])}), relative deviation, largest "
        "over the coordinates:"
    )
    for key in METRICS:
        values = ", ".join(f"{x:.4f}" for x in ruler["metrics"][key])
        expected = ", ".join(f"{x:.4f}" for x in exact["metrics"][key])
        print(
            f"  {key:7s} yardstick [{values}]  exact [{expected}]  "
            f"{100 * check['metric_deviation'][key]:.2f}%"
        )


def Print(summary: dict) -> None:
    default = summary["default"]
    print(f"default: event-driven, {default['scheme']} at {default['accuracy']:g}")
    PrintYardstick(summary.get("yardstick"), summary.get("yardstick_check"))
    if "section4_runs" in summary:
        print("Section 4, six 30 s runs (default; yd = yardsticks):")
        for name, row in summary["section4_runs"].items():
            print(
                f"  {name:22s} {row['wall_seconds']:6.2f} s wall "
                f"{_Yardsticks(row['wall_yardsticks']):>9s}, "
                f"{row['steps']:6d} steps, {row['derivative_evaluations']:7d} "
                "derivative evaluations, max |q_e| after settling "
                f"{_Format(row['max_abs_q_error_after_settling'], '.1e')}"
            )
        print(
            f"  total {summary['section4_wall_seconds']:.2f} s wall, "
            f"{_Yardsticks(summary['section4_wall_yardsticks'])}"
        )
        case1 = summary["section4_runs"]["case1_robust"]
        print(
            f"case 1 robust: 30 s in {summary['case1_robust_30s_wall_seconds']:.2f} s "
            f"({_Yardsticks(summary['case1_robust_30s_wall_yardsticks'])}; "
            f"simulation {case1['simulation_seconds']:.2f} s, "
            f"{_Yardsticks(case1['simulation_yardsticks'])}), "
            f"120 s in {summary['case1_robust_120s_wall_seconds']:.2f} s wall "
            f"({_Yardsticks(summary['case1_robust_120s_wall_yardsticks'])}) "
            f"(ratio {summary['horizon_cost_ratio_120_over_30']:.2f}, 4.00 = linear)"
        )
        sweep = summary["case1_robust_no_detail"]
        print(
            f"case 1 robust without the detail phase (sweeps): 30 s in "
            f"{sweep['wall_seconds']:.2f} s "
            f"({_Yardsticks(sweep['wall_yardsticks'])}; simulation "
            f"{sweep['simulation_seconds']:.2f} s, "
            f"{_Yardsticks(sweep['simulation_yardsticks'])}), {sweep['steps']} steps, "
            "metrics within "
            f"{_Format(sweep['metric_deviation_from_detailed'], '.1e')} of the "
            "detailed run's"
        )
        sampled = summary["case1_sampled_1kHz"]
        print(
            f"case 1 sampled-data at 1 kHz: {sampled['horizon']:g} s in "
            f"{sampled['wall_seconds']:.2f} s "
            f"({_Yardsticks(sampled['wall_yardsticks'])}; simulation "
            f"{sampled['simulation_seconds']:.2f} s, "
            f"{_Yardsticks(sampled['simulation_yardsticks'])}), "
            f"{sampled['steps']} steps, {sampled['derivative_evaluations']} "
            "derivative evaluations"
        )
    if "short_horizon_rows" in summary:
        print(
            f"short horizon {summary['short_horizon']:g} s "
            "(reference: event-driven RK3 at 1e-9):"
        )
        print(
            f"  {'configuration':38s} {'wall s':>8s} {'reached s':>9s} {'steps':>8s} "
            f"{'evals':>9s} {'wall/sim s':>10s} {'yd/sim s':>9s} {'ratio':>8s} "
            f"{'metric error':>12s}"
        )
        for name, row in summary["short_horizon_rows"].items():
            print(
                f"  {name:38s} {row['wall_seconds']:8.2f} "
                f"{row.get('reached', row['horizon']):9.3f} "
                f"{_Format(row['steps'], '8d')} "
                f"{_Format(row['derivative_evaluations'], '9d')} "
                f"{_PerSecond(row):10.2f} "
                f"{_PerSecondYardsticks(row):>9s} "
                f"{row['cost_ratio_per_simulated_second']:8.1f} "
                f"{_Format(row['metric_error'], '12.2e')}"
            )
    if "cost_against_n" in summary:
        PrintCostAgainstN(summary["cost_against_n"])
    if "profile" in summary:
        PrintProfile(summary["profile"])
    if "floor" in summary:
        PrintFloor(summary["floor"])


def PrintFloor(floor: dict) -> None:
    sampled = floor["sampled"]
    full, bare = sampled["sampled_1kHz"], sampled["framework_floor"]
    print(
        f"floor: case 1 sampled at 1 kHz, {floor['horizon']:g} s: simulation "
        f"{full['simulation_seconds']:.2f} s "
        f"({_Yardsticks(full['simulation_yardsticks'])}) as run; "
        f"{bare['simulation_seconds']:.2f} s "
        f"({_Yardsticks(bare['simulation_yardsticks'])}) with the per-sample "
        f"arithmetic removed ({sampled['floor_share']:.0%} of the run: Drake's "
        "steps, the plant, the loggers and the Python callbacks)"
    )
    exact = floor["exact"]
    case1 = exact["case1_robust_no_detail"]
    print(
        f"floor: case 1 exact (no detail phase), {floor['horizon']:g} s: "
        f"simulation {case1['as_run']['simulation_seconds']:.2f} s "
        f"({_Yardsticks(case1['as_run']['simulation_yardsticks'])}) as run; "
        f"{case1['framework_floor']['simulation_seconds']:.2f} s "
        f"({_Yardsticks(case1['framework_floor']['simulation_yardsticks'])}) "
        f"with the loop's arithmetic replayed ({case1['floor_share']:.0%}; "
        f"{case1['replayed_results']:,} results replayed, all of them: "
        f"{case1['replay_complete']}, same metrics: {case1['same_metrics']})"
    )
    print(
        f"floor: Section 4, six runs: simulation "
        f"{exact['section4_simulation_seconds']:.2f} s "
        f"({_Yardsticks(exact['section4_simulation_yardsticks'])}) as run; "
        f"{exact['section4_floor_simulation_seconds']:.2f} s "
        f"({_Yardsticks(exact['section4_floor_simulation_yardsticks'])}) "
        f"replayed ({exact['section4_floor_share']:.0%})"
    )


def _PerSecondYardsticks(row: dict) -> str:
    if row.get("wall_yardsticks") is None:
        return "n/a"
    return format(row["wall_yardsticks"] / row.get("reached", row["horizon"]), ".3f")


def PrintProfile(profile: dict) -> None:
    for name, record in profile.items():
        run = record["run"]
        print(
            f"where the time goes: {name}, {run['horizon']:g} s ({run['steps']} "
            f"steps, {run['derivative_evaluations']} evaluations), "
            f"simulation {run['simulation_seconds']:.2f} s under cProfile "
            f"({_Yardsticks(run['simulation_yardsticks'])}); own time per category:"
        )
        print(f"  {'category':52s} {'s':>7s} {'%':>6s}  largest own times")
        for category, row in record["categories"].items():
            top = "; ".join(
                f"{f['function']} {f['own_seconds']:.2f} s"
                for f in row["top_functions"][:2]
            )
            print(
                f"  {category:52s} {row['seconds']:7.2f} "
                f"{100 * row['fraction']:6.1f}  {top}"
            )
        print(f"  {'total':52s} {record['total_own_seconds']:7.2f} {100.0:6.1f}")


def PrintCostAgainstN(cost: dict) -> None:
    print(
        f"cost against n: one {cost['horizon']:g} s robust run per n (simulation "
        "wall time; per evaluation = per derivative evaluation), and the model "
        "computations one evaluation needs (reduced: M*, C* v of the nominal + the "
        "actual reduced models; full plant: Drake's CalcMassMatrix + CalcBiasTerm)"
    )
    print(
        f"  {'n':>3s} {'scenario':24s} {'wall s':>7s} {'steps':>7s} {'evals':>8s} "
        f"{'us/step':>8s} {'us/eval':>8s} {'reduced us':>10s} {'full us':>8s} "
        f"{'eval/reduced':>12s} {'wall yd':>8s}"
    )
    for n, row in cost["rows"].items():
        print(
            f"  {n:3d} {row['label']:24s} {row['simulation_seconds']:7.2f} "
            f"{row['steps']:7d} {row['derivative_evaluations']:8d} "
            f"{row['wall_per_step_us']:8.1f} {row['wall_per_evaluation_us']:8.1f} "
            f"{row['reduced_models_us']:10.1f} {row['full_plant_us']:8.1f} "
            f"{row['wall_per_evaluation_us'] / row['reduced_models_us']:12.1f} "
            f"{_Format(row['simulation_yardsticks'], '8.2f')}"
        )
    print(f"  ratios to n = {min(cost['rows'])}:")
    print(
        f"  {'n':>3s} {'per step':>9s} {'per eval':>9s} {'reduced':>9s} "
        f"{'full plant':>10s}"
    )
    for n, row in cost["rows"].items():
        ratio = row["ratio_to_smallest_n"]
        print(
            f"  {n:3d} {ratio['wall_per_step_us']:9.2f} "
            f"{ratio['wall_per_evaluation_us']:9.2f} "
            f"{ratio['reduced_models_us']:9.2f} {ratio['full_plant_us']:10.2f}"
        )
    p = cost["power_fit_exponent"]
    print(
        f"  power fit ~ n^p: per step p = {p['wall_per_step_us']:.2f}, per "
        f"evaluation p = {p['wall_per_evaluation_us']:.2f}, reduced models p = "
        f"{p['reduced_models_us']:.2f}, full plant p = {p['full_plant_us']:.2f}"
    )


def main():
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT / "benchmark", metavar="DIR",
        help="output folder: benchmark.json",
    )  # fmt: skip
    AddScenarioArguments(parser)
    parser.add_argument(
        "--short-horizon", type=float, default=0.5, metavar="SECONDS",
        help="simulated seconds of the short-horizon comparison (case 1, robust)",
    )  # fmt: skip
    parser.add_argument(
        "--full-horizon", type=float, default=30.0, metavar="SECONDS",
        help="simulated seconds of the Section 4 runs and the cost-against-n runs",
    )  # fmt: skip
    parser.add_argument(
        "--wall-limit",
        type=float,
        default=60.0,
        help="seconds each hand-written run may take",
    )
    parser.add_argument(
        "--model-calls",
        type=int,
        default=2000,
        help="calls each model evaluation cost is averaged over (cost against n)",
    )
    parser.add_argument(
        "--only",
        choices=SECTIONS,
        default=None,
        help="run this section alone (default: all)",
    )
    parser.add_argument(
        "--yardstick",
        choices=("auto", "c", "python"),
        default="auto",
        help="the yardstick's kind: compiled C (auto: if a C compiler is "
        "available) or pure Python",
    )
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="do not report progress on stderr (default: progress)",
    )
    arguments = parser.parse_args()
    run(
        scenario=LoadStudyScenario(
            arguments.config,
            None,
            scenario=arguments.scenario,
            overrides=arguments.overrides,
        ),
        out=arguments.out,
        short_horizon=arguments.short_horizon,
        full_horizon=arguments.full_horizon,
        wall_limit=arguments.wall_limit,
        model_calls=arguments.model_calls,
        only=arguments.only,
        progress=not arguments.quiet,
        yardstick_kind=arguments.yardstick,
    )


if __name__ == "__main__":
    main()
