"""`ObserverModeLogic`: the observer's witness functions and events
(observer_modes.py) declared on a host LeafSystem, and the host side of their
transitions (apply, reset to the sliding set, initialize), written once for
`ExactSlidingDisturbanceObserver` and `EventDrivenRobustLoop`."""

import dataclasses

import numpy as np
from pydrake.systems.framework import (
    Context,
    EventStatus,
    LeafSystem,
    State,
)

from systems.event_driven.integration import ContextAccuracy, EventDrivenIntegration
from systems.event_driven.observer_modes import (
    ApplyTransition,
    ApproachTransition,
    ApproachWitness,
    CanSlide,
    CrossingTransition,
    CrossingWitness,
    EntryTolerance,
    ExitTransition,
    ExitWitness,
    HandledAtThisStepStart,
    InitialObserverModes,
    ObserverEvent,
    ObserverModes,
    ResetToSlidingSet,
)
from systems.event_driven.witnesses import MakeEventWitnesses
from systems.fixed_time_laws import FixedTimeObserverParameters

__all__ = ["ObserverModesSlot", "ObserverModeLogic"]


@dataclasses.dataclass(frozen=True)
class ObserverModesSlot:
    """Where a host keeps its ObserverModes: its abstract state `index`, or the
    field `part` of the value there (the loop keeps them with its law's)."""

    index: int
    part: str | None = None

    def Of(self, value) -> ObserverModes:
        return value if self.part is None else getattr(value, self.part)


