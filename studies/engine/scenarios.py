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
    "FixedSettings",
    "CombineFixedSettings",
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


@dataclasses.dataclass(frozen=True)
class FixedSettings:
    """The Scenario fields a study sets in every run itself, over the scenario
    it is given: `fields` maps a field to who sets it and to what ("the
    comparison study sets it to case 1's initial state"); `controllers` names
    the controllers the study runs (a controller setting of one of them is
    kept, Scenario.WithController; any other is dropped), empty when the
    controller is not fixed; `instead` says what simulates such a setting."""

    fields: dict[str, str]
    controllers: tuple[str, ...] = ()
    instead: str = "python -m studies.run, which simulates a scenario as written"


def CombineFixedSettings(*studies: FixedSettings) -> FixedSettings:
    """The settings of a job that runs every study of `studies`: a field any of
    them fixes is fixed (the first one's words), a controller any of them runs
    is kept."""
    fields = {}
    for study in studies:
        fields = study.fields | fields
    controllers = tuple(dict.fromkeys(c for s in studies for c in s.controllers))
    return FixedSettings(fields, controllers, studies[0].instead)


def _FixedField(fixed: FixedSettings, source: str, field: str) -> ScenarioError:
    return ScenarioError(
        f"{source}: {fixed.fields[field]}, so this setting of {field} would be "
        f"ignored; to simulate it use {fixed.instead}"
    )


def _RefuseChanges(fixed, source: str, before: Scenario, after: Scenario) -> None:
    """Refuses a field of `fixed` that `source` (a --config file or a named
    scenario) changed from `before` to `after`: a value the study would drop."""
    for field in fixed.fields:
        if getattr(before, field) == getattr(after, field):
            continue
        if field == "controller" and after.controller.name in fixed.controllers:
            continue  # kept for that controller's runs
        raise _FixedField(fixed, source, field)


def _RefuseFixedSets(fixed, overrides, scenario: Scenario) -> None:
    """Refuses a --set of a field of `fixed`, whatever its value (a controller
    the study runs excepted: `scenario` is the result of every --set)."""
    for keys, _ in overrides:
        field = keys[0]
        if field not in fixed.fields:
            continue
        if field == "controller" and scenario.controller.name in fixed.controllers:
            continue
        raise _FixedField(fixed, "--set " + ".".join(keys), field)


def LoadStudyScenario(
    config: Path | None,
    duration: float | None,
    *,
    scenario: str | None = None,
    overrides=(),
    fixed: FixedSettings | None = None,
) -> Scenario:
    """The base scenario of a study: the defaults (the paper's) <- the file
    `config` <- the named scenario `scenario` <- `overrides` ((keys, value) pairs
    of --set) <- `duration`, each validated as a YAML file is.

    A setting of a field the study fixes (`fixed`) is refused with a
    ScenarioError naming where it came from (--config FILE, --scenario NAME,
    --set KEY), who fixes it and what to use instead: a --set of it whatever its
    value; a file or a named scenario where it changes it (a file that lists
    the defaults, as studies/paper.yaml does, is fine). A controller setting is
    kept if the study runs that controller."""
    fixed = fixed or FixedSettings({})
    defaults = Scenario()
    base = defaults if config is None else LoadScenario(filename=str(config))
    _RefuseChanges(fixed, f"--config {config}", defaults, base)
    if scenario is not None:
        named = LoadNamedScenario(scenario, base=base)
        _RefuseChanges(fixed, f"--scenario {scenario}", base, named)
        base = named
    if overrides:
        try:
            base = OverrideScenario(base, Overrides(overrides))
        except ScenarioError as error:
            raise ScenarioError(f"--set: {error}") from error
        _RefuseFixedSets(fixed, overrides, base)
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
