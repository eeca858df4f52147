"""Event-driven integration of the discontinuous observer (27) and of the
fixed-time law's arrival at zero: the mode logic shared by
`FixedTimeDisturbanceObserver(exact_sliding=True)` and
`HybridRobustFixedTimeController`.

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

import copy
import dataclasses

import numpy as np

from systems.arguments import IsFinitePositive, RequirePositiveFields
from systems.fixed_time_laws import CalcObserverRates, FixedTimeObserverParameters


@dataclasses.dataclass
class EventDrivenIntegration:
    """Tolerances of the event-driven integration (their effect on the solution
    is bounded by them; the defaults are far below the studies' error levels).

    - entry_tolerance: |deltatilde_i| (rad/s^2) at which an arrival of the observer
      becomes sliding. It must stay above mu1 sqrt(round-off of vtilde) ~ 1e-7,
      where the arrival itself drowns in round-off; the exact solution would
      close the remaining gap within entry_tolerance / (mu2 / 2) seconds.
    - arrival_position_band: |q_e,i| (rad) within which a coordinate of the
      fixed-time law, with its observer coordinate sliding, has arrived at zero
      (or the accuracy's stall band, if larger, capped at
      MAX_ARRIVAL_POSITION_BAND; see HybridRobustFixedTimeController);
    - arrival_velocity_band: the largest |v_e,i| (rad/s) of such an arrival (or ten
      times the integrator accuracy, if larger: at most 1e-2 rad/s, the accuracy
      being at most LOOSEST_SUPPORTED_ACCURACY); a crossing of q_e,i with a larger
      |v_e,i| is a transversal crossing, not an arrival.
    - arrival_damping_rate: rate (1/s) of the linear law that holds an arrived
      coordinate; the exact solution there is zero, so it only damps round-off.
    - rate_time_step: time step (s) of the central difference that gives
      d delta / dt along the flow for the sliding exit test.
    """

    entry_tolerance: float = 1e-6
    arrival_position_band: float = 1e-10
    arrival_velocity_band: float = 1e-6
    arrival_damping_rate: float = 20.0
    rate_time_step: float = 1e-6

    def __post_init__(self):
        RequirePositiveFields(
            "EventDrivenIntegration",
            **{
                field.name: getattr(self, field.name)
                for field in dataclasses.fields(self)
            },
        )


# The loosest integrator accuracy the event-driven integration supports: the
# loosest the convergence study (studies/convergence.py) checks. The entry
# tolerance and the arrival bands scale with the accuracy (they must stay above
# its integration noise), so a looser accuracy would widen them until they change
# the controller (at 0.1 the velocity band is 1 rad/s), not only the integration
# error. At this accuracy, with the paper's gains, the bands are at most
# 2.5e-4 rad and 1e-2 rad/s and the entry tolerance 5.4e-4 rad/s^2.
LOOSEST_SUPPORTED_ACCURACY = 1e-3

# Upper bound (rad) of the accuracy-derived arrival position band, whatever the
# gains: the stall estimate of `HybridRobustFixedTimeController` grows as
# (k2 / k1)^(1 / alpha1) and would exceed a radian for k2 / k1 = 100. With the
# paper's gains it is below this bound at every supported accuracy (2.5e-4 rad
# at 1e-3), so the bound never changes their results.
MAX_ARRIVAL_POSITION_BAND = 1e-3


def RequireSupportedAccuracy(accuracy) -> float:
    """`accuracy` as a float if 0 < accuracy <= LOOSEST_SUPPORTED_ACCURACY, else
    a ValueError naming it."""
    if not IsFinitePositive(accuracy):
        raise ValueError(
            f"integrator accuracy {accuracy!r} must be a finite number > 0 (the "
            "event-driven integration isolates its witness functions to it)"
        )
    if accuracy > LOOSEST_SUPPORTED_ACCURACY:
        raise ValueError(
            f"integrator accuracy {accuracy!r} is looser than "
            f"{LOOSEST_SUPPORTED_ACCURACY:g}, the loosest accuracy the convergence "
            "study checks; the event-driven integration's tolerances and arrival "
            "bands scale with the accuracy, so a looser one would change the "
            f"controller, not only the integration error: use accuracy <= "
            f"{LOOSEST_SUPPORTED_ACCURACY:g}"
        )
    return float(accuracy)


def ContextAccuracy(context) -> float:
    """The accuracy the simulation integrates at, from the context (where Drake's
    Simulator also reads it to isolate witness zeros). The tolerances of the
    event-driven integration scale with it, so it is refused (ValueError) above
    LOOSEST_SUPPORTED_ACCURACY."""
    accuracy = context.get_accuracy()
    if accuracy is None:
        raise RuntimeError(
            "the context has no accuracy: call context.SetAccuracy(accuracy) on the "
            "simulator's context with the integrator's accuracy (Drake's Simulator "
            "needs it to isolate witness functions; SimulateClosedLoop does it)"
        )
    return RequireSupportedAccuracy(accuracy)


@dataclasses.dataclass
class ObserverModes:
    """Per-coordinate mode of the observer: sliding (bool) and held sign (+-1)."""

    sliding: np.ndarray
    sign: np.ndarray

    @staticmethod
    def AllFree(n: int) -> "ObserverModes":
        return ObserverModes(np.zeros(n, dtype=bool), np.ones(n))

    def Copy(self) -> "ObserverModes":
        return copy.deepcopy(self)


def ObserverEstimateVector(n: int, *, vhat_e, deltahat) -> np.ndarray:
    """[vhat_e; deltahat] as one vector, each checked to have shape (n,) and
    finite entries (a NaN would propagate through every later step)."""
    vhat_e, deltahat = np.asarray(vhat_e, float), np.asarray(deltahat, float)
    for name, value in (("vhat_e", vhat_e), ("deltahat", deltahat)):
        if value.shape != (n,):
            raise ValueError(f"{name} has shape {value.shape}, expected ({n},)")
        if not np.isfinite(value).all():
            raise ValueError(
                f"{name}={value.tolist()} must be finite (an initial estimate)"
            )
    return np.concatenate([vhat_e, deltahat])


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
        elif abs(delta_rate[i]) < 0.5 * p.mu2:
            modes.sliding[i] = True
        else:
            modes.sign[i] = -np.sign(delta_rate[i])
    return modes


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


def FreeTransition(
    kind: str,
    modes: ObserverModes,
    vtilde: np.ndarray,
    deltatilde: np.ndarray,
    i: int,
    *,
    can_slide: bool,
) -> str | None:
    """What a free coordinate's "crossing" or "approach" event does: "slide",
    "flip" (the held sign) or nothing.

    At vtilde_i = 0, vtilde_i' = deltatilde_i: a crossing is real (the sign flips)
    only if deltatilde_i points away from the held side. An approach that cannot
    slide because vtilde_i is off the sliding set flips the sign if vtilde_i is
    already on the other side (integration noise of the size of the accuracy can
    put it there), so that the held sign never points away from vtilde_i."""
    if can_slide:
        return "slide"
    away = modes.sign[i] * (deltatilde[i] if kind == "crossing" else vtilde[i])
    return "flip" if away < 0.0 else None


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
    return float(0.5 * p.mu2 - abs(delta_rate[i]))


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
    return bool(on_set and abs(delta_rate[i]) < 0.5 * p.mu2)
