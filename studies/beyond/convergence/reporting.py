"""The convergence study's tables, figure and closing report."""

from pathlib import Path

import matplotlib.pyplot as plt

from studies.engine.tables import WriteTable
from studies.paper.figures import SaveFigure

__all__ = [
    "WriteConvergenceTables",
    "WriteConvergenceFigure",
    "Report",
]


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
