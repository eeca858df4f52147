"""What a simulation knows about its plant: the affine map from the applied
reduced torque to the reduced acceleration. The event-driven robust controller
needs it to integrate the observer's sliding phases exactly; a controller in
flight never sees it."""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort

from systems.arguments import RequireFinitePositive
from systems.event_driven.integration import EventDrivenIntegration
from systems.last_value import ArraysKey, LastValue
from systems.nominal_terms import EvalFiniteInput
from systems.reduced_model import ReducedModel, RequireReducedModel
from systems.small_linalg import Inverse

__all__ = ["AffineAcceleration", "AffineAccelerationRate", "PlantAccelerationModel"]


@dataclasses.dataclass
class AffineAcceleration:
    """vdot = offset + gain tau: gain = M^-1, offset = M^-1 (d - C v) for the
    plant's reduced M, C v and the external disturbance d."""

    offset: np.ndarray
    gain: np.ndarray


@dataclasses.dataclass
class AffineAccelerationRate:
    """The affine maps at t - time_step and t + time_step along the flow."""

    minus: AffineAcceleration
    plus: AffineAcceleration
    time_step: float


class PlantAccelerationModel(LeafSystem):
    """The simulated plant's reduced acceleration as an affine function of the
    applied reduced torque tau (controller torque; d enters the offset):

        vdot = M(q)^-1 (tau + d - C(q, v) v).

    ``acceleration_model`` depends on q, v, d only (no feedthrough from the
    torque, so a controller may use it in its output). ``acceleration_model_rate``
    also takes the plant's current reduced acceleration vdot and the disturbance
    rate d_rate, and gives the map at the states one `time_step` back and ahead
    along the flow (for derivatives along the trajectory; it must only feed
    witness functions or derivatives, never an output of the controller).

    .. pydrake_system::

        name: PlantAccelerationModel
        input_ports:
        - q
        - v
        - d
        - d_rate
        - vdot
        output_ports:
        - acceleration_model
        - acceleration_model_rate
    """

    def __init__(
        self,
        *,
        plant_dynamics: ReducedModel,
        time_step: float = EventDrivenIntegration.rate_time_step,
    ):
        super().__init__()
        RequireReducedModel(
            "plant_dynamics",
            plant_dynamics,
            example="MakeReducedModel(plant) of the simulated plant",
        )
        RequireFinitePositive("time_step", time_step)
        self.set_name("plant_acceleration_model")
        self._dynamics = plant_dynamics
        self._time_step = float(time_step)
        n = self._n = plant_dynamics.num_reduced()
        self._q = self.DeclareVectorInputPort("q", n)
        self._v = self.DeclareVectorInputPort("v", n)
        self._d = self.DeclareVectorInputPort("d", n)
        self._d_rate = self.DeclareVectorInputPort("d_rate", n)
        self._vdot = self.DeclareVectorInputPort("vdot", n)
        # Drake recomputes the model at unchanged inputs about once per step
        # (see `LastValue`).
        self._last_model = LastValue(8)
        zero = AffineAcceleration(np.zeros(n), np.eye(n))
        self._model = self.DeclareAbstractOutputPort(
            "acceleration_model",
            lambda: AbstractValue.Make(zero),
            self._CalcModel,
            prerequisites_of_calc={
                self._q.ticket(),
                self._v.ticket(),
                self._d.ticket(),
            },
        )
        self._rate = self.DeclareAbstractOutputPort(
            "acceleration_model_rate",
            lambda: AbstractValue.Make(AffineAccelerationRate(zero, zero, time_step)),
            self._CalcRate,
            prerequisites_of_calc={
                port.ticket()
                for port in (self._q, self._v, self._d, self._d_rate, self._vdot)
            },
        )

    def get_acceleration_model_output_port(self) -> OutputPort:
        return self._model

    def get_acceleration_model_rate_output_port(self) -> OutputPort:
        return self._rate

    def get_q_input_port(self) -> InputPort:
        return self._q

    def get_v_input_port(self) -> InputPort:
        return self._v

    def get_d_input_port(self) -> InputPort:
        return self._d

    def get_d_rate_input_port(self) -> InputPort:
        return self._d_rate

    def get_vdot_input_port(self) -> InputPort:
        return self._vdot

    def CalcAffineAcceleration(self, q, v, d) -> AffineAcceleration:
        """The affine map at reduced q, v and disturbance d (each checked)."""
        M, bias = self._dynamics.CalcMassMatrixAndBiasTerm(q, v)
        d = np.asarray(d, dtype=float)
        if d.shape != (self._n,):
            raise ValueError(f"d has shape {d.shape}, expected ({self._n},)")
        return _Affine(M, bias, d)

    def _AffineUnchecked(self, q, v, d) -> AffineAcceleration:
        return _Affine(*self._dynamics.CalcMassMatrixAndBiasTermUnchecked(q, v), d)

    def _CalcModel(self, context: Context, value: AbstractValue) -> None:
        q = EvalFiniteInput(self, self._q, context)
        v = EvalFiniteInput(self, self._v, context)
        d = self._d.Eval(context)
        value.set_value(
            self._last_model.Get(
                ArraysKey(q, v, d), lambda: self._AffineUnchecked(q, v, d)
            )
        )

    def _CalcRate(self, context: Context, value: AbstractValue) -> None:
        q = EvalFiniteInput(self, self._q, context)
        v = EvalFiniteInput(self, self._v, context)
        # The shifted states also reach the model.
        vdot = EvalFiniteInput(self, self._vdot, context)
        d, d_rate = self._d.Eval(context), self._d_rate.Eval(context)
        h = self._time_step
        minus, plus = (
            self._AffineUnchecked(q + s * h * v, v + s * h * vdot, d + s * h * d_rate)
            for s in (-1.0, 1.0)
        )
        value.set_value(AffineAccelerationRate(minus, plus, h))


def _Affine(M: np.ndarray, bias: np.ndarray, d: np.ndarray) -> AffineAcceleration:
    gain = Inverse(M)
    return AffineAcceleration(gain @ (d - bias), gain)
