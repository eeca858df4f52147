"""AddTrackingController: every controller between the user's own plant and
the user's own q_d(t) spline, by one call."""

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.trajectories import PiecewisePolynomial

from diagrams.composition import AddTrackingController, TrackingControllerPorts
from diagrams.controllers import ControllerGains, PdLike, Robust
from diagrams.scenario import PAPER_CASES, Scenario
from models import PLANAR_ACTUAL_SDF, PLANAR_NOMINAL_SDF
from systems.event_driven.isolation import WitnessIsolationStepLimit
from systems.event_driven.robust_loop import EventDrivenRobustLoop
from systems.free_flying_plant import AddFreeFlyingPlant
from systems.sampled_robust_controller import SampledRobustFixedTimeController

Q0, V0 = (np.array(x) for x in PAPER_CASES["case1"])
GOAL = np.array([0.5, 0.2, -0.3])
ZERO = np.zeros((3, 1))
ACCURACY = 1e-5


def _RestToRest(step: float = 0.5) -> PiecewisePolynomial:
    """A C2 cubic spline from Q0 (held on [0, step]) to GOAL (held on
    [4 step, 5 step]): through these samples with zero end velocities it is the
    uniform cubic B-spline of control points Q0, Q0, Q0, GOAL, GOAL, GOAL,
    constant on its first and last segments."""
    a, b = Q0, GOAL
    samples = np.column_stack([a, a, (5 * a + b) / 6, (a + 5 * b) / 6, b, b])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        step * np.arange(6), samples, ZERO, ZERO
    )


def _PlainCubic(duration: float = 2.5) -> PiecewisePolynomial:
    """One cubic segment Q0 -> GOAL at rest at both ends (a_d jumps at its end)."""
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        [0.0, duration], np.column_stack([Q0, GOAL]), ZERO, ZERO
    )


def _Run(q_d, *, end: float, nominal=PLANAR_NOMINAL_SDF, **controller):
    """The planar ACTUAL plant + `q_d` + the call, from case 1's (q0, v0),
    simulated to `end` (RK3 at ACCURACY); returns (ports, root context)."""
    builder = DiagramBuilder()
    plant = AddFreeFlyingPlant(builder, sdf_path=PLANAR_ACTUAL_SDF).plant
    ports = AddTrackingController(
        builder, plant=plant, desired=q_d, nominal=nominal, **controller
    )
    simulator = Simulator(builder.Build())
    config = SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=ACCURACY, max_step_size=0.1
    )
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    context.SetAccuracy(config.accuracy)
    ports.SetInitialState(context, q=Q0, v=V0)
    simulator.set_monitor(WitnessIsolationStepLimit(simulator))
    try:
        simulator.AdvanceTo(end)
    finally:
        simulator.clear_monitor()
    return ports, context


def _Eval(port, context):
    return port.Eval(port.get_system().GetMyContextFromRoot(context))


def test_exact_loop_tracks_a_users_spline_to_round_off():
    """The exact loop ends the move (2.5 s, then held) with every coordinate
    arrived and q - q_d at round-off (measured 6e-17 rad at 4 s)."""
    ports, context = _Run(_RestToRest(), end=4.0, controller="robust")
    assert isinstance(ports, TrackingControllerPorts)
    assert isinstance(ports.controller, EventDrivenRobustLoop)
    assert ports.variant == Robust()
    assert _Eval(ports.outputs["arrived"], context).all()
    q_d = _Eval(ports.desired.q_d, context)
    np.testing.assert_allclose(q_d, GOAL, rtol=0, atol=1e-15)
    # Held after the spline's end: the derivatives are exactly zero.
    for name in ("v_d", "a_d", "j_d"):
        assert not _Eval(getattr(ports.desired, name), context).any(), name
    error = np.abs(_Eval(ports.q, context) - q_d).max()
    print(f"exact loop: max |q - q_d| = {error:.2g} rad at 4 s")
    assert error <= 1e-12


