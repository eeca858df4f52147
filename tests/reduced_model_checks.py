"""Checks shared by the tests of the reduced models (roll-pitch-yaw and
free-floating): a smooth known torque, the energy balance of a model's
forward dynamics integrated independently of Drake, and the comparison of a
reduced model with the full MultibodyPlant simulation."""

import dataclasses

import numpy as np
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from scipy.integrate import solve_ivp

from systems.free_floating_dynamics import FreeFloatingReducedDynamics
from systems.free_flying_plant import AddFreeFlyingPlant
from systems.rpy_reduced_dynamics import RpyReducedDynamics


def SmoothTorque(t, n):
    """A smooth known torque (N m) on the n reduced coordinates."""
    k = np.arange(1, n + 1)
    return 2.0 * np.sin(0.7 * k * t + 0.3 * k) * np.exp(-0.1 * k)


def EnergyBalance(model, q0, v0, *, duration=2.0):
    """(|change of 1/2 v' M v - work|, final energy, work) along `model`'s
    forward dynamics under SmoothTorque, integrated by DOP853 with the work
    v' tau as an extra state."""
    n = model.num_reduced()

    def rhs(t, y):
        q, v = y[:n], y[n : 2 * n]
        tau = SmoothTorque(t, n)
        return np.concatenate([v, model.CalcForwardDynamics(q, v, tau), [v @ tau]])

    y0 = np.concatenate([q0, v0, [0.0]])
    solution = solve_ivp(
        rhs, (0.0, duration), y0, method="DOP853", rtol=1e-11, atol=1e-12
    )
    assert solution.success
    q, v, work = solution.y[:n, -1], solution.y[n : 2 * n, -1], solution.y[-1, -1]
    energy = 0.5 * v @ model.CalcMassMatrix(q) @ v
    energy0 = 0.5 * v0 @ model.CalcMassMatrix(q0) @ v0
    return abs(energy - energy0 - work), energy, work


def ChristoffelMatrix(model, q, v, h=1e-5):
    """(C, Mdot) of `model` at (q, v), from its mass matrix only:
    C_ij = 1/2 sum_k (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) v_k and
    Mdot = sum_k dM/dq_k v_k, with dM/dq_k by central differences of step h."""
    n = len(q)
    dM = np.empty((n, n, n))  # dM[k] = dM/dq_k
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        dM[k] = (model.CalcMassMatrix(q + e) - model.CalcMassMatrix(q - e)) / (2 * h)
    Mdot = np.einsum("kij,k->ij", dM, v)
    # term2_ij = sum_k dM_ik/dq_j v_k = dM[j][i, k] v_k;
    # term3_ij = sum_k dM_jk/dq_i v_k = dM[i][j, k] v_k.
    term2 = np.einsum("jik,k->ij", dM, v)
    term3 = np.einsum("ijk,k->ij", dM, v)
    return 0.5 * (Mdot + term2 - term3), Mdot


@dataclasses.dataclass
class FullPlantComparison:
    """Largest differences between the reduced model's q(t), v(t) (DOP853) and
    the full MultibodyPlant simulation under the same torques, at the sample
    times, and the momentum drift of the full simulation."""

    q_error: float
    v_error: float
    #: Base pose [rpy, xyz] error (free-floating mode; 0 in the rpy mode).
    pose_error: float
    #: max |linear momentum| / (total mass * max |v_full|).
    linear_momentum: float
    #: max |angular momentum about the system COM| / (total mass * max |v_full|
    #: * radius of gyration about the COM) (free-floating mode; nan otherwise).
    angular_momentum: float
    #: max |q(T) - q(0)|: the motion is not trivial.
    motion: float

    def Summary(self, label):
        text = (
            f"{label}: max |q error| = {self.q_error:.3g}, |v error| = "
            f"{self.v_error:.3g}, |base pose error| = {self.pose_error:.3g}; "
            f"relative linear momentum {self.linear_momentum:.3g}"
        )
        if not np.isnan(self.angular_momentum):
            text += f", angular {self.angular_momentum:.3g}"
        return text + f"; max |q(T) - q(0)| = {self.motion:.3g}"


class _TorqueSource(LeafSystem):
    """The plant's generalized forces for SmoothTorque(t) on the reduced
    coordinates, mapped by `forces(q_full, tau)`."""

    def __init__(self, plant, n, forces):
        super().__init__()
        self._nq, self._n = plant.num_positions(), n
        self._forces = forces
        self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self.DeclareVectorOutputPort(
            "generalized_force", BasicVector(plant.num_velocities()), self._calc
        )

    def _calc(self, context, output):
        q_full = self.get_input_port(0).Eval(context)[: self._nq]
        tau = SmoothTorque(context.get_time(), self._n)
        output.SetFromVector(self._forces(q_full, tau))