class ObserverModeLogic:
    """The observer's mode logic declared on a LeafSystem `system`: for every
    coordinate i and every `ObserverEvent` one witness function, its guard and
    its handler, and a per-step event for the crossings no witness can see
    (`MissedCrossings`).

    The host passes what the guards and handlers read: where its modes are
    (`modes`, an ObserverModesSlot), its cache entry `errors` (ObserverErrors at
    a context) and `delta_rate` (an input port or cache entry: d delta / dt, for
    the exit guard); `name` prefixes its witnesses' names. The transitions are
    applied as the standalone observer
    does, sliding when `CanSlide` with `delta_rate`; a host whose delta depends
    on deltahat (the loop) overrides `EndOfFree`, `Exit` and `Initialize`."""

    def __init__(
        self,
        system: LeafSystem,
        *,
        n: int,
        parameters: FixedTimeObserverParameters,
        settings: EventDrivenIntegration,
        modes: ObserverModesSlot,
        errors,
        delta_rate,
        name: str,
    ):
        self._parameters = parameters
        self._settings = settings
        self._slot = modes
        self._errors = errors
        self._delta_rate = delta_rate
        guards = {
            ObserverEvent.CROSSING: self.CrossingGuard,
            ObserverEvent.APPROACH: self.ApproachGuard,
            ObserverEvent.EXIT: self.ExitGuard,
        }
        handlers = {
            ObserverEvent.CROSSING: self.OnCrossing,
            ObserverEvent.APPROACH: self.OnApproach,
            ObserverEvent.EXIT: self.Exit,
        }
        # Every witness is positive while its mode lasts.
        self._witnesses = MakeEventWitnesses(
            system, ObserverEvent, n, guards=guards, handlers=handlers, prefix=name
        )
        system.DeclarePerStepUnrestrictedUpdateEvent(self._OnMissedCrossings)

    def Witness(self, event: ObserverEvent, i: int):
        """The witness function of `event` for coordinate i."""
        return self._witnesses[event, i]

    def Modes(self, context: Context) -> ObserverModes:
        """The ObserverModes in force at `context`."""
        return self._slot.Of(context.get_abstract_state(self._slot.index).get_value())

    def StateModes(self, state: State) -> ObserverModes:
        """The ObserverModes of an event's `state` (with the changes of the
        events handled before it)."""
        return self._slot.Of(state.get_abstract_state(self._slot.index).get_value())

    # The guards.

    def CrossingGuard(self, context: Context, i: int) -> float:
        errors = self._errors.Eval(context)
        return CrossingWitness(self.Modes(context), errors.vtilde, errors.deltatilde, i)

    def ApproachGuard(self, context: Context, i: int) -> float:
        deltatilde = self._errors.Eval(context).deltatilde
        return ApproachWitness(
            self.Modes(context),
            deltatilde,
            i,
            entry_tolerance=EntryTolerance(
                self._parameters, self._settings, ContextAccuracy(context)
            ),
        )

    def ExitGuard(self, context: Context, i: int) -> float:
        return ExitWitness(self._parameters, self._delta_rate.Eval(context), i)

    # The handlers.

    def OnCrossing(self, context: Context, state: State, i: int):
        return self._OnEndOfFree(CrossingTransition, context, state, i)

    def OnApproach(self, context: Context, state: State, i: int):
        return self._OnEndOfFree(ApproachTransition, context, state, i)

    def _OnEndOfFree(self, transition, context: Context, state: State, i: int):
        # A witness event of a coordinate that the per-step check (run by Drake
        # before the witnessed events) already ended at this step start.
        if HandledAtThisStepStart(self.Modes(context), self.StateModes(state), i):
            return EventStatus.Succeeded()
        return self.EndOfFree(transition, context, state, i)

    def MissedCrossings(self, context: Context) -> list[int]:
        """The free coordinates whose `CrossingWitness` is already negative at
        `context`: vtilde_i is on the other side of the held sign with
        deltatilde_i not pointing back. A free mode starts with its witness
        positive, or zero on the sliding set (an exit, or a contact that leaves
        at once); a coarse step can carry vtilde_i across before the witness
        is ever positive, and Drake's witness, which fires only on a fall from
        positive, never sees that crossing: the coordinate would stay free, its
        sign held on the wrong side, deltahat_i drifting at mu2 / 2 (RK5 at
        1e-3 on case 3). Checked at every step start, so that such a crossing
        is handled one step late, as a crossing."""
        modes = self.Modes(context)
        free = np.flatnonzero(~modes.sliding)
        if free.size == 0:
            return []
        errors = self._errors.Eval(context)
        vtilde, deltatilde = errors.vtilde, errors.deltatilde
        return [
            int(i)
            for i in free
            if CrossingWitness(modes, vtilde, deltatilde, int(i)) < 0.0
        ]

    def _OnMissedCrossings(self, context: Context, state: State):
        missed = self.MissedCrossings(context)
        for i in missed:
            self.EndOfFree(CrossingTransition, context, state, i)
        return EventStatus.Succeeded() if missed else EventStatus.DidNothing()

    # The host side of the transitions (the standalone observer's).

    def SetModes(self, state: State, modes: ObserverModes):
        """Stores `modes` in an event's `state` (a host whose modes are a part of
        its abstract state overrides the handlers that call it)."""
        state.get_mutable_abstract_state(self._slot.index).set_value(modes)
        return EventStatus.Succeeded()

    def EndOfFree(self, transition, context: Context, state: State, i: int):
        """A crossing or an approach of free coordinate i (`transition`:
        `CrossingTransition` or `ApproachTransition`): slides if it can."""
        errors = self._errors.Eval(context)
        can_slide = CanSlide(
            self._parameters, self._settings, errors.vtilde, errors.deltatilde,
            self._delta_rate.Eval(context), i, accuracy=ContextAccuracy(context),
        )  # fmt: skip
        result = transition(
            self.StateModes(state),
            i,
            vtilde=errors.vtilde,
            deltatilde=errors.deltatilde,
            can_slide=can_slide,
        )
        return self.SetModes(state, ApplyTransition(state, i, result, errors))

    def Exit(self, context: Context, state: State, i: int):
        """Sliding coordinate i's equivalent sgn left [-1, 1] (`ExitTransition`)."""
        delta_rate = self._delta_rate.Eval(context)
        result = ExitTransition(self.StateModes(state), i, delta_rate=delta_rate)
        return self.SetModes(
            state, ApplyTransition(state, i, result, self._errors.Eval(context))
        )

    def InitialModes(self, context: Context, state: State, delta_rate) -> ObserverModes:
        """`InitialObserverModes` at `context` with `delta_rate` (the rate of delta
        on the sliding motion), the sliding coordinates' state reset to the
        sliding set."""
        errors = self._errors.Eval(context)
        modes = InitialObserverModes(
            self._parameters, errors.vtilde, errors.deltatilde, delta_rate
        )
        for i in np.flatnonzero(modes.sliding):
            ResetToSlidingSet(state, i, errors)
        return modes

    def Initialize(self, context: Context, state: State):
        """The initialization event's handler: the modes the state starts in."""
        modes = self.InitialModes(context, state, self._delta_rate.Eval(context))
        return self.SetModes(state, modes)
