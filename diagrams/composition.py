"""Wiring a tracking controller to a free-flyer plant in the user's own builder.

`AddFreeFlyerController(builder, plant=, controller=)` adds, around a
MultibodyPlant already in `builder` (e.g. from `AddFreeFlyingPlant`):

- the plant state -> reduced [q; v] map (a MatrixGain and a Demultiplexer
  into the reduced q and v output ports where the reduced model's maps are
  linear, a `ReducedStateFromPlant` system where they depend on the state),
- the controller (unless it is in the builder already), with q and v connected,
- optionally an Adder tau + tau_ext (an external torque input, e.g. for a
  disturbance), and the map from reduced torques to the plant's applied
  generalized forces (a MatrixGain, or a `GeneralizedForceFromReducedTorque`),

and returns handles to all of it, with the controller's desired-trajectory
inputs q_d, v_d, a_d to connect (or connected to `desired`). Ports are found by
name only, so any controller with inputs q, v, q_d, v_d, a_d and one torque
output "tau" or "tau_c" fits. The two halves are public too
(`AddReducedStateOutputs`, `AddReducedTorqueInput`); `AddClosedLoop` uses them.
"""

import dataclasses
from collections.abc import Mapping

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort, System
from pydrake.systems.primitives import Adder, Demultiplexer, MatrixGain

from systems.arguments import RequireInstance
from systems.reduced_model import ReducedModel, RequireReducedModel
from systems.reduced_model_factory import MakeReducedModel
from systems.reduced_plant_interface import (
    GeneralizedForceFromReducedTorque,
    ReducedAccelerationFromPlant,
    ReducedStateFromPlant,
)

__all__ = [
    "CONTROLLER_INPUTS",
    "TORQUE_OUTPUTS",
    "DESIRED_INPUTS",
    "ReducedStatePorts",
    "ReducedTorqueInput",
    "FreeFlyerControllerPorts",
    "ControllerTorqueOutput",
    "AddReducedStateOutputs",
    "AddReducedAccelerationOutput",
    "AddReducedTorqueInput",
    "AddFreeFlyerController",
]

#: The input ports a controller needs, in the order they are connected.
CONTROLLER_INPUTS = ("q", "v", "q_d", "v_d", "a_d")
#: The names accepted for a controller's torque output.
TORQUE_OUTPUTS = ("tau", "tau_c")
DESIRED_INPUTS = ("q_d", "v_d", "a_d")


@dataclasses.dataclass
class ReducedStatePorts:
    """What `AddReducedStateOutputs` added: plant state -> reduced q, v
    (`reduced_q_v` is None where `reduced_state` is a ReducedStateFromPlant)."""

    reduced: ReducedModel
    reduced_state: System
    reduced_q_v: Demultiplexer | None
    q: OutputPort
    v: OutputPort


@dataclasses.dataclass
class ReducedTorqueInput:
    """What `AddReducedTorqueInput` added: reduced torques -> the plant's
    applied generalized forces. `tau` is the input to connect the controller's
    torque to; `external_torque` (with an `applied_torque` Adder) is None unless
    asked for."""

    generalized_force_map: System
    applied_torque: Adder | None
    tau: InputPort
    external_torque: InputPort | None


@dataclasses.dataclass
class FreeFlyerControllerPorts:
    """Handles to what `AddFreeFlyerController` added and connected.

    `q_d`, `v_d`, `a_d` are the controller's input ports (already connected if
    `desired` was given); `external_torque` is an input port added to the
    controller's torque before the plant (None unless requested)."""

    controller: System
    reduced: ReducedModel
    reduced_state: System
    reduced_q_v: Demultiplexer | None
    generalized_force_map: System
    applied_torque: Adder | None
    q: OutputPort
    v: OutputPort
    tau: OutputPort
    q_d: InputPort
    v_d: InputPort
    a_d: InputPort
    external_torque: InputPort | None


def _Named(name: str | None, base: str) -> str:
    return base if name is None else f"{name}_{base}"


def _CheckReduced(plant, reduced) -> ReducedModel:
    RequireInstance("plant", plant, MultibodyPlant)
    if reduced is None:
        return MakeReducedModel(plant)
    RequireReducedModel("reduced", reduced, example="MakeReducedModel(plant, mode=...)")
    if reduced.plant() is not plant:
        raise ValueError(
            f"reduced is the {type(reduced).__name__} of plant "
            f"{reduced.plant().get_name()!r}, not of {plant.get_name()!r}; pass "
            "MakeReducedModel(plant, mode=...) or None"
        )
    return reduced


