"""AddFreeFlyerController: a controller wired to a plant in the user's own builder."""

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Gain

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.composition import AddFreeFlyerController, FreeFlyerControllerPorts
from diagrams.scenario import PAPER_CASES, ExternalDisturbance, PdLike, Scenario
from models import (
    PLANAR_ACTUAL_SDF,
    PLANAR_NOMINAL_SDF,
    SPATIAL_ACTUAL_SDF,
    SPATIAL_NOMINAL_SDF,
)
from systems.event_driven.robust_loop import EventDrivenRobustLoop
from systems.fixed_time_laws import FixedTimeObserverParameters, FixedTimePDParameters
from systems.free_flying_plant import AddFreeFlyingPlant
from systems.reduced_dynamics import ReducedDynamics
from systems.reduced_model_factory import LoadReducedModel, MakeReducedModel
from systems.sampled_robust_controller import SampledRobustFixedTimeController
from systems.tracking_controllers import FixedTimePDController, SlidingModeController
from systems.tracking_metrics import TrackingMetrics

Q0, V0 = (np.array(x) for x in PAPER_CASES["case1"])


@pytest.fixture(scope="module")
def nominal():
    return ReducedDynamics.FromSdf(PLANAR_NOMINAL_SDF)


def _compose(controller, *, desired=True, **kwargs):
    builder = DiagramBuilder()
    plant = AddFreeFlyingPlant(builder, sdf_path=PLANAR_ACTUAL_SDF).plant
    ports = AddFreeFlyerController(
        builder, plant=plant, controller=controller, **kwargs
    )
    if desired:
        for name in ("q_d", "v_d", "a_d"):
            zero = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
            builder.Connect(zero.get_output_port(), getattr(ports, name))
    return builder, plant, ports


@pytest.mark.slow
def test_sampled_controller_converges_in_a_users_diagram(nominal):
    controller = SampledRobustFixedTimeController(
        nominal=nominal,
        pd_parameters=FixedTimePDParameters(),
        observer_parameters=FixedTimeObserverParameters(),
    )
    builder, plant, ports = _compose(controller)
    assert isinstance(ports, FreeFlyerControllerPorts)
    assert ports.tau.get_name() == "tau_c" and ports.external_torque is None
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(Scenario().simulator_config, simulator)
    context = simulator.get_mutable_context()
    ports.reduced.SetReducedState(plant.GetMyMutableContextFromRoot(context), Q0, V0)
    controller.SetInitialEstimate(
        controller.GetMyMutableContextFromRoot(context),
        vhat_e=V0,
        deltahat=np.zeros(3),
    )
    simulator.AdvanceTo(10.0)
    q, _ = ports.reduced.GetReducedState(plant.GetMyContextFromRoot(context))
    assert np.max(np.abs(q)) < 1e-6
    q_port = ports.q.Eval(ports.reduced_q_v.GetMyContextFromRoot(context))
    np.testing.assert_array_equal(q_port, q)


