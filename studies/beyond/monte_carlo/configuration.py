"""The Monte Carlo study's configuration: its distributions file (YAML,
default monte_carlo.yaml next to this module, which documents the format and
the default ranges), validated into a StudyConfig."""

import copy
import dataclasses
import math
from pathlib import Path

import yaml

from diagrams.controller_variants import (
    BoundedRobust,
    Robust,
    SampledRobust,
    SampledSlidingMode,
)
from studies.beyond.monte_carlo.distributions import (
    ConfigError,
    Distribution,
    IsNumber,
    ParseDistribution,
)

__all__ = [
    "DEFAULT_CONFIG",
    "N",
    "CONTROLLERS",
    "PLANT_FACTORS",
    "FAULT_KINDS",
    "LAYOUT",
    "SUPPORTS",
    "StudyConfig",
    "ParseConfig",
    "LoadConfig",
]

#: The default distributions.
DEFAULT_CONFIG = Path(__file__).with_name("monte_carlo.yaml")
#: Reduced coordinates of the planar benchmark (base attitude, joint 1, joint 2).
N = 3
#: The controllers a study runs (--controller): the sampled-data robust law at
#: 1 kHz with the actuator, sensor and fault models, or the exact event-driven
#: loop with ideal actuators and sensors, or the bounded robust law or the
#: sampled sliding mode (the same realistic rows as sampled_robust, run by run).
CONTROLLERS = (
    SampledRobust.name, Robust.name, BoundedRobust.name, SampledSlidingMode.name,
)  # fmt: skip
#: The plant parameters that are sampled (factors on the nominal ones).
PLANT_FACTORS = ("m0", "m1", "m2", "mt", "I0", "I1", "I2", "It", "a3")
FAULT_KINDS = ("effectiveness", "bias", "stuck")

#: The YAML layout: section -> {key: kind}; kinds: "scalar" (one distribution),
#: "vector" (one per coordinate, or one for all), "probability", "number".
LAYOUT = {
    "plant": {name: "scalar" for name in (*PLANT_FACTORS, "qt_offset")},
    "initial": {"q0": "vector", "v0": "vector"},
    "disturbance": {"amplitude": "vector", "frequency": "vector", "offset": "vector"},
    "actuator": {
        "saturation_probability": "probability",
        "torque_limit": "vector",
        "rate_limit_probability": "probability",
        "rate_limit": "vector",
    },
    "sensor": {
        "q_noise_std": "vector",
        "v_noise_std": "vector",
        # One quantum for every coordinate (one encoder type), 0: none.
        "q_quantization": "scalar",
        "v_quantization": "scalar",
        "delay_samples": "scalar",
    },
    "fault": {
        "probability": "probability",
        "kind": "scalar",
        "coordinate": "scalar",
        "start_time": "scalar",
        "effectiveness": "scalar",
        "bias": "scalar",
    },
    "metrics": {
        "observer_tolerance": "number",
        "observer_window": "number",
        "divergence_bound": "number",
    },
}
_TOP = ("scenario", "horizon", "max_wall", *LAYOUT)

#: What the values of an input must be (what the Scenario accepts): every value
#: its distribution can draw is checked at load.
SUPPORTS = {
    ("actuator", "torque_limit"): (lambda x: x > 0, "> 0 (N m)"),
    ("actuator", "rate_limit"): (lambda x: x > 0, "> 0 (N m/s)"),
    ("sensor", "q_noise_std"): (lambda x: x >= 0, ">= 0 (rad)"),
    ("sensor", "v_noise_std"): (lambda x: x >= 0, ">= 0 (rad/s)"),
    ("sensor", "q_quantization"): (lambda x: x >= 0, ">= 0 (rad; 0: none)"),
    ("sensor", "v_quantization"): (lambda x: x >= 0, ">= 0 (rad/s; 0: none)"),
    ("fault", "effectiveness"): (lambda x: 0 <= x <= 1, "in [0, 1]"),
}


def _ParseVector(where: str, value) -> list[Distribution]:
    """One distribution per coordinate (a list of N) or one for all (drawn
    independently for each coordinate)."""
    if isinstance(value, list):
        if len(value) != N:
            raise ConfigError(
                f"{where}: {len(value)} distributions given; expected {N} (base "
                "attitude, joint 1, joint 2) or one for all coordinates"
            )
        return [ParseDistribution(f"{where}[{i}]", v) for i, v in enumerate(value)]
    return [ParseDistribution(where, value)]


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """The validated distributions file: `document` (the parsed YAML, what the
    workers receive) and its parsed distributions."""

    document: dict
    #: section -> key -> Distribution | [Distribution] | float.
    sections: dict
    source: str = "monte_carlo.yaml"

    def __post_init__(self):
        for section, keys in LAYOUT.items():
            missing = set(keys) - set(self.sections.get(section, {}))
            if missing:
                raise ConfigError(
                    f"{self.source}: {section} lacks {', '.join(sorted(missing))}"
                )

    def Horizon(self, *, quick: bool) -> float:
        return float(self.document["horizon"]["quick" if quick else "full"])


def _RequireKnownKeys(where: str, given: dict, keys) -> None:
    """A ConfigError naming `where` and the keys of `given` not in `keys`."""
    unknown = set(given) - set(keys)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(sorted(map(str, unknown)))}; "
            f"expected {', '.join(keys)}"
        )


