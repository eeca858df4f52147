"""Past the observer's condition, a run whose leaves of the sliding set the
integration did not resolve is integrated again finer (diagrams/past_condition.py),
and within the condition nothing is."""

import dataclasses

import numpy as np
import pytest

from diagrams import past_condition
from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop, SimulationResult
from diagrams.scenario import Scenario
from studies.beyond.past_condition import DrawCase


def _Result(offset: float, t_end: float = 1.0) -> SimulationResult:
    t = np.linspace(0.0, t_end, 11)
    q = np.column_stack([np.sin(t), np.cos(t)]) + offset
    return SimulationResult(
        t=t, signals={"q": q, "v": 0.5 * q}, metrics={}, integrator={}, wall_seconds=1.0
    )


def test_the_run_difference_and_the_estimated_error():
    """The largest |q| or |v| difference, the coarse run interpolated on the
    fine one's samples; the error estimate with the square-root law."""
    coarse, fine = _Result(0.0), _Result(3e-4)
    fine.signals["v"] = fine.signals["v"] + np.array([0.0, 1e-3])
    assert past_condition.RunDifference(coarse, fine) == pytest.approx(1.15e-3)
    # A hundredth of the accuracy: the error is a tenth, difference 0.9 error.
    assert past_condition.EstimatedError(9e-4, 1e-5, 1e-7) == pytest.approx(1e-4)
    assert past_condition.AllowedError(1e-5, _Result(2.0)) == pytest.approx(1e-4 * 3.0)


class _Integrations:
    """simulate(accuracy) of a run whose error goes as sqrt(accuracy), with
    `unresolved(accuracy)` leaves left."""

    def __init__(self, unresolved, error=lambda accuracy: 0.3 * np.sqrt(accuracy)):
        self.unresolved, self.error, self.accuracies = unresolved, error, []

    def __call__(self, accuracy):
        self.accuracies.append(accuracy)
        leaves = tuple((0.1, 1) for _ in range(self.unresolved(accuracy)))
        return _Result(self.error(accuracy)), leaves


def test_a_run_with_no_unresolved_leave_left_is_the_result(capsys):
    simulate = _Integrations(lambda accuracy: 0)
    first = _Result(0.3 * np.sqrt(1e-5))
    result = past_condition.Refine(simulate, first, ((0.25, 2),), accuracy=1e-5)
    assert simulate.accuracies == pytest.approx([1e-7])
    report = result.metrics["past_condition_refinement"]
    assert report["resolved"] and report["accuracy"] == pytest.approx(1e-7)
    assert report["rounds"][0] == dict(
        accuracy=1e-5, unresolved_leaves=1, coordinates=[2], first_unresolved_time=0.25
    )
    assert result.wall_seconds == 2.0  # both integrations
    assert "integrated again at accuracy 1e-07" in capsys.readouterr().err


def test_refinement_goes_on_until_the_estimated_error_is_within_the_allowance():
    """Error 0.3 sqrt(accuracy): from 1e-5, the estimate at 1e-7 is 9.5e-5,
    within the 1e-4 allowed, though leaves are still unresolved there. An
    error that does not go down (each run 1e-3 off the one before) never gets
    within: the rounds go to the tightest accuracy, and warn."""
    simulate = _Integrations(lambda accuracy: 3)
    result = past_condition.Refine(
        simulate, _Result(0.3 * np.sqrt(1e-5)), ((0.1, 0),), accuracy=1e-5
    )
    report = result.metrics["past_condition_refinement"]
    assert simulate.accuracies == pytest.approx([1e-7]) and report["resolved"]
    expected = 0.3 * (np.sqrt(1e-5) - np.sqrt(1e-7)) / 9.0
    assert report["estimated_error"] == pytest.approx(expected)

    stuck = _Integrations(lambda accuracy: 3, error=lambda accuracy: 0.0)
    stuck.error = lambda accuracy: 1e-3 * len(stuck.accuracies)
    with pytest.warns(UserWarning, match="not resolved"):
        result = past_condition.Refine(stuck, _Result(0.0), ((0.1, 0),), accuracy=1e-5)
    tightest = past_condition.TIGHTEST_REFINED_ACCURACY
    assert stuck.accuracies == pytest.approx([1e-7, tightest])
    report = result.metrics["past_condition_refinement"]
    assert not report["resolved"] and report["accuracy"] == tightest


def test_a_drawn_case_past_the_condition_is_integrated_again_finer(capsys):
    """Planar case of seed 1 (a moving reference; coordinates 1 and 2 past the
    condition): its first leave that passes by the sliding set within the
    integrator's noise is at 0.032 s; over 0.1 s the run is integrated again at
    1e-7 and its own accuracy says so."""
    drawn = DrawCase(1, "planar", True)
    scenario = dataclasses.replace(drawn.scenario, duration=0.1)
    with pytest.warns(UserWarning, match="violates the observer's condition"):
        result = SimulateClosedLoop(MakeClosedLoop(scenario))
    report = result.metrics["past_condition_refinement"]
    first = report["rounds"][0]
    assert first["accuracy"] == 1e-5 and first["unresolved_leaves"] >= 1
    assert 0.03 < first["first_unresolved_time"] < 0.04
    assert report["resolved"] and report["accuracy"] == pytest.approx(1e-7)
    assert result.integrator["accuracy"] == pytest.approx(1e-7)
    assert "past the observer's condition" in capsys.readouterr().err


def test_within_the_condition_no_leave_is_unresolved():
    """Section 4's case 1 over its first second (observer arrivals and sliding):
    one integration, at the scenario's accuracy, nothing recorded."""
    closed_loop = MakeClosedLoop(Scenario(duration=1.0))
    result = SimulateClosedLoop(closed_loop)
    assert "past_condition_refinement" not in result.metrics
    assert result.integrator["accuracy"] == 1e-5


def test_without_refinement_the_unresolved_leaves_are_reported():
    simulate = _Integrations(lambda accuracy: 0)
    with pytest.warns(UserWarning, match="refine=False"):
        result = past_condition.Refine(
            simulate, _Result(0.0), ((0.1, 0),), accuracy=1e-5, refine=False
        )
    assert simulate.accuracies == []
    report = result.metrics["past_condition_refinement"]
    assert not report["resolved"] and report["accuracy"] == 1e-5
