"""The event-driven loop's modes and its motion on the observer's sliding set
(`LoopSlidingMotion`): where the observer's transitions (observer_events.py)
meet the closed loop, whose lumped disturbance depends on deltahat through the
torque (filippov_solve.py) and whose law's arrivals follow the observer's
sliding (arrival_modes.py)."""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, InputPort, LeafSystem, State

from systems.event_driven import arrival_modes, observer_modes
from systems.event_driven.filippov_solve import (
    CalcDeltaRate,
    CalcSlidingRate,
    ClosedLoopLaw,
    FlowInputs,
    LoopInputs,
    LoopState,
    SolveAt,
)
from systems.event_driven.integration import ContextAccuracy, EventDrivenIntegration
from systems.event_driven.observer_events import SlidingEntry
from systems.event_driven.observer_modes import (
    ApplyTransition,
    CanSlide,
    ExitTransition,
    InitialObserverModes,
    ObserverErrors,
    OnSlidingSet,
    PassesBySlidingSet,
    ShortOfSlidingSet,
    SlidingRateLimit,
)
from systems.event_driven.plant_acceleration_model import (
    AffineAcceleration,
    AffineAccelerationRate,
)
from systems.nominal_terms import EvalFiniteInput
from systems.ports import DeclareTrackingInputs

__all__ = [
    "EventDrivenLoopModes",
    "ActiveLoopEvents",
    "LoopReadings",
    "LoopSlidingMotion",
]


@dataclasses.dataclass
class EventDrivenLoopModes:
    """The observer's modes (observer_modes.py), the law's arrival modes
    (arrival_modes.py) and the record of unresolved leaves."""

    observer: observer_modes.ObserverModes
    arrival: arrival_modes.ArrivalModes
    #: (time, coordinate) of every leave of the sliding set whose time the
    #: integration did not resolve (`LoopSlidingMotion.RecordUnresolved`).
    unresolved: tuple[tuple[float, int], ...] = ()

    @staticmethod
    def Initial(n: int) -> "EventDrivenLoopModes":
        return EventDrivenLoopModes(
            observer_modes.ObserverModes.AllFree(n),
            arrival_modes.ArrivalModes.AllMoving(n),
        )

    def Copy(self) -> "EventDrivenLoopModes":
        return EventDrivenLoopModes(
            self.observer.Copy(), self.arrival.Copy(), self.unresolved
        )

    def __deepcopy__(self, memo) -> "EventDrivenLoopModes":
        # Drake clones the abstract state at every step (Value.Clone is a
        # deepcopy): the same copy, without deepcopy's generic walk.
        return self.Copy()


def ActiveLoopEvents(
    modes: EventDrivenLoopModes,
) -> list[tuple[observer_modes.ObserverEvent | arrival_modes.ArrivalEvent, int]]:
    """The (event, coordinate) pairs whose witnesses are active in `modes`."""
    return [
        (event, i)
        for i in range(len(modes.observer.sliding))
        for event in observer_modes.ActiveObserverEvents(modes.observer, i)
        + arrival_modes.ActiveArrivalEvents(modes.arrival, i)
    ]


@dataclasses.dataclass
class LoopReadings:
    """The loop's input ports, and its input ports and state read at a context
    as the values the Filippov solve (filippov_solve.py) takes."""

    system: LeafSystem
    q: InputPort
    v: InputPort
    q_d: InputPort
    v_d: InputPort
    a_d: InputPort
    j_d: InputPort
    model: InputPort
    model_rate: InputPort

    @staticmethod
    def Declare(system: LeafSystem, n: int) -> "LoopReadings":
        """Declares the loop's input ports on `system`: q, v, q_d, v_d, a_d
        (`DeclareTrackingInputs`), j_d, acceleration_model and
        acceleration_model_rate."""
        tracking = DeclareTrackingInputs(system, n)
        j_d = system.DeclareVectorInputPort("j_d", n)
        zero = AffineAcceleration(np.zeros(n), np.eye(n))
        model = system.DeclareAbstractInputPort(
            "acceleration_model", AbstractValue.Make(zero)
        )
        model_rate = system.DeclareAbstractInputPort(
            "acceleration_model_rate",
            AbstractValue.Make(AffineAccelerationRate(zero, zero, 1.0)),
        )
        return LoopReadings(system, *tracking, j_d, model, model_rate)

    def Inputs(self, context: Context) -> LoopInputs:
        return LoopInputs(
            EvalFiniteInput(self.system, self.q, context),
            EvalFiniteInput(self.system, self.v, context),
            self.q_d.Eval(context),
            self.v_d.Eval(context),
            self.a_d.Eval(context),
            self.model.Eval(context),
        )

    def Flow(self, context: Context) -> FlowInputs:
        return FlowInputs(self.j_d.Eval(context), self.model_rate.Eval(context))

    def State(self, context: Context, x=None) -> LoopState:
        """The observer state at `context`, or `x` (an event's)."""
        if x is None:
            x = context.get_continuous_state_vector().value()
        n = len(x) // 2
        return LoopState(x[:n], x[n:])


