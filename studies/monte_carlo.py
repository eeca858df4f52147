"""Monte Carlo study of the robust fixed-time controller (30) on the planar
benchmark: over sampled plant parameters (the ACTUAL plant; the controller keeps
the paper's NOMINAL model), initial states, disturbances and, in the realistic
loop, actuator limits, sensor noise, quantization, delay and actuator faults,
how often does it settle, how fast, with how much torque, and when does it fail?

The distributions are a YAML file (default studies/monte_carlo.yaml, which
documents the format and the default ranges). Run k of seed S draws its inputs
from np.random.default_rng([S, k]) alone, so a row is the same for any number of
workers, any order and any chunking, and `--only-run K` reproduces row K.

Loops (--loop): "realistic" (the default) is the sampled-data robust controller
at 1 kHz with the sampled actuator and sensor models and faults (what a flight
computer runs); "ideal" is the event-driven exact integration with ideal
actuators and sensors (the paper's setting; the actuator, sensor and fault
inputs are drawn but not applied).

Writes DIR/monte_carlo/: runs.csv (one row per run: inputs and metrics; also
runs.parquet when pyarrow is importable), summary.json and summary.md
(percentiles, the failure rate with its 95% Wilson interval, per-factor
breakdowns, throughput), figures/ (ECDF of the settling time, histograms, the
worst runs' trajectories re-simulated from their rows, settling time against
the sampled parameters), models/ (each run's actual SDF, named by its content
hash) and runs/ (the run engine's store: an interrupted study resumes).
"""

import copy
import csv
import dataclasses
import hashlib
import io
import json
import math
import re
import time
import traceback
import warnings
from pathlib import Path

import numpy as np
import yaml

from studies.engine.command_line import CommandLineErrors, StudyParser, Workers
from studies.engine.run_store import Dumps, PrepareOutputFolder, WriteAtomically

__all__ = [
    "DEFAULT_CONFIG",
    "N",
    "RUN_FUNCTION",
    "LOOPS",
    "Z95",
    "PLANT_FACTORS",
    "FAULT_KINDS",
    "WORST_RUNS",
    "ConfigError",
    "Distribution",
    "ParseDistribution",
    "StudyConfig",
    "ParseConfig",
    "LoadConfig",
    "SampleInputs",
    "ActualParameters",
    "WriteActualModel",
    "RunScenario",
    "FlatInputs",
    "MovingAverage",
    "ObserverConvergenceTime",
    "DivergenceMonitor",
    "RunOne",
    "RunTask",
    "TIMING_COLUMNS",
    "WilsonInterval",
    "Failed",
    "FACTORS",
    "Summarize",
    "WriteRows",
    "SummaryMarkdown",
    "WorstRows",
    "SCATTER",
    "WriteFigures",
    "MakeExecutor",
    "run",
    "main",
]

#: The default distributions.
DEFAULT_CONFIG = Path(__file__).with_suffix(".yaml")
#: Reduced coordinates of the planar benchmark (base attitude, joint 1, joint 2).
N = 3
#: The run function the engine imports in its workers.
RUN_FUNCTION = "studies.monte_carlo:RunTask"
LOOPS = ("realistic", "ideal")
#: 1.96: the two-sided 95% normal quantile of the Wilson interval.
Z95 = 1.959963984540054
#: The plant parameters that are sampled (factors on the nominal ones).
PLANT_FACTORS = ("m0", "m1", "m2", "mt", "I0", "I1", "I2", "It", "a3")
FAULT_KINDS = ("effectiveness", "bias", "stuck")
#: Worst runs re-simulated for the trajectory figure.
WORST_RUNS = 4

