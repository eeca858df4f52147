"""The reduced model (11) of a free-flying manipulator with a roll-pitch-yaw
base, in coordinates where qdot = v holds exactly.

`ReducedDynamics` of a plant whose base has an `RpyFloatingJoint` gives the
zero-linear-momentum dynamics M*(q) w' + C*(q, w) w = tau_body in the reduced
velocity w = [omega; qdot_arm], where omega is the base angular velocity in the
world frame (Drake's velocity of that joint), not the derivative of the angles.
This module changes the velocity coordinates to the derivative of

    q = [roll, pitch, yaw of the base; arm joint angles],   v = qdot.

With Drake's (extrinsic X-Y-Z, i.e. R = Rz(yaw) Ry(pitch) Rx(roll)) convention,
omega = E(rpy) rpy' with

    E = [[cp cy, -sy, 0],
         [cp sy,  cy, 0],
         [  -sp,   0, 1]],     det E = cos(pitch),

so w = T(q) qdot with T = blockdiag(E, I). Substituting w' = T qdot'' + Tdot qdot
and multiplying by T^T (the principle of virtual power):

    M(q)          = T^T M* T,
    C(q, qdot) qdot = T^T (M* Tdot qdot + C*(q, T qdot) T qdot),
    tau           = T^T tau_body   (tau_body = T^-T tau acts on the plant),

which is (11) with q' = v. Since the map is a change of coordinates of a
mechanical system, M is symmetric positive definite and Mdot - 2C is
skew-symmetric for the Christoffel C. The coordinates are singular at
pitch = +-pi/2 (E is not invertible there); states with |cos(pitch)| below
`PITCH_COS_TOLERANCE` are refused with a ValueError.
"""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from systems.reduced_dynamics import (
    MakeRpyBasePlant,
    ReducedDynamics,
    RequireRpyBase,
    _as_vector,
)
from systems.reduced_model import ReducedModel

__all__ = [
    "PITCH_COS_TOLERANCE",
    "CheckPitch",
    "CalcRpyRateToAngularVelocityMatrix",
    "CalcRpyRateToAngularVelocityMatrixDot",
    "RpyReducedDynamics",
]

#: States with |cos(pitch)| below this are refused (the roll-pitch-yaw
#: coordinates are singular at pitch = +-pi/2).
PITCH_COS_TOLERANCE = 1e-3


def CheckPitch(pitch, *, what: str = "pitch") -> None:
    """Raises a ValueError naming `what` if |cos(pitch)| < PITCH_COS_TOLERANCE
    (the roll-pitch-yaw rates are undefined at pitch = +-pi/2)."""
    cos_pitch = np.cos(pitch)
    if abs(cos_pitch) < PITCH_COS_TOLERANCE:
        raise ValueError(
            f"{what} = {float(pitch)!r} rad has |cos(pitch)| = "
            f"{abs(cos_pitch):.3g} < {PITCH_COS_TOLERANCE}: roll-pitch-yaw "
            "coordinates are singular at pitch = +-pi/2 (the rpy rates are "
            "undefined there)"
        )


def CalcRpyRateToAngularVelocityMatrix(rpy) -> np.ndarray:
    """E(rpy), (3, 3): omega_world = E(rpy) rpy' for Drake's RollPitchYaw."""
    _, pitch, yaw = rpy
    cp, sp, cy, sy = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([[cp * cy, -sy, 0.0], [cp * sy, cy, 0.0], [-sp, 0.0, 1.0]])


def CalcRpyRateToAngularVelocityMatrixDot(rpy, rpy_dot) -> np.ndarray:
    """dE/dt along rpy' (E depends on pitch and yaw only)."""
    _, pitch, yaw = rpy
    _, pd, yd = rpy_dot
    cp, sp, cy, sy = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [-sp * cy * pd - cp * sy * yd, -cy * yd, 0.0],
            [-sp * sy * pd + cp * cy * yd, -sy * yd, 0.0],
            [-cp * pd, 0.0, 0.0],
        ]
    )


