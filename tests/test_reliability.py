"""What the studies guarantee after a crash, an edited model, a second process
or a careless setting (docs/reliability.md): runs are self-describing and
keyed by their inputs, written atomically, checked before reuse, and bad
settings or folders are refused before anything is simulated."""

import json
import multiprocessing
import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop
from diagrams.scenario import ControllerFromName, ExternalDisturbance, Scenario
from models import MODELS_DIR, PLANAR_ACTUAL_SDF, ResolveModelPath
from studies.beyond import convergence
from studies.beyond.convergence import simulations as convergence_simulations
from studies.engine import command_line, common, run_store, simulation
from studies.engine.simulation import RunOptions
from studies.paper import comparison

QUIET = RunOptions(progress=False)
PROJECT = Path(__file__).resolve().parent.parent
SHORT = 0.05


def _short(controller: str = "robust", **changes) -> Scenario:
    return Scenario(
        **{"duration": SHORT, "controller": ControllerFromName(controller), **changes}
    )


class _CountingSimulate:
    """Wraps common.Simulate and counts the simulations actually run."""

    def __init__(self, monkeypatch):
        self.names = []
        original = common.Simulate

        def counting(name, scenario, *, options):
            self.names.append(name)
            return original(name, scenario, options=options)

        monkeypatch.setattr(common, "Simulate", counting)


def _run_python(code: str, *args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        cwd=PROJECT,
        capture_output=True,
        text=True,
        **kwargs,
    )


# Item 2: runs are keyed on the models' content; packaged names are packaged.


def test_an_edited_model_file_is_simulated_again(tmp_path, monkeypatch):
    model = tmp_path / "edited_actual.sdf"
    model.write_text(Path(PLANAR_ACTUAL_SDF).read_text())
    scenario = _short(plant_model=str(model))
    counter = _CountingSimulate(monkeypatch)
    out = tmp_path / "out"
    first = common.RunAndSave(out, "run", scenario, options=QUIET)
    common.RunAndSave(out, "run", scenario, options=QUIET)
    assert counter.names == ["run"]  # same content: reused
    model.write_text(
        model.read_text().replace("<mass>64.0</mass>", "<mass>70.0</mass>")
    )
    second = common.RunAndSave(out, "run", scenario, options=QUIET)
    assert counter.names == ["run", "run"]  # edited in place: simulated again
    assert first["scenario"] == second["scenario"]
    assert first["run"]["key"] != second["run"]["key"]
    assert first["iae_q"] != second["iae_q"]
    recorded = second["run"]["models"]["plant_model"]
    assert recorded["path"] == str(model) and len(recorded["sha256"]) == 64


def test_a_packaged_model_name_is_never_replaced_by_a_local_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "planar_free_flyer_actual.sdf").write_text("<sdf/>")
    assert ResolveModelPath("planar_free_flyer_actual.sdf") == PLANAR_ACTUAL_SDF
    # An explicit relative path still names the local file.
    local = ResolveModelPath("./planar_free_flyer_actual.sdf")
    assert Path(local).resolve() == (tmp_path / "planar_free_flyer_actual.sdf")
    (tmp_path / "mine.sdf").write_text("<sdf/>")
    assert ResolveModelPath("mine.sdf") == "mine.sdf"
    assert Path(ResolveModelPath("planar_free_flyer_nominal.sdf")).parent == MODELS_DIR


# Item 3: self-describing runs, consistent after a kill.