# The YAML layout: section -> {key: kind}; kinds: "scalar" (one distribution),
# "vector" (one per coordinate, or one for all), "probability", "number".
_LAYOUT = {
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
_TOP = ("scenario", "horizon", "max_wall", *_LAYOUT)


class ConfigError(ValueError):
    """A distributions file that cannot be used; the message names the key."""


# Distributions.


@dataclasses.dataclass(frozen=True)
class Distribution:
    """One sampled input: kind "constant" (parameters [value]), "uniform" /
    "log_uniform" ([low, high], log_uniform needs 0 < low), "normal" ([mean,
    std], std >= 0) or "choice" (the values, with optional `weights` >= 0)."""

    kind: str
    parameters: tuple
    weights: tuple | None = None
    #: Where it was given (for error messages).
    where: str = "distribution"

    def __post_init__(self):
        kinds = ("constant", "uniform", "log_uniform", "normal", "choice")
        if self.kind not in kinds:
            raise ConfigError(f"{self.where}: kind {self.kind!r} is not one of {kinds}")
        p = self.parameters
        if self.kind == "choice":
            if not p:
                raise ConfigError(f"{self.where}: choice needs at least one value")
            if self.weights is not None:
                w = self.weights
                if len(w) != len(p) or not all(_IsNumber(x) and x >= 0 for x in w):
                    raise ConfigError(
                        f"{self.where}: weights {list(w)!r} must be {len(p)} numbers "
                        ">= 0, one per value"
                    )
                if sum(w) <= 0:
                    raise ConfigError(f"{self.where}: weights {list(w)!r} sum to 0")
            return
        if self.weights is not None:
            raise ConfigError(f"{self.where}: weights only go with choice")
        expected = 1 if self.kind == "constant" else 2
        if len(p) != expected or not all(_IsNumber(x) for x in p):
            raise ConfigError(
                f"{self.where}: {self.kind} takes {expected} finite number(s), got "
                f"{list(p)!r}"
            )
        if self.kind in ("uniform", "log_uniform") and not p[0] < p[1]:
            raise ConfigError(
                f"{self.where}: {self.kind} [{p[0]!r}, {p[1]!r}] needs low < high"
            )
        if self.kind == "log_uniform" and not p[0] > 0:
            raise ConfigError(
                f"{self.where}: log_uniform [{p[0]!r}, {p[1]!r}] needs 0 < low"
            )
        if self.kind == "normal" and p[1] < 0:
            raise ConfigError(f"{self.where}: normal std {p[1]!r} must be >= 0")

    def Sample(self, rng: np.random.Generator):
        """One draw; always exactly one call to `rng` (constants too), so that
        the draws after it do not depend on this input's kind."""
        u = rng.random()
        p = self.parameters
        if self.kind == "constant":
            return p[0]
        if self.kind == "uniform":
            return float(p[0] + (p[1] - p[0]) * u)
        if self.kind == "log_uniform":
            return float(
                math.exp(math.log(p[0]) + (math.log(p[1]) - math.log(p[0])) * u)
            )
        if self.kind == "normal":
            # The inverse CDF of one uniform draw (no scipy): Acklam's rational
            # approximation refined by one Halley step, exact to ~1e-15.
            return float(p[0] + p[1] * _NormalQuantile(u))
        weights = np.ones(len(p)) if self.weights is None else np.asarray(self.weights)
        cumulative = np.cumsum(weights) / weights.sum()
        k = min(int(np.searchsorted(cumulative, u, side="right")), len(p) - 1)
        return p[k]

    def Bounds(self) -> tuple[float, float] | None:
        """The support's (low, high) for numeric kinds; None for normal."""
        p = self.parameters
        if self.kind == "constant":
            return (p[0], p[0])
        if self.kind in ("uniform", "log_uniform"):
            return (p[0], p[1])
        if self.kind == "choice" and all(_IsNumber(x) for x in p):
            return (min(p), max(p))
        return None


def _IsNumber(value) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def _NormalQuantile(u: float) -> float:
    if u <= 0.0:
        return -math.inf
    if u >= 1.0:
        return math.inf
    a = (-39.69683028665376, 220.9460984245205, -275.9285104469687,
         138.3577518672690, -30.66479806614716, 2.506628277459239)  # fmt: skip
    b = (-54.47609879822406, 161.5858368580409, -155.6989798598866,
         66.80131188771972, -13.28068155288572)  # fmt: skip
    c = (-0.007784894002430293, -0.3223964580411365, -2.400758277161838,
         -2.549732539343734, 4.374664141464968, 2.938163982698783)  # fmt: skip
    d = (0.007784695709041462, 0.3224671290700398, 2.445134137142996,
         3.754408661907416)  # fmt: skip
    if u < 0.02425 or u > 1 - 0.02425:
        s = math.sqrt(-2 * math.log(min(u, 1 - u)))
        x = (((((c[0] * s + c[1]) * s + c[2]) * s + c[3]) * s + c[4]) * s + c[5]) / (
            (((d[0] * s + d[1]) * s + d[2]) * s + d[3]) * s + 1
        )
        x = x if u < 0.5 else -x
    else:
        s = u - 0.5
        r = s * s
        x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * s
        x /= ((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1
    # One Halley step on Phi(x) - u.
    e = 0.5 * math.erfc(-x / math.sqrt(2)) - u
    step = e * math.sqrt(2 * math.pi) * math.exp(x * x / 2)
    return x - step / (1 + x * step / 2)


def ParseDistribution(where: str, value) -> Distribution:
    """A Distribution from its YAML form (a number, or a one-key mapping
    uniform / log_uniform / normal / choice, choice with optional weights)."""
    if _IsNumber(value) or isinstance(value, str | bool):
        return Distribution("constant", (value,), where=where)
    if not isinstance(value, dict):
        raise ConfigError(
            f"{where}: {value!r} is not a distribution (a number or one of "
            "{uniform: [low, high]}, {log_uniform: [low, high]}, {normal: [mean, "
            "std]}, {choice: [values], weights: [w]})"
        )
    kinds = [key for key in value if key != "weights"]
    if len(kinds) != 1:
        raise ConfigError(
            f"{where}: {value!r} must have exactly one of the keys uniform, "
            "log_uniform, normal, choice (and weights only with choice)"
        )
    kind = kinds[0]
    parameters = value[kind]
    if not isinstance(parameters, list):
        raise ConfigError(f"{where}.{kind}: {parameters!r} is not a list")
    weights = value.get("weights")
    if weights is not None and not isinstance(weights, list):
        raise ConfigError(f"{where}.weights: {weights!r} is not a list")
    return Distribution(
        kind,
        tuple(parameters),
        None if weights is None else tuple(weights),
        where=where,
    )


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
        for section, keys in _LAYOUT.items():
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


def ParseConfig(document, *, source: str = "monte_carlo.yaml") -> StudyConfig:
    """Validates a parsed distributions file; a ConfigError names the file, the
    key and the value."""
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
        _IsNumber(v) and v > 0 for v in horizon.values()
    ):
        raise ConfigError(
            f"{source}: horizon: {horizon!r} must be {{full: seconds, quick: "
            "seconds}}, both > 0"
        )
    if not (_IsNumber(document["max_wall"]) and document["max_wall"] > 0):
        raise ConfigError(
            f"{source}: max_wall: {document['max_wall']!r} must be a number of "
            "seconds > 0"
        )
    sections = {}
    for section, keys in _LAYOUT.items():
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
                if not (_IsNumber(value) and 0 <= value <= 1):
                    raise ConfigError(f"{where}: {value!r} must be a number in [0, 1]")
                parsed[key] = float(value)
            elif kind == "number":
                if not (_IsNumber(value) and value > 0):
                    raise ConfigError(f"{where}: {value!r} must be a number > 0")
                parsed[key] = float(value)
            elif kind == "vector":
                parsed[key] = _ParseVector(where, value)
            else:
                parsed[key] = ParseDistribution(where, value)
        sections[section] = parsed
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


# Sampling.


def _DrawVector(distributions: list[Distribution], rng) -> list:
    # One distribution given for all coordinates: N independent draws of it.
    if len(distributions) == 1:
        distributions = distributions * N
    return [d.Sample(rng) for d in distributions]


def SampleInputs(config: StudyConfig, *, seed: int, index: int) -> dict:
    """The inputs of run `index` of study `seed`, drawn from
    np.random.default_rng([seed, index]) in a fixed order (every input is drawn,
    used or not): plant factors, initial state, disturbance, actuator, sensor,
    fault. Returns the nested draws (numbers, lists, strings)."""
    _CheckSeedAndIndex(seed, index)
    rng = np.random.default_rng([seed, index])
    s = config.sections
    plant = {name: s["plant"][name].Sample(rng) for name in _LAYOUT["plant"]}
    initial = {key: _DrawVector(s["initial"][key], rng) for key in ("q0", "v0")}
    disturbance = {
        key: _DrawVector(s["disturbance"][key], rng)
        for key in ("amplitude", "frequency", "offset")
    }
    a = s["actuator"]
    actuator = {
        "saturated": bool(rng.random() < a["saturation_probability"]),
        "torque_limit": _DrawVector(a["torque_limit"], rng),
        "rate_limited": bool(rng.random() < a["rate_limit_probability"]),
        "rate_limit": _DrawVector(a["rate_limit"], rng),
    }
    sensor = {key: _DrawVector(s["sensor"][key], rng) for key in ("q_noise_std",
              "v_noise_std")}  # fmt: skip
    for key in ("q_quantization", "v_quantization"):
        sensor[key] = [float(s["sensor"][key].Sample(rng))] * N
    sensor["delay_samples"] = int(s["sensor"]["delay_samples"].Sample(rng))
    # A full 63-bit draw: the noise seed of the sensor model.
    sensor["seed"] = int(rng.integers(0, 2**31 - 1))
    f = s["fault"]
    fault = {
        "faulted": bool(rng.random() < f["probability"]),
        **{key: f[key].Sample(rng) for key in _LAYOUT["fault"] if key != "probability"},
    }
    fault["coordinate"] = int(fault["coordinate"])
    return {
        "plant": plant,
        "initial": initial,
        "disturbance": disturbance,
        "actuator": actuator,
        "sensor": sensor,
        "fault": fault,
    }


def _CheckSeedAndIndex(seed, index) -> None:
    for name, value in (("seed", seed), ("index", index)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{name}={value!r} must be an int >= 0")


def ActualParameters(plant: dict):
    """The ACTUAL plant parameters: the nominal ones times the sampled factors
    (the target's mounting angle offset by qt_offset). Raises ValueError for
    parameters the model refuses (e.g. a mass <= 0)."""
    from models.parameters import NOMINAL_PARAMETERS

    values = dataclasses.asdict(NOMINAL_PARAMETERS)
    for name in PLANT_FACTORS:
        values[name] *= plant[name]
    values["qt"] += plant["qt_offset"]
    return type(NOMINAL_PARAMETERS)(**values)


def WriteActualModel(parameters, models: Path) -> Path:
    """Writes the SDF of `parameters` to models/<sha256 of its text>.sdf (once:
    runs with the same plant share it) and returns its absolute path."""
    from models.planar_sdf import MakePlanarFreeFlyerSdf

    text = MakePlanarFreeFlyerSdf(
        parameters, label="ACTUAL (Monte Carlo sample)", model_name="planar_free_flyer"
    )
    digest = hashlib.sha256(text.encode()).hexdigest()[:20]
    path = Path(models).resolve() / f"{digest}.sdf"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        WriteAtomically(path, text.encode())
    return path


def _RealismOverrides(inputs: dict, sampling_period: float) -> dict:
    """The Scenario's actuator, sensor and fault sections for `inputs`."""
    a, s, f = inputs["actuator"], inputs["sensor"], inputs["fault"]

    def _Optional(values):
        # All zero (no noise, no quantum) switches that part off: empty list.
        return [] if all(v == 0 for v in values) else [float(v) for v in values]

    fault = {"start_time": 0.0, "effectiveness": [], "bias": [], "stuck": []}
    if f["faulted"]:
        i = f["coordinate"]
        fault["start_time"] = float(f["start_time"])
        if f["kind"] == "effectiveness":
            fault["effectiveness"] = [1.0] * N
            fault["effectiveness"][i] = float(f["effectiveness"])
        elif f["kind"] == "bias":
            fault["bias"] = [0.0] * N
            fault["bias"][i] = float(f["bias"])
        else:
            fault["stuck"] = [False] * N
            fault["stuck"][i] = True
    return {
        "actuator": {
            "torque_limit": [float(x) for x in a["torque_limit"]]
            if a["saturated"]
            else [],
            "rate_limit": [float(x) for x in a["rate_limit"]]
            if a["rate_limited"]
            else [],
        },
        "sensor": {
            "q_noise_std": _Optional(s["q_noise_std"]),
            "v_noise_std": _Optional(s["v_noise_std"]),
            "q_quantization": _Optional(s["q_quantization"]),
            "v_quantization": _Optional(s["v_quantization"]),
            "delay": s["delay_samples"] * sampling_period,
            "seed": s["seed"],
        },
        "fault": fault,
    }


def RunScenario(config: StudyConfig, inputs: dict, *, loop: str, duration: float,
                models: Path):  # fmt: skip
    """The Scenario of one run: the file's scenario overrides, the actual plant
    of `inputs` (its SDF written to `models`), the nominal controller model,
    the sampled initial state and disturbance; for the realistic loop the
    sampled-data robust controller with the actuator, sensor and fault
    options, for the ideal loop the event-driven one without them."""
    from diagrams.scenario import OverrideScenario, Scenario

    if loop not in LOOPS:
        raise ValueError(f"loop={loop!r} is not one of {LOOPS}")
    plant_model = WriteActualModel(ActualParameters(inputs["plant"]), models)
    base = OverrideScenario(Scenario(), copy.deepcopy(config.document["scenario"]))
    overrides = {
        "plant_model": str(plant_model),
        "controller_model": "planar_free_flyer_nominal.sdf",
        "controller": "robust",
        "robust_integration": "sampled_data" if loop == "realistic" else "event_driven",
        "q0": [float(x) for x in inputs["initial"]["q0"]],
        "v0": [float(x) for x in inputs["initial"]["v0"]],
        "disturbance": {
            "enabled": True,
            **{k: [float(x) for x in v] for k, v in inputs["disturbance"].items()},
        },
        "duration": float(duration),
    }
    if loop == "realistic":
        fields = {field.name for field in dataclasses.fields(Scenario)}
        missing = {"actuator", "sensor", "fault"} - fields
        if missing:
            raise RuntimeError(
                f"the realistic loop needs the Scenario options "
                f"{', '.join(sorted(missing))}, which this version of "
                "diagrams/scenario.py does not have; use --loop ideal"
            )
        overrides |= _RealismOverrides(inputs, base.sampling_period)
    return OverrideScenario(base, overrides)


def FlatInputs(inputs: dict, *, loop: str) -> dict:
    """The row's input columns: plant factors and actual values, q0_i, v0_i,
    the disturbance, and (realistic loop; None in the ideal loop, where they are
    not applied) the actuator, sensor and fault inputs."""
    row = {}
    for name, value in inputs["plant"].items():
        row[f"plant_{name}"] = value
    for section in ("initial", "disturbance"):
        for key, values in inputs[section].items():
            prefix = key if section == "initial" else f"disturbance_{key}"
            for i, value in enumerate(values):
                row[f"{prefix}_{i}"] = value
    realistic = loop == "realistic"
    a, s, f = inputs["actuator"], inputs["sensor"], inputs["fault"]
    row["saturated"] = a["saturated"] and realistic
    row["rate_limited"] = a["rate_limited"] and realistic
    for i in range(N):
        row[f"torque_limit_{i}"] = a["torque_limit"][i] if row["saturated"] else None
    for i in range(N):
        row[f"rate_limit_{i}"] = a["rate_limit"][i] if row["rate_limited"] else None
    for key in ("q_noise_std", "v_noise_std", "q_quantization", "v_quantization"):
        for i in range(N):
            row[f"sensor_{key}_{i}"] = s[key][i] if realistic else None
    row["sensor_delay_samples"] = s["delay_samples"] if realistic else None
    row["sensor_seed"] = s["seed"] if realistic else None
    faulted = f["faulted"] and realistic
    row["fault_kind"] = f["kind"] if faulted else "none"
    row["fault_coordinate"] = f["coordinate"] if faulted else None
    row["fault_start_time"] = f["start_time"] if faulted else None
    size = {"effectiveness": f["effectiveness"], "bias": f["bias"], "stuck": None}
    row["fault_size"] = size[f["kind"]] if faulted else None
    return row


# One run.


def MovingAverage(t, x, window: float) -> np.ndarray:
    """The mean of x (N, n) over [t - window, t] (from t[0] at the start),
    trapezoidal, at each sample time t (N,) (any spacing)."""
    t = np.asarray(t, float)
    x = np.asarray(x, float).reshape(len(t), -1)
    steps = np.diff(t)[:, None] * 0.5 * (x[1:] + x[:-1])
    integral = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(steps, axis=0)])
    start = np.maximum(t - window, t[0])
    before = np.column_stack(
        [np.interp(start, t, integral[:, i]) for i in range(x.shape[1])]
    )
    span = (t - start)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(span > 0, (integral - before) / np.where(span > 0, span, 1), x)


def ObserverConvergenceTime(
    t, delta, deltahat, tolerance: float, *, window: float = 0.0
) -> float | None:
    """The first time after which max_i |deltahat_i - delta_i| (averaged over
    the last `window` s: a sampled observer chatters around delta) stays <=
    `tolerance` at the logged samples: t[0] if it always is, None if it is
    above at the last sample (or not finite)."""
    error = np.asarray(deltahat, float) - np.asarray(delta, float)
    if window > 0:
        error = MovingAverage(t, error, window)
    error = np.max(np.abs(error), axis=1)
    above = np.flatnonzero(~(error <= tolerance))  # NaN counts as above
    if len(above) == 0:
        return float(t[0])
    k = above[-1]
    return None if k == len(t) - 1 else float(t[k + 1])


def _Metrics(result, config: StudyConfig, diverged: str | None = None) -> dict:
    """The row's metrics of `result`; `diverged` is DivergenceMonitor's reason
    for stopping the run (None: it ran to its end or hit the wall limit)."""
    m = result.metrics
    signals = result.signals
    q_e = signals["q"] - signals["q_d"]
    finite = bool(np.isfinite(signals["q"]).all() and np.isfinite(signals["v"]).all())
    final = float(np.max(np.abs(q_e[-1]))) if finite else None
    bound = config.sections["metrics"]["divergence_bound"]
    if diverged is not None:
        status, reason = "diverged", diverged
    elif not result.complete:
        status, reason = "failed", f"wall limit: {result.stopped}"
    elif not finite:
        status, reason = "diverged", "non-finite state"
    elif final > bound:
        status, reason = "diverged", f"final max |q_e| = {final:.3g} rad > {bound:g}"
    else:
        status, reason = "ok", ""
    violations = m.get("observer_condition_violations")
    applied = signals.get("tau_applied")
    row = {
        "status": status,
        "reason": reason,
        "settled": status == "ok" and m["settling_time_1e-3"] is not None,
        "settling_time_1e-3": m["settling_time_1e-3"],
        "settling_time_1e-4": m["settling_time_1e-4"],
        "iae_q": float(sum(m["iae_q"])) if "iae_q" in m else None,
        "itae_q": float(sum(m["itae_q"])) if "itae_q" in m else None,
        "iae_v": float(sum(m["iae_v"])) if "iae_v" in m else None,
        "max_abs_tau": float(max(m["max_abs_tau"])),
        **{f"max_abs_tau_{i}": float(v) for i, v in enumerate(m["max_abs_tau"])},
        # The torque the plant receives (logged when actuator or fault options
        # are on; None: the commanded one).
        "max_abs_tau_applied": (
            float(np.max(np.abs(applied))) if applied is not None else None
        ),
        **{
            f"max_abs_tau_applied_{i}": (
                float(np.max(np.abs(applied[:, i]))) if applied is not None else None
            )
            for i in range(N)
        },
        "final_error": final,
        "observer_convergence_time": ObserverConvergenceTime(
            result.t,
            signals["delta"],
            signals["deltahat"],
            config.sections["metrics"]["observer_tolerance"],
            window=config.sections["metrics"]["observer_window"],
        ),
        # Logged by the event-driven loop only (None: not checked).
        "observer_condition_violation_time": (
            None
            if violations is None
            else float(sum(v["total_time"] for v in violations.values()))
        ),
        "simulated_seconds": float(result.t[-1] - result.t[0]),
        "steps": result.integrator["steps"],
    }
    return row


class DivergenceMonitor:
    """The Simulator monitor of one run: stops it at the first step where
    max_i |q_e,i| exceeds `bound` (rad) or q is not finite (`reason` then says
    where), and at the wall limit (studies.common.ProgressReporter). A diverging
    run would otherwise go on to its horizon at many times a settling run's cost
    (up to 25 times in a 200-run study), saying nothing more."""

    def __init__(self, closed_loop, *, bound: float, duration: float, max_wall):
        from studies.engine.simulation import ProgressReporter

        self._bound = bound
        self._progress = ProgressReporter(
            "run", duration, enabled=False, max_wall=max_wall
        )
        self._q, self._q_d = closed_loop.ports["q"], closed_loop.ports["q_d"]
        self.reason = None

    def _Eval(self, port, context) -> np.ndarray:
        return port.Eval(port.get_system().GetMyContextFromRoot(context))

    def __call__(self, context):
        from pydrake.systems.framework import EventStatus

        q_e = self._Eval(self._q, context) - self._Eval(self._q_d, context)
        size = float(np.max(np.abs(q_e)))
        if not size <= self._bound:  # NaN included
            self.reason = (
                f"max |q_e| = {size:.3g} rad > {self._bound:g} at "
                f"t = {context.get_time():.4g} s (stopped there)"
            )
            return EventStatus.ReachedTermination(None, self.reason)
        return self._progress(context)


def _Simulate(scenario, config: StudyConfig, max_wall: float):
    """(result, warnings, divergence reason or None) of one run."""
    from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loop = MakeClosedLoop(scenario)
        monitor = DivergenceMonitor(
            loop,
            bound=config.sections["metrics"]["divergence_bound"],
            duration=scenario.duration,
            max_wall=max_wall,
        )
        result = SimulateClosedLoop(loop, monitor=monitor)
    return result, [str(w.message) for w in caught], monitor.reason


def RunOne(
    seed: int,
    index: int,
    *,
    config: StudyConfig,
    loop: str = "realistic",
    duration: float,
    models: Path,
    max_wall: float | None = None,
    keep_arrays: bool = False,
) -> dict:
    """Row `index` of study `seed`: its inputs (drawn from
    default_rng([seed, index])) and metrics. A run that fails (a parameter the
    model refuses, a Drake error, the wall limit) or diverges is a row with its
    status and reason, never an exception. With keep_arrays, the row also has
    "arrays" (t, q, q_d, tau: for figures; not JSON-able)."""
    start, cpu = time.perf_counter(), time.process_time()
    inputs = SampleInputs(config, seed=seed, index=index)
    row = {"run_index": index, "seed": seed, "loop": loop, "duration": duration}
    row |= FlatInputs(inputs, loop=loop)
    max_wall = config.document["max_wall"] if max_wall is None else max_wall
    arrays = None
    try:
        scenario = RunScenario(config, inputs, loop=loop, duration=duration,
                               models=models)  # fmt: skip
        row["plant_model"] = Path(scenario.plant_model).name
        result, messages, diverged = _Simulate(scenario, config, max_wall)
        row |= _Metrics(result, config, diverged)
        # Whether a limit was active: the command went beyond it at some time.
        row["saturation_reached"] = bool(row["saturated"]) and any(
            row[f"max_abs_tau_{i}"] > row[f"torque_limit_{i}"] for i in range(N)
        )
        row["warnings"] = " | ".join(sorted(set(messages)))
        if keep_arrays:
            arrays = {"t": result.t} | {
                k: result.signals[k] for k in ("q", "q_d", "tau")
            }
    except Exception as error:
        reason = f"{type(error).__name__}: {error}".splitlines()[0]
        row |= {"status": "failed", "settled": False, "reason": reason}
        row["traceback"] = "".join(traceback.format_exception(error)[-3:])
    row["wall_seconds"] = time.perf_counter() - start
    row["cpu_seconds"] = time.process_time() - cpu
    if keep_arrays:
        row["arrays"] = arrays
    return row


def RunTask(*, seed, index, config, loop, duration, models, max_wall) -> dict:
    """The engine's task: RunOne from JSON arguments (`config` the parsed
    distributions document)."""
    return RunOne(
        seed,
        index,
        config=ParseConfig(config),
        loop=loop,
        duration=duration,
        models=Path(models),
        max_wall=max_wall,
    )


# The study's outputs.

#: Columns whose values depend on the machine, not on the inputs.
TIMING_COLUMNS = ("wall_seconds", "cpu_seconds", "engine_wall_seconds")


def WilsonInterval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion k/n ((0, 1) for n = 0)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denominator = 1 + z * z / n
    center = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, center - half), min(1.0, center + half))


