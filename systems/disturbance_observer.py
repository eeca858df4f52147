"""The fixed-time disturbance observer (27) of Yao (2022) as a Drake LeafSystem,
and `DeclareObserverInputs`, its inputs and state declared on any system."""

import dataclasses

import numpy as np
from pydrake.systems.framework import (
    CacheEntry,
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

__all__ = [
    "ObserverInputs",
    "DeclareObserverInputs",
    "ObserverPortAccessors",
    "FixedTimeDisturbanceObserver",
]


@dataclasses.dataclass(frozen=True)
class ObserverInputs:
    """The observer's input ports q, v, v_d, a_d, tau and its cache entry of the
    nominal terms at (q, v), declared by `DeclareObserverInputs` on a system whose
    continuous state is [vhat_e; deltahat], and what (27) reads of them."""

    n: int
    q: InputPort
    v: InputPort
    v_d: InputPort
    a_d: InputPort
    tau: InputPort
    nominal_terms: CacheEntry

    def Estimates(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(vhat_e, deltahat) of the context's continuous state."""
        x = context.get_continuous_state_vector().value()
        return x[: self.n], x[self.n :]

    def VelocityError(self, context: Context) -> np.ndarray:
        """v_e = v - v_d."""
        return self.v.Eval(context) - self.v_d.Eval(context)

    def NominalAcceleration(self, context: Context) -> np.ndarray:
        """M*^-1 (tau - C* v)."""
        terms = self.nominal_terms.Eval(context)
        return terms.Solve(self.tau.Eval(context) - terms.bias)

    def VelocityErrorAndDrift(self, context: Context):
        """vtilde = vhat_e - v_e of the state and (27)'s drift M*^-1 (tau - C* v)
        + deltahat - a_d."""
        vhat_e, deltahat = self.Estimates(context)
        vtilde = vhat_e - self.VelocityError(context)
        drift = self.NominalAcceleration(context) + deltahat - self.a_d.Eval(context)
        return vtilde, drift


def DeclareObserverInputs(system: LeafSystem, nominal: ReducedModel) -> ObserverInputs:
    """Declares on `system` the observer's input ports q, v, v_d, a_d and tau, its
    continuous state [vhat_e; deltahat] (2n) and its nominal terms cache."""
    n = nominal.num_reduced()
    q, v, v_d, a_d, tau = (
        system.DeclareVectorInputPort(name, n)
        for name in ("q", "v", "v_d", "a_d", "tau")
    )
    system.DeclareContinuousState(2 * n)
    terms = DeclareNominalTermsCache(system, nominal, q, v)
    return ObserverInputs(n, q, v, v_d, a_d, tau, terms)


class ObserverPortAccessors:
    """The accessors of an observer LeafSystem (this module's and the
    exact-sliding one): its nominal model and parameters, its ports, and
    `SetInitialEstimate`. The system stores `_nominal`, `_parameters`, `_n`,
    `_inputs` (ObserverInputs) and its output ports `_vhat_e`, `_deltahat`."""

    def nominal(self) -> ReducedModel:
        return self._nominal

    def parameters(self) -> FixedTimeObserverParameters:
        return self._parameters

    def get_q_input_port(self) -> InputPort:
        return self._inputs.q

    def get_v_input_port(self) -> InputPort:
        return self._inputs.v

    def get_v_d_input_port(self) -> InputPort:
        return self._inputs.v_d

    def get_a_d_input_port(self) -> InputPort:
        return self._inputs.a_d

    def get_tau_input_port(self) -> InputPort:
        return self._inputs.tau

    def get_vhat_e_output_port(self) -> OutputPort:
        return self._vhat_e

    def get_deltahat_output_port(self) -> OutputPort:
        return self._deltahat

    def SetInitialEstimate(self, context: Context, *, vhat_e, deltahat) -> None:
        """Sets the observer state [vhat_e; deltahat] in `context` (this
        system's; an exact-sliding observer's modes follow from it when the
        simulation initializes)."""
        context.SetContinuousState(
            ObserverEstimateVector(self._n, vhat_e=vhat_e, deltahat=deltahat)
        )


class FixedTimeDisturbanceObserver(ObserverPortAccessors, LeafSystem):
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

    `ExactSlidingDisturbanceObserver` (systems.event_driven) declares the same
    inputs and state (`DeclareObserverInputs`) and integrates the sliding phases
    exactly, given the true lumped disturbance.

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
        inputs = self._inputs = DeclareObserverInputs(self, nominal)
        n = self._n = inputs.n
        self._vhat_e = self.DeclareVectorOutputPort(
            "vhat_e",
            n,
            lambda context, out: out.SetFromVector(inputs.Estimates(context)[0]),
            prerequisites_of_calc={self.xc_ticket()},
        )
        self._deltahat = self.DeclareVectorOutputPort(
            "deltahat",
            n,
            lambda context, out: out.SetFromVector(inputs.Estimates(context)[1]),
            prerequisites_of_calc={self.xc_ticket()},
        )

    def CalcNominalAcceleration(self, context: Context) -> np.ndarray:
        """M*^-1 (tau - C* v) at `context`'s inputs."""
        return self._inputs.NominalAcceleration(context)

    def CalcVelocityErrorAndDrift(self, context: Context):
        """vtilde = vhat_e - v_e of the state and (27)'s drift M*^-1 (tau - C* v)
        + deltahat - a_d."""
        return self._inputs.VelocityErrorAndDrift(context)

    def DoCalcTimeDerivatives(
        self, context: Context, derivatives: ContinuousState
    ) -> None:
        vtilde, drift = self.CalcVelocityErrorAndDrift(context)
        rates = CalcObserverRates(self._parameters, vtilde, drift)
        derivatives.get_mutable_vector().SetFromVector(np.concatenate(rates))
