"""The lumped disturbance (13) as the simulated plant realises it."""

from pydrake.systems.framework import BasicVector, Context, InputPort, LeafSystem

from systems.fixed_time_laws import CalcLumpedDisturbance
from systems.nominal_terms import DeclareNominalTermsCache
from systems.reduced_model import ReducedModel, RequireReducedModel


class LumpedDisturbanceMonitor(LeafSystem):
    """delta = vdot - M*^-1 (tau - C* v): the part of the plant's actual reduced
    acceleration vdot that the nominal model does not predict for the applied
    torque tau (the controller's tau_c; the external disturbance d is part of
    delta). This is the signal the observer estimates (the paper's Figure 7).

    .. pydrake_system::

        name: LumpedDisturbanceMonitor
        input_ports:
        - q
        - v
        - vdot
        - tau
        output_ports:
        - delta
    """

    def __init__(self, *, nominal: ReducedModel):
        super().__init__()
        RequireReducedModel("nominal", nominal)
        self.set_name("lumped_disturbance_monitor")
        n = nominal.num_reduced()
        self._q = self.DeclareVectorInputPort("q", n)
        self._v = self.DeclareVectorInputPort("v", n)
        self._vdot = self.DeclareVectorInputPort("vdot", n)
        self._tau = self.DeclareVectorInputPort("tau", n)
        self._nominal_terms = DeclareNominalTermsCache(self, nominal, self._q, self._v)
        self._delta = self.DeclareVectorOutputPort("delta", n, self._CalcDelta)

    def get_q_input_port(self) -> InputPort:
        return self._q

    def get_v_input_port(self) -> InputPort:
        return self._v

    def get_vdot_input_port(self) -> InputPort:
        return self._vdot

    def get_tau_input_port(self) -> InputPort:
        return self._tau

    def get_delta_output_port(self):
        return self._delta

    def _CalcDelta(self, context: Context, output: BasicVector) -> None:
        terms = self._nominal_terms.Eval(context)
        predicted = terms.Solve(self._tau.Eval(context) - terms.bias)
        output.SetFromVector(CalcLumpedDisturbance(self._vdot.Eval(context), predicted))
