"""Two arms on one base and a target welded to one arm's tip, written as SDF and
as URDF: the loader and the three reduced models take any such tree, not only
the benchmark's single serial arm."""

import numpy as np
import pytest
from reduced_model_checks import CompareWithFullPlant

from systems.free_floating_dynamics import FreeFloatingReducedDynamics
from systems.free_flying_plant import MakeFreeFlyingPlant
from systems.reduced_dynamics import ReducedDynamics
from systems.rpy_reduced_dynamics import RpyReducedDynamics


def _rod(name, parent, offset, axis, mass, length, direction):
    """A link: a solid rod of radius 0.04 m along `direction` (+-1 along x)
    from its joint, `offset` from the parent link's frame (no rotation)."""
    r2 = 0.04**2
    return dict(
        name=name,
        parent=parent,
        offset=offset,
        rpy=(0.0, 0.0, 0.0),
        axis=axis,
        mass=mass,
        com=(direction * length / 2, 0.0, 0.0),
        # About its own (x) axis, and the same about y and z.
        inertia=(mass * r2 / 2,) + 2 * (mass * (3 * r2 + length**2) / 12,),
    )


# Base 200 kg box 1.2 x 1.0 x 0.8 m. Arm "a" (3 joints about z, y, x) leaves
# the +x face, arm "b" (2 joints about y, z) the -x face; the target is welded,
# rotated, to the tip of arm "a". Joint axes in the child link frame.
BASE_MASS = 200.0
BASE_INERTIA = tuple(
    BASE_MASS * (a**2 + b**2) / 12 for a, b in [(1.0, 0.8), (1.2, 0.8), (1.2, 1.0)]
)
LINKS = [
    _rod("a1", "base", (0.6, 0.0, 0.2), (0, 0, 1), 5.0, 0.4, +1),
    _rod("a2", "a1", (0.4, 0.0, 0.0), (0, 1, 0), 4.0, 0.4, +1),
    _rod("a3", "a2", (0.4, 0.0, 0.0), (1, 0, 0), 3.0, 0.3, +1),
    _rod("b1", "base", (-0.6, 0.0, -0.1), (0, 1, 0), 6.0, 0.5, -1),
    _rod("b2", "b1", (-0.5, 0.0, 0.0), (0, 0, 1), 4.0, 0.4, -1),
]
TARGET = dict(
    name="target",
    parent="a3",
    offset=(0.3, 0.0, 0.0),
    rpy=(0.3, -0.2, 0.5),
    axis=None,
    mass=20.0,
    com=(0.15, 0.05, -0.02),
    inertia=(0.5, 0.4, 0.3),
)
ARM_JOINTS = [f"{link['name']}_joint" for link in LINKS]


def _numbers(values):
    return " ".join(repr(float(x)) for x in values)


def _sdf_link(link, pose):
    ixx, iyy, izz = link["inertia"]
    return f"""
    <link name="{link["name"]}">
      {pose}
      <inertial>
        <pose>{_numbers(link["com"])} 0 0 0</pose>
        <mass>{link["mass"]!r}</mass>
        <inertia><ixx>{ixx!r}</ixx><iyy>{iyy!r}</iyy><izz>{izz!r}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
    </link>"""


def TwoArmSdf():
    base = dict(name="base", com=(0, 0, 0), mass=BASE_MASS, inertia=BASE_INERTIA)
    parts = [_sdf_link(base, "")]
    for link in [*LINKS, TARGET]:
        pose = (
            f'<pose relative_to="{link["parent"]}">'
            f"{_numbers(link['offset'])} {_numbers(link['rpy'])}</pose>"
        )
        parts.append(_sdf_link(link, pose))
        if link["axis"] is None:
            kind, axis = "fixed", ""
        else:
            kind, axis = "revolute", f"<axis><xyz>{_numbers(link['axis'])}</xyz></axis>"
        parts.append(f"""
    <joint name="{link["name"]}_joint" type="{kind}">
      <parent>{link["parent"]}</parent><child>{link["name"]}</child>{axis}
    </joint>""")
    return (
        '<?xml version="1.0"?>\n<sdf version="1.7">\n  <model name="two_arm">'
        + "".join(parts)
        + "\n  </model>\n</sdf>\n"
    )


def _urdf_link(link):
    ixx, iyy, izz = link["inertia"]
    return f"""
  <link name="{link["name"]}">
    <inertial>
      <origin xyz="{_numbers(link["com"])}" rpy="0 0 0"/>
      <mass value="{link["mass"]!r}"/>
      <inertia ixx="{ixx!r}" iyy="{iyy!r}" izz="{izz!r}" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>"""


