"""Numerical convergence of the Section 4 results of Yao (2022) and of a broader
set of scenarios: the metrics of both sets of runs recomputed with Drake's
error-controlled integration schemes at a sequence of accuracies.

- The paper set: every run of the comparison and fixed-time studies
  (case1_robust, case1_pd_like, case1_sliding_mode, case2..4_robust), with three
  schemes at accuracies 1e-3 to 1e-8.
- The broader set (BROAD_RUNS): scenarios the paper does not run, where an
  integration can fail differently: moving references for all three
  controllers, tiny and large initial errors, a disturbance near the observer's
  condition and one past it; with the default scheme at accuracies 1e-4 to 1e-8.

For each set and (scheme, accuracy) it reports the largest relative deviation of
any metric (IAE and ITAE of q_e and v_e per coordinate, settling times to 1e-3
and 1e-4 rad, final |q_e| with errors below 1e-8 rad counted as zero) from the
reference (the tightest accuracy, runge_kutta3 at 1e-9; final errors as a
vector, relative to its largest entry), with the cost (steps, derivative
evaluations, wall time). Converged means: every metric of every run of the set
within 0.1% of the reference; the cheapest setting converged on both sets is
named, and the scenario's own setting (the one the figures use) is checked.

Each simulation is a task of the run engine (studies.run_engine: its scenario
as YAML; the worker builds its own diagram), run on every core by default
(--workers N), costliest first, with one progress line (done/total, failures,
the time left for the whole study); its records do not depend on the worker
count. --sets, --schemes and --accuracies (--broad-accuracies,
--spatial-accuracies) run a part of the grid (each set's reference always runs).
It ends with a summary: each set's verdict, the cheapest converged setting,
whether the scenario's own setting is converged, and where the tables and the
figure are.

Writes convergence/metrics.json, convergence/runs/ (the engine's store: one
record per simulation, with its scenario and the content hashes of its models
and code, so an interrupted study resumes), convergence/summary.json,
convergence/tables/convergence.{csv,md} (paper set),
convergence/tables/convergence_broad.{csv,md} (broader set, per scenario) and
convergence/figures/convergence.{png,pdf} under the output folder.
"""

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.analysis import SimulatorConfig

from diagrams.scenario import (
    DesiredTrajectory,
    DumpScenario,
    ExternalDisturbance,
    LoadScenario,
    Scenario,
)
from studies.beyond import spatial
from studies.engine import run_store
from studies.engine.command_line import (
    DEFAULT_OUT,
    AddScenarioArguments,
    CommandLineErrors,
    StudyParser,
    Workers,
)
from studies.engine.common import Identify, Simulate
from studies.engine.progress import FormatSeconds
from studies.engine.run_engine import RunTasks, Task
from studies.engine.run_store import Jsonable, PrepareOutputFolder, UpdateMetrics
from studies.engine.scenarios import CaseScenario, LoadStudyScenario
from studies.engine.simulation import (
    DEFAULT_OPTIONS,
    MetricsRecord,
    RunOptions,
    RunStoppedError,
)
from studies.engine.tables import WriteTable
from studies.paper import comparison, fixed_time
from studies.paper.figures import SaveFigure

__all__ = [
    "SCHEMES",
    "ACCURACIES",
    "BROAD_ACCURACIES",
    "REFERENCE",
    "TOLERANCE",
    "ZERO_ERROR",
    "RUNS",
    "MOVING_REFERENCE",
    "BROAD_RUNS",
    "SPATIAL_ACCURACIES",
    "SPATIAL_REFERENCE",
    "SETS",
    "BroadScenario",
    "SetScenarios",
    "Deviation",
    "TASK_FUNCTION",
    "ExpectedCost",
    "SimulateRecord",
    "Simulation",
    "Simulations",
    "SimulationTasks",
    "run",
    "Summarize",
    "StudySetting",
    "WriteConvergenceTables",
    "WriteConvergenceFigure",
    "ParseArguments",
    "Report",
    "main",
]

