"""The closed loop's controller, built by the TYPE of its variant.

`AddController(controller, builder, loop, gains)` is a `functools.singledispatch`
function over the variants of `diagrams.controller_variants` (the type of
`Scenario.controller`), one named builder per variant, each connecting the
controller's inputs and returning its `ControllerPorts`:

=====================  ===============================
variant                builder (the system it adds)
=====================  ===============================
`Robust`               `AddRobustController`
                       (EventDrivenRobustLoop, + the
                       PlantAccelerationModel it reads)
`RobustContinuous`     `AddRobustContinuousController`
                       (RobustFixedTimeController)
`SampledRobust`        `AddSampledRobustController`
                       (SampledRobustFixedTimeController)
`BoundedRobust`        `AddBoundedRobustController`
                       (BoundedRobustFixedTimeController)
`PdLike`               `AddPdLikeController`
                       (FixedTimePDController)
`SlidingMode`          `AddSlidingModeController`
                       (SlidingModeController)
`SampledSlidingMode`   `AddSampledSlidingModeController`
                       (SlidingModeController and a
                       ZeroOrderHold)
=====================  ===============================

The gains come from `ControllerGains` (the Scenario's shared blocks
fixed_time_pd, observer, sliding_mode: `ControllerGains.FromScenario`).
`AddClosedLoop` and `diagrams.composition.AddTrackingController` (a user's own
plant and q_d) both build their controller through it.
"""

import dataclasses
import functools

import numpy as np
from pydrake.systems.framework import Context, DiagramBuilder, OutputPort, System
from pydrake.systems.primitives import ZeroOrderHold

from diagrams.controller_variants import (
    CONTROLLER_NAMES,
    BoundedRobust,
    ControllerFromName,
    PdLike,
    Robust,
    RobustContinuous,
    SampledRobust,
    SampledSlidingMode,
    SlidingMode,
)
from diagrams.sources import DesiredTrajectoryPorts, DisturbancePorts
from systems.actuator_model import ActuatorParameters
from systems.arguments import RequireInstance
from systems.bounded_robust_controller import BoundedRobustFixedTimeController
from systems.event_driven.plant_acceleration_model import PlantAccelerationModel
from systems.event_driven.robust_loop import EventDrivenRobustLoop
from systems.fixed_time_laws import (
    FixedTimeObserverParameters,
    FixedTimePDParameters,
    SlidingModeParameters,
)
from systems.reduced_model import ReducedModel
from systems.robust_controller import RobustFixedTimeController
from systems.sampled_robust_controller import SampledRobustFixedTimeController
from systems.tracking_controllers import FixedTimePDController, SlidingModeController

#: The input ports a controller needs, in the order they are connected.
CONTROLLER_INPUTS = ("q", "v", "q_d", "v_d", "a_d")
#: The names accepted for a controller's torque output.
TORQUE_OUTPUTS = ("tau", "tau_c")


def ControllerTorqueOutput(controller: System) -> OutputPort:
    """The controller's torque output port ("tau" or "tau_c"), after checking
    that it has the inputs q, v, q_d, v_d, a_d."""
    RequireInstance("controller", controller, System)
    kind = type(controller).__name__
    missing = [n for n in CONTROLLER_INPUTS if not controller.HasInputPort(n)]
    torques = [n for n in TORQUE_OUTPUTS if controller.HasOutputPort(n)]
    problems = []
    if missing:
        problems.append(f"no input port(s) {missing}")
    if len(torques) != 1:
        problems.append(
            f"{'no' if not torques else 'both'} torque output port(s) "
            f"{' or '.join(repr(n) for n in TORQUE_OUTPUTS)}"
        )
    if problems:
        inputs = [
            controller.get_input_port(i).get_name()
            for i in range(controller.num_input_ports())
        ]
        outputs = [
            controller.get_output_port(i).get_name()
            for i in range(controller.num_output_ports())
        ]
        raise ValueError(
            f"{kind} {controller.get_name()!r} is not a tracking controller: "
            f"{'; '.join(problems)} (it has inputs {inputs}, outputs {outputs}; "
            f"expected inputs {list(CONTROLLER_INPUTS)} and one output 'tau' or "
            "'tau_c')"
        )
    return controller.GetOutputPort(torques[0])


