"""RpyReducedDynamics (roll-pitch-yaw base, qdot = v) against independent
references: the planar model, a Christoffel construction from finite
differences of M, and the full MultibodyPlant simulation."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from reduced_model_checks import (
    ChristoffelMatrix,
    CompareWithFullPlant,
    EnergyBalance,
)

from models import PLANAR_NOMINAL_SDF, SPATIAL_ACTUAL_SDF, SPATIAL_NOMINAL_SDF
from systems.free_flying_plant import AddFreeFlyingPlant
from systems.reduced_dynamics import ReducedDynamics
from systems.rpy_reduced_dynamics import (
    PITCH_COS_TOLERANCE,
    RpyReducedDynamics,
)


@pytest.fixture(scope="module")
def spatial():
    return RpyReducedDynamics.FromSdf(SPATIAL_NOMINAL_SDF)


def _random_states(seed, count, n):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-np.pi, np.pi, n)
        q[1] = rng.uniform(-1.3, 1.3)  # pitch away from +-pi/2
        yield q, rng.uniform(-1.0, 1.0, n)


def test_velocity_map_matches_drake(spatial):
    """T qdot equals the plant's v for the plant's qdot (Drake's own map)."""
    plant = spatial.plant()
    context = plant.CreateDefaultContext()
    reduced = spatial.reduced_dynamics()
    q_idx = reduced.reduced_position_indices()
    v_idx = reduced.reduced_velocity_indices()
    for q, v in _random_states(0, 20, spatial.num_reduced()):
        q_full = np.zeros(plant.num_positions())
        q_full[q_idx] = q
        plant.SetPositions(context, q_full)
        qdot_full = np.zeros(plant.num_positions())
        qdot_full[q_idx] = v
        v_full = plant.MapQDotToVelocity(context, qdot_full)
        np.testing.assert_allclose(
            spatial.CalcVelocityMap(q) @ v, v_full[v_idx], rtol=0, atol=1e-14
        )


def test_mass_matrix_is_symmetric_positive_definite(spatial):
    for q, _ in _random_states(1, 50, spatial.num_reduced()):
        M = spatial.CalcMassMatrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-13 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0.0


def test_planar_restriction_equals_planar_model():
    """The planar benchmark with an rpy base, roll = pitch = 0: the [yaw, q1, q2]
    block of M is the planar model's M*."""
    rpy = RpyReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)
    planar = ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF, base_joint_type="planar")
    assert rpy.num_reduced() == 5 and planar.num_reduced() == 3
    block = [2, 3, 4]
    rng = np.random.default_rng(3)
    for _ in range(50):
        q_planar = rng.uniform(-np.pi, np.pi, 3)
        v_planar = rng.uniform(-2.0, 2.0, 3)
        q = np.concatenate([[0.0, 0.0], q_planar])
        v = np.concatenate([[0.0, 0.0], v_planar])
        M, bias = rpy.CalcMassMatrixAndBiasTerm(q, v)
        M_planar, bias_planar = planar.CalcMassMatrixAndBiasTerm(q_planar, v_planar)
        scale = np.abs(M_planar).max()
        np.testing.assert_allclose(
            M[np.ix_(block, block)], M_planar, rtol=0, atol=1e-12 * scale
        )
        np.testing.assert_allclose(
            bias[block],
            bias_planar,
            rtol=0,
            atol=1e-12 * max(1.0, np.abs(bias_planar).max()),
        )


def test_bias_is_christoffel_and_mdot_minus_2c_skew(spatial):
    """C from the Christoffel symbols of M (finite differences of M only)
    reproduces the bias term C v, and Mdot - 2C is skew-symmetric; also
    x' (Mdot - 2C) x = 0 for random x."""
    rng = np.random.default_rng(4)
    for q, v in _random_states(5, 5, spatial.num_reduced()):
        C, Mdot = ChristoffelMatrix(spatial, q, v)
        bias = spatial.CalcBiasTerm(q, v)
        scale = np.abs(Mdot).max()
        np.testing.assert_allclose(C @ v, bias, rtol=0, atol=1e-7 * scale)
        S = Mdot - 2 * C
        np.testing.assert_allclose(S, -S.T, rtol=0, atol=1e-7 * scale)
        for _ in range(5):
            x = rng.standard_normal(len(q))
            assert abs(x @ S @ x) <= 1e-7 * scale * (x @ x)
        # The identity with the bias itself: v' Mdot v = 2 v' (C v).
        assert abs(v @ Mdot @ v - 2 * v @ bias) <= 1e-7 * scale * (v @ v)


