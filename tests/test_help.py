"""Every study script's --help: named after its command, each option with its
default; studies.verify reports its progress."""

import argparse
import importlib
import sys
from pathlib import Path

import pytest

from studies.beyond import verify
from studies.engine.command_line import StudyProg

STUDIES = Path(__file__).resolve().parent.parent / "studies"
#: Every script under studies/ that runs its main(), by its module's name
#: under studies (python -m studies.<name>; engine.overhead in a subpackage).
SCRIPTS = sorted(
    ".".join(path.relative_to(STUDIES).with_suffix("").parts)
    for path in STUDIES.rglob("*.py")
    if '\nif __name__ == "__main__":\n    main()' in path.read_text(encoding="utf-8")
)


class _ParsedError(Exception):
    def __init__(self, parser):
        self.parser = parser


def _Parser(monkeypatch, script: str) -> argparse.ArgumentParser:
    """The parser `script`'s main() builds (stopped at parse_args)."""

    def Stop(parser, *args, **kwargs):
        raise _ParsedError(parser)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", Stop)
    path = STUDIES.joinpath(*script.split(".")).with_suffix(".py")
    monkeypatch.setattr(sys, "argv", [str(path)])
    module = importlib.import_module(f"studies.{script}")
    with pytest.raises(_ParsedError) as parsed:
        module.main()
    return parsed.value.parser


def test_the_scripts_are_found():
    assert {
        "__main__",
        "reproduce",
        "comparison",
        "run",
        "verify",
        "monte_carlo",
        "engine.overhead",
    } <= set(SCRIPTS)


@pytest.mark.parametrize("script", SCRIPTS)
def test_help_names_the_command_and_every_options_default(monkeypatch, script):
    parser = _Parser(monkeypatch, script)
    name = script.removesuffix(".__main__")
    command = "python -m studies" + ("" if script == "__main__" else f".{name}")
    assert parser.prog == command
    assert parser.format_help().startswith(f"usage: {command} ")
    formatter = parser._get_formatter()
    for action in parser._actions:
        if not action.option_strings or isinstance(action, argparse._HelpAction):
            continue
        text = formatter._expand_help(action)
        assert "default" in text or action.required, (action.option_strings, text)


def test_the_command_is_named_only_for_a_study_script():
    assert StudyProg("/x/studies/__main__.py") == "python -m studies"
    assert StudyProg("/x/studies/verify.py") == "python -m studies.verify"
    assert (
        StudyProg("/x/studies/engine/overhead.py")
        == "python -m studies.engine.overhead"
    )
    assert (
        StudyProg("/x/studies/benchmark/__main__.py") == "python -m studies.benchmark"
    )
    assert StudyProg("/usr/bin/pytest") is None


def test_verify_reports_each_phase_with_the_time_left(tmp_path, capsys):
    arguments = ["--seconds", "0.01", "--step", "2e-5", "--out", str(tmp_path)]
    verify.main(arguments)
    err = capsys.readouterr().err
    phases = [line for line in err.splitlines() if line.startswith("verify: ")]
    assert phases[0].startswith("verify: the scenario's own integration of 0.01 s")
    assert [p.split(",")[0] for p in phases[1:4]] == [
        f"verify: brute force {k} of 3" for k in (1, 2, 3)
    ]
    assert "fixed step 8e-05 s" in phases[1] and "fixed step 2e-05 s" in phases[3]
    assert "left in all" not in phases[1]
    assert all("left in all" in phase for phase in phases[2:4])
    assert "  step 2e-05 s: t = " in err  # the progress within a phase
    verify.main([*arguments, "--quiet"])
    assert capsys.readouterr().err == ""


def test_only_the_studies_that_keep_their_runs_offer_verify_and_animate(monkeypatch):
    """The convergence study's runs keep only their metrics: no --verify or
    --animate there; the comparison study keeps its runs and offers both."""

    def Options(script):
        parser = _Parser(monkeypatch, script)
        return {
            option for action in parser._actions for option in action.option_strings
        }

    assert not {"--verify", "--animate"} & Options("convergence")
    assert {"--verify", "--animate"} <= Options("comparison")
