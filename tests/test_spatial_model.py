"""The spatial benchmark model: generator, parameters, SDF and URDF agreement."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from models import (
    SPATIAL_ACTUAL_SDF,
    SPATIAL_ACTUAL_URDF,
    SPATIAL_NOMINAL_SDF,
    SPATIAL_NOMINAL_URDF,
)
from models.spatial_model import _targets
from models.spatial_parameters import (
    ACTUAL_PARAMETERS,
    NOMINAL_PARAMETERS,
    UNCERTAINTIES,
    SpatialFreeFlyerParameters,
)
from systems.free_flying_plant import CheckPhysicalInertias

FILES = [
    SPATIAL_NOMINAL_SDF,
    SPATIAL_ACTUAL_SDF,
    SPATIAL_NOMINAL_URDF,
    SPATIAL_ACTUAL_URDF,
]
PAIRS = [
    (SPATIAL_NOMINAL_SDF, SPATIAL_NOMINAL_URDF, NOMINAL_PARAMETERS),
    (SPATIAL_ACTUAL_SDF, SPATIAL_ACTUAL_URDF, ACTUAL_PARAMETERS),
]
JOINTS = [f"joint_{i}" for i in range(1, 8)]


def _load(path):
    """A finalized zero-gravity plant of `path`; the base gets Drake's default
    free body (a quaternion floating joint) at Finalize, the same for SDF and
    URDF."""
    plant = MultibodyPlant(time_step=0.0)
    Parser(plant).AddModels(path)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    return plant


def _canonical_mass_matrix(plant, context, pose, angles):
    """Sets the base pose and joint angles, and returns the mass matrix with its
    velocities ordered [base (w_WB, v_WB), joint_1..joint_7], whatever the
    order Drake gave them."""
    base = plant.GetBodyByName("base")
    plant.SetFreeBodyPose(context, base, pose)
    order = list(range(base.floating_velocities_start_in_v(),
                       base.floating_velocities_start_in_v() + 6))  # fmt: skip
    for name, angle in zip(JOINTS, angles, strict=True):
        joint = plant.GetJointByName(name)
        joint.set_angle(context, angle)
        order.append(joint.velocity_start())
    M = plant.CalcMassMatrix(context)
    return M[np.ix_(order, order)]


def test_committed_files_match_the_generator():
    targets = _targets()
    assert sorted(str(p) for p in targets) == sorted(FILES)
    for path, text in targets.items():
        assert path.read_text() == text, (
            f"{path} is stale: run python -m models.spatial_model"
        )


@pytest.mark.parametrize("path", FILES)
def test_every_file_has_physical_inertias(path):
    CheckPhysicalInertias(path)


@pytest.mark.parametrize("path", FILES)
def test_total_mass_and_velocities(path):
    plant = _load(path)
    parameters = ACTUAL_PARAMETERS if "actual" in path else NOMINAL_PARAMETERS
    context = plant.CreateDefaultContext()
    assert plant.num_velocities() == 6 + 7
    assert plant.num_positions() == 7 + 7
    assert plant.CalcTotalMass(context) == pytest.approx(
        parameters.total_mass, rel=1e-14
    )
    assert plant.GetBodyByName("base").is_floating_base_body()
    np.testing.assert_array_equal(plant.gravity_field().gravity_vector(), 0.0)


@pytest.mark.parametrize("sdf, urdf, parameters", PAIRS)
def test_sdf_and_urdf_give_the_same_mass_matrix(sdf, urdf, parameters):
    plants = [_load(sdf), _load(urdf)]
    contexts = [plant.CreateDefaultContext() for plant in plants]
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(10):
        quaternion = rng.normal(size=4)
        pose = RigidTransform(
            RotationMatrix(Quaternion(quaternion / np.linalg.norm(quaternion))),
            rng.uniform(-2.0, 2.0, 3),
        )
        angles = rng.uniform(-np.pi, np.pi, 7)
        M_sdf, M_urdf = (
            _canonical_mass_matrix(plant, context, pose, angles)
            for plant, context in zip(plants, contexts, strict=True)
        )
        np.testing.assert_allclose(
            M_sdf, M_sdf.T, rtol=0, atol=1e-12 * abs(M_sdf).max()
        )
        scale = np.abs(M_sdf).max()
        worst = max(worst, np.abs(M_sdf - M_urdf).max() / scale)
        # The base's translational block is the total mass times the identity.
        np.testing.assert_allclose(
            M_sdf[3:6, 3:6], parameters.total_mass * np.eye(3), rtol=1e-13
        )
    print(f"max |M_sdf - M_urdf| / max |M| = {worst:.3e}")
    assert worst <= 1e-12


def test_target_pose_and_com_follow_the_parameters():
    """The loaded target COM sits where the geometry of spatial_parameters.py
    puts it (a check of the frames independent of the SDF/URDF agreement)."""
    p = NOMINAL_PARAMETERS
    for path in (SPATIAL_NOMINAL_SDF, SPATIAL_NOMINAL_URDF):
        plant = _load(path)
        context = plant.CreateDefaultContext()
        X_WT = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("target"))
        flange = np.array(p.mount_offset) + [0.0, 0.0, sum(p.link_lengths)]
        R = RotationMatrix.MakeXRotation(p.target_rpy[0])
        R = RotationMatrix.MakeZRotation(p.target_rpy[2]) @ (
            RotationMatrix.MakeYRotation(p.target_rpy[1]) @ R
        )
        np.testing.assert_allclose(X_WT.translation(), flange, atol=1e-14)
        np.testing.assert_allclose(X_WT.rotation().matrix(), R.matrix(), atol=1e-15)
        com = X_WT @ plant.GetBodyByName("target").default_com()
        np.testing.assert_allclose(
            com, flange + R.matrix() @ p.target_offset, atol=1e-14
        )


def test_nominal_and_actual_differ_exactly_in_the_uncertain_parameters():
    nominal, actual = vars(NOMINAL_PARAMETERS), vars(ACTUAL_PARAMETERS)
    differing = {k for k in nominal if nominal[k] != actual[k]}
    assert differing == set(UNCERTAINTIES)
    assert set(UNCERTAINTIES) == {
        "base_mass", "base_inertia", "link_masses", "link_inertias",
        "target_mass", "target_inertia", "target_offset",
    }  # fmt: skip
    for name, relative in UNCERTAINTIES.items():
        a, n = np.asarray(actual[name], float), np.asarray(nominal[name], float)
        np.testing.assert_array_equal(a[n == 0.0], 0.0)  # zeros stay zero
        np.testing.assert_allclose(
            a[n != 0.0] / n[n != 0.0], 1.0 + relative, rtol=1e-14
        )
    assert UNCERTAINTIES["link_masses"] == UNCERTAINTIES["link_inertias"] == 0.10
    assert UNCERTAINTIES["target_mass"] == 0.60
    assert UNCERTAINTIES["target_offset"] == 0.24
    # The same relations as read back from the generated files.
    sdf_nominal, sdf_actual = _load(SPATIAL_NOMINAL_SDF), _load(SPATIAL_ACTUAL_SDF)
    for i in range(1, 8):
        m_n = sdf_nominal.GetBodyByName(f"link_{i}").default_mass()
        m_a = sdf_actual.GetBodyByName(f"link_{i}").default_mass()
        assert m_a == pytest.approx(1.1 * m_n, rel=1e-14)
    t_n = sdf_nominal.GetBodyByName("target")
    t_a = sdf_actual.GetBodyByName("target")
    assert t_a.default_mass() == pytest.approx(1.6 * t_n.default_mass(), rel=1e-14)
    np.testing.assert_allclose(t_a.default_com(), 1.24 * t_n.default_com(), rtol=1e-14)


def test_parameters_validation():
    good = dataclasses.asdict(NOMINAL_PARAMETERS)
    SpatialFreeFlyerParameters(**good)
    bad_cases = [
        dict(base_mass=-1.0),
        dict(base_mass=float("nan")),
        dict(base_inertia=(1.0, 1.0, 3.0)),  # triangle inequality
        dict(target_inertia=(0.0, 1.0, 1.0)),
        dict(link_masses=good["link_masses"][:6]),
        dict(link_inertias=((1.0, 1.0, 5.0),) * 7),
        dict(link_com_offsets=good["link_lengths"]),  # COM at the far joint
        dict(joint_axes=("z", "y", "z", "y", "z", "y", "w")),
        dict(target_offset=(0.0, float("inf"), 0.0)),
    ]
    for change in bad_cases:
        with pytest.raises(ValueError):
            SpatialFreeFlyerParameters(**{**good, **change})