def _CheckForceInputFree(builder: DiagramBuilder, plant: MultibodyPlant) -> None:
    if not any(system is plant for system in builder.GetSystems()):
        raise ValueError(f"plant {plant.get_name()!r} is not in this builder")
    if builder.IsConnectedOrExported(plant.get_applied_generalized_force_input_port()):
        raise ValueError(
            f"the applied generalized force input of plant {plant.get_name()!r} is "
            "already connected; add other torques through external_torque=True"
        )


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


def _AddStateDependentMap(builder, plant, name: str, kind, reduced: ReducedModel):
    """Adds `kind(model=reduced)` (a systems.reduced_plant_interface system) named
    `name`, its plant_state input connected to `plant`'s state."""
    system = builder.AddNamedSystem(name, kind(model=reduced))
    builder.Connect(plant.get_state_output_port(), system.get_plant_state_input_port())
    return system


def AddReducedStateOutputs(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    reduced: ReducedModel | None = None,
    name: str | None = None,
) -> ReducedStatePorts:
    """Adds plant state -> [q; v] reduced (a MatrixGain "reduced_state") and a
    Demultiplexer "reduced_q_v" into q and v (names prefixed by `name_`); for a
    model with state-dependent maps, one ReducedStateFromPlant "reduced_state".
    `reduced` defaults to MakeReducedModel(plant) (free-flying)."""
    reduced = _CheckReduced(plant, reduced)
    n = reduced.num_reduced()
    maps = reduced.LinearPlantMaps()
    if maps is None:
        system = _AddStateDependentMap(
            builder,
            plant,
            _Named(name, "reduced_state"),
            ReducedStateFromPlant,
            reduced,
        )
        return ReducedStatePorts(
            reduced,
            system,
            None,
            system.get_q_output_port(),
            system.get_v_output_port(),
        )
    to_reduced = builder.AddNamedSystem(
        _Named(name, "reduced_state"), MatrixGain(maps.state_selector)
    )
    builder.Connect(plant.get_state_output_port(), to_reduced.get_input_port())
    split = builder.AddNamedSystem(_Named(name, "reduced_q_v"), Demultiplexer(2 * n, n))
    builder.Connect(to_reduced.get_output_port(), split.get_input_port())
    return ReducedStatePorts(
        reduced, to_reduced, split, split.get_output_port(0), split.get_output_port(1)
    )


def AddReducedAccelerationOutput(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    reduced: ReducedModel | None = None,
    name: str | None = None,
) -> OutputPort:
    """Adds the plant's generalized acceleration -> reduced q'' (a MatrixGain
    "reduced_vdot", or a ReducedAccelerationFromPlant); returns its output."""
    reduced = _CheckReduced(plant, reduced)
    maps = reduced.LinearPlantMaps()
    acceleration = plant.get_generalized_acceleration_output_port()
    if maps is None:
        system = _AddStateDependentMap(
            builder, plant, _Named(name, "reduced_vdot"), ReducedAccelerationFromPlant,
            reduced,
        )  # fmt: skip
        builder.Connect(acceleration, system.get_generalized_acceleration_input_port())
        return system.get_vdot_output_port()
    system = builder.AddNamedSystem(
        _Named(name, "reduced_vdot"), MatrixGain(maps.acceleration_selector)
    )
    builder.Connect(acceleration, system.get_input_port())
    return system.get_output_port()


def AddReducedTorqueInput(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    reduced: ReducedModel | None = None,
    external_torque: bool = False,
    name: str | None = None,
) -> ReducedTorqueInput:
    """Adds reduced torques -> the plant's applied generalized forces (a
    MatrixGain "generalized_force_map", or a GeneralizedForceFromReducedTorque
    for a model with state-dependent maps), with an Adder "applied_torque"
    (tau + external torque) in front if `external_torque`."""
    reduced = _CheckReduced(plant, reduced)
    _CheckForceInputFree(builder, plant)
    force_input = plant.get_applied_generalized_force_input_port()
    n = reduced.num_reduced()
    total = None
    if external_torque:
        total = builder.AddNamedSystem(_Named(name, "applied_torque"), Adder(2, n))
    maps = reduced.LinearPlantMaps()
    if maps is None:
        to_plant = _AddStateDependentMap(
            builder, plant, _Named(name, "generalized_force_map"),
            GeneralizedForceFromReducedTorque, reduced,
        )  # fmt: skip
        torque_in = to_plant.get_tau_input_port()
        force_out = to_plant.get_generalized_force_output_port()
    else:
        to_plant = builder.AddNamedSystem(
            _Named(name, "generalized_force_map"), MatrixGain(maps.force_map)
        )
        torque_in, force_out = to_plant.get_input_port(), to_plant.get_output_port()
    if total is not None:
        builder.Connect(total.get_output_port(), torque_in)
    builder.Connect(force_out, force_input)
    return ReducedTorqueInput(
        to_plant,
        total,
        torque_in if total is None else total.get_input_port(0),
        None if total is None else total.get_input_port(1),
    )


