"""The free-flying plant: conservation laws, planarity, SDF and URDF input,
and bad input."""

import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from models import (
    PLANAR_ACTUAL_SDF,
    PLANAR_NOMINAL_SDF,
    SPATIAL_NOMINAL_SDF,
    SPATIAL_NOMINAL_URDF,
)
from systems.free_floating_dynamics import FreeFloatingReducedDynamics
from systems.free_flying_plant import (
    AddFreeFlyingPlant,
    CheckPhysicalInertias,
    MakeFreeFlyingPlant,
)
from systems.reduced_dynamics import ReducedDynamics
from systems.rpy_reduced_dynamics import RpyReducedDynamics

Q0 = np.array([0.2, -0.3, 0.4])
V0 = np.array([0.4, 0.2, -0.3])


def _index(names, suffix):
    (index,) = [i for i, name in enumerate(names) if name.endswith(suffix)]
    return index


def _simulate(base_joint_type, tau, duration, accuracy=1e-10):
    """Simulates the actual plant alone from (Q0, V0) with constant torques tau
    on [base yaw, joint 1, joint 2]; returns (plant, final and initial context)."""
    builder = DiagramBuilder()
    plant = AddFreeFlyingPlant(
        builder, sdf_path=PLANAR_ACTUAL_SDF, base_joint_type=base_joint_type
    ).plant
    names = plant.GetVelocityNames()
    in_plane_v = [i for i, name in enumerate(names) if name.endswith(("_wz", "_w"))]
    force = np.zeros(plant.num_velocities())
    force[in_plane_v] = tau
    source = builder.AddSystem(ConstantVectorSource(force))
    builder.Connect(
        source.get_output_port(), plant.get_applied_generalized_force_input_port()
    )
    simulator = Simulator(builder.Build())
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    # The planar zero-momentum state, written into this base's coordinates.
    x_planar = ReducedDynamics.FromSdf(PLANAR_ACTUAL_SDF).PlantStateFromReducedState(
        Q0, V0
    )
    q_names = plant.GetPositionNames()
    q_full, v_full = plant.GetPositions(context), np.zeros(plant.num_velocities())
    if base_joint_type == "quaternion":
        q_full[_index(q_names, "_qw")] = np.cos(Q0[0] / 2)
        q_full[_index(q_names, "_qz")] = np.sin(Q0[0] / 2)
    else:
        q_full[_index(q_names, "_qz")] = Q0[0]
    for suffix, value in [("_x", x_planar[0]), ("_y", x_planar[1]),
                          ("joint_1_q", Q0[1]), ("joint_2_q", Q0[2])]:  # fmt: skip
        q_full[_index(q_names, suffix)] = value
    v_full[in_plane_v] = V0
    v_full[_index(names, "_vx")], v_full[_index(names, "_vy")] = x_planar[5:7]
    plant.SetPositions(context, q_full)
    plant.SetVelocities(context, v_full)
    start = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(start, plant.GetPositionsAndVelocities(context))
    simulator.AdvanceTo(duration)
    return plant, context, start


def _momentum(plant, context):
    return plant.CalcTotalMass(context) * (
        plant.CalcCenterOfMassTranslationalVelocityInWorld(context)
    )


# Integration error is the only source of drift; relative to this scale.
MOMENTUM_SCALE = 100.0 * np.abs(V0).max()


def _energy(plant, context):
    return plant.CalcKineticEnergy(context)


