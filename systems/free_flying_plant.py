"""Loads a free-flying manipulator SDF or URDF file into a zero-gravity,
continuous-time MultibodyPlant with a floating base.

The file's root element decides its format (<sdf> or <robot> for URDF); its
suffix must agree (.sdf or .urdf), since Drake's parser picks the format by
suffix. The file describes the base and the arm only (one model); the base has
no joint to the world.
The loader gives the base one of three joints to the world:

- ``"planar"`` (the default for the planar benchmark): a ``PlanarJoint`` with
  q = [x, y, theta], v = [vx, vy, omega]. The model's motion lives in the x-y
  plane, so this joint has exactly the base's three degrees of freedom: the
  out-of-plane coordinates do not exist (they stay zero by construction, not by
  symmetry), the attitude angle does not wrap at +-pi, v equals qdot, and the
  plant has 5 rather than 8 states of each kind.
- ``"rpy"``: an ``RpyFloatingJoint`` (six degrees of freedom, roll-pitch-yaw
  attitude), for spatial models; with a planar model and planar initial
  conditions its out-of-plane motion stays zero.
- ``"quaternion"``: Drake's default free body, a ``QuaternionFloatingJoint``
  added at ``Finalize()`` (useful for checks; the reduced model does not support
  it because its four attitude coordinates have three velocities).

Gravity is always zero: the manipulator flies in orbit (an SDF world asking
for gravity is refused; URDF has no gravity element).

Every link's inertia is checked on the files' own values before Drake parses
them (`CheckPhysicalInertias`), in the model file and in every file its SDF
``<include>`` elements pull in (`models.model_files.ModelFiles`): Drake only
warns about a non-physical inertia and simulates a substitute. After parsing,
every body that a joint moves must have mass, itself or through the bodies
welded to it (a URDF link without ``<inertial>`` is massless): the reduced
dynamics' mass matrix can be singular otherwise.
"""

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import (
    Joint,
    ModelInstanceIndex,
    PlanarJoint,
    RigidBody,
    RpyFloatingJoint,
)
from pydrake.systems.framework import DiagramBuilder

from models.model_files import ModelFiles
from systems.arguments import IsFinitePositive

__all__ = [
    "BASE_JOINT_TYPES",
    "FreeFlyingPlant",
    "CheckPhysicalInertias",
    "AddFreeFlyingPlant",
    "MakeFreeFlyingPlant",
]

BASE_JOINT_TYPES = ("planar", "rpy", "quaternion")


@dataclasses.dataclass
class FreeFlyingPlant:
    """Handles to what `AddFreeFlyingPlant` / `MakeFreeFlyingPlant` created."""

    plant: MultibodyPlant
    scene_graph: SceneGraph | None
    model_instance: ModelInstanceIndex
    base_body: RigidBody
    base_joint: Joint


_INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")

# Values an omitted element or attribute stands for, as the formats define them
# and Drake 1.51.1 applies them: SDFormat gives a link without <inertial> (or
# without <mass> / <inertia> inside it) mass 1 kg and identity inertia; URDF
# (urdfdom) reads missing values as 0.
_DEFAULTS = {
    "sdf": {"mass": 1.0, "ixx": 1.0, "iyy": 1.0, "izz": 1.0},
    "robot": {},
}
_FORMAT_NAMES = {"sdf": "SDF", "robot": "URDF"}

# Relative tolerance of the triangle inequality: a planar disc (I/2, I/2, I)
# sits exactly on the boundary, and rounding of the principal moments must not
# refuse it.
_TRIANGLE_RTOL = 1e-12


def _Number(element, key, default, where):
    """The value of `key` in `element`: URDF puts it in an attribute
    (<mass value="..."/>, <inertia ixx="..."/>), SDF in a child's text
    (<mass>...</mass>, <inertia><ixx>...</ixx></inertia>)."""
    if element is None:
        return default
    if key == "mass":
        text = element.get("value", element.text)
    else:
        child = element.find(key)
        text = element.get(key, child.text if child is not None else None)
    if text is None or not text.strip():
        return default
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{where}: {key}={text.strip()!r} is not a number") from None