SCHEMES = ("runge_kutta3", "bogacki_shampine3", "runge_kutta5")
ACCURACIES = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
BROAD_ACCURACIES = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
REFERENCE = ("runge_kutta3", 1e-9)
TOLERANCE = 1e-3
# Final errors below this are round-off of a zero error (rad).
ZERO_ERROR = 1e-8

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
        dict(desired=MOVING_REFERENCE, controller="pd_like"), None),
    "moving_reference_sliding_mode": (
        dict(desired=MOVING_REFERENCE, controller="sliding_mode"), None),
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


def _Vector(record: dict) -> dict[str, np.ndarray]:
    """The compared metrics of a record, as arrays (settling None -> inf)."""

    def settling(key):
        value = record[key]
        return np.array([math.inf if value is None else value])

    return {
        "iae_q": np.array(record["iae_q"]),
        "iae_v": np.array(record["iae_v"]),
        "itae_q": np.array(record["itae_q"]),
        "itae_v": np.array(record["itae_v"]),
        "settling_time_1e-3": settling("settling_time_1e-3"),
        "settling_time_1e-4": settling("settling_time_1e-4"),
        "final_abs_q_error": np.array(record["final_abs_q_error"]),
    }


def _RelativeDeviation(value: float, expected: float, floor: float) -> float:
    if math.isinf(value) or math.isinf(expected):
        return 0.0 if value == expected else math.inf
    return abs(value - expected) / max(abs(expected), floor)


def Deviation(record: dict, reference: dict) -> dict[str, float]:
    """Largest relative deviation per metric family from the reference; final
    errors below ZERO_ERROR count as zero, an unsettled run (settling time None)
    agrees only with an unsettled reference."""
    result = {}
    expected_metrics = _Vector(reference)
    for key, values in _Vector(record).items():
        expected_values = expected_metrics[key]
        if key == "final_abs_q_error":
            # An instantaneous value of an oscillating error is ill-conditioned
            # coordinate by coordinate (near its zero crossings); compare the
            # vector, relative to its largest entry.
            values, expected_values = (
                np.where(x < ZERO_ERROR, 0.0, x) for x in (values, expected_values)
            )
            scale = max(np.abs(expected_values).max(), ZERO_ERROR)
            result[key] = float(np.abs(values - expected_values).max() / scale)
            continue
        deviations = [
            0.0 if value == expected else _RelativeDeviation(value, expected, 0.0)
            for value, expected in zip(values, expected_values, strict=True)
        ]
        result[key] = max(deviations)
    return result


def _WithConfig(scenario: Scenario, scheme: str, accuracy: float) -> Scenario:
    config = scenario.simulator_config
    return dataclasses.replace(
        scenario,
        simulator_config=SimulatorConfig(
            integration_scheme=scheme,
            accuracy=accuracy,
            max_step_size=config.max_step_size,
            use_error_control=True,
            start_time=config.start_time,
        ),
    )


def _Key(scheme: str, accuracy: float) -> str:
    return f"{scheme}@{accuracy:g}"


#: The function each of the study's simulations runs in a worker of the run
#: engine.
TASK_FUNCTION = "studies.convergence:SimulateRecord"

#: The cost model that orders the simulations longest first: derivative
#: evaluations per step of each scheme and how the step count grows as the
#: accuracy tightens (planar RK3 runs take about 17 + 1.05 accuracy^(-1/4)
#: steps per simulated second: the maximum step at loose accuracies, the error
#: control at tight ones).
_SCHEME_COST = {
    "runge_kutta3": (3.0, 0.25),
    "bogacki_shampine3": (3.0, 0.25),
    "runge_kutta5": (6.0, 0.15),
}
#: A spatial run's evaluation costs several times a planar one's.
_SET_COST = {"paper": 1.0, "broad": 1.0, "spatial": 4.0}
#: Runs whose events make a simulated second costlier: the first 3 s at RK3
#: 1e-6 took 26 and 3.1 times the CPU time of moving_reference_pd_like.
_RUN_COST = {"past_observer_condition_robust": 20.0,
             "near_observer_condition_robust": 3.0}  # fmt: skip


