"""Event-driven integration of the discontinuous observer (27) and of the
observer's modes: the modes, guards and transitions shared by
`ExactSlidingDisturbanceObserver` and `EventDrivenRobustLoop` (declared on
them by observer_events.py).

Why: sgn(vtilde) in (27) jumps by mu2 at every zero crossing, and on the
sliding set {vtilde_i = 0, deltatilde_i = 0} the exact (Filippov) solution
switches infinitely fast. An error-controlled integrator resolves that by
collapsing its step to ~accuracy / mu2 and still leaves a biased, chattering
estimate. Instead, each coordinate i of the observer carries a mode:

- FREE with a held sign sigma_i in {-1, +1}: (27) with sgn(vtilde_i) replaced by
  sigma_i, a smooth vector field. Two witness functions end it:
  * the crossing of vtilde_i to the other side, with deltatilde_i pointing there
    too: the sign flips (near an arrival vtilde_i is far below the integrator's
    resolution, and deltatilde_i, not the noise in vtilde_i, decides the side);
  * the approach sigma_i deltatilde_i -> entry tolerance (with vtilde_i ~
    (deltatilde_i / mu1)^2, the observer's finite-time arrival): sliding starts.
    This cuts off the stiff tail of the arrival, whose remaining effect is below
    the tolerance.
- SLIDING: vtilde_i = 0 and deltahat_i = delta_i hold exactly; deltahat_i is the
  equivalent (Filippov) value supplied by whoever knows the true lumped
  disturbance delta (a test's source, or the plant model in the closed loop).
  It lasts while the equivalent value of sgn, -2 (d delta_i / dt) / mu2, stays in
  [-1, 1]: the witness mu2 / 2 - |d delta_i / dt| ends it, and the observer leaves
  with sigma_i = -sgn(d delta_i / dt) (the side vtilde_i then moves to).

Sliding needs deltatilde_i = 0: the sliding set of (28) has codimension two
(vtilde_i = deltatilde_i = 0), so it is entered only at the end of an arrival,
never at a mere crossing.
"""

import dataclasses
import enum

import numpy as np
from pydrake.systems.framework import State

from systems.event_driven.integration import (
    EventDrivenIntegration,
    RequireSupportedAccuracy,
)
from systems.fixed_time_laws import CalcObserverRates, FixedTimeObserverParameters

__all__ = [
    "ObserverModes",
    "ObserverErrors",
    "SlidingRateLimit",
    "CalcFreeObserverRates",
    "InitialObserverModes",
    "HandledAtThisStepStart",
    "CrossingWitness",
    "EntryTolerance",
    "ApproachWitness",
    "ExitWitness",
    "OnSlidingSet",
    "CanSlide",
    "ShortOfSlidingSet",
    "PassesBySlidingSet",
    "ObserverEvent",
    "ObserverTransition",
    "ActiveObserverEvents",
    "CrossingTransition",
    "ApproachTransition",
    "ExitTransition",
    "ResetToSlidingSet",
    "ApplyTransition",
]


@dataclasses.dataclass
class ObserverModes:
    """Per-coordinate mode of the observer: sliding (bool) and held sign (+-1)."""

    sliding: np.ndarray
    sign: np.ndarray

    @staticmethod
    def AllFree(n: int) -> "ObserverModes":
        return ObserverModes(np.zeros(n, dtype=bool), np.ones(n))

    def Copy(self) -> "ObserverModes":
        return ObserverModes(self.sliding.copy(), self.sign.copy())

    def __deepcopy__(self, memo) -> "ObserverModes":
        # Drake clones the abstract state holding the modes at every step:
        # copying the two arrays directly is the same copy, without deepcopy's
        # generic walk.
        return self.Copy()


@dataclasses.dataclass
class ObserverErrors:
    """(vtilde, deltatilde) of the observer state (not of its outputs) and the
    values v_e, delta it takes on the sliding set."""

    vtilde: np.ndarray
    deltatilde: np.ndarray
    v_e: np.ndarray
    delta: np.ndarray


def SlidingRateLimit(p: FixedTimeObserverParameters) -> float:
    """mu2 / 2: the largest |d delta_i / dt| a sliding coordinate i can follow,
    its equivalent sgn -2 (d delta_i / dt) / mu2 being in [-1, 1] (the
    observer's condition)."""
    return 0.5 * p.mu2