class RpyReducedDynamics(ReducedModel):
    """Reduced (zero linear momentum) dynamics M(q) qdot'' + C(q, qdot) qdot = tau
    of a free flyer with a roll-pitch-yaw base, q = [roll, pitch, yaw, joints].

    Wraps `ReducedDynamics(plant)`; `plant` must have been loaded with
    base_joint_type="rpy" (an `RpyFloatingJoint` base). Velocities and torques
    here are in the q coordinates (v = qdot); `CalcGeneralizedForces` maps a
    torque to the plant's generalized forces.
    """

    mode = "free_flying"

    def __init__(self, plant: MultibodyPlant):
        self._reduced = ReducedDynamics(plant)
        RequireRpyBase(self._reduced.base_joint(), "RpyReducedDynamics")
        self._n = self._reduced.num_reduced()
        self._meaning = (
            f"[roll, pitch, yaw of the base, {self._n - 3} arm joint angles]"
        )

    @staticmethod
    def FromSdf(sdf_path: str) -> "RpyReducedDynamics":
        """Loads the SDF or URDF file `sdf_path` (`MakeRpyBasePlant`), reduced."""
        return RpyReducedDynamics(MakeRpyBasePlant(sdf_path))

    def plant(self) -> MultibodyPlant:
        return self._reduced.plant()

    def base_joint(self):
        return self._reduced.base_joint()

    def coordinate_names(self) -> list[str]:
        """ "base_roll", "base_pitch", "base_yaw", then the arm joints' names."""
        return ["base_roll", "base_pitch", "base_yaw"] + (
            self._reduced.coordinate_names()[3:]
        )

    def reduced_dynamics(self) -> ReducedDynamics:
        """The wrapped model in the angular-velocity coordinates."""
        return self._reduced

    def num_reduced(self) -> int:
        """n = 3 + the number of arm joints."""
        return self._n

    def _check_q(self, q) -> np.ndarray:
        q = _as_vector("q", q, self._n, self._meaning)
        CheckPitch(q[1])
        return q

    def _check_v(self, v) -> np.ndarray:
        return _as_vector("v", v, self._n, f"the derivative of {self._meaning}")

    def CalcVelocityMap(self, q) -> np.ndarray:
        """T(q), (n, n): the wrapped model's velocity [omega_world; joint rates]
        is T(q) qdot."""
        q = self._check_q(q)
        T = np.eye(self._n)
        T[:3, :3] = CalcRpyRateToAngularVelocityMatrix(q[:3])
        return T

    def CalcMassMatrixAndBiasTerm(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """(M(q), C(q, v) v) = (T^T M* T, T^T (M* Tdot v + C* T v))."""
        return self._Terms(self._check_q(q), self._check_v(v))

    def _Terms(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        E = CalcRpyRateToAngularVelocityMatrix(q[:3])
        w = v.copy()
        w[:3] = E @ v[:3]
        M_star, bias_star = self._reduced.CalcMassMatrixAndBiasTermUnchecked(q, w)
        # T^T X T and T^T y with T = blockdiag(E, I), without forming T.
        MT = M_star.copy()
        MT[:, :3] = M_star[:, :3] @ E
        M = MT.copy()
        M[:3, :] = E.T @ MT[:3, :]
        tdot_v = np.zeros(self._n)
        tdot_v[:3] = CalcRpyRateToAngularVelocityMatrixDot(q[:3], v[:3]) @ v[:3]
        y = M_star @ tdot_v + bias_star
        y[:3] = E.T @ y[:3]
        return 0.5 * (M + M.T), y

    def _CalcTermsUnchecked(
        self, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The unchecked evaluation still refuses the attitude singularity."""
        CheckPitch(q[1])
        return self._Terms(q, v)

    def CalcMassMatrix(self, q) -> np.ndarray:
        """M(q), (n, n), symmetric positive definite."""
        return self.CalcMassMatrixAndBiasTerm(q, np.zeros(self._n))[0]

    def CalcBiasTerm(self, q, v) -> np.ndarray:
        """C(q, v) v, (n,)."""
        return self.CalcMassMatrixAndBiasTerm(q, v)[1]

    def CalcForwardDynamics(self, q, v, tau) -> np.ndarray:
        """qdot'' = M^-1 (tau - C v)."""
        tau = _as_vector("tau", tau, self._n, f"torques on {self._meaning}")
        M, bias = self.CalcMassMatrixAndBiasTerm(q, v)
        return np.linalg.solve(M, tau - bias)

    def CalcBodyTorque(self, q, tau) -> np.ndarray:
        """tau_body = T^-T tau: the wrapped model's torque [base torque in the
        world frame; joint torques] that does the same virtual work."""
        q = self._check_q(q)
        tau = _as_vector("tau", tau, self._n, f"torques on {self._meaning}")
        E = CalcRpyRateToAngularVelocityMatrix(q[:3])
        tau_body = tau.copy()
        tau_body[:3] = np.linalg.solve(E.T, tau[:3])
        return tau_body

    def CalcGeneralizedForces(self, q, tau) -> np.ndarray:
        """The plant's generalized forces (nv,) for torque `tau` in the q
        coordinates (zero force on the base translation)."""
        return self._reduced.ScatterTorque(self.CalcBodyTorque(q, tau))

    def PlantStateFromState(self, q, v, *, com_position=None) -> np.ndarray:
        """The plant state [q_full; v_full] at (q, v = qdot) with zero linear
        momentum and the centre of mass at `com_position` (default origin)."""
        w = self.CalcVelocityMap(q) @ self._check_v(v)
        return self._reduced.PlantStateFromReducedState(q, w, com_position=com_position)

    def StateFromPlantState(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(q, v = qdot) from a plant state [q_full; v_full]."""
        q, w = self._reduced.ReducedStateFromPlantState(x)
        q = self._check_q(q)
        v = w.copy()
        v[:3] = np.linalg.solve(CalcRpyRateToAngularVelocityMatrix(q[:3]), w[:3])
        return q, v

    def PlantStateFromReducedState(self, q, v, *, com_position=None) -> np.ndarray:
        """`PlantStateFromState` (the ReducedModel name)."""
        return self.PlantStateFromState(q, v, com_position=com_position)

    def ReducedStateFromPlantState(self, x) -> tuple[np.ndarray, np.ndarray]:
        """`StateFromPlantState` (the ReducedModel name)."""
        return self.StateFromPlantState(x)

    def ReducedAccelerationFromPlant(self, x, vdot_full) -> np.ndarray:
        """q'' from the plant's acceleration: w' = T q'' + Tdot q', so the
        attitude part is E^-1 (omega' - Edot rpy')."""
        q, v = self.StateFromPlantState(x)
        w_dot = self._reduced.ReducedAccelerationFromPlant(x, vdot_full)
        E = CalcRpyRateToAngularVelocityMatrix(q[:3])
        E_dot = CalcRpyRateToAngularVelocityMatrixDot(q[:3], v[:3])
        w_dot[:3] = np.linalg.solve(E, w_dot[:3] - E_dot @ v[:3])
        return w_dot

    def GeneralizedForcesFromTorque(self, x, tau) -> np.ndarray:
        """`CalcGeneralizedForces` at the plant state's attitude."""
        q, _ = self._reduced.ReducedStateFromPlantState(x)
        return self.CalcGeneralizedForces(q, tau)

    def SetState(self, plant_context, q, v, *, com_position=None) -> None:
        """Sets `plant_context` (a context of this plant) to (q, v = qdot) with
        zero linear momentum."""
        x = self.PlantStateFromState(q, v, com_position=com_position)
        self.plant().SetPositionsAndVelocities(plant_context, x)

    def GetState(self, plant_context) -> tuple[np.ndarray, np.ndarray]:
        """(q, v = qdot) from `plant_context` (a context of this plant)."""
        return self.StateFromPlantState(
            self.plant().GetPositionsAndVelocities(plant_context)
        )