def ExpectedCost(which: str, name: str, scenario: Scenario) -> float:
    """The relative wall time of simulating `scenario` as run `name` of set
    `which` (it only orders the runs and weighs the estimate of the time left)."""
    config = scenario.simulator_config
    stages, growth = _SCHEME_COST.get(config.integration_scheme, (4.0, 0.25))
    steps = 17.0 + 1.05 * config.accuracy**-growth
    factor = _SET_COST[which] * _RUN_COST.get(name, 1.0)
    return factor * scenario.duration * stages * steps


def SimulateRecord(
    *, name: str, scenario: str, run_key: str, max_wall: float | None = None
) -> dict:
    """The record of run `name` of the scenario in YAML `scenario` (what a
    worker of the run engine computes): its metrics, integrator statistics,
    wall time, scenario and identity (models' and code's content hashes).
    `run_key` is the identity's key the study computed: a model file or the
    code changed since then is an error, not a record of other inputs."""
    run_scenario = LoadScenario(data=scenario)
    if DumpScenario(run_scenario) != scenario:
        raise ValueError(f"{name}: the scenario does not load back as it was written")
    identity = Identify(name, run_scenario)
    if identity.key != run_key:
        raise ValueError(
            f"{name}: its inputs changed since the study started (run {identity.key}, "
            f"expected {run_key}): a model file or the simulation code was edited"
        )
    # The grid's runs are recorded, not reported one by one (a condition
    # violation is in each record and counted in the summary).
    options = RunOptions(progress=False, warn=False, max_wall=max_wall)
    result = Simulate(name, run_scenario, options=options)
    if not result.complete:
        raise RunStoppedError(f"{name}: {result.stopped}")
    return {**MetricsRecord(result, run_scenario), "run": identity.Describe()}


@dataclasses.dataclass(frozen=True)
class Simulation:
    """One simulation of the study: run `name` of set `which` at `setting`."""

    which: str
    name: str
    setting: str
    scenario: Scenario

    @property
    def run_name(self) -> str:
        """The name its record and metrics.json entry carry."""
        return f"{self.name}@{self.setting}"

    @property
    def key(self) -> str:
        """Its task's key (the file name of its record in the store)."""
        scheme, accuracy = self.setting.split("@")
        return f"{self.which}.{self.name}.{scheme}.{accuracy}"


def Simulations(
    scenario: Scenario,
    *,
    schemes=SCHEMES,
    accuracies=ACCURACIES,
    broad_accuracies=BROAD_ACCURACIES,
    spatial_accuracies=SPATIAL_ACCURACIES,
    reference=REFERENCE,
    spatial_reference=SPATIAL_REFERENCE,
    sets=SETS,
) -> list[Simulation]:
    """Every simulation of the grids of `sets`, each with its reference first,
    set by set, setting by setting."""
    for which in sets:
        if which not in SETS:
            raise ValueError(f"sets: {which!r} is not one of {SETS}")
    grids = {
        "paper": [(s, a) for s in schemes for a in accuracies],
        "broad": [(REFERENCE[0], a) for a in broad_accuracies],
        "spatial": [(SPATIAL_REFERENCE[0], a) for a in spatial_accuracies],
    }
    references = {"paper": reference, "broad": reference, "spatial": spatial_reference}
    simulations = []
    for which in dict.fromkeys(sets):
        runs = SetScenarios(scenario, which)
        for scheme, accuracy in dict.fromkeys([references[which]] + grids[which]):
            simulations += [
                Simulation(which, name, _Key(scheme, accuracy),
                           _WithConfig(base, scheme, accuracy))
                for name, base in runs.items()
            ]  # fmt: skip
    return simulations


