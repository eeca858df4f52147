"""FreeFloatingReducedDynamics (zero linear and angular momentum, joints only)
against independent references: Drake's spatial momentum, the full
MultibodyPlant simulation, and the energy balance."""

import numpy as np
import pytest
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from reduced_model_checks import EnergyBalance, SmoothTorque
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


class _TorqueSource(LeafSystem):
    """Plant generalized forces for the joint torques tau_m(t) (none on the base)."""

    def __init__(self, dut):
        super().__init__()
        self._dut = dut
        self.DeclareVectorOutputPort(
            "generalized_force",
            BasicVector(dut.plant().num_velocities()),
            self._calc,
        )

    def _calc(self, context, output):
        tau = SmoothTorque(context.get_time(), self._dut.num_reduced())
        output.SetFromVector(self._dut.CalcGeneralizedForces(tau))


def test_reduced_model_matches_full_plant_simulation():
    duration = 3.0
    builder = DiagramBuilder()
    handles = AddFreeFlyingPlant(
        builder, sdf_path=SPATIAL_ACTUAL_SDF, base_joint_type="rpy"
    )
    plant = handles.plant
    dut = FreeFloatingReducedDynamics(plant)
    source = builder.AddSystem(_TorqueSource(dut))
    builder.Connect(
        source.get_output_port(0), plant.get_applied_generalized_force_input_port()
    )
    diagram = builder.Build()
    n = dut.num_reduced()
    pose0 = np.array([0.2, -0.3, 0.4, 0.5, -0.2, 0.1])
    q0 = np.array([0.3, -0.5, 0.4, 0.8, -0.2, 0.6, 0.1])
    v0 = np.array([0.1, -0.1, 0.2, -0.1, 0.15, 0.05, -0.2])

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    dut.SetState(plant_context, pose0, q0, v0)
    ResetIntegratorFromFlags(simulator, "runge_kutta3", 1e-2)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    simulator.Initialize()

    total_mass = plant.CalcTotalMass(plant_context)
    bodies = [
        plant.get_body(BodyIndex(i)).index() for i in range(1, plant.num_bodies())
    ]
    times = np.linspace(0.0, duration, 7)
    full_pose, full_q, full_v, momentum = [], [], [], []
    speed_scale = length_scale = 0.0
    for t in times:
        simulator.AdvanceTo(t)
        pose, q, v = dut.GetState(plant_context)
        full_pose.append(pose)
        full_q.append(q)
        full_v.append(v)
        L = plant.CalcSpatialMomentumInWorldAboutPoint(
            plant_context, plant.CalcCenterOfMassPositionInWorld(plant_context)
        )
        momentum.append(
            (np.linalg.norm(L.translational()), np.linalg.norm(L.rotational()))
        )
        speed_scale = max(speed_scale, np.abs(plant.GetVelocities(plant_context)).max())
        # A length scale of the system: its radius of gyration about the COM.
        inertia = plant.CalcSpatialInertia(plant_context, plant.world_frame(), bodies)
        length_scale = max(
            length_scale,
            np.sqrt(
                np.trace(
                    inertia.Shift(inertia.get_com())
                    .CalcRotationalInertia()
                    .CopyToFullMatrix3()
                )
                / total_mass
            ),
        )

    # Independent integration: joints from H*, C*; the base pose from
    # v_b = -M_bb^-1 M_bm v_m and the rpy rate map (omega = E rpy').
    def rhs(t, y):
        pose, q, v = y[:6], y[6 : 6 + n], y[6 + n :]
        v_b = dut.CalcZeroMomentumBaseVelocity(q, v, pose)
        rpy_dot = np.linalg.solve(CalcRpyRateToAngularVelocityMatrix(pose[:3]), v_b[:3])
        vdot = dut.CalcForwardDynamics(q, v, SmoothTorque(t, n), base_pose=pose)
        return np.concatenate([rpy_dot, v_b[3:], v, vdot])

    solution = solve_ivp(
        rhs,
        (0.0, duration),
        np.concatenate([pose0, q0, v0]),
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        t_eval=times,
    )
    assert solution.success
    pose_error = np.abs(solution.y[:6].T - np.array(full_pose)).max()
    q_error = np.abs(solution.y[6 : 6 + n].T - np.array(full_q)).max()
    v_error = np.abs(solution.y[6 + n :].T - np.array(full_v)).max()
    momentum = np.array(momentum)
    linear = momentum[:, 0].max() / (total_mass * speed_scale)
    angular = momentum[:, 1].max() / (total_mass * speed_scale * length_scale)
    print(
        f"max |q_m error| = {q_error:.3g}, |v_m error| = {v_error:.3g}, "
        f"|base pose error| = {pose_error:.3g}; relative linear momentum "
        f"{linear:.3g}, angular {angular:.3g}; joints moved by "
        f"{np.abs(np.array(full_q)[-1] - q0).max():.3g} rad, base attitude by "
        f"{np.degrees(np.abs(np.array(full_pose)[-1][:3] - pose0[:3]).max()):.3g} deg"
    )
    assert np.abs(np.array(full_q)[-1] - q0).max() > 0.2
    assert q_error < 1e-7
    assert v_error < 1e-7
    assert pose_error < 1e-7
    assert linear < 1e-10
    assert angular < 1e-10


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
