"""What every reduced model of a free flyer gives the systems of this project.

A reduced model turns a floating-base `MultibodyPlant` into the paper's (11),
M*(q) q'' + C*(q, q') q' = tau, in n coordinates q with q' = v exactly. Three
reductions implement it:

=====================================  =================  =====================
model                                  mode               reduced q
=====================================  =================  =====================
`ReducedDynamics` (planar base)        free-flying        [base angle, joints]
`RpyReducedDynamics` (rpy base)        free-flying        [roll, pitch, yaw,
                                                          joints]
`FreeFloatingReducedDynamics`          free-floating      [joints]
(rpy base)
=====================================  =================  =====================

The controllers, the observer, the monitors and the event-driven loop use only
the model terms (`num_reduced`, `CalcMassMatrixAndBiasTerm[Unchecked]`); the
closed loop also maps between the plant and the reduced coordinates
(`ReducedStateFromPlantState`, `ReducedAccelerationFromPlant`,
`GeneralizedForcesFromTorque`, `PlantStateFromReducedState`). Where these maps
are constant matrices (`LinearPlantMaps`), the diagram uses Drake's MatrixGain
for them; otherwise a LeafSystem calls the methods (see
`systems.reduced_plant_interface`).
"""

import abc
import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from systems.last_value import ArraysKey, LastValue

__all__ = [
    "MODES",
    "LinearPlantMaps",
    "ReducedModel",
    "RequireReducedModel",
    "TermsMemo",
    "SelectorMatrix",
]

#: The reduction modes a Scenario chooses between.
MODES = ("free_flying", "free_floating")


@dataclasses.dataclass(frozen=True)
class LinearPlantMaps:
    """Constant matrices of a reduced model whose plant maps are linear:
    [q; v] = state_selector x, q'' = acceleration_selector vdot_full, the plant's
    generalized force = force_map tau."""

    state_selector: np.ndarray
    acceleration_selector: np.ndarray
    force_map: np.ndarray


class ReducedModel(abc.ABC):
    """The interface of a reduced model (see the module docstring)."""

    #: The reduction mode, one of MODES.
    mode: str = ""

    @abc.abstractmethod
    def plant(self) -> MultibodyPlant:
        """The MultibodyPlant this model reduces."""

    @abc.abstractmethod
    def num_reduced(self) -> int:
        """n, the number of reduced coordinates."""

    @abc.abstractmethod
    def coordinate_names(self) -> list[str]:
        """One name per reduced coordinate, e.g. "base_yaw" or a joint's name."""

    @abc.abstractmethod
    def CalcMassMatrixAndBiasTerm(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """(M*(q), C*(q, v) v), inputs checked."""

    def CalcMassMatrixAndBiasTermUnchecked(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """As CalcMassMatrixAndBiasTerm, for callers that guarantee float arrays
        of size n (the systems of this package: their ports are sized). Models
        with a singular configuration still refuse it here. The last result is
        reused at an equal (q, v) (`TermsMemo`)."""
        memo = getattr(self, "_terms_memo", None)
        if memo is None:
            memo = self._terms_memo = TermsMemo(self._CalcTermsUnchecked)
        return memo(q, v)

    def _CalcTermsUnchecked(
        self, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(M*, C* v) at float arrays of size n, computed (not memoized); by
        default the checked evaluation."""
        return self.CalcMassMatrixAndBiasTerm(q, v)

    @abc.abstractmethod
    def ReducedStateFromPlantState(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) from the plant state [q_full; v_full]."""

    @abc.abstractmethod
    def ReducedAccelerationFromPlant(self, x, vdot_full) -> np.ndarray:
        """q'' from the plant state and its generalized acceleration."""

    @abc.abstractmethod
    def GeneralizedForcesFromTorque(self, x, tau) -> np.ndarray:
        """The plant's generalized forces (nv,) doing the virtual work of the
        reduced torque `tau` at plant state `x`."""

    @abc.abstractmethod
    def PlantStateFromReducedState(self, q, v, **placement) -> np.ndarray:
        """A plant state [q_full; v_full] at reduced (q, v) satisfying the
        model's momentum constraint; `placement` keywords (each model's own)
        fix what q does not: the centre of mass (free-flying) or the base pose
        (free-floating)."""

    def LinearPlantMaps(self) -> LinearPlantMaps | None:
        """The plant maps as constant matrices, or None where they depend on the
        state (the roll-pitch-yaw coordinates)."""
        return None

    def base_position_indices(self) -> np.ndarray:
        """Indices into the plant's q of the base joint's positions."""
        base = self.base_joint()
        start = base.position_start()
        return np.arange(start, start + base.num_positions())

    @abc.abstractmethod
    def base_joint(self):
        """The plant's floating base joint."""

    def qdot_equals_v(self) -> bool:
        """Whether the reduced velocity is the derivative of q, as (11) and the
        controllers need (False only for `ReducedDynamics` of an rpy base, whose
        velocity holds the base's angular velocity)."""
        return True


def RequireReducedModel(name: str, value, *, example: str = "") -> ReducedModel:
    """Returns `value` if it is a ReducedModel in coordinates with q' = v; else
    a TypeError (not a ReducedModel) or a ValueError (q' != v) naming `name`."""
    if not isinstance(value, ReducedModel):
        hint = f" (e.g. {example})" if example else ""
        raise TypeError(
            f"{name} must be of type ReducedModel{hint}, got {type(value).__name__}"
        )
    if not value.qdot_equals_v():
        raise ValueError(
            f"{name} is a {type(value).__name__} whose velocity is not the "
            "derivative of its coordinates (an rpy base's angular velocity); the "
            "controllers need q' = v: use MakeReducedModel(plant, mode=...) "
            "(RpyReducedDynamics for an rpy base)"
        )
    return value


class TermsMemo:
    """A one-entry memo of a model's (M, C v) at (q, v) (float arrays): the
    systems of a closed loop evaluate their model at the same (q, v) several
    times per step (a sampled controller's update and the lumped-disturbance
    monitor's output at a sample, for one), and the terms are a function of
    (q, v) only. Returns copies, so that callers may modify them."""

    def __init__(self, compute):
        self._compute = compute
        self._last = LastValue(size=1)

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        M, bias = self._last.Get(ArraysKey(q, v), lambda: self._compute(q, v))
        return M.copy(), bias.copy()


def SelectorMatrix(rows: int, columns: int, indices) -> np.ndarray:
    """(rows, columns) with a one at (i, indices[i]): selects `indices`."""
    selector = np.zeros((rows, columns))
    selector[np.arange(rows), np.asarray(indices, dtype=int)] = 1.0
    return selector