def SimulationTasks(
    simulations: list[Simulation], *, max_wall: float | None = None
) -> list[Task]:
    """The run engine's task of each simulation: plain data (its scenario as
    YAML, its identity's key), from which a worker builds its own diagram."""
    tasks = []
    for simulation in simulations:
        identity = Identify(simulation.run_name, simulation.scenario)
        tasks.append(
            Task(
                key=simulation.key,
                function=TASK_FUNCTION,
                arguments={
                    "name": simulation.run_name,
                    "scenario": identity.scenario_yaml,
                    "run_key": identity.key,
                    "max_wall": max_wall,
                },
                cost=ExpectedCost(
                    simulation.which, simulation.name, simulation.scenario
                ),
            )
        )
    return tasks


def run(
    *,
    scenario: Scenario,
    out: Path,
    schemes=SCHEMES,
    accuracies=ACCURACIES,
    broad_accuracies=BROAD_ACCURACIES,
    spatial_accuracies=SPATIAL_ACCURACIES,
    reference=REFERENCE,
    spatial_reference=SPATIAL_REFERENCE,
    sets=SETS,
    options: RunOptions = DEFAULT_OPTIONS,
    workers: int | None = None,
) -> dict:
    """Runs the grids of `sets` (each with the reference) through the run engine
    on `workers` processes (None: every core; 1: serially in this process),
    writes metrics, tables and figure into out/convergence and returns the
    summary. Each simulation's record is kept in out/convergence/runs as soon
    as it ends, with its identity, so an interrupted study resumes where it
    stopped; the records do not depend on the worker count."""
    simulations = Simulations(
        scenario,
        schemes=schemes,
        accuracies=accuracies,
        broad_accuracies=broad_accuracies,
        spatial_accuracies=spatial_accuracies,
        reference=reference,
        spatial_reference=spatial_reference,
        sets=sets,
    )
    folder = PrepareOutputFolder(out / "convergence")
    tasks = SimulationTasks(simulations, max_wall=options.max_wall)
    done = RunTasks(
        tasks,
        store=folder / "runs",
        workers=workers,
        progress=options.progress,
        label="convergence",
    )
    failed = {key: r["error"] for key, r in done.items() if r["status"] != "ok"}
    ok = [s for s in simulations if s.key not in failed]
    UpdateMetrics(folder, {s.run_name: done[s.key]["result"] for s in ok})
    if failed:
        stopped = all(e.startswith(RunStoppedError.__name__) for e in failed.values())
        lines = [f"{key}: {error.splitlines()[0]}" for key, error in failed.items()]
        message = (
            f"{len(failed)} of {len(tasks)} simulations failed (the others are "
            f"kept in {folder / 'runs'}):\n  " + "\n  ".join(lines[:10])
        )
        raise (RunStoppedError if stopped else RuntimeError)(message)
    records: dict[str, dict[str, dict[str, dict]]] = {}
    for simulation in simulations:
        by_setting = records.setdefault(simulation.which, {})
        by_run = by_setting.setdefault(simulation.setting, {})
        by_run[simulation.name] = done[simulation.key]["result"]
    references = {"paper": reference, "broad": reference, "spatial": spatial_reference}
    summary = Jsonable(Summarize(records, references, scenario))
    run_store.WriteAtomically(
        folder / "summary.json", (json.dumps(summary, indent=2) + "\n").encode()
    )
    WriteConvergenceTables(folder, summary)
    WriteConvergenceFigure(folder, summary)
    return summary


def _Rows(by_setting: dict, reference: tuple) -> list[dict]:
    """One row per setting: the largest deviation of each metric over the runs,
    the runs' deviations, and the cost."""
    reference_records = by_setting[_Key(*reference)]
    rows = []
    for key, by_run in by_setting.items():
        scheme, accuracy = key.split("@")
        deviations = {
            name: Deviation(record, reference_records[name])
            for name, record in by_run.items()
        }
        worst = {
            metric: max(d[metric] for d in deviations.values())
            for metric in next(iter(deviations.values()))
        }
        rows.append(
            {
                "scheme": scheme,
                "accuracy": float(accuracy),
                "max_deviation": max(worst.values()),
                "deviation_by_metric": worst,
                "deviation_by_run": {
                    name: max(d.values()) for name, d in deviations.items()
                },
                "steps": sum(r["integrator"]["steps"] for r in by_run.values()),
                "derivative_evaluations": sum(
                    r["integrator"]["derivative_evaluations"] for r in by_run.values()
                ),
                "wall_seconds": sum(r["wall_seconds"] for r in by_run.values()),
                "runs_violating_the_observer_condition": sorted(
                    name
                    for name, r in by_run.items()
                    if r.get("observer_condition_violations")
                ),
                "is_reference": key == _Key(*reference),
            }
        )
    return rows