def _DesiredPorts(desired) -> dict[str, OutputPort]:
    if isinstance(desired, Mapping):
        ports = {n: desired.get(n) for n in DESIRED_INPUTS}
    elif isinstance(desired, (tuple, list)):
        if len(desired) != 3:
            raise ValueError(
                f"desired has {len(desired)} entries, expected 3 output ports "
                "(q_d, v_d, a_d)"
            )
        ports = dict(zip(DESIRED_INPUTS, desired, strict=True))
    else:
        ports = {n: getattr(desired, n, None) for n in DESIRED_INPUTS}
    for n, port in ports.items():
        if not isinstance(port, OutputPort):
            raise TypeError(
                f"desired must give output ports q_d, v_d, a_d (an object with these "
                f"attributes such as DesiredTrajectoryPorts, a mapping or a 3-tuple); "
                f"its {n} is {type(port).__name__}"
            )
    return ports


def AddFreeFlyerController(
    builder: DiagramBuilder,
    *,
    plant: MultibodyPlant,
    controller: System,
    reduced: ReducedModel | None = None,
    desired=None,
    external_torque: bool = False,
    name: str | None = None,
) -> FreeFlyerControllerPorts:
    """Wires `controller` to the free-flyer `plant` (already in `builder`):
    reduced q, v into the controller, its torque ("tau" or "tau_c") into the
    plant's applied generalized forces. `controller` is added to `builder`
    unless it is there already. `reduced` is the plant's reduced model
    (`MakeReducedModel(plant)`, free-flying, if None; pass
    `MakeReducedModel(plant, mode="free_floating")` for the other mode); the
    controller keeps its own (NOMINAL) model.
    `desired` (optional) gives output ports q_d, v_d, a_d to connect to the
    controller; otherwise connect the returned input ports yourself.
    `external_torque=True` adds an input for a torque added to the controller's
    (e.g. an external disturbance d). `name` prefixes the added systems' names.
    """
    RequireInstance("builder", builder, DiagramBuilder)
    RequireInstance("controller", controller, System)
    kind = type(controller).__name__
    if controller.HasInputPort("acceleration_model"):
        raise ValueError(
            f"{kind} {controller.get_name()!r} is the event-driven robust controller: "
            "it needs the plant's acceleration model (a PlantAccelerationModel of the "
            "simulated plant and the disturbance, inputs acceleration_model, "
            "acceleration_model_rate, j_d), which a composed plant does not provide; "
            "use diagrams.closed_loop.AddClosedLoop for the exact event-driven loop, "
            "or a SampledRobustFixedTimeController in your own diagram"
        )
    tau = ControllerTorqueOutput(controller)
    reduced = _CheckReduced(plant, reduced)
    n = reduced.num_reduced()
    size = controller.GetInputPort("q").size()
    if size != n:
        raise ValueError(
            f"controller {controller.get_name()!r} has {size} reduced coordinates, "
            f"plant {plant.get_name()!r} has {n}"
        )
    _CheckForceInputFree(builder, plant)
    desired_ports = None if desired is None else _DesiredPorts(desired)
    state = AddReducedStateOutputs(builder, plant=plant, reduced=reduced, name=name)
    if not any(system is controller for system in builder.GetSystems()):
        builder.AddSystem(controller)
    builder.Connect(state.q, controller.GetInputPort("q"))
    builder.Connect(state.v, controller.GetInputPort("v"))
    if desired_ports is not None:
        for n_, port in desired_ports.items():
            builder.Connect(port, controller.GetInputPort(n_))
    torque = AddReducedTorqueInput(
        builder,
        plant=plant,
        reduced=reduced,
        external_torque=external_torque,
        name=name,
    )
    builder.Connect(tau, torque.tau)
    return FreeFlyerControllerPorts(
        controller=controller,
        reduced=reduced,
        reduced_state=state.reduced_state,
        reduced_q_v=state.reduced_q_v,
        generalized_force_map=torque.generalized_force_map,
        applied_torque=torque.applied_torque,
        q=state.q,
        v=state.v,
        tau=tau,
        q_d=controller.GetInputPort("q_d"),
        v_d=controller.GetInputPort("v_d"),
        a_d=controller.GetInputPort("a_d"),
        external_torque=torque.external_torque,
    )
