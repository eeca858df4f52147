"""The paper's reduced model (11) of a free-flying manipulator, from any
MultibodyPlant of a floating-base tree.

The full plant has generalized velocities v_full = [base translation v_t,
base attitude rates, joint rates]. In the attitude-controlled free-flying mode
nothing acts on the base translation and the total linear momentum is zero, so
the base translation is eliminated (Routh reduction with zero momentum). The
reduced coordinates are

    q = [base attitude, joint angles],   v = [base angular velocity, joint rates],

and the reduced dynamics M*(q) vdot + C*(q, v) v = tau follow from the full
dynamics M vdot_full + c = [0; tau] by a Schur complement over v_t:

    M*    = M_rr - M_rt M_tt^-1 M_tr,
    C* v  = c_r  - M_rt M_tt^-1 c_t    (c evaluated at the zero-momentum v_t),
    v_t   = -M_tt^-1 M_tr v            (zero linear momentum: the rows of M for the
                                        base translation are the linear momentum).

The reduction is written for any tree whose base joint has Cartesian
translation coordinates in the world (PlanarJoint or RpyFloatingJoint). With a
PlanarJoint, the reduced v equals qdot: this is the model the controllers use
for a planar base. With an RpyFloatingJoint the reduced velocity holds the base
angular velocity in the world frame, which is not the derivative of the
roll-pitch-yaw angles; `RpyReducedDynamics` wraps this class into coordinates
with qdot = v, which the controllers need. A QuaternionFloatingJoint base is
rejected (four attitude coordinates, three rates).
"""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Joint

from systems.free_flying_plant import MakeFreeFlyingPlant
from systems.reduced_model import LinearPlantMaps, ReducedModel, SelectorMatrix

__all__ = [
    "RequireFreeFlyerPlant",
    "RequireRpyBase",
    "MakeRpyBasePlant",
    "ArmJoints",
    "ReducedDynamics",
]

_SUPPORTED_BASE_JOINTS = ("planar", "rpy_floating")
_FLOATING_JOINTS = _SUPPORTED_BASE_JOINTS + ("quaternion_floating",)
_AXES = {"x": 0, "y": 1, "z": 2}


