"""Compares the paper's sampled-data controller (30), the bounded robust
controller and the sampled sliding mode (38)-(40) on the same Monte Carlo rows
(docs/bounded_robust.md): run k of each is the same plant, initial state,
disturbance, actuators, sensors and fault, so they compare run by run.

Each controller's study is the Monte Carlo study's (studies.monte_carlo, its
records shared in OUT/monte_carlo/runs/, resumable); this command then writes
OUT/actuator_comparison/: summary.md (the failure rate with its 95% Wilson
interval, all runs and without a stuck actuator; the settled fraction per limit
and fault kind; the settling times, peak commands and applied torques; the
bounded controller's stuck reports; the run-by-run counts), summary.json and
figures/ (the settled fractions per group; the settling times' distribution).

Examples:
  python -m studies.actuator_comparison --runs 200 --quick   # about 40 min
  python -m studies.actuator_comparison                      # 1000 runs, 30 s
"""

import json
from pathlib import Path

import numpy as np

from diagrams.controller_variants import (
    BoundedRobust,
    SampledRobust,
    SampledSlidingMode,
)
from studies.beyond.monte_carlo.summary import NOT_RUN, WilsonInterval
from studies.engine.command_line import (
    AddQuietAndDebugArguments,
    CommandLineErrors,
    StudyParser,
    Workers,
)
from studies.engine.run_store import PrepareOutputFolder, WriteAtomically

__all__ = [
    "CONTROLLERS",
    "REFERENCE",
    "GROUPS",
    "Compare",
    "ComparisonMarkdown",
    "FractionCell",
    "WriteFigures",
    "run",
    "main",
]

#: The controllers compared, in the tables' order; REFERENCE is the paper's.
CONTROLLERS = (SampledRobust.name, BoundedRobust.name, SampledSlidingMode.name)
REFERENCE = SampledRobust.name

#: The groups of rows (label, test on the reference controller's row, which
#: holds the run's inputs and whether (30) reached a torque limit).
GROUPS = (
    ("all runs", lambda r: True),
    ("no stuck actuator", lambda r: r["fault_kind"] != "stuck"),
    ("torque limits drawn", lambda r: r["saturated"]),
    ("(30) reached a torque limit", lambda r: r["saturation_reached"]),
    ("rate limited", lambda r: r["rate_limited"]),
    ("fault: effectiveness", lambda r: r["fault_kind"] == "effectiveness"),
    ("fault: bias", lambda r: r["fault_kind"] == "bias"),
    ("fault: stuck", lambda r: r["fault_kind"] == "stuck"),
    (
        "no limit, no fault",
        lambda r: (
            not r["saturated"] and not r["rate_limited"] and r["fault_kind"] == "none"
        ),
    ),  # fmt: skip
)


def _Fraction(k: int, n: int) -> dict:
    low, high = WilsonInterval(k, n)
    return {"k": k, "n": n, "fraction": k / n if n else None, "interval": [low, high]}


def _Median(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _Percentile(values, q: float) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.percentile(values, q)) if values else None


def Compare(rows: dict[str, list[dict]]) -> dict:
    """The comparison of `rows` (controller -> its study's rows; the rows of
    every controller the same run indices): per controller and group the
    settled fraction, the failure rates, settling times and torques, and the
    run-by-run counts of each controller against REFERENCE. Runs that could not
    run (status not_run) for any controller are left out of all."""
    by_index = {name: {r["run_index"]: r for r in rows[name]} for name in rows}
    common = sorted(
        i for i in set.intersection(*(set(b) for b in by_index.values()))
        if all(by_index[name][i]["status"] != NOT_RUN for name in rows)
    )  # fmt: skip
    inputs = {i: by_index[REFERENCE][i] for i in common}
    summary = {"runs": len(common), "controllers": list(rows), "groups": {}}
    for label, test in GROUPS:
        members = [i for i in common if test(inputs[i])]
        summary["groups"][label] = {
            name: _Fraction(
                sum(by_index[name][i]["settled"] for i in members), len(members)
            )  # fmt: skip
            for name in rows
        }
    summary["failure"] = {
        name: {
            scope: _Fraction(g[name]["n"] - g[name]["k"], g[name]["n"])
            for scope, g in (("all runs", summary["groups"]["all runs"]),
                             ("no stuck actuator",
                              summary["groups"]["no stuck actuator"]))
        }
        for name in rows
    }  # fmt: skip
    summary["statistics"] = {
        name: _Statistics([by_index[name][i] for i in common]) for name in rows
    }
    summary["run_by_run"] = {
        name: _RunByRun(by_index[name], by_index[REFERENCE], common)
        for name in rows
        if name != REFERENCE
    }
    return summary