__all__ = [
    # Re-exported: the variants (diagrams.controller_variants).
    "Robust",
    "RobustContinuous",
    "SampledRobust",
    "BoundedRobust",
    "PdLike",
    "SlidingMode",
    "SampledSlidingMode",
    "CONTROLLER_NAMES",
    "ControllerFromName",
    "ControllerGains",
    "LoopSignals",
    "ControllerPorts",
    "AddController",
    "AddRobustController",
    "AddRobustContinuousController",
    "AddSampledRobustController",
    "AddBoundedRobustController",
    "AddPdLikeController",
    "AddSlidingModeController",
    "AddSampledSlidingModeController",
    "CONTROLLER_INPUTS",
    "TORQUE_OUTPUTS",
    "ControllerTorqueOutput",
    "SetInitialControllerState",
]


@dataclasses.dataclass
class ControllerGains:
    """The gains of every controller (the Scenario's shared blocks of the same
    names; default: Section 4.1's): (17) for Robust, RobustContinuous,
    SampledRobust and PdLike, the observer (27) for the three robust ones, the
    sliding mode (38)-(40) for SlidingMode."""

    fixed_time_pd: FixedTimePDParameters = dataclasses.field(
        default_factory=FixedTimePDParameters
    )
    observer: FixedTimeObserverParameters = dataclasses.field(
        default_factory=FixedTimeObserverParameters
    )
    sliding_mode: SlidingModeParameters = dataclasses.field(
        default_factory=SlidingModeParameters
    )

    def __post_init__(self):
        for name, kind in (("fixed_time_pd", FixedTimePDParameters),
                           ("observer", FixedTimeObserverParameters),
                           ("sliding_mode", SlidingModeParameters)):  # fmt: skip
            RequireInstance(f"ControllerGains.{name}", getattr(self, name), kind)

    @staticmethod
    def FromScenario(scenario) -> "ControllerGains":
        """The gains of `scenario` (a diagrams.scenario.Scenario)."""
        return ControllerGains(
            fixed_time_pd=scenario.fixed_time_pd,
            observer=scenario.observer,
            sliding_mode=scenario.sliding_mode,
        )


def SetInitialControllerState(
    variant, controller: System, root_context: Context, *, v0, v_d: OutputPort
) -> None:
    """Sets the observer of a robust controller (`variant` has_observer) to
    vhat_e(0) = v0 - v_d(0) (`v_d` evaluated in `root_context`), deltahat(0) = 0;
    the other controllers have no state to set."""
    if variant.has_observer:
        v_d0 = v_d.Eval(v_d.get_system().GetMyContextFromRoot(root_context))
        controller.SetInitialEstimate(
            controller.GetMyMutableContextFromRoot(root_context),
            vhat_e=np.asarray(v0) - v_d0,
            deltahat=np.zeros(len(v_d0)),
        )


@dataclasses.dataclass
class LoopSignals:
    """What a controller may be connected to: the plant's reduced signals
    (q, v, vdot), the actual model, the nominal model, the sources. Only the
    event-driven loop reads vdot, the jerk j_d and the disturbance (the
    simulated plant's acceleration model); they may be None for the others."""

    actual: ReducedModel
    nominal: ReducedModel
    q: OutputPort
    v: OutputPort
    vdot: OutputPort | None
    desired: DesiredTrajectoryPorts
    disturbance: DisturbancePorts | None
    # The actuators' torque and rate limits the controller is told (an
    # ActuatorParameters; None: unlimited). Only BoundedRobust reads them.
    limits: object | None = None


@dataclasses.dataclass
class ControllerPorts:
    """What `AddController` added: the controller, its torque output, the
    further outputs worth logging (by name), and the event-driven loop's
    PlantAccelerationModel (None for the others)."""

    system: System
    tau: OutputPort
    outputs: dict[str, OutputPort]
    plant_model: PlantAccelerationModel | None = None


def _ConnectTrackingInputs(builder, controller, loop: LoopSignals) -> None:
    for name, port in (
        ("q", loop.q),
        ("v", loop.v),
        ("q_d", loop.desired.q_d),
        ("v_d", loop.desired.v_d),
        ("a_d", loop.desired.a_d),
    ):
        builder.Connect(port, controller.GetInputPort(name))


def _Ports(
    builder, controller, loop: LoopSignals, outputs=(), plant_model=None
) -> ControllerPorts:
    _ConnectTrackingInputs(builder, controller, loop)
    return ControllerPorts(
        system=controller,
        tau=ControllerTorqueOutput(controller),
        outputs={name: controller.GetOutputPort(name) for name in outputs},
        plant_model=plant_model,
    )


_OBSERVER_OUTPUTS = ("deltahat", "vhat_e")


@functools.singledispatch
def AddController(
    controller, builder: DiagramBuilder, loop: LoopSignals, gains: ControllerGains
) -> ControllerPorts:
    """Adds the controller of the variant `controller` (its gains from `gains`)
    and connects its inputs; returns its ControllerPorts."""
    raise TypeError(
        f"no controller for a {type(controller).__name__}; expected one of the "
        f"variants of the controller names {', '.join(CONTROLLER_NAMES)}"
    )


