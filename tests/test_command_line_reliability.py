"""Every study's command line (docs/reliability.md, "Command line and
scenario settings"): a setting of a field the study sets itself is refused by
name, every example of every --help works, a start time the run cannot resolve
is refused at load, and a bad --out or Ctrl-C is one line (exit 1 or 130) in
every study, the traceback only under --debug. Nothing here simulates: each
study is stopped at a seam (monkeypatched) once its command line is checked."""

import importlib
import importlib.util
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from diagrams.scenario import LoadScenario, ScenarioError

PROJECT = Path(__file__).resolve().parent.parent
STUDIES = PROJECT / "studies"
#: The same scripts as tests/test_help.py: every python -m studies.<name>.
SCRIPTS = sorted(
    ".".join(path.relative_to(STUDIES).with_suffix("").parts)
    for path in STUDIES.rglob("*.py")
    if '\nif __name__ == "__main__":\n    main()' in path.read_text(encoding="utf-8")
)
#: The scripts whose main() is RunFromCommandLine's (it prepares --out after
#: the scenario is loaded and checked, before anything is simulated).
SCENARIO_STUDIES = (
    "__main__",
    "comparison",
    "convergence",
    "fixed_time",
    "reproduce",
    "run",
    "sampled_data",
    "spatial",
    "spatial_limits",
)
_PREPARE = "studies.engine.command_line:PrepareOutputFolder"
#: script -> (its arguments, the seam its work starts at: where Ctrl-C is
#: injected and where a test stops it once its command line is checked).
SEAMS = {script: ([], _PREPARE) for script in SCENARIO_STUDIES} | {
    "actuator_comparison": (
        ["--quick", "--runs", "2"],
        "studies.beyond.actuator_comparison:PrepareOutputFolder",
    ),
    "animate": (["missing.npz"], "studies.beyond.animate:AnimateRunFile"),
    "benchmark.__main__": ([], "studies.benchmark.command_line:run"),
    "docs": ([], "studies.docs:run"),
    "engine.overhead": ([], "studies.engine.overhead:PrepareOutputFolder"),
    "monte_carlo": (
        ["--quick", "--runs", "2", "--seed", "1"],
        "studies.beyond.monte_carlo.command_line:LoadConfig",
    ),
    "past_condition": ([], "studies.beyond.past_condition:RunTasks"),
    "beyond.past_condition": ([], "studies.beyond.past_condition:RunTasks"),
    "run_engine": ([], "studies.engine.overhead:PrepareOutputFolder"),
    "region_of_attraction": (
        ["--quick"],
        "studies.beyond.region_of_attraction.study:PrepareOutputFolder",
    ),
    "settling_closed_loop": (
        ["--quick"],
        "studies.beyond.settling.closed_loop:ClosedLoopTasks",
    ),
    "settling_time": (
        ["--quick"],
        "studies.beyond.settling.running:PrepareOutputFolder",
    ),
    "verify": (["--seconds", "0.01"], "studies.beyond.verify:VerifyScenario"),
}
#: The scripts with the scenario's options (--config, --scenario, --set) ->
#: the seam after their scenario is loaded and checked.
SCENARIO_SEAMS = {script: _PREPARE for script in SCENARIO_STUDIES} | {
    "benchmark.__main__": "studies.benchmark.command_line:run",
    "verify": "studies.beyond.verify:VerifyScenario",
}
#: Seams to stop at when --out is bad (None: the real one must refuse it): the
#: first thing after the output folder is prepared.
OUT_GUARDS = (
    {script: seam for script, (_, seam) in SEAMS.items()}
    | {script: None for script in (*SCENARIO_STUDIES, "engine.overhead", "run_engine")}
    | {
        "settling_time": None,
        "actuator_comparison": None,
        "region_of_attraction": None,
        "monte_carlo": "studies.engine.run_engine:RunTasks",
    }
)


class _Reached(BaseException):
    """Raised at a seam: the command line was accepted (no study catches it)."""


