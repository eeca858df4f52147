"""What a Monte Carlo row says of its run: the status (ok, failed, diverged)
with its reason, the settling times, errors, torques and the observer's
convergence time (RunMetrics); and the monitor that stops a diverging run
(DivergenceMonitor)."""

import numpy as np

from studies.beyond.monte_carlo.configuration import N, StudyConfig

__all__ = [
    "MovingAverage",
    "ObserverConvergenceTime",
    "RunMetrics",
    "DivergenceMonitor",
]


def MovingAverage(t, x, window: float) -> np.ndarray:
    """The mean of x (N, n) over [t - window, t] (from t[0] at the start),
    trapezoidal, at each sample time t (N,) (any spacing)."""
    t = np.asarray(t, float)
    x = np.asarray(x, float).reshape(len(t), -1)
    steps = np.diff(t)[:, None] * 0.5 * (x[1:] + x[:-1])
    integral = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(steps, axis=0)])
    start = np.maximum(t - window, t[0])
    before = np.column_stack(
        [np.interp(start, t, integral[:, i]) for i in range(x.shape[1])]
    )
    span = (t - start)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(span > 0, (integral - before) / np.where(span > 0, span, 1), x)


def ObserverConvergenceTime(
    t, delta, deltahat, tolerance: float, *, window: float = 0.0
) -> float | None:
    """The first time after which max_i |deltahat_i - delta_i| (averaged over
    the last `window` s: a sampled observer chatters around delta) stays <=
    `tolerance` at the logged samples: t[0] if it always is, None if it is
    above at the last sample (or not finite)."""
    error = np.asarray(deltahat, float) - np.asarray(delta, float)
    if window > 0:
        error = MovingAverage(t, error, window)
    error = np.max(np.abs(error), axis=1)
    above = np.flatnonzero(~(error <= tolerance))  # NaN counts as above
    if len(above) == 0:
        return float(t[0])
    k = above[-1]
    return None if k == len(t) - 1 else float(t[k + 1])


def _Status(result, final, finite: bool, bound: float, diverged) -> tuple[str, str]:
    """(status, reason) of a run whose final max |q_e| is `final`."""
    if diverged is not None:
        return "diverged", diverged
    if not result.complete:
        return "failed", f"wall limit: {result.stopped}"
    if not finite:
        return "diverged", "non-finite state"
    if final > bound:
        return "diverged", f"final max |q_e| = {final:.3g} rad > {bound:g}"
    return "ok", ""


def _Torques(m: dict, applied) -> dict:
    """The peak torques commanded and (logged when actuator or fault options
    are on; None: the commanded one) applied, overall and per coordinate."""
    return {
        "max_abs_tau": float(max(m["max_abs_tau"])),
        **{f"max_abs_tau_{i}": float(v) for i, v in enumerate(m["max_abs_tau"])},
        "max_abs_tau_applied": (
            float(np.max(np.abs(applied))) if applied is not None else None
        ),
        **{
            f"max_abs_tau_applied_{i}": (
                float(np.max(np.abs(applied[:, i]))) if applied is not None else None
            )
            for i in range(N)
        },
    }


