"""`ObserverModeLogic`: the observer's witness functions and events
(observer_modes.py) declared on a host LeafSystem, and the host side of their
transitions (apply, reset to the sliding set, initialize), written once for
`ExactSlidingDisturbanceObserver` and `EventDrivenRobustLoop`. What differs
between the hosts, the motion on the sliding set, is the `motion` a host passes:
`GivenDisturbanceMotion` here, `LoopSlidingMotion` (loop_events.py) on the loop."""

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
    ObserverErrors,
    ObserverEvent,
    ObserverModes,
    ResetToSlidingSet,
)
from systems.event_driven.witnesses import MakeEventWitnesses, ModesSlot
from systems.fixed_time_laws import FixedTimeObserverParameters

__all__ = ["SlidingEntry", "GivenDisturbanceMotion", "ObserverModeLogic"]


@dataclasses.dataclass(frozen=True)
class SlidingEntry:
    """The values that decide how free coordinate i's mode ends at a crossing or
    an approach (`CrossingTransition`, `ApproachTransition`): whether it may
    slide (`can_slide`), the side it leaves the sliding set to at once where it
    is on the set but may not slide (`leave_sign`, None otherwise), and the
    sliding-set values (v_e, delta) its state is reset to (`values`), and
    whether that leave is unresolved (`unresolved`): the exact solution passes
    by the set (`PassesBySlidingSet`) and vtilde_i is within the integrator's
    noise, so the leave's time is not known to better than 2 sqrt(noise) / mu1."""

    can_slide: bool
    leave_sign: float | None
    values: object
    unresolved: bool = False


class GivenDisturbanceMotion:
    """The motion on the sliding set of an observer given the true lumped
    disturbance and its rate (input port `delta_rate`): delta does not depend on
    the observer, so a coordinate may slide where `CanSlide` with `delta_rate`,
    and a transition changes no other mode."""

    def __init__(
        self,
        parameters: FixedTimeObserverParameters,
        settings: EventDrivenIntegration,
        delta_rate,
    ):
        self._parameters = parameters
        self._settings = settings
        self.delta_rate = delta_rate

    def Entry(
        self, context: Context, modes, errors: ObserverErrors, i: int
    ) -> SlidingEntry:
        can_slide = CanSlide(
            self._parameters, self._settings, errors.vtilde, errors.deltatilde,
            self.delta_rate.Eval(context), i, accuracy=ContextAccuracy(context),
        )  # fmt: skip
        return SlidingEntry(can_slide, None, errors)

    def InitialRate(self, context: Context, errors: ObserverErrors) -> np.ndarray:
        return self.delta_rate.Eval(context)

    def AfterEntry(self, context: Context, state: State, modes, i: int):
        return modes

    def AfterExit(self, context: Context, state: State, modes, i: int):
        return modes

    def AfterSignChange(self, context: Context, state: State, modes, i: int):
        return modes

    def AfterInitialize(self, context: Context, state: State, observer):
        return observer


class ObserverModeLogic:
    """The observer's mode logic declared on a LeafSystem `system`: for every
    coordinate i and every `ObserverEvent` one witness function, its guard and
    its handler, and a per-step event for the crossings no witness can see
    (`MissedCrossings`).

    The host passes what the guards and handlers read: where its modes are
    (`modes`, a ModesSlot whose `part` is the ObserverModes), its cache entry
    `errors` (ObserverErrors at a context) and the `motion` on the sliding set,
    which gives the values a handler's decision needs: `delta_rate` (an input
    port or cache entry: d delta / dt along the flow, for the exit), the
    `SlidingEntry` of an end of free mode (`Entry`) and the rate at the start
    (`InitialRate`); and the changes a transition brings to the host's other
    modes (`AfterEntry`, `AfterExit`, `AfterInitialize`). `name` prefixes its
    witnesses' names."""

    def __init__(
        self,
        system: LeafSystem,
        *,
        n: int,
        parameters: FixedTimeObserverParameters,
        settings: EventDrivenIntegration,
        modes: ModesSlot,
        errors,
        motion,
        name: str,
    ):
        self._parameters = parameters
        self._settings = settings
        self._slot = modes
        self._errors = errors
        self._motion = motion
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
        return self._slot.Part(self._slot.At(context))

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
        return ExitWitness(self._parameters, self._motion.delta_rate.Eval(context), i)

    # The handlers.

    def OnCrossing(self, context: Context, state: State, i: int):
        return self._OnEndOfFree(CrossingTransition, context, state, i)

    def OnApproach(self, context: Context, state: State, i: int):
        return self._OnEndOfFree(ApproachTransition, context, state, i)

    def _OnEndOfFree(self, transition, context: Context, state: State, i: int):
        # A witness event of a coordinate that the per-step check (run by Drake
        # before the witnessed events) already ended at this step start.
        state_modes = self._slot.Part(self._slot.Get(state))
        if HandledAtThisStepStart(self.Modes(context), state_modes, i):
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

    # The host side of the transitions.

    def EndOfFree(self, transition, context: Context, state: State, i: int):
        """A crossing or an approach of free coordinate i (`transition`:
        `CrossingTransition` or `ApproachTransition`): slides if it can
        (the motion's `SlidingEntry`)."""
        modes = self._slot.Get(state)
        held_sign = self._slot.Part(modes).sign[i]
        errors = self._errors.Eval(context)
        entry = self._motion.Entry(context, modes, errors, i)
        result = transition(
            self._slot.Part(modes),
            i,
            vtilde=errors.vtilde,
            deltatilde=errors.deltatilde,
            can_slide=entry.can_slide,
            leave_sign=entry.leave_sign,
        )
        observer = ApplyTransition(state, i, result, entry.values)
        modes = self._slot.WithPart(modes, observer)
        if entry.unresolved:
            modes = self._motion.RecordUnresolved(context, modes, i)
        if entry.leave_sign is None and result.reset_to_sliding_set:
            # Coordinate i slides.
            modes = self._motion.AfterEntry(context, state, modes, i)
        elif observer.sign[i] != held_sign or result.reset_to_sliding_set:
            # deltahat_i' changed side: other coordinates' rates may have too.
            modes = self._motion.AfterSignChange(context, state, modes, i)
        return self._slot.Set(state, modes)

    def Exit(self, context: Context, state: State, i: int):
        """Sliding coordinate i's equivalent sgn left [-1, 1] (`ExitTransition`)."""
        modes = self._slot.Get(state)
        delta_rate = self._motion.delta_rate.Eval(context)
        result = ExitTransition(self._slot.Part(modes), i, delta_rate=delta_rate)
        observer = ApplyTransition(state, i, result, self._errors.Eval(context))
        modes = self._slot.WithPart(modes, observer)
        return self._slot.Set(state, self._motion.AfterExit(context, state, modes, i))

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
        rate = self._motion.InitialRate(context, self._errors.Eval(context))
        observer = self.InitialModes(context, state, rate)
        return self._slot.Set(
            state, self._motion.AfterInitialize(context, state, observer)
        )
