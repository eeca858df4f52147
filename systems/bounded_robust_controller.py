"""A bounded, rate-limited robust fixed-time controller with anti-windup and a
stuck-actuator detector: the sampled-data law (30) of Yao (2022) made to
survive real actuators (docs/bounded_robust.md).

The Monte Carlo study (docs/realistic_loop.md) found windup through the
observer: the torque that the actuator does not apply appears in the lumped
disturbance (13), the observer (27) estimates it and (30) commands more. This
controller changes three things and keeps the rest of
`SampledRobustFixedTimeController` (the implicit observer step, the held
torque, the gains):

(a) Anti-windup. The observer's model is driven by the torque the actuator
    applies, not by an unbounded command: the command itself respects the
    limits given (b), so without a fault the actuator applies it exactly and
    no deficit can enter the lumped disturbance; a coordinate whose actuator
    stops following (a stuck actuator, (c)) drives the observer with the
    measured applied torque (input ``tau_applied``: the actuator model's
    output, or a measured torque). Over the interval (t_k, t_k+1) the drift is

        drift_k = M*_k^-1 (tau_o,k - C*_k v_k) - a_d,k
                = drift_k(tau_c,k) + M*_k^-1 (tau_o,k - tau_c,k),

    tau_o,i = tau_a,i for a stuck coordinate i, tau_c,i otherwise (the
    observer input of a disturbance-observer-based controller is the plant
    input: Chen, Yang, Guo and Li 2016, Sec. IV; the anti-windup principle that
    the controller's states are driven by the input the plant receives:
    Hippe 2006, Ch. 2-3; Galeani, Tarbouriech, Turner and Zaccarian 2009).
    Loss of effectiveness and a bias are then the deficit tau_a - tau_c of a
    bounded command, a bounded disturbance that deltahat estimates and the
    law compensates within the slack of (b): absorbed, not wound up.

(b) Bounded and rate-limited by design. With torque limits L (per
    coordinate), the computed torque is split into its feedforward
    tau_0 = M* (a_d - deltahat) + C* v and the feedback M* u; the slack
    s_i = L_i - |tau_0,i| bounds the feedback, and u is the PD-like
    acceleration of (17) with its position part and its velocity part each
    saturated per coordinate at the level

        A = (1/2) min_i s_i / sum_j |M*_ij|,   u = -sat_A(P(q_e)) - sat_A(D(v_e)),

    P(q) = k1 sig^a1(q) + h1 sig^b1(q), D(v) = k2 sig^a2(v) + h2 sig^b2(v)
    (`CalcBoundedAcceleration`), so that |tau_c,i| <= L_i for any state
    whenever s > 0 (`CalcBoundedTorque`; a closed form, checked by the
    tests). Saturating the position and the velocity terms separately keeps
    the energy argument of saturated PD control of manipulators (Hong, Xu and
    Huang 2002; Su, Mueller and Zheng 2010): with a constant level A,
    V = int_0^q sat_A(P) + |v|^2/2 has V' = -v sat_A(D(v)) <= 0 for the
    error double integrator q'' = u, so the motion is bounded for any initial
    error and reaches the unsaturated region |P(q_e)|, |D(v_e)| < A, where
    the law is (17) itself and Theorem 1's fixed-time convergence applies
    (the nested-saturation idea of Teel 1992 for bounded controls). The
    region where the limits can hold the disturbance is s > 0, i.e.
    |M* (a_d - deltahat) + C* v|_i < L_i: where it fails (output
    ``authority_exceeded``), the controller says so and clips the command to
    the limits. With rate limits R, the command then moves from the last
    command by at most R_i T per sample (a rate-limited command, which the
    actuator then follows exactly). Without limits the law is (30), sample
    for sample (the same trajectory as `SampledRobustFixedTimeController`).

(c) Faults. Loss of effectiveness and a bias are absorbed as disturbance
    (a), where the slack of (b) suffices. A stuck actuator (applied torque
    constant while the command moves) is detected: coordinate i is reported
    stuck (output ``stuck``, latched) after `stuck_samples` consecutive
    samples in which |tau_a,i change| <= `stuck_tolerance` while the command
    changed by more than `stuck_command_change`; from then on its command is
    held at the applied torque and the observer uses the applied torque for
    it (a) (that coordinate is no longer controllable; the others keep their
    law, without reallocation of the coupling yet).

References: Yao, Q. (2022), the paper reproduced here; Chen, W.-H., Yang, J.,
Guo, L., Li, S. (2016), Disturbance-observer-based control and related
methods - an overview, IEEE Trans. Industrial Electronics 63(2), 1083-1095;
Hippe, P. (2006), Windup in Control, Springer; Galeani, S., Tarbouriech, S.,
Turner, M., Zaccarian, L. (2009), A tutorial on modern anti-windup design,
European Journal of Control 15(3-4), 418-440; Hong, Y., Xu, Y., Huang, J.
(2002), Finite-time control for robot manipulators, Systems & Control Letters
46(4), 243-253; Su, Y., Mueller, P. C., Zheng, C. (2010), Global asymptotic
saturated PID control for robot manipulators, IEEE Trans. Control Systems
Technology 18(6), 1280-1288; Teel, A. R. (1992), Global stabilization and
restricted tracking for multiple integrators with bounded controls, Systems &
Control Letters 18(3), 165-171.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import (
    Context,
    DiscreteValues,
    EventStatus,
    InputPort,
    LeafSystem,
    OutputPort,
)

from systems.arguments import (
    ObserverEstimateVector,
    RequireFinitePositive,
    RequireNumberList,
    RequireSamplingPeriod,
)
from systems.fixed_time_laws import (
    CalcComputedTorque,
    CalcFixedTimePDAcceleration,
    CalcRobustTorque,
    FixedTimeObserverParameters,
    FixedTimePDParameters,
    sig,
)
from systems.nominal_terms import EvalFiniteInput
from systems.ports import DeclareTrackingInputs
from systems.reduced_model import ReducedModel
from systems.robust_arguments import ValidatedRobustArguments
from systems.sampled_robust_controller import ImplicitObserverStep
from systems.small_linalg import Solve

__all__ = [
    "BoundedRobustParameters",
    "CalcBoundedAcceleration",
    "CalcBoundedTorque",
    "ScaleFactor",
    "RateLimitedCommand",
    "AppliedTorqueDrift",
    "BoundedRobustFixedTimeController",
]


@dataclasses.dataclass
class BoundedRobustParameters:
    """The limits the controller is given and its stuck-actuator detector."""

    # Per coordinate |tau_c,i| <= torque_limit_i (N m), finite > 0; empty:
    # unlimited (no saturation of the law).
    torque_limit: list[float] = dataclasses.field(default_factory=list)
    # The saturation level of (17)'s position and velocity parts, as a factor
    # on the acceleration authority min_i s_i / M*_ii (module docstring (b)),
    # a finite number > 0.
    level_factor: float = 2.0
    # Per coordinate |dtau_c,i/dt| <= rate_limit_i (N m/s), finite > 0, applied
    # per sample; empty: unlimited.
    rate_limit: list[float] = dataclasses.field(default_factory=list)
    # A coordinate is reported stuck after this many consecutive samples with
    # its applied torque unchanged (within stuck_tolerance, N m) while its
    # command changed by more than stuck_command_change (N m).
    stuck_samples: int = 20
    stuck_tolerance: float = 1e-9
    stuck_command_change: float = 1e-6

    def __post_init__(self):
        for name in ("torque_limit", "rate_limit"):
            RequireNumberList(
                f"BoundedRobustParameters.{name}",
                getattr(self, name),
                check=lambda x: x > 0,
                what="finite numbers > 0 (empty: unlimited)",
            )
        if not (
            isinstance(self.stuck_samples, int)
            and not isinstance(self.stuck_samples, bool)
            and self.stuck_samples >= 1
        ):
            raise ValueError(
                f"BoundedRobustParameters.stuck_samples={self.stuck_samples!r} must "
                "be an integer >= 1"
            )
        RequireFinitePositive("BoundedRobustParameters.level_factor", self.level_factor)
        RequireFinitePositive(
            "BoundedRobustParameters.stuck_tolerance", self.stuck_tolerance
        )
        RequireFinitePositive(
            "BoundedRobustParameters.stuck_command_change", self.stuck_command_change
        )


def CalcBoundedAcceleration(
    p: FixedTimePDParameters, q_e: np.ndarray, v_e: np.ndarray, level: float
) -> np.ndarray:
    """-(sat_level(k1 sig^a1(q_e) + h1 sig^b1(q_e)) + sat_level(k2 sig^a2(v_e)
    + h2 sig^b2(v_e))): (17)'s acceleration with its position and velocity
    parts saturated at `level` (>= 0; inf: (17) itself, bit for bit)."""
    if level == np.inf:
        return CalcFixedTimePDAcceleration(p, q_e, v_e)
    alpha1, alpha2, beta1, beta2 = p.Exponents()
    position = p.k1 * sig(q_e, alpha1) + p.h1 * sig(q_e, beta1)
    velocity = p.k2 * sig(v_e, alpha2) + p.h2 * sig(v_e, beta2)
    return -(np.clip(position, -level, level) + np.clip(velocity, -level, level))


def CalcBoundedTorque(
    p: FixedTimePDParameters,
    M: np.ndarray,
    bias: np.ndarray,
    q_e: np.ndarray,
    v_e: np.ndarray,
    a_d: np.ndarray,
    deltahat: np.ndarray,
    torque_limit: np.ndarray | None,
    level_factor: float = 2.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(tau_c, authority_exceeded): (30) with `CalcBoundedAcceleration` at the
    level A = level_factor min_i s_i / M_ii, s = L - |tau_0|, tau_0 = M (a_d -
    deltahat) + bias, its feedback M u then scaled by the largest lambda in
    [0, 1] that keeps tau_0 + lambda M u within L (`ScaleFactor`), so |tau_c|
    <= L whenever s > 0; where some s_i <= 0 the feedback is dropped, the
    command is clipped to L and that coordinate is flagged (1.0).
    torque_limit None: (30) unchanged, no flags."""
    n = len(q_e)
    if torque_limit is None:
        u = CalcFixedTimePDAcceleration(p, q_e, v_e)
        return CalcRobustTorque(M, CalcComputedTorque(M, bias, u, a_d), deltahat), (
            np.zeros(n)
        )
    feedforward = M @ (a_d - deltahat) + bias
    slack = torque_limit - np.abs(feedforward)
    exceeded = (slack <= 0.0).astype(float)
    level = level_factor * max(0.0, float(np.min(slack / np.diag(M))))
    u = CalcBoundedAcceleration(p, q_e, v_e, level)
    feedback = M @ u
    tau_c = feedforward + ScaleFactor(feedforward, feedback, torque_limit) * feedback
    tau_c = np.clip(tau_c, -torque_limit, torque_limit)
    return tau_c, exceeded


