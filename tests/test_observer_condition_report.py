"""Violations of the observer's condition: every one is recorded in the
metrics and classified (`ObserverViolationKind`); the brief ones at the law's
velocity-error crossings are summarised in one line, the sustained ones (a
disturbance past mu2 / 2) stay a warning."""

import dataclasses
import io
import warnings

import numpy as np
import pytest

from diagrams.analysis import (
    BRIEF_VIOLATION_SECONDS,
    ObserverConditionViolations,
    ObserverViolationKind,
)
from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import Scenario
from studies.beyond import convergence
from studies.beyond import run as run_study
from studies.engine.common import ReportExpected
from studies.engine.scenarios import CaseScenario
from studies.engine.simulation import DETAIL, RunOptions


def _Bump(length: float) -> dict:
    """The violations of a ratio of 2 over `length` s from t = 0.1 (0
    elsewhere), logged every 0.1 ms."""
    t = np.linspace(0.0, 1.0, 10001)
    ratio = np.where((t > 0.1) & (t < 0.1 + length), 2.0, 0.0)
    return ObserverConditionViolations(t, np.column_stack([np.zeros_like(t), ratio]))


def test_the_criterion_is_the_longest_single_interval():
    for length, kind in ((BRIEF_VIOLATION_SECONDS - 1e-3, "brief"),
                         (BRIEF_VIOLATION_SECONDS + 1e-3, "sustained")):  # fmt: skip
        violations = _Bump(length)
        assert list(violations) == ["1"]
        (violation,) = violations.values()
        # The crossings of 1 are interpolated half way between the samples.
        assert violation["count"] == 1
        assert violation["longest_interval"] == pytest.approx(length, abs=1.1e-4)
        assert violation["total_time"] == violation["longest_interval"]
        assert violation["peak_ratio"] == 2.0
        assert violation["kind"] == kind == ObserverViolationKind(violation)
    # Many brief intervals in all longer than the threshold stay brief.
    brief = {"intervals": [[0.1 * k, 0.1 * k + 0.02] for k in range(5)]}
    assert ObserverViolationKind(brief) == "brief"


def test_a_default_run_past_a_crossing_records_a_brief_violation_and_no_warning(
    tmp_path, capsys
):
    """Case 3, robust, 0.1 s: q2's condition fails in four intervals of at most
    1.15 ms, the last ending at 0.083 s (q0, q1, q2 cross v_e = 0 at 0.042,
    0.064 and 0.082 s; measured on the 30 s run), so 0.1 s holds all of them."""
    scenario = dataclasses.replace(
        CaseScenario(Scenario(), "case3", "robust"), duration=0.1
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        records = run_study.run(
            scenario=scenario, out=tmp_path, options=RunOptions(progress=False)
        )
    (record,) = records.values()
    violations = record["observer_condition_violations"]
    assert violations["2"]["count"] >= 3
    assert 0.05 < violations["2"]["intervals"][-1][1] < 0.1
    assert 0.0 < violations["2"]["longest_interval"] < 2e-3
    assert {v["kind"] for v in violations.values()} == {"brief"}
    err = capsys.readouterr().err
    assert "warning" not in err
    (line,) = [line for line in err.splitlines() if "observer's condition" in line]
    assert line.startswith(
        "observer's condition, checked in 1 run: brief violations in 1 "
    )


def test_a_disturbance_past_the_condition_still_warns(capsys):
    """10 N m at 15 rad/s (studies.convergence's past_observer_condition_robust),
    0.2 s: q2's condition fails for 86 ms from 0.06 s (measured)."""
    scenario = dataclasses.replace(
        convergence.BroadScenario(Scenario(), "past_observer_condition_robust"),
        duration=0.2,
    )
    with pytest.warns(UserWarning, match=r"sustained: .*q2 for .* longest 0\.0"):
        result = SimulateClosedLoop(MakeClosedLoop(scenario), detail=DETAIL)
    violations = result.metrics["observer_condition_violations"]
    assert violations["2"]["kind"] == "sustained"
    assert violations["2"]["longest_interval"] > 2 * BRIEF_VIOLATION_SECONDS
    line = ReportExpected({"past": result.metrics}, file=io.StringIO())
    assert line.endswith("sustained violations in past (see the warnings: the "
                         "observer lost the disturbance there)")  # fmt: skip


def test_the_summary_counts_the_runs_and_says_nothing_without_the_condition():
    brief = {"intervals": [[0.1, 0.101]], "count": 1, "total_time": 1e-3,
             "longest_interval": 1e-3, "peak_ratio": 30.0, "kind": "brief"}  # fmt: skip
    records = {
        "a": {"observer_condition_violations": {"2": brief}},
        "b": {"observer_condition_violations": {}},
        "c": {},  # no observer (e.g. the sliding-mode controller)
    }
    out = io.StringIO()
    line = ReportExpected(records, file=out)
    assert out.getvalue() == line + "\n"
    assert line.startswith(
        "observer's condition, checked in 2 runs: brief violations in 1 "
    )
    assert "1 ms" in line and "sustained" not in line
    assert ReportExpected({"c": {}}, file=out) is None