def CalcFreeObserverRates(
    p: FixedTimeObserverParameters,
    vtilde: np.ndarray,
    sign: np.ndarray,
    velocity_drift: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(vhat_e', deltahat') of (27) with sgn(vtilde) held at `sign`
    (`CalcObserverRates`); velocity_drift = M*^-1 (tau - C* v) + deltahat - a_d."""
    return CalcObserverRates(p, vtilde, velocity_drift, sign)


def InitialObserverModes(
    p: FixedTimeObserverParameters,
    vtilde: np.ndarray,
    deltatilde: np.ndarray,
    delta_rate: np.ndarray,
) -> ObserverModes:
    """Modes at the start: the side vtilde is on, or the side it moves to
    (vtilde' = deltatilde at vtilde = 0), or sliding when both vanish and the
    equivalent sgn is admissible."""
    n = len(vtilde)
    modes = ObserverModes.AllFree(n)
    for i in range(n):
        if vtilde[i] != 0.0:
            modes.sign[i] = np.sign(vtilde[i])
        elif deltatilde[i] != 0.0:
            modes.sign[i] = np.sign(deltatilde[i])
        elif abs(delta_rate[i]) < SlidingRateLimit(p):
            modes.sliding[i] = True
        else:
            modes.sign[i] = -np.sign(delta_rate[i])
    return modes


def HandledAtThisStepStart(
    context_modes: ObserverModes, state_modes: ObserverModes, i: int
) -> bool:
    """Whether free coordinate i's mode in an event's state (`state_modes`)
    already differs from the context's: an earlier handler at this step start
    (`ObserverModeLogic.MissedCrossings` of observer_events.py, which Drake runs
    before the witnessed events) has ended it, so a witness event of the same
    coordinate must not end it again."""
    return bool(
        state_modes.sliding[i] != context_modes.sliding[i]
        or state_modes.sign[i] != context_modes.sign[i]
    )


def CrossingWitness(
    modes: ObserverModes, vtilde: np.ndarray, deltatilde: np.ndarray, i: int
) -> float:
    """sigma_i vtilde_i + max(0, sigma_i deltatilde_i) (the second term in seconds
    times rad/s^2): reaches zero when vtilde_i crosses to the other side while
    vtilde_i' = deltatilde_i points there too (a true crossing). Near an arrival
    vtilde_i ~ (deltatilde_i / mu1)^2 is far below the integrator's resolution, so
    its sign alone is noise; the second term keeps that noise from triggering."""
    s = modes.sign[i]
    return float(s * vtilde[i] + max(0.0, s * deltatilde[i]))


def EntryTolerance(
    p: FixedTimeObserverParameters, settings: EventDrivenIntegration, accuracy: float
) -> float:
    """The entry tolerance, at least what deltatilde moves (at ~mu2 / 2) within
    the time to which Drake's Simulator isolates a witness zero (1% of the
    accuracy, in seconds).

    Its effect is bounded: at entry deltahat_i jumps to delta_i by at most the
    tolerance, a gap the exact solution closes within tolerance / (mu2 / 2)
    seconds, i.e. within 0.04 accuracy <= 4e-5 s at the accuracy-derived value
    (accuracy <= LOOSEST_SUPPORTED_ACCURACY, refused otherwise)."""
    accuracy = RequireSupportedAccuracy(accuracy)
    return max(settings.entry_tolerance, p.mu2 * 0.02 * accuracy)


def ApproachWitness(
    modes: ObserverModes, deltatilde: np.ndarray, i: int, *, entry_tolerance: float
) -> float:
    """sigma_i deltatilde_i - entry tolerance: during an arrival deltatilde_i has
    the held sign and decreases through the tolerance. (|deltatilde_i| - tolerance
    would not do: an integrator step can jump over the interval where it dips
    below zero.)"""
    return float(modes.sign[i] * deltatilde[i] - entry_tolerance)


def ExitWitness(
    p: FixedTimeObserverParameters, delta_rate: np.ndarray, i: int
) -> float:
    """mu2 / 2 - |d delta_i / dt|: positive while the equivalent sgn is in [-1, 1]."""
    return float(SlidingRateLimit(p) - abs(delta_rate[i]))


def OnSlidingSet(
    p: FixedTimeObserverParameters,
    settings: EventDrivenIntegration,
    vtilde: np.ndarray,
    deltatilde: np.ndarray,
    i: int,
    *,
    accuracy: float,
) -> bool:
    """Whether coordinate i is on the sliding set: deltatilde_i is within the
    entry tolerance and vtilde_i is zero as far as the integrator resolves it (an
    arrival has vtilde_i ~ (deltatilde_i / mu1)^2, far below the integrator's
    `accuracy`, so its computed value is integration noise of that size)."""
    tolerance = EntryTolerance(p, settings, accuracy)
    vtilde_zero = max(100.0 * (tolerance / p.mu1) ** 2, 100.0 * accuracy)
    return bool(abs(deltatilde[i]) <= tolerance and abs(vtilde[i]) <= vtilde_zero)


def CanSlide(
    p: FixedTimeObserverParameters,
    settings: EventDrivenIntegration,
    vtilde: np.ndarray,
    deltatilde: np.ndarray,
    delta_rate: np.ndarray,
    i: int,
    *,
    accuracy: float,
) -> bool:
    """Whether coordinate i may start sliding: it is on the sliding set
    (`OnSlidingSet`) and the equivalent sgn is admissible, |d delta_i / dt| <
    mu2 / 2, with `delta_rate` the rate of delta along the motion WITH coordinate
    i sliding (where delta depends on deltahat, the rate with it free differs)."""
    on_set = OnSlidingSet(p, settings, vtilde, deltatilde, i, accuracy=accuracy)
    return bool(on_set and abs(delta_rate[i]) < SlidingRateLimit(p))


def ShortOfSlidingSet(
    p: FixedTimeObserverParameters,
    settings: EventDrivenIntegration,
    modes: ObserverModes,
    vtilde: np.ndarray,
    i: int,
    *,
    accuracy: float,
) -> bool:
    """Whether free coordinate i's vtilde_i is still resolvably on the held side
    where deltatilde_i reaches the entry tolerance: delta_i moved faster than the
    observer follows (the condition fails), and the exact solution goes on with
    the held sign until vtilde_i crosses zero (`CrossingWitness`), about
    2 sqrt(sigma_i vtilde_i) / mu1 later, deltahat_i moving at mu2 / 2 until
    then. Leaving the set at once would flip deltahat_i' that much too early
    (1.9e-3 rad on q0 within a second). Resolvably: above both what that early
    leave moves deltahat_i by no more than the entry tolerance,
    (tolerance mu1 / mu2)^2, and the integrator's noise in vtilde_i (about a
    tenth of its accuracy: 6e-5 with RK5 at 1e-3 on case 3), below which the
    computed side means nothing."""
    tolerance = EntryTolerance(p, settings, accuracy)
    resolved = max((tolerance * p.mu1 / p.mu2) ** 2, 0.1 * accuracy)
    return bool(modes.sign[i] * vtilde[i] > resolved)


def PassesBySlidingSet(p: FixedTimeObserverParameters, held_rate: float) -> bool:
    """Whether an arrival of a free coordinate with held sign sigma passes by the
    sliding set rather than reaching it, `held_rate` = sigma d delta_i / dt being
    past the observer's condition (> mu2 / 2). Near the set, (27) is vtilde' =
    deltatilde - mu1 sig^1/2(vtilde), deltatilde' = -r with r = mu2 / 2 +
    sigma d delta_i / dt. Its arrivals along s = sqrt(sigma vtilde) = k tau,
    sigma deltatilde = r tau (tau the time left) need 2 k^2 - mu1 k + r = 0, which
    has a real root only for r <= mu1^2 / 8: below, an arrival from a crossing
    (s = 0) is drawn onto the attracting root and reaches both zeros together
    (leaving at once is exact); above, no arrival reaches the set, and vtilde_i
    is still sigma S^2 > 0 where deltatilde_i passes zero, S set by the whole
    arrival (down to integration noise, see `ShortOfSlidingSet`)."""
    return bool(0.5 * p.mu2 + held_rate > p.mu1**2 / 8.0)


# The events: each has one guard (a witness function, positive while the mode
# lasts) and one transition (a pure function of the modes and the numbers it needs).


class ObserverEvent(enum.Enum):
    """The events of observer coordinate i. A FREE coordinate ends at CROSSING
    (guard `CrossingWitness`, transition `CrossingTransition`) or APPROACH
    (`ApproachWitness`, `ApproachTransition`); a SLIDING one at EXIT
    (`ExitWitness`, `ExitTransition`)."""

    CROSSING = "crossing"
    APPROACH = "approach"
    EXIT = "exit"


@dataclasses.dataclass
class ObserverTransition:
    """The result of a transition of coordinate i: the new modes, and whether the
    state of coordinate i is to be put on the sliding set (its Filippov values)."""

    modes: ObserverModes
    reset_to_sliding_set: bool


def ActiveObserverEvents(modes: ObserverModes, i: int) -> tuple[ObserverEvent, ...]:
    """The events that can end coordinate i's mode."""
    if modes.sliding[i]:
        return (ObserverEvent.EXIT,)
    return (ObserverEvent.CROSSING, ObserverEvent.APPROACH)