def _Statistics(rows: list[dict]) -> dict:
    settled = [r for r in rows if r["settled"]]
    stuck = [r for r in rows if r["fault_kind"] == "stuck"]
    reported = [r for r in stuck if r.get("stuck_reported") not in (None, -1)]
    return {
        "settling_time_median": _Median(r["settling_time_1e-3"] for r in settled),
        "settling_time_p90": _Percentile((r["settling_time_1e-3"] for r in settled),
                                         90),  # fmt: skip
        "peak_command_median": _Median(r.get("max_abs_tau") for r in rows),
        "peak_command_p90": _Percentile((r.get("max_abs_tau") for r in rows), 90),
        "peak_applied_median": _Median(r.get("max_abs_tau_applied") for r in rows),
        "final_error_median": _Median(r.get("final_error") for r in rows),
        "stuck_runs": len(stuck),
        "stuck_reported": None if not stuck or stuck[0].get("stuck_reported") is None
        else len(reported),
        "stuck_reported_right": None if not reported else sum(
            r["stuck_reported"] == r["fault_coordinate"] for r in reported
        ),
        "stuck_others_final_error_median": _Median(
            r.get("final_error_others") for r in reported
        ),
        "stuck_others_final_error_max": max(
            (r["final_error_others"] for r in reported
             if r.get("final_error_others") is not None), default=None,
        ),
        "false_stuck_reports": sum(
            r.get("stuck_reported") not in (None, -1) for r in rows
            if r["fault_kind"] != "stuck"
        ),
    }  # fmt: skip


def _RunByRun(rows: dict, reference: dict, common: list[int]) -> dict:
    pairs = [(rows[i]["settled"], reference[i]["settled"]) for i in common]
    return {
        "both settled": sum(a and b for a, b in pairs),
        "only this one": sum(a and not b for a, b in pairs),
        "only (30)": sum(b and not a for a, b in pairs),
        "neither": sum(not a and not b for a, b in pairs),
    }


def _Cell(fraction: dict) -> str:
    if not fraction["n"]:
        return "-"
    low, high = fraction["interval"]
    return f"{fraction['k']}/{fraction['n']} = {fraction['fraction']:.3f} [{low:.3f}, {high:.3f}]"  # noqa: E501


def FractionCell(k: int, n: int) -> str:
    """k/n with its 95% Wilson interval as the comparison's tables show it
    ("-" for an empty group)."""
    return _Cell(_Fraction(k, n))


def _Number(value, unit: str = "", digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}{unit}"


def ComparisonMarkdown(summary: dict, *, command: str) -> str:
    """summary.md: the tables of `summary` (Compare) and the command that
    wrote them."""
    names = summary["controllers"]
    head = "| | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names) + "\n"
    lines = [f"{summary['runs']} runs, the same rows for each controller "
             f"(`{command}`).", "", "Settled (1e-3 rad) in each group, with 95% "
             "Wilson intervals:", "", head.rstrip("\n")]  # fmt: skip
    for label, cells in summary["groups"].items():
        lines.append(
            f"| {label} | " + " | ".join(_Cell(cells[n]) for n in names) + " |"
        )
    lines += ["", "Failure rate (not settled, failed or diverged):", "",
              head.rstrip("\n")]  # fmt: skip
    for scope in ("all runs", "no stuck actuator"):
        lines.append(f"| {scope} | " + " | ".join(
            _Cell(summary["failure"][n][scope]) for n in names) + " |")  # fmt: skip
    stats = summary["statistics"]
    lines += ["", head.rstrip("\n")]
    for key, label, unit in (
        ("settling_time_median", "settling time, median of the settled", " s"),
        ("settling_time_p90", "settling time, 90th percentile", " s"),
        ("peak_command_median", "peak command, median", " N m"),
        ("peak_command_p90", "peak command, 90th percentile", " N m"),
        ("peak_applied_median", "peak applied torque, median", " N m"),
        ("final_error_median", "final error, median", " rad"),
    ):  # fmt: skip
        digits = 6 if key == "final_error_median" else 2
        lines.append(f"| {label} | " + " | ".join(
            _Number(stats[n][key], unit, digits) for n in names) + " |")  # fmt: skip
    for n in names:
        s = stats[n]
        if s["stuck_reported"] is not None:
            others = _Number(s["stuck_others_final_error_median"], " rad", 6)
            largest = _Number(s["stuck_others_final_error_max"], " rad", 6)
            lines += ["", f"{n}: {s['stuck_reported']} of {s['stuck_runs']} stuck "
                      f"actuators reported ({s['stuck_reported_right']} on the right "
                      f"coordinate; the other coordinates' final error, median: "
                      f"{others}, largest: {largest}); {s['false_stuck_reports']} "
                      "reports in runs without one."]  # fmt: skip
    for n, counts in summary["run_by_run"].items():
        lines += ["", f"Run by run, {n} against (30): " + ", ".join(
            f"{label} {count}" for label, count in counts.items()) + "."]  # fmt: skip
    return "\n".join(lines) + "\n"


