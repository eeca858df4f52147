"""The bounded robust controller's default Monte Carlo study as the docs
show it (studies.docs, region bounded_monte_carlo): its folder, its rows'
groups with their settled fractions and failure rates, its stuck reports,
and, where the paper's controller's study of the same rows is there, that
controller's settled fractions beside them and the group where (30) reached
a torque limit."""

import csv
import re
from pathlib import Path

from studies.beyond.monte_carlo.summary import NOT_RUN

__all__ = [
    "BOUNDED_STUDY",
    "BOUNDED_STUDY_COMMAND",
    "PAPER_STUDY",
    "PAPER_STUDY_COMMAND",
    "DifferentRowsError",
    "CsvRows",
    "ReachedItsLimit",
    "StudyFolder",
    "BoundedMonteCarloTable",
]

#: The bounded controller's default Monte Carlo study and the command that
#: writes it (its folder's name carries the configuration's hash).
BOUNDED_STUDY = {"runs": 1000, "seed": 1, "controller": "bounded_robust"}
BOUNDED_STUDY_COMMAND = (
    "python -m studies.monte_carlo --runs 1000 --seed 1 --controller bounded_robust"
)
#: The paper's controller (30) on the same rows (same seed, same file).
PAPER_STUDY = {**BOUNDED_STUDY, "controller": "sampled_robust"}
PAPER_STUDY_COMMAND = (
    "python -m studies.monte_carlo --runs 1000 --seed 1 --controller sampled_robust"
)

#: The columns a run's inputs are drawn into (its run index and the sampled
#: plant, initial state, disturbance, actuators, sensors and fault): two
#: studies' rows of one index compare only where these agree.
#: (plant_model, the actual plant's file, is written only once a run's
#: scenario is built: an output.)
_INPUT_COLUMNS = re.compile(
    r"run_index|seed|duration|plant_(?!model$).+|[qv]0_\d+|disturbance_.*"
    r"|torque_limit_\d+|rate_limit_\d+|sensor_.*"
    r"|fault_(kind|coordinate|size|start_time)|saturated|rate_limited"
)


class DifferentRowsError(ValueError):
    """Two studies' rows of one index were drawn from different inputs."""


def CsvRows(path: Path) -> list[dict]:
    """runs.csv's rows with the columns the groups read typed back."""
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    for row in rows:
        for name in (
            "settled",
            "saturated",
            "saturation_reached",
            "rate_limited",
            "reused",
        ):
            row[name] = row[name] == "True"
        row["stuck_reported"] = int(row["stuck_reported"] or -1)
        row["fault_coordinate"] = int(row["fault_coordinate"] or -1)
        row["run_index"] = int(row["run_index"])
    return rows


def ReachedItsLimit(row: dict) -> bool:
    """Whether a row's applied torque reached its torque limit on some
    coordinate (the bounded controller's own reached limit: its command never
    passes one)."""
    if not row["saturated"]:
        return False
    count = sum(1 for key in row if re.fullmatch(r"torque_limit_\d+", key))
    return any(
        row[f"max_abs_tau_applied_{i}"] not in ("", None)
        and float(row[f"max_abs_tau_applied_{i}"])
        >= float(row[f"torque_limit_{i}"]) * (1 - 1e-9)
        for i in range(count)
    )


def StudyFolder(out: Path, study: dict) -> Path:
    """OUT/monte_carlo/<label> of `study` (BOUNDED_STUDY or PAPER_STUDY: the
    default file, full horizon)."""
    from studies.beyond.monte_carlo.configuration import LoadConfig
    from studies.beyond.monte_carlo.layout import StudyNames

    config = LoadConfig()
    names = StudyNames(config, **study, duration=config.Horizon(quick=False))
    return out / "monte_carlo" / names["label"]


def _PaperByIndex(rows: list[dict], paper_rows: list[dict]) -> dict:
    """The paper's controller's rows by run index, each checked to hold the
    same inputs as the bounded controller's row of its index."""
    by_index = {r["run_index"]: r for r in paper_rows}
    own = {r["run_index"] for r in rows}
    if set(by_index) != own:
        missing, extra = sorted(own - set(by_index)), sorted(set(by_index) - own)
        raise DifferentRowsError(
            "the paper's controller's study has other run indices than the "
            f"bounded controller's (missing: {missing[:3]}, extra: {extra[:3]}): "
            "expected the two studies of one seed and run count"
        )
    for row in rows:
        paper = by_index[row["run_index"]]
        for key in filter(_INPUT_COLUMNS.fullmatch, row):
            if paper.get(key) != row[key]:
                raise DifferentRowsError(
                    f"run {row['run_index']}: {key} is {paper.get(key)!r} in the "
                    f"paper's controller's row and {row[key]!r} in the bounded "
                    "controller's: expected the same inputs for the same index"
                )
    return by_index


def BoundedMonteCarloTable(
    rows: list[dict], paper_rows: list[dict] | None = None
) -> str:
    """The settled fraction (with its 95% Wilson interval) of the bounded
    controller's rows per group of the actuator comparison, its failure rate,
    and its stuck reports. With `paper_rows` (the paper's controller's study
    of the same rows, checked to hold the same inputs index by index) that
    controller's settled fraction per group beside them, and the group where
    (30) reached a torque limit; the group where this controller's own
    applied torque reached one (`ReachedItsLimit`) is there either way. Runs
    that could not run (status not_run) in either study are left out, and
    counted."""
    from studies.beyond.actuator_comparison import GROUPS, FractionCell

    paper = None if paper_rows is None else _PaperByIndex(rows, paper_rows)
    # Runs whose environment failed (in either study) are no result, as in the
    # Monte Carlo summary and the actuator comparison.
    left_out = {r["run_index"] for r in rows if r["status"] == NOT_RUN} | {
        i for i, r in (paper or {}).items() if r["status"] == NOT_RUN
    }
    rows = [r for r in rows if r["run_index"] not in left_out]
    groups = []
    for label, test in GROUPS:
        if label.startswith("(30)"):
            # That group is read from the paper's controller's rows.
            if paper is not None:
                groups.append((label, lambda r, t=test: t(paper[r["run_index"]])))
            label, test = "its applied torque reached a limit", ReachedItsLimit
        groups.append((label, test))
    lines = [
        "| group | (30) settled | settled | failure rate |",
        "|---|---:|---:|---:|",
    ]
    for label, test in groups:
        members = [r for r in rows if test(r)]
        k = sum(r["settled"] for r in members)
        reference = (
            "-"
            if paper is None
            else FractionCell(
                sum(paper[r["run_index"]]["settled"] for r in members), len(members)
            )
        )
        lines.append(f"| {label} | {reference} | {FractionCell(k, len(members))} | "
                     f"{FractionCell(len(members) - k, len(members))} |")  # fmt: skip
    stuck = [r for r in rows if r["fault_kind"] == "stuck"]
    right = sum(r["stuck_reported"] == r["fault_coordinate"] for r in stuck)
    false = sum(r["stuck_reported"] != -1 for r in rows if r["fault_kind"] != "stuck")
    lines += ["", f"Stuck actuators reported on the right coordinate: {right} of "
              f"{len(stuck)}; reports in runs without one: {false}."]  # fmt: skip
    if left_out:
        lines[-1] += (f" Left out: {len(left_out)} runs that could not run (their "
                      "environment failed).")  # fmt: skip
    return "\n".join(lines)
