"""The closed-loop diagram: construction, scenarios, and closed-loop claims on
simulated trajectories."""

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig

from diagrams.analysis import AnalyzeRun
from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.controllers import AddController, ControllerGains
from diagrams.scenario import (
    CONTROLLER_NAMES,
    PAPER_CONTROLLERS,
    ControllerFromName,
    DesiredTrajectory,
    DumpScenario,
    ExternalDisturbance,
    LoadScenario,
    PdLike,
    Robust,
    RobustContinuous,
    SampledRobust,
    Scenario,
    SlidingMode,
)
from systems.event_driven.robust_loop import EventDrivenRobustLoop
from systems.robust_controller import RobustFixedTimeController
from systems.tracking_controllers import FixedTimePDController, SlidingModeController


def _config(accuracy=1e-6):
    return SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=accuracy, max_step_size=0.1
    )


@pytest.mark.parametrize(
    "controller, kind",
    [
        ("robust", EventDrivenRobustLoop),
        ("robust_continuous", RobustFixedTimeController),
        ("pd_like", FixedTimePDController),
        ("sliding_mode", SlidingModeController),
    ],
)
def test_the_diagram_builds_for_every_controller(controller, kind):
    closed_loop = MakeClosedLoop(Scenario(controller=ControllerFromName(controller)))
    assert isinstance(closed_loop.controller, kind)
    assert closed_loop.diagram.get_name() == f"closed_loop_{controller}"
    assert closed_loop.plant.time_step() == 0.0
    expected = {"q", "v", "q_d", "v_d", "tau", "d", "delta", "base_pose"}
    if controller in ("robust", "robust_continuous"):
        expected |= {"deltahat", "vhat_e"}
        if controller == "robust":
            expected |= {"observer_sliding", "arrived", "observer_condition"}
    assert set(closed_loop.loggers) == expected
    context = closed_loop.diagram.CreateDefaultContext()
    closed_loop.SetInitialConditions(context)
    q, v = closed_loop.actual.GetReducedState(
        closed_loop.plant.GetMyContextFromRoot(context)
    )
    np.testing.assert_array_equal(q, [0.2, -0.3, 0.4])
    np.testing.assert_array_equal(v, [0.04, 0.02, -0.03])
    plant_context = closed_loop.plant.GetMyContextFromRoot(context)
    np.testing.assert_allclose(
        closed_loop.plant.CalcCenterOfMassTranslationalVelocityInWorld(plant_context),
        0.0,
        atol=1e-15,
    )


def test_bad_scenarios_fail_with_a_clear_message():
    with pytest.raises(TypeError, match="Scenario.controller='lqr' is a name"):
        Scenario(controller="lqr")
    with pytest.raises(TypeError, match="Scenario.controller must be one of"):
        Scenario(controller=None)
    with pytest.raises(ValueError, match="controller 'lqr' is not one of the"):
        ControllerFromName("lqr")
    with pytest.raises(ValueError, match="q0 has 3 entries but v0 has 2"):
        Scenario(v0=[0.0, 0.0])
    with pytest.raises(ValueError, match=r"Scenario.q0 has 2 entries; the controller"):
        MakeClosedLoop(Scenario(q0=[0.1, 0.2], v0=[0.0, 0.0]))
    with pytest.raises(ValueError, match="disturbance has 2 components"):
        MakeClosedLoop(
            Scenario(
                disturbance=ExternalDisturbance(
                    amplitude=[1, 1], frequency=[1, 1], offset=[0, 0]
                )
            )
        )
    with pytest.raises(ValueError, match="must have the same length"):
        DesiredTrajectory(offset=[0, 0, 0], amplitude=[1])
    with pytest.raises(FileNotFoundError, match="no_such_model.sdf"):
        MakeClosedLoop(Scenario(plant_model="no_such_model.sdf"))
    with pytest.raises(ValueError, match="duration=-1.0 must be a finite number > 0"):
        Scenario(duration=-1.0)
    with pytest.raises(ValueError, match="duration=0.0 must be a finite number > 0"):
        Scenario(duration=0.0)
    with pytest.raises(ValueError, match="logging_period=-0.1 must be a finite number"):
        Scenario(logging_period=-0.1)
    with pytest.raises(TypeError, match="Robust.event_driven must be of type"):
        Scenario(controller=Robust(event_driven=None))
    with pytest.raises(TypeError, match="Scenario.simulator_config must be of type"):
        Scenario(simulator_config=None)
    with pytest.raises(ValueError, match="sampling_period='a' must be a finite number"):
        Scenario(controller=SampledRobust(sampling_period="a"))
    with pytest.raises(ValueError, match="duration=-2.0 must be a finite number of"):
        SimulateClosedLoop(MakeClosedLoop(Scenario()), duration=-2.0)


