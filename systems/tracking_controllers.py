"""The paper's tracking controllers as Drake LeafSystems.

Both laws have the computed-torque form tau = M*(q) (u + a_d) + C*(q, v) v with
an error acceleration u(q_e, v_e): the fixed-time PD-like law (17) and the
conventional sliding-mode law (38)-(40). With a ``deltahat`` input the torque is
compensated by the disturbance estimate as in (30): tau_c = tau - M*(q) deltahat.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, Context, InputPort, LeafSystem

from systems.arguments import ValidatedArgument
from systems.fixed_time_laws import (
    CalcComputedTorque,
    CalcFixedTimePDAcceleration,
    CalcRobustTorque,
    CalcSlidingModeAcceleration,
    FixedTimePDParameters,
    SlidingModeParameters,
)
from systems.nominal_terms import DeclareNominalTermsCache
from systems.ports import DeclareTrackingInputs
from systems.reduced_model import ReducedModel, RequireReducedModel

__all__ = ["FixedTimePDController", "SlidingModeController"]


class _ComputedTorqueController(LeafSystem):
    """Inputs q, v, q_d, v_d, a_d [, deltahat]; output tau (see subclasses)."""

    def __init__(self, *, nominal: ReducedModel, compensate_disturbance: bool):
        super().__init__()
        self._nominal = RequireReducedModel(
            "nominal", nominal, example="LoadReducedModel(PLANAR_NOMINAL_SDF)"
        )
        n = self._n = nominal.num_reduced()
        self._q, self._v, self._q_d, self._v_d, self._a_d = DeclareTrackingInputs(
            self, n
        )
        self._deltahat = (
            self.DeclareVectorInputPort("deltahat", n)
            if compensate_disturbance
            else None
        )
        self._nominal_terms = DeclareNominalTermsCache(self, nominal, self._q, self._v)
        self._tau = self.DeclareVectorOutputPort("tau", n, self._CalcTau)

    def nominal(self) -> ReducedModel:
        return self._nominal

    def get_q_input_port(self) -> InputPort:
        return self._q

    def get_v_input_port(self) -> InputPort:
        return self._v

    def get_q_d_input_port(self) -> InputPort:
        return self._q_d

    def get_v_d_input_port(self) -> InputPort:
        return self._v_d

    def get_a_d_input_port(self) -> InputPort:
        return self._a_d

    def get_deltahat_input_port(self) -> InputPort:
        if self._deltahat is None:
            raise RuntimeError(
                f"{self.get_name()} was built without compensate_disturbance=True, so "
                "it has no deltahat input"
            )
        return self._deltahat

    def get_tau_output_port(self):
        return self._tau

    def _CalcErrorAcceleration(self, q_e, v_e) -> np.ndarray:
        raise NotImplementedError

    def CalcErrorAcceleration(self, context: Context) -> np.ndarray:
        """u(q_e, v_e): the commanded error acceleration at `context`'s inputs."""
        q_e = self._q.Eval(context) - self._q_d.Eval(context)
        v_e = self._v.Eval(context) - self._v_d.Eval(context)
        return self._CalcErrorAcceleration(q_e, v_e)

    def _CalcTau(self, context: Context, output: BasicVector) -> None:
        terms = self._nominal_terms.Eval(context)
        tau = CalcComputedTorque(
            terms.mass_matrix,
            terms.bias,
            self.CalcErrorAcceleration(context),
            self._a_d.Eval(context),
        )
        if self._deltahat is not None:
            tau = CalcRobustTorque(terms.mass_matrix, tau, self._deltahat.Eval(context))
        output.SetFromVector(tau)


class FixedTimePDController(_ComputedTorqueController):
    """The nominal fixed-time PD-like controller (17) of Yao (2022):

        tau = -M*(q) (k1 sig^a1(q_e) + k2 sig^a2(v_e) + h1 sig^b1(q_e)
                      + h2 sig^b2(v_e)) + M*(q) a_d + C*(q, v) v,

    with q_e = q - q_d, v_e = v - v_d and the nominal model M*, C* of `nominal`.
    With ``compensate_disturbance=True`` it has a ``deltahat`` input and outputs the
    robust torque (30), tau_c = tau - M*(q) deltahat (the deltahat port exists only
    then).

    .. pydrake_system::

        name: FixedTimePDController
        input_ports: [q, v, q_d, v_d, a_d, deltahat]
        output_ports: [tau]
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        parameters: FixedTimePDParameters,
        compensate_disturbance: bool = False,
    ):
        self._parameters = ValidatedArgument(
            "parameters", parameters, FixedTimePDParameters
        )
        self._exponents = self._parameters.Exponents()
        super().__init__(nominal=nominal, compensate_disturbance=compensate_disturbance)
        self.set_name("fixed_time_pd_controller")

    def parameters(self) -> FixedTimePDParameters:
        return self._parameters

    def _CalcErrorAcceleration(self, q_e, v_e):
        return CalcFixedTimePDAcceleration(self._parameters, q_e, v_e, self._exponents)


class SlidingModeController(_ComputedTorqueController):
    """The conventional sliding-mode controller (38)-(40) of Yao (2022):

        s = v_e + mu q_e,
        tau = -M*(q) (k s + eta sat(s / eps)) + M*(q) a_d + C*(q, v) v,

    sat being the paper's boundary layer (40) in place of sgn.

    .. pydrake_system::

        name: SlidingModeController
        input_ports: [q, v, q_d, v_d, a_d]
        output_ports: [tau]
    """

    def __init__(self, *, nominal: ReducedModel, parameters: SlidingModeParameters):
        self._parameters = ValidatedArgument(
            "parameters", parameters, SlidingModeParameters
        )
        super().__init__(nominal=nominal, compensate_disturbance=False)
        self.set_name("sliding_mode_controller")

    def parameters(self) -> SlidingModeParameters:
        return self._parameters

    def _CalcErrorAcceleration(self, q_e, v_e):
        return CalcSlidingModeAcceleration(self._parameters, q_e, v_e)