@pytest.mark.slow
def test_reduced_model_matches_full_plant_simulation():
    """10 s of the reduced model (DOP853) against the full plant (Drake's RK5
    at accuracy 1e-14) under the same torques, from the same zero-momentum
    state: q and v agree to 1e-8 and the linear momentum stays zero."""
    q0 = np.array([0.2, -0.3, 0.4, 0.3, -0.5, 0.4, 0.8, -0.2, 0.6, 0.1])
    v0 = np.array([0.05, -0.04, 0.03, 0.1, -0.1, 0.2, -0.1, 0.15, 0.05, -0.2])
    result = CompareWithFullPlant(SPATIAL_ACTUAL_SDF, "rpy", q0, v0, duration=10.0)
    print(result.Summary("spatial benchmark, rpy"))
    # The motion is not trivial: the angles move by order one.
    assert result.motion > 1.0
    assert result.q_error < 1e-8
    assert result.v_error < 1e-8
    assert result.linear_momentum < 1e-10


def test_energy_balance_of_forward_dynamics(spatial):
    """d/dt (1/2 v' M v) = v' tau along the reduced forward dynamics."""
    n = spatial.num_reduced()
    q0 = np.array([0.1, 0.5, -0.4, 0.2, 0.3, -0.6, 0.5, 0.1, -0.3, 0.4])
    v0 = 0.2 * np.ones(n)

    error, energy, work = EnergyBalance(spatial, q0, v0)
    print(f"energy balance error = {error:.3g} (work {work:.3g} J)")
    assert abs(work) > 1e-2
    assert error <= 1e-8 * max(abs(energy), abs(work))


def test_torque_map_preserves_power(spatial):
    """v' tau = w' tau_body: the torque map is the dual of the velocity map."""
    for q, v in _random_states(6, 10, spatial.num_reduced()):
        tau = np.random.default_rng(7).standard_normal(len(q))
        w = spatial.CalcVelocityMap(q) @ v
        np.testing.assert_allclose(
            w @ spatial.CalcBodyTorque(q, tau), v @ tau, rtol=1e-12, atol=1e-12
        )


def test_state_maps_round_trip_with_zero_momentum(spatial):
    plant = spatial.plant()
    context = plant.CreateDefaultContext()
    for q, v in _random_states(8, 5, spatial.num_reduced()):
        x = spatial.PlantStateFromState(q, v)
        q_back, v_back = spatial.StateFromPlantState(x)
        np.testing.assert_allclose(q_back, q, rtol=0, atol=1e-15)
        np.testing.assert_allclose(v_back, v, rtol=0, atol=1e-13)
        plant.SetPositionsAndVelocities(context, x)
        p = plant.CalcSpatialMomentumInWorldAboutPoint(context, np.zeros(3))
        assert np.abs(p.translational()).max() < 1e-12 * plant.CalcTotalMass(context)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, np.pi / 2 + 5e-4])
def test_attitude_singularity_is_refused(spatial, pitch):
    q = np.zeros(spatial.num_reduced())
    q[1] = pitch
    assert abs(np.cos(pitch)) < PITCH_COS_TOLERANCE
    with pytest.raises(ValueError, match=r"singular at pitch = \+-pi/2"):
        spatial.CalcMassMatrix(q)
    with pytest.raises(ValueError, match="pitch"):
        spatial.PlantStateFromState(q, np.zeros(spatial.num_reduced()))


def test_refuses_non_rpy_base():
    with pytest.raises(ValueError, match="base_joint_type='rpy'"):
        RpyReducedDynamics(
            AddFreeFlyingPlant(
                DiagramBuilder(), sdf_path=PLANAR_NOMINAL_SDF, base_joint_type="planar"
            ).plant
        )
