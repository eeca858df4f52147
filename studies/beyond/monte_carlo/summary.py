"""The Monte Carlo study's summary (summary.json, summary.md): status counts,
the failure rate with its 95% Wilson interval, percentiles over the settled
runs, the settled fraction by factor, the failure reasons, the throughput."""

import math
import re

import numpy as np

# NOT_RUN: the status of a run that could not run because of its environment
# (the wall limit, I/O, memory, a lost worker): no part of the failure rate.
from studies.engine.workers import NOT_RUN

__all__ = [
    "NOT_RUN",
    "Z95",
    "WilsonInterval",
    "Failed",
    "FACTORS",
    "Summarize",
    "SummaryMarkdown",
]

#: 1.96: the two-sided 95% normal quantile of the Wilson interval.
Z95 = 1.959963984540054


def WilsonInterval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion k/n ((0, 1) for n = 0)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denominator = 1 + z * z / n
    center = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, center - half), min(1.0, center + half))


def _Percentiles(values) -> dict:
    values = np.asarray([v for v in values if v is not None], float)
    if len(values) == 0:
        return {"n": 0}
    levels = (5, 25, 50, 75, 95, 99)
    return {
        "n": int(len(values)),
        **{f"p{p}": float(np.percentile(values, p)) for p in levels},
        "max": float(values.max()),
        "mean": float(values.mean()),
    }


def _Rate(rows, predicate) -> dict:
    n = len(rows)
    k = sum(1 for row in rows if predicate(row))
    low, high = WilsonInterval(k, n)
    return {"n": n, "k": k, "rate": k / n if n else None, "ci95": [low, high]}


def Failed(row: dict) -> bool:
    """A failure: the run did not settle to 1e-3 rad (within its horizon), or it
    failed or diverged."""
    return not row.get("settled", False)


#: Per-factor breakdowns: name -> row -> group label.
FACTORS = {
    "fault": lambda r: "fault" if r.get("fault_kind", "none") != "none" else "no fault",
    "fault_kind": lambda r: r.get("fault_kind", "none"),
    "saturation": lambda r: "saturated" if r.get("saturated") else "no torque limit",
    "saturation_reached": lambda r: (
        "a limit reached" if r.get("saturation_reached") else "no limit reached"
    ),
    "rate_limit": lambda r: "rate limited" if r.get("rate_limited") else "none",
    "sensor_delay_samples": lambda r: str(r.get("sensor_delay_samples")),
    "target_mass_factor": lambda r: (
        "mt >= 1.5 nominal" if r["plant_mt"] >= 1.5 else "mt < 1.5 nominal"
    ),
}


def _Breakdowns(rows) -> dict:
    """factor -> group label -> the settled fraction of the group's rows."""
    breakdowns = {}
    for name, group in FACTORS.items():
        groups = {}
        for row in rows:
            try:
                label = group(row)
            except (KeyError, TypeError):
                continue
            groups.setdefault(label, []).append(row)
        breakdowns[name] = {
            label: _Rate(members, lambda r: r.get("settled", False))
            for label, members in sorted(groups.items())
        }
    return breakdowns


def Summarize(rows: list[dict], *, study: dict | None = None) -> dict:
    """The summary of `rows`: status counts, the failure rate (not settled to
    1e-3 rad, failed or diverged) of the runs that ran with its 95% Wilson
    interval, how many could not run (NOT_RUN), percentiles of the settling
    times and peak torques over the settled runs, per-factor breakdowns of the
    settled fraction."""
    statuses = {}
    for row in rows:
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    rows = [row for row in rows if row["status"] != NOT_RUN]
    settled = [row for row in rows if row.get("settled")]
    breakdowns = _Breakdowns(rows)
    return {
        **(study or {}),
        "runs": sum(statuses.values()),
        "status": statuses,
        "could_not_run": statuses.get(NOT_RUN, 0),
        "failure": _Rate(rows, Failed),
        "settling_time_1e-3": _Percentiles(r["settling_time_1e-3"] for r in settled),
        "settling_time_1e-4": _Percentiles(r["settling_time_1e-4"] for r in settled),
        "max_abs_tau": _Percentiles(r["max_abs_tau"] for r in settled),
        "max_abs_tau_applied": _Percentiles(
            r.get("max_abs_tau_applied") for r in settled
        ),
        "observer_convergence_time": _Percentiles(
            r.get("observer_convergence_time") for r in settled
        ),
        "settled_by_factor": breakdowns,
        "failure_reasons": _Reasons(rows),
    }