def _Patch(monkeypatch, seam: str, error) -> None:
    module, name = seam.split(":")

    def Raise(*args, **kwargs):
        raise error

    monkeypatch.setattr(importlib.import_module(module), name, Raise)


def _Main(monkeypatch, script: str, arguments: list[str]):
    """Runs `script`'s main() as python -m studies.<script> `arguments` would."""
    path = STUDIES.joinpath(*script.split(".")).with_suffix(".py")
    monkeypatch.setattr(sys, "argv", [str(path), *arguments])
    return importlib.import_module(f"studies.{script}").main()


def _OneLineExit(capsys, run, status: int) -> str:
    """The one line `run` prints on stderr as it exits with `status`."""
    with pytest.raises(SystemExit) as stopped:
        try:
            run()
        except KeyboardInterrupt:  # not pytest's own Ctrl-C: the study's
            pytest.fail("Ctrl-C escaped the study as a traceback")
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert stopped.value.code == status, err
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_every_entry_point_is_covered():
    assert set(SEAMS) == set(SCRIPTS)


# Settings of what a study fixes.

FIXING = (
    "comparison",
    "fixed_time",
    "sampled_data",
    "spatial",
    "reproduce",
    "__main__",
)


@pytest.mark.parametrize("script", FIXING)
def test_a_setting_of_the_initial_state_a_study_fixes_is_refused(
    monkeypatch, capsys, tmp_path, script
):
    """The paper's cases fix q0 (and v0); --set q0=..., the form --help used to
    show, ran case 1 instead with no word."""
    _Patch(monkeypatch, _PREPARE, _Reached())
    arguments = ["--set", "q0=[0.1,0.2,0.3]", "--out", str(tmp_path)]
    line = _OneLineExit(capsys, lambda: _Main(monkeypatch, script, arguments), 1)
    assert line.startswith("error: --set q0: the ") and " study " in line
    assert "would be ignored; to simulate it use python -m studies.run" in line


@pytest.mark.parametrize(
    "script, arguments, where",
    [
        ("comparison", ["--scenario", "case2"], "--scenario case2: "),
        ("fixed_time", ["--set", "v0=[0, 0, 0]"], "--set v0: "),
        ("comparison", ["--scenario", "sampled_1kHz"], "this setting of controller"),
        ("sampled_data", ["--scenario", "sampled_1kHz"], "this setting of controller"),
        ("spatial", ["--set", "desired.amplitude=[0.1]"], "--set desired.amplitude"),
        ("spatial", ["--set", "plant_model=x.sdf"], "--set plant_model: "),
        (
            "reproduce",
            ["--set", "desired.move_duration=5"],
            "spatial study sets desired",
        ),
        ("run", ["--scenario", "sampled_1kHz", "--controller", "robust"], "replace"),
        ("convergence", ["--set", "q0=[0, 0, 0]"], "the convergence study's paper"),
        (
            "convergence",
            ["--sets", "broad", "--set", "desired.move_duration=3"],
            "the convergence study's broader set sets desired",
        ),
        ("benchmark.__main__", ["--set", "v0=[0, 0, 0]"], "--set v0: the benchmark"),
    ],
)
def test_a_setting_a_study_would_drop_is_refused_by_name(
    monkeypatch, capsys, tmp_path, script, arguments, where
):
    # studies.run checks its --controller in run(), after the folder.
    seam = "studies.beyond.run:RunStudy" if script == "run" else SCENARIO_SEAMS[script]
    _Patch(monkeypatch, seam, _Reached())
    argv = [*arguments, "--out", str(tmp_path)]
    line = _OneLineExit(capsys, lambda: _Main(monkeypatch, script, argv), 1)
    assert where in line


