"""The bounded robust controller's default Monte Carlo study as the docs
show it (studies.docs, region bounded_monte_carlo): its folder, its rows'
groups with their settled fractions and failure rates, its stuck reports."""

import csv
import re
from pathlib import Path

__all__ = [
    "BOUNDED_STUDY",
    "BOUNDED_STUDY_COMMAND",
    "CsvRows",
    "ReachedItsLimit",
    "BoundedStudyFolder",
    "BoundedMonteCarloTable",
]

#: The bounded controller's default Monte Carlo study and the command that
#: writes it (its folder's name carries the configuration's hash).
BOUNDED_STUDY = {"runs": 1000, "seed": 1, "controller": "bounded_robust"}
BOUNDED_STUDY_COMMAND = (
    "python -m studies.monte_carlo --runs 1000 --seed 1 --controller bounded_robust"
)


def CsvRows(path: Path) -> list[dict]:
    """runs.csv's rows with the columns the groups read typed back."""
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    for row in rows:
        for name in ("settled", "saturated", "rate_limited"):
            row[name] = row[name] == "True"
        row["stuck_reported"] = int(row["stuck_reported"] or -1)
        row["fault_coordinate"] = int(row["fault_coordinate"] or -1)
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


def BoundedStudyFolder(out: Path) -> Path:
    """OUT/monte_carlo/<label> of BOUNDED_STUDY (the default file, full
    horizon)."""
    from studies.beyond.monte_carlo.configuration import LoadConfig
    from studies.beyond.monte_carlo.layout import StudyNames

    config = LoadConfig()
    names = StudyNames(config, **BOUNDED_STUDY, duration=config.Horizon(quick=False))
    return out / "monte_carlo" / names["label"]


def BoundedMonteCarloTable(rows: list[dict]) -> str:
    """The settled fraction (with its 95% Wilson interval) of the bounded
    controller's rows per group of the actuator comparison (the one where
    (30) reached a limit, which needs the paper's controller's rows, replaced
    by this controller's applied torque reaching one: `ReachedItsLimit`), the
    failure rate with and without a stuck actuator, and the stuck reports."""
    from studies.beyond.actuator_comparison import GROUPS, FractionCell

    lines = ["| group | settled | failure rate |", "|---|---:|---:|"]
    groups = []
    for label, test in GROUPS:
        if label.startswith("(30)"):
            # That group is the paper's controller's rows; this one's own.
            label, test = "its applied torque reached a limit", ReachedItsLimit
        groups.append((label, test))
    for label, test in groups:
        members = [r for r in rows if test(r)]
        k = sum(r["settled"] for r in members)
        lines.append(f"| {label} | {FractionCell(k, len(members))} | "
                     f"{FractionCell(len(members) - k, len(members))} |")  # fmt: skip
    stuck = [r for r in rows if r["fault_kind"] == "stuck"]
    right = sum(r["stuck_reported"] == r["fault_coordinate"] for r in stuck)
    false = sum(r["stuck_reported"] != -1 for r in rows if r["fault_kind"] != "stuck")
    lines += ["", f"Stuck actuators reported on the right coordinate: {right} of "
              f"{len(stuck)}; reports in runs without one: {false}."]  # fmt: skip
    return "\n".join(lines)
