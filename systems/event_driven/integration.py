"""Settings of the event-driven integration (systems.event_driven): its
tolerances, the integrator accuracies it supports, and the accuracy it reads
from the context."""

import dataclasses

from systems.arguments import (
    IsFinitePositive,
    RequirePositiveFields,
    ValidatedArgument,
)

__all__ = [
    "EventDrivenIntegration",
    "LOOSEST_SUPPORTED_ACCURACY",
    "MAX_ARRIVAL_POSITION_BAND",
    "RequireSupportedAccuracy",
    "RefuseLooserThanSupported",
    "ContextAccuracy",
    "ValidatedIntegration",
]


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
      MAX_ARRIVAL_POSITION_BAND; see EventDrivenRobustLoop);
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
# gains: the stall estimate of `EventDrivenRobustLoop` grows as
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
    RefuseLooserThanSupported(
        accuracy,
        what=f"integrator accuracy {accuracy!r}",
        consequence="; the event-driven integration's tolerances and arrival bands "
        "scale with the accuracy, so a looser one would change the controller, not "
        f"only the integration error: use accuracy <= {LOOSEST_SUPPORTED_ACCURACY:g}",
    )
    return float(accuracy)


def RefuseLooserThanSupported(
    accuracy: float, *, what: str, consequence: str, study: str = ""
) -> None:
    """A ValueError if `accuracy` is looser than LOOSEST_SUPPORTED_ACCURACY:
    "<what> is looser than 0.001, the loosest accuracy the convergence
    study<study> checks<consequence>"."""
    if accuracy > LOOSEST_SUPPORTED_ACCURACY:
        raise ValueError(
            f"{what} is looser than {LOOSEST_SUPPORTED_ACCURACY:g}, the loosest "
            f"accuracy the convergence study{study} checks{consequence}"
        )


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


def ValidatedIntegration(
    integration: EventDrivenIntegration | None,
) -> EventDrivenIntegration:
    """The `integration` argument of an event-driven system, validated (the
    defaults if None)."""
    return ValidatedArgument(
        "integration", integration or EventDrivenIntegration(), EventDrivenIntegration
    )
