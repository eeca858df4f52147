"""Numerical convergence of the paper's Section 4 results: every run of the
comparison and fixed-time studies (case1_robust, case1_pd_like,
case1_sliding_mode, case2..4_robust) recomputed with several Drake
error-controlled integration schemes at a sequence of accuracies.

For each (scheme, accuracy) it reports the largest relative deviation of any
metric (IAE and ITAE of q_e and v_e per coordinate, settling times to 1e-3 and
1e-4 rad, final |q_e| with errors below 1e-8 rad counted as zero) from the
reference (the tightest accuracy, runge_kutta3 at 1e-9; final errors as a
vector, relative to its largest entry), with the cost (steps, derivative
evaluations, wall time). Converged means: every metric of every run
within 0.1% of the reference; the cheapest converged setting is named, and the
scenario's own setting (the one the figures use) is checked.

Writes convergence/metrics.json, convergence/tables/convergence.{csv,md} and
convergence/figures/convergence.{png,pdf} under the output folder.
"""

import dataclasses
import json
import math
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.analysis import SimulatorConfig

from diagrams.scenario import Scenario
from studies import comparison, fixed_time, run_store
from studies.common import (
    DEFAULT_OPTIONS,
    CaseScenario,
    Identify,
    Jsonable,
    MetricsRecord,
    PrepareOutputFolder,
    RunFromCommandLine,
    RunOptions,
    RunStoppedError,
    Simulate,
    UpdateMetrics,
)
from studies.figures import SaveFigure
from studies.tables import WriteTable

SCHEMES = ("runge_kutta3", "bogacki_shampine3", "runge_kutta5")
ACCURACIES = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
REFERENCE = ("runge_kutta3", 1e-9)
TOLERANCE = 1e-3
# Final errors below this are round-off of a zero error (rad).
ZERO_ERROR = 1e-8

RUNS = {
    **{name: ("case1", controller) for name, controller in comparison.RUNS.items()},
    **{name: (case, "robust") for name, case in fixed_time.RUNS.items()},
}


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


def run(
    *,
    scenario: Scenario,
    out: Path,
    schemes=SCHEMES,
    accuracies=ACCURACIES,
    reference=REFERENCE,
    options: RunOptions = DEFAULT_OPTIONS,
) -> dict:
    """Runs the grid (plus the reference), writes metrics, table and figure into
    out/convergence as it goes, and returns the summary. Each simulation's record
    is kept in out/convergence/runs as soon as it ends, keyed by its inputs, so an
    interrupted study resumes where it stopped."""
    folder = PrepareOutputFolder(out / "convergence")
    settings = [reference] + [(s, a) for s in schemes for a in accuracies]
    records: dict[str, dict[str, dict]] = {}
    quiet = dataclasses.replace(options, progress=False)
    for scheme, accuracy in settings:
        key = _Key(scheme, accuracy)
        if key in records:
            continue
        records[key] = {}
        reused = 0
        for name, (case, controller) in RUNS.items():
            run_scenario = _WithConfig(
                CaseScenario(scenario, case, controller), scheme, accuracy
            )
            identity = Identify(f"{name}@{key}", run_scenario)
            record = run_store.FindRecord(folder, identity)
            if record is None:
                result = Simulate(f"{name} [{key}]", run_scenario, options=quiet)
                if not result.complete:
                    raise RunStoppedError(f"{name} [{key}]: {result.stopped}")
                record = {**MetricsRecord(result, run_scenario),
                          "run": identity.Describe()}  # fmt: skip
                run_store.SaveRecord(folder, identity, record)
            else:
                reused += 1
            records[key][name] = record
            UpdateMetrics(folder, {f"{name}@{key}": record})
        if options.progress:
            wall = sum(r["wall_seconds"] for r in records[key].values())
            note = f", {reused} reused" if reused else ""
            print(f"convergence: {key} done ({wall:.1f} s wall{note})",
                  file=sys.stderr)  # fmt: skip
    summary = Jsonable(Summarize(records, reference, scenario))
    run_store.WriteAtomically(
        folder / "summary.json", (json.dumps(summary, indent=2) + "\n").encode()
    )
    WriteConvergenceTable(folder, summary)
    WriteConvergenceFigure(folder, summary)
    return summary


