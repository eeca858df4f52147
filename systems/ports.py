"""Port and event declarations that several systems share."""

from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import (
    Context,
    DiscreteStateIndex,
    EventStatus,
    InputPort,
    LeafSystem,
)

__all__ = ["TRACKING_INPUTS", "DeclareTrackingInputs", "DeclareSampledState"]

#: The inputs of every tracking controller: the measured reduced state and the
#: desired trajectory with its first two derivatives.
TRACKING_INPUTS = ("q", "v", "q_d", "v_d", "a_d")


def DeclareTrackingInputs(system: LeafSystem, size: int) -> tuple[InputPort, ...]:
    """Declares on `system` the vector inputs q, v, q_d, v_d, a_d (each of
    `size`, in that order); returns them in that order."""
    return tuple(system.DeclareVectorInputPort(name, size) for name in TRACKING_INPUTS)


def DeclareSampledState(
    system: LeafSystem,
    *,
    size: int,
    period: float,
    initial: Callable[[Context], np.ndarray],
    update: Callable[[Context, np.ndarray], np.ndarray],
) -> DiscreteStateIndex:
    """Declares on `system` a discrete state vector of `size` entries that
    `initial(context)` sets at initialization and `update(context, values)`
    replaces at every sampling instant t = period, 2 period, ... (`values`: the
    state before the update, not to be modified); returns its index."""
    state = system.DeclareDiscreteState(size)

    def Initialize(context, discrete_state):
        discrete_state.set_value(int(state), initial(context))
        return EventStatus.Succeeded()

    def Sample(context, discrete_state):
        values = context.get_discrete_state(state).value()
        discrete_state.set_value(int(state), update(context, values))
        return EventStatus.Succeeded()

    system.DeclareInitializationDiscreteUpdateEvent(Initialize)
    system.DeclarePeriodicDiscreteUpdateEvent(period, period, Sample)
    return state
