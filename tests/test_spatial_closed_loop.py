"""The closed loop on any reduced model: the planar benchmark (free-flying,
n = 3), the spatial benchmark free-flying in roll-pitch-yaw coordinates
(n = 10) and free-floating (n = 7). Each check compares the diagram with
something computed apart from it: the reduced model's forward dynamics against
Drake's full plant, the event-driven run against a brute-force integration of
the raw equations, and the closed-loop claims on simulated trajectories."""

import dataclasses

import numpy as np
import pytest

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import (
    ControllerFromName,
    DesiredTrajectory,
    ExternalDisturbance,
    Scenario,
)
from models import SPATIAL_NOMINAL_SDF
from studies.beyond import spatial
from studies.engine.verification import VerifyScenario
from systems.fixed_time_laws import FixedTimePDParameters
from systems.reduced_dynamics import ReducedDynamics
from systems.reduced_model_factory import LoadReducedModel
from systems.reduced_plant_interface import (
    GeneralizedForceFromReducedTorque,
    ReducedStateFromPlant,
)
from systems.tracking_controllers import FixedTimePDController

SPATIAL = dict(
    plant_model=spatial.PLANT_MODEL,
    controller_model=spatial.CONTROLLER_MODEL,
    base_joint="rpy",
)


def _Scenario(mode: str, base_joint: str, controller: str = "pd_like") -> Scenario:
    if base_joint == "planar":
        return Scenario(controller=ControllerFromName(controller))
    return spatial.SpatialScenario(Scenario(), mode, controller)


@pytest.mark.parametrize(
    "mode, base_joint, n",
    [("free_flying", "planar", 3), ("free_flying", "rpy", 10),
     ("free_floating", "rpy", 7)],
)  # fmt: skip
def test_reduced_signals_match_the_full_plant(mode, base_joint, n):
    """In the built diagram, the reduced q, v are the scenario's initial state,
    and the reduced acceleration (Drake's full forward dynamics under the
    mapped torque, mapped back) equals the reduced model's forward dynamics
    M*^-1 (tau + d - C* v): a wrong torque or acceleration map fails."""
    scenario = _Scenario(mode, base_joint)
    closed_loop = MakeClosedLoop(scenario)
    assert closed_loop.nominal.num_reduced() == n
    context = closed_loop.diagram.CreateDefaultContext()
    closed_loop.SetInitialConditions(context)
    ports = closed_loop.ports

    def Eval(name):
        port = ports[name]
        return port.Eval(port.get_system().GetMyContextFromRoot(context))

    q, v = Eval("q"), Eval("v")
    np.testing.assert_allclose(q, scenario.q0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(v, scenario.v0, rtol=0, atol=1e-14)
    tau, d = Eval("tau"), Eval("d")
    assert np.abs(tau).max() > 1.0  # a real torque reaches the plant
    expected = closed_loop.actual.CalcForwardDynamics(q, v, tau + d)
    vdot = closed_loop.diagram.GetSubsystemByName("reduced_vdot")
    actual = vdot.get_output_port().Eval(vdot.GetMyContextFromRoot(context))
    np.testing.assert_allclose(
        actual, expected, rtol=0, atol=1e-10 * np.abs(expected).max()
    )
    # The state-dependent maps are systems only where the coordinates need them.
    state = closed_loop.diagram.GetSubsystemByName("reduced_state")
    force = closed_loop.diagram.GetSubsystemByName("generalized_force_map")
    rpy = base_joint == "rpy" and mode == "free_flying"
    assert isinstance(state, ReducedStateFromPlant) == rpy
    assert isinstance(force, GeneralizedForceFromReducedTorque) == rpy


def test_free_flying_torque_map_preserves_power():
    """The generalized force the plant receives does the reduced torque's work:
    v_full . f = v . tau (virtual power) in the rpy coordinates."""
    scenario = _Scenario("free_flying", "rpy")
    closed_loop = MakeClosedLoop(scenario)
    context = closed_loop.diagram.CreateDefaultContext()
    closed_loop.SetInitialConditions(context)
    plant_context = closed_loop.plant.GetMyContextFromRoot(context)
    x = closed_loop.plant.GetPositionsAndVelocities(plant_context)
    nq = closed_loop.plant.num_positions()
    tau = np.random.default_rng(3).normal(size=10)
    force = closed_loop.actual.GeneralizedForcesFromTorque(x, tau)
    np.testing.assert_allclose(
        x[nq:] @ force, np.asarray(scenario.v0) @ tau, rtol=1e-12
    )


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["free_floating", "free_flying"])
def test_event_driven_spatial_run_agrees_with_brute_force(mode):
    """The first 20 ms of the robust loop (the observer's transient, its first
    events) against a fixed-step integration of the raw equations (30) + (27)
    at steps h, 2h, 4h with Richardson extrapolation (studies.engine.verification)."""
    scenario = spatial.SpatialScenario(Scenario(), mode, "robust")
    result = VerifyScenario(scenario, seconds=0.02, step=2e-5)
    print(result)
    assert result["consistent"], result


