"""The fixed-time disturbance observer (27) of Yao (2022) as a Drake LeafSystem."""

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    Context,
    ContinuousState,
    InputPort,
    LeafSystem,
    OutputPort,
)

from systems.arguments import ObserverEstimateVector, ValidatedArgument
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

    `ExactSlidingDisturbanceObserver` (systems.event_driven) integrates its
    sliding phases exactly, given the true lumped disturbance.

    .. pydrake_system::

        name: FixedTimeDisturbanceObserver
        input_ports:
        - q
        - v
        - v_d
        - a_d
        - tau
        output_ports:
        - vhat_e
        - deltahat
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        parameters: FixedTimeObserverParameters,
    ):
        super().__init__()
        self.set_name("fixed_time_disturbance_observer")
        self._nominal = RequireReducedModel("nominal", nominal)
        self._parameters = ValidatedArgument(
            "parameters", parameters, FixedTimeObserverParameters
        )
        n = self._n = nominal.num_reduced()
        self._q = self.DeclareVectorInputPort("q", n)
        self._v = self.DeclareVectorInputPort("v", n)
        self._v_d = self.DeclareVectorInputPort("v_d", n)
        self._a_d = self.DeclareVectorInputPort("a_d", n)
        self._tau = self.DeclareVectorInputPort("tau", n)
        self.DeclareContinuousState(2 * n)
        self._nominal_terms = DeclareNominalTermsCache(self, nominal, self._q, self._v)
        depends_on = {self.xc_ticket()} | self._DeclareSources()
        self._vhat_e = self.DeclareVectorOutputPort(
            "vhat_e", n, self._CalcVhatE, prerequisites_of_calc=depends_on
        )
        self._deltahat = self.DeclareVectorOutputPort(
            "deltahat", n, self._CalcDeltahat, prerequisites_of_calc=depends_on
        )

    def _DeclareSources(self) -> set:
        """Declares what else the estimates read, returning its tickets: nothing
        here (the outputs are the state)."""
        return set()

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

    def _state(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        x = context.get_continuous_state_vector().value()
        return x[: self._n], x[self._n :]

    def _v_e(self, context: Context) -> np.ndarray:
        return self._v.Eval(context) - self._v_d.Eval(context)

    def _CalcVhatE(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._state(context)[0])

    def _CalcDeltahat(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._state(context)[1])

    def CalcNominalAcceleration(self, context: Context) -> np.ndarray:
        """M*^-1 (tau - C* v) at `context`'s inputs."""
        terms = self._nominal_terms.Eval(context)
        return terms.Solve(self._tau.Eval(context) - terms.bias)

    def CalcVelocityErrorAndDrift(self, context: Context):
        """vtilde = vhat_e - v_e of the state and (27)'s drift M*^-1 (tau - C* v)
        + deltahat - a_d."""
        vhat_e, deltahat = self._state(context)
        vtilde = vhat_e - self._v_e(context)
        drift = (
            self.CalcNominalAcceleration(context) + deltahat - self._a_d.Eval(context)
        )
        return vtilde, drift

    def DoCalcTimeDerivatives(
        self, context: Context, derivatives: ContinuousState
    ) -> None:
        vtilde, drift = self.CalcVelocityErrorAndDrift(context)
        rates = CalcObserverRates(self._parameters, vtilde, drift)
        derivatives.get_mutable_vector().SetFromVector(np.concatenate(rates))
