"""The fixed-time disturbance observer (27) of Yao (2022) as a Drake LeafSystem."""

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
)

from systems.arguments import ObserverEstimateVector, ValidatedArgument
from systems.event_driven.integration import (
    ContextAccuracy,
    EventDrivenIntegration,
    ValidatedIntegration,
)
from systems.event_driven.observer_modes import (
    ActiveObserverEvents,
    CalcFreeObserverRates,
    CanSlide,
    ExitTransition,
    InitialObserverModes,
    ObserverEvent,
    ObserverModeLogic,
    ObserverModes,
    ObserverTransition,
)
from systems.fixed_time_laws import (
    CalcObserverRates,
    FixedTimeObserverParameters,
)
from systems.nominal_terms import DeclareNominalTermsCache
from systems.reduced_model import ReducedModel, RequireReducedModel

__all__ = ["FixedTimeDisturbanceObserver"]


class FixedTimeDisturbanceObserver(LeafSystem):
    """Estimates the lumped disturbance delta of the reduced model (12),

        v' = M*^-1 (tau - C* v) + delta,

    from the measured q, v and the torque tau actually applied (tau_c of (30)):

        vhat_e'   = M*^-1 (tau - C* v) + deltahat - a_d
                    - mu1 (sig^1/2(vtilde) + gamma sig^3/2(vtilde)),
        deltahat' = -mu2 (1/2 sgn(vtilde) + 2 gamma sig(vtilde)
                          + 3/2 gamma^2 sig^2(vtilde)),

    with vtilde = vhat_e - v_e, v_e = v - v_d. The continuous state is
    [vhat_e; deltahat] (2n); both outputs depend on the state only, so the loop
    controller -> plant -> observer -> controller has no algebraic loop. The paper
    starts from vhat_e(0) = v_e(0), deltahat(0) = 0: see `SetInitialEstimate`.

    With ``exact_sliding=True`` the observer integrates its sliding phases exactly
    instead of letting the integrator chatter (see
    systems.event_driven.observer_modes): it then takes the true lumped disturbance
    and its rate as inputs ``delta``, ``delta_rate`` (known in an open-loop test or
    estimation problem) and, while a coordinate slides, outputs the Filippov values
    vhat_e,i = v_e,i, deltahat_i = delta_i. Its outputs then also depend on v, v_d
    and delta, so it is meant for open-loop use; the robust closed loop uses
    `EventDrivenRobustLoop`. Its ``sliding`` output flags the sliding coordinates
    (1.0) for logging. Like every witness function, the exit test is sampled at the
    integrator's step ends: a `max_step_size` shorter than the excursions of
    |delta_rate| above mu2 / 2 makes sure none is stepped over.

    .. pydrake_system::

        name: FixedTimeDisturbanceObserver
        input_ports:
        - q
        - v
        - v_d
        - a_d
        - tau
        - delta (exact_sliding only)
        - delta_rate (exact_sliding only)
        output_ports:
        - vhat_e
        - deltahat
        - sliding (exact_sliding only)
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        parameters: FixedTimeObserverParameters,
        exact_sliding: bool = False,
        integration: EventDrivenIntegration | None = None,
    ):
        super().__init__()
        self.set_name("fixed_time_disturbance_observer")
        self._nominal = RequireReducedModel("nominal", nominal)
        self._parameters = ValidatedArgument(
            "parameters", parameters, FixedTimeObserverParameters
        )
        self._exact = exact_sliding
        self._settings = ValidatedIntegration(integration)
        n = self._n = nominal.num_reduced()
        self._q = self.DeclareVectorInputPort("q", n)
        self._v = self.DeclareVectorInputPort("v", n)
        self._v_d = self.DeclareVectorInputPort("v_d", n)
        self._a_d = self.DeclareVectorInputPort("a_d", n)
        self._tau = self.DeclareVectorInputPort("tau", n)
        self.DeclareContinuousState(2 * n)
        self._nominal_terms = DeclareNominalTermsCache(self, nominal, self._q, self._v)
        depends_on = {self.xc_ticket()}
        if exact_sliding:
            self._delta = self.DeclareVectorInputPort("delta", n)
            self._delta_rate = self.DeclareVectorInputPort("delta_rate", n)
            self._modes = self.DeclareAbstractState(
                AbstractValue.Make(ObserverModes.AllFree(n))
            )
            depends_on |= {
                self.abstract_state_ticket(self._modes),
                self._v.ticket(),
                self._v_d.ticket(),
                self._delta.ticket(),
            }
            self._DeclareModeLogic()
        self._vhat_e = self.DeclareVectorOutputPort(
            "vhat_e", n, self._CalcVhatE, prerequisites_of_calc=depends_on
        )
        self._deltahat = self.DeclareVectorOutputPort(
            "deltahat", n, self._CalcDeltahat, prerequisites_of_calc=depends_on
        )
        if exact_sliding:
            self._sliding = self.DeclareVectorOutputPort(
                "sliding",
                n,
                lambda context, out: out.SetFromVector(
                    self.GetModes(context).sliding.astype(float)
                ),
                prerequisites_of_calc={self.abstract_state_ticket(self._modes)},
            )

    def nominal(self) -> ReducedModel:
        return self._nominal

    def parameters(self) -> FixedTimeObserverParameters:
        return self._parameters

    def get_q_input_port(self) -> InputPort:
        return self._q

    def get_v_input_port(self) -> InputPort:
        return self._v

    def get_v_d_input_port(self) -> InputPort:
        return self._v_d

    def get_a_d_input_port(self) -> InputPort:
        return self._a_d

    def get_tau_input_port(self) -> InputPort:
        return self._tau

    def get_vhat_e_output_port(self) -> OutputPort:
        return self._vhat_e

    def get_deltahat_output_port(self) -> OutputPort:
        return self._deltahat

    def SetInitialEstimate(self, context: Context, *, vhat_e, deltahat) -> None:
        """Sets the observer state [vhat_e; deltahat] in `context` (this system's)."""
        context.SetContinuousState(
            ObserverEstimateVector(self._n, vhat_e=vhat_e, deltahat=deltahat)
        )

    def GetModes(self, context: Context) -> ObserverModes:
        """The per-coordinate modes (exact_sliding only)."""
        return context.get_abstract_state(self._modes).get_value()

    def _state(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        x = context.get_continuous_state_vector().value()
        return x[: self._n], x[self._n :]

    def _v_e(self, context: Context) -> np.ndarray:
        return self._v.Eval(context) - self._v_d.Eval(context)

    def _CalcVhatE(self, context: Context, output: BasicVector) -> None:
        vhat_e = self._state(context)[0]
        if self._exact:
            sliding = self.GetModes(context).sliding
            vhat_e = np.where(sliding, self._v_e(context), vhat_e)
        output.SetFromVector(vhat_e)

    def _CalcDeltahat(self, context: Context, output: BasicVector) -> None:
        deltahat = self._state(context)[1]
        if self._exact:
            sliding = self.GetModes(context).sliding
            deltahat = np.where(sliding, self._delta.Eval(context), deltahat)
        output.SetFromVector(deltahat)

    def CalcNominalAcceleration(self, context: Context) -> np.ndarray:
        """M*^-1 (tau - C* v) at `context`'s inputs."""
        terms = self._nominal_terms.Eval(context)
        return terms.Solve(self._tau.Eval(context) - terms.bias)

    def DoCalcTimeDerivatives(
        self, context: Context, derivatives: ContinuousState
    ) -> None:
        vhat_e, deltahat = self._state(context)
        vtilde = vhat_e - self._v_e(context)
        drift = (
            self.CalcNominalAcceleration(context) + deltahat - self._a_d.Eval(context)
        )
        if not self._exact:
            rates = CalcObserverRates(self._parameters, vtilde, drift)
        else:
            modes = self.GetModes(context)
            vhat_rate, deltahat_rate = CalcFreeObserverRates(
                self._parameters, vtilde, modes.sign, drift
            )
            # Sliding coordinates are held on the sliding set by the outputs; their
            # state is refreshed when they leave it.
            rates = (
                np.where(modes.sliding, 0.0, vhat_rate),
                np.where(modes.sliding, 0.0, deltahat_rate),
            )
        derivatives.get_mutable_vector().SetFromVector(np.concatenate(rates))

    # Event-driven integration of the sliding phases (exact_sliding only).

    def _DeclareModeLogic(self) -> None:
        self._mode_logic = ObserverModeLogic(
            self,
            n=self._n,
            parameters=self._parameters,
            settings=self._settings,
            modes=self.GetModes,
            state_modes=lambda state: state.get_abstract_state(
                int(self._modes)
            ).get_value(),
            errors=lambda context: self._errors(context)[:2],
            delta_rate=self._delta_rate.Eval,
            end_of_free=self._OnEndOfFree,
            on_exit=self._OnExit,
            name="observer ",
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._Initialize)

    def _errors(self, context: Context):
        """(vtilde, deltatilde, delta_rate) with the state's (not the output's)
        estimates."""
        vhat_e, deltahat = self._state(context)
        vtilde = vhat_e - self._v_e(context)
        deltatilde = deltahat - self._delta.Eval(context)
        return vtilde, deltatilde, self._delta_rate.Eval(context)

    def ActiveEvents(self, context: Context) -> list[tuple[ObserverEvent, int]]:
        """The (event, coordinate) pairs whose witnesses are active at `context`
        (exact_sliding only; none otherwise)."""
        if not self._exact:
            return []
        modes = self.GetModes(context)
        return [
            (event, i)
            for i in range(self._n)
            for event in ActiveObserverEvents(modes, i)
        ]

    def DoGetWitnessFunctions(self, context: Context):
        return [
            self._mode_logic.Witness(event, i)
            for event, i in self.ActiveEvents(context)
        ]

    def _OnEndOfFree(self, transition, context: Context, state: State, i: int):
        """A crossing or an approach of free coordinate i: slides if it can."""
        vtilde, deltatilde, delta_rate = self._errors(context)
        can_slide = CanSlide(
            self._parameters, self._settings, vtilde, deltatilde, delta_rate, i,
            accuracy=ContextAccuracy(context),
        )  # fmt: skip
        modes = state.get_abstract_state(int(self._modes)).get_value()
        return self._Apply(
            context,
            state,
            i,
            transition(
                modes, i, vtilde=vtilde, deltatilde=deltatilde, can_slide=can_slide
            ),
        )

    def _OnExit(self, context: Context, state: State, i: int):
        modes = state.get_abstract_state(int(self._modes)).get_value()
        delta_rate = self._delta_rate.Eval(context)
        return self._Apply(
            context, state, i, ExitTransition(modes, i, delta_rate=delta_rate)
        )

    def _Apply(self, context, state, i, transition: ObserverTransition):
        state.get_mutable_abstract_state(int(self._modes)).set_value(transition.modes)
        if transition.reset_to_sliding_set:
            self._ResetToSlidingSet(context, state, i)
        return EventStatus.Succeeded()

    def _ResetToSlidingSet(self, context: Context, state: State, i: int) -> None:
        """Puts the state of coordinate i on the sliding set (the values the outputs
        report while it slides)."""
        x = state.get_mutable_continuous_state().get_mutable_vector()
        x.SetAtIndex(i, self._v_e(context)[i])
        x.SetAtIndex(self._n + i, self._delta.Eval(context)[i])

    def _Initialize(self, context: Context, state: State):
        vtilde, deltatilde, delta_rate = self._errors(context)
        modes = InitialObserverModes(self._parameters, vtilde, deltatilde, delta_rate)
        state.get_mutable_abstract_state(int(self._modes)).set_value(modes)
        for i in np.flatnonzero(modes.sliding):
            self._ResetToSlidingSet(context, state, i)
        return EventStatus.Succeeded()
