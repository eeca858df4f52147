"""The reduced model of a plant for a reduction mode (free-flying or
free-floating) and a base joint type (planar or roll-pitch-yaw)."""

from pydrake.multibody.plant import MultibodyPlant

from systems.free_floating_dynamics import FreeFloatingReducedDynamics
from systems.free_flying_plant import MakeFreeFlyingPlant
from systems.reduced_dynamics import ReducedDynamics, RequireFreeFlyerPlant
from systems.reduced_model import MODES, ReducedModel
from systems.rpy_reduced_dynamics import RpyReducedDynamics

__all__ = [
    "BASE_JOINTS",
    "CheckModeAndBaseJoint",
    "MakeReducedModel",
    "LoadReducedModel",
]

#: The base joint types a reduced model supports, as `MakeFreeFlyingPlant`
#: names them.
BASE_JOINTS = ("planar", "rpy")


def CheckModeAndBaseJoint(mode: str, base_joint: str, *, owner: str = "") -> None:
    """Raises a ValueError unless `mode` is one of MODES, `base_joint` one of
    BASE_JOINTS, and the two go together (free-floating needs an rpy base)."""
    prefix = f"{owner}." if owner else ""
    if mode not in MODES:
        raise ValueError(f"{prefix}mode={mode!r} is not one of {MODES}")
    if base_joint not in BASE_JOINTS:
        raise ValueError(
            f"{prefix}base_joint={base_joint!r} is not one of {BASE_JOINTS}"
        )
    if mode == "free_floating" and base_joint != "rpy":
        raise ValueError(
            f"{prefix}mode='free_floating' needs {prefix}base_joint='rpy' (zero "
            "linear and angular momentum of a base free to rotate in space); got "
            f"base_joint={base_joint!r}"
        )


def MakeReducedModel(
    plant: MultibodyPlant, *, mode: str = "free_flying"
) -> ReducedModel:
    """The reduced model of `plant` in `mode`: free-flying with a planar base,
    `ReducedDynamics`; free-flying with an rpy base, `RpyReducedDynamics`
    (q' = v in roll-pitch-yaw angles); free-floating, `FreeFloatingReducedDynamics`."""
    base = RequireFreeFlyerPlant(plant, "MakeReducedModel")
    base_joint = {"planar": "planar", "rpy_floating": "rpy"}.get(base.type_name())
    CheckModeAndBaseJoint(mode, base_joint or base.type_name())
    if mode == "free_floating":
        return FreeFloatingReducedDynamics(plant)
    if base_joint == "rpy":
        return RpyReducedDynamics(plant)
    return ReducedDynamics(plant)


def LoadReducedModel(
    path: str, *, mode: str = "free_flying", base_joint: str = "planar"
) -> ReducedModel:
    """Loads the model file `path` (SDF or URDF) with a `base_joint` base and
    reduces it in `mode`."""
    CheckModeAndBaseJoint(mode, base_joint)
    return MakeReducedModel(
        MakeFreeFlyingPlant(path, base_joint_type=base_joint).plant, mode=mode
    )
