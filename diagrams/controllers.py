"""The closed loop's controller, chosen by the TYPE of its configuration.

`ControllerConfigFromScenario(scenario)` reads the Scenario's two strings (`controller`,
`robust_integration`) once, here, into one of five typed configurations:

================================  ========================================
configuration                     system added by `AddController`
================================  ========================================
`PdLikeControl`                   FixedTimePDController, law (17)
`SlidingModeControl`              SlidingModeController, (38)-(40)
`RobustRawControl`                RobustFixedTimeController, (30) + (27)
`RobustEventDrivenControl`        EventDrivenRobustLoop (+ the
                                  PlantAccelerationModel it integrates with)
`RobustSampledDataControl`        SampledRobustFixedTimeController
================================  ========================================

`AddController(config, builder, loop)` is a `functools.singledispatch`
function: one registered builder per configuration type, each connecting the
controller's inputs and returning its `ControllerPorts`. `AddClosedLoop` and
`diagrams.composition.AddTrackingController` (a user's own plant and q_d) both
build their controller through it.

Each configuration type says what it needs of the desired trajectory:
`desired_derivatives` (2: q_d, v_d, a_d; 3: also the jerk j_d) and
`continuous_derivatives` (the derivatives of q_d that must be continuous), and
names itself for messages (`label`).
"""

import dataclasses
import functools
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import Context, DiagramBuilder, OutputPort, System

from diagrams.scenario import CONTROLLERS, ROBUST_INTEGRATIONS, Scenario
from diagrams.sources import DesiredTrajectoryPorts, DisturbancePorts
from systems.arguments import RequireInstance
from systems.event_driven.integration import EventDrivenIntegration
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
    "PdLikeControl",
    "SlidingModeControl",
    "RobustControl",
    "RobustRawControl",
    "RobustEventDrivenControl",
    "RobustSampledDataControl",
    "ControllerConfigFromScenario",
    "LoopSignals",
    "ControllerPorts",
    "AddController",
    "CONTROLLER_INPUTS",
    "TORQUE_OUTPUTS",
    "ControllerTorqueOutput",
    "CONTROL_CONFIGS",
    "ControllerConfig",
    "SetInitialControllerState",
]


@dataclasses.dataclass(frozen=True)
class PdLikeControl:
    """The nominal fixed-time PD-like law (17) alone."""

    label: ClassVar[str] = "the PD-like controller (17) (PdLikeControl)"
    # a_d enters the computed torque: it must be bounded (v_d continuous).
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1

    pd_parameters: FixedTimePDParameters


@dataclasses.dataclass(frozen=True)
class SlidingModeControl:
    """The conventional sliding-mode comparison (38)-(40)."""

    label: ClassVar[str] = "the sliding-mode controller (38)-(40) (SlidingModeControl)"
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1

    parameters: SlidingModeParameters


@dataclasses.dataclass(frozen=True)
class RobustControl:
    """The robust law (30): (17) plus the fixed-time observer (27). Base of the
    three ways of integrating it; a robust controller has an observer to
    initialize and outputs deltahat, vhat_e."""

    label: ClassVar[str] = "the robust controller (30)"
    # The observer absorbs a jump of a_d (a jump of the lumped disturbance) and
    # converges again in fixed time.
    desired_derivatives: ClassVar[int] = 2
    continuous_derivatives: ClassVar[int] = 1

    pd_parameters: FixedTimePDParameters
    observer_parameters: FixedTimeObserverParameters


@dataclasses.dataclass(frozen=True)
class RobustRawControl(RobustControl):
    """(30) as a plain right-hand side left to the integrator."""

    label: ClassVar[str] = (
        "the continuous robust controller (30) (RobustRawControl, "
        "RobustFixedTimeController)"
    )


@dataclasses.dataclass(frozen=True)
class RobustEventDrivenControl(RobustControl):
    """(30) integrated exactly, mode by mode (needs the plant's acceleration
    model as an input)."""

    label: ClassVar[str] = (
        "the exact event-driven robust loop (30) (RobustEventDrivenControl, "
        "EventDrivenRobustLoop)"
    )
    # Its sliding observer components are solved for (deltahat_S = delta_S),
    # the observer's solution only where delta, hence a_d, is continuous; the
    # exit test differentiates delta along the flow, with j_d.
    desired_derivatives: ClassVar[int] = 3
    continuous_derivatives: ClassVar[int] = 2

    integration: EventDrivenIntegration


@dataclasses.dataclass(frozen=True)
class RobustSampledDataControl(RobustControl):
    """(30) with the torque held for `period` and the implicit observer."""

    label: ClassVar[str] = (
        "the sampled-data robust controller (30) (RobustSampledDataControl, "
        "SampledRobustFixedTimeController)"
    )

    period: float


#: Scenario.robust_integration -> the robust configuration it stands for.
_ROBUST_INTEGRATIONS = {
    "raw": lambda s: RobustRawControl(
        pd_parameters=s.fixed_time_pd, observer_parameters=s.observer
    ),
    "event_driven": lambda s: RobustEventDrivenControl(
        pd_parameters=s.fixed_time_pd,
        observer_parameters=s.observer,
        integration=s.event_driven,
    ),
    "sampled_data": lambda s: RobustSampledDataControl(
        pd_parameters=s.fixed_time_pd,
        observer_parameters=s.observer,
        period=s.sampling_period,
    ),
}
#: Scenario.controller -> the configuration it stands for.
_CONTROLLERS = {
    "pd_like": lambda s: PdLikeControl(pd_parameters=s.fixed_time_pd),
    "sliding_mode": lambda s: SlidingModeControl(parameters=s.sliding_mode),
    "robust": lambda s: _ROBUST_INTEGRATIONS[s.robust_integration](s),
}


