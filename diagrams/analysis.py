"""The metrics of a closed-loop run, computed from its logs (no simulation).

`AnalyzeRun(t, signals, integrals)` takes the logged signals (as
`SimulationResult.t` and `.signals`, or a stored run's arrays) and the
`TrackingMetrics` integrals at the end (`ReadTrackingIntegrals`); it returns
the metrics dict `SimulateClosedLoop` reports: iae_q, iae_v, itae_q, itae_v,
settling times, the final |q_e|, max |tau|, and, when logged, max |tau
applied| (an actuator model), the coordinates the bounded controller reported
beyond its authority or stuck (`authority_exceeded_coordinates`,
`stuck_coordinates`) and the observer-condition violations. `ReadLogs` and
`ReadTrackingIntegrals` take them out of a simulated context. A stored run
(studies' runs/*.npz: t, q, v, q_d, v_d, tau) is analysed the same way without
re-simulating: `AnalyzeRun(run["t"], run)` (no IAE/ITAE, which need the
integrals).
"""

import numpy as np
from pydrake.systems.framework import Context

from systems.tracking_metrics import CalcSettlingTime

__all__ = [
    "SETTLING_THRESHOLDS",
    "ReadLogs",
    "ReadTrackingIntegrals",
    "ObserverConditionViolations",
    "AnalyzeRun",
    "AnalyzeContext",
    "BRIEF_VIOLATION_SECONDS",
    "ObserverViolationKind",
    "SustainedViolations",
    "DescribeViolations",
]

#: Settling-time thresholds (rad) that AnalyzeRun reports, by name.
SETTLING_THRESHOLDS = {"1e-3": 1e-3, "1e-4": 1e-4}


def ReadLogs(closed_loop, context: Context) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(t (N,), {name: (N, size)}) of `closed_loop`'s loggers in the root
    `context` (copies)."""
    signals = {}
    t = None
    for name, logger in closed_loop.loggers.items():
        log = logger.FindLog(context)
        t = log.sample_times().copy() if t is None else t
        signals[name] = log.data().T.copy()
    return t, signals


def ReadTrackingIntegrals(closed_loop, context: Context) -> dict[str, list[float]]:
    """The IAE/ITAE integrals of `closed_loop`'s TrackingMetrics in the root
    `context`: {"iae_q", "iae_v", "itae_q", "itae_v"}, each a list of n."""
    metrics_context = closed_loop.metrics.GetMyContextFromRoot(context)
    return {
        key: np.asarray(value).tolist()
        for key, value in closed_loop.metrics.GetIntegrals(metrics_context).items()
    }


def _Crossing(t: np.ndarray, excess: np.ndarray, k: int, k1: int) -> float:
    """Where `excess` crosses zero between samples k and k1 (linearly)."""
    if excess[k] == excess[k1]:
        return float(t[k])
    return float(t[k] + (t[k1] - t[k]) * excess[k] / (excess[k] - excess[k1]))


#: The longest single interval (s) of a violation of the observer's condition
#: that `ObserverViolationKind` calls brief (see there for the data).
BRIEF_VIOLATION_SECONDS = 0.03


def ObserverViolationKind(violation: dict) -> str:
    """Brief or sustained: what one coordinate's violation of the
    observer's condition (an entry of `ObserverConditionViolations`) means.

    Brief (expected, the result unchanged): no single interval longer than
    BRIEF_VIOLATION_SECONDS. Assumption 1 fails for milliseconds where the
    fractional powers of the law (17) (|v_e|^alpha with alpha < 1, whose rate
    has no bound as v_e,j crosses zero) make the lumped disturbance's rate
    spike, on every coordinate coupled to a crossing one, while the law
    converges. Sustained (the observer loses the disturbance, the result
    changes): a disturbance whose own rate exceeds mu2 / 2 keeps the
    condition violated for a fraction of each of its periods, far longer.

    Measured (RK3 at 1e-5), the longest single interval of any coordinate:
    brief, at most 1.85 ms in the Section 4 runs (cases 1-4, robust; all in
    their first 0.12 s; case 4's q2: 3 intervals, 4.2 ms in all, peak 88 x
    mu2/2), 11.8 ms in the spatial runs (free-flying, within 0.21 s), 14.3 and
    16.9 ms with 5 and 6 N m at 15 rad/s on every coordinate (the rate below
    the condition but at the crossings: nothing after 0.12 s); sustained, past
    the condition, 55 ms with 7 N m (3 s; it recurs every period from 2.4 s),
    117 ms with 10 N m (studies.convergence's past_observer_condition_robust;
    86 ms within its first 0.15 s), 181 ms with 20 N m, 125-131 ms with 10 N m
    from cases 2 and 3, and 165 / 567 ms with the paper's disturbance and mu2 =
    2 / 0.5 instead of 27. The threshold, 30 ms, is about the geometric mean
    of 16.9 and 55 ms: a margin of 1.8 on both sides, 16 over the paper's
    runs. The peak ratio does not separate them (34 x mu2/2 at the crossings
    with 5 and 10 N m alike), nor the total time (it grows with the horizon).
    The sampled-data loop does not log the condition."""
    longest = max(end - start for start, end in violation["intervals"])
    return "brief" if longest <= BRIEF_VIOLATION_SECONDS else "sustained"


def ObserverConditionViolations(t: np.ndarray, ratio: np.ndarray) -> dict:
    """Where the logged `observer_condition` (|d delta_i / dt| / (mu2 / 2) on the
    motion with coordinate i sliding) exceeds 1, per coordinate i (a key "i" only
    for coordinates that violate it): "intervals" [[start, end], ...] (s, the
    crossings of 1 interpolated linearly between the logged steps), their
    "count", "total_time" and "longest_interval", the "peak_ratio" over the
    logged steps and the "kind", brief or sustained (`ObserverViolationKind`)."""
    violations = {}
    for i in range(ratio.shape[1]):
        excess = ratio[:, i] - 1.0
        above = excess > 0.0
        if not above.any():
            continue
        edges = np.flatnonzero(np.diff(above.astype(int)))
        starts = ([0] if above[0] else []) + [k + 1 for k in edges if above[k + 1]]
        ends = [k for k in edges if above[k]] + ([len(t) - 1] if above[-1] else [])
        intervals = [
            [_Crossing(t, excess, a - 1, a) if a > 0 else float(t[0]),
             _Crossing(t, excess, b, b + 1) if b < len(t) - 1 else float(t[-1])]
            for a, b in zip(starts, ends, strict=True)
        ]  # fmt: skip
        lengths = [end - start for start, end in intervals]
        violation = {
            "intervals": intervals,
            "count": len(intervals),
            "total_time": float(sum(lengths)),
            "longest_interval": float(max(lengths)),
            "peak_ratio": float(ratio[above, i].max()),
        }
        violation["kind"] = ObserverViolationKind(violation)
        violations[str(i)] = violation
    return violations


def SustainedViolations(violations: dict) -> dict:
    """The entries of `violations` (as `ObserverConditionViolations` gives
    them) whose kind is sustained."""
    return {i: v for i, v in violations.items() if v["kind"] == "sustained"}


def DescribeViolations(violations: dict) -> str:
    """One clause per coordinate of `violations`: "q2 for 0.004 s (3
    intervals, longest 0.0019 s), peak 88 x mu2/2"."""
    return "; ".join(
        f"q{i} for {v['total_time']:.2g} s ({v['count']} "
        f"interval{'s' if v['count'] > 1 else ''}, longest "
        f"{v['longest_interval']:.2g} s), peak {v['peak_ratio']:.3g} x mu2/2"
        for i, v in violations.items()
    )