def RunMetrics(result, config: StudyConfig, diverged: str | None = None) -> dict:
    """The row's metrics of `result`; `diverged` is DivergenceMonitor's reason
    for stopping the run (None: it ran to its end or hit the wall limit)."""
    m = result.metrics
    signals = result.signals
    q_e = signals["q"] - signals["q_d"]
    finite = bool(np.isfinite(signals["q"]).all() and np.isfinite(signals["v"]).all())
    final = float(np.max(np.abs(q_e[-1]))) if finite else None
    bound = config.sections["metrics"]["divergence_bound"]
    status, reason = _Status(result, final, finite, bound, diverged)
    violations = m.get("observer_condition_violations")
    return {
        "status": status,
        "reason": reason,
        "settled": status == "ok" and m["settling_time_1e-3"] is not None,
        "settling_time_1e-3": m["settling_time_1e-3"],
        "settling_time_1e-4": m["settling_time_1e-4"],
        "iae_q": float(sum(m["iae_q"])) if "iae_q" in m else None,
        "itae_q": float(sum(m["itae_q"])) if "itae_q" in m else None,
        "iae_v": float(sum(m["iae_v"])) if "iae_v" in m else None,
        **_Torques(m, signals.get("tau_applied")),
        "final_error": final,
        # None for a controller without an observer (the sliding mode).
        "observer_convergence_time": ObserverConvergenceTime(
            result.t,
            signals["delta"],
            signals["deltahat"],
            config.sections["metrics"]["observer_tolerance"],
            window=config.sections["metrics"]["observer_window"],
        )
        if "deltahat" in signals
        else None,
        # Logged by the event-driven loop only (None: not checked).
        "observer_condition_violation_time": (
            None
            if violations is None
            else float(sum(v["total_time"] for v in violations.values()))
        ),
        "simulated_seconds": float(result.t[-1] - result.t[0]),
        "steps": result.integrator["steps"],
        **_BoundedReports(result.t, signals),
    }


def _BoundedReports(t, signals) -> dict:
    """What the bounded robust controller reports (None for the others): the
    coordinate it reported stuck first (-1: none) and when, the final max
    |q_e| over the other coordinates (the ones it still controls), and the
    fraction of the logged samples at which its limits could not hold the
    disturbance."""
    if "stuck" not in signals:
        return {"stuck_reported": None, "stuck_report_time": None,
                "final_error_others": None,
                "authority_exceeded_fraction": None}  # fmt: skip
    stuck = np.asarray(signals["stuck"]) > 0.0
    first = int(np.argmax(stuck.any(axis=1))) if stuck.any() else None
    coordinate = int(np.argmax(stuck[first])) if first is not None else -1
    q_e = np.abs(np.asarray(signals["q"][-1]) - np.asarray(signals["q_d"][-1]))
    exceeded = np.asarray(signals["authority_exceeded"]) > 0.0
    return {
        "stuck_reported": coordinate,
        "stuck_report_time": float(t[first]) if first is not None else None,
        # Over the coordinates never reported stuck (None: none such, or no
        # report).
        "final_error_others": (
            float(q_e[~stuck[-1]].max())
            if coordinate >= 0 and not stuck[-1].all()
            else None
        ),
        "authority_exceeded_fraction": float(exceeded.any(axis=1).mean()),
    }


class DivergenceMonitor:
    """The Simulator monitor of one run: stops it at the first step where
    max_i |q_e,i| exceeds `bound` (rad) or q is not finite (`reason` then says
    where), and at the wall limit (studies.engine.simulation.ProgressReporter).
    A diverging run would otherwise go on to its horizon at many times a
    settling run's cost (up to 25 times in a 200-run study), saying nothing
    more."""

    def __init__(self, closed_loop, *, bound: float, duration: float, max_wall):
        from studies.engine.simulation import ProgressReporter

        self._bound = bound
        self._progress = ProgressReporter(
            "run", duration, enabled=False, max_wall=max_wall
        )
        self._q, self._q_d = closed_loop.ports["q"], closed_loop.ports["q_d"]
        self.reason = None

    def _Eval(self, port, context) -> np.ndarray:
        return port.Eval(port.get_system().GetMyContextFromRoot(context))

    def __call__(self, context):
        from pydrake.systems.framework import EventStatus

        q_e = self._Eval(self._q, context) - self._Eval(self._q_d, context)
        size = float(np.max(np.abs(q_e)))
        if not size <= self._bound:  # NaN included
            self.reason = (
                f"max |q_e| = {size:.3g} rad > {self._bound:g} at "
                f"t = {context.get_time():.4g} s (stopped there)"
            )
            return EventStatus.ReachedTermination(None, self.reason)
        return self._progress(context)