def test_scenario_yaml_round_trip_and_validation(tmp_path):
    scenario = Scenario(controller=SlidingMode(), q0=[0.1, 0.2, 0.3], duration=5.0)
    path = tmp_path / "scenario.yaml"
    path.write_text(DumpScenario(scenario))
    loaded = LoadScenario(filename=str(path))
    assert DumpScenario(loaded) == DumpScenario(scenario)
    assert loaded.controller == SlidingMode() and loaded.q0 == [0.1, 0.2, 0.3]
    partial = LoadScenario(
        data="controller: !PdLike {}\nfixed_time_pd: {alpha1: 0.5}\n"
    )
    assert partial.controller == PdLike()
    assert partial.fixed_time_pd.Exponents()[1] == pytest.approx(2 / 3)
    assert partial.q0 == [0.2, -0.3, 0.4]
    with pytest.raises(RuntimeError, match="unknown"):
        LoadScenario(data="no_such_field: 1\n")
    # Values from YAML are validated like constructor arguments.
    with pytest.raises(ValueError, match=r"k1=-0.4 must be a finite number > 0"):
        LoadScenario(data="fixed_time_pd: {k1: -0.4}\n")
    with pytest.raises(ValueError, match="controller 'pid' is not one of"):
        LoadScenario(data="controller: pid\n")
    assert CONTROLLER_NAMES == (
        "robust", "robust_continuous", "sampled_robust", "bounded_robust", "pd_like",
        "sliding_mode", "sampled_sliding_mode",
    )  # fmt: skip


def test_pd_like_without_uncertainty_or_disturbance_converges():
    """Nominal = actual and d = 0: (18) holds exactly and the PD-like law drives
    the error to zero in fixed time."""
    scenario = Scenario(
        controller=PdLike(),
        plant_model="planar_free_flyer_nominal.sdf",
        disturbance=ExternalDisturbance(enabled=False),
        duration=13.0,
        # Tighter accuracies resolve the stiff arrival at zero (nothing switches
        # this law to its arrived mode) at a growing cost; 1e-4 rad needs no more.
        simulator_config=_config(1e-5),
    )
    result = SimulateClosedLoop(MakeClosedLoop(scenario))
    q_e = np.abs(result["q"])
    assert q_e[0].max() > 0.3
    assert q_e[result.t >= 12.0].max() < 1e-4
    # Without uncertainty the lumped disturbance is zero.
    assert np.abs(result["delta"]).max() < 1e-9


def test_pd_like_tracks_a_sinusoidal_reference_without_uncertainty():
    scenario = Scenario(
        controller=PdLike(),
        plant_model="planar_free_flyer_nominal.sdf",
        disturbance=ExternalDisturbance(enabled=False),
        desired=DesiredTrajectory(
            offset=[0.1, -0.2, 0.0],
            amplitude=[0.2, 0.1, 0.3],
            frequency=[0.5, 0.7, 0.3],
            phase=[0.0, 1.0, 2.0],
        ),
        duration=16.0,
        simulator_config=_config(1e-5),
    )
    result = SimulateClosedLoop(MakeClosedLoop(scenario))
    error = np.abs(result["q"] - result["q_d"])
    assert error[0].max() > 0.1
    assert error[result.t >= 12.0].max() < 1e-4


@pytest.fixture(scope="module")
def paper_comparison():
    """Section 4.1: case 1, the paper's uncertainty and d(t), 30 s."""
    return {
        controller: SimulateClosedLoop(
            MakeClosedLoop(
                Scenario(
                    controller=ControllerFromName(controller),
                    simulator_config=_config(),
                )
            )
        )
        for controller in PAPER_CONTROLLERS
    }


@pytest.mark.slow
@pytest.mark.xdist_group("paper_comparison")
def test_robust_controller_ends_far_more_accurate_than_the_others(paper_comparison):
    final = {c: np.abs(r["q"][r.t >= 25.0]).max() for c, r in paper_comparison.items()}
    # The others keep a steady-state error of the order of 1e-3 rad ...
    assert final["pd_like"] > 1e-4
    assert final["sliding_mode"] > 1e-4
    # ... while the robust controller's error is zero to numerical precision.
    assert final["robust"] < 1e-12
    assert final["robust"] < 1e-6 * min(final["pd_like"], final["sliding_mode"])