def _EndOfFree(
    modes: ObserverModes, i: int, away: float, can_slide: bool, leave_sign
) -> ObserverTransition:
    new = modes.Copy()
    if leave_sign is not None:
        new.sign[i] = leave_sign
        return ObserverTransition(new, True)
    if can_slide:
        new.sliding[i] = True
        return ObserverTransition(new, True)
    if modes.sign[i] * away < 0.0:
        new.sign[i] = -new.sign[i]
    return ObserverTransition(new, False)


def CrossingTransition(
    modes: ObserverModes,
    i: int,
    *,
    vtilde: np.ndarray,
    deltatilde: np.ndarray,
    can_slide: bool,
    leave_sign: float | None = None,
) -> ObserverTransition:
    """Free coordinate i's vtilde_i crossed zero. It slides if it can (`CanSlide`,
    resetting its state to the sliding set). Otherwise, at vtilde_i = 0 with
    vtilde_i' = deltatilde_i, the crossing is real (the held sign flips) only if
    deltatilde_i points away from the held side.

    `leave_sign` (None unless given): coordinate i is on the sliding set where
    the equivalent sgn is not admissible, so the exact solution touches the set
    and leaves it at once to that side; the sign is set to it and the state reset
    to the set (leaving from the set itself, not from the integrator's noise in
    vtilde_i, keeps the crossing that follows exact)."""
    return _EndOfFree(modes, i, deltatilde[i], can_slide, leave_sign)


