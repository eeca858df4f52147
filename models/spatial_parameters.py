"""Physical parameters of the spatial benchmark: a free-flying satellite base
with a 7-joint arm holding a captured target.

The values are representative of a large servicing spacecraft (a base of the
order of 1,000-2,000 kg, an arm of 2-3 m reach, a captured object of a few
hundred kilograms at most); they describe no particular spacecraft. Every value
below states its source or rationale.

Geometry (every frame in the SDF and URDF follows it):

- the base frame is at the base COM, its axes along the principal axes of the
  base; the arm's first joint sits at ``mount_offset`` in the base frame, with
  the link_1 frame parallel to the base frame;
- link i (i = 1..7) has its frame at its own joint, rotates about the unit
  axis ``joint_axes[i-1]`` of that frame, and extends along its +z axis: its
  COM is at (0, 0, ``link_com_offsets[i-1]``) and the next joint (or, for
  link 7, the end-effector flange) at (0, 0, ``link_lengths[i-1]``);
- the target frame is at the flange, rotated by the roll-pitch-yaw angles
  ``target_rpy`` (fixed-axis x-y-z, as in both SDF and URDF) relative to the
  link_7 frame; the target is welded there, its COM at ``target_offset`` in
  the target frame, its principal axes along the target frame.
"""

import dataclasses
import math

__all__ = [
    "N_ARM_JOINTS",
    "LINK_RADIUS",
    "SlenderCylinderInertia",
    "BoxInertia",
    "SpatialFreeFlyerParameters",
    "NOMINAL_PARAMETERS",
    "UNCERTAINTIES",
    "ACTUAL_PARAMETERS",
]

N_ARM_JOINTS = 7

#: Radius (m) of the slender cylinders whose inertias the links are given.
LINK_RADIUS = 0.06

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}

# Relative tolerance of the triangle inequality of the principal moments.
_TRIANGLE_RTOL = 1e-12


def SlenderCylinderInertia(mass: float, length: float, radius: float) -> tuple:
    """Principal moments (Ixx, Iyy, Izz) about the COM of a solid cylinder of
    `mass`, `length` and `radius` whose axis is z: m (3 r^2 + L^2) / 12 twice,
    then m r^2 / 2."""
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return (transverse, transverse, mass * radius**2 / 2.0)


def BoxInertia(mass: float, sx: float, sy: float, sz: float) -> tuple:
    """Principal moments (Ixx, Iyy, Izz) about the COM of a solid box of
    `mass` and side lengths `sx`, `sy`, `sz` (m)."""
    return (
        mass * (sy**2 + sz**2) / 12.0,
        mass * (sx**2 + sz**2) / 12.0,
        mass * (sx**2 + sy**2) / 12.0,
    )


def _check_finite(name, values, *, positive):
    for value in values:
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{name}={values!r} must hold finite numbers")
        if positive and value <= 0:
            raise ValueError(f"{name}={values!r} must hold numbers > 0")


def _check_principal(name, moments):
    _check_finite(name, moments, positive=True)
    if len(moments) != 3:
        raise ValueError(f"{name}={moments!r} must hold 3 principal moments")
    for i in range(3):
        others = moments[(i + 1) % 3] + moments[(i + 2) % 3]
        if moments[i] > others * (1.0 + _TRIANGLE_RTOL):
            raise ValueError(
                f"{name}={moments!r} violates the triangle inequality "
                f"({moments[i]!r} > {others!r})"
            )


@dataclasses.dataclass(frozen=True)
class SpatialFreeFlyerParameters:
    """Masses (kg), principal inertias about each COM (kg m^2), lengths and
    offsets (m), angles (rad); per-link values are 7-tuples, link 1 first."""

    base_mass: float
    base_inertia: tuple  # (Ixx, Iyy, Izz) in the base frame
    mount_offset: tuple  # (x, y, z) of joint 1 in the base frame
    link_masses: tuple
    link_lengths: tuple
    link_com_offsets: tuple  # along each link's +z axis
    link_inertias: tuple  # 7 x (Ixx, Iyy, Izz) in each link frame
    joint_axes: tuple  # 7 of "x", "y", "z"
    target_mass: float
    target_inertia: tuple  # (Ixx, Iyy, Izz) in the target frame
    target_offset: tuple  # (x, y, z) of the target COM in the target frame
    target_rpy: tuple  # target frame relative to the link_7 flange

    def __post_init__(self):
        _check_finite("base_mass", (self.base_mass,), positive=True)
        _check_principal("base_inertia", self.base_inertia)
        _check_finite("target_mass", (self.target_mass,), positive=True)
        _check_principal("target_inertia", self.target_inertia)
        for name in ("mount_offset", "target_offset", "target_rpy"):
            values = getattr(self, name)
            if len(values) != 3:
                raise ValueError(f"{name}={values!r} must hold 3 numbers")
            _check_finite(name, values, positive=False)
        for name in (
            "link_masses",
            "link_lengths",
            "link_com_offsets",
            "link_inertias",
            "joint_axes",
        ):
            if len(getattr(self, name)) != N_ARM_JOINTS:
                raise ValueError(
                    f"{name} must hold {N_ARM_JOINTS} entries, one per link"
                )
        _check_finite("link_masses", self.link_masses, positive=True)
        _check_finite("link_lengths", self.link_lengths, positive=True)
        _check_finite("link_com_offsets", self.link_com_offsets, positive=True)
        for i, (com, length) in enumerate(
            zip(self.link_com_offsets, self.link_lengths, strict=True)
        ):
            if com >= length:
                raise ValueError(
                    f"link {i + 1}: COM offset {com!r} must lie inside the "
                    f"link (< length {length!r})"
                )
        for i, moments in enumerate(self.link_inertias):
            _check_principal(f"link_inertias[{i}]", moments)
        for axis in self.joint_axes:
            if axis not in _AXES:
                raise ValueError(f"joint axis {axis!r} must be one of {list(_AXES)}")

    @property
    def total_mass(self) -> float:
        return self.base_mass + sum(self.link_masses) + self.target_mass

    def joint_axis_vector(self, i: int) -> tuple:
        """The unit axis of joint i + 1 (i = 0..6) in its link's frame."""
        return _AXES[self.joint_axes[i]]