def test_sampled_data_controller_tracks_a_plain_cubic():
    """The sampled-data controller (1 kHz) takes a cubic whose a_d jumps at its
    end. Its error floor is the discretization's: 2.0e-10 rad at 4 s here
    (5e-10 to 1e-9 rad at 4-6 s on the C2 spline, 8.3e-10 rad regulating case
    1 at 10 s); 1e-8 rad bounds it with margin, where a broken observer or law
    leaves the nominal model's error (PD-like alone: 4e-2 rad)."""
    ports, context = _Run(_PlainCubic(), end=4.0, controller="sampled_robust")
    assert isinstance(ports.controller, SampledRobustFixedTimeController)
    assert ports.acceleration_model is None and ports.desired.j_d is None
    error = np.abs(_Eval(ports.q, context) - GOAL).max()
    print(f"sampled-data: max |q - q_d| = {error:.2g} rad at 4 s")
    assert error < 1e-8


@pytest.mark.parametrize(
    "controller",
    [PdLike(), "sliding_mode"],
    ids=["pd_like", "sliding_mode"],
)
def test_pd_like_and_sliding_mode_converge_through_the_same_call(controller):
    """With the ACTUAL model as the nominal one (no model error, no
    disturbance) both laws converge to q_d: the PD-like (17) in fixed time
    (1.6e-8 rad at 4 s, the integrator's noise at its infinitely stiff
    arrival), the sliding mode exponentially in its boundary layer (5.5e-7 rad
    at 4 s); 1e-5 rad is far below the 0.04-0.07 rad the NOMINAL model's error
    leaves."""
    ports, context = _Run(
        _RestToRest(), end=4.0, nominal=PLANAR_ACTUAL_SDF, controller=controller,
        gains=ControllerGains.FromScenario(Scenario()),
    )  # fmt: skip
    error = np.abs(_Eval(ports.q, context) - GOAL).max()
    assert error < 1e-5


def _Builder():
    builder = DiagramBuilder()
    return builder, AddFreeFlyingPlant(builder, sdf_path=PLANAR_ACTUAL_SDF).plant


def test_refuses_a_linear_spline_for_a_controller_needing_a_d():
    builder, plant = _Builder()
    q_d = PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0, 2.0], np.column_stack([Q0, GOAL, GOAL])
    )
    with pytest.raises(
        ValueError,
        match=r"PD-like controller \(17\).*up to 2 \(v_d, a_d\).*derivative 1 "
        r"\(v_d\).*jumps by 0\.7 at the break t = 1 s.*degree 1 is too low",
    ):
        AddTrackingController(
            builder, plant=plant, desired=q_d, controller="pd_like",
            nominal=PLANAR_NOMINAL_SDF,
        )  # fmt: skip
    assert len(builder.GetSystems()) == 1  # nothing added on refusal


def test_exact_loop_refuses_a_jump_of_a_d():
    """A C1 cubic Hermite spline (a_d jumps at its interior break), and a cubic
    whose a_d jumps to the hold at its end: fine for the sampled-data
    controller, refused by the exact loop, which needs a_d continuous."""
    builder, plant = _Builder()
    middle = (Q0 + GOAL) / 2
    hermite = PiecewisePolynomial.CubicHermite(
        [0.0, 1.0, 2.0], np.column_stack([Q0, middle, GOAL]),
        np.column_stack([np.zeros(3), GOAL - Q0, np.zeros(3)]),
    )  # fmt: skip
    for q_d, where in (
        (hermite, r"at the break t = 1 s"),
        (_PlainCubic(), r"at its end time t = 2\.5 s"),
    ):
        with pytest.raises(
            ValueError,
            match=r"exact event-driven robust loop.*derivative 2 \(a_d\) of the "
            r"given PiecewisePolynomial jumps by [0-9.e+-]+ " + where,
        ):
            AddTrackingController(
                builder, plant=plant, desired=q_d, controller="robust",
                nominal=PLANAR_NOMINAL_SDF,
            )  # fmt: skip
    assert len(builder.GetSystems()) == 1
    # The sampled-data controller takes both.
    AddTrackingController(
        builder, plant=plant, desired=hermite, controller="sampled_robust",
        nominal=PLANAR_NOMINAL_SDF,
    )  # fmt: skip


