"""The free-floating reduced model of a space manipulator: base unactuated,
total linear and angular momentum zero, reduced coordinates = the joint angles.

The full plant (an `RpyFloatingJoint` base, zero gravity) has generalized
velocities v_full = [v_b; v_m], v_b = [base angular velocity w (world frame);
base origin velocity (world frame)] and v_m = q_m' the joint rates, and
dynamics M v_full' + c = [0; tau_m] (nothing acts on the base). Write

    M = [[M_bb, M_bm],
         [M_mb, M_mm]],      c = [c_b; c_m]   (Drake's CalcBiasTerm).

For Drake's floating-joint velocities, the base rows of M times v_full are the
total spatial momentum about the base origin, in the world frame:
M_bb v_b + M_bm v_m = [angular momentum about the base origin; linear momentum]
(checked against `CalcSpatialMomentumInWorldAboutPoint`). Zero momentum makes
these rows vanish, so the base velocity follows from the joint rates,

    v_b = -M_bb^-1 M_bm v_m,

and, since d/dt of zero momentum is zero, M_bb v_b' + M_bm v_m' + c_b = 0.
Eliminating v_b' from the joint rows gives Umetani and Yoshida's generalized
inertia matrix and its bias (the Schur complement over the base):

    H*(q_m) q_m'' + C* v = tau_m,
    H*    = M_mm - M_mb M_bb^-1 M_bm,
    C* v  = c_m  - M_mb M_bb^-1 c_b     (c at v_full = [v_b(v_m); v_m]).

Base pose. The base pose p_b = [roll, pitch, yaw, x, y, z] is not a function of
q_m (the zero angular momentum constraint is not integrable: a closed loop of
the joints reorients the base), so it stays part of the state; this class
takes it as an argument where the plant needs it and integrates nothing.
Its rate is p_b' = [E(rpy)^-1 w; base origin velocity], with E the
roll-pitch-yaw rate map of `systems.rpy_reduced_dynamics` (singular at
pitch = +-pi/2; `CalcBasePoseDerivative` refuses states near it).

Dependence on the base pose: none. With zero momentum, the kinetic energy
1/2 v_m' H* v_m is the energy of the joint motion relative to the system's
centre of mass, which is invariant under a rigid motion of the whole system
(a rotation or translation of the base carries every body along and changes
neither the relative motion nor the momentum constraint). Hence H*(q_m) and
C*(q_m, v_m) depend on the joint angles (and rates) only, not on the base
attitude nor position; the parts that do depend on the attitude, M_bb, M_bm
and v_b (world frame), cancel in the Schur complement. Measured on the spatial
benchmark: H* and C* v at random base poses agree with their values at the
zero pose to 3e-15 relative, i.e. to rounding
(tests/test_free_floating_dynamics.py). `base_pose` is
therefore optional in `CalcMassMatrix` and the bias (default the zero pose);
it matters for `CalcZeroMomentumBaseVelocity` (a world-frame velocity) and for
the plant state.
"""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from systems.reduced_dynamics import (
    ArmJoints,
    MakeRpyBasePlant,
    RequireFreeFlyerPlant,
    RequireRpyBase,
    _as_vector,
)
from systems.reduced_model import LinearPlantMaps, ReducedModel, SelectorMatrix
from systems.rpy_reduced_dynamics import (
    CalcRpyRateToAngularVelocityMatrix,
    CheckPitch,
)

__all__ = ["FreeFloatingReducedDynamics"]


