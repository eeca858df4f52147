"""Scenario validation: the simulator settings the studies support, checks that
re-run on a changed scenario, and YAML errors that name the file, key and value."""

import math
import warnings
from pathlib import Path

import pytest
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

import diagrams.scenario as scenario_module
import studies
from diagrams.scenario import (
    CONTROLLER_NAMES,
    ControllerFromName,
    DumpScenario,
    LoadScenario,
    PdLike,
    Robust,
    RobustContinuous,
    SampledRobust,
    Scenario,
    SlidingMode,
)
from systems.event_driven.integration import EventDrivenIntegration

PAPER_YAML = Path(studies.__file__).parent / "paper.yaml"


def _Config(**settings) -> SimulatorConfig:
    config = SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=1e-5, max_step_size=0.1
    )
    for name, value in settings.items():
        setattr(config, name, value)
    return config


def test_an_accuracy_looser_than_the_convergence_study_checks_is_refused():
    from studies.beyond import convergence

    loosest = scenario_module.LOOSEST_SUPPORTED_ACCURACY
    assert loosest == max(convergence.ACCURACIES) == 1e-3
    message = r"accuracy=0\.1 is looser than 0\.001.*python -m studies\.convergence"
    with pytest.raises(ValueError, match=message):
        Scenario(simulator_config=_Config(accuracy=0.1))
    with pytest.raises(ValueError, match=message):
        LoadScenario(data="simulator_config: {accuracy: 0.1}\n")
    with pytest.raises(ValueError, match=r"accuracy=0\.0011 is looser"):
        LoadScenario(data="simulator_config: {accuracy: 1.1e-3}\n")
    # The loosest accuracy the study checks stays accepted.
    assert Scenario(simulator_config=_Config(accuracy=1e-3))
    loaded = LoadScenario(data="simulator_config: {accuracy: 1.0e-3}\n")
    assert loaded.simulator_config.accuracy == loosest


def test_fixed_step_integration_is_accepted_with_a_warning():
    expected = r"fixed-step integration .*outside what the convergence study"
    with pytest.warns(UserWarning, match=expected) as caught:
        scenario = Scenario(simulator_config=_Config(use_error_control=False))
    assert "unchecked" in str(caught[0].message)
    assert scenario.simulator_config.use_error_control is False
    with pytest.warns(UserWarning, match=expected):
        loaded = LoadScenario(data="simulator_config: {use_error_control: false}\n")
    assert loaded.simulator_config.use_error_control is False
    # The default (error-controlled) scenario does not warn.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Scenario()
        LoadScenario(filename=str(PAPER_YAML))
        scenario_module.ValidateScenario(Scenario())


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("target_realtime_rate", -1.0, r"target_realtime_rate=-1\.0 must be a finite"),
        ("target_realtime_rate", math.inf, "target_realtime_rate=inf must be a finite"),
        ("integration_scheme", "rk99", r"integration_scheme='rk99' is not one of"),
        ("start_time", math.nan, "start_time=nan must be a finite number"),
        ("max_step_size", math.nan, r"max_step_size=nan must be a number > 0"),
        ("max_step_size", 0.0, r"max_step_size=0\.0 must be a number > 0"),
    ],
)
def test_simulator_config_fields_are_checked(name, value, message):
    with pytest.raises(ValueError, match=message):
        Scenario(simulator_config=_Config(**{name: value}))
    text = {math.inf: ".inf", math.nan: ".nan"}.get(value, value)
    with pytest.raises(ValueError, match=message):
        LoadScenario(data=f"simulator_config: {{{name}: {text}}}\n")


def test_an_unlimited_max_step_size_stays_valid():
    assert Scenario(simulator_config=_Config(max_step_size=math.inf))
    LoadScenario(data="simulator_config: {max_step_size: .inf}\n")


def test_every_drake_integration_scheme_is_accepted():
    # Drake's own list is what is accepted, and only it.
    schemes = GetIntegrationSchemes()
    for scheme in schemes:
        assert Scenario(simulator_config=_Config(integration_scheme=scheme))
    with pytest.raises(ValueError, match="is not one of Drake's integration schemes"):
        Scenario(simulator_config=_Config(integration_scheme="RK3"))