def Summarize(records: dict, references: dict, scenario: Scenario) -> dict:
    """`references`: the reference setting of each set, {set: (scheme,
    accuracy)}."""
    sets = {
        which: {
            "rows": _Rows(by, references[which]),
            "reference": {
                "scheme": references[which][0],
                "accuracy": references[which][1],
            },
        }
        for which, by in records.items()
    }
    # A setting is converged if it is within the tolerance on every set that ran
    # it, and it must have run on all of them to be chosen.
    by_setting: dict[tuple, list[dict]] = {}
    for content in sets.values():
        for row in content["rows"]:
            if not row["is_reference"]:
                by_setting.setdefault((row["scheme"], row["accuracy"]), []).append(row)
    everywhere = {k: rows for k, rows in by_setting.items() if len(rows) == len(sets)}
    converged = {
        k: rows
        for k, rows in everywhere.items()
        if all(r["max_deviation"] <= TOLERANCE for r in rows)
    }
    cheapest = min(
        converged,
        key=lambda k: sum(r["derivative_evaluations"] for r in converged[k]),
        default=None,
    )
    config = scenario.simulator_config
    default = next(
        (k for k in by_setting if k[0] == config.integration_scheme
         and math.isclose(k[1], config.accuracy)), None)  # fmt: skip

    def Setting(key):
        """A setting with its largest deviation over the sets that ran it."""
        if key is None:
            return None
        rows = by_setting[key]
        return {"scheme": key[0], "accuracy": key[1], "sets": len(rows),
                "max_deviation": max(r["max_deviation"] for r in rows)}  # fmt: skip

    # Each set judged at the setting its study runs (the spatial study tightens
    # the scenario's accuracy to spatial.SPATIAL_ACCURACY).
    for which, content in sets.items():
        study = StudySetting(which, scenario)
        rows = [r for r in content["rows"] if not r["is_reference"]]
        row = next((r for r in rows if r["scheme"] == study[0]
                    and math.isclose(r["accuracy"], study[1])), None)  # fmt: skip
        content["study_setting"] = {"scheme": study[0], "accuracy": study[1]}
        content["study_setting_converged"] = (
            None if row is None else row["max_deviation"] <= TOLERANCE
        )
        good = [r for r in rows if r["max_deviation"] <= TOLERANCE]
        best = min(good, key=lambda r: r["derivative_evaluations"], default=None)
        content["cheapest_converged"] = (
            None if best is None else {"scheme": best["scheme"],
                                       "accuracy": best["accuracy"],
                                       "max_deviation": best["max_deviation"]}
        )  # fmt: skip
    verdicts = [content["study_setting_converged"] for content in sets.values()]
    reference = references.get("paper", next(iter(references.values())))
    return {
        "tolerance": TOLERANCE,
        "reference": {"scheme": reference[0], "accuracy": reference[1]},
        "sets": sets,
        "cheapest_converged": Setting(cheapest),
        "scenario_default": Setting(default),
        # Every set converged at the setting its study runs.
        "scenario_default_converged": None if None in verdicts else all(verdicts),
    }


def StudySetting(which: str, scenario: Scenario) -> tuple[str, float]:
    """(scheme, accuracy) that the studies of set `which` run `scenario` at."""
    config = scenario.simulator_config
    accuracy = config.accuracy
    if which == "spatial":
        accuracy = min(accuracy, spatial.SPATIAL_ACCURACY)
    return config.integration_scheme, accuracy