def test_composed_pd_controller_matches_the_closed_loop(nominal):
    scenario = Scenario(
        controller=PdLike(), disturbance=ExternalDisturbance(enabled=False)
    )
    reference = SimulateClosedLoop(MakeClosedLoop(scenario), duration=2.0)
    controller = FixedTimePDController(
        nominal=nominal, parameters=scenario.fixed_time_pd
    )
    builder, plant, ports = _compose(controller, external_torque=True)
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(zero.get_output_port(), ports.external_torque)
    # The closed loop integrates IAE/ITAE too; with the same continuous states the
    # error-controlled steps are the same (without them: 2e-7 apart).
    metrics = builder.AddSystem(TrackingMetrics(size=3))
    for name in ("q", "v"):
        builder.Connect(getattr(ports, name), metrics.GetInputPort(name))
    for name in ("q_d", "v_d"):
        builder.Connect(zero.get_output_port(), metrics.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    ports.reduced.SetReducedState(plant.GetMyMutableContextFromRoot(context), Q0, V0)
    simulator.AdvanceTo(2.0)
    q, v = ports.reduced.GetReducedState(plant.GetMyContextFromRoot(context))
    np.testing.assert_allclose(q, reference["q"][-1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, reference["v"][-1], rtol=0, atol=1e-9)


def test_desired_keyword_connects_a_sources_ports(nominal):
    builder = DiagramBuilder()
    plant = AddFreeFlyingPlant(builder, sdf_path=PLANAR_ACTUAL_SDF).plant
    sources = [
        builder.AddSystem(ConstantVectorSource(np.full(3, value)))
        for value in (0.1, 0.0, 0.0)
    ]
    controller = builder.AddSystem(
        SlidingModeController(nominal=nominal, parameters=Scenario().sliding_mode)
    )  # already in the builder: not added twice
    ports = AddFreeFlyerController(
        builder,
        plant=plant,
        controller=controller,
        desired=[s.get_output_port() for s in sources],
        name="arm",
    )
    diagram = builder.Build()
    names = {system.get_name() for system in diagram.GetSystems()}
    for name in ("reduced_state", "reduced_q_v", "generalized_force_map"):
        assert f"arm_{name}" in names
    context = diagram.CreateDefaultContext()
    ports.reduced.SetReducedState(plant.GetMyMutableContextFromRoot(context), Q0, V0)
    q_d = ports.q_d.Eval(controller.GetMyContextFromRoot(context))
    np.testing.assert_array_equal(q_d, np.full(3, 0.1))


def test_refuses_a_system_without_the_ports():
    builder = DiagramBuilder()
    plant = AddFreeFlyingPlant(builder, sdf_path=PLANAR_ACTUAL_SDF).plant
    with pytest.raises(ValueError, match=r"no input port\(s\) \['q', 'v', 'q_d'"):
        AddFreeFlyerController(builder, plant=plant, controller=Gain(1.0, 3))
    with pytest.raises(TypeError, match="controller"):
        AddFreeFlyerController(builder, plant=plant, controller="pd")
    assert len(builder.GetSystems()) == 1  # nothing added on refusal


def test_refuses_the_event_driven_controller(nominal):
    controller = EventDrivenRobustLoop(
        nominal=nominal,
        pd_parameters=FixedTimePDParameters(),
        observer_parameters=FixedTimeObserverParameters(),
    )
    builder = DiagramBuilder()
    plant = AddFreeFlyingPlant(builder, sdf_path=PLANAR_ACTUAL_SDF).plant
    with pytest.raises(
        ValueError, match=r"acceleration model.*AddTrackingController\(builder"
    ):
        AddFreeFlyerController(builder, plant=plant, controller=controller)


def test_refuses_a_force_input_already_connected(nominal):
    controller = FixedTimePDController(
        nominal=nominal, parameters=FixedTimePDParameters()
    )
    builder, plant, _ = _compose(controller)
    other = FixedTimePDController(nominal=nominal, parameters=FixedTimePDParameters())
    with pytest.raises(ValueError, match="already connected"):
        AddFreeFlyerController(builder, plant=plant, controller=other)


@pytest.mark.slow
@pytest.mark.parametrize("mode, n", [("free_floating", 7), ("free_flying", 10)])
def test_sampled_controller_on_a_spatial_robot_in_a_users_diagram(mode, n):
    """The spatial benchmark in the user's own builder, in either mode: the
    sampled-data robust controller on the NOMINAL model regulates the ACTUAL
    plant to a constant configuration (no external disturbance: the model
    error alone is the lumped disturbance) in fixed time, and the base's
    momentum stays what the mode says."""
    nominal = LoadReducedModel(SPATIAL_NOMINAL_SDF, mode=mode, base_joint="rpy")
    controller = SampledRobustFixedTimeController(
        nominal=nominal,
        pd_parameters=FixedTimePDParameters(),
        observer_parameters=FixedTimeObserverParameters(),
    )
    builder = DiagramBuilder()
    plant = AddFreeFlyingPlant(
        builder, model_path=SPATIAL_ACTUAL_SDF, base_joint_type="rpy"
    ).plant
    reduced = MakeReducedModel(plant, mode=mode)
    goal = np.resize([0.3, -0.2, 0.5], n)
    sources = [goal, np.zeros(n), np.zeros(n)]
    desired = [builder.AddSystem(ConstantVectorSource(x)).get_output_port()
               for x in sources]  # fmt: skip
    ports = AddFreeFlyerController(
        builder, plant=plant, controller=controller, reduced=reduced, desired=desired
    )
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(Scenario().simulator_config, simulator)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    v0 = np.resize([0.04, 0.02, -0.03], n)
    plant.SetPositionsAndVelocities(
        plant_context, reduced.PlantStateFromReducedState(np.zeros(n), v0)
    )
    controller.SetInitialEstimate(
        controller.GetMyMutableContextFromRoot(context), vhat_e=v0,
        deltahat=np.zeros(n),
    )  # fmt: skip
    simulator.AdvanceTo(9.0)
    x = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(context))
    q, v = reduced.ReducedStateFromPlantState(x)
    print(f"{mode}: max |q - goal| = {np.abs(q - goal).max():.2g} rad at 9 s")
    assert np.abs(q - goal).max() < 1e-6
    assert np.abs(v).max() < 1e-5
    momentum = plant.CalcSpatialMomentumInWorldAboutPoint(
        plant.GetMyContextFromRoot(context),
        plant.CalcCenterOfMassPositionInWorld(plant.GetMyContextFromRoot(context)),
    )
    # Conserved up to the integrator's error (accuracy 1e-5 over 9 s): relative
    # to the total mass times the initial joint rates (and 1 m, angular).
    scale = plant.CalcTotalMass(plant.GetMyContextFromRoot(context)) * 0.04
    assert np.abs(momentum.translational()).max() < 1e-8 * scale
    if mode == "free_floating":
        assert np.abs(momentum.rotational()).max() < 1e-8 * scale
    q_port = ports.q.Eval(ports.q.get_system().GetMyContextFromRoot(context))
    np.testing.assert_array_equal(q_port, q)
