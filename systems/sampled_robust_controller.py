"""The robust fixed-time integrated controller (30) as a sampled-data system:
torque held between samples (zero-order hold) and the observer (27) discretized
implicitly, with the set-valued sgn, so that it does not chatter.

At each sample t_k+1 (period T) with the measurement v_e,k+1, backward Euler on
(27) with the model acceleration of the last interval held (explicit),

    vhat_k+1  = vhat_k + T (drift_k + deltahat_k+1 - mu1 phi1(e_k+1)),
    deltahat_k+1 = deltahat_k - T mu2 (s_k+1 / 2 + phi2(e_k+1)),  s_k+1 in Sgn(e_k+1),
    e_k+1 = vhat_k+1 - v_e,k+1,

with phi1(e) = sig^1/2(e) + gamma sig^3/2(e), phi2(e) = 2 gamma e + 3/2 gamma^2
sig^2(e), drift_k = M*^-1 (tau_c,k - C* v_k) - a_d,k, reduces per coordinate to

    g(e) + (T^2 mu2 / 2) s = w,   g(e) = e + T mu1 phi1(e) + T^2 mu2 phi2(e),
    w = vhat_k - v_e,k+1 + T (drift_k + deltahat_k).

g is odd and increasing, so the inclusion has one solution: e = 0 and
s = 2 w / (T^2 mu2) if |w| <= T^2 mu2 / 2 (the discrete sliding mode: exactly
zero error, no chattering), else s = sgn(w) and g(e) = w - s T^2 mu2 / 2.
"""

import math

import numpy as np
from pydrake.systems.framework import (
    Context,
    DiscreteValues,
    EventStatus,
    InputPort,
    LeafSystem,
    OutputPort,
)

from systems.arguments import ObserverEstimateVector, RequireSamplingPeriod
from systems.fixed_time_laws import (
    CalcComputedTorque,
    CalcFixedTimePDAcceleration,
    CalcObserverDisturbanceInjection,
    CalcRobustTorque,
    FixedTimeObserverParameters,
    FixedTimePDParameters,
)
from systems.nominal_terms import EvalFiniteInput
from systems.ports import DeclareTrackingInputs
from systems.reduced_model import ReducedModel
from systems.robust_arguments import ValidatedRobustArguments
from systems.small_linalg import Solve

__all__ = ["ImplicitObserverStep", "SampledRobustFixedTimeController"]


def _SolveMagnitude(p: FixedTimeObserverParameters, period: float, r: float) -> float:
    """x >= 0 with x^2 + T mu1 (x + gamma x^3) + T^2 mu2 (2 gamma x^2 +
    3/2 gamma^2 x^4) = r (so that e = sgn(w) x^2 solves g(e) = w - s T^2 mu2/2);
    the left side is increasing and convex in x, so Newton's method from x = 0
    converges (after its first step, monotonically from the right)."""
    T, g = period, p.gamma
    a1, a2 = T * p.mu1, T * T * p.mu2

    def f(x):
        return (
            x * x + a1 * (x + g * x**3) + a2 * (2 * g * x * x + 1.5 * g * g * x**4) - r
        )

    def df(x):
        return 2 * x + a1 * (1 + 3 * g * x * x) + a2 * (4 * g * x + 6 * g * g * x**3)

    x = 0.0
    for _ in range(100):
        step = f(x) / df(x)
        x -= step
        if abs(step) <= 1e-15 * max(x, 1e-300):
            break
    return x