def _CheckTop(document, source: str) -> None:
    """The document's top level: its keys, the scenario overrides, the horizon
    and the wall limit."""
    if not isinstance(document, dict):
        raise ConfigError(f"{source}: the document is not a mapping")
    _RequireKnownKeys(source, document, _TOP)
    for key in _TOP:
        if key not in document:
            raise ConfigError(f"{source}: {key} is missing")
    if not isinstance(document["scenario"], dict):
        raise ConfigError(f"{source}: scenario: {document['scenario']!r} is not a "
                          "mapping of Scenario keys")  # fmt: skip
    horizon = document["horizon"]
    if not (isinstance(horizon, dict) and set(horizon) == {"full", "quick"}) or not all(
        IsNumber(v) and v > 0 for v in horizon.values()
    ):
        raise ConfigError(
            f"{source}: horizon: {horizon!r} must be {{full: seconds, quick: "
            "seconds}}, both > 0"
        )
    if not (IsNumber(document["max_wall"]) and document["max_wall"] > 0):
        raise ConfigError(
            f"{source}: max_wall: {document['max_wall']!r} must be a number of "
            "seconds > 0"
        )


def _ParseSection(document: dict, section: str, source: str) -> dict:
    """key -> Distribution | [Distribution] | float of one section."""
    keys = LAYOUT[section]
    given = document[section]
    if not isinstance(given, dict):
        raise ConfigError(f"{source}: {section}: {given!r} is not a mapping")
    _RequireKnownKeys(f"{source}: {section}", given, keys)
    parsed = {}
    for key, kind in keys.items():
        where = f"{source}: {section}.{key}"
        if key not in given:
            raise ConfigError(f"{where} is missing")
        value = given[key]
        if kind == "probability":
            if not (IsNumber(value) and 0 <= value <= 1):
                raise ConfigError(f"{where}: {value!r} must be a number in [0, 1]")
            parsed[key] = float(value)
        elif kind == "number":
            if not (IsNumber(value) and value > 0):
                raise ConfigError(f"{where}: {value!r} must be a number > 0")
            parsed[key] = float(value)
        elif kind == "vector":
            parsed[key] = _ParseVector(where, value)
        else:
            parsed[key] = ParseDistribution(where, value)
    return parsed


def _CheckValues(sections: dict, source: str) -> None:
    """The values of the fault kind and coordinate and of the sensor delay."""
    fault = sections["fault"]
    for value in fault["kind"].parameters:
        if value not in FAULT_KINDS:
            raise ConfigError(
                f"{source}: fault.kind: {value!r} is not one of {FAULT_KINDS}"
            )
    for value in fault["coordinate"].parameters:
        if value not in range(N) or isinstance(value, bool):
            raise ConfigError(
                f"{source}: fault.coordinate: {value!r} is not a coordinate index "
                f"in 0..{N - 1}"
            )
    for value in sections["sensor"]["delay_samples"].parameters:
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            raise ConfigError(
                f"{source}: sensor.delay_samples: {value!r} is not a whole number "
                "of samples >= 0"
            )
    for key in ("kind", "coordinate"):
        if fault[key].kind != "choice" and fault[key].kind != "constant":
            raise ConfigError(f"{source}: fault.{key} must be a choice or a constant")


def _Extremes(distribution: Distribution) -> tuple:
    """The least and the greatest value `distribution` can draw (a normal of
    std > 0: -inf and inf)."""
    p = distribution.parameters
    if distribution.kind in ("uniform", "log_uniform"):
        return p[0], p[1]
    if distribution.kind == "normal":
        return (p[0], p[0]) if p[1] == 0 else (-math.inf, math.inf)
    if not all(IsNumber(v) for v in p):
        return p
    return min(p), max(p)


def _CheckSupports(sections: dict) -> None:
    """Every value the distributions of SUPPORTS can draw is one the Scenario
    accepts (a negative noise level or torque limit is refused here, not in
    every run)."""
    for (section, key), (accepts, expected) in SUPPORTS.items():
        given = sections[section][key]
        for distribution in given if isinstance(given, list) else [given]:
            for value in _Extremes(distribution):
                if not (IsNumber(value) and accepts(value)):
                    raise ConfigError(
                        f"{distribution.where}: {distribution.kind} "
                        f"{list(distribution.parameters)!r} can draw {value!r}; "
                        f"expected values {expected}"
                    )


def _CheckScenario(document: dict, source: str) -> None:
    """The scenario overrides make a Scenario with either controller (a typo or
    an out-of-range gain is refused here, not in every run)."""
    from diagrams.scenario import OverrideScenario, Scenario

    try:
        base = OverrideScenario(Scenario(), copy.deepcopy(document["scenario"]))
        for controller in CONTROLLERS:
            base.WithController(controller)
    except (ValueError, TypeError) as error:
        problem = str(error).splitlines()[0]
        raise ConfigError(f"{source}: scenario: {problem}") from None


def ParseConfig(document, *, source: str = "monte_carlo.yaml") -> StudyConfig:
    """Validates a parsed distributions file; a ConfigError names the file, the
    key and the value."""
    _CheckTop(document, source)
    sections = {section: _ParseSection(document, section, source) for section in LAYOUT}
    _CheckValues(sections, source)
    _CheckSupports(sections)
    _CheckScenario(document, source)
    return StudyConfig(document=document, sections=sections, source=source)


def LoadConfig(path: Path | None = None) -> StudyConfig:
    """Reads and validates a distributions file (default DEFAULT_CONFIG)."""
    path = DEFAULT_CONFIG if path is None else Path(path)
    try:
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as error:
        problem = str(error).splitlines()[0]
        raise ConfigError(f"{path}: cannot be read as YAML ({problem})") from None
    return ParseConfig(document, source=str(path))