def _radius_of_gyration(plant, context):
    bodies = [
        plant.get_body(BodyIndex(i)).index() for i in range(1, plant.num_bodies())
    ]
    inertia = plant.CalcSpatialInertia(context, plant.world_frame(), bodies)
    about_com = inertia.Shift(inertia.get_com()).CalcRotationalInertia()
    return np.sqrt(np.trace(about_com.CopyToFullMatrix3()) / inertia.get_mass())


def CompareWithFullPlant(
    model_path,
    mode,
    q0,
    v0,
    *,
    base_pose0=None,
    duration,
    samples=11,
    integrator="runge_kutta5",
    accuracy=1e-14,
    rtol=1e-13,
    atol=1e-14,
):
    """Simulates the full plant of `model_path` (rpy base) under SmoothTorque
    on the reduced coordinates from the zero-momentum state (q0, v0) with
    Drake's error-controlled `integrator` at `accuracy`, integrates the reduced
    model from the same state with DOP853 at (`rtol`, `atol`), and compares
    them at `samples` times over `duration`.

    `mode` is "rpy" (RpyReducedDynamics: q = [rpy, joints], zero linear
    momentum, torque on the attitude too) or "free_floating"
    (FreeFloatingReducedDynamics: q = joints, zero linear and angular
    momentum, the base pose `base_pose0` integrated alongside)."""
    builder = DiagramBuilder()
    plant = AddFreeFlyingPlant(
        builder, model_path=model_path, base_joint_type="rpy"
    ).plant
    if mode == "rpy":
        dut = RpyReducedDynamics(plant)
        q_idx = dut.reduced_dynamics().reduced_position_indices()

        def forces(q_full, tau):
            return dut.CalcGeneralizedForces(q_full[q_idx], tau)

    elif mode == "free_floating":
        dut = FreeFloatingReducedDynamics(plant)

        def forces(q_full, tau):
            return dut.CalcGeneralizedForces(tau)

    else:
        raise ValueError(f"mode={mode!r} is not 'rpy' or 'free_floating'")
    n = dut.num_reduced()
    source = builder.AddSystem(_TorqueSource(plant, n, forces))
    builder.Connect(plant.get_state_output_port(), source.get_input_port(0))
    builder.Connect(
        source.get_output_port(0), plant.get_applied_generalized_force_input_port()
    )
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    if mode == "rpy":
        dut.SetState(plant_context, q0, v0)
    else:
        base_pose0 = np.zeros(6) if base_pose0 is None else np.asarray(base_pose0)
        dut.SetState(plant_context, base_pose0, q0, v0)
    ResetIntegratorFromFlags(simulator, integrator, 1e-2)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.Initialize()

    total_mass = plant.CalcTotalMass(plant_context)
    times = np.linspace(0.0, duration, samples)
    full, linear, angular = [], [], []
    speed = length = 0.0
    for t in times:
        simulator.AdvanceTo(t)
        full.append(np.concatenate(dut.GetState(plant_context)))
        com = plant.CalcCenterOfMassPositionInWorld(plant_context)
        L = plant.CalcSpatialMomentumInWorldAboutPoint(plant_context, com)
        linear.append(np.linalg.norm(L.translational()))
        angular.append(np.linalg.norm(L.rotational()))
        speed = max(speed, np.abs(plant.GetVelocities(plant_context)).max())
        length = max(length, _radius_of_gyration(plant, plant_context))
    full = np.array(full)

    if mode == "rpy":

        def rhs(t, y):
            q, v = y[:n], y[n:]
            tau = SmoothTorque(t, n)
            return np.concatenate([v, dut.CalcForwardDynamics(q, v, tau)])

        y0 = np.concatenate([q0, v0])
    else:
        # The base pose from v_b = -M_bb^-1 M_bm v_m and omega = E(rpy) rpy'.
        def rhs(t, y):
            pose, q, v = y[:6], y[6 : 6 + n], y[6 + n :]
            tau = SmoothTorque(t, n)
            vdot = dut.CalcForwardDynamics(q, v, tau, base_pose=pose)
            return np.concatenate([dut.CalcBasePoseDerivative(q, v, pose), v, vdot])

        y0 = np.concatenate([base_pose0, q0, v0])
    solution = solve_ivp(
        rhs, (0.0, duration), y0, method="DOP853", rtol=rtol, atol=atol, t_eval=times
    )
    assert solution.success, solution.message
    error = np.abs(solution.y.T - full)
    p = 0 if mode == "rpy" else 6
    return FullPlantComparison(
        q_error=error[:, p : p + n].max(),
        v_error=error[:, p + n :].max(),
        pose_error=error[:, :p].max() if p else 0.0,
        linear_momentum=max(linear) / (total_mass * speed),
        angular_momentum=(
            max(angular) / (total_mass * speed * length)
            if mode == "free_floating"
            else float("nan")
        ),
        motion=np.abs(full[-1, p : p + n] - full[0, p : p + n]).max(),
    )