def ScaleFactor(
    feedforward: np.ndarray, feedback: np.ndarray, torque_limit: np.ndarray
) -> float:
    """The largest lambda in [0, 1] with |feedforward + lambda feedback| <=
    torque_limit per coordinate (0 where the feedforward alone exceeds it)."""
    room = np.where(feedback > 0.0, torque_limit - feedforward,
                    -torque_limit - feedforward)  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(feedback != 0.0, room / feedback, np.inf)
    return float(np.clip(np.min(ratios, initial=1.0), 0.0, 1.0))


def RateLimitedCommand(
    tau: np.ndarray, previous: np.ndarray, max_step: np.ndarray | None
) -> np.ndarray:
    """previous + clip(tau - previous, -max_step, max_step) (None: tau)."""
    if max_step is None:
        return tau
    return previous + np.clip(tau - previous, -max_step, max_step)


def AppliedTorqueDrift(
    drift_commanded: np.ndarray,
    M_inverse: np.ndarray,
    tau_c: np.ndarray,
    tau_observed: np.ndarray,
) -> np.ndarray:
    """The observer's drift over the last interval with the torque tau_o it
    takes as applied: M*^-1 (tau_o - C* v) - a_d = drift(tau_c) + M*^-1
    (tau_o - tau_c) (exactly drift(tau_c) when tau_o = tau_c)."""
    return drift_commanded + M_inverse @ (tau_observed - tau_c)


