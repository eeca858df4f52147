"""The maps between a plant and its reduced coordinates, as systems, for
reduced models whose maps depend on the state (`ReducedModel.LinearPlantMaps`
is None: the roll-pitch-yaw coordinates, where v = E(rpy)^-1 omega and the
torque on the attitude maps through E^-T). Linear maps are MatrixGains
(`diagrams.composition`)."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    InputPort,
    LeafSystem,
    OutputPort,
    ValueProducer,
)

from systems.arguments import RequireInstance
from systems.reduced_model import ReducedModel

__all__ = [
    "ReducedStateFromPlant",
    "ReducedAccelerationFromPlant",
    "GeneralizedForceFromReducedTorque",
]


def _PlantStateInput(system: LeafSystem, model: ReducedModel) -> InputPort:
    plant = model.plant()
    return system.DeclareVectorInputPort(
        "plant_state", plant.num_positions() + plant.num_velocities()
    )


class ReducedStateFromPlant(LeafSystem):
    """The reduced (q, v) of the plant state (`ReducedStateFromPlantState`).

    .. pydrake_system::

        name: ReducedStateFromPlant
        input_ports:
        - plant_state
        output_ports:
        - q
        - v
    """

    def __init__(self, *, model: ReducedModel):
        super().__init__()
        self._model = RequireInstance("model", model, ReducedModel)
        n = model.num_reduced()
        self._plant_state = _PlantStateInput(self, model)
        # Both outputs come from one evaluation of the map per context.
        self._state = self.DeclareCacheEntry(
            description="reduced (q, v)",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make((np.zeros(n), np.zeros(n))),
                calc=self._CalcState,
            ),
            prerequisites_of_calc={self._plant_state.ticket()},
        )
        deps = {self._state.ticket()}
        self._q = self.DeclareVectorOutputPort(
            "q", n, lambda c, o: o.SetFromVector(self._state.Eval(c)[0]),
            prerequisites_of_calc=deps,
        )  # fmt: skip
        self._v = self.DeclareVectorOutputPort(
            "v", n, lambda c, o: o.SetFromVector(self._state.Eval(c)[1]),
            prerequisites_of_calc=deps,
        )  # fmt: skip

    def _CalcState(self, context, value) -> None:
        value.set_value(
            self._model.ReducedStateFromPlantState(self._plant_state.Eval(context))
        )

    def get_plant_state_input_port(self) -> InputPort:
        return self._plant_state

    def get_q_output_port(self) -> OutputPort:
        return self._q

    def get_v_output_port(self) -> OutputPort:
        return self._v


class ReducedAccelerationFromPlant(LeafSystem):
    """q'' from the plant state and its generalized acceleration
    (`ReducedAccelerationFromPlant`).

    .. pydrake_system::

        name: ReducedAccelerationFromPlant
        input_ports:
        - plant_state
        - generalized_acceleration
        output_ports:
        - vdot
    """

    def __init__(self, *, model: ReducedModel):
        super().__init__()
        self._model = RequireInstance("model", model, ReducedModel)
        self._plant_state = _PlantStateInput(self, model)
        self._acceleration = self.DeclareVectorInputPort(
            "generalized_acceleration", model.plant().num_velocities()
        )
        self._vdot = self.DeclareVectorOutputPort(
            "vdot", model.num_reduced(), self._CalcVdot
        )

    def _CalcVdot(self, context, output: BasicVector) -> None:
        output.SetFromVector(
            self._model.ReducedAccelerationFromPlant(
                self._plant_state.Eval(context), self._acceleration.Eval(context)
            )
        )

    def get_plant_state_input_port(self) -> InputPort:
        return self._plant_state

    def get_generalized_acceleration_input_port(self) -> InputPort:
        return self._acceleration

    def get_vdot_output_port(self) -> OutputPort:
        return self._vdot


class GeneralizedForceFromReducedTorque(LeafSystem):
    """The plant's generalized forces doing the virtual work of the reduced
    torque tau (`GeneralizedForcesFromTorque`).

    .. pydrake_system::

        name: GeneralizedForceFromReducedTorque
        input_ports:
        - plant_state
        - tau
        output_ports:
        - generalized_force
    """

    def __init__(self, *, model: ReducedModel):
        super().__init__()
        self._model = RequireInstance("model", model, ReducedModel)
        self._plant_state = _PlantStateInput(self, model)
        self._tau = self.DeclareVectorInputPort("tau", model.num_reduced())
        self._force = self.DeclareVectorOutputPort(
            "generalized_force", model.plant().num_velocities(), self._CalcForce
        )

    def _CalcForce(self, context, output: BasicVector) -> None:
        output.SetFromVector(
            self._model.GeneralizedForcesFromTorque(
                self._plant_state.Eval(context), self._tau.Eval(context)
            )
        )

    def get_plant_state_input_port(self) -> InputPort:
        return self._plant_state

    def get_tau_input_port(self) -> InputPort:
        return self._tau

    def get_generalized_force_output_port(self) -> OutputPort:
        return self._force