def _Links(element, model):
    """Yields (model name, link element) for every link, in nested models too."""
    for child in element:
        if child.tag == "link":
            yield model, child
        elif child.tag == "model":
            yield from _Links(child, child.get("name"))
        elif child.tag == "world":
            yield from _Links(child, model)


def _CheckInertias(root, path: Path) -> list[str]:
    """Checks every link of the XML `root` of the file `path`; returns their
    names."""
    kind = _FORMAT_NAMES[root.tag]
    defaults = _DEFAULTS[root.tag]
    names = []
    for model, link in _Links(root, root.get("name")):
        names.append(link.get("name"))
        inertial = link.find("inertial")
        if inertial is None and root.tag == "robot":
            # URDF's way to write a massless frame (Drake makes it massless and
            # checks the tree itself); there is no value of the file to refuse.
            continue
        # An SDF link without <inertial> gets the SDFormat defaults (mass 1 kg,
        # identity inertia), which are physical; such files stay accepted.
        where = f"{kind} file {str(path)!r}, link {link.get('name')!r}"
        if model is not None:
            where += f" of model {model!r}"
        mass_element = inertial.find("mass") if inertial is not None else None
        mass = _Number(mass_element, "mass", defaults.get("mass", 0.0), where)
        if not IsFinitePositive(mass):
            raise ValueError(
                f"{where} has mass {mass}; expected a finite mass > 0 kg (Drake "
                "would only warn and simulate a substitute mass)"
            )
        inertia = inertial.find("inertia") if inertial is not None else None
        values = {
            key: _Number(inertia, key, defaults.get(key, 0.0), where)
            for key in _INERTIA_KEYS
        }
        listed = ", ".join(f"{key}={value}" for key, value in values.items())
        if not all(np.isfinite(value) for value in values.values()):
            raise ValueError(
                f"{where} has rotational inertia {listed}; expected finite values"
            )
        ixx, iyy, izz, ixy, ixz, iyz = values.values()
        moments = np.linalg.eigvalsh(
            np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        )
        if moments[0] <= 0.0:
            raise ValueError(
                f"{where} has rotational inertia about its COM {listed}, with "
                f"principal moments {moments.tolist()}; expected a positive "
                "definite inertia (all principal moments > 0)"
            )
        # Sorted ascending, so the largest moment is the only one that can
        # exceed the sum of the other two.
        if moments[2] - (moments[0] + moments[1]) > _TRIANGLE_RTOL * moments.sum():
            raise ValueError(
                f"{where} has rotational inertia about its COM {listed}, with "
                f"principal moments {moments.tolist()} that violate the triangle "
                f"inequality ({moments[2]} > {moments[0]} + {moments[1]}); "
                "expected each principal moment <= the sum of the other two"
            )
    return names


def CheckPhysicalInertias(path) -> dict[str, Path]:
    """Raises ValueError, naming the file, the link and the value, unless every
    link of the SDF or URDF file at `path`, and of every SDF or URDF file its
    includes pull in, has a finite mass > 0 and a symmetric positive definite
    rotational inertia about its COM whose principal moments satisfy the
    triangle inequality. Omitted values count as the format's defaults (see
    `_DEFAULTS`); a URDF link without <inertial> is a massless frame, checked
    after parsing (`_CheckParsedBodies`). Returns {link name: file that defines
    it}."""
    path = Path(path)
    root = _ReadXml(path, "model file", _FORMAT_NAMES)
    sources = dict.fromkeys(_CheckInertias(root, path), path)
    for file in ModelFiles(path)[1:]:
        if file.suffix.lower() in _SUFFIXES.values():
            included = _ReadXml(file, "model file", _FORMAT_NAMES)
            for name in _CheckInertias(included, file):
                sources.setdefault(name, file)
    return sources


def _ReadXml(path: Path, kind: str, roots) -> ET.Element:
    """The root element of the XML file at `path` (a `kind`, e.g. "SDF file"),
    refused unless it exists, parses and has one of the tag names `roots`."""
    if not path.is_file():
        raise FileNotFoundError(f"{kind} {str(path)!r} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{kind} {str(path)!r} is not well-formed XML: {e}") from e
    if root.tag not in roots:
        expected = " or ".join(
            f"<{tag}>" + (" (URDF)" if tag == "robot" else "") for tag in roots
        )
        raise ValueError(
            f"{kind} {str(path)!r} has root element <{root.tag}>, expected {expected}"
        )
    return root