def test_validate_scenario_rechecks_a_scenario_changed_after_construction():
    scenario = Scenario()
    scenario.simulator_config.accuracy = -1.0
    with pytest.raises(ValueError, match=r"simulator_config\.accuracy=-1\.0"):
        scenario_module.ValidateScenario(scenario)
    scenario = Scenario()
    scenario.observer.mu1 = -2.0
    with pytest.raises(ValueError, match=r"mu1=-2\.0 must be a finite number > 0"):
        scenario_module.ValidateScenario(scenario)
    scenario = Scenario()
    scenario.duration = math.nan
    with pytest.raises(ValueError, match="duration=nan"):
        scenario_module.ValidateScenario(scenario)
    # A valid scenario comes back as an equal copy that shares nothing mutable.
    scenario = Scenario(q0=[0.1, 0.2, 0.3])
    validated = scenario_module.ValidateScenario(scenario)
    assert DumpScenario(validated) == DumpScenario(scenario)
    scenario.simulator_config.accuracy = 0.5
    scenario.q0[0] = 7.0
    assert validated.simulator_config.accuracy == 1e-5
    assert validated.q0 == [0.1, 0.2, 0.3]
    with pytest.raises(TypeError, match="scenario must be of type"):
        scenario_module.ValidateScenario(None)


@pytest.mark.parametrize(
    "data, message",
    [
        ("fixed_time_pd: {k1: fast}\n", r"^fixed_time_pd\.k1: 'fast' is not a number"),
        ("q0: [0.1, x, 0.3]\n", r"^q0\[1\]: 'x' is not a number"),
        ("q0: 0.1\n", r"^q0: 0\.1 is not a list of numbers"),
        (
            "controller: 3\n",
            r"^controller: 3 is not a tagged mapping",
        ),
        ("disturbance: {enabled: maybe}\n", r"^disturbance\.enabled: 'maybe' is not"),
        ("simulator_config: {accuracy: [1]}\n", r"^simulator_config\.accuracy: \[1\]"),
        ("observer: 3\n", r"^observer: 3 is not a mapping of FixedTime"),
        ("[1, 2]\n", "^the document is not a mapping of Scenario keys"),
        ("", "^the document is empty"),
    ],
)
def test_yaml_type_errors_name_the_key_path_and_the_value(data, message):
    with pytest.raises(scenario_module.ScenarioError, match=message):
        LoadScenario(data=data)


def test_yaml_values_yaml_load_typed_converts_still_load():
    # Integers for floats, numeric strings (PyYAML reads 1e-4 as a string),
    # quoted booleans, an unset exponent and top-level anchors all loaded before.
    scenario = LoadScenario(
        data="_gains: &gains {mu1: 9.0, mu2: 4}\n"
        "observer:\n  <<: *gains\n  mu1: 5\n"
        "duration: 1e1\n"
        "fixed_time_pd: {alpha2: null, k1: '0.5'}\n"
        "disturbance: {enabled: 'false'}\n"
        "simulator_config: {accuracy: 1e-4}\n"
    )
    assert (scenario.observer.mu1, scenario.observer.mu2) == (5.0, 4.0)
    assert scenario.duration == 10.0 and scenario.fixed_time_pd.k1 == 0.5
    assert scenario.disturbance.enabled is False
    assert scenario.simulator_config.accuracy == 1e-4
    assert DumpScenario(LoadScenario(filename=str(PAPER_YAML))) == DumpScenario(
        Scenario()
    )
    # Merged keys that an explicit key overrides are no duplicates; a key given
    # twice is (the duplicate test below).
    with pytest.raises(scenario_module.ScenarioError, match="duplicate key 'mu1'"):
        LoadScenario(data="observer: {mu1: 1.0, mu1: 2.0}\n")


@pytest.mark.parametrize(
    "section",
    [
        "fixed_time_pd",
        "observer",
        "sliding_mode",
        "controller",
        "disturbance",
        "desired",
        "simulator_config",
    ],
)
@pytest.mark.parametrize("null", [" null", "", " ~"])
def test_a_null_section_is_refused_naming_the_key(section, null):
    with pytest.raises(ValueError, match=rf"^{section}: null is not allowed"):
        LoadScenario(data=f"{section}:{null}\n")


@pytest.mark.parametrize(
    "data, message",
    [
        ("duration: 1.0\nduration: 2.0\n", "duplicate key 'duration' at line 2"),
        ("observer:\n  mu1: 1.0\n  mu2: 2.0\n  mu1: 3.0\n", "'mu1' at line 4"),
        ("q0: [0.1, 0.2, 0.3]\nduration: 5.0\nq0: [0.0, 0.0, 0.0]\n", "'q0' at line 3"),
    ],
)
def test_duplicate_yaml_keys_are_refused_naming_the_key_and_its_line(data, message):
    with pytest.raises(ValueError, match=message):
        LoadScenario(data=data)