def ControllerConfigFromScenario(scenario: Scenario):
    """The typed controller configuration of `scenario` (the one place the
    Scenario's controller strings are read)."""
    return _CONTROLLERS[scenario.controller](scenario)


#: The typed controller configurations.
CONTROL_CONFIGS = (
    PdLikeControl,
    SlidingModeControl,
    RobustRawControl,
    RobustEventDrivenControl,
    RobustSampledDataControl,
)


def ControllerConfig(controller, *, robust_integration: str | None = None):
    """`controller` if it is a typed configuration (CONTROL_CONFIGS; then
    `robust_integration` must be None), else the configuration the Scenario's
    names stand for, with the Scenario's default (Section 4.1) parameters:
    `controller` one of CONTROLLERS and, for "robust", `robust_integration`
    one of ROBUST_INTEGRATIONS (default "event_driven", as in a Scenario)."""
    if isinstance(controller, CONTROL_CONFIGS):
        if robust_integration is not None:
            raise ValueError(
                f"robust_integration={robust_integration!r} goes with a controller "
                f"name, not with a {type(controller).__name__} (its type is the "
                "integration)"
            )
        return controller
    if not isinstance(controller, str) or controller not in CONTROLLERS:
        raise ValueError(
            f"controller={controller!r} is neither a controller configuration ("
            f"{', '.join(kind.__name__ for kind in CONTROL_CONFIGS)}) nor one of "
            f"the names {CONTROLLERS}"
        )
    if robust_integration is None:
        robust_integration = Scenario.robust_integration
    elif controller != "robust":
        raise ValueError(
            f"robust_integration={robust_integration!r} applies to controller "
            f"'robust' only, not to {controller!r}"
        )
    if robust_integration not in ROBUST_INTEGRATIONS:
        raise ValueError(
            f"robust_integration={robust_integration!r} is not one of "
            f"{ROBUST_INTEGRATIONS}"
        )
    return ControllerConfigFromScenario(
        Scenario(controller=controller, robust_integration=robust_integration)
    )


def SetInitialControllerState(
    config, controller: System, root_context: Context, *, v0, v_d: OutputPort
) -> None:
    """Sets the observer of a robust controller (`config` a RobustControl) to
    vhat_e(0) = v0 - v_d(0) (`v_d` evaluated in `root_context`), deltahat(0) = 0;
    the other controllers have no state to set."""
    if isinstance(config, RobustControl):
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
def AddController(config, builder: DiagramBuilder, loop: LoopSignals):
    """Adds the controller of `config` (one of this module's configurations)
    and connects its inputs; returns its ControllerPorts."""
    raise TypeError(f"no controller for a {type(config).__name__}")


@AddController.register
def _(config: PdLikeControl, builder, loop):
    controller = FixedTimePDController(
        nominal=loop.nominal, parameters=config.pd_parameters
    )
    return _Ports(builder, builder.AddSystem(controller), loop)


@AddController.register
def _(config: SlidingModeControl, builder, loop):
    controller = SlidingModeController(
        nominal=loop.nominal, parameters=config.parameters
    )
    return _Ports(builder, builder.AddSystem(controller), loop)


@AddController.register
def _(config: RobustRawControl, builder, loop):
    controller = RobustFixedTimeController(
        nominal=loop.nominal,
        pd_parameters=config.pd_parameters,
        observer_parameters=config.observer_parameters,
    )
    return _Ports(builder, builder.AddSystem(controller), loop, _OBSERVER_OUTPUTS)


@AddController.register
def _(config: RobustSampledDataControl, builder, loop):
    controller = SampledRobustFixedTimeController(
        nominal=loop.nominal,
        pd_parameters=config.pd_parameters,
        observer_parameters=config.observer_parameters,
        period=config.period,
    )
    return _Ports(builder, builder.AddSystem(controller), loop, _OBSERVER_OUTPUTS)


@AddController.register
def _(config: RobustEventDrivenControl, builder, loop):
    controller = builder.AddSystem(
        EventDrivenRobustLoop(
            nominal=loop.nominal,
            pd_parameters=config.pd_parameters,
            observer_parameters=config.observer_parameters,
            integration=config.integration,
        )
    )
    # The exact integration needs the simulated plant's acceleration map.
    plant_model = builder.AddSystem(
        PlantAccelerationModel(
            plant_dynamics=loop.actual, time_step=config.integration.rate_time_step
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
    builder.Connect(loop.desired.j_d, controller.GetInputPort("j_d"))
    for name in ("acceleration_model", "acceleration_model_rate"):
        builder.Connect(plant_model.GetOutputPort(name), controller.GetInputPort(name))
    return _Ports(
        builder,
        controller,
        loop,
        _OBSERVER_OUTPUTS + ("observer_sliding", "arrived", "observer_condition"),
        plant_model,
    )