@pytest.mark.parametrize(
    "script, arguments",
    [
        ("comparison", ["--config", "studies/paper.yaml"]),
        ("fixed_time", ["--config", "studies/paper.yaml", "--scenario", "case1"]),
        ("comparison", ["--scenario", "moving_reference"]),
        ("spatial", ["--set", "observer.mu2=30"]),
        ("reproduce", ["--set", "observer.mu2=30"]),
        ("run", ["--set", "q0=[0.1,0.2,0.3]"]),
    ],
)
def test_a_setting_a_study_honours_is_accepted(
    monkeypatch, tmp_path, script, arguments
):
    _Patch(monkeypatch, _PREPARE, _Reached())
    monkeypatch.chdir(PROJECT)
    with pytest.raises(_Reached):
        _Main(monkeypatch, script, [*arguments, "--out", str(tmp_path)])


def _HelpText(monkeypatch, capsys, script: str) -> str:
    with pytest.raises(SystemExit):
        _Main(monkeypatch, script, ["--help"])
    return " ".join(capsys.readouterr().out.split())


#: An example command in a help: python -m studies.<name> and its options and
#: words, up to the first other character.
_SET = re.compile(r"--set ([a-z_][\w.]*=[^\s;,\]]+)")
_COMMAND = re.compile(r"python -m (studies(?:\.\w+)*)((?: (?:--[\w-]+|[\w./=-]+))*)")


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_example_of_a_studys_help_is_accepted(
    monkeypatch, capsys, tmp_path, script
):
    """Each --set example of the help, run through the study's own checks, and
    each python -m command the help names (the options of one of the scenario
    studies through that study's)."""
    text = _HelpText(monkeypatch, capsys, script)
    examples = []
    if script in SCENARIO_SEAMS:
        examples += [(script, ["--set", value]) for value in _SET.findall(text)]
    for module, options in _COMMAND.findall(text):
        assert importlib.util.find_spec(module) is not None, module
        name = module.removeprefix("studies").removeprefix(".") or "__main__"
        name = f"{name}.__main__" if f"{name}.__main__" in SCRIPTS else name
        # A template's placeholder (--config FILE) is no example to run.
        template = any(word.isupper() for word in options.split())
        if name in SCENARIO_SEAMS and not template:
            examples.append((name, options.split()))
    assert examples or script not in SCENARIO_SEAMS
    monkeypatch.chdir(PROJECT)
    for seam in set(SCENARIO_SEAMS.values()):
        _Patch(monkeypatch, seam, _Reached())
    for name, arguments in examples:
        with pytest.raises(_Reached):
            _Main(monkeypatch, name, [*arguments, "--out", str(tmp_path)])


# Start times.


@pytest.mark.parametrize("start", ["1.0e308", "1.0e10", "-1.0e300"])
def test_a_start_time_that_loses_the_runs_resolution_is_refused_at_load(start):
    with pytest.raises(ScenarioError) as refused:
        LoadScenario(data=f"simulator_config: {{start_time: {start}}}")
    message = str(refused.value)
    assert "start_time=" + repr(float(start)) in message and "apart" in message


def test_a_start_time_that_keeps_the_runs_resolution_is_accepted():
    scenario = LoadScenario(data="simulator_config: {start_time: 1000.0}")
    assert scenario.simulator_config.start_time == 1000.0


def test_a_study_refuses_an_unresolvable_start_time_before_anything_runs(
    monkeypatch, capsys, tmp_path
):
    """start_time 1e308 used to run and die in matplotlib."""
    _Patch(monkeypatch, _PREPARE, _Reached())
    arguments = ["--set", "simulator_config.start_time=1.0e308", "--out", str(tmp_path)]
    line = _OneLineExit(capsys, lambda: _Main(monkeypatch, "run", arguments), 1)
    assert "simulator_config.start_time=1e+308" in line


# A bad --out and Ctrl-C, in every study.


def _Arguments(script: str, tmp_path: Path, out: Path) -> list[str]:
    arguments, _ = SEAMS[script]
    return [*arguments, "--out", str(tmp_path if script == "docs" else out)]