def test_a_kill_between_the_run_file_and_its_index_entry_mixes_nothing(tmp_path):
    """The writer of a x10-disturbance run is killed (SIGKILL) right after its run
    file is written and before metrics.json lists it; the default scenario's run,
    figures and tables then stay the default's."""
    out = tmp_path / "out"
    default = _short()
    record = common.RunAndSave(out, "case1_robust", default, options=QUIET)
    killed = _run_python(
        """
        import os, signal, sys
        from pathlib import Path
        from diagrams.scenario import ExternalDisturbance, Scenario
        from studies.engine import common
        from studies.engine.simulation import RunOptions
        def killed(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGKILL)
        common.UpdateMetrics = killed
        scenario = Scenario(duration=float(sys.argv[2]), disturbance=
            ExternalDisturbance(amplitude=[4.0, 2.0, 1.0]))
        common.RunAndSave(Path(sys.argv[1]), "case1_robust", scenario,
                          options=RunOptions(progress=False))
        """,
        str(out),
        str(SHORT),
    )
    assert killed.returncode == -signal.SIGKILL
    assert len(list((out / "runs").glob("case1_robust-*.npz"))) == 2
    index = json.loads((out / "metrics.json").read_text())
    assert index["case1_robust"]["run"]["key"] == record["run"]["key"]
    again = common.RunAndSave(out, "case1_robust", default, options=QUIET)
    assert again["run"]["key"] == record["run"]["key"]
    arrays = common.LoadRun(out, again)
    amplitude = ExternalDisturbance().amplitude[0]
    assert np.abs(arrays["d"][:, 0] - 0.1).max() <= amplitude + 1e-12
    # A record of one run never loads another run's file.
    with pytest.raises(run_store.UnreadableRunError, match="expected"):
        other = next(
            p
            for p in (out / "runs").glob("*.npz")
            if record["run"]["key"] not in p.name
        )
        common.LoadRun(out, dict(record, run_file=str(other.relative_to(out))))


def test_run_files_describe_themselves_and_are_written_atomically(
    tmp_path, monkeypatch
):
    out = tmp_path / "out"
    scenario = _short(controller="pd_like")
    record = common.RunAndSave(out, "run", scenario, options=QUIET)
    meta, arrays = run_store.ReadRunFile(out / record["run_file"])
    assert meta["scenario"] == record["scenario"]
    assert meta["key"] == record["run"]["key"] and meta["complete"]
    assert meta["record"]["iae_q"] == record["iae_q"]
    assert set(meta["models"]) == {"plant_model", "controller_model"}
    # A write that dies half-way leaves neither a partial file nor its temporary.
    target = tmp_path / "atomic" / "file.bin"
    target.parent.mkdir()

    def dies(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", dies)
    with pytest.raises(KeyboardInterrupt):
        run_store.WriteAtomically(target, b"x" * 100)
    assert list(target.parent.iterdir()) == []


# Item 4: concurrent writers.


def _write_entries(args):
    folder, writer = args
    for k in range(50):
        run_store.UpdateMetrics(Path(folder), {f"w{writer}_{k}": {"value": k}})


def test_concurrent_writers_keep_every_metrics_entry(tmp_path):
    with multiprocessing.get_context("fork").Pool(4) as pool:
        pool.map(_write_entries, [(str(tmp_path), w) for w in range(4)])
    index = json.loads((tmp_path / "metrics.json").read_text())
    assert len(index) == 200
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.slow
def test_another_configuration_keeps_both_runs_and_says_so(tmp_path, capfd):
    out = tmp_path / "out"
    a = comparison.run(scenario=_short(), out=out, options=QUIET)
    capfd.readouterr()
    louder = _short(disturbance=ExternalDisturbance(amplitude=[4.0, 2.0, 1.0]))
    b = comparison.run(scenario=louder, out=out, options=QUIET)
    warnings = capfd.readouterr().err
    assert "case1_robust was made from other inputs" in warnings
    assert "comparison figures and tables" in warnings
    assert len(list((out / "runs").glob("*.npz"))) == 6
    index = json.loads((out / "metrics.json").read_text())
    assert index["case1_robust"]["run"]["key"] == b["case1_robust"]["run"]["key"]
    # Figures drawn for A after B ran still load A's trajectories.
    for name in a:
        loaded = common.LoadRun(out, a[name])
        assert np.abs(loaded["d"][:, 0] - 0.1).max() <= 0.4 + 1e-12


# Item 5: unreadable files count as missing; the rest is kept.


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 truncated"])
def test_an_unreadable_run_file_is_simulated_again(tmp_path, capfd, content):
    out = tmp_path / "out"
    scenario = _short(controller="pd_like")
    record = common.RunAndSave(out, "run", scenario, options=QUIET)
    (out / record["run_file"]).write_bytes(content)
    capfd.readouterr()
    again = common.RunAndSave(out, "run", scenario, options=QUIET)
    assert record["run_file"] in capfd.readouterr().err
    assert again["iae_q"] == record["iae_q"]
    assert run_store.ReadRunFile(out / again["run_file"])[0]["complete"]


@pytest.mark.parametrize("content", ["{garbage", "[]", "null", ""])
def test_an_unreadable_index_is_rebuilt_without_losing_runs(
    tmp_path, monkeypatch, capfd, content
):
    out = tmp_path / "out"
    for controller in ("pd_like", "sliding_mode"):
        common.RunAndSave(out, controller, _short(controller=controller), options=QUIET)
    (out / "metrics.json").write_text(content)
    counter = _CountingSimulate(monkeypatch)
    capfd.readouterr()
    common.RunAndSave(out, "pd_like", _short(controller="pd_like"), options=QUIET)
    assert "metrics.json" in capfd.readouterr().err
    assert counter.names == []
    assert set(json.loads((out / "metrics.json").read_text())) == {
        "pd_like",
        "sliding_mode",
    }


# Item 7: the detail phase never loosens the user's step limit.


def test_the_detail_phase_keeps_a_smaller_user_max_step_size():
    scenario = _short(controller="pd_like", duration=0.35)
    scenario.simulator_config.max_step_size = 2e-4
    result = SimulateClosedLoop(MakeClosedLoop(scenario), detail=simulation.DETAIL)
    assert result.integrator["largest_step_size"] <= 2e-4 * (1 + 1e-9)
    assert result.t[-1] == pytest.approx(0.35)


# Item 8: progress with an estimate; a wall-clock limit that keeps the run.


def test_max_wall_stops_a_run_keeps_it_and_says_so(tmp_path):
    config = tmp_path / "slow.yaml"
    config.write_text("simulator_config:\n  max_step_size: 1.0e-5\n")
    out = tmp_path / "out"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "studies.comparison",
            "--out",
            str(out),
            "--config",
            str(config),
            "--max-wall",
            "2.5",
        ],  # fmt: skip
        cwd=PROJECT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 3, result.stderr
    assert "left" in result.stderr  # the progress line's estimate
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("error: case1_robust: stopped at t = ")
    assert "--max-wall 2.5" in last and "Traceback" not in result.stderr
    (partial,) = (out / "runs").glob("case1_robust-*.npz")
    meta, arrays = run_store.ReadRunFile(partial)
    assert not meta["complete"] and 0 < arrays["t"][-1] < 30.0
    assert not (out / "metrics.json").exists()  # never listed as a result


