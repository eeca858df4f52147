"""The spatial limits study (studies.beyond.spatial_limits): each case's
actuators on the spatial benchmark, its refusals, and a short run of the study
whose table shows (30) asking past the limits while the bounded controller
stays within them."""

import csv
import dataclasses

import numpy as np
import pytest

from diagrams.scenario import DumpScenario, Scenario
from studies.beyond import spatial_limits
from studies.beyond.spatial import SpatialScenario
from studies.beyond.spatial_limits import RATE_FACTOR
from studies.engine import common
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
    with pytest.raises(ValueError, match=r"mode='floating' is not one of"):
        spatial_limits.LimitsCase(mode="floating", base_limit=None, joint_limit=5)
    with pytest.raises(ValueError, match=r"controllers=\('robust',\): expected one"):
        spatial_limits.LimitsCase(mode="free_floating", base_limit=None,
                                  joint_limit=5, controllers=("robust",))  # fmt: skip
    with pytest.raises(ValueError, match=r"case='loose' is not one of"):
        spatial_limits.LimitedScenario(Scenario(), "loose", "bounded_robust")


def test_the_study_writes_its_table_and_figures_from_a_short_run(tmp_path):
    """Half a second of every run: the table has a row per run; the bounded
    command stays within every torque and rate limit, (30)'s and the sliding
    mode's pass the torque limits (their applied torque is clipped to them),
    and on the free-flying benchmark (30)'s error has already grown past 2.5
    times the initial one while the bounded controller's has fallen (measured:
    1.03 and 0.386 rad from 0.4); the bounded controller reports the
    coordinates a 5 N m arm cannot hold (measured: q4 and q6)."""
    records = spatial_limits.run(
        scenario=Scenario(duration=0.5), out=tmp_path,
        options=RunOptions(progress=False, summary=False),
    )  # fmt: skip
    assert set(records) == set(spatial_limits.RUNS)
    with open(tmp_path / "tables" / "spatial_limits.csv", newline="") as file:
        rows = {(r["case"], r["controller"]): r for r in csv.DictReader(file)}
    assert set(rows) == set(spatial_limits.RUNS.values())
    for (case, controller), row in rows.items():
        limits = np.asarray(spatial_limits.CASES[case].TorqueLimits())
        record = records[f"spatial_limits_{case}_{controller}"]
        assert np.all(np.asarray(record["max_abs_tau_applied"]) <= limits * (1 + 1e-12))
        commanded = np.asarray(record["max_abs_tau"])
        if controller == "bounded_robust":
            assert np.all(commanded <= limits * (1 + 1e-12))
            # Without a fault the command is what is applied: between two
            # logged times t0 < t1 (one or more samples of T apart) it moves
            # by at most R (t1 - t0 + T).
            run = common.LoadRun(tmp_path, record)
            step = np.abs(np.diff(run["tau"], axis=0))
            T = Scenario().WithController("bounded_robust").controller.sampling_period
            allowed = np.outer(np.diff(run["t"]) + T, RATE_FACTOR * limits)
            assert np.all(step <= allowed * (1 + 1e-9))
            assert step.max() > 0.5 * (RATE_FACTOR * limits * T).min()
        else:
            assert np.any(commanded > limits)
            assert row["authority exceeded on"] == "n/a"
    exceeded = {key: row["authority exceeded on"] for key, row in rows.items()}
    assert exceeded[("beyond_authority", "bounded_robust")] == "q4 q6"
    assert exceeded[("free_flying", "bounded_robust")] == "none"
    assert exceeded[("free_floating", "bounded_robust")] == "none"
    final = {key: float(row["final max |q_e| (rad)"]) for key, row in rows.items()}
    dut = spatial_limits.LimitedScenario(Scenario(), "free_flying", "bounded_robust")
    initial = np.abs(np.asarray(dut.q0) - np.asarray(dut.desired.offset)).max()
    assert final[("free_flying", "sampled_robust")] > 2.5 * initial
    assert final[("free_flying", "bounded_robust")] < initial
    for case in spatial_limits.CASES:
        assert (tmp_path / "figures" / f"spatial_limits_{case}_errors.png").exists()
