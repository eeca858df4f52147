"""FreeFloatingReducedDynamics (zero linear and angular momentum, joints only)
against independent references: Drake's spatial momentum, the full
MultibodyPlant simulation, and the energy balance."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from reduced_model_checks import (
    ChristoffelMatrix,
    CompareWithFullPlant,
    EnergyBalance,
)
from scipy.integrate import solve_ivp

from models import PLANAR_NOMINAL_SDF, SPATIAL_ACTUAL_SDF, SPATIAL_NOMINAL_SDF
from systems.free_floating_dynamics import FreeFloatingReducedDynamics
from systems.free_flying_plant import AddFreeFlyingPlant
from systems.rpy_reduced_dynamics import CalcRpyRateToAngularVelocityMatrix


@pytest.fixture(scope="module")
def spatial():
    return FreeFloatingReducedDynamics.FromSdf(SPATIAL_NOMINAL_SDF)


def _random_pose(rng):
    pose = rng.uniform(-np.pi, np.pi, 6)
    pose[1] = rng.uniform(-1.3, 1.3)
    pose[3:] = rng.uniform(-5.0, 5.0, 3)
    return pose


def test_sizes(spatial):
    assert spatial.num_reduced() == 7
    force_map = spatial.MakeGeneralizedForceMap()
    assert force_map.shape == (spatial.plant().num_velocities(), 7)
    assert np.all(force_map[spatial.base_velocity_indices()] == 0.0)


def test_base_rows_of_mass_matrix_are_spatial_momentum(spatial):
    """M_bb v_b + M_bm v_m = [angular momentum about the base origin; linear
    momentum], world frame, for any full velocity (Drake's momentum)."""
    plant = spatial.plant()
    context = plant.CreateDefaultContext()
    bq, bv = spatial.base_position_indices(), spatial.base_velocity_indices()
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(-1.0, 1.0, plant.num_positions())
        v = rng.uniform(-1.0, 1.0, plant.num_velocities())
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        h = (plant.CalcMassMatrix(context) @ v)[bv]
        L = plant.CalcSpatialMomentumInWorldAboutPoint(context, q[bq][3:])
        expected = np.concatenate([L.rotational(), L.translational()])
        np.testing.assert_allclose(h, expected, rtol=0, atol=1e-12 * np.abs(h).max())


def test_mass_matrix_is_spd_and_independent_of_base_pose(spatial):
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(20):
        q_m = rng.uniform(-np.pi, np.pi, 7)
        v_m = rng.uniform(-1.0, 1.0, 7)
        H0, bias0 = spatial.CalcMassMatrixAndBiasTerm(q_m, v_m)
        np.testing.assert_allclose(H0, H0.T, rtol=0, atol=1e-13 * np.abs(H0).max())
        assert np.linalg.eigvalsh(H0).min() > 0.0
        for _ in range(3):
            pose = _random_pose(rng)
            H, bias = spatial.CalcMassMatrixAndBiasTerm(q_m, v_m, base_pose=pose)
            worst = max(
                worst,
                np.abs(H - H0).max() / np.abs(H0).max(),
                np.abs(bias - bias0).max() / np.abs(bias0).max(),
            )
    print(f"max relative change of H*, C* v with the base pose = {worst:.3g}")
    assert worst < 1e-12


def test_state_maps_round_trip_with_zero_momentum(spatial):
    plant = spatial.plant()
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(2)
    for _ in range(5):
        pose, q_m, v_m = _random_pose(rng), rng.uniform(-2, 2, 7), rng.uniform(-1, 1, 7)
        x = spatial.PlantStateFromState(pose, q_m, v_m)
        pose_back, q_back, v_back = spatial.StateFromPlantState(x)
        np.testing.assert_array_equal(pose_back, pose)
        np.testing.assert_array_equal(q_back, q_m)
        np.testing.assert_array_equal(v_back, v_m)
        plant.SetPositionsAndVelocities(context, x)
        L = plant.CalcSpatialMomentumInWorldAboutPoint(context, np.zeros(3))
        scale = plant.CalcTotalMass(context) * np.abs(x).max() ** 2
        assert np.abs(L.get_coeffs()).max() < 1e-12 * scale


def _bias_christoffel_matrix(model, q, v):
    """C(q, v) from the model's own bias term alone: C v = b(v) is quadratic
    in v, so the Christoffel matrix C x = Gamma(v, x) is the polarization
    (b(v + x) - b(v - x)) / 4, exact up to rounding."""
    n = len(v)
    return np.column_stack(
        [
            (model.CalcBiasTerm(q, v + e) - model.CalcBiasTerm(q, v - e)) / 4.0
            for e in np.eye(n)
        ]
    )


def test_bias_is_christoffel_and_hdot_minus_2c_skew(spatial):
    """In the joint coordinates of the free-floating model: C from the
    Christoffel symbols of H* (central differences of H* only) reproduces the
    model's bias C* v; the model's own C (by polarization of its bias) agrees
    with it, and Hdot - 2C is skew-symmetric, so x' (Hdot - 2C) x = 0 and
    v' Hdot v = 2 v' (C* v)."""
    rng = np.random.default_rng(12)
    worst = dict(bias=0.0, skew=0.0, c=0.0, power=0.0)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 7)
        v = rng.uniform(-1.0, 1.0, 7)
        C_fd, Hdot = ChristoffelMatrix(spatial, q, v)
        bias = spatial.CalcBiasTerm(q, v)
        C = _bias_christoffel_matrix(spatial, q, v)
        S = Hdot - 2 * C
        scale = np.abs(Hdot).max()
        worst["bias"] = max(worst["bias"], np.abs(C_fd @ v - bias).max() / scale)
        worst["c"] = max(worst["c"], np.abs(C - C_fd).max() / scale)
        worst["skew"] = max(worst["skew"], np.abs(S + S.T).max() / scale)
        for _ in range(5):
            x = rng.standard_normal(7)
            worst["power"] = max(worst["power"], abs(x @ S @ x) / (scale * (x @ x)))
        worst["power"] = max(
            worst["power"], abs(v @ Hdot @ v - 2 * v @ bias) / (scale * (v @ v))
        )
    print(
        "relative to max |Hdot|: "
        + ", ".join(f"{key} {value:.3g}" for key, value in worst.items())
    )
    # Finite differences of H* (step 1e-5) measure to about 2e-10 here.
    assert max(worst.values()) < 1e-8