#: Drake's parser picks the format by suffix; the root element must agree.
_SUFFIXES = {"sdf": ".sdf", "robot": ".urdf"}


def _check_model_file(model_path) -> tuple[Path, str, dict[str, Path]]:
    """(path, "SDF" or "URDF", {link: file}) of the model file at `model_path`,
    refused unless its root element is <sdf> or <robot>, its suffix agrees, an
    SDF world asks for no gravity, and every inertia of it and of the files it
    includes is physical."""
    path = Path(model_path)
    root = _ReadXml(path, "model file", _FORMAT_NAMES)
    kind = _FORMAT_NAMES[root.tag]
    suffix = _SUFFIXES[root.tag]
    if path.suffix.lower() != suffix:
        raise ValueError(
            f"model file {str(path)!r} has root element <{root.tag}> ({kind}) but "
            f"suffix {path.suffix!r}; expected suffix {suffix!r} for a {kind} file "
            "(Drake's parser picks the format by suffix)"
        )
    for world in root.iter("world"):
        gravity = world.find("gravity")
        if gravity is not None and gravity.text is not None:
            g = np.array([float(x) for x in gravity.text.split()])
            if np.any(g != 0.0):
                raise ValueError(
                    f"SDF file {str(path)!r} asks for gravity {g.tolist()} in world "
                    f"{world.get('name')!r}; a free-flying manipulator model must "
                    "be gravity-free (gravity [0, 0, 0] or no <gravity> element)"
                )
    return path, kind, CheckPhysicalInertias(path)


def _WeldedGroups(plant: MultibodyPlant, bodies) -> dict[int, list]:
    """{body index: the bodies welded to it, itself included} of `bodies`."""
    groups = {int(body.index()): [body] for body in bodies}
    for joint_index in plant.GetJointIndices():
        joint = plant.get_joint(joint_index)
        if joint.type_name() != "weld":
            continue
        parent, child = (
            int(joint.parent_body().index()),
            int(joint.child_body().index()),
        )
        if parent in groups and child in groups and groups[parent] is not groups[child]:
            merged = groups[parent] + groups[child]
            for body in merged:
                groups[int(body.index())] = merged
    return groups


def _CheckParsedBodies(plant: MultibodyPlant, model_instance, sources, path):
    """Refuses a body without mass (a URDF link without <inertial>) unless a
    body welded to it has mass, and a body whose parsed inertia is not
    physical; names the body and the file that defines it."""
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(model_instance)]
    groups = _WeldedGroups(plant, bodies)
    for body in bodies:
        file = sources.get(body.name(), path)
        where = f"model file {str(file)!r}, link {body.name()!r}"
        inertia = body.default_spatial_inertia()
        if body.default_mass() != 0.0 and not inertia.IsPhysicallyValid():
            raise ValueError(f"{where} has a non-physical spatial inertia {inertia}")
        group = groups[int(body.index())]
        if body.default_mass() == 0.0 and all(b.default_mass() == 0.0 for b in group):
            welded = [b.name() for b in group if b is not body]
            raise ValueError(
                f"{where} has no mass (a link without <inertial>), and "
                + (
                    f"neither have the links welded to it {welded}"
                    if welded
                    else "no link is welded to it"
                )
                + "; the reduced dynamics needs every body that a joint moves to "
                "have mass and inertia, itself or through a link welded to it (its "
                "mass matrix can be singular otherwise): give it an <inertial> or weld "
                "it to a link that has one"
            )


