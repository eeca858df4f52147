"""The closed-loop settling study (studies.beyond.settling.closed_loop): its task
function against docs/section4.md's case 1, the far observer start, the task list and
the summary."""

import numpy as np
import pytest

from diagrams.scenario import PAPER_CASES
from studies.beyond.settling import closed_loop as study
from studies.beyond.settling.closed_loop_report import (
    MarkdownTable,
    SummarizeClosedLoop,
)

CASE1 = [*PAPER_CASES["case1"][0], *PAPER_CASES["case1"][1]]


@pytest.fixture(scope="module")
def case1():
    return study.ClosedLoopRun(model="planar", error=CASE1, duration=30.0)


@pytest.mark.xdist_group("case1")
def test_case1_settling_time_matches_the_readme(case1):
    # docs/section4.md, the settling times: case 1, 7.038 s to 1e-4.
    assert case1["settling_time_1e-4"] == pytest.approx(7.038, abs=1e-3)
    assert case1["settling_time_1e-3"] == pytest.approx(6.611, abs=1e-3)
    assert case1["settled"] and case1["final_abs_q_error"] < 1e-15
    # The exact arrival needs |q_e| within the arrival band (far below 1e-4 rad),
    # so it comes after the threshold settling time, within one step's bracket.
    assert case1["arrival_bands"][0] < 1e-4
    assert case1["arrival_time_lower"] < case1["arrival_time"]
    assert case1["settling_time_1e-4"] < case1["arrival_time"] < 8.0
    # docs/exact_integration.md: the observer's third coordinate slides from
    # 34.85 ms; two leave
    # sliding briefly at 0.116 s (the observer's condition fails), so it has
    # converged for good only after that exit. The logs resolve the entry (the
    # step after an isolated event is short, systems/event_driven/isolation.py).
    assert case1["observer_first_entry"] == pytest.approx(0.03485, abs=2e-5)
    assert 0.116 < case1["observer_time"] < 0.125
    assert case1["observer_time_threshold"] <= case1["observer_time"] + 1e-12
    assert case1["settling_minus_observer"] == pytest.approx(
        case1["settling_time_1e-4"] - case1["observer_time"]
    )
    assert case1["deltahat0"] == [0.0, 0.0, 0.0]
    assert np.allclose(case1["vhat_tilde0"], 0.0, atol=1e-15)


@pytest.mark.xdist_group("case1")
def test_planar_disturbance_size_is_case1_lumped_disturbance(case1):
    assert case1["max_abs_delta"] == pytest.approx(
        list(study.PLANAR_DISTURBANCE_SIZE), rel=1e-3
    )


def test_far_start_begins_at_the_given_estimate():
    result = study.ClosedLoopRun(
        model="planar", error=CASE1, deltahat_factor=-100.0, vhat_offset=1.0,
        duration=0.01, start="far_m100",
    )  # fmt: skip
    expected = -100.0 * np.asarray(study.PLANAR_DISTURBANCE_SIZE)
    assert np.allclose(result["deltahat0"], expected, rtol=0, atol=1e-12)
    assert np.allclose(result["vhat_tilde0"], 1.0, rtol=0, atol=1e-12)
    assert result["start"] == "far_m100"
    # 0.01 s is far too short to settle: flagged, not a number.
    assert not result["settled"] and result["settling_time_1e-4"] is None


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="6 finite numbers"):
        study.ClosedLoopRun(model="planar", error=[0.1, 0.2], duration=0.01)
    with pytest.raises(ValueError, match="planar model only"):
        study.ClosedLoopRun(
            model="free_floating", error=[0.0] * 14, deltahat_factor=10.0
        )


@pytest.mark.parametrize("quick", [True, False])
def test_task_lists_are_unique_and_deterministic(quick):
    tasks = study.ClosedLoopTasks(quick=quick)
    again = study.ClosedLoopTasks(quick=quick)
    assert tasks == again
    keys = [task.key for task in tasks]
    assert len(set(keys)) == len(keys)
    for task in tasks:
        arguments = task.arguments
        assert np.linalg.norm(arguments["error"]) == pytest.approx(
            arguments["radius"], rel=1e-12
        )
    if not quick:
        radii = sorted({t.arguments["radius"] for t in tasks})
        assert radii[0] == pytest.approx(1e-2) and radii[-1] == pytest.approx(1e2)
        assert all(
            b / a <= 10**0.5 + 1e-9 for a, b in zip(radii[:-1], radii[1:], strict=True)
        )