def test_reduced_model_matches_full_plant_simulation():
    """10 s of the reduced model (joints from H*, C*; base pose from the
    zero-momentum base velocity; DOP853) against the full plant (Drake's RK5 at
    accuracy 1e-14) under the same joint torques: joints, rates and base pose
    agree to 1e-8; linear and angular momentum stay zero."""
    pose0 = np.array([0.2, -0.3, 0.4, 0.5, -0.2, 0.1])
    q0 = np.array([0.3, -0.5, 0.4, 0.8, -0.2, 0.6, 0.1])
    v0 = np.array([0.1, -0.1, 0.2, -0.1, 0.15, 0.05, -0.2])
    result = CompareWithFullPlant(
        SPATIAL_ACTUAL_SDF, "free_floating", q0, v0, base_pose0=pose0, duration=10.0
    )
    print(result.Summary("spatial benchmark, free-floating"))
    assert result.motion > 1.0
    assert result.q_error < 1e-8
    assert result.v_error < 1e-8
    assert result.pose_error < 1e-8
    assert result.linear_momentum < 1e-10
    assert result.angular_momentum < 1e-10


def test_cyclic_joint_motion_reorients_the_base(spatial):
    """Joints driven kinematically around a closed loop (back to the start,
    at rest at both ends): the zero-momentum base attitude has changed."""
    period = 2.0
    q_start = np.array([0.1, 0.4, -0.2, 0.9, 0.3, -0.5, 0.2])
    amplitude = np.array([0.8, 0.6, 0.7, 0.5, 0.0, 0.0, 0.0])

    def joints(t):
        s = 2 * np.pi * t / period
        phase = np.array([np.sin(s), 1 - np.cos(s), np.sin(2 * s), 1 - np.cos(2 * s)])
        rate = (2 * np.pi / period) * np.array(
            [np.cos(s), np.sin(s), 2 * np.cos(2 * s), 2 * np.sin(2 * s)]
        )
        q = q_start.copy()
        v = np.zeros(7)
        q[:4] += amplitude[:4] * phase
        v[:4] = amplitude[:4] * rate
        return q, v

    def rhs(t, pose):
        q, v = joints(t)
        v_b = spatial.CalcZeroMomentumBaseVelocity(q, v, pose)
        rpy_dot = np.linalg.solve(CalcRpyRateToAngularVelocityMatrix(pose[:3]), v_b[:3])
        return np.concatenate([rpy_dot, v_b[3:]])

    solution = solve_ivp(
        rhs, (0.0, period), np.zeros(6), method="DOP853", rtol=1e-11, atol=1e-12
    )
    assert solution.success
    q_end, _ = joints(period)
    np.testing.assert_allclose(q_end, q_start, rtol=0, atol=1e-12)
    change = np.degrees(solution.y[:3, -1])
    print(f"net base rotation (roll, pitch, yaw) over one joint cycle = {change} deg")
    assert np.abs(change).max() > 0.5
    # Zero linear momentum: the centre of mass has not moved, although the
    # base has (its position follows the attitude and the joints).
    plant = spatial.plant()
    context = plant.CreateDefaultContext()
    com = []
    for pose in (np.zeros(6), solution.y[:, -1]):
        plant.SetPositionsAndVelocities(
            context, spatial.PlantStateFromState(pose, q_start, np.zeros(7))
        )
        com.append(plant.CalcCenterOfMassPositionInWorld(context))
    print(f"net base displacement = {solution.y[3:, -1]} m")
    np.testing.assert_allclose(com[1], com[0], rtol=0, atol=1e-9)


def test_energy_balance_of_forward_dynamics(spatial):
    """d/dt (1/2 v' H* v) = v' tau along the reduced forward dynamics."""
    n = spatial.num_reduced()
    q0 = np.array([0.2, 0.3, -0.6, 0.5, 0.1, -0.3, 0.4])
    v0 = 0.2 * np.ones(n)

    error, energy, work = EnergyBalance(spatial, q0, v0)
    print(f"energy balance error = {error:.3g} (work {work:.3g} J)")
    assert abs(work) > 1e-2
    assert error <= 1e-8 * max(abs(energy), abs(work))


def test_refuses_non_rpy_base_and_singular_pitch(spatial):
    with pytest.raises(ValueError, match="base_joint_type='rpy'"):
        FreeFloatingReducedDynamics(
            AddFreeFlyingPlant(
                DiagramBuilder(), sdf_path=PLANAR_NOMINAL_SDF, base_joint_type="planar"
            ).plant
        )
    pose = np.array([0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"singular at pitch = \+-pi/2"):
        spatial.CalcBasePoseDerivative(np.zeros(7), np.ones(7), pose)
    with pytest.raises(ValueError, match="q_m has shape"):
        spatial.CalcMassMatrix(np.zeros(10))