class BoundedRobustFixedTimeController(LeafSystem):
    """The bounded robust controller of the module docstring, sampled every
    `period` seconds (the torque held between samples, the observer (27)
    stepped implicitly as in `SampledRobustFixedTimeController`, driven by the
    applied torque). ``tau_applied`` is read at each sample: the torque applied
    over the interval that ends there (connect the actuator model's output, or
    the controller's own ``tau_c`` without one: no algebraic loop, tau_c is a
    state output). ``stuck`` and ``authority_exceeded`` are 0/1 per
    coordinate (stuck: latched).

    .. pydrake_system::

        name: BoundedRobustFixedTimeController
        input_ports: [q, v, q_d, v_d, a_d, tau_applied]
        output_ports: [tau_c, deltahat, vhat_e, stuck, authority_exceeded]
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        pd_parameters: FixedTimePDParameters,
        observer_parameters: FixedTimeObserverParameters,
        parameters: BoundedRobustParameters,
        period: float = 1e-3,
    ):
        super().__init__()
        self._nominal, self._pd, self._observer = ValidatedRobustArguments(
            nominal, pd_parameters, observer_parameters
        )
        if not isinstance(parameters, BoundedRobustParameters):
            raise TypeError(
                f"parameters={parameters!r} must be a BoundedRobustParameters"
            )
        self._parameters = parameters = dataclasses.replace(parameters)
        self._period = RequireSamplingPeriod(period)
        self.set_name("bounded_robust_fixed_time_controller")
        n = self._n = nominal.num_reduced()
        for name in ("torque_limit", "rate_limit"):
            values = getattr(parameters, name)
            if values and len(values) != n:
                raise ValueError(
                    f"BoundedRobustParameters.{name} has {len(values)} entries; the "
                    f"model has {n} reduced coordinates"
                )
        self._limit = (
            np.asarray(parameters.torque_limit, float)
            if parameters.torque_limit
            else None
        )
        self._max_step = (
            np.asarray(parameters.rate_limit, float) * self._period
            if parameters.rate_limit
            else None
        )
        self._q, self._v, self._q_d, self._v_d, self._a_d = DeclareTrackingInputs(
            self, n
        )
        self._tau_applied = self.DeclareVectorInputPort("tau_applied", n)
        # Blocks: 0 vhat_e, 1 deltahat, 2 tau_c, 3 drift (commanded), 4 M*^-1
        # (n x n, row-major), 5 last applied torque, 6 stuck counter, 7 stuck,
        # 8 authority exceeded.
        sizes = (n, n, n, n, n * n, n, n, n, n)
        self._groups = [self.DeclareDiscreteState(size) for size in sizes]
        self.DeclareInitializationDiscreteUpdateEvent(self._Initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            self._period, self._period, self._Sample
        )
        self._tau_c = self.DeclareStateOutputPort("tau_c", self._groups[2])
        self.DeclareStateOutputPort("deltahat", self._groups[1])
        self.DeclareStateOutputPort("vhat_e", self._groups[0])
        self.DeclareStateOutputPort("stuck", self._groups[7])
        self.DeclareStateOutputPort("authority_exceeded", self._groups[8])

    def period(self) -> float:
        return self._period

    def parameters(self) -> BoundedRobustParameters:
        return dataclasses.replace(self._parameters)

    def get_tau_c_output_port(self) -> OutputPort:
        return self._tau_c

    def get_tau_applied_input_port(self) -> InputPort:
        return self._tau_applied

    def _Block(self, context: Context, k: int) -> np.ndarray:
        return context.get_discrete_state(self._groups[k]).value()

    def SetInitialEstimate(self, context: Context, *, vhat_e, deltahat) -> None:
        """Sets the observer part of the discrete state; the torque follows at
        the initialization event."""
        n = self._n
        values = ObserverEstimateVector(n, vhat_e=vhat_e, deltahat=deltahat)
        context.SetDiscreteState(int(self._groups[0]), values[:n])
        context.SetDiscreteState(int(self._groups[1]), values[n:])

    def _Torque(self, context: Context, deltahat, v, v_e, previous):
        """(tau_c, drift, M^-1, authority exceeded) at the measurement and the
        estimate; `previous`: the last command (None at initialization: the
        stage at rest, 0)."""
        q = EvalFiniteInput(self, self._q, context)
        a_d = self._a_d.Eval(context)
        M, bias = self._nominal.CalcMassMatrixAndBiasTermUnchecked(q, v)
        tau_c, exceeded = CalcBoundedTorque(
            self._pd, M, bias, q - self._q_d.Eval(context), v_e, a_d, deltahat,
            self._limit, self._parameters.level_factor,
        )  # fmt: skip
        tau_c = RateLimitedCommand(tau_c, previous, self._max_step)
        drift = Solve(M, tau_c - bias) - a_d
        return tau_c, drift, np.linalg.inv(M).ravel(), exceeded

    def _Write(self, discrete_state: DiscreteValues, values) -> None:
        for k, value in values.items():
            discrete_state.get_mutable_vector(int(self._groups[k])).SetFromVector(value)

    def _Initialize(self, context: Context, discrete_state: DiscreteValues):
        v = EvalFiniteInput(self, self._v, context)
        v_e = v - self._v_d.Eval(context)
        deltahat = self._Block(context, 1)
        tau_c, drift, M_inverse, exceeded = self._Torque(
            context, deltahat, v, v_e, np.zeros(self._n)
        )
        self._Write(discrete_state, {2: tau_c, 3: drift, 4: M_inverse,
                                     5: np.zeros(self._n), 8: exceeded})  # fmt: skip
        return EventStatus.Succeeded()

    def _DetectStuck(self, context: Context, applied: np.ndarray, tau_c_new):
        """(counter, stuck) after this sample."""
        p = self._parameters
        previous_applied = self._Block(context, 5)
        command_moved = np.abs(tau_c_new - self._Block(context, 2))
        frozen = (np.abs(applied - previous_applied) <= p.stuck_tolerance) & (
            command_moved > p.stuck_command_change
        )
        counter = np.where(frozen, self._Block(context, 6) + 1.0, 0.0)
        stuck = np.maximum(
            self._Block(context, 7), (counter >= p.stuck_samples).astype(float)
        )
        return counter, stuck

    def _Sample(self, context: Context, discrete_state: DiscreteValues):
        n = self._n
        v = EvalFiniteInput(self, self._v, context)
        v_e = v - self._v_d.Eval(context)
        applied = self._tau_applied.Eval(context)
        stuck_before = self._Block(context, 7) > 0.0
        tau_c_last = self._Block(context, 2)
        drift = AppliedTorqueDrift(
            self._Block(context, 3),
            self._Block(context, 4).reshape(n, n),
            tau_c_last,
            np.where(stuck_before, applied, tau_c_last),
        )
        vhat_e, deltahat, _ = ImplicitObserverStep(
            self._observer, self._period, self._Block(context, 0),
            self._Block(context, 1), drift, v_e,
        )  # fmt: skip
        tau_c, drift_next, M_inverse, exceeded = self._Torque(
            context, deltahat, v, v_e, self._Block(context, 2)
        )
        counter, stuck = self._DetectStuck(context, applied, tau_c)
        if stuck.any():
            # Hold a stuck coordinate's command at its applied torque.
            held = np.where(stuck > 0.0, applied, tau_c)
            drift_next = AppliedTorqueDrift(
                drift_next, M_inverse.reshape(n, n), tau_c, held
            )
            tau_c = held
        self._Write(discrete_state, {0: vhat_e, 1: deltahat, 2: tau_c,
                                     3: drift_next, 4: M_inverse, 5: applied,
                                     6: counter, 7: stuck, 8: exceeded})  # fmt: skip
        return EventStatus.Succeeded()
