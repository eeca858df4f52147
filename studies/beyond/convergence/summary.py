"""The convergence study's summary: each setting's largest relative deviation
of any metric from its set's reference, and the verdicts."""

import math

import numpy as np

from diagrams.scenario import Scenario
from studies.beyond import spatial
from studies.beyond.convergence.sets import SettingKey

__all__ = [
    "TOLERANCE",
    "ZERO_ERROR",
    "Deviation",
    "Summarize",
    "StudySetting",
]

TOLERANCE = 1e-3
# Final errors below this are round-off of a zero error (rad).
ZERO_ERROR = 1e-8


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


def _Rows(by_setting: dict, reference: tuple) -> list[dict]:
    """One row per setting: the largest deviation of each metric over the runs,
    the runs' deviations, and the cost."""
    reference_records = by_setting[SettingKey(*reference)]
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
                "is_reference": key == SettingKey(*reference),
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
        _JudgeStudySetting(content, StudySetting(which, scenario))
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


def _JudgeStudySetting(content: dict, study: tuple[str, float]) -> None:
    """Adds to a set's summary `content` whether the setting `study` (scheme,
    accuracy) its study runs at converged, and its cheapest converged one."""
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


def StudySetting(which: str, scenario: Scenario) -> tuple[str, float]:
    """(scheme, accuracy) that the studies of set `which` run `scenario` at."""
    config = scenario.simulator_config
    accuracy = config.accuracy
    if which == "spatial":
        accuracy = min(accuracy, spatial.SPATIAL_ACCURACY)
    return config.integration_scheme, accuracy
