"""The reduced signals of a free-flyer MultibodyPlant in a builder: its state
-> the reduced q, v (`AddReducedStateOutputs`), its generalized acceleration ->
the reduced vdot (`AddReducedAccelerationOutput`), reduced torques -> its
applied generalized forces (`AddReducedTorqueInput`). Where the reduced model's
maps are linear each is a MatrixGain (and a Demultiplexer into q and v), where
they depend on the state a system of `systems.reduced_plant_interface`.
`diagrams.composition` and `diagrams.closed_loop` wire controllers through them.
"""

import dataclasses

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
    "ReducedStatePorts",
    "ReducedTorqueInput",
    "PrefixedName",
    "ReducedModelOfPlant",
    "RequireFreeForceInput",
    "AddReducedStateOutputs",
    "AddReducedAccelerationOutput",
    "AddReducedTorqueInput",
]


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


def PrefixedName(name: str | None, base: str) -> str:
    """`base` prefixed by `name_` (unchanged if `name` is None)."""
    return base if name is None else f"{name}_{base}"


def ReducedModelOfPlant(plant, reduced) -> ReducedModel:
    """`reduced`, checked to be a reduced model of `plant` (None:
    MakeReducedModel(plant), free-flying)."""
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


def RequireFreeForceInput(builder: DiagramBuilder, plant: MultibodyPlant) -> None:
    """Raises unless `plant` is in `builder` with its applied generalized force
    input still free."""
    if not any(system is plant for system in builder.GetSystems()):
        raise ValueError(f"plant {plant.get_name()!r} is not in this builder")
    if builder.IsConnectedOrExported(plant.get_applied_generalized_force_input_port()):
        raise ValueError(
            f"the applied generalized force input of plant {plant.get_name()!r} is "
            "already connected; add other torques through external_torque=True"
        )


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
    reduced = ReducedModelOfPlant(plant, reduced)
    n = reduced.num_reduced()
    maps = reduced.LinearPlantMaps()
    if maps is None:
        system = _AddStateDependentMap(
            builder,
            plant,
            PrefixedName(name, "reduced_state"),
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
        PrefixedName(name, "reduced_state"), MatrixGain(maps.state_selector)
    )
    builder.Connect(plant.get_state_output_port(), to_reduced.get_input_port())
    split = builder.AddNamedSystem(
        PrefixedName(name, "reduced_q_v"), Demultiplexer(2 * n, n)
    )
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
    reduced = ReducedModelOfPlant(plant, reduced)
    maps = reduced.LinearPlantMaps()
    acceleration = plant.get_generalized_acceleration_output_port()
    if maps is None:
        system = _AddStateDependentMap(
            builder, plant, PrefixedName(name, "reduced_vdot"),
            ReducedAccelerationFromPlant, reduced,
        )  # fmt: skip
        builder.Connect(acceleration, system.get_generalized_acceleration_input_port())
        return system.get_vdot_output_port()
    system = builder.AddNamedSystem(
        PrefixedName(name, "reduced_vdot"), MatrixGain(maps.acceleration_selector)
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
    reduced = ReducedModelOfPlant(plant, reduced)
    RequireFreeForceInput(builder, plant)
    force_input = plant.get_applied_generalized_force_input_port()
    n = reduced.num_reduced()
    total = None
    if external_torque:
        total = builder.AddNamedSystem(
            PrefixedName(name, "applied_torque"), Adder(2, n)
        )
    maps = reduced.LinearPlantMaps()
    if maps is None:
        to_plant = _AddStateDependentMap(
            builder, plant, PrefixedName(name, "generalized_force_map"),
            GeneralizedForceFromReducedTorque, reduced,
        )  # fmt: skip
        torque_in = to_plant.get_tau_input_port()
        force_out = to_plant.get_generalized_force_output_port()
    else:
        to_plant = builder.AddNamedSystem(
            PrefixedName(name, "generalized_force_map"), MatrixGain(maps.force_map)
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