class LoopSlidingMotion:
    """The motion on the sliding set of the loop, for `ObserverModeLogic`: a
    coordinate may slide when the equivalent sgn is admissible on the motion
    WITH it sliding (delta depends on deltahat through tau_c), its entries and
    exits change the law's arrival modes (its `arrival` logic), and every
    transition ends the sliding of the coordinates it made inadmissible
    (`LeaveInadmissible`). Its values are the Filippov solve's (filippov_solve.py,
    with the loop's `law`) at the inputs and state the loop's `readings` read,
    and d delta / dt along the flow from the loop's cache entry `delta_rate`; the
    modes are the loop's `EventDrivenLoopModes`."""

    def __init__(
        self,
        *,
        law: ClosedLoopLaw,
        settings: EventDrivenIntegration,
        readings: LoopReadings,
        delta_rate,
        arrival: arrival_modes.ArrivalModeLogic,
    ):
        self._law = law
        self._parameters = law.observer
        self._settings = settings
        self._readings = readings
        self.delta_rate = delta_rate
        self._arrival = arrival

    def Entry(
        self,
        context: Context,
        modes: EventDrivenLoopModes,
        errors: ObserverErrors,
        i: int,
    ) -> SlidingEntry:
        """The `SlidingEntry` of free coordinate i in `modes`."""
        vtilde, deltatilde = errors.vtilde, errors.deltatilde
        accuracy = ContextAccuracy(context)
        p, settings = self._parameters, self._settings
        on_set = OnSlidingSet(p, settings, vtilde, deltatilde, i, accuracy=accuracy)
        if not on_set:
            return SlidingEntry(False, None, errors)
        # Admissible with the rate of delta_i on the sliding motion, not the
        # free one: deltahat_i' changes from -sigma_i mu2 / 2 to the equivalent
        # value, and delta depends on deltahat through tau_c.
        rate = np.zeros(len(vtilde))
        r = self._readings
        rate[i], on_set_solution = CalcSlidingRate(
            self._law, r.Inputs(context), r.Flow(context), r.State(context), modes, i
        )
        if CanSlide(p, settings, vtilde, deltatilde, rate, i, accuracy=accuracy):
            return SlidingEntry(True, None, errors)
        if ShortOfSlidingSet(p, settings, modes.observer, vtilde, i,
                             accuracy=accuracy):  # fmt: skip
            # deltatilde_i passed zero before vtilde_i did: the free motion goes
            # on with the held sign, to the crossing.
            return SlidingEntry(False, None, errors)
        # On the sliding set where the equivalent sgn is not admissible (the
        # observer's condition fails): the exact solution touches the set and
        # leaves it at once, to the side -sgn(d delta_i / dt), unless it passes
        # by, which the integrator's vtilde_i cannot tell here.
        passes_by = PassesBySlidingSet(p, modes.observer.sign[i] * rate[i])
        return SlidingEntry(False, -np.sign(rate[i]), on_set_solution, passes_by)

    def RecordUnresolved(
        self, context: Context, modes: EventDrivenLoopModes, i: int
    ) -> EventDrivenLoopModes:
        """Coordinate i left the sliding set at a time the integration did not
        resolve (`SlidingEntry.unresolved`): recorded in the modes' `unresolved`,
        which `SimulateClosedLoop` reads to integrate the run again finer."""
        modes.unresolved = modes.unresolved + ((context.get_time(), i),)
        return modes

    def InitialRate(self, context: Context, errors: ObserverErrors) -> np.ndarray:
        """The rate of delta on the sliding motion of the coordinates on the
        sliding set."""
        n = len(errors.vtilde)
        modes = EventDrivenLoopModes.Initial(n)
        modes.observer = InitialObserverModes(
            self._parameters, errors.vtilde, errors.deltatilde, np.zeros(n)
        )
        return self._DeltaRate(context, modes, x=None)[1]

    def AfterEntry(
        self, context: Context, state: State, modes: EventDrivenLoopModes, i: int
    ) -> EventDrivenLoopModes:
        """Observer coordinate i started sliding: it may have arrived, and the
        entry changes the other sliding coordinates' rates."""
        modes.arrival = arrival_modes.ObserverEntryArrivalTransition(
            modes.arrival, i, within_bands=self._arrival.HasArrived(context, i)
        )
        self.LeaveInadmissible(context, state, modes)
        return modes

    def AfterExit(
        self, context: Context, state: State, modes: EventDrivenLoopModes, i: int
    ) -> EventDrivenLoopModes:
        """Observer coordinate i stopped sliding: an arrived coordinate departs,
        and the exit changes the other sliding coordinates' rates."""
        modes.arrival = arrival_modes.ObserverExitArrivalTransition(modes.arrival, i)
        self.LeaveInadmissible(context, state, modes)
        return modes

    def AfterSignChange(
        self, context: Context, state: State, modes: EventDrivenLoopModes, i: int
    ) -> EventDrivenLoopModes:
        """Free observer coordinate i's held sign changed (a crossing, or a touch
        of the sliding set left at once): deltahat_i' jumped by mu2, and with it,
        through tau_c, the rate of delta on the other sliding coordinates."""
        self.LeaveInadmissible(context, state, modes)
        return modes

    def AfterInitialize(
        self, context: Context, state: State, observer: observer_modes.ObserverModes
    ) -> EventDrivenLoopModes:
        """The loop's modes at the start, with the observer's `observer`: the
        error signs as the errors are, the sliding coordinates within the bands
        arrived."""
        n = len(observer.sliding)
        modes = EventDrivenLoopModes.Initial(n)
        modes.observer = observer
        arrival = self._arrival
        for i in range(n):
            modes.arrival = arrival_modes.SyncErrorSigns(
                modes.arrival, i, **arrival.ErrorSignInputs(context, i)
            )
            if modes.observer.sliding[i]:
                modes.arrival = arrival_modes.ObserverEntryArrivalTransition(
                    modes.arrival, i, within_bands=arrival.HasArrived(context, i)
                )
        self.LeaveInadmissible(context, state, modes)
        return modes

    def LeaveInadmissible(
        self, context: Context, state: State, modes: EventDrivenLoopModes
    ) -> None:
        """Ends the sliding of every coordinate whose equivalent sgn is outside
        [-1, 1] in `modes` (|d delta_i / dt| >= mu2 / 2 on the sliding motion),
        the largest violation first: each exit changes the others' rates. The
        Drake exit witnesses cannot do it, as they fire only on a sign change
        within a step, not on a violation already present when a mode starts."""
        limit = SlidingRateLimit(self._parameters)
        # The event's state: the coordinates that left have fresh values there.
        x = state.get_continuous_state().get_vector().value()
        while modes.observer.sliding.any():
            solution, rate = self._DeltaRate(context, modes, x)
            excess = np.where(modes.observer.sliding, np.abs(rate) - limit, -1.0)
            j = int(np.argmax(excess))
            if excess[j] < 0.0:
                return
            result = ExitTransition(modes.observer, j, delta_rate=rate)
            modes.arrival = arrival_modes.ObserverExitArrivalTransition(
                modes.arrival, j
            )
            modes.observer = ApplyTransition(state, j, result, solution)
            x = state.get_continuous_state().get_vector().value()

    def _DeltaRate(self, context: Context, modes: EventDrivenLoopModes, x):
        """The solution in `modes` (`SolveAt`) and d delta / dt along their flow
        (`CalcDeltaRate`), at the context's observer state or `x` (an event's)."""
        r, law = self._readings, self._law
        state = r.State(context, x)
        solution = SolveAt(law, r.Inputs(context), state, modes)
        rate = CalcDeltaRate(law, r.Inputs(context), r.Flow(context), state, modes,
                             solution)  # fmt: skip
        return solution, rate