def test_torque_free_motion_conserves_momentum_and_energy():
    plant, context, start = _simulate("planar", np.zeros(3), 10.0)
    np.testing.assert_allclose(_momentum(plant, start), 0.0, atol=1e-14)
    assert np.abs(_momentum(plant, context)).max() < 1e-10 * MOMENTUM_SCALE
    e0, e1 = _energy(plant, start), _energy(plant, context)
    assert abs(e1 - e0) <= 1e-9 * e0
    # Angular momentum about the fixed system COM is conserved too.
    com = plant.CalcCenterOfMassPositionInWorld(start)

    def angular_momentum(ctx):
        return plant.CalcSpatialMomentumInWorldAboutPoint(ctx, com).rotational()

    np.testing.assert_allclose(
        angular_momentum(context), angular_momentum(start), atol=1e-9
    )
    # It moved: the check is not on a resting system.
    q_start, q_end = plant.GetPositions(start), plant.GetPositions(context)
    assert np.abs(q_end[2:] - q_start[2:]).max() > 0.5


def test_torqued_motion_keeps_zero_momentum_and_energy_equals_work():
    """Constant torques on the base attitude and the joints are internal to the
    translation: P stays 0; with v = qdot the work is tau . (q(T) - q(0))."""
    tau = np.array([0.5, -0.2, 0.1])
    plant, context, start = _simulate("planar", tau, 5.0)
    assert np.abs(_momentum(plant, context)).max() < 1e-10 * MOMENTUM_SCALE
    work = tau @ (plant.GetPositions(context)[2:] - plant.GetPositions(start)[2:])
    e0, e1 = _energy(plant, start), _energy(plant, context)
    assert abs(work) > 0.5
    assert abs(e1 - e0 - work) <= 1e-9 * e0
    np.testing.assert_allclose(
        plant.CalcCenterOfMassPositionInWorld(context),
        plant.CalcCenterOfMassPositionInWorld(start),
        atol=1e-10,
    )


@pytest.mark.parametrize("base_joint_type", ["rpy", "quaternion"])
def test_spatial_bases_keep_out_of_plane_motion_zero_and_agree(base_joint_type):
    tau = np.array([0.5, -0.2, 0.1])
    plant, context, _ = _simulate(base_joint_type, tau, 5.0)
    q, v = plant.GetPositions(context), plant.GetVelocities(context)
    q_names, v_names = plant.GetPositionNames(), plant.GetVelocityNames()
    out_of_plane = ("_qx", "_qy", "_z", "_wx", "_wy", "_vz")
    for name, value in [*zip(q_names, q, strict=True), *zip(v_names, v, strict=True)]:
        if name.endswith(out_of_plane):
            assert value == 0.0, name
    planar_plant, planar_context, _ = _simulate("planar", tau, 5.0)
    q_planar = planar_plant.GetPositions(planar_context)
    yaw = q[_index(q_names, "_qz")]
    if base_joint_type == "quaternion":
        yaw = 2 * np.arctan2(yaw, q[_index(q_names, "_qw")])
    np.testing.assert_allclose([yaw, *q[-2:]], q_planar[2:], atol=1e-8)


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


MINIMAL = """<?xml version="1.0"?>
<sdf version="1.7">{world_open}
  <model name="m">
    <link name="base"><inertial><mass>1</mass></inertial></link>
    <link name="arm"><inertial><mass>1</mass></inertial></link>
    <joint name="j" type="revolute"><parent>base</parent><child>arm</child>
      <axis><xyz>0 0 1</xyz></axis></joint>{extra}
  </model>{world_close}
</sdf>
"""