def ApproachTransition(
    modes: ObserverModes,
    i: int,
    *,
    vtilde: np.ndarray,
    deltatilde: np.ndarray,
    can_slide: bool,
    leave_sign: float | None = None,
) -> ObserverTransition:
    """Free coordinate i's sigma_i deltatilde_i fell to the entry tolerance. It
    slides if it can (`CanSlide`). An approach that cannot slide because vtilde_i
    is off the sliding set flips the sign if vtilde_i is already on the other
    side (integration noise of the size of the accuracy can put it there), so
    that the held sign never points away from vtilde_i. `leave_sign` as for
    `CrossingTransition`."""
    return _EndOfFree(modes, i, vtilde[i], can_slide, leave_sign)


def ExitTransition(
    modes: ObserverModes, i: int, *, delta_rate: np.ndarray
) -> ObserverTransition:
    """Sliding coordinate i's equivalent sgn left [-1, 1]: it is free again, with
    the sign -sgn(d delta_i / dt) (the side vtilde_i moves to), its state reset
    to the sliding set it leaves."""
    new = modes.Copy()
    new.sliding[i] = False
    new.sign[i] = -np.sign(delta_rate[i])
    return ObserverTransition(new, True)


def ResetToSlidingSet(state: State, i: int, values) -> None:
    """Writes coordinate i's sliding-set values (vhat_e,i = v_e,i, deltahat_i =
    delta_i, from `values`' v_e and delta) into the observer state [vhat_e;
    deltahat] of an event's `state`."""
    x = state.get_mutable_continuous_state().get_mutable_vector()
    x.SetAtIndex(i, values.v_e[i])
    x.SetAtIndex(len(values.v_e) + i, values.delta[i])


def ApplyTransition(
    state: State, i: int, transition: ObserverTransition, values
) -> ObserverModes:
    """Applies `transition` of coordinate i to the observer state of an event's
    `state` (`ResetToSlidingSet` with `values` if it asks for it) and returns its
    modes, for the host to store."""
    if transition.reset_to_sliding_set:
        ResetToSlidingSet(state, i, values)
    return transition.modes
