"""`ExactSlidingDisturbanceObserver`: the observer (27) with its sliding phases
integrated exactly (observer_modes.py), for open-loop use where the true lumped
disturbance is known."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    Context,
    ContinuousState,
    LeafSystem,
    ValueProducer,
)

from systems.arguments import ValidatedArgument
from systems.disturbance_observer import DeclareObserverInputs, ObserverPortAccessors
from systems.event_driven.integration import (
    EventDrivenIntegration,
    ValidatedIntegration,
)
from systems.event_driven.observer_events import (
    GivenDisturbanceMotion,
    ObserverModeLogic,
)
from systems.event_driven.observer_modes import (
    ActiveObserverEvents,
    CalcFreeObserverRates,
    ObserverErrors,
    ObserverEvent,
    ObserverModes,
)
from systems.event_driven.witnesses import ModesSlot
from systems.fixed_time_laws import FixedTimeObserverParameters
from systems.reduced_model import ReducedModel, RequireReducedModel

__all__ = ["ExactSlidingDisturbanceObserver"]


class ExactSlidingDisturbanceObserver(ObserverPortAccessors, LeafSystem):
    """The observer of `FixedTimeDisturbanceObserver` (the same inputs and state,
    `DeclareObserverInputs`) with its sliding phases integrated exactly instead
    of letting the integrator chatter (systems.event_driven.observer_modes).
    It takes the true lumped disturbance and its rate as inputs ``delta``,
    ``delta_rate`` (known in an open-loop test or estimation problem) and, while
    a coordinate slides, outputs the Filippov values vhat_e,i = v_e,i,
    deltahat_i = delta_i. Its outputs then also depend on v, v_d and delta, so
    it is meant for open-loop use; the robust closed loop uses
    `EventDrivenRobustLoop`. Its ``sliding`` output flags the sliding
    coordinates (1.0) for logging. Like every witness function, the exit test is
    sampled at the integrator's step ends: a `max_step_size` shorter than the
    excursions of |delta_rate| above mu2 / 2 makes sure none is stepped over.

    .. pydrake_system::

        name: ExactSlidingDisturbanceObserver
        input_ports:
        - q
        - v
        - v_d
        - a_d
        - tau
        - delta
        - delta_rate
        output_ports:
        - vhat_e
        - deltahat
        - sliding
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        parameters: FixedTimeObserverParameters,
        integration: EventDrivenIntegration | None = None,
    ):
        super().__init__()
        self.set_name("fixed_time_disturbance_observer")
        self._nominal = RequireReducedModel("nominal", nominal)
        self._parameters = ValidatedArgument(
            "parameters", parameters, FixedTimeObserverParameters
        )
        self._settings = ValidatedIntegration(integration)
        inputs = self._inputs = DeclareObserverInputs(self, nominal)
        n = self._n = inputs.n
        depends_on = self._DeclareModes(n)
        self._vhat_e = self.DeclareVectorOutputPort(
            "vhat_e", n, self._CalcVhatE, prerequisites_of_calc=depends_on
        )
        self._deltahat = self.DeclareVectorOutputPort(
            "deltahat", n, self._CalcDeltahat, prerequisites_of_calc=depends_on
        )
        self.DeclareVectorOutputPort(
            "sliding",
            n,
            lambda context, out: out.SetFromVector(
                self.GetModes(context).sliding.astype(float)
            ),
            prerequisites_of_calc={self.abstract_state_ticket(self._modes)},
        )

    def _DeclareModes(self, n: int) -> set:
        """The true delta and its rate, the modes and the observer's events;
        returns the tickets of what the outputs read."""
        self._delta = self.DeclareVectorInputPort("delta", n)
        delta_rate = self.DeclareVectorInputPort("delta_rate", n)
        self._modes = self.DeclareAbstractState(
            AbstractValue.Make(ObserverModes.AllFree(n))
        )
        depends_on = {
            self.xc_ticket(),
            self.abstract_state_ticket(self._modes),
            self._inputs.v.ticket(),
            self._inputs.v_d.ticket(),
            self._delta.ticket(),
        }
        errors = self.DeclareCacheEntry(
            "observer errors (state, not outputs)",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(None), calc=self._CalcErrors
            ),
            prerequisites_of_calc=depends_on,
        )
        self._mode_logic = ObserverModeLogic(
            self,
            n=n,
            parameters=self._parameters,
            settings=self._settings,
            modes=ModesSlot(int(self._modes)),
            errors=errors,
            motion=GivenDisturbanceMotion(self._parameters, self._settings, delta_rate),
            name="observer ",
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._mode_logic.Initialize)
        return depends_on

    def GetModes(self, context: Context) -> ObserverModes:
        """The per-coordinate modes."""
        return context.get_abstract_state(self._modes).get_value()

    def _CalcErrors(self, context: Context, value: AbstractValue) -> None:
        vhat_e, deltahat = self._inputs.Estimates(context)
        v_e = self._inputs.VelocityError(context)
        delta = self._delta.Eval(context)
        value.set_value(ObserverErrors(vhat_e - v_e, deltahat - delta, v_e, delta))

    def _CalcVhatE(self, context: Context, output) -> None:
        vhat_e = self._inputs.Estimates(context)[0]
        sliding = self.GetModes(context).sliding
        output.SetFromVector(
            np.where(sliding, self._inputs.VelocityError(context), vhat_e)
        )

    def _CalcDeltahat(self, context: Context, output) -> None:
        deltahat = self._inputs.Estimates(context)[1]
        sliding = self.GetModes(context).sliding
        output.SetFromVector(np.where(sliding, self._delta.Eval(context), deltahat))

    def DoCalcTimeDerivatives(
        self, context: Context, derivatives: ContinuousState
    ) -> None:
        vtilde, drift = self._inputs.VelocityErrorAndDrift(context)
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

    def ActiveEvents(self, context: Context) -> list[tuple[ObserverEvent, int]]:
        """The (event, coordinate) pairs whose witnesses are active at `context`."""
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
