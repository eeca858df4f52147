"""python -m studies.run: a user's scenario file simulated as written (its
initial state, reference and disturbance, not the paper's cases), one run per
controller, with the comparison's figures and tables; a bad controller name
is refused."""

import csv
import dataclasses

import numpy as np
import pytest

from diagrams.scenario import (
    CONTROLLER_NAMES,
    PAPER_CASES,
    DumpScenario,
    LoadScenario,
    PdLike,
    Scenario,
)
from studies.beyond import run as run_study
from studies.beyond import spatial
from studies.engine.common import LoadMetrics, LoadRun
from studies.engine.simulation import RunOptions

QUIET = RunOptions(progress=False)

#: A scenario unlike any of the paper's cases: its own q0, v0, disturbance and
#: a moving reference, 1 s.
MY_ROBOT = """\
q0: [0.05, -0.1, 0.15]
v0: [0.0, 0.01, 0.0]
duration: 1.0
disturbance:
  amplitude: [0.2, 0.1, 0.3]
  frequency: [2.0, 1.0, 0.5]
  offset: [0.0, 0.05, -0.05]
desired:
  amplitude: [0.05, 0.05, 0.05]
  frequency: [1.0, 1.0, 1.0]
"""
Q0, V0 = [0.05, -0.1, 0.15], [0.0, 0.01, 0.0]


def _ReadCsv(path):
    with open(path, newline="") as handle:
        return list(csv.reader(handle))


def test_a_scenario_file_is_simulated_as_written(tmp_path, capsys):
    config = tmp_path / "my_robot.yaml"
    config.write_text(MY_ROBOT)
    out = tmp_path / "out"
    arguments = ["--config", str(config), "--controller", "robust", "sliding_mode"]
    records = run_study.main([*arguments, "--out", str(out), "--quiet"])
    assert list(records) == ["my_robot_robust", "my_robot_sliding_mode"]
    assert set(LoadMetrics(out)) == set(records)
    for name, controller in (("my_robot_robust", "robust"),
                             ("my_robot_sliding_mode", "sliding_mode")):  # fmt: skip
        record = records[name]
        assert LoadScenario(data=record["scenario"]).controller.name == controller
        run = LoadRun(out, record)
        t = run["t"]
        assert t[0] == 0.0 and t[-1] == pytest.approx(1.0)
        # The file's initial state, not case 1's (what the paper's studies use).
        np.testing.assert_allclose(run["q"][0], Q0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(run["v"][0], V0, rtol=0, atol=1e-15)
        assert np.abs(run["q"][0] - PAPER_CASES["case1"][0]).min() > 0.1
        # The file's disturbance, d(0) = amplitude + offset, and its reference,
        # q_d = 0.05 sin(t) (integrated with the plant: to about the accuracy,
        # 1e-5, relative; 5.9e-8 rad measured).
        np.testing.assert_allclose(run["d"][0], [0.2, 0.15, 0.25], rtol=0, atol=1e-12)
        np.testing.assert_allclose(run["q_d"][:, 1], 0.05 * np.sin(t), atol=1e-6)
    # The comparison's tables and figures, named after the file.
    for stem, key in (("my_robot_iae", "iae"), ("my_robot_itae", "itae")):
        header, *rows = _ReadCsv(out / "tables" / f"{stem}.csv")
        assert header[0] == "controller" and len(header) == 1 + 2 * 3
        assert [row[0] for row in rows] == ["robust", "sliding_mode"]
        for row, name in zip(rows, records, strict=True):
            expected = records[name][f"{key}_q"] + records[name][f"{key}_v"]
            assert [float(x) for x in row[1:]] == expected
        assert (out / "tables" / f"{stem}.md").stat().st_size > 0
    for figure in ("position_tracking", "velocity_tracking", "control_torques",
                   "lumped_disturbance"):  # fmt: skip
        for suffix in ("png", "pdf"):
            assert (out / "figures" / f"my_robot_{figure}.{suffix}").stat().st_size
    # The study's summary of the observer's condition: one line.
    assert capsys.readouterr().err.count("observer's condition") == 1


def test_the_controller_defaults_to_the_scenarios_own(tmp_path):
    scenario = Scenario(controller=PdLike(), q0=Q0, v0=V0, duration=0.1)
    records = run_study.run(scenario=scenario, out=tmp_path, options=QUIET)
    assert list(records) == ["paper_pd_like"]
    np.testing.assert_allclose(LoadRun(tmp_path, records["paper_pd_like"])["q"][0], Q0)


def test_an_unknown_controller_is_refused_with_the_valid_names(tmp_path, capsys):
    config = tmp_path / "my_robot.yaml"
    config.write_text(MY_ROBOT)
    with pytest.raises(SystemExit) as caught:
        run_study.main(["--config", str(config), "--controller", "robust", "pid",
                        "--out", str(tmp_path)])  # fmt: skip
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'pid'" in err
    assert all(controller in err for controller in CONTROLLER_NAMES)
    # Called directly, before anything is simulated.
    with pytest.raises(ValueError, match=r"unknown controller 'pid'; the "
                       r"controllers are robust, robust_continuous, sampled_robust, "
                       r"bounded_robust, pd_like, sliding_mode, "
                       r"sampled_sliding_mode"):  # fmt: skip
        run_study.run(scenario=Scenario(), out=tmp_path, options=QUIET,
                      controllers=["robust", "pid"])  # fmt: skip
    assert not (tmp_path / "runs").exists()
    with pytest.raises(ValueError, match="name='../x' is not a file name"):
        run_study.run(scenario=Scenario(), out=tmp_path, options=QUIET, name="../x")


def test_a_spatial_robot_runs_from_its_file(tmp_path):
    """The free-floating spatial benchmark (n = 7) from a file: the file's q0
    (the capture configuration plus an error of its own)."""
    scenario = spatial.SpatialScenario(Scenario(), "free_floating", "robust")
    q0 = (np.array(spatial.CAPTURE) + 0.02).tolist()
    config = tmp_path / "arm.yaml"
    config.write_text(DumpScenario(dataclasses.replace(scenario, q0=q0, duration=0.01)))
    out = tmp_path / "out"
    records = run_study.main(["--config", str(config), "--out", str(out), "--quiet"])
    assert list(records) == ["arm_robust"]
    run = LoadRun(out, records["arm_robust"])
    assert run["q"].shape[1] == 7
    np.testing.assert_allclose(run["q"][0], q0, rtol=0, atol=1e-15)
    header, row = _ReadCsv(out / "tables" / "arm_iae.csv")
    assert len(header) == 1 + 2 * 7 and row[0] == "robust"
    assert (out / "figures" / "arm_position_tracking.png").stat().st_size > 0