def _Percentiles(values) -> dict:
    values = np.asarray([v for v in values if v is not None], float)
    if len(values) == 0:
        return {"n": 0}
    levels = (5, 25, 50, 75, 95, 99)
    return {
        "n": int(len(values)),
        **{f"p{p}": float(np.percentile(values, p)) for p in levels},
        "max": float(values.max()),
        "mean": float(values.mean()),
    }


def _Rate(rows, predicate) -> dict:
    n = len(rows)
    k = sum(1 for row in rows if predicate(row))
    low, high = WilsonInterval(k, n)
    return {"n": n, "k": k, "rate": k / n if n else None, "ci95": [low, high]}


def Failed(row: dict) -> bool:
    """A failure: the run did not settle to 1e-3 rad (within its horizon), or it
    failed or diverged."""
    return not row.get("settled", False)


#: Per-factor breakdowns: name -> row -> group label.
FACTORS = {
    "fault": lambda r: "fault" if r.get("fault_kind", "none") != "none" else "no fault",
    "fault_kind": lambda r: r.get("fault_kind", "none"),
    "saturation": lambda r: "saturated" if r.get("saturated") else "no torque limit",
    "saturation_reached": lambda r: (
        "a limit reached" if r.get("saturation_reached") else "no limit reached"
    ),
    "rate_limit": lambda r: "rate limited" if r.get("rate_limited") else "none",
    "sensor_delay_samples": lambda r: str(r.get("sensor_delay_samples")),
    "target_mass_factor": lambda r: (
        "mt >= 1.5 nominal" if r["plant_mt"] >= 1.5 else "mt < 1.5 nominal"
    ),
}