@AddController.register
def AddPdLikeController(controller: PdLike, builder, loop, gains):
    """The PD-like law (17): a FixedTimePDController."""
    system = FixedTimePDController(nominal=loop.nominal, parameters=gains.fixed_time_pd)
    return _Ports(builder, builder.AddSystem(system), loop)


@AddController.register
def AddSlidingModeController(controller: SlidingMode, builder, loop, gains):
    """The sliding mode (38)-(40): a SlidingModeController."""
    system = SlidingModeController(nominal=loop.nominal, parameters=gains.sliding_mode)
    return _Ports(builder, builder.AddSystem(system), loop)


@AddController.register
def AddSampledSlidingModeController(controller: SampledSlidingMode, builder, loop,
                                    gains):  # fmt: skip
    """The sliding mode (38)-(40) sampled: a SlidingModeController whose torque a
    ZeroOrderHold samples every period and holds (from t = 0)."""
    system = SlidingModeController(nominal=loop.nominal, parameters=gains.sliding_mode)
    builder.AddSystem(system)
    hold = builder.AddNamedSystem(
        "sliding_mode_hold",
        ZeroOrderHold(controller.sampling_period, loop.nominal.num_reduced()),
    )
    ports = _Ports(builder, system, loop)
    builder.Connect(ports.tau, hold.get_input_port())
    return dataclasses.replace(ports, tau=hold.get_output_port())


@AddController.register
def AddRobustContinuousController(controller: RobustContinuous, builder, loop, gains):
    """(30) as plain continuous systems: a RobustFixedTimeController."""
    system = RobustFixedTimeController(
        nominal=loop.nominal,
        pd_parameters=gains.fixed_time_pd,
        observer_parameters=gains.observer,
    )
    return _Ports(builder, builder.AddSystem(system), loop, _OBSERVER_OUTPUTS)


@AddController.register
def AddSampledRobustController(controller: SampledRobust, builder, loop, gains):
    """The sampled-data law: a SampledRobustFixedTimeController."""
    system = SampledRobustFixedTimeController(
        nominal=loop.nominal,
        pd_parameters=gains.fixed_time_pd,
        observer_parameters=gains.observer,
        period=controller.sampling_period,
    )
    return _Ports(builder, builder.AddSystem(system), loop, _OBSERVER_OUTPUTS)


@AddController.register
def AddBoundedRobustController(controller: BoundedRobust, builder, loop, gains):
    """The bounded robust law: a BoundedRobustFixedTimeController told the
    loop's actuator limits; its tau_applied input is left for the caller to
    connect (the actuator model's output, or its own tau_c without one)."""
    system = BoundedRobustFixedTimeController(
        nominal=loop.nominal,
        pd_parameters=gains.fixed_time_pd,
        observer_parameters=gains.observer,
        limits=ActuatorParameters() if loop.limits is None else loop.limits,
        design=controller.design,
        period=controller.sampling_period,
    )
    return _Ports(
        builder, builder.AddSystem(system), loop,
        _OBSERVER_OUTPUTS + ("stuck", "authority_exceeded", "effectiveness", "bias"),
    )  # fmt: skip


@AddController.register
def AddRobustController(controller: Robust, builder, loop, gains):
    """(30) integrated exactly: an EventDrivenRobustLoop and the
    PlantAccelerationModel of the simulated plant it reads."""
    integration = controller.event_driven
    system = builder.AddSystem(
        EventDrivenRobustLoop(
            nominal=loop.nominal,
            pd_parameters=gains.fixed_time_pd,
            observer_parameters=gains.observer,
            integration=integration,
        )
    )
    # The exact integration needs the simulated plant's acceleration map.
    plant_model = builder.AddSystem(
        PlantAccelerationModel(
            plant_dynamics=loop.actual, time_step=integration.rate_time_step
        )
    )
    for name, port in (
        ("q", loop.q),
        ("v", loop.v),
        ("d", loop.disturbance.d),
        ("d_rate", loop.disturbance.d_rate),
        ("vdot", loop.vdot),
    ):
        builder.Connect(port, plant_model.GetInputPort(name))
    builder.Connect(loop.desired.j_d, system.GetInputPort("j_d"))
    for name in ("acceleration_model", "acceleration_model_rate"):
        builder.Connect(plant_model.GetOutputPort(name), system.GetInputPort(name))
    return _Ports(
        builder,
        system,
        loop,
        _OBSERVER_OUTPUTS + ("observer_sliding", "arrived", "observer_condition"),
        plant_model,
    )