def TwoArmUrdf():
    base = dict(name="base", com=(0, 0, 0), mass=BASE_MASS, inertia=BASE_INERTIA)
    parts = [_urdf_link(base)]
    for link in [*LINKS, TARGET]:
        parts.append(_urdf_link(link))
        if link["axis"] is None:
            kind, axis = "fixed", ""
        else:
            kind, axis = "continuous", f'\n    <axis xyz="{_numbers(link["axis"])}"/>'
        parts.append(f"""
  <joint name="{link["name"]}_joint" type="{kind}">
    <parent link="{link["parent"]}"/>
    <child link="{link["name"]}"/>
    <origin xyz="{_numbers(link["offset"])}" rpy="{_numbers(link["rpy"])}"/>{axis}
  </joint>""")
    return (
        '<?xml version="1.0"?>\n<robot name="two_arm">'
        + "".join(parts)
        + ("\n</robot>\n")
    )


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    directory = tmp_path_factory.mktemp("two_arm")
    paths = {"sdf": directory / "two_arm.sdf", "urdf": directory / "two_arm.urdf"}
    paths["sdf"].write_text(TwoArmSdf())
    paths["urdf"].write_text(TwoArmUrdf())
    return {kind: str(path) for kind, path in paths.items()}


def _random_q(rng, n):
    q = rng.uniform(-np.pi, np.pi, n)
    if n == 8:
        q[1] = rng.uniform(-1.3, 1.3)  # pitch away from +-pi/2
    return q


@pytest.mark.parametrize("kind", ["sdf", "urdf"])
def test_two_arm_tree_loads_and_all_reductions_accept_it(model_files, kind):
    handles = MakeFreeFlyingPlant(model_files[kind], base_joint_type="rpy")
    plant = handles.plant
    assert handles.base_body.name() == "base"
    # World, base, five arm links and the welded target; six base velocities
    # and one per arm joint (the weld has none).
    assert plant.num_bodies() == 8
    assert plant.num_velocities() == 6 + 5
    reduced = ReducedDynamics(plant)
    rpy = RpyReducedDynamics(plant)
    floating = FreeFloatingReducedDynamics(plant)
    assert reduced.num_reduced() == rpy.num_reduced() == 3 + 5
    assert floating.num_reduced() == 5
    joints = [plant.get_joint(index) for index in plant.GetJointIndices()]
    revolute = sorted(j.name() for j in joints if j.type_name() == "revolute")
    assert revolute == sorted(ARM_JOINTS)
    assert plant.GetJointByName("target_joint").type_name() == "weld"
    rng = np.random.default_rng(20)
    for _ in range(20):
        q = _random_q(rng, 8)
        for model, q_ in [(reduced, q), (rpy, q), (floating, q[3:])]:
            M = model.CalcMassMatrix(q_)
            np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-13 * np.abs(M).max())
            assert np.linalg.eigvalsh(M).min() > 0.0


def test_two_arm_urdf_and_sdf_give_the_same_reduced_models(model_files):
    rng = np.random.default_rng(21)
    worst = 0.0
    for make, size in [
        (RpyReducedDynamics.FromSdf, 8),
        (FreeFloatingReducedDynamics.FromSdf, 5),
    ]:
        sdf, urdf = make(model_files["sdf"]), make(model_files["urdf"])
        for _ in range(10):
            q = _random_q(rng, size)
            v = rng.uniform(-1.0, 1.0, size)
            M_sdf, bias_sdf = sdf.CalcMassMatrixAndBiasTerm(q, v)
            M_urdf, bias_urdf = urdf.CalcMassMatrixAndBiasTerm(q, v)
            worst = max(
                worst,
                np.abs(M_urdf - M_sdf).max() / np.abs(M_sdf).max(),
                np.abs(bias_urdf - bias_sdf).max() / np.abs(bias_sdf).max(),
            )
    print(f"max relative difference URDF - SDF of M*, C* v = {worst:.3g}")
    assert worst < 1e-12


@pytest.mark.parametrize("kind", ["sdf", "urdf"])
@pytest.mark.parametrize("mode", ["rpy", "free_floating"])
def test_two_arm_reduced_models_match_full_plant_simulation(model_files, kind, mode):
    """3 s of the reduced model (DOP853) against the full plant (Drake's RK5 at
    accuracy 1e-14) under the same torques: q, v agree to 1e-8, momentum stays
    zero (linear; and angular in the free-floating mode)."""
    q_joints = np.array([0.3, -0.4, 0.5, 0.2, -0.6])
    v_joints = np.array([0.2, -0.1, 0.3, -0.2, 0.1])
    if mode == "rpy":
        q0 = np.concatenate([[0.1, -0.2, 0.3], q_joints])
        v0 = np.concatenate([[0.02, -0.03, 0.01], v_joints])
        pose0 = None
    else:
        q0, v0 = q_joints, v_joints
        pose0 = np.array([0.1, -0.2, 0.3, 0.2, -0.1, 0.05])
    result = CompareWithFullPlant(
        model_files[kind],
        mode,
        q0,
        v0,
        base_pose0=pose0,
        duration=3.0,
    )
    print(result.Summary(f"two-arm {kind}, {mode}"))
    assert result.motion > 0.5
    assert result.q_error < 1e-8
    assert result.v_error < 1e-8
    assert result.pose_error < 1e-8
    assert result.linear_momentum < 1e-10
    if mode == "free_floating":
        assert result.angular_momentum < 1e-10
