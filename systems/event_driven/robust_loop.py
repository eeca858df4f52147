"""`EventDrivenRobustLoop`: the robust fixed-time integrated controller (30) as
one hybrid LeafSystem whose modes make the integration of its closed loop exact
and cheap. It takes the simulated plant's acceleration map as an input: it is a
device for integrating the closed loop exactly, not a controller to deploy.

Same law as `RobustFixedTimeController` (the PD-like law (17) compensated by the
observer (27)), with two additions that change how the trajectory is integrated,
not what it is:

1. The observer's modes (observer_modes.py). While a coordinate slides the
   exact solution has deltahat_i = delta_i, where delta depends on the torque
   that deltahat itself produces: with tau_c = tau - M* deltahat and the plant's
   vdot = a0 + K tau_c (`PlantAccelerationModel`),

       delta = c + (I - G) deltahat,   G = K M*,   c = a0 + K tau - (u + a_d),

   so the sliding components S solve G_SS deltahat_S = c_S - G_SF deltahat_F.
   Their rate d delta / dt (for the exit test) is a central difference along the
   flow.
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

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    ContinuousState,
    EventStatus,
    InputPort,
    LeafSystem,
    OutputPort,
    State,
    ValueProducer,
)

from systems.arguments import ObserverEstimateVector, ValidatedArgument
from systems.event_driven import arrival_modes, observer_modes
from systems.event_driven.arrival_modes import ArrivalEvent
from systems.event_driven.integration import (
    ContextAccuracy,
    EventDrivenIntegration,
    ValidatedIntegration,
)
from systems.event_driven.observer_modes import ObserverEvent
from systems.fixed_time_laws import (
    CalcComputedTorque,
    CalcFixedTimePDAcceleration,
    CalcLumpedDisturbance,
    CalcRobustTorque,
    FixedTimeObserverParameters,
    FixedTimePDParameters,
)
from systems.last_value import ArraysKey, LastValue
from systems.nominal_terms import EvalFiniteInput
from systems.plant_acceleration_model import AffineAcceleration, AffineAccelerationRate
from systems.ports import DeclareTrackingInputs
from systems.reduced_model import ReducedModel, RequireReducedModel
from systems.small_linalg import Solve

__all__ = ["EventDrivenLoopModes", "EventDrivenRobustLoop"]


@dataclasses.dataclass
class EventDrivenLoopModes:
    """The observer's modes (observer_modes.py) and the law's arrival modes
    (arrival_modes.py)."""

    observer: observer_modes.ObserverModes
    arrival: arrival_modes.ArrivalModes

    @staticmethod
    def Initial(n: int) -> "EventDrivenLoopModes":
        return EventDrivenLoopModes(
            observer_modes.ObserverModes.AllFree(n),
            arrival_modes.ArrivalModes.AllMoving(n),
        )

    def Copy(self) -> "EventDrivenLoopModes":
        return EventDrivenLoopModes(self.observer.Copy(), self.arrival.Copy())

    def __deepcopy__(self, memo) -> "EventDrivenLoopModes":
        # Drake clones the abstract state at every step (Value.Clone is a
        # deepcopy): the same copy, without deepcopy's generic walk.
        return self.Copy()


@dataclasses.dataclass
class _Solution:
    """Everything the outputs, derivatives and witnesses need at one context."""

    q_e: np.ndarray
    v_e: np.ndarray
    u: np.ndarray  # the error acceleration of the law
    tau: np.ndarray  # the law (17) (or the arrived law), before compensation
    deltahat: np.ndarray  # output: state, with the sliding components solved
    tau_c: np.ndarray
    delta: np.ndarray  # the plant's lumped disturbance at this torque
    vdot: np.ndarray  # the plant's reduced acceleration at this torque


class EventDrivenRobustLoop(LeafSystem):
    """tau_c = tau(17) - M*(q) deltahat with the observer (27) inside, integrated
    event-driven (see the module docstring). The continuous state is the
    observer's [vhat_e; deltahat]; the abstract state holds the modes.

    Inputs q, v, q_d, v_d, a_d as for `FixedTimePDController`; j_d is the desired
    jerk (d a_d / dt, zero for a constant q_d), used only for the sliding exit
    test; acceleration_model and acceleration_model_rate come from a
    `PlantAccelerationModel` of the simulated plant. Outputs: tau_c, deltahat,
    vhat_e (the Filippov values while sliding), per-coordinate flags
    observer_sliding and arrived (1.0 or 0.0), and observer_condition:
    |d delta_i / dt| / (mu2 / 2) on the motion with coordinate i sliding, the
    magnitude of the equivalent sgn, above 1 where the observer's condition
    fails and coordinate i cannot slide (for a logger: it costs a central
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
        self._nominal = RequireReducedModel("nominal", nominal)
        self._pd = ValidatedArgument(
            "pd_parameters", pd_parameters, FixedTimePDParameters
        )
        self._exponents = self._pd.Exponents()
        self._observer = ValidatedArgument(
            "observer_parameters", observer_parameters, FixedTimeObserverParameters
        )
        self._settings = ValidatedIntegration(integration)
        n = self._n = nominal.num_reduced()
        self._q, self._v, self._q_d, self._v_d, self._a_d = DeclareTrackingInputs(
            self, n
        )
        self._j_d = self.DeclareVectorInputPort("j_d", n)
        zero = AffineAcceleration(np.zeros(n), np.eye(n))
        self._model = self.DeclareAbstractInputPort(
            "acceleration_model", AbstractValue.Make(zero)
        )
        self._model_rate = self.DeclareAbstractInputPort(
            "acceleration_model_rate",
            AbstractValue.Make(AffineAccelerationRate(zero, zero, 1.0)),
        )
        self.DeclareContinuousState(2 * n)
        # Drake recomputes the solution at unchanged inputs about once per step
        # (`LastValue`: the recent keys cover the repeats of a witness isolation).
        self._last_solution = LastValue(8)
        self._blocks = {}  # `_Blocks`
        self._modes = self.DeclareAbstractState(
            AbstractValue.Make(EventDrivenLoopModes.Initial(n))
        )
        modes_ticket = self.abstract_state_ticket(self._modes)
        solution_inputs = {
            port.ticket()
            for port in (self._q, self._v, self._q_d, self._v_d, self._a_d, self._model)
        }
        self._solution = self.DeclareCacheEntry(
            "solution (law, sliding components, torque)",
            _ValueProducer(self._CalcSolution),
            prerequisites_of_calc=solution_inputs | {self.xc_ticket(), modes_ticket},
        )
        self._rate = self.DeclareCacheEntry(
            "d delta / dt along the flow",
            _ValueProducer(self._CalcDeltaRate),
            prerequisites_of_calc={
                self._solution.ticket(),
                self._j_d.ticket(),
                self._model_rate.ticket(),
            },
        )
        output_prerequisites = {self._solution.ticket()}
        self._tau_c = self.DeclareVectorOutputPort(
            "tau_c", n, self._CalcTauC, prerequisites_of_calc=output_prerequisites
        )
        self._deltahat = self.DeclareVectorOutputPort(
            "deltahat",
            n,
            self._CalcDeltahat,
            prerequisites_of_calc=output_prerequisites,
        )
        self._vhat_e = self.DeclareVectorOutputPort(
            "vhat_e",
            n,
            self._CalcVhatE,
            prerequisites_of_calc={
                self.xc_ticket(),
                modes_ticket,
                self._solution.ticket(),
            },
        )
        self._sliding = self.DeclareVectorOutputPort(
            "observer_sliding",
            n,
            lambda context, out: out.SetFromVector(
                self.GetModes(context).observer.sliding.astype(float)
            ),
            prerequisites_of_calc={modes_ticket},
        )
        self._arrived = self.DeclareVectorOutputPort(
            "arrived",
            n,
            lambda context, out: out.SetFromVector(
                self.GetModes(context).arrival.arrived.astype(float)
            ),
            prerequisites_of_calc={modes_ticket},
        )
        self._condition = self.DeclareVectorOutputPort(
            "observer_condition",
            n,
            self._CalcObserverCondition,
            prerequisites_of_calc={self._rate.ticket(), modes_ticket},
        )
        self._DeclareModeLogic()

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

    def SetInitialEstimate(self, context: Context, *, vhat_e, deltahat) -> None:
        """Sets the observer state [vhat_e; deltahat] in `context` (this system's);
        the modes follow from it when the simulation initializes."""
        context.SetContinuousState(
            ObserverEstimateVector(self._n, vhat_e=vhat_e, deltahat=deltahat)
        )

    # The law and the sliding solve.

    def _state(self, context: Context, x=None) -> tuple[np.ndarray, np.ndarray]:
        """(vhat_e, deltahat) of the context's state, or of `x`."""
        if x is None:
            x = context.get_continuous_state_vector().value()
        return x[: self._n], x[self._n :]

    def _CalcLaw(self, q_e, v_e, arrived) -> np.ndarray:
        """The error acceleration u: (17)'s bracket, or the arrived law."""
        u = CalcFixedTimePDAcceleration(self._pd, q_e, v_e, self._exponents)
        if arrived.any():
            w = self._settings.arrival_damping_rate
            u = np.where(arrived, -(w * w * q_e + 2.0 * w * v_e), u)
        return u

    def _Solve(self, q, v, q_d, v_d, a_d, deltahat_state, model, modes) -> _Solution:
        M, bias = self._nominal.CalcMassMatrixAndBiasTermUnchecked(q, v)
        q_e, v_e = q - q_d, v - v_d
        u = self._CalcLaw(q_e, v_e, modes.arrival.arrived)
        tau = CalcComputedTorque(M, bias, u, a_d)
        K = model.gain
        G = K @ M
        # (13) at the uncompensated torque tau, whose nominal prediction is u + a_d;
        # the compensation -M* deltahat then changes it by (I - G) deltahat.
        c = CalcLumpedDisturbance(model.offset + K @ tau, u + a_d)
        S = modes.observer.sliding
        if S.all():  # the usual case once the observer has converged
            deltahat = Solve(G, c)
        else:
            deltahat = deltahat_state.copy()
            if S.any():
                sliding_rows, free_columns, sliding_columns = self._Blocks(S)
                rhs = c[S] - G[sliding_rows, free_columns] @ deltahat[~S]
                deltahat[S] = Solve(G[sliding_rows, sliding_columns], rhs)
        tau_c = CalcRobustTorque(M, tau, deltahat)
        delta = c + deltahat - G @ deltahat
        vdot = model.offset + K @ tau_c
        return _Solution(q_e, v_e, u, tau, deltahat, tau_c, delta, vdot)

    def _Blocks(self, S: np.ndarray) -> tuple:
        """np.ix_'s index arrays of the blocks (S, ~S) and (S, S) of a matrix,
        remembered per sliding set (indexing with the same arrays gives the
        same arrays, in the same memory order, so the same products)."""
        key = S.tobytes()
        blocks = self._blocks.get(key)
        if blocks is None:
            rows, free = np.ix_(S, ~S)
            blocks = self._blocks[key] = (rows, free, np.ix_(S, S)[1])
        return blocks

    def _Inputs(self, context: Context):
        return (
            EvalFiniteInput(self, self._q, context),
            EvalFiniteInput(self, self._v, context),
            self._q_d.Eval(context),
            self._v_d.Eval(context),
            self._a_d.Eval(context),
        )

    def _CalcSolution(self, context: Context, value: AbstractValue) -> None:
        inputs = self._Inputs(context)
        deltahat = self._state(context)[1]
        model = self._model.Eval(context)
        modes = self.GetModes(context)
        # Everything _Solve reads.
        key = ArraysKey(*inputs, deltahat, model.offset, model.gain,
                        modes.observer.sliding, modes.arrival.arrived)  # fmt: skip
        value.set_value(
            self._last_solution.Get(
                key, lambda: self._Solve(*inputs, deltahat, model, modes)
            )
        )

    def _FreeRates(self, context: Context, solution: _Solution, sign=None, x=None):
        """(vhat_e', deltahat') of the observer with the held signs (the
        context's, or `sign`) at the context's state (or `x`)."""
        vhat_e, deltahat = self._state(context, x)
        if sign is None:
            sign = self.GetModes(context).observer.sign
        # (27)'s M*^-1 (tau_c - C* v) + deltahat - a_d, using tau_c = M* (u + a_d -
        # deltahat_out) + C* v: it is u on every free coordinate.
        drift = solution.u - solution.deltahat + deltahat
        return observer_modes.CalcFreeObserverRates(
            self._observer, vhat_e - solution.v_e, sign, drift
        )

    def _CalcDeltaRate(self, context: Context, value: AbstractValue) -> None:
        """d delta / dt along the flow (central difference, modes held)."""
        solution = self._solution.Eval(context)
        value.set_value(self._DeltaRate(context, self.GetModes(context), solution))

    def _DeltaRate(
        self,
        context: Context,
        modes: EventDrivenLoopModes,
        solution: _Solution | None = None,
        x=None,
    ) -> np.ndarray:
        """d delta / dt along the flow of the closed loop in `modes` (which may
        differ from the context's: the rate on a sliding coordinate depends on
        the sliding set, since delta depends on deltahat through the torque), at
        the context's observer state or `x` (with `solution` its solution)."""
        q, v, q_d, v_d, a_d = self._Inputs(context)
        deltahat = self._state(context, x)[1]
        if solution is None:
            solution = self._SolveIn(context, modes, x)
        rate = self._model_rate.Eval(context)
        h = rate.time_step
        j_d = self._j_d.Eval(context)
        # The free coordinates' deltahat' (the sliding ones are solved for, and
        # with every coordinate sliding _Solve does not read the state).
        if modes.observer.sliding.all():
            deltahat_rate = np.zeros(self._n)
        else:
            sign = modes.observer.sign
            deltahat_rate = self._FreeRates(context, solution, sign, x)[1]
        deltas = []
        for s, model in ((-1.0, rate.minus), (1.0, rate.plus)):
            step = s * h
            shifted = self._Solve(
                q + step * v,
                v + step * solution.vdot,
                q_d + step * v_d,
                v_d + step * a_d,
                a_d + step * j_d,
                deltahat + step * deltahat_rate,
                model,
                modes,
            )
            deltas.append(shifted.delta)
        return (deltas[1] - deltas[0]) / (2.0 * h)

    def _SolveIn(
        self, context: Context, modes: EventDrivenLoopModes, x=None
    ) -> _Solution:
        """The solution at the context's inputs and state (or `x`) in `modes`."""
        return self._Solve(*self._Inputs(context), self._state(context, x)[1],
                           self._model.Eval(context), modes)  # fmt: skip

    def _SlidingRate(
        self, context: Context, modes: EventDrivenLoopModes, i: int
    ) -> tuple[float, _Solution]:
        """d delta_i / dt with coordinate i sliding (the other coordinates as in
        `modes`), the rate the equivalent sgn must balance (it is -2 / mu2 times
        it), and the solution with coordinate i sliding."""
        candidate = modes.Copy()
        candidate.observer.sliding[i] = True
        solution = self._SolveIn(context, candidate)
        return float(self._DeltaRate(context, candidate, solution)[i]), solution

    # Outputs and derivatives.

    def _CalcObserverCondition(self, context: Context, output: BasicVector) -> None:
        modes = self.GetModes(context)
        rate = self._rate.Eval(context).copy()
        for i in np.flatnonzero(~modes.observer.sliding):
            rate[i] = self._SlidingRate(context, modes, i)[0]
        output.SetFromVector(np.abs(rate) / (0.5 * self._observer.mu2))

    def _CalcTauC(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._solution.Eval(context).tau_c)

    def _CalcDeltahat(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._solution.Eval(context).deltahat)

    def _CalcVhatE(self, context: Context, output: BasicVector) -> None:
        sliding = self.GetModes(context).observer.sliding
        vhat_e = self._state(context)[0]
        output.SetFromVector(
            np.where(sliding, self._solution.Eval(context).v_e, vhat_e)
        )

    def DoCalcTimeDerivatives(
        self, context: Context, derivatives: ContinuousState
    ) -> None:
        sliding = self.GetModes(context).observer.sliding
        if sliding.all():  # the usual case once the observer has converged
            derivatives.get_mutable_vector().SetFromVector(np.zeros(2 * self._n))
            return
        solution = self._solution.Eval(context)
        vhat_rate, deltahat_rate = self._FreeRates(context, solution)
        # Sliding coordinates are held on the sliding set by the outputs; their
        # state is refreshed when they leave it.
        derivatives.get_mutable_vector().SetFromVector(
            np.concatenate(
                [
                    np.where(sliding, 0.0, vhat_rate),
                    np.where(sliding, 0.0, deltahat_rate),
                ]
            )
        )

    # Modes: the observer's (observer_modes.py) and the arrival's
    # (arrival_modes.py), each event a guard and a handler applying its
    # transition.

    def _DeclareModeLogic(self) -> None:
        self._observer_logic = observer_modes.ObserverModeLogic(
            self,
            n=self._n,
            parameters=self._observer,
            settings=self._settings,
            modes=lambda context: self.GetModes(context).observer,
            state_modes=lambda state: (
                state.get_abstract_state(int(self._modes)).get_value().observer
            ),
            errors=self._ObserverErrors,
            delta_rate=self._rate.Eval,
            end_of_free=self._OnEndOfFree,
            on_exit=self._OnExit,
            name="",
        )
        self._arrival_logic = arrival_modes.ArrivalModeLogic(
            self,
            n=self._n,
            modes=lambda context: self.GetModes(context).arrival,
            errors=self._LawErrors,
            bands=self.ArrivalBands,
            handlers={
                ArrivalEvent.ERROR_CROSSING: self._OnErrorCrossing,
                ArrivalEvent.VELOCITY_ERROR_CROSSING: self._OnVelocityErrorCrossing,
                ArrivalEvent.DEPARTURE: self._OnDeparture,
            },
            check_arrivals=self._CheckArrivals,
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._Initialize)

    def ActiveEvents(
        self, context: Context
    ) -> list[tuple[ObserverEvent | ArrivalEvent, int]]:
        """The (event, coordinate) pairs whose witnesses are active at `context`."""
        modes = self.GetModes(context)
        return [
            (event, i)
            for i in range(self._n)
            for event in observer_modes.ActiveObserverEvents(modes.observer, i)
            + arrival_modes.ActiveArrivalEvents(modes.arrival, i)
        ]

    def DoGetWitnessFunctions(self, context: Context):
        logic = {
            ObserverEvent: self._observer_logic,
            ArrivalEvent: self._arrival_logic,
        }
        return [
            logic[type(event)].Witness(event, i)
            for event, i in self.ActiveEvents(context)
        ]

    def _ObserverErrors(self, context: Context):
        """(vtilde, deltatilde) of the observer state (not of the outputs)."""
        vhat_e, deltahat = self._state(context)
        solution = self._solution.Eval(context)
        return vhat_e - solution.v_e, deltahat - solution.delta

    def _LawErrors(self, context: Context):
        """(q_e, v_e)."""
        solution = self._solution.Eval(context)
        return solution.q_e, solution.v_e

    def ArrivalBands(self, context: Context) -> tuple[float, float]:
        """(position, velocity) bands of an arrival at the context's accuracy
        (`arrival_modes.ArrivalBands`)."""
        return arrival_modes.ArrivalBands(
            self._pd, self._settings, ContextAccuracy(context)
        )

    def _HasArrived(self, context: Context, i: int) -> bool:
        """q_e,i and v_e,i are within the arrival bands
        (`arrival_modes.WithinArrivalBands`)."""
        solution = self._solution.Eval(context)
        return arrival_modes.WithinArrivalBands(
            solution.q_e[i], solution.v_e[i], self.ArrivalBands(context)
        )

    def _StateModes(self, state: State) -> EventDrivenLoopModes:
        """A copy of the modes in `state` (an event's, with the changes of the
        events handled before it)."""
        return state.get_abstract_state(int(self._modes)).get_value().Copy()

    def _SetModes(self, state: State, modes: EventDrivenLoopModes):
        state.get_mutable_abstract_state(int(self._modes)).set_value(modes)
        return EventStatus.Succeeded()

    def _OnExit(self, context: Context, state: State, i: int):
        modes = self._StateModes(state)
        delta_rate = self._rate.Eval(context)
        modes.observer = observer_modes.ExitTransition(
            modes.observer, i, delta_rate=delta_rate
        ).modes
        modes.arrival = arrival_modes.ObserverExitArrivalTransition(modes.arrival, i)
        self._ResetToSlidingSet(context, state, i)
        self._LeaveInadmissible(context, state, modes)
        return self._SetModes(state, modes)

    def _OnEndOfFree(self, transition, context: Context, state: State, i: int):
        """A crossing or an approach of free observer coordinate i."""
        modes = self._StateModes(state)
        vtilde, deltatilde = self._ObserverErrors(context)
        accuracy = ContextAccuracy(context)
        on_set = observer_modes.OnSlidingSet(
            self._observer, self._settings, vtilde, deltatilde, i, accuracy=accuracy
        )
        can_slide, leave_sign = on_set, None
        if on_set:
            # Admissible with the rate of delta_i on the sliding motion, not
            # the free one: deltahat_i' changes from -sigma_i mu2 / 2 to the
            # equivalent value, and delta depends on deltahat through tau_c.
            rate = np.zeros(self._n)
            rate[i], on_set_solution = self._SlidingRate(context, modes, i)
            can_slide = observer_modes.CanSlide(
                self._observer, self._settings, vtilde, deltatilde, rate, i,
                accuracy=accuracy,
            )  # fmt: skip
            if not can_slide:
                # On the sliding set where the equivalent sgn is not admissible
                # (the observer's condition fails): the exact solution touches
                # the set and leaves it at once, to the side -sgn(d delta_i / dt).
                leave_sign = -np.sign(rate[i])
        result = transition(
            modes.observer,
            i,
            vtilde=vtilde,
            deltatilde=deltatilde,
            can_slide=can_slide,
            leave_sign=leave_sign,
        )
        modes.observer = result.modes
        if leave_sign is not None:
            self._ResetToSlidingSet(context, state, i, on_set_solution)
        elif result.reset_to_sliding_set:  # coordinate i slides
            self._ResetToSlidingSet(context, state, i)
            modes.arrival = arrival_modes.ObserverEntryArrivalTransition(
                modes.arrival, i, within_bands=self._HasArrived(context, i)
            )
            # The entry changes the other sliding coordinates' rates.
            self._LeaveInadmissible(context, state, modes)
        return self._SetModes(state, modes)

    def _OnErrorCrossing(self, context: Context, state: State, i: int):
        modes = self._StateModes(state)
        arrives = modes.observer.sliding[i] and self._HasArrived(context, i)
        modes.arrival = arrival_modes.ErrorCrossingTransition(
            modes.arrival, i, arrives=arrives
        )
        return self._SetModes(state, modes)

    def _OnVelocityErrorCrossing(self, context: Context, state: State, i: int):
        modes = self._StateModes(state)
        modes.arrival = arrival_modes.VelocityErrorCrossingTransition(modes.arrival, i)
        return self._SetModes(state, modes)

    def _OnDeparture(self, context: Context, state: State, i: int):
        modes = self._StateModes(state)
        modes.arrival = arrival_modes.DepartureTransition(
            modes.arrival, i, **self._ErrorSignInputs(context, i)
        )
        return self._SetModes(state, modes)

    def _CheckArrivals(self, context: Context, state: State):
        """Per-step update: the coordinates of the law whose observer coordinate
        slides and whose errors are within the arrival bands have arrived."""
        modes = self.GetModes(context)
        arriving = [
            i
            for i in arrival_modes.ArrivalCandidates(
                modes.arrival, modes.observer.sliding
            )
            if self._HasArrived(context, i)
        ]
        arrival = arrival_modes.PerStepArrivalTransition(modes.arrival, arriving)
        if arrival is None:
            return EventStatus.DidNothing()
        modes = modes.Copy()
        modes.arrival = arrival
        return self._SetModes(state, modes)

    def _ErrorSignInputs(self, context: Context, i: int) -> dict:
        """q_e,i, v_e,i and v_e,i' (for `arrival_modes.SyncErrorSigns`)."""
        solution = self._solution.Eval(context)
        v_e_rate = solution.vdot[i] - self._a_d.Eval(context)[i]
        return dict(q_e_i=solution.q_e[i], v_e_i=solution.v_e[i], v_e_rate_i=v_e_rate)

    def _LeaveInadmissible(
        self, context: Context, state: State, modes: EventDrivenLoopModes
    ) -> None:
        """Ends the sliding of every coordinate whose equivalent sgn is outside
        [-1, 1] in `modes` (|d delta_i / dt| >= mu2 / 2 on the sliding motion),
        the largest violation first: each exit changes the others' rates. The
        Drake exit witnesses cannot do it, as they fire only on a sign change
        within a step, not on a violation already present when a mode starts."""
        limit = 0.5 * self._observer.mu2
        # The event's state: the coordinates that left have fresh values there.
        x = state.get_continuous_state().get_vector().value()
        while modes.observer.sliding.any():
            solution = self._SolveIn(context, modes, x)
            rate = self._DeltaRate(context, modes, solution, x)
            excess = np.where(modes.observer.sliding, np.abs(rate) - limit, -1.0)
            j = int(np.argmax(excess))
            if excess[j] < 0.0:
                return
            modes.observer = observer_modes.ExitTransition(
                modes.observer, j, delta_rate=rate
            ).modes
            modes.arrival = arrival_modes.ObserverExitArrivalTransition(
                modes.arrival, j
            )
            self._ResetToSlidingSet(context, state, j, solution)
            x = state.get_continuous_state().get_vector().value()

    def _ResetToSlidingSet(
        self, context: Context, state: State, i: int, solution: _Solution = None
    ) -> None:
        """Writes coordinate i's Filippov values (of the context's modes, or of
        `solution`) into the observer state."""
        if solution is None:
            solution = self._solution.Eval(context)
        x = state.get_mutable_continuous_state().get_mutable_vector()
        x.SetAtIndex(i, solution.v_e[i])
        x.SetAtIndex(self._n + i, solution.delta[i])

    def _Initialize(self, context: Context, state: State):
        vtilde, deltatilde = self._ObserverErrors(context)
        n = self._n
        modes = EventDrivenLoopModes.Initial(n)
        # The rate on the sliding motion of the coordinates on the sliding set.
        modes.observer = observer_modes.InitialObserverModes(
            self._observer, vtilde, deltatilde, np.zeros(n)
        )
        rate = self._DeltaRate(context, modes)
        modes.observer = observer_modes.InitialObserverModes(
            self._observer, vtilde, deltatilde, rate
        )
        for i in range(n):
            modes.arrival = arrival_modes.SyncErrorSigns(
                modes.arrival, i, **self._ErrorSignInputs(context, i)
            )
            if modes.observer.sliding[i]:
                self._ResetToSlidingSet(context, state, i)
                modes.arrival = arrival_modes.ObserverEntryArrivalTransition(
                    modes.arrival, i, within_bands=self._HasArrived(context, i)
                )
        self._LeaveInadmissible(context, state, modes)
        return self._SetModes(state, modes)


def _ValueProducer(calc) -> ValueProducer:
    return ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=calc)