def _find_free_body(
    plant: MultibodyPlant, model_instance, path, kind: str
) -> RigidBody:
    """Returns the unique body of `model_instance` that no joint moves."""
    children = set()
    for joint_index in plant.GetJointIndices():
        children.add(int(plant.get_joint(joint_index).child_body().index()))
    free = [
        plant.get_body(index)
        for index in plant.GetBodyIndices(model_instance)
        if int(index) not in children
    ]
    if not free:
        raise ValueError(
            f"{kind} file {str(path)!r} has no floating base: every body is moved by a "
            "joint (is the base welded or jointed to the world?); the base must "
            "have no joint to the world"
        )
    if len(free) > 1:
        names = [body.name() for body in free]
        raise ValueError(
            f"{kind} file {str(path)!r} has {len(free)} bodies with no joint "
            f"({names}); expected exactly one floating base with the arm attached to it"
        )
    return free[0]


def _one_path(sdf_path, model_path):
    """The model file path given as `sdf_path` (the older name, any format) or
    `model_path`: exactly one of them."""
    if (sdf_path is None) == (model_path is None):
        raise TypeError(
            "give the model file as exactly one of model_path= or sdf_path= (an "
            f"SDF or URDF file); got sdf_path={sdf_path!r}, model_path={model_path!r}"
        )
    return model_path if sdf_path is None else sdf_path


def _add_to_plant(plant: MultibodyPlant, scene_graph, model_path, base_joint_type):
    if base_joint_type not in BASE_JOINT_TYPES:
        raise ValueError(
            f"base_joint_type={base_joint_type!r} is not one of {BASE_JOINT_TYPES}"
        )
    path, kind, sources = _check_model_file(model_path)
    try:
        model_instances = Parser(plant).AddModels(str(path))
    except RuntimeError as e:  # Drake's parser reports errors this way.
        raise ValueError(f"could not parse {kind} file {str(path)!r}: {e}") from e
    if len(model_instances) != 1:
        raise ValueError(
            f"{kind} file {str(path)!r} defines {len(model_instances)} models; "
            "expected exactly one (the manipulator)"
        )
    (model_instance,) = model_instances
    _CheckParsedBodies(plant, model_instance, sources, path)
    base_body = _find_free_body(plant, model_instance, path, kind)
    if base_joint_type == "planar":
        base_joint = plant.AddJoint(
            PlanarJoint(
                f"{base_body.name()}_planar",
                plant.world_frame(),
                base_body.body_frame(),
            )
        )
    elif base_joint_type == "rpy":
        base_joint = plant.AddJoint(
            RpyFloatingJoint(
                f"{base_body.name()}_rpy", plant.world_frame(), base_body.body_frame()
            )
        )
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    if base_joint_type == "quaternion":
        (base_joint,) = [
            plant.get_joint(index)
            for index in plant.GetJointIndices()
            if plant.get_joint(index).child_body().index() == base_body.index()
        ]
    return FreeFlyingPlant(
        plant=plant,
        scene_graph=scene_graph,
        model_instance=model_instance,
        base_body=base_body,
        base_joint=base_joint,
    )


def AddFreeFlyingPlant(
    builder: DiagramBuilder,
    *,
    sdf_path: str | None = None,
    model_path: str | None = None,
    base_joint_type: str = "planar",
    with_scene_graph: bool = False,
    name: str | None = None,
) -> FreeFlyingPlant:
    """Adds a finalized, continuous-time (time_step=0), zero-gravity plant of the
    free flyer in the SDF or URDF file `model_path` (or `sdf_path`, the same
    argument under its older name) to `builder`, with a SceneGraph if
    `with_scene_graph` (needed for visualization). Returns the handles."""
    path = _one_path(sdf_path, model_path)
    if with_scene_graph:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    else:
        plant, scene_graph = builder.AddSystem(MultibodyPlant(time_step=0.0)), None
    if name is not None:
        plant.set_name(name)
    return _add_to_plant(plant, scene_graph, path, base_joint_type)


def MakeFreeFlyingPlant(
    sdf_path: str | None = None,
    *,
    model_path: str | None = None,
    base_joint_type: str = "planar",
) -> FreeFlyingPlant:
    """Returns a standalone (not in a diagram) finalized plant of the SDF or
    URDF file `sdf_path` (or `model_path`), as `AddFreeFlyingPlant` builds it;
    used for model computations."""
    path = _one_path(sdf_path, model_path)
    return _add_to_plant(MultibodyPlant(time_step=0.0), None, path, base_joint_type)