def test_random_directions_depend_on_their_name_only():
    first = study.Directions("planar", 3)
    assert first == study.Directions("planar", 3)
    assert len(first) == 12 + 4 + study.RANDOM_DIRECTIONS
    for vector in first.values():
        assert np.linalg.norm(vector) == pytest.approx(1.0)
    assert first["rand0"] != first["rand1"]


def _Record(start, radius, direction, T, t_obs, arrival=None, status="ok"):
    result = {
        "model": "planar", "start": start, "radius": radius,
        "direction": direction, "duration": 40.0, "settled": T is not None,
        "settling_time_1e-4": T, "arrival_time": arrival if T is not None else None,
        "observer_time": t_obs, "observer_time_threshold": t_obs,
        "settling_minus_observer": None if T is None else T - t_obs,
        "max_abs_tau": 10.0 * radius, "steps": 100, "wall_seconds": 1.0,
    }  # fmt: skip
    if result["arrival_time"] is None and T is not None:
        result["arrival_time"] = T + 0.3
    return {"status": status, "result": result if status == "ok" else None}


def test_summary_maxima_on_synthetic_records():
    records = {
        "a": _Record("paper", 0.1, "x", 5.0, 0.1),
        "b": _Record("paper", 0.1, "y", 6.0, 0.2),
        "c": _Record("paper", 1.0, "x", 8.0, 0.3),
        "d": _Record("far_p10", 1.0, "x", 9.5, 1.0),
        "e": _Record("paper", 1.0, "y", 0.0, 0.0, status="failed"),
    }
    summary = SummarizeClosedLoop(records, t1=2.0, t2=9.0)
    assert summary["failed"] == ["e"] and summary["runs"] == 4
    assert summary["maxima"]["T"] == 9.5
    assert summary["maxima"]["t_obs"] == 1.0
    assert summary["maxima"]["T_minus_t_obs"] == pytest.approx(8.5)
    paper = summary["groups"]["planar/paper"]["per_radius"]
    assert [row["settling_time_1e-4"]["value"] for row in paper] == [6.0, 8.0]
    assert paper[0]["settling_time_1e-4"]["key"] == "b"
    # The far start at (1.0, x) against the paper start there: 1.5 s later, the
    # observer 0.7 s later.
    (delay,) = summary["far_start_delays"]
    assert delay["settling_delay"] == pytest.approx(1.5)
    assert delay["observer_delay"] == pytest.approx(0.7)
    theorem = summary["theorem3"]
    assert theorem["within_sum"] and not theorem["within_max"]
    supremum = summary["groups"]["planar/paper"]["supremum"]["settling_time_1e-4"]
    assert supremum["value"] == 8.0 and not supremum["bounded_in_sweep"]
    assert "| planar/paper | 0.1 | 2 | 6 |" in MarkdownTable(summary)


def test_summary_flags_unsettled_runs():
    records = {
        "a": _Record("paper", 1.0, "x", 8.0, 0.3),
        "b": _Record("paper", 1.0, "y", None, 0.3),
        "c": _Record("paper", 1.0, "z", 7.0, 0.3),
    }
    # Settled, but its arrival flags never stay set: listed, not unsettled.
    records["c"]["result"]["arrival_time"] = None
    summary = SummarizeClosedLoop(records)
    assert summary["unsettled"] == ["b"]
    assert summary["arrival_not_detected"] == ["c"]
    assert summary["maxima"]["T"] is None  # at least the horizon
    (row,) = summary["groups"]["planar/paper"]["per_radius"]
    worst = row["settling_time_1e-4"]
    assert worst["value"] is None and worst["unsettled"] == ["b"]
    assert worst["at_least"] == 40.0
    assert row["arrival_not_detected"] == ["c"]
    assert row["arrival_time"]["unsettled"] == ["b"]
    assert (
        summary["groups"]["planar/paper"]["supremum"]["settling_time_1e-4"]["value"]
        is None
    )
    assert ">= 40 (unsettled)" in MarkdownTable(summary)
