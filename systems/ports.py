"""Port declarations that several systems share."""

from pydrake.systems.framework import InputPort, LeafSystem

__all__ = ["TRACKING_INPUTS", "DeclareTrackingInputs"]

#: The inputs of every tracking controller: the measured reduced state and the
#: desired trajectory with its first two derivatives.
TRACKING_INPUTS = ("q", "v", "q_d", "v_d", "a_d")


def DeclareTrackingInputs(system: LeafSystem, size: int) -> tuple[InputPort, ...]:
    """Declares on `system` the vector inputs q, v, q_d, v_d, a_d (each of
    `size`, in that order); returns them in that order."""
    return tuple(system.DeclareVectorInputPort(name, size) for name in TRACKING_INPUTS)
