"""The lumped disturbance (13) as the simulated plant realises it."""

from pydrake.systems.framework import BasicVector, Context, InputPort, LeafSystem

from systems.fixed_time_laws import CalcLumpedDisturbance
from systems.nominal_terms import EvalFiniteInput
from systems.reduced_model import ReducedModel, RequireReducedModel
from systems.small_linalg import Solve

__all__ = ["LumpedDisturbanceMonitor"]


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
        self._nominal = nominal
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
        # delta is the only output and a logger its usual reader (at every
        # logged sample): one LU solve, no cache entry or factorization to
        # reuse. The model's own memo shares M*, C* v with a controller that
        # samples the same (q, v).
        M, bias = self._nominal.CalcMassMatrixAndBiasTermUnchecked(
            EvalFiniteInput(self, self._q, context),
            EvalFiniteInput(self, self._v, context),
        )
        predicted = Solve(M, self._tau.Eval(context) - bias)
        output.SetFromVector(CalcLumpedDisturbance(self._vdot.Eval(context), predicted))