def AnalyzeRun(
    t: np.ndarray,
    signals: dict[str, np.ndarray],
    integrals: dict | None = None,
) -> dict:
    """The metrics of one run from its logs: `t` (N,), `signals` with at least
    q, q_d, v, v_d, tau ((N, n) each; tau_applied, authority_exceeded, stuck
    and observer_condition if logged) and the TrackingMetrics `integrals`
    (IAE/ITAE, copied first; omitted if None)."""
    metrics = {key: list(value) for key, value in (integrals or {}).items()}
    q_e, v_e = signals["q"] - signals["q_d"], signals["v"] - signals["v_d"]
    for label, threshold in SETTLING_THRESHOLDS.items():
        metrics[f"settling_time_{label}"] = CalcSettlingTime(t, q_e, v_e, threshold)
    metrics["final_abs_q_error"] = np.abs(q_e[-1]).tolist()
    metrics["max_abs_tau"] = np.abs(signals["tau"]).max(axis=0).tolist()
    if "tau_applied" in signals:  # logged with an actuator model
        metrics["max_abs_tau_applied"] = (
            np.abs(signals["tau_applied"]).max(axis=0).tolist()
        )
    for flag in ("authority_exceeded", "stuck"):  # the bounded controller's reports
        if flag in signals:
            raised = (np.asarray(signals[flag]) > 0.0).any(axis=0)
            metrics[f"{flag}_coordinates"] = np.flatnonzero(raised).tolist()
    if "observer_condition" in signals:
        metrics["observer_condition_violations"] = ObserverConditionViolations(
            t, signals["observer_condition"]
        )
    return metrics


def AnalyzeContext(closed_loop, context: Context) -> dict:
    """`AnalyzeRun` of `closed_loop`'s logs and integrals in a simulated root
    `context`."""
    t, signals = ReadLogs(closed_loop, context)
    return AnalyzeRun(t, signals, ReadTrackingIntegrals(closed_loop, context))