def Summarize(rows: list[dict], *, study: dict | None = None) -> dict:
    """The summary of `rows`: status counts, the failure rate (not settled to
    1e-3 rad, failed or diverged) with its 95% Wilson interval, percentiles of
    the settling times and peak torques over the settled runs, per-factor
    breakdowns of the settled fraction."""
    settled = [row for row in rows if row.get("settled")]
    statuses = {}
    for row in rows:
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    breakdowns = {}
    for name, group in FACTORS.items():
        groups = {}
        for row in rows:
            try:
                label = group(row)
            except (KeyError, TypeError):
                continue
            groups.setdefault(label, []).append(row)
        breakdowns[name] = {
            label: _Rate(members, lambda r: r.get("settled", False))
            for label, members in sorted(groups.items())
        }
    return {
        **(study or {}),
        "runs": len(rows),
        "status": statuses,
        "failure": _Rate(rows, Failed),
        "settling_time_1e-3": _Percentiles(r["settling_time_1e-3"] for r in settled),
        "settling_time_1e-4": _Percentiles(r["settling_time_1e-4"] for r in settled),
        "max_abs_tau": _Percentiles(r["max_abs_tau"] for r in settled),
        "max_abs_tau_applied": _Percentiles(
            r.get("max_abs_tau_applied") for r in settled
        ),
        "observer_convergence_time": _Percentiles(
            r.get("observer_convergence_time") for r in settled
        ),
        "settled_by_factor": breakdowns,
        "failure_reasons": _Reasons(rows),
    }


