"""The Monte Carlo study under faults: studies that differ share an output
folder without loss, configuration errors are refused at load, runs that could
not run are counted apart and retried, a Drake assertion is one run's failed
row, an absurd run count is refused before any task is built."""

import copy
import shutil
from pathlib import Path

import pytest
import yaml

import studies.beyond.monte_carlo.command_line as command_line
import studies.beyond.monte_carlo.scenario as scenario_module
import studies.beyond.monte_carlo.study as study_module
from studies.beyond.monte_carlo import main, run
from studies.beyond.monte_carlo.configuration import (
    DEFAULT_CONFIG,
    LoadConfig,
    ParseConfig,
)
from studies.beyond.monte_carlo.distributions import ConfigError
from studies.beyond.monte_carlo.rows import TIMING_COLUMNS
from studies.beyond.monte_carlo.run_one import RunEnvironmentError

DURATION = 0.1


def _Inputs(rows):
    drop = (*TIMING_COLUMNS, "reused")
    return [{k: v for k, v in row.items() if k not in drop} for row in rows]


def _Study(out, **options):
    return run(**({"runs": 2, "seed": 1, "out": out, "duration": DURATION,
                   "workers": 1, "progress": False, "figures": False}
                  | options))  # fmt: skip


def _WriteConfig(path, change) -> str:
    document = yaml.safe_load(DEFAULT_CONFIG.read_text())
    change(document)
    path.write_text(yaml.safe_dump(document))
    return str(path)


def _Arguments(out, *extra) -> list[str]:
    return ["--runs", "2", "--seed", "1", "--quick", "--duration", str(DURATION),
            "--workers", "1", "--quiet", "--out", str(out), *extra]  # fmt: skip


def test_studies_that_differ_share_a_folder_without_loss(tmp_path, capsys):
    out = tmp_path / "output"
    first = _Study(out)
    seed2 = _Study(out, seed=2)
    assert "this study's outputs are in" in capsys.readouterr().err
    robust = _Study(out, controller="robust")
    longer = _Study(out, duration=0.15)
    # The same content under another path is the same configuration; a
    # changed gain is another.
    copied = tmp_path / "copy.yaml"
    shutil.copy(DEFAULT_CONFIG, copied)
    gains = ParseConfig(copy.deepcopy(LoadConfig().document)
                        | {"scenario": {"fixed_time_pd": {"k1": 0.5}}})  # fmt: skip
    other_gain = _Study(out, config=gains)
    folders = {s["folder"] for s in (first, seed2, robust, longer, other_gain)}
    assert len(folders) == 5
    # Going back reuses every record, and each study's outputs are its own.
    for study, options in ((first, {}), (seed2, {"seed": 2}),
                           (robust, {"controller": "robust"})):  # fmt: skip
        again = _Study(out, **options)
        assert all(row["reused"] for row in again["rows"])
        assert _Inputs(again["rows"]) == _Inputs(study["rows"])
    assert (first["folder"] / "runs.csv").read_text().count("\n") == 3
    assert _Inputs(_Study(out, config=LoadConfig(copied))["rows"]) == _Inputs(
        first["rows"]
    )
    # Moving the folder or another wall limit recomputes nothing.
    moved = tmp_path / "moved"
    shutil.move(out, moved)
    again = _Study(moved, max_wall=123.0)
    assert all(row["reused"] for row in again["rows"])
    assert _Inputs(again["rows"]) == _Inputs(first["rows"])


@pytest.mark.parametrize(
    "change, names",
    [
        (lambda d: d["scenario"].update(integrater={}), ["scenario", "integrater"]),
        (lambda d: d["scenario"].update(fixed_time_pd={"alpha1": 5.0}),
         ["scenario", "alpha1=5.0", "(0, 1)"]),
        (lambda d: d["sensor"].update(q_noise_std={"uniform": [-1e-4, -1e-6]}),
         ["sensor.q_noise_std", "-0.0001", ">= 0"]),
        (lambda d: d["actuator"].update(torque_limit=-5.0),
         ["actuator.torque_limit", "-5.0", "> 0"]),
        (lambda d: d["fault"].update(effectiveness={"normal": [0.5, 0.1]}),
         ["fault.effectiveness", "in [0, 1]"]),
    ],
)  # fmt: skip
def test_configuration_errors_are_refused_at_load(tmp_path, capsys, change, names):
    path = _WriteConfig(tmp_path / "bad.yaml", change)
    with pytest.raises(ConfigError) as caught:
        LoadConfig(path)
    message = str(caught.value)
    assert path in message and all(name in message for name in names), message
    # The command: one line, a nonzero exit, no run.
    with pytest.raises(SystemExit) as exited:
        main(_Arguments(tmp_path / "out", "--config", path))
    assert exited.value.code != 0
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: ") and "\n" not in error and path in error
    assert not (tmp_path / "out" / "monte_carlo" / "runs").exists()


@pytest.fixture
def no_figures(monkeypatch):
    """No figures (what these tests check is in the rows and the summary)."""
    monkeypatch.setattr(study_module, "WriteFigures", lambda *a, **k: [])


