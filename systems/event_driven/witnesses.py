"""`MakeEventWitnesses`: the witness functions of a mode logic, one per event
kind and coordinate, each with its guard and its handler."""

from pydrake.systems.framework import (
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

__all__ = ["MakeEventWitnesses"]


def MakeEventWitnesses(
    system: LeafSystem,
    events,
    n: int,
    *,
    guards: dict,
    handlers: dict,
    directions: dict | None = None,
    prefix: str = "",
) -> dict:
    """{(event, i): witness function of `system`} for every member `event` of
    the Enum `events` and every coordinate i < n, named "<prefix><event.value>
    <i>": its value is guards[event](context, i) and its unrestricted update
    handlers[event](context, state, i). Its direction is directions[event], by
    default a fall through zero (the guard is positive while the mode lasts)."""
    falls = WitnessFunctionDirection.kPositiveThenNonPositive
    witnesses = {}
    for event in events:
        for i in range(n):
            witnesses[event, i] = system.MakeWitnessFunction(
                f"{prefix}{event.value} {i}",
                (directions or {}).get(event, falls),
                lambda context, guard=guards[event], i=i: guard(context, i),
                UnrestrictedUpdateEvent(
                    lambda context, _, state, handler=handlers[event], i=i: handler(
                        context, state, i
                    )
                ),
            )
    return witnesses