def test_unknown_keys_name_their_key_path():
    with pytest.raises(ValueError, match=r"^observer\.mu3: unknown key"):
        LoadScenario(data="observer: {mu3: 1.0}\n")
    # Still the RuntimeError that yaml_load_typed raised for an unknown key.
    with pytest.raises(RuntimeError, match=r"^no_such_field: unknown key; Scenario"):
        LoadScenario(data="no_such_field: 1\n")


def test_file_errors_are_one_line_scenario_errors_starting_with_the_file_name(
    tmp_path,
):
    path = tmp_path / "bad.yaml"
    for text, message in [
        ("duration: 5.0\nfixed_time_pd: {k1: fast}\n", "fixed_time_pd.k1: 'fast'"),
        ("duration: -1.0\n", "Scenario.duration=-1.0 must be a finite number > 0"),
        ("duration: [1.0\n", "invalid YAML at line 2"),
        ("duration: 1.0\nduration: 2.0\n", "duplicate key 'duration' at line 2"),
        ("simulator_config: {accuracy: 0.5}\n", "accuracy=0.5 is looser"),
    ]:
        path.write_text(text)
        with pytest.raises(scenario_module.ScenarioError) as caught:
            LoadScenario(filename=str(path))
        assert str(caught.value).startswith(f"{path}: "), str(caught.value)
        assert message in str(caught.value)
        assert "\n" not in str(caught.value)


@pytest.mark.parametrize(
    "controller",
    [
        Robust(event_driven=EventDrivenIntegration(entry_tolerance=1e-7)),
        RobustContinuous(),
        SampledRobust(sampling_period=2e-3),
        PdLike(),
        SlidingMode(),
    ],
)
def test_every_controller_variant_round_trips_through_its_yaml_tag(controller):
    text = DumpScenario(Scenario(controller=controller))
    # The default variant is written untagged, the others with their tag.
    tag = f"controller: !{type(controller).__name__}"
    assert (tag in text) == (not isinstance(controller, Robust))
    assert LoadScenario(data=text).controller == controller


@pytest.mark.parametrize(
    "data, replacement",
    [
        ("robust_integration: raw\n", r"replaced it: controller: !Robust \{\}"),
        ("sampling_period: 0.002\n", r"controller: !SampledRobust \{sampling_period"),
        ("event_driven: {entry_tolerance: 1.0e-7}\n", r"controller: !Robust \{event_"),
        ("controller: sampled_robust\n", r"name; .* controller: !SampledRobust \{\}"),
        ("controller: pid\n", r"controller 'pid' is not one of the controller names"),
        ("controller: !Pid {}\n", r"!Pid is not one of the tags !Robust, "),
        ("controller: !PdLike {sampling_period: 1}\n", r"PdLike has no keys"),
        ("controller: !SampledRobust\n", r"tags a scalar.* !SampledRobust \{\}"),
        ("q0: !PdLike {}\n", r"^q0: the tag !PdLike is not expected here"),
    ],
)
def test_an_old_or_bad_controller_key_is_refused_saying_what_to_write(
    data, replacement
):
    with pytest.raises(scenario_module.ScenarioError, match=replacement):
        LoadScenario(data=data)


def test_a_controller_name_overrides_keeping_the_same_variants_settings():
    sampled = Scenario(controller=SampledRobust(sampling_period=2e-3))
    override = scenario_module.OverrideScenario
    kept = override(sampled, {"controller": "sampled_robust"})
    assert DumpScenario(kept) == DumpScenario(sampled)
    assert override(sampled, {"controller": "pd_like"}).controller == PdLike()
    merged = override(sampled, {"controller": {"sampling_period": 5e-3}})
    assert merged.controller == SampledRobust(sampling_period=5e-3)
    with pytest.raises(scenario_module.ScenarioError, match="no longer a Scenario"):
        override(sampled, {"sampling_period": 1e-3})
    # The same rule for Scenario.WithController, which the studies use.
    assert sampled.WithController("sampled_robust").controller is sampled.controller
    assert sampled.WithController("robust").controller == Robust()
    assert sampled.WithController(PdLike()).controller == PdLike()
    with pytest.raises(ValueError, match=r"'pid' is not one of .*sliding_mode"):
        sampled.WithController("pid")


def test_the_paper_runs_name_the_three_laws_of_section_4():
    assert scenario_module.PAPER_CONTROLLERS == ("robust", "pd_like", "sliding_mode")
    assert set(scenario_module.PAPER_CONTROLLERS) < set(CONTROLLER_NAMES)
    for name in CONTROLLER_NAMES:
        assert ControllerFromName(name).name == name
