"""The spatial limits study (studies.beyond.spatial_limits): each case's
actuators on the spatial benchmark, its refusals, and a short run of the study
whose table shows (30) asking past the limits while the bounded controller
stays within them."""

import csv
import dataclasses
import re

import numpy as np
import pytest

from diagrams.scenario import DumpScenario, Scenario
from studies.beyond import spatial_limits
from studies.beyond.spatial import SpatialScenario
from studies.engine.simulation import RunOptions


@pytest.mark.parametrize("case", list(spatial_limits.CASES))
def test_each_case_limits_every_coordinate_and_its_rate(case):
    """A case's scenario is the spatial study's with its limits on every
    coordinate (the base's three axes where actuated, then seven joints) and
    rate limits RATE_FACTOR times them; nothing else differs."""
    limits = spatial_limits.CASES[case]
    dut = spatial_limits.LimitedScenario(Scenario(), case, "bounded_robust")
    spatial = SpatialScenario(Scenario(), limits.mode, "bounded_robust")
    n = len(spatial.q0)
    assert n == (10 if limits.mode == "free_flying" else 7)
    torque = np.asarray(dut.actuator.torque_limit)
    assert torque.shape == (n,)
    assert np.all(torque[-7:] == limits.joint_limit)
    if limits.mode == "free_flying":
        assert np.all(torque[:3] == limits.base_limit)
    np.testing.assert_array_equal(
        dut.actuator.rate_limit, spatial_limits.RATE_FACTOR * torque
    )
    # (SimulatorConfig compares by identity; the dumps compare every field.)
    unlimited = dataclasses.replace(dut, actuator=spatial.actuator)
    assert DumpScenario(unlimited) == DumpScenario(spatial)


def test_a_case_refuses_limits_that_do_not_fit_its_mode():
    with pytest.raises(
        ValueError, match=r"base_limit=100\.0 with mode='free_floating'"
    ):
        spatial_limits.LimitsCase(mode="free_floating", base_limit=100.0, joint_limit=5)
    with pytest.raises(ValueError, match=r"base_limit=None with mode='free_flying'"):
        spatial_limits.LimitsCase(mode="free_flying", base_limit=None, joint_limit=5)
    with pytest.raises(ValueError, match=r"joint_limit=0\.0 must be a torque > 0"):
        spatial_limits.LimitsCase(
            mode="free_floating", base_limit=None, joint_limit=0.0
        )
    with pytest.raises(ValueError, match=r"case='loose' is not one of"):
        spatial_limits.LimitedScenario(Scenario(), "loose", "bounded_robust")


def test_the_study_writes_its_table_and_figures_from_a_short_run(tmp_path):
    """Half a second of every run: the table has a row per run; the bounded
    command stays within every limit, (30)'s passes them (its applied torque
    is clipped to them), and on the free-flying benchmark (30)'s error has
    already grown past 1 rad from the initial 0.4 rad while the bounded
    controller's has fallen (measured: 1.03 and 0.386 rad); the bounded
    controller reports the coordinates a 5 N m arm cannot hold (measured: q4
    and q6)."""
    records = spatial_limits.run(
        scenario=Scenario(duration=0.5), out=tmp_path,
        options=RunOptions(progress=False, summary=False),
    )  # fmt: skip
    assert set(records) == set(spatial_limits.RUNS)
    with open(tmp_path / "tables" / "spatial_limits.csv", newline="") as file:
        rows = {(r["case"], r["controller"]): r for r in csv.DictReader(file)}
    assert set(rows) == set(spatial_limits.RUNS.values())
    for (case, controller), row in rows.items():
        limits = spatial_limits.CASES[case].TorqueLimits()
        record = records[f"spatial_limits_{case}_{controller}"]
        applied = np.asarray(record["max_abs_tau_applied"])
        assert np.all(applied <= np.asarray(limits) * (1 + 1e-12))
        commanded = np.asarray(record["max_abs_tau"])
        if controller == "bounded_robust":
            assert np.all(commanded <= np.asarray(limits) * (1 + 1e-12))
            assert re.fullmatch(r"none|q\d+( q\d+)*", row["authority exceeded on"])
        else:
            assert np.any(commanded > 2 * np.asarray(limits))
            assert row["authority exceeded on"] == "n/a"
    # The 5 N m arm cannot hold the scaled disturbance's 6 N m on joint 2
    # (q4): said from the first half second; the others have the authority.
    exceeded = {key: row["authority exceeded on"] for key, row in rows.items()}
    assert "q4" in exceeded[("beyond_authority", "bounded_robust")].split()
    assert exceeded[("free_flying", "bounded_robust")] == "none"
    assert exceeded[("free_floating", "bounded_robust")] == "none"
    final = {key: float(row["final max |q_e| (rad)"]) for key, row in rows.items()}
    assert final[("free_flying", "sampled_robust")] > 1.0
    assert final[("free_flying", "bounded_robust")] < 0.4
    for case in spatial_limits.CASES:
        assert (tmp_path / "figures" / f"spatial_limits_{case}_errors.png").exists()
