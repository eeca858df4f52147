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
controller's inputs and returning its `ControllerPorts`.
"""

import dataclasses
import functools

from pydrake.systems.framework import DiagramBuilder, OutputPort, System

from diagrams.composition import ControllerTorqueOutput
from diagrams.scenario import Scenario
from diagrams.sources import DesiredTrajectoryPorts, DisturbancePorts
from systems.event_driven.integration import EventDrivenIntegration
from systems.event_driven.robust_loop import EventDrivenRobustLoop
from systems.fixed_time_laws import (
    FixedTimeObserverParameters,
    FixedTimePDParameters,
    SlidingModeParameters,
)
from systems.plant_acceleration_model import PlantAccelerationModel
from systems.reduced_model import ReducedModel
from systems.robust_controller import RobustFixedTimeController
from systems.sampled_robust_controller import SampledRobustFixedTimeController
from systems.tracking_controllers import FixedTimePDController, SlidingModeController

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
]


@dataclasses.dataclass(frozen=True)
class PdLikeControl:
    """The nominal fixed-time PD-like law (17) alone."""

    pd_parameters: FixedTimePDParameters


@dataclasses.dataclass(frozen=True)
class SlidingModeControl:
    """The conventional sliding-mode comparison (38)-(40)."""

    parameters: SlidingModeParameters


@dataclasses.dataclass(frozen=True)
class RobustControl:
    """The robust law (30): (17) plus the fixed-time observer (27). Base of the
    three ways of integrating it; a robust controller has an observer to
    initialize and outputs deltahat, vhat_e."""

    pd_parameters: FixedTimePDParameters
    observer_parameters: FixedTimeObserverParameters


@dataclasses.dataclass(frozen=True)
class RobustRawControl(RobustControl):
    """(30) as a plain right-hand side left to the integrator."""


@dataclasses.dataclass(frozen=True)
class RobustEventDrivenControl(RobustControl):
    """(30) integrated exactly, mode by mode (needs the plant's acceleration
    model as an input)."""

    integration: EventDrivenIntegration


@dataclasses.dataclass(frozen=True)
class RobustSampledDataControl(RobustControl):
    """(30) with the torque held for `period` and the implicit observer."""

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


@dataclasses.dataclass
class LoopSignals:
    """What a controller may be connected to: the plant's reduced signals
    (q, v, vdot), the actual model, the nominal model, the sources."""

    actual: ReducedModel
    nominal: ReducedModel
    q: OutputPort
    v: OutputPort
    vdot: OutputPort
    desired: DesiredTrajectoryPorts
    disturbance: DisturbancePorts


@dataclasses.dataclass
class ControllerPorts:
    """What `AddController` added: the controller, its torque output, and the
    further outputs worth logging (by name)."""

    system: System
    tau: OutputPort
    outputs: dict[str, OutputPort]


def _ConnectTrackingInputs(builder, controller, loop: LoopSignals) -> None:
    for name, port in (
        ("q", loop.q),
        ("v", loop.v),
        ("q_d", loop.desired.q_d),
        ("v_d", loop.desired.v_d),
        ("a_d", loop.desired.a_d),
    ):
        builder.Connect(port, controller.GetInputPort(name))


def _Ports(builder, controller, loop: LoopSignals, outputs=()) -> ControllerPorts:
    _ConnectTrackingInputs(builder, controller, loop)
    return ControllerPorts(
        system=controller,
        tau=ControllerTorqueOutput(controller),
        outputs={name: controller.GetOutputPort(name) for name in outputs},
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
    )