def Summarize(records: dict, reference: tuple, scenario: Scenario) -> dict:
    reference_records = records[_Key(*reference)]
    rows = []
    for key, by_run in records.items():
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
                "steps": sum(r["integrator"]["steps"] for r in by_run.values()),
                "derivative_evaluations": sum(
                    r["integrator"]["derivative_evaluations"] for r in by_run.values()
                ),
                "wall_seconds": sum(r["wall_seconds"] for r in by_run.values()),
                "is_reference": key == _Key(*reference),
            }
        )
    candidates = [r for r in rows if not r["is_reference"]]
    converged = [r for r in candidates if r["max_deviation"] <= TOLERANCE]
    cheapest = min(converged, key=lambda r: r["derivative_evaluations"], default=None)
    config = scenario.simulator_config
    default = next(
        (
            r
            for r in rows
            if r["scheme"] == config.integration_scheme
            and math.isclose(r["accuracy"], config.accuracy)
        ),
        None,
    )
    return {
        "tolerance": TOLERANCE,
        "reference": {"scheme": reference[0], "accuracy": reference[1]},
        "rows": rows,
        "cheapest_converged": cheapest,
        "scenario_default": default,
        "scenario_default_converged": (
            None if default is None else default["max_deviation"] <= TOLERANCE
        ),
    }


def WriteConvergenceTable(folder: Path, summary: dict) -> None:
    metrics = list(summary["rows"][0]["deviation_by_metric"])
    header = ["scheme", "accuracy", "max deviation", *metrics, "steps",
              "derivative evaluations", "wall (s)", "converged"]  # fmt: skip
    rows = [
        [r["scheme"], r["accuracy"], r["max_deviation"],
         *(r["deviation_by_metric"][m] for m in metrics), r["steps"],
         r["derivative_evaluations"], r["wall_seconds"],
         "reference" if r["is_reference"]
         else ("yes" if r["max_deviation"] <= summary["tolerance"] else "no")]
        for r in sorted(summary["rows"], key=lambda r: (r["scheme"], -r["accuracy"]))
    ]  # fmt: skip
    WriteTable(folder / "tables", "convergence", header, rows)


def WriteConvergenceFigure(folder: Path, summary: dict) -> None:
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    for scheme in sorted({r["scheme"] for r in summary["rows"]}):
        rows = sorted(
            (
                r
                for r in summary["rows"]
                if r["scheme"] == scheme and not r["is_reference"]
            ),
            key=lambda r: r["accuracy"],
        )
        if not rows:
            continue
        accuracy = [r["accuracy"] for r in rows]
        deviation = [max(r["max_deviation"], 1e-12) for r in rows]
        left.loglog(accuracy, deviation, "o-", label=scheme)
        right.loglog([r["derivative_evaluations"] for r in rows], deviation, "o-",
                     label=scheme)  # fmt: skip
    for axis in (left, right):
        axis.axhline(summary["tolerance"], color="k", linestyle=":", label="0.1%")
        axis.set_ylabel("largest relative deviation of any metric")
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=8)
    left.set_xlabel("integrator accuracy")
    left.invert_xaxis()
    right.set_xlabel("derivative evaluations (all six runs)")
    reference = summary["reference"]
    figure.suptitle(
        "Convergence of the Section 4 metrics (reference: "
        f"{reference['scheme']} at {reference['accuracy']:g})"
    )
    figure.tight_layout()
    SaveFigure(figure, folder / "figures", "convergence")


def main():
    summary = RunFromCommandLine(run, __doc__)
    cheapest = summary["cheapest_converged"]
    if cheapest is not None:
        print(
            f"cheapest converged: {cheapest['scheme']} at {cheapest['accuracy']:g} "
            f"(max deviation {cheapest['max_deviation']:.2e}); the scenario's "
            f"setting converged: {summary['scenario_default_converged']}"
        )


if __name__ == "__main__":
    main()
