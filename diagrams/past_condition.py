"""Past the observer's condition: a run integrated again, finer, where the
event-driven loop could not resolve when a coordinate left the sliding set.

Past the condition an arrival of the observer can pass by the sliding set
(`systems.event_driven.observer_modes.PassesBySlidingSet`): vtilde_i is still
S^2 > 0 where deltatilde_i passes zero, and the exact solution crosses
2 S / mu1 later. Where S^2 is within the integrator's noise in vtilde_i (about
a tenth of its accuracy), the loop cannot tell that time, and leaving at once
moves deltahat_i by up to mu2 2 sqrt(noise) / mu1 (3e-3 at accuracy 1e-5): the
loop records such a leave (`EventDrivenRobustLoop.UnresolvedLeaves`) instead of
reporting a result it does not know to be exact. `Refine` then integrates the
whole run again at a hundredth of the accuracy (the noise, and so that error,
goes as the accuracy's square root), until a run has no unresolved leave, or
the change from the previous run says that its error is within the accuracy's
allowance (`EstimatedError`), or the accuracy reaches TIGHTEST_REFINED_ACCURACY;
a run still not within the allowance there is reported with a warning. The
result is the finest run, with what was done in its metrics
("past_condition_refinement") and one line on stderr. Within the condition no
leave is unresolved and nothing is integrated again.
"""

import dataclasses
import math
import sys
import warnings

import numpy as np

__all__ = [
    "REFINEMENT_FACTOR",
    "TIGHTEST_REFINED_ACCURACY",
    "RunDifference",
    "EstimatedError",
    "AllowedError",
    "Refine",
]

#: Each refinement integrates again at this fraction of the accuracy.
REFINEMENT_FACTOR = 0.01
#: The tightest accuracy a refinement goes to: the tightest the convergence
#: study (python -m studies.convergence) checks.
TIGHTEST_REFINED_ACCURACY = 1e-8


def RunDifference(coarse, fine) -> float:
    """The largest |q| or |v| difference of two results over the fine one's
    samples (the coarse one interpolated linearly)."""
    t = fine.t[fine.t <= coarse.t[-1]]
    largest = 0.0
    for signal in ("q", "v"):
        x = coarse[signal]
        at = np.column_stack(
            [np.interp(t, coarse.t, x[:, i]) for i in range(x.shape[1])]
        )
        largest = max(largest, float(np.abs(fine[signal][: len(t)] - at).max()))
    return largest


def EstimatedError(difference: float, coarse: float, fine: float) -> float:
    """The fine run's error estimated from its `difference` to the coarse one,
    the error going as the accuracy's square root (an unresolved leave's error
    does): difference / (sqrt(coarse / fine) - 1)."""
    return difference / (math.sqrt(coarse / fine) - 1.0)


def AllowedError(accuracy: float, result) -> float:
    """10 accuracy relative to the signals' size (at least 1): what
    `studies.verify` allows a run's integration to deviate by, beside the brute
    force's own error."""
    scale = max(1.0, float(np.abs(result["q"]).max()), float(np.abs(result["v"]).max()))
    return 10.0 * accuracy * scale


def _Round(accuracy: float, unresolved, **more) -> dict:
    first = min((t for t, _ in unresolved), default=None)
    return dict(
        accuracy=accuracy,
        unresolved_leaves=len(unresolved),
        coordinates=sorted({int(i) for _, i in unresolved}),
        first_unresolved_time=first,
        **more,
    )


def Refine(
    simulate, result, unresolved, *, accuracy: float, refine: bool = True,
    name: str = "run",
):  # fmt: skip
    """`result` (at `accuracy`, with its `unresolved` leaves) integrated again
    finer while needed (see the module's docstring); `simulate(accuracy)` gives
    (result, unresolved leaves) at an accuracy. Returns the finest result, its
    metrics with "past_condition_refinement": the configured and the final
    accuracy, each round, the final estimated error and the allowance, and
    whether the result is resolved (no unresolved leave left, or the estimate
    within the allowance). With `refine` False nothing is integrated again,
    and the unresolved leaves are reported with a warning."""
    rounds = [_Round(accuracy, unresolved)]
    allowed = AllowedError(accuracy, result)
    current, current_accuracy, estimate = result, accuracy, None
    wall = result.wall_seconds
    while (
        refine
        and unresolved
        and current.complete
        and current_accuracy > TIGHTEST_REFINED_ACCURACY
    ):
        finer = max(current_accuracy * REFINEMENT_FACTOR, TIGHTEST_REFINED_ACCURACY)
        refined, unresolved = simulate(finer)
        wall += refined.wall_seconds
        difference = RunDifference(current, refined)
        estimate = EstimatedError(difference, current_accuracy, finer)
        rounds.append(_Round(finer, unresolved, estimated_error=estimate))
        current, current_accuracy = refined, finer
        if estimate <= allowed:
            break
    resolved = not unresolved or (estimate is not None and estimate <= allowed)
    # The wall time of every integration the result took.
    current = dataclasses.replace(current, wall_seconds=wall)
    current.metrics["past_condition_refinement"] = dict(
        configured_accuracy=accuracy,
        accuracy=current_accuracy,
        rounds=rounds,
        estimated_error=estimate,
        allowed_error=allowed,
        resolved=bool(resolved),
    )
    _Report(current, refine=refine, name=name)
    return current


def _Report(result, *, refine: bool, name: str) -> None:
    """The refinement of `result` (its metrics' "past_condition_refinement") on
    stderr if resolved, else as a warning."""
    report = result.metrics["past_condition_refinement"]
    first, accuracy = report["rounds"][0], report["configured_accuracy"]
    estimate, allowed = report["estimated_error"], report["allowed_error"]
    what = (
        f"{name}: past the observer's condition, {first['unresolved_leaves']} leave(s) "
        f"of the sliding set (coordinates {first['coordinates']}, the first at t = "
        f"{first['first_unresolved_time']:.6g} s) passed it by closer than the "
        f"integrator resolves at accuracy {accuracy:g}"
    )
    if report["resolved"]:
        detail = (
            "no unresolved leave left"
            if report["rounds"][-1]["unresolved_leaves"] == 0
            else f"estimated error {estimate:.2g}, within {allowed:.2g}"
        )
        print(
            f"{what}; integrated again at accuracy {report['accuracy']:g} ({detail}): "
            "the result is that run's",
            file=sys.stderr,
            flush=True,
        )
        return
    reason = (
        "not integrated again: refine=False"
        if not refine
        else "the run stopped early"
        if not result.complete
        else f"at accuracy {report['accuracy']:g}, estimated error "
        f"{'unknown' if estimate is None else format(estimate, '.2g')}, "
        f"allowed {allowed:.2g}"
    )
    warnings.warn(
        f"{what}; not resolved ({reason}): the result may be off by the time of "
        "those leaves (see metrics['past_condition_refinement'])",
        stacklevel=4,
    )
