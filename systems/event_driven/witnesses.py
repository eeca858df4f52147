"""`MakeEventWitnesses`: the witness functions of a mode logic, one per event
kind and coordinate, each with its guard and its handler; `ModesSlot`: where a
host keeps the modes its mode logics read and write."""

import dataclasses

from pydrake.systems.framework import (
    Context,
    EventStatus,
    LeafSystem,
    State,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

__all__ = ["ModesSlot", "MakeEventWitnesses"]


@dataclasses.dataclass(frozen=True)
class ModesSlot:
    """Where a host keeps its modes: its abstract state `index`, and the field
    `part` of the value there that a mode logic transitions (None: the whole
    value). The one way the mode logics read and write the modes."""

    index: int
    part: str | None = None

    def At(self, context: Context):
        """The whole modes in force at `context` (not to be changed)."""
        return context.get_abstract_state(self.index).get_value()

    def Get(self, state: State):
        """A copy of the whole modes of an event's `state` (with the changes of
        the events handled before it)."""
        return state.get_abstract_state(self.index).get_value().Copy()

    def Set(self, state: State, modes) -> EventStatus:
        """Stores the whole `modes` in an event's `state`."""
        state.get_mutable_abstract_state(self.index).set_value(modes)
        return EventStatus.Succeeded()

    def Part(self, modes):
        """The `part` of the whole `modes`."""
        return modes if self.part is None else getattr(modes, self.part)

    def WithPart(self, modes, part):
        """The whole `modes` with its `part` replaced by `part`."""
        if self.part is None:
            return part
        setattr(modes, self.part, part)
        return modes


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
