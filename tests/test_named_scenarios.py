"""Named scenarios (studies/scenarios.yaml) and the --config / --scenario /
--set command line of the studies and of studies.verify."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from diagrams.scenario import (
    PAPER_CASES,
    DumpScenario,
    LoadScenario,
    OverrideScenario,
    PdLike,
    SampledRobust,
    Scenario,
    ScenarioError,
)
from studies.beyond import verify
from studies.engine import command_line, scenarios

PROJECT = Path(__file__).resolve().parent.parent


def _Load(argv) -> Scenario:
    arguments = command_line.ParseArguments("doc", argv)
    return scenarios.LoadStudyScenario(
        arguments.config,
        arguments.duration,
        scenario=arguments.scenario,
        overrides=arguments.overrides,
    )


def _Same(a: Scenario, b: Scenario) -> bool:
    # SimulatorConfig compares by identity; the YAML dump compares every value.
    return DumpScenario(a) == DumpScenario(b)


def test_the_named_scenarios_are_the_documented_ones():
    assert list(scenarios.NamedScenarios()) == [
        "paper",
        "case1",
        "case2",
        "case3",
        "case4",
        "moving_reference",
        "sampled_1kHz",
    ]


def test_paper_is_the_defaults():
    assert scenarios.NamedScenarios()["paper"] == {}
    assert _Same(scenarios.LoadNamedScenario("paper"), Scenario())


@pytest.mark.parametrize("case", sorted(PAPER_CASES))
def test_the_cases_agree_with_paper_cases(case):
    q0, v0 = PAPER_CASES[case]
    assert scenarios.NamedScenarios()[case] == {"q0": q0, "v0": v0}
    scenario = scenarios.LoadNamedScenario(case)
    assert (scenario.q0, scenario.v0) == (q0, v0)
    # Nothing else changes.
    assert _Same(scenario, Scenario(q0=list(q0), v0=list(v0)))


def test_every_paper_case_is_named():
    assert set(PAPER_CASES) <= set(scenarios.NamedScenarios())


def test_moving_reference_is_case1_tracking_a_sine():
    scenario = scenarios.LoadNamedScenario("moving_reference")
    q0, v0 = PAPER_CASES["case1"]
    assert (scenario.q0, scenario.v0) == (q0, v0)
    assert scenario.desired.amplitude == [0.1, 0.15, 0.2]
    assert scenario.desired.frequency == [0.5, 0.7, 0.9]
    assert scenario.desired.offset == []  # zeros
    assert not scenario.desired.is_constant()


def test_sampled_1kHz_is_the_sampled_data_robust_controller():
    scenario = scenarios.LoadNamedScenario("sampled_1kHz")
    assert scenario.controller == SampledRobust(sampling_period=0.001)


def test_a_named_scenario_applies_to_a_base():
    base = Scenario(duration=2.0, controller=PdLike())
    scenario = scenarios.LoadNamedScenario("case3", base=base)
    assert (scenario.duration, scenario.controller) == (2.0, PdLike())
    assert scenario.q0 == PAPER_CASES["case3"][0]


def test_an_unknown_name_is_refused_listing_the_names():
    with pytest.raises(ScenarioError, match="unknown scenario 'case5'.*case4"):
        scenarios.LoadNamedScenario("case5")
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'.*paper"):
        _Load(["--scenario", "nope"])


def test_set_overrides_apply_nested():
    scenario = _Load(
        [
            "--set", "simulator_config.accuracy=1e-6",
            "--set", "observer.mu2=30",
            "--set", "q0=[0.1,0.2,0.3]",
            "--set", "controller=pd_like",
        ]
    )  # fmt: skip
    assert scenario.simulator_config.accuracy == 1e-6
    # The other keys of a nested mapping keep their values.
    assert scenario.simulator_config.integration_scheme == "runge_kutta3"
    assert (scenario.observer.mu1, scenario.observer.mu2) == (18.0, 30.0)
    assert scenario.q0 == [0.1, 0.2, 0.3]
    assert scenario.v0 == PAPER_CASES["case1"][1]
    assert scenario.controller == PdLike()


def test_the_order_is_file_then_name_then_set_then_duration(tmp_path):
    config = tmp_path / "s.yaml"
    config.write_text("q0: [1.0, 1.0, 1.0]\nobserver: {mu1: 20}\nduration: 5\n")
    scenario = _Load(
        ["--config", str(config), "--scenario", "case2",
         "--set", "observer.mu2=30", "--set", "observer.mu2=31",
         "--duration", "3"]
    )  # fmt: skip
    assert scenario.q0 == PAPER_CASES["case2"][0]  # the name over the file
    assert (scenario.observer.mu1, scenario.observer.mu2) == (20.0, 31.0)
    assert scenario.duration == 3.0
    # --set wins over the name.
    assert _Load(["--scenario", "case2", "--set", "q0=[0, 0, 0]"]).q0 == [0, 0, 0]


def test_the_nested_overrides_merge_lists_whole():
    assert scenarios.Overrides(
        [(("observer", "mu1"), 1), (("observer", "mu2"), 2), (("q0",), [1, 2, 3])]
    ) == {"observer": {"mu1": 1, "mu2": 2}, "q0": [1, 2, 3]}
    # Changing the length of the desired lists together is one override.
    scenario = _Load(
        ["--set", "desired={offset: [0, 0], amplitude: [0, 0], frequency: [0, 0],"
         " phase: [0, 0]}"]
    )  # fmt: skip
    assert scenario.desired.offset == [0, 0]


@pytest.mark.parametrize(
    "setting, message",
    [
        ("observer.mu3=1", r"--set: observer\.mu3: unknown key"),
        ("observer.mu2=abc", r"--set: observer\.mu2: 'abc' is not a number"),
        ("observer.mu2=-1", r"--set: .*mu2=-1\.0 must be a finite number > 0"),
        ("nothing=1", r"--set: nothing: unknown key; Scenario has the keys"),
        ("q0=[0.1, x]", r"--set: q0\[1\]: 'x' is not a number"),
        ("q0={a: 1}", r"--set: q0: .* is not a list of numbers"),
        ("observer=3", r"--set: observer: 3 is not a mapping"),
        ("simulator_config.accuracy=0.5", r"simulator_config\.accuracy=0\.5 is looser"),
        ("simulator_config.nope=1", r"simulator_config\.nope: unknown key"),
        ("duration=", r"--set: duration: null is not allowed"),
    ],
)
def test_bad_overrides_are_refused_naming_the_key(setting, message):
    with pytest.raises(ScenarioError, match=message) as caught:
        _Load(["--set", setting])
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("setting", ["mu2", "=1", "observer..mu2=1", "_x=1", "a=[1"])
def test_malformed_overrides_are_refused_by_the_parser(setting, capsys):
    with pytest.raises(SystemExit):
        command_line.ParseArguments("doc", ["--set", setting])
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("usage:") or "argument --set" in error


def test_override_scenario_keeps_everything_else():
    assert _Same(OverrideScenario(Scenario(), {}), Scenario())
    with pytest.raises(ScenarioError, match="not a mapping"):
        OverrideScenario(Scenario(), [1])


def test_the_study_command_line_reports_a_bad_override_on_one_line(capsys):
    def study(**_):
        raise AssertionError("not reached")

    with pytest.raises(SystemExit) as caught:
        command_line.RunFromCommandLine(study, "doc", ["--set", "observer.mu3=1"])
    assert caught.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("error: --set: observer.mu3: unknown key")
    assert err.count("\n") == 1


def test_the_help_says_what_a_study_sets_itself_and_refuses(capsys):
    from studies.paper import comparison

    epilog = command_line.StudyEpilog(comparison.FIXED)
    with pytest.raises(SystemExit):
        command_line.ParseArguments("doc", ["--help"], epilog=epilog)
    text = " ".join(capsys.readouterr().out.split())
    assert "--scenario NAME" in text and "--set KEY=VALUE" in text
    assert "This study sets q0, v0, controller itself in every run" in text
    assert "that changes them is refused" in text


def test_the_paper_yaml_round_trips_through_the_overrides():
    paper = LoadScenario(filename=str(PROJECT / "studies" / "paper.yaml"))
    assert _Same(scenarios.LoadNamedScenario("paper", base=paper), Scenario())


def test_verify_runs_the_named_scenario(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "studies.verify", "--scenario", "case2",
         "--set", "observer.mu2=30", "--seconds", "0.01", "--out", str(tmp_path)],
        cwd=PROJECT,
        capture_output=True,
        text=True,
        timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "first 0.01 s against brute force" in result.stdout
    entries = json.loads((tmp_path / "verify.json").read_text())
    assert list(entries) == ["--scenario case2 --set observer.mu2=30"]
    assert entries["--scenario case2 --set observer.mu2=30"]["seconds"] == 0.01


def test_verify_refuses_an_unknown_scenario(tmp_path, capsys):
    with pytest.raises(SystemExit) as caught:
        verify.main(["--scenario", "nope", "--out", str(tmp_path)])
    assert caught.value.code == 1
    assert capsys.readouterr().err.startswith("error: unknown scenario 'nope'")


def test_verify_checks_the_scenario_the_command_line_names(tmp_path, monkeypatch):
    checked = []

    def fake(scenario, *, seconds, step, progress):
        checked.append(scenario)
        return {"seconds": seconds, "step": step}

    monkeypatch.setattr(verify, "VerifyScenario", fake)
    monkeypatch.setattr(verify, "Describe", lambda result: "checked")
    verify.main(["--scenario", "sampled_1kHz", "--set", "q0=[0.1, 0.2, 0.3]",
                 "--seconds", "0.01", "--out", str(tmp_path)])  # fmt: skip
    (scenario,) = checked
    assert isinstance(scenario.controller, SampledRobust)
    assert scenario.q0 == [0.1, 0.2, 0.3]