#: A number in a failure reason (not a digit of a name such as m0).
_NUMBER = re.compile(r"(?<![A-Za-z_])[-+]?\d+(\.\d*)?(e[-+]?\d+)?")


def _Reasons(rows) -> dict:
    """How many runs failed for each reason, the numbers in it replaced by #
    (so that "final max |q_e| = 6.25 rad" and "= 8.77 rad" count together)."""
    reasons = {}
    for row in rows:
        if row["status"] == NOT_RUN:
            continue
        if row["status"] != "ok":
            reason = _NUMBER.sub("#", row.get("reason", ""))[:120]
            reasons[reason] = reasons.get(reason, 0) + 1
        elif not row.get("settled"):
            reasons["not settled within the horizon"] = (
                reasons.get("not settled within the horizon", 0) + 1
            )
    return reasons


def _Format(value, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def _Heading(summary: dict) -> list[str]:
    """The title, the status counts, the failure rate and the percentiles."""
    failure = summary["failure"]
    low, high = failure["ci95"]
    lines = [
        f"# Monte Carlo study: {summary['runs']} runs, controller "
        f"{summary.get('controller')}, seed {summary.get('seed')}, "
        f"{summary.get('duration')} s horizon",
        "",
        f"Status: {', '.join(f'{k} {v}' for k, v in summary['status'].items())}.",
        "",
        f"Failure rate (not settled to 1e-3 rad within the horizon, failed or "
        f"diverged): {failure['k']}/{failure['n']} = {_Format(failure['rate'])} "
        f"(95% Wilson interval [{low:.3g}, {high:.3g}]).",
        "",
    ]
    could_not_run = summary.get("could_not_run", 0)
    if could_not_run:
        lines += [
            f"{could_not_run} runs could not run (their environment failed: the "
            "wall limit, I/O, memory or a lost worker; see runs.csv): not in the "
            "failure rate; running the study again retries them.",
            "",
        ]
    lines += [
        "| metric (settled runs) | n | p5 | p25 | p50 | p75 | p95 | p99 | max |",
        "|---|--:|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for key in ("settling_time_1e-3", "settling_time_1e-4", "max_abs_tau",
                "max_abs_tau_applied", "observer_convergence_time"):  # fmt: skip
        p = summary[key]
        cells = [_Format(p.get(k)) for k in ("p5", "p25", "p50", "p75", "p95", "p99",
                                              "max")]  # fmt: skip
        lines.append(f"| {key} | {p['n']} | " + " | ".join(cells) + " |")
    return lines


def SummaryMarkdown(summary: dict) -> str:
    """summary.md: the heading, the settled fraction by factor, the failure
    reasons and the throughput."""
    lines = _Heading(summary)
    lines += ["", "Settled fraction by factor:", "",
              "| factor | group | settled | n | fraction | 95% interval |",
              "|---|---|--:|--:|--:|---|"]  # fmt: skip
    for factor, groups in summary["settled_by_factor"].items():
        for label, rate in groups.items():
            lo, hi = rate["ci95"]
            lines.append(
                f"| {factor} | {label} | {rate['k']} | {rate['n']} | "
                f"{_Format(rate['rate'])} | [{lo:.3g}, {hi:.3g}] |"
            )
    if summary["failure_reasons"]:
        lines += ["", "Failure reasons:", ""]
        lines += [f"- {count} x {reason}" for reason, count in
                  summary["failure_reasons"].items()]  # fmt: skip
    if "throughput" in summary:
        t = summary["throughput"]
        lines += [
            "",
            f"Throughput: {_Format(t['runs_per_minute'])} runs/min (workers: "
            f"{t['workers']}; {_Format(t['study_wall_seconds'])} s wall "
            f"for {t['runs_computed']} computed runs; CPU "
            f"{_Format(t['cpu_seconds_per_run'])} s per run).",
        ]
    return "\n".join(lines) + "\n"