def _Verdict(row: dict, tolerance: float) -> str:
    if row["is_reference"]:
        return "reference"
    return "yes" if row["max_deviation"] <= tolerance else "no"


def WriteConvergenceTables(folder: Path, summary: dict) -> None:
    tolerance = summary["tolerance"]
    for which, stem in (("paper", "convergence"), ("broad", "convergence_broad"),
                        ("spatial", "convergence_spatial")):  # fmt: skip
        if which not in summary["sets"]:
            continue
        rows = sorted(summary["sets"][which]["rows"],
                      key=lambda r: (r["scheme"], -r["accuracy"]))  # fmt: skip
        if which in ("paper", "spatial"):
            columns = list(rows[0]["deviation_by_metric"])
            values = [[r["deviation_by_metric"][c] for c in columns] for r in rows]
        else:
            columns = list(rows[0]["deviation_by_run"])
            values = [[r["deviation_by_run"][c] for c in columns] for r in rows]
        header = ["scheme", "accuracy", "max deviation", *columns, "steps",
                  "derivative evaluations", "wall (s)", "converged"]  # fmt: skip
        table = [
            [r["scheme"], r["accuracy"], r["max_deviation"], *v, r["steps"],
             r["derivative_evaluations"], r["wall_seconds"], _Verdict(r, tolerance)]
            for r, v in zip(rows, values, strict=True)
        ]  # fmt: skip
        WriteTable(folder / "tables", stem, header, table)


def WriteConvergenceFigure(folder: Path, summary: dict) -> None:
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    for which, style in (("paper", "o-"), ("broad", "s--"), ("spatial", "^-.")):
        if which not in summary["sets"]:
            continue
        all_rows = summary["sets"][which]["rows"]
        for scheme in sorted({r["scheme"] for r in all_rows}):
            rows = sorted(
                (
                    r
                    for r in all_rows
                    if r["scheme"] == scheme and not r["is_reference"]
                ),
                key=lambda r: r["accuracy"],
            )
            if not rows:
                continue
            label = f"{scheme} ({which} set)"
            deviation = [max(r["max_deviation"], 1e-12) for r in rows]
            left.loglog([r["accuracy"] for r in rows], deviation, style, label=label)
            right.loglog([r["derivative_evaluations"] for r in rows], deviation,
                         style, label=label)  # fmt: skip
    for axis in (left, right):
        axis.axhline(summary["tolerance"], color="k", linestyle=":", label="0.1%")
        axis.set_ylabel("largest relative deviation of any metric")
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=7)
    left.set_xlabel("integrator accuracy")
    left.invert_xaxis()
    right.set_xlabel("derivative evaluations (all runs of the set)")
    references = "; ".join(
        f"{which}: {content['reference']['scheme']} at "
        f"{content['reference']['accuracy']:g}"
        for which, content in summary["sets"].items()
    )
    figure.suptitle(f"Convergence of the metrics\n(references: {references})")
    figure.tight_layout()
    SaveFigure(figure, folder / "figures", "convergence")


def _Positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number > 0")
    return value