def test_progress_reports_an_estimate_of_the_time_left(capfd):
    monitor = simulation.ProgressReporter("run", 1.0, interval=0.0)

    class Context:
        def __init__(self, t):
            self.t = t

        def get_time(self):
            return self.t

    for t in (0.0, 0.5):
        monitor(Context(t))
    assert "left" in capfd.readouterr().err


# Item 10: a scenario changed after construction is checked again.


def test_a_scenario_changed_after_construction_is_refused_at_build():
    scenario = _short()
    scenario.simulator_config.accuracy = -1.0
    with pytest.raises(ValueError, match="-1.0"):
        MakeClosedLoop(scenario)


# Item 11: a bad output folder is refused before anything is simulated.


def test_a_bad_out_is_refused_before_simulating(tmp_path):
    called = []

    def study(**kwargs):
        called.append(kwargs)

    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("")
    with pytest.raises(SystemExit) as exit_info:
        command_line.RunFromCommandLine(study, "doc", ["--out", str(not_a_folder)])
    assert exit_info.value.code == 1 and called == []
    if os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        with pytest.raises(SystemExit):
            command_line.RunFromCommandLine(study, "doc", ["--out", str(locked / "x")])
        assert called == []


# Item 12: one-line errors, ordinary permissions, no stray files, resumable
# convergence study.