# --- NOMINAL: the controller's model -----------------------------------------

# Base: 1,500 kg, mid-range of a large servicing satellite (1,000-2,000 kg);
# a uniform box of 2.0 m x 2.0 m x 2.4 m (x, y, z) gives its principal inertias.
_BASE_MASS = 1500.0
_BASE_SIZE = (2.0, 2.0, 2.4)

# Arm: 7 joints alternating roll (z, along the link) and pitch (y), as in
# 7-DoF space arms (shoulder roll-pitch, upper-arm roll, elbow pitch, forearm
# roll, wrist pitch-roll); short roll housings and two long booms, 2.8 m in all (2-3 m
# reach). Masses are those of light-alloy/CFRP tubes with joint drives, 85 kg
# in all (about 6% of the base, a typical arm-to-base ratio); each COM is at
# the link's middle (uniform link).
_JOINT_AXES = ("z", "y", "z", "y", "z", "y", "z")
_LINK_LENGTHS = (0.25, 0.70, 0.25, 0.70, 0.25, 0.50, 0.15)
_LINK_MASSES = (10.0, 20.0, 10.0, 20.0, 8.0, 12.0, 5.0)

# The arm's root sits on the base's +z face, off-centre in x, as a
# body-mounted arm would be: (0.5, 0, 1.2) m from the base COM.
_MOUNT_OFFSET = (0.5, 0.0, 1.2)

# Target: a 150 kg captured object (a small satellite, 10% of the base, as
# the planar benchmark's target is 1/6 of its base), a uniform box
# 0.6 m x 0.8 m x 1.0 m; its COM sits 0.55 m from the flange, off the arm's
# axis (a grasp fixture at the object's side), and its axes are tilted relative
# to the flange (an oblique grasp) so that no principal axis of the target
# coincides with a joint axis.
_TARGET_MASS = 150.0
_TARGET_SIZE = (0.6, 0.8, 1.0)
_TARGET_OFFSET = (0.15, 0.0, 0.5)
_TARGET_RPY = (0.0, math.pi / 6, math.pi / 4)

NOMINAL_PARAMETERS = SpatialFreeFlyerParameters(
    base_mass=_BASE_MASS,
    base_inertia=BoxInertia(_BASE_MASS, *_BASE_SIZE),
    mount_offset=_MOUNT_OFFSET,
    link_masses=_LINK_MASSES,
    link_lengths=_LINK_LENGTHS,
    link_com_offsets=tuple(length / 2 for length in _LINK_LENGTHS),
    link_inertias=tuple(
        SlenderCylinderInertia(m, length, LINK_RADIUS)
        for m, length in zip(_LINK_MASSES, _LINK_LENGTHS, strict=True)
    ),
    joint_axes=_JOINT_AXES,
    target_mass=_TARGET_MASS,
    target_inertia=BoxInertia(_TARGET_MASS, *_TARGET_SIZE),
    target_offset=_TARGET_OFFSET,
    target_rpy=_TARGET_RPY,
)

# --- ACTUAL: the simulated plant ---------------------------------------------

#: Relative errors of the nominal model, mirroring the planar benchmark
#: (models/parameters.py: base mass +6.7%, base inertia +10%, link masses
#: +12-20%, link inertias +28%, target mass +60%, target inertia +35%, target
#: COM distance +24%). Geometry (lengths, mount, axes, attitude of the grasp)
#: is known exactly; the link COM offsets are taken as known (uniform links).
UNCERTAINTIES = {
    "base_mass": 0.05,
    "base_inertia": 0.10,
    "link_masses": 0.10,
    "link_inertias": 0.10,
    "target_mass": 0.60,
    "target_inertia": 0.35,
    "target_offset": 0.24,
}


def _scaled(value, relative):
    factor = 1.0 + relative
    if isinstance(value, tuple):
        return tuple(_scaled(v, relative) for v in value)
    return value * factor


ACTUAL_PARAMETERS = dataclasses.replace(
    NOMINAL_PARAMETERS,
    **{
        name: _scaled(getattr(NOMINAL_PARAMETERS, name), relative)
        for name, relative in UNCERTAINTIES.items()
    },
)