def WriteFigures(folder: Path, summary: dict, rows: dict[str, list[dict]]) -> list:
    """figures/settled_by_group and figures/settling_time_ecdf (.png, .pdf;
    studies.paper.figures.SaveFigure) in `folder`; returns the paths written."""
    import matplotlib.pyplot as plt

    from studies.paper.figures import SaveFigure

    figures = PrepareOutputFolder(folder / "figures")
    names = summary["controllers"]
    labels = list(summary["groups"])
    figure, axis = plt.subplots(figsize=(10, 4.5))
    width = 0.8 / len(names)
    for k, name in enumerate(names):
        cells = [summary["groups"][g][name] for g in labels]
        x = np.arange(len(labels)) + (k - (len(names) - 1) / 2) * width
        y = [c["fraction"] or 0.0 for c in cells]
        # The interval's ends at 0 or 1 can fall a rounding off the fraction.
        errors = np.clip(np.array(
            [[y_ - c["interval"][0], c["interval"][1] - y_]
             for y_, c in zip(y, cells, strict=True)]).T, 0.0, None)  # fmt: skip
        axis.bar(x, y, width, yerr=errors, capsize=2, label=name)
    axis.set_xticks(np.arange(len(labels)), labels, rotation=25, ha="right")
    axis.set_ylabel("settled fraction (1e-3 rad)")
    axis.set_ylim(0, 1.05)
    axis.legend(ncol=len(names), loc="lower center", bbox_to_anchor=(0.5, 1.0),
                frameon=False, title=f"{summary['runs']} Monte Carlo runs, the "
                "same rows per controller")  # fmt: skip
    figure.tight_layout()
    written = SaveFigure(figure, figures, "settled_by_group")
    figure, axis = plt.subplots(figsize=(6, 4))
    for name in names:
        times = np.sort([r["settling_time_1e-3"] for r in rows[name] if r["settled"]])
        total = len(rows[name])
        axis.step(times, np.arange(1, len(times) + 1) / total, where="post",
                  label=name)  # fmt: skip
    axis.set_xlabel("settling time 1e-3 (s)")
    axis.set_ylabel("fraction of all runs settled")
    axis.legend()
    figure.tight_layout()
    return written + SaveFigure(figure, figures, "settling_time_ecdf")


def run(*, runs: int, seed: int, quick: bool, out: Path, workers: int | None = None,
        controllers=CONTROLLERS, progress: bool = True, figures: bool = True,
        duration: float | None = None) -> dict:  # fmt: skip
    """Runs (or resumes) each controller's Monte Carlo study and writes the
    comparison to OUT/actuator_comparison; returns the summary."""
    from studies.beyond.monte_carlo import study as monte_carlo

    if REFERENCE not in controllers:
        raise ValueError(f"controllers={list(controllers)!r} must include {REFERENCE}")
    # A bad --out is refused before any run.
    folder = PrepareOutputFolder(Path(out) / "actuator_comparison")
    rows = {}
    for name in controllers:
        result = monte_carlo.run(
            runs=runs, seed=seed, out=out, controller=name, quick=quick,
            duration=duration, workers=workers, progress=progress, figures=False,
        )  # fmt: skip
        rows[name] = result["rows"]
    summary = Compare(rows)
    command = f"python -m studies.actuator_comparison --runs {runs} --seed {seed}" + (
        " --quick" if quick else ""
    )
    summary |= {"seed": seed, "quick": quick, "command": command}
    WriteAtomically(folder / "summary.json", (json.dumps(summary, indent=1) + "\n")
                    .encode())  # fmt: skip
    WriteAtomically(
        folder / "summary.md", ComparisonMarkdown(summary, command=command).encode()
    )
    if figures:
        WriteFigures(folder, summary, rows)
    return summary


def main(argv=None) -> None:
    parser = StudyParser(__doc__)
    parser.add_argument("--runs", type=Workers, default=1000,
                        help="runs per controller")  # fmt: skip
    parser.add_argument("--seed", type=int, default=1, help="the study's seed")
    parser.add_argument(
        "--quick", action="store_true",
        help="the quick horizon (12 s) instead of the full (30 s)",
    )  # fmt: skip
    parser.add_argument(
        "--out", type=Path, default=Path("output"),
        help="output folder: OUT/monte_carlo, OUT/actuator_comparison",
    )  # fmt: skip
    parser.add_argument("--workers", type=Workers, default=None,
                        help="processes (default: every core)")  # fmt: skip
    AddQuietAndDebugArguments(parser, progress="progress")
    args = parser.parse_args(argv)
    with CommandLineErrors(
        debug=args.debug,
        interrupted="interrupted; the runs that ended are kept (a rerun resumes)",
    ):
        summary = run(runs=args.runs, seed=args.seed, quick=args.quick, out=args.out,
                      workers=args.workers, progress=not args.quiet)  # fmt: skip
        print(ComparisonMarkdown(summary, command=summary["command"]), end="")