def test_command_line_errors_are_one_line_unless_debug(tmp_path):
    config = tmp_path / "bad.yaml"
    config.write_text("duration: -1\n")
    command = [sys.executable, "-m", "studies.comparison", "--out", str(tmp_path),
               "--config", str(config)]  # fmt: skip
    plain = subprocess.run(command, cwd=PROJECT, capture_output=True, text=True)
    assert plain.returncode == 1
    assert plain.stderr.strip().count("\n") == 0, plain.stderr
    assert plain.stderr.startswith("error: ") and "-1" in plain.stderr
    debug = subprocess.run(
        command + ["--debug"], cwd=PROJECT, capture_output=True, text=True
    )
    assert debug.returncode == 1 and "Traceback" in debug.stderr


def test_metrics_index_has_ordinary_permissions_and_no_stray_temporaries(tmp_path):
    stray = tmp_path / ".metrics.json.999999999.abc.tmp"  # a dead writer's
    stray.write_text("{")
    previous = os.umask(0o022)
    try:
        run_store.UpdateMetrics(tmp_path, {"a": {"value": 1}})
    finally:
        os.umask(previous)
    mode = stat.S_IMODE((tmp_path / "metrics.json").stat().st_mode)
    assert mode == 0o644
    assert not stray.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".metrics.lock",
                                                          "metrics.json"]  # fmt: skip


@pytest.mark.slow
def test_the_convergence_study_resumes(tmp_path, monkeypatch, capfd):
    arguments = dict(
        scenario=Scenario(duration=0.05),
        out=tmp_path,
        schemes=("runge_kutta3",),
        accuracies=(1e-3,),
        reference=("runge_kutta3", 1e-4),
        sets=("paper",),
        options=QUIET,
        # In this process, where Simulate is replaced below.
        workers=1,
    )
    first = convergence.run(**arguments)

    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated again")

    monkeypatch.setattr(convergence_simulations, "Simulate", no_simulation)
    assert convergence.run(**arguments) == first
    # The index, unreadable, is rebuilt from the engine's store of records.
    folder = tmp_path / "convergence"
    index = json.loads((folder / "metrics.json").read_text())
    assert len(index) == 6 * 2
    (folder / "metrics.json").write_text("{garbage")
    capfd.readouterr()
    assert run_store.LoadMetrics(folder) == index
    warnings = capfd.readouterr().err.splitlines()
    assert len(warnings) == 1 and "metrics.json" in warnings[0], warnings


def test_a_convergence_simulation_stopped_by_max_wall_stops_the_study(tmp_path):
    arguments = dict(
        scenario=Scenario(duration=0.05),
        out=tmp_path,
        schemes=("runge_kutta3",),
        accuracies=(1e-3,),
        reference=("runge_kutta3", 1e-4),
        sets=("paper",),
        workers=1,
    )
    with pytest.raises(simulation.RunStoppedError) as stopped:
        convergence.run(**arguments, options=RunOptions(progress=False, max_wall=1e-9))
    # A wall limit says nothing of the inputs: none failed, none is stored.
    assert "12 of 12 simulations have no result" in str(stopped.value)
    assert "12 could not run (their environment" in str(stopped.value)
    assert "failed (their inputs" not in str(stopped.value)
    # The stopped ones are run again (and end) without the limit.
    summary = convergence.run(**arguments, options=QUIET)
    assert [row["is_reference"] for row in summary["sets"]["paper"]["rows"]] == [
        True, False]  # fmt: skip


def test_figures_and_tables_are_written_atomically(tmp_path, monkeypatch):
    """A write that dies half-way keeps the previous table and figure whole."""
    import matplotlib.pyplot as plt

    from studies.engine.tables import WriteTable
    from studies.paper.figures import SaveFigure

    WriteTable(tmp_path, "table", ["a", "b"], [[1.0, 2.0]])
    figure = plt.figure()
    SaveFigure(figure, tmp_path, "figure")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def dies(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", dies)
    with pytest.raises(KeyboardInterrupt):
        WriteTable(tmp_path, "table", ["a", "b"], [[3.0, 4.0]])
    with pytest.raises(KeyboardInterrupt):
        SaveFigure(plt.figure(), tmp_path, "figure")
    plt.close("all")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
