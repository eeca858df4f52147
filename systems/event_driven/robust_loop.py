"""`EventDrivenRobustLoop`: the robust fixed-time integrated controller (30) as
one hybrid LeafSystem whose modes make the integration of its closed loop exact
and cheap. It takes the simulated plant's acceleration map as an input: it is a
device for integrating the closed loop exactly, not a controller to deploy.

Same law as `RobustFixedTimeController` (the PD-like law (17) compensated by the
observer (27)), with two additions that change how the trajectory is integrated,
not what it is:

1. The observer's modes (observer_modes.py, declared by loop_events.py). While
   a coordinate slides the exact solution has deltahat_i = delta_i, where delta
   depends on the torque that deltahat itself produces; filippov_solve.py solves
   for the sliding components and gives the rate d delta / dt (for the exit
   test) along the flow.
2. The fixed-time law's arrival at zero (arrival_modes.py): with the observer
   sliding, (31) is (18) and each coordinate of the error reaches q_e,i = v_e,i
   = 0 in finite time, along a curve where the law is infinitely stiff (d/dv
   sig^1/2(v) -> inf). When both errors are within the arrival band the
   coordinate has arrived: the exact solution is zero from there on, so any law
   that vanishes at zero gives it; a linear law -(w^2 q_e + 2 w v_e) takes over,
   which only damps round-off and keeps the integration non-stiff. If the
   observer coordinate leaves sliding the law (17) resumes.

In a user's own diagram, `diagrams.composition.AddTrackingController` adds it
with the PlantAccelerationModel of the user's plant. Without the plant model,
`RobustFixedTimeController` gives the same solution under any Drake integrator,
at a much higher cost (its class docstring), or use the sampled-data
`SampledRobustFixedTimeController`.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    Context,
    ContinuousState,
    InputPort,
    LeafSystem,
    OutputPort,
    ValueProducer,
)

from systems.arguments import ObserverEstimateVector
from systems.event_driven.arrival_modes import ArrivalEvent, ArrivalModeLogic
from systems.event_driven.filippov_solve import (
    CalcDeltaRate,
    CalcLoopObserverDerivatives,
    CalcLoopObserverErrors,
    CalcObserverCondition,
    ClosedLoopLaw,
    FilippovSolution,
    SolutionKey,
    SolveAt,
)
from systems.event_driven.integration import (
    EventDrivenIntegration,
    ValidatedIntegration,
)
from systems.event_driven.loop_events import (
    ActiveLoopEvents,
    EventDrivenLoopModes,
    LoopReadings,
    LoopSlidingMotion,
)
from systems.event_driven.observer_events import ObserverModeLogic
from systems.event_driven.observer_modes import ObserverErrors, ObserverEvent
from systems.event_driven.witnesses import ModesSlot
from systems.fixed_time_laws import FixedTimeObserverParameters, FixedTimePDParameters
from systems.last_value import LastValue
from systems.reduced_model import ReducedModel
from systems.robust_arguments import ValidatedRobustArguments

__all__ = ["EventDrivenLoopModes", "EventDrivenRobustLoop"]


class EventDrivenRobustLoop(LeafSystem):
    """tau_c = tau(17) - M*(q) deltahat with the observer (27) inside, integrated
    event-driven (see the module docstring). The continuous state is the
    observer's [vhat_e; deltahat]; the abstract state holds the modes.

    Inputs q, v, q_d, v_d, a_d as for `FixedTimePDController`, the desired jerk
    j_d (d a_d / dt, for the sliding exit test only) and a
    `PlantAccelerationModel`'s acceleration_model(_rate). Outputs tau_c, deltahat
    and vhat_e (the Filippov values while sliding), the flags observer_sliding
    and arrived (1.0 or 0.0) and observer_condition (`CalcObserverCondition`:
    above 1 where coordinate i cannot slide; for a logger, it costs a central
    difference per free coordinate).

    .. pydrake_system::

        name: EventDrivenRobustLoop
        input_ports:
        - q
        - v
        - q_d
        - v_d
        - a_d
        - j_d
        - acceleration_model
        - acceleration_model_rate
        output_ports:
        - tau_c
        - deltahat
        - vhat_e
        - observer_sliding
        - arrived
        - observer_condition
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        pd_parameters: FixedTimePDParameters,
        observer_parameters: FixedTimeObserverParameters,
        integration: EventDrivenIntegration | None = None,
    ):
        super().__init__()
        self.set_name("event_driven_robust_loop")
        self._nominal, self._pd, self._observer = ValidatedRobustArguments(
            nominal, pd_parameters, observer_parameters
        )
        self._settings = ValidatedIntegration(integration)
        self._law = ClosedLoopLaw(
            nominal, self._pd, self._observer, self._settings.arrival_damping_rate
        )
        n = self._n = nominal.num_reduced()
        readings = self._readings = LoopReadings.Declare(self, n)
        self._model, self._model_rate = readings.model, readings.model_rate
        self.DeclareContinuousState(2 * n)
        self._modes = self.DeclareAbstractState(
            AbstractValue.Make(EventDrivenLoopModes.Initial(n))
        )
        self._DeclareCacheEntries()
        self._DeclareOutputs(n)
        self._DeclareEvents(n)

    def _DeclareCacheEntries(self) -> None:
        """The solution (filippov_solve.py), the rate of delta along the flow
        (central difference, modes held) and the observer's errors."""
        # Drake recomputes the solution at unchanged inputs about once per step
        # (`LastValue`: the recent keys cover the repeats of a witness isolation).
        self._last_solution = LastValue(8)
        r, state = self._readings, self.xc_ticket()
        inputs = [port.ticket() for port in (r.q, r.v, r.q_d, r.v_d, r.a_d, r.model)]
        self._solution = _DeclareValueCache(
            self, "solution (law, sliding components, torque)", self._Solution,
            *inputs, state, self.abstract_state_ticket(self._modes),
        )  # fmt: skip
        solution = self._solution.ticket()
        self._rate = _DeclareValueCache(
            self, "d delta / dt along the flow", self._DeltaRate,
            solution, r.j_d.ticket(), r.model_rate.ticket(),
        )  # fmt: skip
        self._errors = _DeclareValueCache(
            self, "observer errors (state, not outputs)", self._ObserverErrors,
            state, solution,
        )  # fmt: skip

    def _DeclareOutputs(self, n: int) -> None:
        modes, solution = self.abstract_state_ticket(self._modes), self._solution

        def Declare(name, value, *prerequisites):
            return self.DeclareVectorOutputPort(
                name,
                n,
                lambda context, output: output.SetFromVector(value(context)),
                prerequisites_of_calc=set(prerequisites),
            )

        self._tau_c = Declare(
            "tau_c", lambda context: solution.Eval(context).tau_c, solution.ticket()
        )
        self._deltahat = Declare(
            "deltahat",
            lambda context: solution.Eval(context).deltahat,
            solution.ticket(),
        )
        self._vhat_e = Declare(
            "vhat_e", self._VhatE, self.xc_ticket(), modes, solution.ticket()
        )

        def Flags(of):  # 1.0 where of(the modes) holds, else 0.0
            return lambda context: of(self.GetModes(context)).astype(float)

        Declare("observer_sliding", Flags(lambda m: m.observer.sliding), modes)
        Declare("arrived", Flags(lambda m: m.arrival.arrived), modes)
        Declare(
            "observer_condition", self._ObserverCondition, self._rate.ticket(), modes
        )

    def _DeclareEvents(self, n: int) -> None:
        """The observer's events (loop_events.py) and the law's arrival events
        (arrival_modes.py), each a guard and a handler applying its transition;
        the per-step checks of missed crossings, then of arrivals; the
        initialization event, which sets the modes the state starts in."""
        modes = int(self._modes)
        self._arrival_logic = ArrivalModeLogic(
            self, n=n, pd=self._pd, settings=self._settings,
            modes=ModesSlot(modes, "arrival"), solution=self._solution,
            a_d=self._readings.a_d,
        )  # fmt: skip
        motion = LoopSlidingMotion(
            law=self._law, settings=self._settings, readings=self._readings,
            delta_rate=self._rate, arrival=self._arrival_logic,
        )  # fmt: skip
        self._observer_logic = ObserverModeLogic(
            self, n=n, parameters=self._observer, settings=self._settings,
            modes=ModesSlot(modes, "observer"), errors=self._errors, motion=motion,
            name="",
        )  # fmt: skip
        self.DeclarePerStepUnrestrictedUpdateEvent(self._arrival_logic.CheckArrivals)
        self.DeclareInitializationUnrestrictedUpdateEvent(
            self._observer_logic.Initialize
        )

    # Accessors.

    def nominal(self) -> ReducedModel:
        return self._nominal

    def pd_parameters(self) -> FixedTimePDParameters:
        return self._pd

    def observer_parameters(self) -> FixedTimeObserverParameters:
        return self._observer

    def integration(self) -> EventDrivenIntegration:
        return self._settings

    def get_acceleration_model_input_port(self) -> InputPort:
        return self._model

    def get_acceleration_model_rate_input_port(self) -> InputPort:
        return self._model_rate

    def get_tau_c_output_port(self) -> OutputPort:
        return self._tau_c

    def get_deltahat_output_port(self) -> OutputPort:
        return self._deltahat

    def get_vhat_e_output_port(self) -> OutputPort:
        return self._vhat_e

    def GetModes(self, context: Context) -> EventDrivenLoopModes:
        return context.get_abstract_state(self._modes).get_value()

    def UnresolvedLeaves(self, context: Context) -> tuple[tuple[float, int], ...]:
        """(time, coordinate) of each leave of the sliding set, past the
        observer's condition, whose time the integration did not resolve so far
        (`SlidingEntry.unresolved`); empty within the condition."""
        return self.GetModes(context).unresolved

    def SetInitialEstimate(self, context: Context, *, vhat_e, deltahat) -> None:
        """Sets the observer state [vhat_e; deltahat] in `context` (this system's);
        the modes follow from it when the simulation initializes."""
        context.SetContinuousState(
            ObserverEstimateVector(self._n, vhat_e=vhat_e, deltahat=deltahat)
        )

    def ArrivalBands(self, context: Context) -> tuple[float, float]:
        """(position, velocity) bands of an arrival at the context's accuracy
        (`arrival_modes.ArrivalBands`)."""
        return self._arrival_logic.Bands(context)

    # Calculations.

    def _Solution(self, context: Context) -> FilippovSolution:
        inputs, state = self._readings.Inputs(context), self._readings.State(context)
        modes = self.GetModes(context)
        return self._last_solution.Get(
            SolutionKey(inputs, state, modes),
            lambda: SolveAt(self._law, inputs, state, modes),
        )

    def _DeltaRate(self, context: Context) -> np.ndarray:
        modes, solution = self.GetModes(context), self._solution.Eval(context)
        r = self._readings
        return CalcDeltaRate(self._law, r.Inputs(context), r.Flow(context),
                             r.State(context), modes, solution)  # fmt: skip

    def _ObserverErrors(self, context: Context) -> ObserverErrors:
        solution = self._solution.Eval(context)
        return CalcLoopObserverErrors(self._readings.State(context), solution)

    def _ObserverCondition(self, context: Context) -> np.ndarray:
        modes, rate = self.GetModes(context), self._rate.Eval(context)
        r = self._readings
        return CalcObserverCondition(self._law, r.Inputs(context), r.Flow(context),
                                     r.State(context), modes, rate)  # fmt: skip

    def _VhatE(self, context: Context) -> np.ndarray:
        sliding = self.GetModes(context).observer.sliding
        vhat_e = self._readings.State(context).vhat_e
        return np.where(sliding, self._solution.Eval(context).v_e, vhat_e)

    def DoCalcTimeDerivatives(
        self, context: Context, derivatives: ContinuousState
    ) -> None:
        observer = self.GetModes(context).observer
        if observer.sliding.all():  # the usual case once the observer has converged
            derivatives.get_mutable_vector().SetFromVector(np.zeros(2 * self._n))
            return
        solution, state = self._solution.Eval(context), self._readings.State(context)
        derivatives.get_mutable_vector().SetFromVector(
            CalcLoopObserverDerivatives(self._law, solution, state, observer)
        )

    # The events (declared by _DeclareEvents).

    def ActiveEvents(
        self, context: Context
    ) -> list[tuple[ObserverEvent | ArrivalEvent, int]]:
        """The (event, coordinate) pairs whose witnesses are active at `context`."""
        return ActiveLoopEvents(self.GetModes(context))

    def DoGetWitnessFunctions(self, context: Context):
        logic = {ObserverEvent: self._observer_logic, ArrivalEvent: self._arrival_logic}
        return [
            logic[type(event)].Witness(event, i)
            for event, i in self.ActiveEvents(context)
        ]


def _DeclareValueCache(system: LeafSystem, description: str, compute, *prerequisites):
    """Declares on `system` the cache entry of the value compute(context)."""
    return system.DeclareCacheEntry(
        description,
        ValueProducer(
            allocate=lambda: AbstractValue.Make(None),
            calc=lambda context, value: value.set_value(compute(context)),
        ),
        prerequisites_of_calc=set(prerequisites),
    )