def test_runs_that_could_not_run_are_counted_apart_and_retried(
    tmp_path, capsys, monkeypatch, no_figures
):
    out = tmp_path / "output"
    # The model folder unwritable for the first run only (in this process:
    # --workers 1).
    calls = []
    original = scenario_module.WriteActualModel

    def Unwritable(parameters, models):
        calls.append(models)
        if len(calls) == 1:
            raise PermissionError(13, "Permission denied", str(models))
        return original(parameters, models)

    monkeypatch.setattr(scenario_module, "WriteActualModel", Unwritable)
    with pytest.raises(SystemExit) as exited:
        main(_Arguments(out))
    assert exited.value.code != 0
    error = capsys.readouterr().err
    assert "1 of 2 runs could not run" in error and "PermissionError" in error
    monkeypatch.setattr(scenario_module, "WriteActualModel", original)
    summary = yaml.safe_load(
        next((out / "monte_carlo").glob("seed1_*/summary.json")).read_text()
    )
    assert summary["could_not_run"] == 1 and summary["failure"]["n"] == 1
    # The next invocation runs it (and reuses the other); exit 0.
    result = main(_Arguments(out))
    assert [row["reused"] for row in result["rows"]] == [False, True]
    assert result["summary"]["could_not_run"] == 0


def test_a_run_stopped_by_the_wall_limit_is_run_again(tmp_path, capsys, no_figures):
    with pytest.raises(SystemExit) as exited:
        main(_Arguments(tmp_path / "walled", "--max-wall", "1e-9"))
    assert exited.value.code != 0
    assert "2 of 2 runs could not run" in capsys.readouterr().err
    result = main(_Arguments(tmp_path / "walled"))
    assert not any(row["reused"] for row in result["rows"])
    assert all(row["status"] != "not_run" for row in result["rows"])


@pytest.mark.parametrize("controller", ["robust", "sampled_robust"])
def test_an_input_at_overflow_scale_is_a_failed_row(tmp_path, capsys, controller):
    path = _WriteConfig(
        tmp_path / "overflow.yaml",
        lambda d: d["disturbance"].update(amplitude=1.0e308),
    )
    result = main(_Arguments(tmp_path / "out", "--config", path, "--controller",
                             controller))  # fmt: skip
    assert all(row["status"] == "failed" for row in result["rows"])
    if controller == "robust":
        assert all("AllFinite" in row["reason"] for row in result["rows"])
    failure = result["summary"]["failure"]
    assert (failure["k"], failure["n"]) == (2, 2)
    assert (result["folder"] / "summary.md").is_file()
    capsys.readouterr()


def test_a_worst_run_that_cannot_be_simulated_again_is_left_out(
    tmp_path, capsys, monkeypatch
):
    def Stopped(*arguments, **options):
        raise RunEnvironmentError("wall limit: stopped at t = 0.01 s")

    monkeypatch.setattr(study_module, "RunOne", Stopped)
    result = _Study(tmp_path, figures=True, worst=1)
    assert "left out of the figure: RunEnvironmentError" in capsys.readouterr().err
    assert (result["folder"] / "figures" / "settling_time_ecdf.png").is_file()
    assert not (result["folder"] / "figures" / "worst_runs.png").exists()


def test_an_absurd_run_count_is_refused_before_any_task(capsys, monkeypatch):
    def Reached(*arguments, **options):
        raise AssertionError("the study was started")

    monkeypatch.setattr(command_line, "LoadConfig", Reached)
    with pytest.raises(SystemExit) as exited:
        main(["--runs", "1000000000", "--seed", "1", "--quick"])
    assert exited.value.code == 2
    error = capsys.readouterr().err
    assert "--runs 1000000000" in error and "days" in error
    assert f"at most {command_line.MAX_RUNS}" in error


def test_the_default_study_is_also_where_the_docs_read_it(tmp_path, monkeypatch):
    import studies.beyond.monte_carlo.layout as layout

    default = layout.DEFAULT_STUDY | {"runs": 2, "horizon": f"{DURATION:g}s"}
    monkeypatch.setattr(layout, "DEFAULT_STUDY", default)
    result = _Study(tmp_path)
    top = tmp_path / "monte_carlo"
    assert (top / "summary.md").read_text() == (
        result["folder"] / "summary.md"
    ).read_text()
    # Another seed is not the default study: the top stays the default's.
    _Study(tmp_path, seed=2)
    assert "seed 1" in (top / "summary.md").read_text()


def test_two_studies_at_once_in_one_folder_lose_nothing(tmp_path):
    """Two studies (seeds 1 and 2) started together into the same --out: both
    finish, each has its own rows, summary and runs, and a rerun of either
    reuses every one of its runs (before, each replaced the other's)."""
    import subprocess
    import sys

    out = tmp_path / "output"

    def Start(seed):
        arguments = _Arguments(out)
        arguments[arguments.index("--seed") + 1] = str(seed)
        return subprocess.Popen(
            [sys.executable, "-m", "studies.monte_carlo", *arguments],
            cwd=Path(__file__).resolve().parents[1],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    studies = [Start(1), Start(2)]
    for study in studies:
        _, err = study.communicate(timeout=300)
        assert study.returncode == 0, err
    one = _Study(out, seed=1, quick=True)
    two = _Study(out, seed=2, quick=True)
    assert one["folder"] != two["folder"]
    for study in (one, two):
        assert all(row["reused"] for row in study["rows"]), study["folder"]
        assert (study["folder"] / "runs.csv").read_text().count("\n") == 3
        assert (study["folder"] / "summary.md").exists()
    assert _Inputs(one["rows"]) != _Inputs(two["rows"])