def test_bad_sdf_input_is_rejected(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        MakeFreeFlyingPlant(str(tmp_path / "missing.sdf"))
    with pytest.raises(ValueError, match="not well-formed XML"):
        MakeFreeFlyingPlant(_write(tmp_path, "broken.sdf", "<sdf><model>"))
    with pytest.raises(ValueError, match="root element <urdf>"):
        MakeFreeFlyingPlant(_write(tmp_path, "root.sdf", "<urdf/>"))
    bad_joint = MINIMAL.format(
        world_open="", world_close="", extra='<joint name="k" type="no_such_type"/>'
    )
    with pytest.raises(ValueError, match="could not parse SDF file"):
        MakeFreeFlyingPlant(_write(tmp_path, "bad_joint.sdf", bad_joint))
    welded = MINIMAL.format(
        world_open="",
        world_close="",
        extra='<joint name="w" type="fixed"><parent>world</parent>'
        "<child>base</child></joint>",
    )
    with pytest.raises(ValueError, match="has no floating base"):
        MakeFreeFlyingPlant(_write(tmp_path, "welded.sdf", welded))
    two_free = MINIMAL.format(
        world_open="", world_close="", extra='<link name="loose"/>'
    )
    with pytest.raises(ValueError, match=r"3 bodies with no joint|2 bodies with no"):
        MakeFreeFlyingPlant(_write(tmp_path, "two_free.sdf", two_free))
    gravity = MINIMAL.format(
        world_open='<world name="w"><gravity>0 0 -9.81</gravity>',
        world_close="</world>",
        extra="",
    )
    with pytest.raises(ValueError, match=r"asks for gravity \[0.0, 0.0, -9.81\]"):
        MakeFreeFlyingPlant(_write(tmp_path, "gravity.sdf", gravity))
    with pytest.raises(ValueError, match="base_joint_type='ball' is not one of"):
        MakeFreeFlyingPlant(PLANAR_NOMINAL_SDF, base_joint_type="ball")


def test_loader_builds_in_a_callers_diagram_with_scene_graph():
    builder = DiagramBuilder()
    handles = AddFreeFlyingPlant(
        builder,
        sdf_path=PLANAR_NOMINAL_SDF,
        with_scene_graph=True,
        name="nominal_plant",
    )
    assert handles.scene_graph is not None
    assert handles.plant.get_name() == "nominal_plant"
    assert handles.plant.time_step() == 0.0
    np.testing.assert_array_equal(handles.plant.gravity_field().gravity_vector(), 0.0)
    assert handles.base_joint.type_name() == "planar"
    assert handles.base_body.name() == "base"
    diagram = builder.Build()
    assert diagram.num_continuous_states() == 10


def _nominal_with(tmp_path, name, old, new):
    """The committed nominal SDF with the one occurrence of `old` replaced."""
    text = Path(PLANAR_NOMINAL_SDF).read_text()
    assert text.count(old) == 1, old
    return _write(tmp_path, name, text.replace(old, new))


LINK_2_INERTIA = (
    "<ixx>0.9375</ixx><iyy>0.9375</iyy><izz>0.9375</izz>\n          <ixy>0</ixy>"
)


@pytest.mark.parametrize(
    "old, new, link, message",
    [
        ("<mass>6.0</mass>", "<mass>-6.0</mass>", "link_1",
         r"has mass -6.0; expected a finite mass > 0 kg"),
        ("<mass>10.0</mass>", "<mass>0</mass>", "target",
         r"has mass 0.0; expected a finite mass > 0 kg"),
        ("<mass>60.0</mass>", "<mass>nan</mass>", "base",
         r"has mass nan; expected a finite mass > 0 kg"),
        ("<mass>5.0</mass>", "<mass>heavy</mass>", "link_2",
         r"mass='heavy' is not a number"),
        # |ixy| > ixx = iyy: principal moments 0.9375 -+ 1, one negative.
        (LINK_2_INERTIA, LINK_2_INERTIA.replace("<ixy>0</ixy>", "<ixy>1.0</ixy>"),
         "link_2", r"ixy=1.0.*principal moments \[-0.0625.*expected a positive "
         r"definite inertia"),
        ("<izz>22.5</izz>", "<izz>50.0</izz>", "base",
         r"izz=50.0.*violate the triangle inequality \(50.0 > 22.5 \+ 22.5\); "
         r"expected each principal moment <= the sum of the other two"),
    ],
    ids=["negative_mass", "zero_mass", "nan_mass", "non_numeric_mass",
         "not_positive_definite", "triangle_inequality"],
)  # fmt: skip
def test_non_physical_inertia_is_refused_naming_link_and_file(
    tmp_path, old, new, link, message
):
    """Drake 1.51.1 only warns about these and simulates a substitute (a
    negative mass becomes about 1 kg): the loader must refuse them instead."""
    path = _nominal_with(tmp_path, "bad_inertia.sdf", old, new)
    expected = (
        f"SDF file {re.escape(repr(path))}, link '{link}' of model "
        f"'planar_free_flyer'.*{message}"
    )
    with pytest.raises(ValueError, match=expected):
        MakeFreeFlyingPlant(path)
    with pytest.raises(ValueError, match=expected):
        AddFreeFlyingPlant(DiagramBuilder(), sdf_path=path)
    with pytest.raises(ValueError, match=expected):
        CheckPhysicalInertias(path)


def test_physical_inertias_on_the_boundary_and_defaults_are_accepted(tmp_path):
    for sdf in (PLANAR_NOMINAL_SDF, PLANAR_ACTUAL_SDF):
        CheckPhysicalInertias(sdf)
        assert MakeFreeFlyingPlant(sdf).plant.num_bodies() == 5
    # A planar disc (I/2, I/2, I) meets the triangle inequality with equality;
    # rotated about x by 29 deg, rounding puts its largest principal moment
    # 1e-16 above the sum of the other two, which must not refuse it.
    c, s = np.cos(np.deg2rad(29.0)), np.sin(np.deg2rad(29.0))
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    inertia = R @ np.diag([0.5, 0.5, 1.0]) @ R.T
    iyy, izz, iyz = (float(inertia[i, j]) for i, j in [(1, 1), (2, 2), (1, 2)])
    disc = (
        f"<ixx>0.5</ixx><iyy>{iyy!r}</iyy><izz>{izz!r}</izz>\n"
        f"          <ixy>0</ixy><ixz>0</ixz><iyz>{iyz!r}</iyz>"
    )
    path = _nominal_with(
        tmp_path,
        "disc.sdf",
        LINK_2_INERTIA + "<ixz>0</ixz><iyz>0</iyz>",
        disc,
    )
    MakeFreeFlyingPlant(path)
    # SDF links without <inertial>, or with <mass> only, get SDFormat's mass
    # 1 kg and identity inertia (as Drake does): physical, so accepted.
    no_inertial = MINIMAL.format(
        world_open="", world_close="", extra='<link name="loose"/>'
    )
    CheckPhysicalInertias(_write(tmp_path, "no_inertial.sdf", no_inertial))


URDF = """<?xml version="1.0"?>
<robot name="r">
  <link name="frame"/>
  <link name="arm">
    <inertial>
      <origin xyz="0.5 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="0.1" iyy="{iyy}" izz="0.1" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
</robot>
"""


def test_urdf_inertias_are_read_from_attributes(tmp_path):
    # A URDF link without <inertial> is a massless frame: not refused.
    CheckPhysicalInertias(_write(tmp_path, "good.urdf", URDF.format(mass=2, iyy=0.1)))
    path = _write(tmp_path, "negative.urdf", URDF.format(mass=-2, iyy=0.1))
    with pytest.raises(
        ValueError,
        match=f"URDF file {re.escape(repr(path))}, link 'arm' of model 'r' has "
        r"mass -2.0; expected",
    ):
        CheckPhysicalInertias(path)
    path = _write(tmp_path, "triangle.urdf", URDF.format(mass=2, iyy=0.3))
    with pytest.raises(ValueError, match=r"link 'arm' .*iyy=0.3.*triangle"):
        CheckPhysicalInertias(path)
    with pytest.raises(ValueError, match=r"root element <model>, expected <sdf>"):
        CheckPhysicalInertias(_write(tmp_path, "other.xml", "<model/>"))


def test_urdf_model_reduces_to_the_same_models_as_its_sdf_twin():
    """The spatial benchmark as URDF loads through the same loader and gives the
    same reduced models (rpy free-flying M*, free-floating H*) as the SDF."""
    pairs = [
        (RpyReducedDynamics.FromSdf(path), FreeFloatingReducedDynamics.FromSdf(path))
        for path in (SPATIAL_NOMINAL_SDF, SPATIAL_NOMINAL_URDF)
    ]
    (rpy_sdf, floating_sdf), (rpy_urdf, floating_urdf) = pairs
    assert rpy_urdf.num_reduced() == 10 and floating_urdf.num_reduced() == 7
    assert rpy_urdf.plant().GetPositionNames() == rpy_sdf.plant().GetPositionNames()
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 10)
        q[1] = rng.uniform(-1.3, 1.3)
        v = rng.uniform(-1.0, 1.0, 10)
        for sdf, urdf, q_, v_ in [
            (rpy_sdf, rpy_urdf, q, v),
            (floating_sdf, floating_urdf, q[3:], v[3:]),
        ]:
            M_sdf, bias_sdf = sdf.CalcMassMatrixAndBiasTerm(q_, v_)
            M_urdf, bias_urdf = urdf.CalcMassMatrixAndBiasTerm(q_, v_)
            worst = max(
                worst,
                np.abs(M_urdf - M_sdf).max() / np.abs(M_sdf).max(),
                np.abs(bias_urdf - bias_sdf).max() / np.abs(bias_sdf).max(),
            )
    print(f"max relative |M*_urdf - M*_sdf|, |C*v_urdf - C*v_sdf| = {worst:.3g}")
    assert worst < 1e-12
    # ReducedDynamics and the keyword `model_path` take URDF too.
    reduced = ReducedDynamics.FromSdf(SPATIAL_NOMINAL_URDF, base_joint_type="rpy")
    assert reduced.num_reduced() == 10
    handles = AddFreeFlyingPlant(
        DiagramBuilder(), model_path=SPATIAL_NOMINAL_URDF, base_joint_type="rpy"
    )
    assert handles.base_body.name() == "base"
    assert handles.base_joint.type_name() == "rpy_floating"
    np.testing.assert_array_equal(handles.plant.gravity_field().gravity_vector(), 0.0)