def test_refuses_bad_arguments():
    builder, plant = _Builder()
    common = dict(plant=plant, nominal=PLANAR_NOMINAL_SDF)
    with pytest.raises(ValueError, match=r"desired is a 2 x 1 trajectory.*3 x 1"):
        AddTrackingController(
            builder, desired=PiecewisePolynomial(np.zeros((2, 1))),
            controller="pd_like", **common,
        )  # fmt: skip
    with pytest.raises(ValueError, match=r"controller 'pid' is not one of the"):
        AddTrackingController(builder, desired=_RestToRest(), controller="pid",
                              **common)  # fmt: skip
    with pytest.raises(TypeError, match=r"controller=3 is neither a controller"):
        AddTrackingController(builder, desired=_RestToRest(), controller=3,
                              **common)  # fmt: skip
    with pytest.raises(TypeError, match=r"gains must be of type ControllerGains"):
        AddTrackingController(
            builder, desired=_RestToRest(), controller="pd_like",
            gains=Scenario().fixed_time_pd, **common,
        )  # fmt: skip
    with pytest.raises(TypeError, match=r"its j_d is NoneType"):
        AddTrackingController(
            builder, desired={"q_d": plant.get_state_output_port()} | {
                n: plant.get_state_output_port() for n in ("v_d", "a_d")},
            controller="robust", **common,
        )  # fmt: skip
    assert len(builder.GetSystems()) == 1


def test_own_source_ports_disturbance_and_name():
    """`desired` as the user's own ports, an external torque d added to the
    controller's (and given to the exact loop's plant model), names prefixed."""
    builder, plant = _Builder()
    zero = np.zeros(3)
    d = np.array([0.1, -0.2, 0.3])
    source = {name: builder.AddSystem(ConstantVectorSource(x)).get_output_port()
              for name, x in (("q_d", GOAL), ("v_d", zero), ("a_d", zero),
                              ("j_d", zero), ("d", d), ("d_rate", zero))}  # fmt: skip
    ports = AddTrackingController(
        builder, plant=plant, desired=source, controller="robust",
        nominal=PLANAR_NOMINAL_SDF, disturbance=(source["d"], source["d_rate"]),
        name="arm",
    )  # fmt: skip
    assert ports.desired_source is None and ports.desired.q_d is source["q_d"]
    diagram = builder.Build()
    names = {system.get_name() for system in diagram.GetSystems()}
    added = ("event_driven_robust_loop", "plant_acceleration_model",
             "applied_torque", "reduced_vdot", "generalized_force_map")  # fmt: skip
    for name in added:
        assert f"arm_{name}" in names, name
    context = diagram.CreateDefaultContext()
    ports.SetInitialState(context, q=Q0, v=V0)
    np.testing.assert_array_equal(
        _Eval(ports.acceleration_model.get_d_input_port(), context), d
    )
    plant_context = plant.GetMyContextFromRoot(context)
    applied = plant.get_applied_generalized_force_input_port().Eval(plant_context)
    x = plant.GetPositionsAndVelocities(plant_context)
    expected = ports.reduced.GeneralizedForcesFromTorque(
        x, _Eval(ports.tau, context) + d
    )
    np.testing.assert_allclose(applied, expected, rtol=0, atol=1e-12)
    # The observer starts at vhat_e = v - v_d, deltahat = 0.
    np.testing.assert_array_equal(_Eval(ports.outputs["vhat_e"], context), V0)