@pytest.mark.slow
@pytest.mark.xdist_group("paper_comparison")
def test_observer_estimates_the_lumped_disturbance_the_plant_realises(paper_comparison):
    """The monitor computes delta from the Drake plant's own accelerations; once
    the observer slides its estimate equals that delta to round-off."""
    result = paper_comparison["robust"]
    sliding = result["observer_sliding"].all(axis=1)
    assert sliding[result.t >= 1.0].all()
    error = np.abs(result["deltahat"] - result["delta"])
    assert error[0].max() > 0.05
    assert error[sliding].max() < 1e-12
    # Sliding also means vhat_e = v_e.
    np.testing.assert_allclose(result["vhat_e"][sliding], result["v"][sliding], atol=0)


@pytest.mark.slow
@pytest.mark.xdist_group("paper_comparison")
def test_robust_errors_arrive_at_zero_and_stay(paper_comparison):
    result = paper_comparison["robust"]
    q_e, v_e = np.abs(result["q"]), np.abs(result["v"])
    settled = result.t >= 10.0
    assert result["arrived"][settled].all()
    assert q_e[settled].max() < 1e-12
    assert v_e[settled].max() < 1e-12
    assert q_e[0].max() > 0.3


@pytest.mark.slow
def test_raw_integration_agrees_with_the_event_driven_one():
    """The plain right-hand side, left to the integrator, approaches the
    event-driven solution (slowly: 0.3 s already needs ~3000 steps)."""
    results = {
        controller: SimulateClosedLoop(
            MakeClosedLoop(
                Scenario(
                    controller=ControllerFromName(controller),
                    duration=0.3,
                    simulator_config=_config(
                        1e-3 if controller == "robust_continuous" else 1e-7
                    ),
                )
            )
        )
        for controller in ("robust_continuous", "robust")
    }
    raw, exact = results["robust_continuous"], results["robust"]
    np.testing.assert_allclose(raw["q"][-1], exact["q"][-1], atol=1e-4)
    np.testing.assert_allclose(raw["v"][-1], exact["v"][-1], atol=1e-3)
    assert np.abs(raw["q"][-1] - raw["q"][0]).max() > 1e-3


def test_the_committed_paper_scenario_is_the_default():
    from pathlib import Path

    import studies

    path = Path(studies.__file__).parent / "paper.yaml"
    assert DumpScenario(LoadScenario(filename=str(path))) == DumpScenario(Scenario())


@pytest.mark.parametrize(
    "variant, builder",
    [
        (Robust(), "AddRobustController"),
        (RobustContinuous(), "AddRobustContinuousController"),
        (SampledRobust(), "AddSampledRobustController"),
        (PdLike(), "AddPdLikeController"),
        (SlidingMode(), "AddSlidingModeController"),
    ],
)
def test_each_variant_has_its_name_and_its_named_builder(variant, builder):
    assert ControllerFromName(variant.name) == variant
    assert AddController.dispatch(type(variant)).__name__ == builder
    assert CONTROLLER_NAMES.count(variant.name) == 1
    assert variant.has_observer == isinstance(
        variant, Robust | RobustContinuous | SampledRobust
    )


def test_the_controller_builder_dispatches_on_the_variant_type():
    from pydrake.systems.framework import DiagramBuilder

    with pytest.raises(TypeError, match="no controller for a str"):
        AddController("robust", DiagramBuilder(), None, ControllerGains())


def test_the_metrics_are_an_analysis_of_the_logs_alone():
    """AnalyzeRun of the returned logs and integrals gives the reported metrics
    again, without simulating; without integrals it omits IAE/ITAE."""
    result = SimulateClosedLoop(
        MakeClosedLoop(Scenario(duration=0.5, simulator_config=_config()))
    )
    again = AnalyzeRun(result.t, result.signals, result.integrals)
    assert again == result.metrics
    assert "observer_condition_violations" in again
    logs_only = AnalyzeRun(result.t, result.signals)
    assert "iae_q" not in logs_only
    assert logs_only["max_abs_tau"] == result.metrics["max_abs_tau"]


def test_the_metrics_name_the_coordinates_the_bounded_controller_reported():
    """Hand-made logs of four samples on three coordinates: a coordinate is
    named once its flag is raised at any sample (the logged flags are 0/1
    floats), and the metrics are absent where the flags were not logged."""
    t = np.arange(4) * 0.1
    zeros = np.zeros((4, 3))
    signals = {"q": zeros, "q_d": zeros, "v": zeros, "v_d": zeros, "tau": zeros}
    exceeded, stuck = zeros.copy(), zeros.copy()
    exceeded[2, 0], exceeded[1, 2], stuck[3, 1] = 1.0, 1.0, 1.0
    metrics = AnalyzeRun(t, signals | {"authority_exceeded": exceeded, "stuck": stuck})
    assert metrics["authority_exceeded_coordinates"] == [0, 2]
    assert metrics["stuck_coordinates"] == [1]
    assert "stuck_coordinates" not in AnalyzeRun(t, signals)
