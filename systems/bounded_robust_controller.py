"""A bounded, rate-limited robust fixed-time controller with anti-windup and
actuator-fault tolerance: the sampled-data law (30) of Yao (2022) made to
survive real actuators (docs/bounded_robust.md; its equations in
systems.bounded_robust_laws).

The Monte Carlo study (docs/realistic_loop.md) found windup through the
observer: the torque that the actuator does not apply appears in the lumped
disturbance (13), the observer (27) estimates it and (30) commands more. This
controller changes three things and keeps the rest of
`SampledRobustFixedTimeController` (the implicit observer step, the held
torque, the gains):

(a) Anti-windup. The observer's model is driven by the torque the actuators
    applied (input ``tau_applied``: an actuator model's output, or a measured
    torque), not by the command. Over the interval (t_k, t_k+1) the drift is

        drift_k = M*_k^-1 (tau_a,k - C*_k v_k) - a_d,k
                = drift_k(tau_c,k) + M*_k^-1 (tau_a,k - tau_c,k)

    (`AppliedTorqueDrift`), so a deficit tau_a - tau_c never enters deltahat
    (the observer input of a disturbance-observer-based controller is the
    plant input: Chen, Yang, Guo and Li 2016, Sec. IV; the anti-windup
    principle that the controller's states are driven by the input the plant
    receives: Hippe 2006, Ch. 2-3; Galeani, Tarbouriech, Turner and Zaccarian
    2009).

(b) Bounded and rate-limited by design. With torque limits L (per
    coordinate), the torque is split into its feedforward tau_0 = M* (a_d -
    deltahat) + C* v and the feedback M* u; the slack s_i = L_i - |tau_0,i|
    bounds the feedback, and u is the PD-like acceleration of (17) with its
    position part and its velocity part each saturated at the level A =
    level_factor min_i s_i / M*_ii, u = -sat_A(P(q_e)) - sat_A(D(v_e)), the
    feedback then scaled into the limits (`CalcBoundedTorque`, `ScaleFactor`),
    so that |tau_c,i| <= L_i for any state whenever s > 0. Where some s_i <= 0
    (output ``authority_exceeded``) the controller says so and clips the
    command. Saturating the position and velocity parts separately keeps the
    energy argument of saturated PD control (Hong, Xu and Huang 2002; Su,
    Mueller and Zheng 2010; Teel 1992) for a constant level (docs page: what
    it covers). With rate limits R the command moves from the last one by at
    most R_i T per sample, (17)'s fractional powers are linear inside
    `rate_layer` (`LinearLayerSig`) and the compensation uses deltahat
    through a first-order filter of `rate_filter_time` (`FilteredEstimate`).
    Without limits and faults the law is (30), sample for sample (the same
    trajectory as `SampledRobustFixedTimeController`, bit for bit).

(c) Faults. From a coordinate's first departure of the applied torque from
    its command, tau_a = e tau_c + b is fitted by weighted least squares
    (`EstimateActuatorFault`) and the command is its inverse (tau - b) / e
    within the deliverable limit e L - |b|: a loss of effectiveness and a
    bias are absorbed (Zhang and Jiang 2008). A stuck actuator (applied
    torque constant over `stuck_samples` samples in a row while the commands
    it came from spanned more than `stuck_command_change`: `DetectStuck`) is
    reported (output ``stuck``, latched); its command is held at its applied
    torque and the law's torque is reallocated to the healthy coordinates so
    that their accelerations are the law's (`ReallocatedTorque`), before
    each healthy one's fault estimate is inverted. The stuck coordinate is no
    longer controlled.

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
Control Letters 18(3), 165-171; Zhang, Y., Jiang, J. (2008), Bibliographical
review on reconfigurable fault-tolerant control systems, Annual Reviews in
Control 32(2), 229-252.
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

from systems.actuator_model import ActuatorParameters
from systems.arguments import (
    ObserverEstimateVector,
    RequireFiniteNonnegative,
    RequireFinitePositive,
    RequireFraction,
    RequireNumberList,
    RequirePerCoordinate,
    RequireSamplingPeriod,
    ValidatedArgument,
)
from systems.bounded_robust_laws import (
    ActuatorFaultEstimate,
    ActuatorFaultSums,
    AppliedTorqueDrift,
    CalcBoundedTorque,
    DeliverableLimit,
    FilteredEstimate,
    InvertActuator,
    RateLimitedCommand,
    ReallocatedTorque,
    UpdateActuatorFaultSums,
)
from systems.fixed_time_laws import FixedTimeObserverParameters, FixedTimePDParameters
from systems.nominal_terms import EvalFiniteInput
from systems.ports import DeclareTrackingInputs
from systems.reduced_model import ReducedModel
from systems.robust_arguments import ValidatedRobustArguments
from systems.sampled_robust_controller import ImplicitObserverStep
from systems.small_linalg import Solve

__all__ = [
    "BoundedRobustDesign",
    "DetectStuck",
    "EstimateActuatorFault",
    "BoundedRobustFixedTimeController",
]


@dataclasses.dataclass
class BoundedRobustDesign:
    """The bounded robust controller's design settings (its limits are given
    apart, as an ActuatorParameters): the saturation level, the rate-limited
    design, the actuator-fault estimate and the stuck-actuator detector."""

    # The saturation level of (17)'s position and velocity parts, as a factor
    # on the acceleration authority min_i s_i / M*_ii (module docstring (b)),
    # a finite number > 0.
    level_factor: float = 2.0
    # Or a constant level (rad/s^2, finite >= 0; 0: the adaptive level above),
    # the case the convergence argument covers (docs/bounded_robust.md; the
    # region of attraction study computes one for given limits).
    fixed_level: float = 0.0
    # With a rate limit only (module docstring (b)): the widths (rad, rad/s) of
    # the linear layers of (17)'s fractional powers sig^a1(q_e), sig^a2(v_e),
    # finite >= 0 (0: none) ...
    rate_layer: list[float] = dataclasses.field(default_factory=lambda: [1e-3, 1e-2])
    # ... and the time constant (s, finite >= 0; 0: none) of the first-order
    # filter of deltahat in the torque (the observer itself is not filtered).
    rate_filter_time: float = 0.05
    # The actuator-fault estimate (module docstring (c)): a coordinate's fit
    # of tau_a = e tau_c + b starts at its first sample with |tau_a - tau_c| >
    # fault_tolerance (1 + |tau_c|) (N m); older pairs are weighted by
    # fault_forgetting in (0, 1] per sample; the prior e = 1, b = 0 has weight
    # fault_prior_weight (N m^2, > 0); e is used no lower than
    # fault_min_effectiveness in (0, 1].
    fault_tolerance: float = 1e-9
    fault_forgetting: float = 0.99
    fault_prior_weight: float = 1.0
    fault_min_effectiveness: float = 0.1
    # A coordinate is reported stuck after this many consecutive samples with
    # its applied torque unchanged (within stuck_tolerance, N m) while the
    # commands they came from spanned more than stuck_command_change (N m).
    stuck_samples: int = 20
    stuck_tolerance: float = 1e-9
    stuck_command_change: float = 1e-6

    def __post_init__(self):
        owner = "BoundedRobustDesign"
        RequireNumberList(
            f"{owner}.rate_layer", self.rate_layer, check=lambda x: x >= 0,
            what="finite numbers >= 0",
        )  # fmt: skip
        if len(self.rate_layer) != 2:
            raise ValueError(
                f"{owner}.rate_layer={self.rate_layer!r} must have 2 entries (the "
                "position and velocity widths)"
            )
        if not (
            isinstance(self.stuck_samples, int)
            and not isinstance(self.stuck_samples, bool)
            and self.stuck_samples >= 1
        ):
            raise ValueError(
                f"{owner}.stuck_samples={self.stuck_samples!r} must be an integer >= 1"
            )
        RequireFiniteNonnegative(f"{owner}.rate_filter_time", self.rate_filter_time)
        RequireFiniteNonnegative(f"{owner}.fixed_level", self.fixed_level)
        RequireFraction(f"{owner}.fault_forgetting", self.fault_forgetting)
        RequireFraction(
            f"{owner}.fault_min_effectiveness", self.fault_min_effectiveness
        )
        for name in ("level_factor", "fault_tolerance", "fault_prior_weight",
                     "stuck_tolerance", "stuck_command_change"):  # fmt: skip
            RequireFinitePositive(f"{owner}.{name}", getattr(self, name))


def DetectStuck(design: "BoundedRobustDesign", *, counter, low, high, stuck,
                previous_applied, applied, previous_command,
                command):  # fmt: skip
    """(counter, low, high, stuck) after a sample: a coordinate's counter
    counts the consecutive samples with its applied torque unchanged (within
    stuck_tolerance), [low, high] spans the commands those torques came from;
    it is stuck (latched) once the counter reaches stuck_samples with the
    span wider than stuck_command_change. The span, not each step: a command
    that moves and then rests at its limit (the inverse of a vanishing
    effectiveness estimate drives it there) still reveals the stuck
    actuator; one that never moved (a bias beyond the limit) does not."""
    frozen = np.abs(applied - previous_applied) <= design.stuck_tolerance
    starts = frozen & (counter == 0.0)
    low = np.where(
        starts, np.minimum(previous_command, command), np.minimum(low, command)
    )
    high = np.where(
        starts, np.maximum(previous_command, command), np.maximum(high, command)
    )
    counter = np.where(frozen, counter + 1.0, 0.0)
    reached = (counter >= design.stuck_samples) & (
        high - low > design.stuck_command_change
    )
    return counter, low, high, np.maximum(stuck, reached.astype(float))


def EstimateActuatorFault(design: "BoundedRobustDesign", *, sums, was_active,
                          command, applied):  # fmt: skip
    """(effectiveness, bias, active, sums) after the pair (command, applied): a
    coordinate's fit starts at its first departure |applied - command| >
    fault_tolerance (1 + |command|) (its sums restart there, from the prior
    alone); before it e = 1, b = 0 exactly. The effectiveness is the fit's,
    which may fall below fault_min_effectiveness (the controller inverts it
    no lower than that)."""
    n = len(command)
    departs = np.abs(applied - command) > design.fault_tolerance * (
        1.0 + np.abs(command)
    )
    active = was_active | departs
    if not active.any():
        return np.ones(n), np.zeros(n), active, ActuatorFaultSums.Zero(n)
    sums = UpdateActuatorFaultSums(
        sums, np.where(active, command, 0.0), np.where(active, applied, 0.0),
        design.fault_forgetting,
    )  # fmt: skip
    fresh = UpdateActuatorFaultSums(ActuatorFaultSums.Zero(n), command, applied, 1.0)
    starts = np.tile(active & ~was_active, 5)
    sums = ActuatorFaultSums.FromVector(np.where(starts, fresh.Vector(), sums.Vector()))
    effectiveness, bias = ActuatorFaultEstimate(sums, design.fault_prior_weight)
    return (
        np.where(active, effectiveness, 1.0),
        np.where(active, bias, 0.0),
        active,
        sums,
    )


#: The controller's output blocks (one discrete-state group each, of size n).
_OUTPUTS = ("vhat_e", "deltahat", "tau_c", "stuck", "authority_exceeded",
            "effectiveness", "bias")  # fmt: skip
#: Its memory (one group), in order, with sizes in units of n; "mass" is M*
#: (n x n, row-major) at the last sample.
_MEMORY = (
    ("drift", 1), ("mass", -1), ("applied", 1), ("stuck_counter", 1),
    ("stuck_low", 1), ("stuck_high", 1),
    ("deltahat_filtered", 1), ("fault_active", 1), ("fault_sums", 5),
    ("command_before", 1),
)  # fmt: skip


class BoundedRobustFixedTimeController(LeafSystem):
    """The bounded robust controller of the module docstring, sampled every
    `period` seconds (the torque held between samples, the observer (27)
    stepped implicitly as in `SampledRobustFixedTimeController`, driven by the
    applied torque). ``tau_applied`` is read at each sample: the torque applied
    over the interval that ends there (connect the actuator model's output, a
    measured torque, or the controller's own ``tau_c`` without either: no
    algebraic loop, tau_c is a state output). ``stuck`` and
    ``authority_exceeded`` are 0/1 per coordinate (stuck: latched);
    ``effectiveness`` and ``bias`` are the actuator-fault estimate (1 and 0
    until a coordinate's actuator departs from its command).

    .. pydrake_system::

        name: BoundedRobustFixedTimeController
        input_ports: [q, v, q_d, v_d, a_d, tau_applied]
        output_ports: [tau_c, deltahat, vhat_e, stuck, authority_exceeded,
                       effectiveness, bias]
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        pd_parameters: FixedTimePDParameters,
        observer_parameters: FixedTimeObserverParameters,
        limits: ActuatorParameters,
        design: BoundedRobustDesign | None = None,
        period: float = 1e-3,
    ):
        super().__init__()
        self._nominal, self._pd, self._observer = ValidatedRobustArguments(
            nominal, pd_parameters, observer_parameters
        )
        limits = ValidatedArgument("limits", limits, ActuatorParameters)
        design = BoundedRobustDesign() if design is None else design
        self._design = design = ValidatedArgument("design", design, BoundedRobustDesign)
        self._period = RequireSamplingPeriod(period)
        self.set_name("bounded_robust_fixed_time_controller")
        n = self._n = nominal.num_reduced()
        RequirePerCoordinate(
            n, **{f"limits.{name}": getattr(limits, name)
                  for name in ("torque_limit", "rate_limit")}
        )  # fmt: skip
        self._limits = limits
        self._limit = (
            np.asarray(limits.torque_limit, float) if limits.torque_limit else None
        )
        rate_limited = bool(limits.rate_limit)
        self._max_step = (
            np.asarray(limits.rate_limit, float) * self._period
            if rate_limited
            else None
        )
        # The rate-limited design's layer and filter act only with a rate limit.
        self._layer = tuple(design.rate_layer) if rate_limited else (0.0, 0.0)
        self._filter_time = design.rate_filter_time if rate_limited else 0.0
        self._q, self._v, self._q_d, self._v_d, self._a_d = DeclareTrackingInputs(
            self, n
        )
        self._tau_applied = self.DeclareVectorInputPort("tau_applied", n)
        self._groups = {name: self.DeclareDiscreteState(n) for name in _OUTPUTS}
        sizes = [n * n if size < 0 else size * n for _, size in _MEMORY]
        ends = np.cumsum(sizes)
        self._memory_slices = {
            name: slice(int(end - size), int(end))
            for (name, _), size, end in zip(_MEMORY, sizes, ends, strict=True)
        }
        self._memory = self.DeclareDiscreteState(int(ends[-1]))
        self.DeclareInitializationDiscreteUpdateEvent(self._Initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            self._period, self._period, self._Sample
        )
        self._tau_c = self.DeclareStateOutputPort("tau_c", self._groups["tau_c"])
        for name in ("deltahat", "vhat_e", "stuck", "authority_exceeded",
                     "effectiveness", "bias"):  # fmt: skip
            self.DeclareStateOutputPort(name, self._groups[name])

    def period(self) -> float:
        return self._period

    def limits(self) -> ActuatorParameters:
        return dataclasses.replace(self._limits)

    def design(self) -> BoundedRobustDesign:
        return dataclasses.replace(self._design)

    def get_tau_c_output_port(self) -> OutputPort:
        return self._tau_c

    def get_tau_applied_input_port(self) -> InputPort:
        return self._tau_applied

    def _Block(self, context: Context, name: str) -> np.ndarray:
        if name in self._groups:
            return context.get_discrete_state(self._groups[name]).value()
        memory = context.get_discrete_state(self._memory).value()
        return memory[self._memory_slices[name]]

    def SetInitialEstimate(self, context: Context, *, vhat_e, deltahat) -> None:
        """Sets the observer part of the discrete state; the torque follows at
        the initialization event."""
        n = self._n
        values = ObserverEstimateVector(n, vhat_e=vhat_e, deltahat=deltahat)
        context.SetDiscreteState(int(self._groups["vhat_e"]), values[:n])
        context.SetDiscreteState(int(self._groups["deltahat"]), values[n:])

    def _Torque(self, context: Context, deltahat, v, v_e, previous, fault,
                stuck, applied):  # fmt: skip
        """(tau_c, drift, M*, authority exceeded) at the measurement, the
        estimate to compensate, the fault estimate (effectiveness, bias,
        active) and the stuck coordinates (a mask) with the torque they apply;
        `previous`: the last command (the stage at rest, 0, at
        initialization). The law's torque is reallocated around the stuck
        coordinates first, then each healthy one's is inverted through its
        fault estimate (so that a fault elsewhere does not change the
        accelerations the reallocation keeps)."""
        q = EvalFiniteInput(self, self._q, context)
        a_d = self._a_d.Eval(context)
        M, bias = self._nominal.CalcMassMatrixAndBiasTermUnchecked(q, v)
        effectiveness, fault_bias, active = fault
        effectiveness = np.maximum(effectiveness, self._design.fault_min_effectiveness)
        limit = self._limit
        if limit is not None and active.any():
            limit = DeliverableLimit(limit, effectiveness, fault_bias)
            limit = np.where(limit > 0.0, limit, np.finfo(float).tiny)
        tau, exceeded = CalcBoundedTorque(
            self._pd, M, bias, q - self._q_d.Eval(context), v_e, a_d, deltahat,
            limit, self._design.level_factor, self._layer,
            self._design.fixed_level or None,
        )  # fmt: skip
        if stuck.any():
            tau = ReallocatedTorque(M, bias, tau, stuck, applied)
        inverted = active & ~stuck
        if inverted.any():
            tau = np.where(
                inverted, InvertActuator(tau, effectiveness, fault_bias), tau
            )
        if self._limit is not None and (active.any() or stuck.any()):
            tau = np.clip(tau, -self._limit, self._limit)
        tau_c = RateLimitedCommand(tau, previous, self._max_step)
        # A stuck coordinate's command is the torque it holds (unrate-limited:
        # the actuator does not follow it anyway).
        tau_c = np.where(stuck, applied, tau_c)
        # The drift with the command; the sample corrects it with the applied
        # torque (AppliedTorqueDrift).
        drift = Solve(M, tau_c - bias) - a_d
        return tau_c, drift, M, exceeded

    def _Write(self, discrete_state: DiscreteValues, values) -> None:
        """Writes every block: `values` maps each output and memory name."""
        for name in _OUTPUTS:
            discrete_state.get_mutable_vector(int(self._groups[name])).SetFromVector(
                values[name]
            )
        memory = np.concatenate([np.ravel(values[name]) for name, _ in _MEMORY])
        discrete_state.get_mutable_vector(int(self._memory)).SetFromVector(memory)

    def _Initialize(self, context: Context, discrete_state: DiscreteValues):
        n = self._n
        v = EvalFiniteInput(self, self._v, context)
        v_e = v - self._v_d.Eval(context)
        deltahat = self._Block(context, "deltahat")
        fault = (np.ones(n), np.zeros(n), np.zeros(n, bool))
        tau_c, drift, M, exceeded = self._Torque(
            context, deltahat, v, v_e, np.zeros(n), fault, np.zeros(n, bool),
            np.zeros(n),
        )  # fmt: skip
        self._Write(discrete_state, {
            "vhat_e": self._Block(context, "vhat_e"), "deltahat": deltahat,
            "tau_c": tau_c, "drift": drift, "mass": M, "stuck": np.zeros(n),
            "stuck_counter": np.zeros(n), "stuck_low": np.zeros(n),
            "stuck_high": np.zeros(n), "applied": np.zeros(n),
            "command_before": np.zeros(n),
            "authority_exceeded": exceeded,
            "deltahat_filtered": deltahat, "effectiveness": np.ones(n),
            "bias": np.zeros(n), "fault_active": np.zeros(n),
            "fault_sums": ActuatorFaultSums.Zero(n).Vector(),
        })  # fmt: skip
        return EventStatus.Succeeded()

    def _Sample(self, context: Context, discrete_state: DiscreteValues):
        n, design = self._n, self._design
        v = EvalFiniteInput(self, self._v, context)
        v_e = v - self._v_d.Eval(context)
        applied = self._tau_applied.Eval(context)
        tau_c_last = self._Block(context, "tau_c")
        drift = AppliedTorqueDrift(
            self._Block(context, "drift"),
            self._Block(context, "mass").reshape(n, n),
            tau_c_last,
            applied,
        )
        vhat_e, deltahat, _ = ImplicitObserverStep(
            self._observer, self._period, self._Block(context, "vhat_e"),
            self._Block(context, "deltahat"), drift, v_e,
        )  # fmt: skip
        compensated = FilteredEstimate(
            self._Block(context, "deltahat_filtered"), deltahat, self._period,
            self._filter_time,
        )  # fmt: skip
        effectiveness, bias, active, sums = EstimateActuatorFault(
            design,
            sums=ActuatorFaultSums.FromVector(self._Block(context, "fault_sums")),
            was_active=self._Block(context, "fault_active") > 0.0,
            command=tau_c_last,
            applied=applied,
        )
        counter, low, high, stuck = DetectStuck(
            design, counter=self._Block(context, "stuck_counter"),
            low=self._Block(context, "stuck_low"),
            high=self._Block(context, "stuck_high"),
            stuck=self._Block(context, "stuck"),
            previous_applied=self._Block(context, "applied"), applied=applied,
            # applied and its predecessor came from the last command and the
            # one before it (the actuator has not seen tau_c yet).
            previous_command=self._Block(context, "command_before"),
            command=tau_c_last,
        )  # fmt: skip
        tau_c, drift_next, M, exceeded = self._Torque(
            context, compensated, v, v_e, tau_c_last, (effectiveness, bias, active),
            stuck > 0.0, applied,
        )  # fmt: skip
        self._Write(discrete_state, {
            "vhat_e": vhat_e, "deltahat": deltahat, "tau_c": tau_c,
            "drift": drift_next, "mass": M, "applied": applied,
            "command_before": tau_c_last,
            "stuck_counter": counter, "stuck_low": low, "stuck_high": high,
            "stuck": stuck, "authority_exceeded": exceeded,
            "deltahat_filtered": compensated, "fault_active": active.astype(float),
            "fault_sums": sums.Vector(), "effectiveness": effectiveness, "bias": bias,
        })  # fmt: skip
        return EventStatus.Succeeded()