def _as_vector(name: str, value, size: int, meaning: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (size,):
        raise ValueError(
            f"{name} has shape {array.shape}, expected ({size},) = {meaning}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}={array.tolist()} must be finite")
    return array


def _as_slice(indices: np.ndarray):
    """`indices` as a slice if they are a contiguous increasing range."""
    if len(indices) > 0 and np.array_equal(
        indices, np.arange(indices[0], indices[0] + len(indices))
    ):
        return slice(int(indices[0]), int(indices[0]) + len(indices))
    return indices


def _find_base_joint(plant: MultibodyPlant) -> Joint:
    world = plant.world_body().index()
    candidates = [
        plant.get_joint(index)
        for index in plant.GetJointIndices()
        if plant.get_joint(index).parent_body().index() == world
        and plant.get_joint(index).type_name() in _FLOATING_JOINTS
    ]
    if not candidates:
        raise ValueError(
            "the plant has no floating base: no planar or floating joint connects "
            "a body to the world"
        )
    if len(candidates) > 1:
        raise ValueError(
            f"the plant has {len(candidates)} floating bodies "
            f"({[j.child_body().name() for j in candidates]}); expected one base"
        )
    (joint,) = candidates
    if joint.type_name() not in _SUPPORTED_BASE_JOINTS:
        raise ValueError(
            f"base joint {joint.name()!r} is a {joint.type_name()} joint; the "
            f"reduced model supports {_SUPPORTED_BASE_JOINTS} (load the model file "
            "with base_joint_type='planar' or 'rpy')"
        )
    return joint


def RequireFreeFlyerPlant(plant, owner: str) -> Joint:
    """Checks that `plant` is a finalized, gravity-free MultibodyPlant with one
    floating base (errors name `owner`, the reduced model being built); returns
    the base joint."""
    if not isinstance(plant, MultibodyPlant):
        raise TypeError(
            f"plant must be a MultibodyPlant, got {type(plant).__name__} (for an "
            f"SDF or URDF file use {owner}.FromSdf(path))"
        )
    if not plant.is_finalized():
        raise ValueError("the plant must be finalized before reducing it")
    gravity = plant.gravity_field().gravity_vector()
    if np.any(gravity != 0.0):
        raise ValueError(
            f"the plant has gravity {gravity.tolist()}; {owner}, a reduced model of "
            "a free flyer, requires zero gravity"
        )
    return _find_base_joint(plant)


def RequireRpyBase(base: Joint, owner: str) -> Joint:
    """Returns `base` if it is an `RpyFloatingJoint` (`owner`, a reduced model
    in roll-pitch-yaw base coordinates, needs one); else a ValueError saying how
    to load the model."""
    if base.type_name() != "rpy_floating":
        raise ValueError(
            f"base joint {base.name()!r} is a {base.type_name()} joint; "
            f"{owner} needs an rpy_floating base (load the model with "
            "base_joint_type='rpy')"
        )
    return base


def MakeRpyBasePlant(sdf_path: str) -> MultibodyPlant:
    """The finalized plant of the SDF or URDF file `sdf_path` with an
    RpyFloatingJoint base (`MakeFreeFlyingPlant`)."""
    return MakeFreeFlyingPlant(sdf_path, base_joint_type="rpy").plant


def ArmJoints(plant: MultibodyPlant, base: Joint) -> tuple[list, list, list]:
    """(position indices, velocity indices, names) of every joint of `plant` with
    velocities but `base`, refusing any but single-DoF joints (the reduced
    models need qdot = v and one named coordinate per joint)."""
    joint_q, joint_v, names = [], [], []
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.index() == base.index() or joint.num_velocities() == 0:
            continue
        if joint.num_positions() != 1 or joint.num_velocities() != 1:
            raise ValueError(
                f"joint {joint.name()!r} ({joint.type_name()}) has "
                f"{joint.num_positions()} positions and {joint.num_velocities()} "
                "velocities; the reduced models take single-DoF arm joints "
                "(revolute or prismatic: one coordinate each, qdot = v)"
            )
        joint_q += range(
            joint.position_start(), joint.position_start() + joint.num_positions()
        )
        joint_v += range(
            joint.velocity_start(), joint.velocity_start() + joint.num_velocities()
        )
        names.append(joint.name())
    return joint_q, joint_v, names


class ReducedDynamics(ReducedModel):
    """Reduced (zero linear momentum) dynamics M*(q), C*(q, v) v of a free flyer.

    Evaluations use a private context of `plant`, so the plant may also live in
    a Diagram. Methods follow Drake's naming (CalcMassMatrix, CalcBiasTerm).
    """

    mode = "free_flying"

    def __init__(self, plant: MultibodyPlant):
        base = RequireFreeFlyerPlant(plant, "ReducedDynamics")
        self._plant = plant
        self._base_joint = base
        q_start, v_start = base.position_start(), base.velocity_start()
        q_suffix = [base.position_suffix(i) for i in range(base.num_positions())]
        v_suffix = [base.velocity_suffix(i) for i in range(base.num_velocities())]
        # Base translation: positions named x, y, z; velocities vx, vy, vz.
        self._base_translation_q = np.array(
            [q_start + i for i, s in enumerate(q_suffix) if s in _AXES], dtype=int
        )
        self._translation_axes = np.array(
            [_AXES[s] for s in q_suffix if s in _AXES], dtype=int
        )
        t = [v_start + i for i, s in enumerate(v_suffix) if s.startswith("v")]
        attitude_q = [q_start + i for i, s in enumerate(q_suffix) if s not in _AXES]
        attitude_v = [v_start + i for i, s in enumerate(v_suffix) if s.startswith("w")]
        joint_q, joint_v, self._joint_names = ArmJoints(plant, base)
        self._t = np.array(t, dtype=int)
        self._q_indices = np.array(attitude_q + joint_q, dtype=int)
        self._r = np.array(attitude_v + joint_v, dtype=int)
        self._n = len(self._r)
        self._num_attitude = len(attitude_v)
        self._context = plant.CreateDefaultContext()
        self._q_full = plant.GetPositions(self._context).copy()
        self._v_full = np.zeros(plant.num_velocities())
        # Index sets as slices where they are contiguous (the usual case), since
        # fancy indexing dominates the cost of these small computations.
        self._rs, self._ts = _as_slice(self._r), _as_slice(self._t)
        self._qs = _as_slice(self._q_indices)
        both = isinstance(self._rs, slice) and isinstance(self._ts, slice)
        self._RR = (self._rs, self._rs) if both else np.ix_(self._r, self._r)
        self._TR = (self._ts, self._rs) if both else np.ix_(self._t, self._r)
        self._meaning = (
            f"[{self._num_attitude} base attitude, {self._n - self._num_attitude} "
            f"arm joint] ({', '.join(self._joint_names)})"
        )
        # With Cartesian base translation in the world frame, the translation block
        # of M is the total mass times identity at every configuration.
        total_mass = plant.CalcTotalMass(self._context)
        self._translation_mass = total_mass
        for seed in (1, 2):
            q_full = np.random.default_rng(seed).uniform(-1, 1, plant.num_positions())
            plant.SetPositions(self._context, q_full)
            block = plant.CalcMassMatrix(self._context)[np.ix_(self._t, self._t)]
            if not np.allclose(block, total_mass * np.eye(len(self._t)), rtol=1e-12):
                raise ValueError(
                    "the base translation block of the mass matrix is not the total "
                    f"mass times identity; unsupported base joint {base.name()!r}"
                )
        plant.SetPositions(self._context, self._q_full)

    @staticmethod
    def FromSdf(sdf_path: str, *, base_joint_type: str = "planar") -> "ReducedDynamics":
        """Loads the SDF or URDF file `sdf_path` with `MakeFreeFlyingPlant` and
        reduces it."""
        return ReducedDynamics(
            MakeFreeFlyingPlant(sdf_path, base_joint_type=base_joint_type).plant
        )

    def plant(self) -> MultibodyPlant:
        return self._plant

    def base_joint(self) -> Joint:
        return self._base_joint

    def num_reduced(self) -> int:
        """n: the number of reduced coordinates (3 for the planar benchmark)."""
        return self._n

    def coordinate_names(self) -> list[str]:
        """ "base_angle" (planar base) or "base_wx", "base_wy", "base_wz" (the
        world angular velocity's integrals are no coordinates: rpy base), then
        the arm joints' names."""
        if self._num_attitude == 1:
            attitude = ["base_angle"]
        else:
            attitude = [f"base_w{axis}" for axis in "xyz"][: self._num_attitude]
        return attitude + list(self._joint_names)

    def qdot_equals_v(self) -> bool:
        """True for a planar base; with an rpy base v holds the base's angular
        velocity (wrap it in RpyReducedDynamics)."""
        return self._base_joint.type_name() == "planar"

    def num_base_translations(self) -> int:
        return len(self._t)

    def reduced_position_indices(self) -> np.ndarray:
        """Indices into the plant's q of the reduced q (attitude, then joints)."""
        return self._q_indices.copy()

    def reduced_velocity_indices(self) -> np.ndarray:
        """Indices into the plant's v of the reduced v (attitude, then joints)."""
        return self._r.copy()

    def base_translation_velocity_indices(self) -> np.ndarray:
        return self._t.copy()

    def MakeReducedStateSelector(self) -> np.ndarray:
        """(2n, nq + nv) matrix mapping the plant state to [q; v] reduced."""
        plant = self._plant
        nq, nv, n = plant.num_positions(), plant.num_velocities(), self._n
        selector = np.zeros((2 * n, nq + nv))
        selector[np.arange(n), self._q_indices] = 1.0
        selector[n + np.arange(n), nq + self._r] = 1.0
        return selector

    def MakeGeneralizedForceMap(self) -> np.ndarray:
        """(nv, n) matrix mapping reduced torques to the plant's generalized forces
        (zero force on the base translation)."""
        force_map = np.zeros((self._plant.num_velocities(), self._n))
        force_map[self._r, np.arange(self._n)] = 1.0
        return force_map

    def LinearPlantMaps(self) -> LinearPlantMaps:
        nv = self._plant.num_velocities()
        return LinearPlantMaps(
            state_selector=self.MakeReducedStateSelector(),
            acceleration_selector=SelectorMatrix(self._n, nv, self._r),
            force_map=self.MakeGeneralizedForceMap(),
        )

    def ReducedAccelerationFromPlant(self, x, vdot_full) -> np.ndarray:
        """The reduced part of the plant's generalized acceleration."""
        return np.asarray(vdot_full, dtype=float)[self._r].copy()

    def GeneralizedForcesFromTorque(self, x, tau) -> np.ndarray:
        """Reduced torques on the reduced velocities (zero on the translation)."""
        return self.ScatterTorque(_as_vector("tau", tau, self._n, self._meaning))

    def ScatterTorque(self, tau: np.ndarray) -> np.ndarray:
        """MakeGeneralizedForceMap() @ tau for a float array of size n, without
        forming the matrix (the same values: it selects)."""
        force = np.zeros(self._plant.num_velocities())
        force[self._r] = tau
        return force

    def _check_q(self, q) -> np.ndarray:
        return _as_vector("q", q, self._n, self._meaning)

    def _check_v(self, v) -> np.ndarray:
        return _as_vector("v", v, self._n, self._meaning)

    def _set_positions(self, q: np.ndarray) -> np.ndarray:
        """Sets the private context to reduced `q`; returns the full mass matrix."""
        self._q_full[self._qs] = q
        self._plant.SetPositions(self._context, self._q_full)
        return self._plant.CalcMassMatrix(self._context)

    def _zero_momentum_velocity(self, M: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The full v at reduced v with v_t = -M_tt^-1 M_tr v (zero momentum)."""
        v_full = self._v_full
        v_full[self._rs] = v
        v_full[self._ts] = -(M[self._TR] @ v) / self._translation_mass
        return v_full

    def CalcMassMatrix(self, q) -> np.ndarray:
        """M*(q), (n, n), symmetric positive definite."""
        M = self._set_positions(self._check_q(q))
        M_tr = M[self._TR]
        return M[self._RR] - (M_tr.T @ M_tr) / self._translation_mass

    def CalcMassMatrixAndBiasTerm(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """(M*(q), C*(q, v) v) from one evaluation of the full mass matrix."""
        return self.CalcMassMatrixAndBiasTermUnchecked(
            self._check_q(q), self._check_v(v)
        )

    def _CalcTermsUnchecked(
        self, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        M = self._set_positions(q)
        M_tr = M[self._TR]
        m = self._translation_mass
        v_full = self._v_full
        v_full[self._rs] = v
        v_full[self._ts] = -(M_tr @ v) / m
        self._plant.SetVelocities(self._context, v_full)
        c = self._plant.CalcBiasTerm(self._context)
        M_tr_T = M_tr.T
        M_star = M[self._RR] - (M_tr_T @ M_tr) / m
        bias = c[self._rs] - (M_tr_T @ c[self._ts]) / m
        return M_star, bias

    def CalcBiasTerm(self, q, v) -> np.ndarray:
        """C*(q, v) v, (n,): Coriolis and centrifugal terms of the reduced model."""
        return self.CalcMassMatrixAndBiasTerm(q, v)[1]

    def CalcForwardDynamics(self, q, v, tau) -> np.ndarray:
        """vdot = M*^-1 (tau - C* v)."""
        tau = _as_vector("tau", tau, self._n, self._meaning)
        M_star, bias = self.CalcMassMatrixAndBiasTerm(q, v)
        return np.linalg.solve(M_star, tau - bias)

    def CalcZeroMomentumBaseVelocity(self, q, v) -> np.ndarray:
        """The base translational velocity (world frame) that makes the total
        linear momentum zero at reduced (q, v)."""
        q, v = self._check_q(q), self._check_v(v)
        M = self._set_positions(q)
        return self._zero_momentum_velocity(M, v)[self._t].copy()

    def PlantStateFromReducedState(self, q, v, *, com_position=None) -> np.ndarray:
        """The plant state [q_full; v_full] at reduced (q, v) with zero linear
        momentum and the system's centre of mass at `com_position` (default the
        origin; it does not affect the reduced dynamics)."""
        q, v = self._check_q(q), self._check_v(v)
        com = np.zeros(3) if com_position is None else np.asarray(com_position, float)
        if com.shape != (3,):
            raise ValueError(f"com_position has shape {com.shape}, expected (3,)")
        q_full = np.zeros(self._plant.num_positions())
        q_full[self._q_indices] = q
        self._plant.SetPositions(self._context, q_full)
        com_now = self._plant.CalcCenterOfMassPositionInWorld(self._context)
        q_full[self._base_translation_q] = (com - com_now)[self._translation_axes]
        self._plant.SetPositions(self._context, q_full)
        M = self._plant.CalcMassMatrix(self._context)
        return np.concatenate([q_full, self._zero_momentum_velocity(M, v)])

    def ReducedStateFromPlantState(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) reduced from a plant state [q_full; v_full]."""
        nq, nv = self._plant.num_positions(), self._plant.num_velocities()
        x = _as_vector("x", x, nq + nv, "the plant state [q_full; v_full]")
        return x[self._q_indices].copy(), x[nq + self._r].copy()

    def SetReducedState(self, plant_context, q, v, *, com_position=None) -> None:
        """Sets `plant_context` (a context of this plant) to reduced (q, v) with
        zero linear momentum."""
        x = self.PlantStateFromReducedState(q, v, com_position=com_position)
        self._plant.SetPositionsAndVelocities(plant_context, x)

    def GetReducedState(self, plant_context) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) reduced from `plant_context` (a context of this plant)."""
        return self.ReducedStateFromPlantState(
            self._plant.GetPositionsAndVelocities(plant_context)
        )