@pytest.mark.slow
def test_free_floating_robust_loop_arrives_exactly_and_the_base_turns():
    """Tracking the capture move, the robust loop settles in fixed time (the
    observer first, then the law: as on the planar benchmark, about 7 s), every
    coordinate arrives (exact arrival detected by the event-driven loop) and
    the error then stays within the arrival band (1e-10 rad) while q_d moves;
    the unactuated base reorients by itself (zero angular momentum,
    nonholonomic)."""
    scenario = dataclasses.replace(
        spatial.SpatialScenario(Scenario(), "free_floating", "robust"), duration=9.0
    )
    result = SimulateClosedLoop(MakeClosedLoop(scenario))
    settled = result.metrics["settling_time_1e-4"]
    assert settled is not None and 6.0 < settled < 8.0, settled
    q_e = result["q"] - result["q_d"]
    arrived = result["arrived"].all(axis=1)
    assert arrived[-1]
    all_arrived = result.t[np.argmax(arrived)]
    assert settled < all_arrived < 8.0, all_arrived
    assert np.abs(q_e[result.t > all_arrived + 0.5]).max() < 1e-10
    # q_d is moving then (the move lasts 20 s): this is tracking, not rest.
    assert np.abs(result["v_d"][-1]).max() > 1e-2
    # The arm moves 0.1-0.8 rad; the base turns by a visible angle with it.
    turned = np.abs(result["base_pose"][-1, :3] - result["base_pose"][0, :3]).max()
    assert turned > 0.01, turned


def test_free_floating_scenario_validation():
    with pytest.raises(ValueError, match="needs Scenario.base_joint='rpy'"):
        Scenario(mode="free_floating", q0=[0.0] * 3, v0=[0.0] * 3)
    with pytest.raises(ValueError, match="only the free-floating mode takes"):
        Scenario(base_pose0=[0.0] * 6)
    with pytest.raises(ValueError, match="expected 6"):
        Scenario(mode="free_floating", base_joint="rpy", base_pose0=[0.0] * 5)
    with pytest.raises(ValueError, match="mode='floating' is not one of"):
        Scenario(mode="floating")
    # A 7-joint scenario with the planar disturbance's 3 components is refused
    # when the loop is built, naming both sizes.
    bad = Scenario(
        **SPATIAL,
        mode="free_floating",
        q0=[0.1] * 7,
        v0=[0.0] * 7,
        disturbance=ExternalDisturbance(),
    )
    with pytest.raises(
        ValueError, match="disturbance has 3 components, the model has 7"
    ):
        MakeClosedLoop(bad)


def test_base_pose0_places_the_free_floating_base():
    pose = [0.1, -0.2, 0.3, 1.0, 2.0, -3.0]
    scenario = dataclasses.replace(
        spatial.SpatialScenario(Scenario(), "free_floating", "pd_like"),
        base_pose0=pose,
    )
    closed_loop = MakeClosedLoop(scenario)
    context = closed_loop.diagram.CreateDefaultContext()
    closed_loop.SetInitialConditions(context)
    port = closed_loop.ports["base_pose"]
    np.testing.assert_allclose(
        port.Eval(port.get_system().GetMyContextFromRoot(context)), pose, atol=1e-15
    )


def test_the_singular_attitude_is_refused_in_the_loop():
    """Free-flying rpy coordinates at pitch = pi/2: a clear error, not garbage."""
    scenario = spatial.SpatialScenario(Scenario(), "free_flying", "pd_like")
    q0 = list(scenario.q0)
    q0[1] = np.pi / 2
    closed_loop = MakeClosedLoop(dataclasses.replace(scenario, q0=q0))
    context = closed_loop.diagram.CreateDefaultContext()
    with pytest.raises(ValueError, match="pitch"):
        closed_loop.SetInitialConditions(context)


def test_a_urdf_scenario_is_the_same_closed_loop():
    """The spatial benchmark's URDF twins in a Scenario give the SDF loop's
    reduced acceleration at the same state."""
    values = []
    for suffix in ("sdf", "urdf"):
        scenario = dataclasses.replace(
            spatial.SpatialScenario(Scenario(), "free_flying", "pd_like"),
            plant_model=f"spatial_free_flyer_actual.{suffix}",
            controller_model=f"spatial_free_flyer_nominal.{suffix}",
        )
        closed_loop = MakeClosedLoop(scenario)
        context = closed_loop.diagram.CreateDefaultContext()
        closed_loop.SetInitialConditions(context)
        vdot = closed_loop.diagram.GetSubsystemByName("reduced_vdot")
        values.append(vdot.get_output_port().Eval(vdot.GetMyContextFromRoot(context)))
    np.testing.assert_allclose(values[1], values[0], rtol=0, atol=1e-12)


def test_the_spatial_study_runs_at_its_converged_accuracy():
    """A looser scenario accuracy is tightened to SPATIAL_ACCURACY (the loosest
    the spatial convergence set supports); a tighter one is kept."""
    loose = spatial.SpatialScenario(Scenario(), "free_flying", "robust")
    assert loose.simulator_config.accuracy == spatial.SPATIAL_ACCURACY < 1e-5
    tight = Scenario()
    tight.simulator_config.accuracy = 1e-8
    kept = spatial.SpatialScenario(tight, "free_floating", "robust")
    assert kept.simulator_config.accuracy == 1e-8
    assert kept.simulator_config.integration_scheme == "runge_kutta3"


