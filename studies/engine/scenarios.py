"""The scenario of a study: the defaults (the paper's), a Scenario YAML file,
a named scenario of studies/scenarios.yaml and --set overrides, in that order;
and the paper's cases."""

import dataclasses
from pathlib import Path

import yaml

from diagrams.scenario import (
    PAPER_CASES,
    LoadScenario,
    OverrideScenario,
    Scenario,
    ScenarioError,
)

__all__ = [
    "SCENARIOS_YAML",
    "NamedScenarios",
    "LoadNamedScenario",
    "Overrides",
    "LoadStudyScenario",
    "CaseScenario",
]

#: The named scenarios: name -> Scenario overrides (LoadNamedScenario).
SCENARIOS_YAML = Path(__file__).parent.parent / "scenarios.yaml"


def NamedScenarios() -> dict[str, dict]:
    """The named scenarios of studies/scenarios.yaml: name -> the Scenario
    overrides it applies (a nested mapping of Scenario keys)."""
    text = SCENARIOS_YAML.read_text(encoding="utf-8")
    # The scenario module's loader refuses a name (or key) given twice.
    from diagrams.yaml_checks import UniqueKeyLoader

    names = yaml.load(text, Loader=UniqueKeyLoader)
    if not isinstance(names, dict) or not all(
        isinstance(value, dict) for value in names.values()
    ):
        raise ScenarioError(
            f"{SCENARIOS_YAML}: not a mapping of names to mappings of Scenario keys"
        )
    return names


def LoadNamedScenario(name: str, *, base: Scenario | None = None) -> Scenario:
    """The named scenario `name` of studies/scenarios.yaml: its overrides applied
    to `base` (default: the defaults, which are the paper's), validated as a
    YAML file is. An unknown name raises a ScenarioError listing the names."""
    names = NamedScenarios()
    if name not in names:
        raise ScenarioError(
            f"unknown scenario {name!r}; the named scenarios ({SCENARIOS_YAML.name}) "
            f"are {', '.join(names)}"
        )
    try:
        return OverrideScenario(Scenario() if base is None else base, names[name])
    except ScenarioError as error:
        raise ScenarioError(f"scenario {name!r}: {error}") from error


def Overrides(overrides) -> dict:
    """The nested mapping of Scenario keys that `overrides` ((keys, value) pairs,
    as ParseOverride returns them) set; a later one wins."""
    nested = {}
    for keys, value in overrides:
        level = nested
        for key in keys[:-1]:
            if not isinstance(level.get(key), dict):
                level[key] = {}
            level = level[key]
        level[keys[-1]] = value
    return nested


def LoadStudyScenario(
    config: Path | None,
    duration: float | None,
    *,
    scenario: str | None = None,
    overrides=(),
) -> Scenario:
    """The base scenario of a study: the defaults (the paper's) <- the file
    `config` <- the named scenario `scenario` <- `overrides` ((keys, value) pairs
    of --set) <- `duration`, each validated as a YAML file is."""
    base = Scenario() if config is None else LoadScenario(filename=str(config))
    if scenario is not None:
        base = LoadNamedScenario(scenario, base=base)
    if overrides:
        try:
            base = OverrideScenario(base, Overrides(overrides))
        except ScenarioError as error:
            raise ScenarioError(f"--set: {error}") from error
    scenario = base
    if duration is not None:
        scenario = dataclasses.replace(scenario, duration=duration)
    return scenario


def CaseScenario(base: Scenario, case: str, controller: str) -> Scenario:
    """`base` with `controller` from the paper's initial state `case`
    (PAPER_CASES: case1 to case4)."""
    q0, v0 = PAPER_CASES[case]
    return dataclasses.replace(
        base.WithController(controller), q0=list(q0), v0=list(v0)
    )
