"""The actuator comparison study (studies.beyond.actuator_comparison): its
tables against counts made by hand, and a short run of the three controllers
on the same Monte Carlo rows."""

import json

import pytest

from studies.beyond import actuator_comparison as comparison
from studies.beyond.monte_carlo.summary import WilsonInterval


def _Row(index, settled, *, fault="none", saturated=False, reached=False,
         rate=False, status="ok", **extra):  # fmt: skip
    return {"run_index": index, "settled": settled, "status": status,
            "fault_kind": fault, "fault_coordinate": 0 if fault != "none" else None,
            "saturated": saturated, "saturation_reached": reached,
            "rate_limited": rate, "settling_time_1e-3": 5.0 + index if settled
            else None, "max_abs_tau": 10.0 * (index + 1), "final_error": 1e-4,
            "max_abs_tau_applied": 5.0} | extra  # fmt: skip


def _Rows():
    paper = [
        _Row(0, True), _Row(1, False, saturated=True, reached=True),
        _Row(2, False, rate=True), _Row(3, False, fault="stuck"),
        _Row(4, True, fault="bias"), _Row(5, False, status="not_run"),
    ]  # fmt: skip
    bounded = [
        _Row(0, True, stuck_reported=-1), _Row(1, True, saturated=True,
                                                stuck_reported=-1),
        _Row(2, True, rate=True, stuck_reported=-1),
        _Row(3, False, fault="stuck", stuck_reported=0, final_error_others=2e-3),
        _Row(4, True, fault="bias", stuck_reported=-1),
        _Row(5, True, stuck_reported=-1),
    ]  # fmt: skip
    sliding = [_Row(i, i == 0) for i in range(6)]
    return {"sampled_robust": paper, "bounded_robust": bounded,
            "sampled_sliding_mode": sliding}  # fmt: skip


def test_the_comparison_counts_the_same_rows_for_every_controller():
    summary = comparison.Compare(_Rows())
    # Run 5 could not run for (30): left out for every controller.
    assert summary["runs"] == 5
    groups = summary["groups"]
    assert groups["all runs"]["sampled_robust"]["k"] == 2
    assert groups["all runs"]["bounded_robust"]["k"] == 4
    assert groups["no stuck actuator"]["bounded_robust"] == {
        "k": 4, "n": 4, "fraction": 1.0, "interval": list(WilsonInterval(4, 4))
    }  # fmt: skip
    # The groups are (30)'s rows: the bounded run 1 reached no limit itself.
    assert groups["(30) reached a torque limit"]["bounded_robust"]["n"] == 1
    assert groups["(30) reached a torque limit"]["bounded_robust"]["k"] == 1
    assert groups["rate limited"]["sampled_robust"]["k"] == 0
    failure = summary["failure"]["bounded_robust"]
    assert (failure["all runs"]["k"], failure["no stuck actuator"]["k"]) == (1, 0)
    assert summary["run_by_run"]["bounded_robust"] == {
        "both settled": 2, "only this one": 2, "only (30)": 0, "neither": 1
    }  # fmt: skip
    stats = summary["statistics"]["bounded_robust"]
    keys = ("stuck_runs", "stuck_reported", "stuck_reported_right",
            "false_stuck_reports")  # fmt: skip
    assert [stats[k] for k in keys] == [1, 1, 1, 0]
    # The settled runs 0, 1, 2, 4 settle at 5, 6, 7 and 9 s.
    assert stats["settling_time_median"] == pytest.approx(6.5)
    text = comparison.ComparisonMarkdown(summary, command="the command")
    assert "`the command`" in text and "| (30) reached a torque limit |" in text
    assert "1 of 1 stuck actuators reported (1 on the right coordinate" in text


def test_a_short_comparison_writes_its_tables_and_figures(tmp_path):
    summary = comparison.run(
        runs=2, seed=1, quick=True, out=tmp_path, workers=1, progress=False,
        duration=0.2,
    )  # fmt: skip
    folder = tmp_path / "actuator_comparison"
    assert json.loads((folder / "summary.json").read_text())["runs"] == 2
    text = (folder / "summary.md").read_text()
    assert summary["command"] in text
    for name in ("settled_by_group", "settling_time_ecdf"):
        assert (folder / "figures" / f"{name}.png").stat().st_size > 1000
    # The three controllers ran the same rows (their inputs' records).
    records = sorted((tmp_path / "monte_carlo" / "runs").glob("*.json"))
    studies = {path.name.split("_run_")[0] for path in records}
    assert len(records) == 6 and len(studies) == 3


def test_the_comparison_needs_the_papers_controller(tmp_path):
    with pytest.raises(ValueError, match="must include sampled_robust"):
        comparison.run(runs=1, seed=1, quick=True, out=tmp_path,
                       controllers=("bounded_robust",))  # fmt: skip
