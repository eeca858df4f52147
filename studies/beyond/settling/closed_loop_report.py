"""The summary, table and figures of the closed loop's settling runs (the
settling-time study, part 3; the runs are studies.beyond.settling.closed_loop's
`ClosedLoopRun`)."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from studies.engine.run_store import Jsonable
from studies.paper.figures import SaveFigure

__all__ = [
    "QUANTITIES",
    "SummarizeClosedLoop",
    "MarkdownTable",
    "PlotClosedLoop",
]


def _Results(records: dict[str, dict]) -> tuple[list[dict], list[str]]:
    results, failed = [], []
    for key, record in sorted(records.items()):
        if record.get("status") == "ok" and record.get("result") is not None:
            results.append({"key": key, **record["result"]})
        else:
            failed.append(key)
    return results, failed


def _Worst(runs: list[dict], name: str) -> dict:
    """The largest `name` over `runs`; an unsettled run (None) makes it None
    with `unsettled` listing the keys and `at_least` the horizon."""
    missing = [run["key"] for run in runs if run.get(name) is None]
    values = [(run[name], run["key"]) for run in runs if run.get(name) is not None]
    if missing:
        horizon = max(run["duration"] for run in runs)
        return {"value": None, "key": None, "unsettled": missing, "at_least": horizon}
    if not values:
        return {"value": None, "key": None, "unsettled": [], "at_least": None}
    value, key = max(values)
    return {"value": value, "key": key, "unsettled": [], "at_least": value}


QUANTITIES = (
    "settling_time_1e-4",
    "arrival_time",
    "observer_time",
    "observer_time_threshold",
    "settling_minus_observer",
)


def _SupremumEstimate(per_radius: list[dict], name: str) -> dict:
    """The largest worst value over the radii, where it was found, and whether
    the worst values still grow at the largest radii (then the sweep bounds the
    supremum only from below)."""
    worst = [(row["radius"], row[name]) for row in per_radius]
    if any(w["value"] is None and w["unsettled"] for _, w in worst):
        return {"value": None, "bounded_in_sweep": False,
                "how": "a run is unsettled at the horizon: the supremum is at "
                "least the horizon"}  # fmt: skip
    values = [(r, w["value"]) for r, w in worst if w["value"] is not None]
    if not values:
        return {"value": None, "bounded_in_sweep": False, "how": "no runs"}
    radius, value = max(values, key=lambda item: item[1])
    if len(values) < 2:
        return {"value": value, "radius": radius, "bounded_in_sweep": False,
                "how": "one radius only: no trend"}  # fmt: skip
    growing = values[-1][1] > values[-2][1] * 1.01
    how = (f"max over all runs of the worst value per radius, at radius {radius:g}; "
           + ("still growing between the two largest radii "
              f"({values[-2][1]:.4g} -> {values[-1][1]:.4g} s): a lower bound of the "
              "supremum, not an estimate of it" if growing else
              "not growing between the two largest radii (within 1%)"))  # fmt: skip
    return {"value": value, "radius": radius, "bounded_in_sweep": not growing,
            "how": how}  # fmt: skip


def _Group(results: list[dict], **match) -> list[dict]:
    return [r for r in results if all(r[k] == v for k, v in match.items())]


def _Table(runs: list[dict]) -> list[dict]:
    rows = []
    for radius in sorted({run["radius"] for run in runs}):
        at = [run for run in runs if run["radius"] == radius]
        row = {"radius": radius, "runs": len(at)}
        for name in QUANTITIES:
            row[name] = _Worst(at, name)
        # A settled run whose arrival flags never stay set (a coordinate left
        # the arrived mode and its errors stay inside the bands) is no
        # unsettled run: its arrival is left out of the worst and listed.
        missed = [r["key"] for r in at if r["settled"] and r["arrival_time"] is None]
        row["arrival_not_detected"] = missed
        row["arrival_time"] = _Worst(
            [r for r in at if r["key"] not in missed], "arrival_time"
        )
        row["max_abs_tau"] = max(run["max_abs_tau"] for run in at)
        row["max_steps"] = max(run["steps"] for run in at)
        row["max_wall_seconds"] = max(run["wall_seconds"] for run in at)
        rows.append(row)
    return rows


def _Delays(results: list[dict]) -> list[dict]:
    """Far-start runs against the Section 4 start at the same error: how much
    later the loop settles, next to how late the observer converges (equal
    delays: the loop's convergence waits for the observer, T1 + T2; no delay:
    max{T1, T2})."""
    paper = {
        (r["model"], r["direction"], r["radius"]): r
        for r in results
        if r["start"] == "paper"
    }
    pairs = []
    for r in results:
        twin = paper.get((r["model"], r["direction"], r["radius"]))
        if r["start"] == "paper" or twin is None:
            continue
        times = (r["settling_time_1e-4"], twin["settling_time_1e-4"],
                 r["observer_time"], twin["observer_time"])  # fmt: skip
        if any(x is None for x in times):
            continue
        pairs.append({"key": r["key"], "settling_delay": times[0] - times[1],
                      "observer_delay": times[2] - times[3]})  # fmt: skip
    return pairs


def _Max(results, name):
    values = [r[name] for r in results]
    if any(v is None for v in values):
        return None
    return max(values) if values else None


def SummarizeClosedLoop(
    records: dict[str, dict], *, t1: float | None = None, t2: float | None = None
) -> dict:
    """The sweep's summary (JSON-able) from run-engine records ({key: {"status",
    "result", ...}}; failed records are listed under "failed" and left out):
    per model and observer start ("paper" or "far", the far starts together),
    per radius the worst of each QUANTITIES entry (an unsettled run makes the
    worst None, lists the run under "unsettled" and gives the horizon as
    "at_least"; a settled run without a detected arrival is listed under
    "arrival_not_detected" and left out of the arrival's worst), the supremum
    estimate and how it was found; the maxima of T =
    settling_time_1e-4, t_obs = observer_time and T - t_obs over all runs
    (None if a run is unsettled); the far-start delays; and Theorem 3's
    question, answered against t1 (the observer's bound T1) and t2 (the nominal
    law's T2) when they are given."""
    results, failed = _Results(records)
    unsettled = [r["key"] for r in results if not r["settled"]]
    missed = [r["key"] for r in results if r["settled"] and r["arrival_time"] is None]
    maxima = {
        "T": _Max(results, "settling_time_1e-4"),
        "T_arrival": _Max(
            [r for r in results if r["key"] not in missed], "arrival_time"
        ),
        "t_obs": _Max(results, "observer_time"),
        "t_obs_threshold": _Max(results, "observer_time_threshold"),
        "T_minus_t_obs": _Max(results, "settling_minus_observer"),
    }
    delays = _Delays(results)
    return Jsonable(
        {
            "runs": len(results),
            "failed": failed,
            "unsettled": unsettled,
            "arrival_not_detected": missed,
            "maxima": maxima,
            "groups": _Groups(results),
            "far_start_delays": delays,
            "theorem3": _Theorem3(delays, maxima["T"], t1=t1, t2=t2),
            "cost": {
                "total_wall_seconds": sum(r["wall_seconds"] for r in results),
                "max_steps": max((r["steps"] for r in results), default=None),
            },
        }
    )


def _Groups(results: list[dict]) -> dict:
    """Per model and observer start ("paper" or "far"): the runs, the worst per
    radius and the supremum estimates."""
    groups = {}
    for model in sorted({r["model"] for r in results}):
        for start in ("paper", "far"):
            runs = [r for r in _Group(results, model=model)
                    if (r["start"] == "paper") == (start == "paper")]  # fmt: skip
            if not runs:
                continue
            table = _Table(runs)
            groups[f"{model}/{start}"] = {
                "runs": len(runs),
                "per_radius": table,
                "supremum": {
                    name: _SupremumEstimate(table, name)
                    for name in ("settling_time_1e-4", "arrival_time", "observer_time")
                },  # fmt: skip
            }
    return groups


def _Theorem3(delays: list[dict], T: float | None, *, t1, t2) -> dict:
    """Theorem 3's question: the far starts' delays, and against t1 and t2 when
    they and the largest settling time T are known."""
    theorem = {
        "question": "does the loop settle within max{T1, T2}, or does it need up "
        "to T1 + T2?",
        "max_settling_delay_far_start": max(
            (p["settling_delay"] for p in delays), default=None
        ),
        "max_observer_delay_far_start": max(
            (p["observer_delay"] for p in delays), default=None
        ),
    }
    if t1 is not None and t2 is not None and T is not None:
        theorem.update({
            "T1": t1, "T2": t2, "max_T1_T2": max(t1, t2), "T1_plus_T2": t1 + t2,
            "within_max": T <= max(t1, t2),
            "within_sum": T <= t1 + t2,
        })  # fmt: skip
    return theorem


def _Cell(worst: dict) -> str:
    if worst["value"] is None:
        return f">= {worst['at_least']:g} (unsettled)" if worst["unsettled"] else "-"
    return f"{worst['value']:.4g}"


def MarkdownTable(summary: dict) -> str:
    """Per model, observer start and radius: the worst settling time to 1e-4
    rad, arrival time, observer time and T - t_obs (s), max |tau| and steps."""
    lines = ["| model / observer start | radius | runs | worst T (1e-4 rad) | "
             "worst arrival | worst t_obs | worst T - t_obs | max abs(tau) (N m) | "
             "max steps |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for group, data in summary["groups"].items():
        for row in data["per_radius"]:
            lines.append(
                f"| {group} | {row['radius']:.3g} | {row['runs']} | "
                + " | ".join(_Cell(row[name]) for name in QUANTITIES
                             if name != "observer_time_threshold")
                + f" | {row['max_abs_tau']:.3g} | {row['max_steps']} |"
            )  # fmt: skip
    return "\n".join(lines) + "\n"


# Figures.


def _Points(results, start_is_paper: bool, name: str):
    runs = [r for r in results if r["model"] == "planar"
            and (r["start"] == "paper") == start_is_paper]  # fmt: skip
    return (np.array([r["radius"] for r in runs if r[name] is not None]),
            np.array([r[name] for r in runs if r[name] is not None]),
            [r for r in runs if r[name] is None])  # fmt: skip


def PlotClosedLoop(records: dict[str, dict], *, out: Path) -> list[Path]:
    """Figures under `out` (PNG and PDF, as every study's):
    settling_closed_loop_times (T to 1e-4 rad and the exact arrival against the
    initial-error norm, log x, both observer starts; unsettled runs at the
    horizon as x) and settling_closed_loop_observer (t_obs and T on the same
    axes)."""
    results, _ = _Results(records)
    out = Path(out)
    paths = []

    figure, axes = plt.subplots(figsize=(7.5, 4.5))
    for paper, color, label in ((True, "C0", "Section 4 observer start"),
                                (False, "C3", "far observer start")):  # fmt: skip
        r, T, unsettled = _Points(results, paper, "settling_time_1e-4")
        axes.plot(
            r, T, "o", color=color, ms=4, alpha=0.6, label=f"T (1e-4 rad), {label}"
        )
        r, A, _ = _Points(results, paper, "arrival_time")
        axes.plot(r, A, "+", color=color, ms=6, label=f"exact arrival, {label}")
        if unsettled:
            axes.plot([u["radius"] for u in unsettled],
                      [u["duration"] for u in unsettled], "x", color="k",
                      label="unsettled at the horizon")  # fmt: skip
    axes.set_xscale("log")
    axes.set_xlabel("initial error norm |(q_e(0), v_e(0))| (rad, rad/s)")
    axes.set_ylabel("settling time (s)")
    axes.set_title("Closed loop (30), planar benchmark: settling time vs initial error")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=7)
    paths += SaveFigure(figure, out, "settling_closed_loop_times")

    figure, axes = plt.subplots(figsize=(7.5, 4.5))
    for paper, marker, label in ((True, "o", "Section 4 start"),
                                 (False, "s", "far start")):  # fmt: skip
        r, T, _ = _Points(results, paper, "settling_time_1e-4")
        axes.plot(r, T, marker, color="C0", ms=4, alpha=0.6, label=f"T, {label}")
        r, t_obs, _ = _Points(results, paper, "observer_time")
        axes.plot(
            r, t_obs, marker, color="C2", ms=4, alpha=0.6, label=f"t_obs, {label}"
        )
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xlabel("initial error norm |(q_e(0), v_e(0))| (rad, rad/s)")
    axes.set_ylabel("time (s)")
    axes.set_title("Observer convergence t_obs and the loop's settling time T")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize=7)
    paths += SaveFigure(figure, out, "settling_closed_loop_observer")
    return paths