def ImplicitObserverStep(
    p: FixedTimeObserverParameters,
    period: float,
    vhat_e: np.ndarray,
    deltahat: np.ndarray,
    drift: np.ndarray,
    v_e_now: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One implicit (backward Euler, set-valued sgn) step of (27); returns
    (vhat_e, deltahat, s) at the new sample (s: the selected value of Sgn(e))."""
    T = period
    threshold = 0.5 * T * T * p.mu2
    w = vhat_e - v_e_now + T * (drift + deltahat)
    n = len(w)
    e = [0.0] * n
    s = [0.0] * n
    for i, wi in enumerate(w.tolist()):
        if abs(wi) <= threshold:
            s[i] = wi / threshold
        else:
            s[i] = si = math.copysign(1.0, wi)
            e[i] = si * _SolveMagnitude(p, T, abs(wi) - threshold) ** 2
    e, s = np.array(e), np.array(s)
    disturbance_step = CalcObserverDisturbanceInjection(p, e, s, scale=T)
    deltahat_next = deltahat - disturbance_step
    return v_e_now + e, deltahat_next, s


class SampledRobustFixedTimeController(LeafSystem):
    """The robust controller (30) sampled every `period` seconds: the torque is
    held between samples, the observer steps implicitly (module docstring). The
    discrete state is four groups of n, vhat_e, deltahat, tau_c and drift; each
    output is one of the first three (a state output port: copied by Drake, no
    Python call per sample).

    .. pydrake_system::

        name: SampledRobustFixedTimeController
        input_ports: [q, v, q_d, v_d, a_d]
        output_ports: [tau_c, deltahat, vhat_e]
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        pd_parameters: FixedTimePDParameters,
        observer_parameters: FixedTimeObserverParameters,
        period: float = 1e-3,
    ):
        super().__init__()
        self._nominal, self._pd, self._observer = ValidatedRobustArguments(
            nominal, pd_parameters, observer_parameters
        )
        self._period = RequireSamplingPeriod(period)
        self.set_name("sampled_robust_fixed_time_controller")
        self._exponents = self._pd.Exponents()
        n = self._n = nominal.num_reduced()
        self._q, self._v, self._q_d, self._v_d, self._a_d = DeclareTrackingInputs(
            self, n
        )
        # The blocks k = 0..3: vhat_e, deltahat, tau_c, drift.
        self._groups = [self.DeclareDiscreteState(n) for _ in range(4)]
        self.DeclareInitializationDiscreteUpdateEvent(self._Initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            self._period, self._period, self._Sample
        )
        self._tau_c = self.DeclareStateOutputPort("tau_c", self._groups[2])
        self._deltahat = self.DeclareStateOutputPort("deltahat", self._groups[1])
        self.DeclareStateOutputPort("vhat_e", self._groups[0])

    def period(self) -> float:
        return self._period

    def get_tau_c_output_port(self) -> OutputPort:
        return self._tau_c

    def get_deltahat_output_port(self) -> OutputPort:
        return self._deltahat

    def get_q_input_port(self) -> InputPort:
        return self._q

    def get_v_input_port(self) -> InputPort:
        return self._v

    def _Block(self, context: Context, k: int) -> np.ndarray:
        return context.get_discrete_state(self._groups[k]).value()

    def SetInitialEstimate(self, context: Context, *, vhat_e, deltahat) -> None:
        """Sets the observer part of the discrete state; the torque follows at
        the initialization event."""
        n = self._n
        values = ObserverEstimateVector(n, vhat_e=vhat_e, deltahat=deltahat)
        context.SetDiscreteState(int(self._groups[0]), values[:n])
        context.SetDiscreteState(int(self._groups[1]), values[n:])

    def _Torque(self, context: Context, deltahat: np.ndarray, v=None, v_e=None):
        """(tau_c, drift) at the current measurement and estimate (`v`, `v_e`:
        the v input's value and v - v_d, if the caller has evaluated them)."""
        q = EvalFiniteInput(self, self._q, context)
        if v is None:
            v = EvalFiniteInput(self, self._v, context)
            v_e = v - self._v_d.Eval(context)
        a_d = self._a_d.Eval(context)
        M, bias = self._nominal.CalcMassMatrixAndBiasTermUnchecked(q, v)
        u = CalcFixedTimePDAcceleration(
            self._pd, q - self._q_d.Eval(context), v_e, self._exponents
        )
        tau_c = CalcRobustTorque(M, CalcComputedTorque(M, bias, u, a_d), deltahat)
        drift = Solve(M, tau_c - bias) - a_d
        return tau_c, drift

    def _Write(self, discrete_state: DiscreteValues, vhat_e, deltahat, tau_c, drift):
        for group, value in zip(self._groups, (vhat_e, deltahat, tau_c, drift),
                                strict=True):  # fmt: skip
            discrete_state.get_mutable_vector(int(group)).SetFromVector(value)

    def _Initialize(self, context: Context, discrete_state: DiscreteValues):
        vhat_e, deltahat = self._Block(context, 0), self._Block(context, 1)
        self._Write(discrete_state, vhat_e, deltahat, *self._Torque(context, deltahat))
        return EventStatus.Succeeded()

    def _Sample(self, context: Context, discrete_state: DiscreteValues):
        v = EvalFiniteInput(self, self._v, context)
        v_e = v - self._v_d.Eval(context)
        vhat_e, deltahat, _ = ImplicitObserverStep(
            self._observer, self._period, self._Block(context, 0),
            self._Block(context, 1), self._Block(context, 3), v_e,
        )  # fmt: skip
        tau_c, drift = self._Torque(context, deltahat, v, v_e)
        self._Write(discrete_state, vhat_e, deltahat, tau_c, drift)
        return EventStatus.Succeeded()