class FreeFloatingReducedDynamics(ReducedModel):
    """Free-floating (zero linear and angular momentum) dynamics
    H*(q_m) q_m'' + C*(q_m, v_m) v_m = tau_m of a tree with an rpy base.

    `plant` must be finalized, have zero gravity and an `RpyFloatingJoint`
    base (load it with base_joint_type="rpy"); every other joint with
    velocities must have as many positions as velocities. Evaluations use a
    private context of `plant`, so the plant may also live in a Diagram.
    """

    mode = "free_floating"

    def __init__(self, plant: MultibodyPlant):
        owner = "FreeFloatingReducedDynamics"
        base = RequireRpyBase(RequireFreeFlyerPlant(plant, owner), owner)
        self._plant = plant
        self._base_joint = base
        self._bq = np.arange(base.position_start(), base.position_start() + 6)
        self._bv = np.arange(base.velocity_start(), base.velocity_start() + 6)
        joint_q, joint_v, self._joint_names = ArmJoints(plant, base)
        self._mq = np.array(joint_q, dtype=int)
        self._mv = np.array(joint_v, dtype=int)
        self._n = len(self._mv)
        if self._n == 0:
            raise ValueError("the plant has no arm joints to reduce to")
        self._BB = np.ix_(self._bv, self._bv)
        self._BM = np.ix_(self._bv, self._mv)
        self._MM = np.ix_(self._mv, self._mv)
        self._meaning = f"{self._n} joint values ({', '.join(self._joint_names)})"
        self._context = plant.CreateDefaultContext()
        self._q_full = np.zeros(plant.num_positions())
        self._v_full = np.zeros(plant.num_velocities())

    @staticmethod
    def FromSdf(sdf_path: str) -> "FreeFloatingReducedDynamics":
        """Loads the SDF or URDF file `sdf_path` (`MakeRpyBasePlant`), reduced."""
        return FreeFloatingReducedDynamics(MakeRpyBasePlant(sdf_path))

    def plant(self) -> MultibodyPlant:
        return self._plant

    def base_joint(self):
        return self._base_joint

    def num_reduced(self) -> int:
        """n: the number of joint coordinates (7 for the spatial benchmark)."""
        return self._n

    def coordinate_names(self) -> list[str]:
        """The arm joints' names."""
        return list(self._joint_names)

    def joint_position_indices(self) -> np.ndarray:
        """Indices into the plant's q of q_m."""
        return self._mq.copy()

    def joint_velocity_indices(self) -> np.ndarray:
        """Indices into the plant's v of v_m."""
        return self._mv.copy()

    def base_position_indices(self) -> np.ndarray:
        """Indices into the plant's q of the base pose [roll, pitch, yaw, x, y, z]."""
        return self._bq.copy()

    def base_velocity_indices(self) -> np.ndarray:
        """Indices into the plant's v of v_b = [w (world); base origin velocity]."""
        return self._bv.copy()

    def MakeGeneralizedForceMap(self) -> np.ndarray:
        """(nv, n) matrix mapping joint torques tau_m to the plant's generalized
        forces (zero on the six base velocities)."""
        force_map = np.zeros((self._plant.num_velocities(), self._n))
        force_map[self._mv, np.arange(self._n)] = 1.0
        return force_map

    def CalcGeneralizedForces(self, tau_m) -> np.ndarray:
        """The plant's generalized forces (nv,) for joint torques `tau_m`."""
        return self.MakeGeneralizedForceMap() @ self._check("tau_m", tau_m)

    # -- checks ---------------------------------------------------------------

    def _check(self, name, value) -> np.ndarray:
        return _as_vector(name, value, self._n, self._meaning)

    def _check_base_pose(self, base_pose) -> np.ndarray:
        if base_pose is None:
            return np.zeros(6)
        return _as_vector(
            "base_pose", base_pose, 6, "[roll, pitch, yaw, x, y, z] of the base"
        )

    # -- evaluations ----------------------------------------------------------

    def _set_positions(self, q_m, base_pose) -> np.ndarray:
        """Sets the private context; returns the full mass matrix."""
        self._q_full[self._mq] = q_m
        self._q_full[self._bq] = base_pose
        self._plant.SetPositions(self._context, self._q_full)
        return self._plant.CalcMassMatrix(self._context)

    def _base_velocity(self, M, v_m) -> np.ndarray:
        return -np.linalg.solve(M[self._BB], M[self._BM] @ v_m)

    def CalcMassMatrix(self, q_m, *, base_pose=None) -> np.ndarray:
        """H*(q_m), (n, n), symmetric positive definite. `base_pose` (default
        zero) does not change it (see the module docstring)."""
        q_m = self._check("q_m", q_m)
        M = self._set_positions(q_m, self._check_base_pose(base_pose))
        M_bm = M[self._BM]
        H = M[self._MM] - M_bm.T @ np.linalg.solve(M[self._BB], M_bm)
        return 0.5 * (H + H.T)

    def CalcMassMatrixAndBiasTerm(
        self, q_m, v_m, *, base_pose=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(H*(q_m), C*(q_m, v_m) v_m) from one evaluation of the full M and c."""
        q_m, v_m = self._check("q_m", q_m), self._check("v_m", v_m)
        M = self._set_positions(q_m, self._check_base_pose(base_pose))
        M_bb, M_bm = M[self._BB], M[self._BM]
        v_full = self._v_full
        v_full[self._mv] = v_m
        v_full[self._bv] = -np.linalg.solve(M_bb, M_bm @ v_m)
        self._plant.SetVelocities(self._context, v_full)
        c = self._plant.CalcBiasTerm(self._context)
        # One factorization for M_bb^-1 [M_bm, c_b].
        X = np.linalg.solve(M_bb, np.column_stack([M_bm, c[self._bv]]))
        H = M[self._MM] - M_bm.T @ X[:, : self._n]
        bias = c[self._mv] - M_bm.T @ X[:, self._n]
        return 0.5 * (H + H.T), bias

    def CalcBiasTerm(self, q_m, v_m, *, base_pose=None) -> np.ndarray:
        """C*(q_m, v_m) v_m, (n,)."""
        return self.CalcMassMatrixAndBiasTerm(q_m, v_m, base_pose=base_pose)[1]

    def CalcForwardDynamics(self, q_m, v_m, tau_m, *, base_pose=None) -> np.ndarray:
        """q_m'' = H*^-1 (tau_m - C* v_m)."""
        tau_m = self._check("tau_m", tau_m)
        H, bias = self.CalcMassMatrixAndBiasTerm(q_m, v_m, base_pose=base_pose)
        return np.linalg.solve(H, tau_m - bias)

    def CalcZeroMomentumBaseVelocity(self, q_m, v_m, base_pose) -> np.ndarray:
        """v_b = -M_bb^-1 M_bm v_m = [w (world); base origin velocity (world)],
        the base velocity with zero total linear and angular momentum."""
        q_m, v_m = self._check("q_m", q_m), self._check("v_m", v_m)
        M = self._set_positions(q_m, self._check_base_pose(base_pose))
        return self._base_velocity(M, v_m)

    def CalcBasePoseDerivative(self, q_m, v_m, base_pose) -> np.ndarray:
        """d/dt [roll, pitch, yaw, x, y, z] = [E(rpy)^-1 w; base origin velocity]
        at zero momentum; refuses |cos(pitch)| < PITCH_COS_TOLERANCE."""
        base_pose = self._check_base_pose(base_pose)
        CheckPitch(base_pose[1], what="base pitch")
        v_b = self.CalcZeroMomentumBaseVelocity(q_m, v_m, base_pose)
        E = CalcRpyRateToAngularVelocityMatrix(base_pose[:3])
        return np.concatenate([np.linalg.solve(E, v_b[:3]), v_b[3:]])

    # -- states ---------------------------------------------------------------

    def PlantStateFromState(self, base_pose, q_m, v_m) -> np.ndarray:
        """The plant state [q_full; v_full] at base pose `base_pose`, joints
        (q_m, v_m) and zero total linear and angular momentum. A base pitch with
        |cos(pitch)| < PITCH_COS_TOLERANCE is refused: the plant's rpy base joint
        cannot be integrated there."""
        base_pose = self._check_base_pose(base_pose)
        CheckPitch(base_pose[1], what="base pitch")
        q_m, v_m = self._check("q_m", q_m), self._check("v_m", v_m)
        M = self._set_positions(q_m, base_pose)
        q_full = self._q_full.copy()
        v_full = np.zeros(self._plant.num_velocities())
        v_full[self._mv] = v_m
        v_full[self._bv] = self._base_velocity(M, v_m)
        return np.concatenate([q_full, v_full])

    def StateFromPlantState(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(base_pose, q_m, v_m) from a plant state [q_full; v_full] (the base
        velocity is dropped; it is determined by zero momentum)."""
        nq, nv = self._plant.num_positions(), self._plant.num_velocities()
        x = _as_vector("x", x, nq + nv, "the plant state [q_full; v_full]")
        q_full, v_full = x[:nq], x[nq:]
        return q_full[self._bq].copy(), q_full[self._mq].copy(), v_full[self._mv].copy()

    def PlantStateFromReducedState(self, q, v, *, base_pose=None) -> np.ndarray:
        """`PlantStateFromState(base_pose, q, v)` (the ReducedModel name);
        `base_pose` [roll, pitch, yaw, x, y, z], default zero."""
        return self.PlantStateFromState(base_pose, q, v)

    def ReducedStateFromPlantState(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(q_m, v_m) from a plant state."""
        _, q_m, v_m = self.StateFromPlantState(x)
        return q_m, v_m

    def ReducedAccelerationFromPlant(self, x, vdot_full) -> np.ndarray:
        """The joints' part of the plant's generalized acceleration."""
        return np.asarray(vdot_full, dtype=float)[self._mv].copy()

    def GeneralizedForcesFromTorque(self, x, tau) -> np.ndarray:
        """Joint torques on the joints (nothing acts on the base)."""
        return self.CalcGeneralizedForces(tau)

    def LinearPlantMaps(self) -> LinearPlantMaps:
        nq, nv, n = self._plant.num_positions(), self._plant.num_velocities(), self._n
        state_selector = np.zeros((2 * n, nq + nv))
        state_selector[:n, :nq] = SelectorMatrix(n, nq, self._mq)
        state_selector[n:, nq:] = SelectorMatrix(n, nv, self._mv)
        return LinearPlantMaps(
            state_selector=state_selector,
            acceleration_selector=SelectorMatrix(n, nv, self._mv),
            force_map=self.MakeGeneralizedForceMap(),
        )

    def SetState(self, plant_context, base_pose, q_m, v_m) -> None:
        """Sets `plant_context` (of this plant) to a zero-momentum state."""
        self._plant.SetPositionsAndVelocities(
            plant_context, self.PlantStateFromState(base_pose, q_m, v_m)
        )

    def GetState(self, plant_context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(base_pose, q_m, v_m) from `plant_context` (of this plant)."""
        return self.StateFromPlantState(
            self._plant.GetPositionsAndVelocities(plant_context)
        )