def test_bad_models_and_trajectories_are_refused(tmp_path):
    with pytest.raises(ValueError, match="goal"):
        DesiredTrajectory(goal=[float("nan")] * 3)
    # The angular-velocity coordinates of an rpy base are no coordinates for
    # the controllers (q' != v).
    omega = ReducedDynamics.FromSdf(SPATIAL_NOMINAL_SDF, base_joint_type="rpy")
    with pytest.raises(ValueError, match="q' = v"):
        FixedTimePDController(nominal=omega, parameters=FixedTimePDParameters())
    # A two-DoF arm joint: one coordinate per joint is what the models take.
    (tmp_path / "universal.sdf").write_text(_UNIVERSAL_SDF)
    with pytest.raises(ValueError, match="single-DoF arm joints"):
        LoadReducedModel(str(tmp_path / "universal.sdf"))
    # Plant and controller models must describe the same coordinates.
    scenario = spatial.SpatialScenario(Scenario(), "free_floating", "pd_like")
    mixed = dataclasses.replace(scenario, plant_model="planar_free_flyer_actual.sdf",
                                base_joint="rpy")  # fmt: skip
    with pytest.raises(ValueError, match="same joints in the same order"):
        MakeClosedLoop(mixed)
    # A free-floating base at the roll-pitch-yaw singularity.
    singular = dataclasses.replace(scenario, base_pose0=[0, np.pi / 2, 0, 0, 0, 0])
    closed_loop = MakeClosedLoop(singular)
    with pytest.raises(ValueError, match="base pitch"):
        closed_loop.SetInitialConditions(closed_loop.diagram.CreateDefaultContext())


def _Link(name, mass=1.0):
    inertia = "".join(
        f"<{k}>{v}</{k}>"
        for k, v in (
            ("ixx", 0.1),
            ("iyy", 0.1),
            ("izz", 0.1),
            ("ixy", 0),
            ("ixz", 0),
            ("iyz", 0),
        )
    )
    return (f'<link name="{name}"><inertial><mass>{mass}</mass>'
            f"<inertia>{inertia}</inertia></inertial></link>")  # fmt: skip


_UNIVERSAL_SDF = f"""<?xml version="1.0"?>
<sdf version="1.7"><model name="universal_arm">
{_Link("base", 10.0)}{_Link("link")}
<joint name="shoulder" type="universal"><parent>base</parent><child>link</child>
<axis><xyz>1 0 0</xyz></axis><axis2><xyz>0 1 0</xyz></axis2></joint>
</model></sdf>
"""


def test_spatial_model_restricted_to_the_plane_is_its_planar_model():
    """The spatial benchmark with roll = pitch = 0 and its y-axis joints (2, 4,
    6) at zero moves in the horizontal plane under yaw and its z-axis joints
    (1, 3, 5, 7): over those coordinates, its free-flying M* and C* v (rpy
    base) equal those of the same SDF on a PlanarJoint base, an independent
    reduction (two base translations, not three; no rpy rate map)."""
    spatial_model = LoadReducedModel(
        SPATIAL_NOMINAL_SDF, mode="free_flying", base_joint="rpy"
    )
    planar_model = LoadReducedModel(SPATIAL_NOMINAL_SDF)  # PlanarJoint base
    assert planar_model.coordinate_names()[1:] == spatial_model.coordinate_names()[3:]
    in_plane = [2, 3, 5, 7, 9]  # yaw, joints 1, 3, 5, 7 in the rpy coordinates
    planar_in_plane = [0, 1, 3, 5, 7]  # base angle, joints 1, 3, 5, 7
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(5):
        q, v = np.zeros(10), np.zeros(10)
        q[in_plane] = rng.uniform(-np.pi, np.pi, 5)
        v[in_plane] = rng.uniform(-1.0, 1.0, 5)
        q_planar, v_planar = np.zeros(8), np.zeros(8)
        q_planar[planar_in_plane], v_planar[planar_in_plane] = q[in_plane], v[in_plane]
        M, bias = spatial_model.CalcMassMatrixAndBiasTerm(q, v)
        M_p, bias_p = planar_model.CalcMassMatrixAndBiasTerm(q_planar, v_planar)
        scale = np.abs(M_p).max()
        np.testing.assert_allclose(
            M[np.ix_(in_plane, in_plane)],
            M_p[np.ix_(planar_in_plane, planar_in_plane)],
            rtol=0, atol=1e-12 * scale,
        )  # fmt: skip
        np.testing.assert_allclose(
            bias[in_plane], bias_p[planar_in_plane], rtol=0, atol=1e-12 * scale
        )
        worst = max(worst, np.abs(M[np.ix_(in_plane, in_plane)]
                                  - M_p[np.ix_(planar_in_plane, planar_in_plane)]).max()
                    / scale)  # fmt: skip
    print(f"max relative |M* spatial - M* planar| over the plane: {worst:.2g}")