def ParseArguments(argv=None) -> argparse.Namespace:
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help="output folder (default: output)"
    )
    AddScenarioArguments(parser)
    parser.add_argument(
        "--duration",
        type=_Positive,
        default=None,
        help="simulated seconds per run (default: the scenario's, 30 s; the "
        "past-condition run at most 3 s)",
    )
    parser.add_argument(
        "--workers",
        type=Workers,
        default=None,
        metavar="N",
        help="simulate on N processes (default: every core; 1: serially in this "
        "process); the records do not depend on it",
    )
    parser.add_argument(
        "--sets", nargs="+", choices=SETS, default=list(SETS),
        help="the sets of runs (default: all three)",
    )  # fmt: skip
    parser.add_argument(
        "--schemes", nargs="+", choices=SCHEMES, default=list(SCHEMES),
        help="the paper set's schemes (default: all three)",
    )  # fmt: skip
    for flag, default, which in (
        ("--accuracies", ACCURACIES, "paper"),
        ("--broad-accuracies", BROAD_ACCURACIES, "broader"),
        ("--spatial-accuracies", SPATIAL_ACCURACIES, "spatial"),
    ):
        parser.add_argument(
            flag, nargs="+", type=_Positive, default=list(default), metavar="A",
            help=f"the {which} set's accuracies (default: "
            f"{' '.join(f'{a:g}' for a in default)}; its reference always runs)",
        )  # fmt: skip
    parser.add_argument(
        "--max-wall",
        type=_Positive,
        default=None,
        metavar="SECONDS",
        help="stop a simulation that takes longer than this wall-clock time "
        "(default: no limit) "
        "(the study then fails, keeping the others)",
    )
    parser.add_argument(
        "--quiet", action="store_true", help="do not report progress on stderr"
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback of an error"
    )
    arguments = parser.parse_args(argv)
    return arguments


def Report(summary: dict, folder: Path) -> str:
    """The end of the study in a few lines: each set's verdict, the cheapest
    converged setting, the scenario's own setting, where the outputs are."""
    tolerance = summary["tolerance"]

    def Setting(entry):
        return f"{entry['scheme']} at {entry['accuracy']:g}"

    lines = []
    for which, content in summary["sets"].items():
        rows = [r for r in content["rows"] if not r["is_reference"]]
        good = sum(r["max_deviation"] <= tolerance for r in rows)
        cheapest = content["cheapest_converged"]
        best = "none" if cheapest is None else (
            f"{Setting(cheapest)} ({cheapest['max_deviation']:.1e})")  # fmt: skip
        verdict = {True: "yes", False: "no", None: "not run"}[
            content["study_setting_converged"]
        ]
        lines.append(
            f"{which} set: {good} of {len(rows)} settings converged (within "
            f"{tolerance:.1%} of {Setting(content['reference'])}); cheapest "
            f"{best}; its study's setting ({Setting(content['study_setting'])}) "
            f"converged: {verdict}"
        )
    cheapest = summary["cheapest_converged"]
    lines.append(
        "cheapest setting converged on every set: "
        + ("none" if cheapest is None else Setting(cheapest))
    )
    default = summary["scenario_default_converged"]
    lines.append(
        "the scenario's own setting converged on every set: "
        + {True: "yes", False: "no", None: "not known (not run on every set)"}[default]
    )
    tables = [folder / "tables" / f"{stem}.md" for stem, which in (
        ("convergence", "paper"), ("convergence_broad", "broad"),
        ("convergence_spatial", "spatial")) if which in summary["sets"]]  # fmt: skip
    lines.append("tables: " + ", ".join(str(t) for t in tables))
    lines.append(f"figure: {folder / 'figures' / 'convergence.png'} (and .pdf)")
    return "\n".join(lines)


def main(argv=None):
    arguments = ParseArguments(argv)
    with CommandLineErrors(
        debug=arguments.debug,
        interrupted="interrupted; the simulations that ended are kept",
        status=lambda error: 3 if isinstance(error, RunStoppedError) else 1,
    ):
        scenario = LoadStudyScenario(
            arguments.config,
            arguments.duration,
            scenario=arguments.scenario,
            overrides=arguments.overrides,
        )
        out = PrepareOutputFolder(arguments.out)
        start = time.perf_counter()
        summary = run(
            scenario=scenario,
            out=out,
            schemes=tuple(arguments.schemes),
            accuracies=tuple(arguments.accuracies),
            broad_accuracies=tuple(arguments.broad_accuracies),
            spatial_accuracies=tuple(arguments.spatial_accuracies),
            sets=tuple(arguments.sets),
            options=RunOptions(
                progress=not arguments.quiet, max_wall=arguments.max_wall
            ),
            workers=arguments.workers,
        )
        print(Report(summary, out / "convergence"))
        print(f"wall time: {FormatSeconds(time.perf_counter() - start)}")
        return summary


if __name__ == "__main__":
    main()