@pytest.mark.parametrize("script", SCRIPTS)
def test_ctrl_c_is_one_line_and_status_130_in_every_study(
    monkeypatch, capsys, tmp_path, script
):
    _Patch(monkeypatch, SEAMS[script][1], KeyboardInterrupt())
    arguments = _Arguments(script, tmp_path, tmp_path / "out")
    line = _OneLineExit(capsys, lambda: _Main(monkeypatch, script, arguments), 130)
    assert line.startswith("interrupted")


@pytest.mark.parametrize("script", ["settling_time", "comparison"])
def test_ctrl_c_shows_its_traceback_under_debug(monkeypatch, capsys, tmp_path, script):
    _Patch(monkeypatch, SEAMS[script][1], KeyboardInterrupt())
    arguments = [*_Arguments(script, tmp_path, tmp_path / "out"), "--debug"]
    with pytest.raises(SystemExit) as stopped:
        _Main(monkeypatch, script, arguments)
    err = capsys.readouterr().err
    assert stopped.value.code == 130
    assert "Traceback" in err and "KeyboardInterrupt" in err
    assert err.splitlines()[-1].startswith("interrupted")


@pytest.mark.parametrize("script", [s for s in SCRIPTS if s != "docs"])
@pytest.mark.parametrize("where", ["under a file", "a file"])
def test_a_bad_out_is_one_line_naming_it_in_every_study(
    monkeypatch, capsys, tmp_path, script, where
):
    """docs' --out is the folder it reads (its own check names it)."""
    guard = OUT_GUARDS[script]
    if guard is not None:
        _Patch(monkeypatch, guard, _Reached())
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "out" if where == "under a file" else blocker
    arguments = _Arguments(script, tmp_path, out)
    line = _OneLineExit(capsys, lambda: _Main(monkeypatch, script, arguments), 1)
    assert line.startswith("error: ") and str(out) in line


def test_the_settling_sweep_refuses_a_bad_out_in_one_line_as_a_command(tmp_path):
    """As a user runs it: no traceback, the path named, exit status 1."""
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    result = subprocess.run(
        [sys.executable, "-m", "studies.settling_time", "--quick", "--out",
         str(blocker / "out")],
        cwd=PROJECT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 1, result.stderr
    assert result.stderr.count("\n") == 1 and str(blocker / "out") in result.stderr


def test_a_config_file_that_changes_a_fixed_field_is_refused(
    monkeypatch, capsys, tmp_path
):
    """A file that lists the defaults (studies/paper.yaml) is accepted above."""
    config = tmp_path / "mine.yaml"
    config.write_text("q0: [0.0, 0.0, 0.0]\nv0: [0.0, 0.0, 0.0]\n")
    _Patch(monkeypatch, _PREPARE, _Reached())
    arguments = ["--config", str(config), "--out", str(tmp_path)]
    line = _OneLineExit(capsys, lambda: _Main(monkeypatch, "fixed_time", arguments), 1)
    assert line.startswith(f"error: --config {config}: the fixed-time study ")


@pytest.mark.slow
def test_ctrl_c_of_the_settling_sweep_is_one_line_and_status_130(tmp_path):
    """A terminal's Ctrl-C (SIGINT to the process group: the study and its
    workers) once the sweep's runs are under way."""
    command = [sys.executable, "-m", "studies.settling_time", "--quick",
               "--workers", "2", "--out", str(tmp_path)]  # fmt: skip
    # SIGINT at its default, as in a terminal: a suite started in the
    # background of a non-interactive shell inherits it ignored.
    study = subprocess.Popen(
        command, cwd=PROJECT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        progress = [study.stderr.readline()]
        while progress[-1] and not progress[-1].startswith("settling time: "):
            progress.append(study.stderr.readline())
        os.killpg(study.pid, signal.SIGINT)
        _, err = study.communicate(timeout=120)
    finally:
        if study.poll() is None:
            os.killpg(study.pid, signal.SIGKILL)
    assert study.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith(
        "interrupted"
    ), err
