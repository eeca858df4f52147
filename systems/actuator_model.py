"""A non-ideal actuator: the output stage of a flight computer between the
controller's command tau_c and the torque the joints apply.

Per reduced coordinate i, in this order:

1. rate limit: the output stage is a discrete system updated at the sampling
   instants t_j (period T) that holds its value between them; at t_j it moves
   from its previous torque u_j-1 towards the command by at most r_i T,
   u_j = u_j-1 + clip(tau_c,j - u_j-1, -r_i T, r_i T) (a stage at rest,
   u = 0, when the loop closes);
2. saturation: u_j = clip(u_j, -limit_i, limit_i);
3. faults, from the first sampling instant at or after `start_time` on: a stuck
   actuator holds the torque it applied just before the fault (effectiveness and
   bias do not act on it; a fault from the start holds the stage's rest torque,
   0); the others apply effectiveness_i u_j + bias_i.

The external disturbance d is added after this chain (diagrams.closed_loop).
With the sampled-data controller, whose torque changes only at the same
instants, the applied torque is piecewise constant, so the rate limit bounds
its change per sample by r_i T and a saturated torque never exceeds its limit.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort

from systems.arguments import (
    IsFiniteNumber,
    RequireNumberList,
    RequireSampledModelArguments,
)
from systems.ports import DeclareSampledState

__all__ = ["ActuatorParameters", "ActuatorFaultParameters", "ActuatorModel"]

# Sampling instants are computed by Drake as offset + k period; a fault whose
# start time is on the grid starts at that instant despite the rounding.
_TIME_TOLERANCE = 1e-6


@dataclasses.dataclass
class ActuatorParameters:
    """Torque and torque-rate limits of the actuators; each list is empty (no
    limit) or has one entry per reduced coordinate."""

    # Per coordinate |tau_i| <= torque_limit_i (N m), finite numbers > 0;
    # empty (the default): unlimited.
    torque_limit: list[float] = dataclasses.field(default_factory=list)
    # Per coordinate |dtau_i/dt| <= rate_limit_i (N m/s), finite numbers > 0,
    # applied per sampling period (module docstring); empty (the default):
    # unlimited.
    rate_limit: list[float] = dataclasses.field(default_factory=list)

    def __post_init__(self):
        for name in ("torque_limit", "rate_limit"):
            RequireNumberList(
                f"ActuatorParameters.{name}",
                getattr(self, name),
                check=lambda x: x > 0,
                what="finite numbers > 0 (empty: unlimited)",
            )

    def IsSet(self) -> bool:
        return bool(self.torque_limit or self.rate_limit)


@dataclasses.dataclass
class ActuatorFaultParameters:
    """Actuator faults from `start_time` on; each list is empty (no such
    fault) or has one entry per reduced coordinate."""

    # When the faults begin (s), a finite number; they act from the first
    # sampling instant at or after it. Default 0 (from the start).
    start_time: float = 0.0
    # Per coordinate factor in [0, 1] on the applied torque; empty (the
    # default): 1 (no loss).
    effectiveness: list[float] = dataclasses.field(default_factory=list)
    # Per coordinate added torque (N m), finite numbers; empty (the
    # default): 0.
    bias: list[float] = dataclasses.field(default_factory=list)
    # Per coordinate true/false: the actuator holds the torque it applied just
    # before the fault. Empty (the default): none stuck.
    stuck: list[bool] = dataclasses.field(default_factory=list)

    def __post_init__(self):
        owner = "ActuatorFaultParameters"
        if not IsFiniteNumber(self.start_time):
            raise ValueError(
                f"{owner}.start_time={self.start_time!r} must be a finite number of "
                "seconds"
            )
        RequireNumberList(
            f"{owner}.effectiveness", self.effectiveness,
            check=lambda x: 0.0 <= x <= 1.0, what="numbers in [0, 1] (empty: 1)",
        )  # fmt: skip
        RequireNumberList(
            f"{owner}.bias", self.bias, what="finite numbers (N m; empty: 0)",
        )  # fmt: skip
        if not (
            isinstance(self.stuck, list | tuple)
            and all(isinstance(x, bool | np.bool_) for x in self.stuck)
        ):
            raise ValueError(
                f"{owner}.stuck={self.stuck!r} must be a list of booleans (true: the "
                "actuator holds its torque)"
            )

    def IsSet(self) -> bool:
        return bool(self.effectiveness or self.bias or self.stuck)


class ActuatorModel(LeafSystem):
    """The actuator chain of the module docstring: rate limit, saturation and
    faults on the command tau_c, updated at the sampling instants (period
    `period`, offset `period`, the instants of SampledRobustFixedTimeController).
    The discrete state is [u (the stage's limited torque before faults, n);
    held (the stuck torques, n); fault active (1)]. The output is a function of
    the state and tau_c, so it changes with the controller's torque at the same
    instants (Drake evaluates simultaneous updates from the state before them,
    so the stage's update at t_j stores the torque it applied over the previous
    period).

    .. pydrake_system::

        name: ActuatorModel
        input_ports:
        - tau_c
        output_ports:
        - tau_applied
    """

    def __init__(
        self,
        *,
        size: int,
        period: float,
        limits: ActuatorParameters,
        fault: ActuatorFaultParameters,
    ):
        super().__init__()
        limits = dataclasses.replace(limits)
        fault = dataclasses.replace(fault)
        self._period = RequireSampledModelArguments(
            size=size, period=period,
            torque_limit=limits.torque_limit, rate_limit=limits.rate_limit,
            effectiveness=fault.effectiveness, bias=fault.bias, stuck=fault.stuck,
        )  # fmt: skip
        n = self._n = size
        self.set_name("actuator_model")
        self._limits, self._fault = limits, fault
        self._torque_limit = (
            np.asarray(limits.torque_limit, float) if limits.torque_limit else None
        )
        self._max_step = (
            np.asarray(limits.rate_limit, float) * self._period
            if limits.rate_limit
            else None
        )
        self._effectiveness = np.asarray(fault.effectiveness or [1.0] * n, float)
        self._bias = np.asarray(fault.bias or [0.0] * n, float)
        self._stuck = np.asarray(fault.stuck or [False] * n, bool)
        self._fault_on = fault.IsSet()
        self._tau_c = self.DeclareVectorInputPort("tau_c", n)
        self._state = DeclareSampledState(
            self, size=2 * n + 1, period=self._period,
            initial=self._InitialState, update=self._NextState,
        )  # fmt: skip
        # The applied torque changes only where tau_c or the stage's state do
        # (at the samples): declared so, Drake keeps it over a step's
        # derivative evaluations instead of recomputing it at each.
        self._tau_applied = self.DeclareVectorOutputPort(
            "tau_applied",
            n,
            self._CalcApplied,
            prerequisites_of_calc={
                self.discrete_state_ticket(self._state),
                self.input_port_ticket(self._tau_c.get_index()),
            },
        )

    def period(self) -> float:
        return self._period

    def get_tau_c_input_port(self) -> InputPort:
        return self._tau_c

    def get_tau_applied_output_port(self) -> OutputPort:
        return self._tau_applied

    def _Limited(self, context: Context) -> np.ndarray:
        """The stage's torque before faults, from its last torque and tau_c."""
        tau_c = self._tau_c.Eval(context)
        if self._max_step is not None:
            previous = context.get_discrete_state(self._state).value()[: self._n]
            step = np.clip(tau_c - previous, -self._max_step, self._max_step)
            tau_c = previous + step
        if self._torque_limit is not None:
            tau_c = np.clip(tau_c, -self._torque_limit, self._torque_limit)
        return tau_c

    def _CalcApplied(self, context: Context, output) -> None:
        output.SetFromVector(self._Applied(context))

    def _Applied(self, context: Context) -> np.ndarray:
        u = self._Limited(context)
        state = context.get_discrete_state(self._state).value()
        if state[-1] == 0.0:
            return u
        n = self._n
        faulty = self._effectiveness * u + self._bias
        return np.where(self._stuck, state[n : 2 * n], faulty)

    def _FaultStarts(self, time: float) -> bool:
        return self._fault_on and time >= (
            self._fault.start_time - _TIME_TOLERANCE * self._period
        )

    def _InitialState(self, context: Context) -> np.ndarray:
        values = np.zeros(2 * self._n + 1)  # the stage at rest
        if self._FaultStarts(context.get_time()):
            values[-1] = 1.0  # stuck from the start: at the stage's rest torque 0
        return values

    def _NextState(self, context: Context, values: np.ndarray) -> np.ndarray:
        n = self._n
        values = values.copy()
        u = self._Limited(context)  # applied over the period ending now
        if values[-1] == 0.0 and self._FaultStarts(context.get_time()):
            values[n : 2 * n] = u
            values[-1] = 1.0
        values[:n] = u
        return values