#: A number in a failure reason (not a digit of a name such as m0).
_NUMBER = re.compile(r"(?<![A-Za-z_])[-+]?\d+(\.\d*)?(e[-+]?\d+)?")


def _Reasons(rows) -> dict:
    """How many runs failed for each reason, the numbers in it replaced by #
    (so that "final max |q_e| = 6.25 rad" and "= 8.77 rad" count together)."""
    reasons = {}
    for row in rows:
        if row["status"] != "ok":
            reason = _NUMBER.sub("#", row.get("reason", ""))[:120]
            reasons[reason] = reasons.get(reason, 0) + 1
        elif not row.get("settled"):
            reasons["not settled within the horizon"] = (
                reasons.get("not settled within the horizon", 0) + 1
            )
    return reasons


def _Columns(rows: list[dict]) -> list[str]:
    columns = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    return columns


def WriteRows(folder: Path, rows: list[dict]) -> list[Path]:
    """runs.csv (empty cells for None) and, if pyarrow is importable,
    runs.parquet."""
    columns = _Columns(rows)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    paths = [WriteAtomically(folder / "runs.csv", buffer.getvalue().encode())]
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        return paths
    table = pyarrow.Table.from_pylist([{k: r.get(k) for k in columns} for r in rows])
    sink = pyarrow.BufferOutputStream()
    pyarrow.parquet.write_table(table, sink)
    paths.append(WriteAtomically(folder / "runs.parquet", sink.getvalue().to_pybytes()))
    return paths


