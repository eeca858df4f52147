"""The brute-force check of a scenario's integration (studies.engine.verification)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from diagrams.scenario import DesiredTrajectory, PdLike, Scenario
from studies.engine import verification

PROJECT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(
    "scenario",
    [
        Scenario(),
        Scenario(
            controller=PdLike(),
            desired=DesiredTrajectory(
                amplitude=[0.1, 0.15, 0.2], frequency=[0.5, 0.7, 0.9]
            ),  # fmt: skip
        ),
    ],
    ids=["robust event-driven", "pd_like moving reference"],
)
@pytest.mark.slow
def test_a_scenario_agrees_with_brute_force(scenario):
    result = verification.VerifyScenario(scenario, seconds=0.06, step=1e-5)
    assert result["consistent"], result
    assert 0 < result["max_error"] < 1e-4
    # Within the brute force's error and the scenario's own (accuracy 1e-5).
    assert result["max_deviation"] <= 3 * result["max_error"] + 1e-4
    assert len(result["max_abs_q_deviation"]) == 3


def test_a_wrong_integration_is_reported(monkeypatch):
    """The check compares: an integration off by 1e-3 rad is not consistent."""
    original = verification._Simulate

    def perturbed(scenario, **options):
        result = original(scenario, **options)
        if scenario.simulator_config.use_error_control:  # the scenario's own run
            result.signals["q"] = result.signals["q"] + 1e-3
        return result

    monkeypatch.setattr(verification, "_Simulate", perturbed)
    result = verification.VerifyScenario(Scenario(), seconds=0.02, step=1e-5)
    assert not result["consistent"]
    assert max(result["max_abs_q_deviation"]) == pytest.approx(1e-3, rel=1e-2)
    assert "NOT consistent" in verification.Describe(result)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="seconds=-1"):
        verification.VerifyScenario(Scenario(), seconds=-1)
    with pytest.raises(ValueError, match="step=0.1 must be at most"):
        verification.VerifyScenario(Scenario(), seconds=0.2, step=0.1)


def test_command_line_writes_verify_json(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "studies.verify",
            "--seconds",
            "0.02",
            "--out",
            str(tmp_path),
        ],  # fmt: skip
        cwd=PROJECT,
        capture_output=True,
        text=True,
        check=True,
    )
    assert ": consistent" in result.stdout
    entry = json.loads((tmp_path / "verify.json").read_text())["default"]
    assert entry["seconds"] == 0.02 and entry["consistent"]