def test_model_file_format_is_checked(tmp_path):
    path = _write(tmp_path, "x.txt", "<foo/>")
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"model file {path!r} has root element <foo>, expected <sdf> or "
            "<robot> (URDF)"
        ),
    ):
        MakeFreeFlyingPlant(path)
    # Drake's parser picks the format by suffix, so it must agree with the root.
    urdf_text = Path(SPATIAL_NOMINAL_URDF).read_text()
    path = _write(tmp_path, "robot.sdf", urdf_text)
    with pytest.raises(
        ValueError,
        match=re.escape(
            f"model file {path!r} has root element <robot> (URDF) but suffix "
            "'.sdf'; expected suffix '.urdf'"
        ),
    ):
        MakeFreeFlyingPlant(path, base_joint_type="rpy")
    path = _write(tmp_path, "model.urdf", Path(PLANAR_NOMINAL_SDF).read_text())
    with pytest.raises(ValueError, match=r"root element <sdf> \(SDF\) but suffix"):
        AddFreeFlyingPlant(DiagramBuilder(), model_path=path)
    # The URDF rules are the SDF rules: one floating base.
    loose = urdf_text.replace(
        "</robot>",
        '<link name="loose"><inertial><mass value="1"/><inertia '
        'ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link></robot>',
    )
    path = _write(tmp_path, "loose.urdf", loose)
    with pytest.raises(
        ValueError, match=f"URDF file {re.escape(repr(path))} has 2 bodies with no"
    ):
        MakeFreeFlyingPlant(path, base_joint_type="rpy")
    with pytest.raises(TypeError, match="exactly one of model_path= or sdf_path="):
        MakeFreeFlyingPlant(PLANAR_NOMINAL_SDF, model_path=PLANAR_NOMINAL_SDF)
    with pytest.raises(TypeError, match="exactly one of model_path= or sdf_path="):
        AddFreeFlyingPlant(DiagramBuilder())