def _Format(value, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def SummaryMarkdown(summary: dict) -> str:
    failure = summary["failure"]
    low, high = failure["ci95"]
    lines = [
        f"# Monte Carlo study: {summary['runs']} runs, loop {summary.get('loop')}, "
        f"seed {summary.get('seed')}, {summary.get('duration')} s horizon",
        "",
        f"Status: {', '.join(f'{k} {v}' for k, v in summary['status'].items())}.",
        "",
        f"Failure rate (not settled to 1e-3 rad within the horizon, failed or "
        f"diverged): {failure['k']}/{failure['n']} = {_Format(failure['rate'])} "
        f"(95% Wilson interval [{low:.3g}, {high:.3g}]).",
        "",
        "| metric (settled runs) | n | p5 | p25 | p50 | p75 | p95 | p99 | max |",
        "|---|--:|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for key in ("settling_time_1e-3", "settling_time_1e-4", "max_abs_tau",
                "max_abs_tau_applied", "observer_convergence_time"):  # fmt: skip
        p = summary[key]
        cells = [_Format(p.get(k)) for k in ("p5", "p25", "p50", "p75", "p95", "p99",
                                              "max")]  # fmt: skip
        lines.append(f"| {key} | {p['n']} | " + " | ".join(cells) + " |")
    lines += ["", "Settled fraction by factor:", "",
              "| factor | group | settled | n | fraction | 95% interval |",
              "|---|---|--:|--:|--:|---|"]  # fmt: skip
    for factor, groups in summary["settled_by_factor"].items():
        for label, rate in groups.items():
            lo, hi = rate["ci95"]
            lines.append(
                f"| {factor} | {label} | {rate['k']} | {rate['n']} | "
                f"{_Format(rate['rate'])} | [{lo:.3g}, {hi:.3g}] |"
            )
    if summary["failure_reasons"]:
        lines += ["", "Failure reasons:", ""]
        lines += [f"- {count} x {reason}" for reason, count in
                  summary["failure_reasons"].items()]  # fmt: skip
    if "throughput" in summary:
        t = summary["throughput"]
        lines += [
            "",
            f"Throughput: {_Format(t['runs_per_minute'])} runs/min (workers: "
            f"{t['workers']}; {_Format(t['study_wall_seconds'])} s wall "
            f"for {t['runs_computed']} computed runs; CPU "
            f"{_Format(t['cpu_seconds_per_run'])} s per run).",
        ]
    return "\n".join(lines) + "\n"


def WorstRows(rows: list[dict], count: int) -> list[dict]:
    """The `count` worst runs: failed/diverged first, then unsettled (largest
    final error), then the slowest to settle."""

    def Badness(row):
        if row["status"] != "ok":
            return (2, 0.0)
        if not row["settled"]:
            return (1, row.get("final_error") or 0.0)
        return (0, row["settling_time_1e-3"])

    return sorted(rows, key=Badness, reverse=True)[:count]


#: The sampled parameters of the scatter figure.
SCATTER = ("plant_mt", "plant_It", "plant_I0", "plant_a3", "disturbance_amplitude_0",
           "disturbance_frequency_0", "q0_0", "torque_limit_0")  # fmt: skip


def WriteFigures(folder: Path, rows: list[dict], worst: dict[int, dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from studies.paper.figures import SaveFigure

    figures = folder / "figures"
    duration = max(row["duration"] for row in rows)
    # ECDF of the settling time; unsettled runs never reach it, so the curve
    # ends at the settled fraction.
    figure, axis = plt.subplots(figsize=(6, 4))
    for label in ("1e-3", "1e-4"):
        times = np.sort([r[f"settling_time_{label}"] for r in rows if r.get("settled")
                         and r.get(f"settling_time_{label}") is not None])  # fmt: skip
        if len(times):
            fraction = np.arange(1, len(times) + 1) / len(rows)
            axis.step(times, fraction, where="post", label=f"|q_e| < {label} rad")
    axis.set_xlim(0, duration)
    axis.set_ylim(0, 1.02)
    axis.set_xlabel("settling time (s)")
    axis.set_ylabel("fraction of all runs settled")
    axis.set_title(f"ECDF of the settling time ({len(rows)} runs)")
    axis.grid(alpha=0.3)
    if axis.get_legend_handles_labels()[0]:
        axis.legend()
    SaveFigure(figure, figures, "settling_time_ecdf")

    figure, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    for axis, key, label in zip(
        axes,
        ("settling_time_1e-3", "max_abs_tau", "observer_convergence_time"),
        ("settling time 1e-3 (s)", "max |tau| commanded (N m)",
         "observer convergence (s)"),
        strict=True,
    ):  # fmt: skip
        values = [
            r.get(key) for r in rows if r.get("settled") and r.get(key) is not None
        ]
        axis.hist(values, bins=30, color="C0")
        axis.set_xlabel(label)
        axis.set_ylabel("runs")
    figure.suptitle("Settled runs")
    figure.tight_layout()
    SaveFigure(figure, figures, "histograms")

    figure, axes = plt.subplots(2, 4, figsize=(14, 6), sharey=True)
    for axis, key in zip(axes.flat, SCATTER, strict=True):
        ok = [r for r in rows if r.get(key) is not None]
        x = [r[key] for r in ok]
        y = [r["settling_time_1e-3"] if r.get("settled") else duration for r in ok]
        colors = ["C0" if r.get("settled") else "C3" for r in ok]
        axis.scatter(x, y, s=8, c=colors)
        axis.set_xlabel(key)
    for axis in axes[:, 0]:
        axis.set_ylabel("settling time 1e-3 (s)\n(red: not settled)")
    figure.tight_layout()
    SaveFigure(figure, figures, "settling_time_scatter")

    if worst:
        figure, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for k, (index, row) in enumerate(worst.items()):
            arrays = row.get("arrays")
            if not arrays:
                continue
            t = arrays["t"]
            label = f"run {index}: {row['status']}"
            if not row["settled"]:
                label += ", not settled"
            error = np.max(np.abs(arrays["q"] - arrays["q_d"]), axis=1)
            axes[0].semilogy(t, error, color=f"C{k}", label=label)
            axes[1].plot(t, np.max(np.abs(arrays["tau"]), axis=1), color=f"C{k}")
        axes[0].axhline(1e-3, color="k", linestyle=":", linewidth=0.8)
        axes[0].set_ylabel("max_i |q_e,i| (rad)")
        axes[0].legend(fontsize=8)
        axes[1].set_ylabel("max_i |tau_i| commanded (N m)")
        axes[1].set_xlabel("t (s)")
        axes[0].set_title("The worst runs, re-simulated from their rows")
        figure.tight_layout()
        SaveFigure(figure, figures, "worst_runs")


def _EngineFailedRow(config, *, seed, index, loop, duration, error) -> dict:
    """The row of a run the engine could not run (its worker died): its inputs
    and the engine's reason."""
    row = {"run_index": index, "seed": seed, "loop": loop, "duration": duration}
    row |= FlatInputs(SampleInputs(config, seed=seed, index=index), loop=loop)
    reason = (error or "the engine could not run it").splitlines()[0]
    return row | {"status": "failed", "settled": False, "reason": reason}


def MakeExecutor(scheduler: str):
    """A concurrent.futures executor on the Dask cluster at `scheduler`."""
    try:
        import distributed
    except ImportError:
        raise RuntimeError(
            "--scheduler needs Dask's distributed package: pip install "
            "'fixed-time-space-manipulator[montecarlo]'"
        ) from None
    client = distributed.Client(scheduler)
    return client, client.get_executor()


def run(
    *,
    runs: int,
    seed: int,
    out: Path,
    config: StudyConfig | None = None,
    loop: str = "realistic",
    quick: bool = False,
    duration: float | None = None,
    workers: int | None = None,
    executor=None,
    max_wall: float | None = None,
    progress: bool = True,
    worst: int = WORST_RUNS,
    figures: bool = True,
) -> dict:
    """Runs the study (runs 0..runs-1 of `seed`) through the run engine and
    writes its outputs to out/monte_carlo; returns {"rows", "summary"}.
    `duration` (s) overrides the file's horizon (full, or quick with `quick`)."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs={runs!r} must be an int >= 1")
    _CheckSeedAndIndex(seed, 0)
    if loop not in LOOPS:
        raise ValueError(f"loop={loop!r} is not one of {LOOPS}")
    from studies.engine.run_engine import RunTasks, Task

    config = LoadConfig() if config is None else config
    duration = config.Horizon(quick=quick) if duration is None else float(duration)
    folder = PrepareOutputFolder(Path(out) / "monte_carlo")
    models = (folder / "models").resolve()
    arguments = {"config": config.document, "loop": loop, "duration": duration,
                 "models": str(models), "seed": seed,
                 "max_wall": config.document["max_wall"] if max_wall is None
                 else float(max_wall)}  # fmt: skip
    tasks = [Task(f"run_{index:06d}", RUN_FUNCTION, arguments | {"index": index})
             for index in range(runs)]  # fmt: skip
    start = time.perf_counter()
    records = RunTasks(
        tasks,
        store=folder / "runs",
        workers=workers,
        executor=executor,
        progress=progress,
        label="monte_carlo",
    )
    study_wall = time.perf_counter() - start
    rows = []
    for index, task in enumerate(tasks):
        record = records[task.key]
        if record["status"] == "ok":
            row = dict(record["result"])
        else:
            row = _EngineFailedRow(
                config,
                seed=seed,
                index=index,
                loop=loop,
                duration=duration,
                error=record["error"],
            )
        row["engine_wall_seconds"] = record["wall_seconds"]
        row["reused"] = record["reused"]
        rows.append(row)
    computed = [r for r in rows if not r["reused"]]
    if executor is not None:
        parallel = f"a {type(executor).__name__}"
    else:
        parallel = workers if workers else "every core"
    study = {"seed": seed, "loop": loop, "duration": duration, "quick": quick,
             "config": config.source}  # fmt: skip
    summary = Summarize(rows, study=study)
    summary["throughput"] = {
        "workers": parallel,
        "runs_computed": len(computed),
        "study_wall_seconds": study_wall,
        "runs_per_minute": 60 * len(computed) / study_wall if computed else None,
        "wall_seconds_per_run": float(np.mean([r.get("wall_seconds", 0) for r in
                                               computed])) if computed else None,
        "cpu_seconds_per_run": float(np.mean([r.get("cpu_seconds", 0) or 0 for r in
                                              computed])) if computed else None,
    }  # fmt: skip
    WriteRows(folder, [{k: v for k, v in row.items() if k != "traceback"}
                       for row in rows])  # fmt: skip
    WriteAtomically(folder / "summary.json", (Dumps(summary) + "\n").encode())
    WriteAtomically(folder / "summary.md", SummaryMarkdown(summary).encode())
    if figures:
        # The worst runs again, from their rows alone, with their arrays kept.
        worst_rows = {}
        for row in WorstRows(rows, worst):
            worst_rows[row["run_index"]] = RunOne(
                seed, row["run_index"], config=config, loop=loop, duration=duration,
                models=models, max_wall=arguments["max_wall"], keep_arrays=True,
            )  # fmt: skip
        WriteFigures(folder, rows, worst_rows)
    return {"rows": rows, "summary": summary}


def main(argv=None):
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--runs", type=int, required=True, help="number of runs (required)"
    )
    parser.add_argument(
        "--seed", type=int, required=True, help="the study's seed (required)"
    )
    parser.add_argument("--workers", type=Workers, default=None,
                        help="worker processes (default: every core; 1: serially "
                        "in this process)")  # fmt: skip
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the Dask cluster at ADDRESS (needs the "
                        "montecarlo extra); --workers is then ignored (default: "
                        "worker processes on this machine)")  # fmt: skip
    parser.add_argument(
        "--quick",
        action="store_true",
        help="the file's short horizon (12 s) instead of 30 s (default: 30 s)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.yaml",
        help="the distributions (default studies/monte_carlo.yaml)",
    )
    parser.add_argument("--out", type=Path, default=Path("output"),
                        help="output folder (default output); the study writes "
                        "OUT/monte_carlo")  # fmt: skip
    parser.add_argument("--loop", choices=LOOPS, default="realistic",
                        help="realistic (sampled-data, actuators, sensors, faults; "
                        "the default) or ideal (event-driven, exact)")  # fmt: skip
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds per run, overriding the horizon (default: the horizon)",
    )
    parser.add_argument(
        "--max-wall",
        type=float,
        default=None,
        metavar="SECONDS",
        help="wall-clock limit per run (default: the file's)",
    )
    parser.add_argument("--only-run", type=int, default=None, metavar="K",
                        help="only simulate run K (in this process) and print its "
                        "row as JSON (default: all runs)")  # fmt: skip
    parser.add_argument("--quiet", action="store_true",
                        help="no progress on stderr (default: progress)")  # fmt: skip
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error (default: "
                        "a one-line error)")  # fmt: skip
    arguments = parser.parse_args(argv)
    for flag, value in (("--duration", arguments.duration),
                        ("--max-wall", arguments.max_wall)):  # fmt: skip
        if value is not None and not (math.isfinite(value) and value > 0):
            parser.error(f"{flag} {value} must be a finite number > 0")
    client = None
    with CommandLineErrors(
        debug=arguments.debug, interrupted="interrupted; the runs that ended are kept"
    ):
        try:
            config = LoadConfig(arguments.config)
            duration = (
                config.Horizon(quick=arguments.quick)
                if arguments.duration is None
                else arguments.duration
            )
            if arguments.only_run is not None:
                folder = PrepareOutputFolder(arguments.out / "monte_carlo")
                row = RunOne(
                    arguments.seed,
                    arguments.only_run,
                    config=config,
                    loop=arguments.loop,
                    duration=duration,
                    models=(folder / "models").resolve(),
                    max_wall=arguments.max_wall,
                )
                print(json.dumps(row, indent=1, default=str))
                return row
            executor = None
            if arguments.scheduler is not None:
                client, executor = MakeExecutor(arguments.scheduler)
            result = run(
                runs=arguments.runs,
                seed=arguments.seed,
                out=arguments.out,
                config=config,
                loop=arguments.loop,
                quick=arguments.quick,
                duration=duration,
                workers=arguments.workers,
                executor=executor,
                max_wall=arguments.max_wall,
                progress=not arguments.quiet,
            )
            print(SummaryMarkdown(result["summary"]))
            return result
        finally:
            if client is not None:
                client.close()


if __name__ == "__main__":
    main()
