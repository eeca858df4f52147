"""The inputs of one Monte Carlo run: drawn from np.random.default_rng([seed,
index]) alone, so that a row is the same for any number of workers, any order
and any chunking (SampleInputs), and flattened into the row's input columns
(FlatInputs)."""

import numpy as np

from diagrams.controller_variants import ControllerFromName
from studies.beyond.monte_carlo.configuration import LAYOUT, N, StudyConfig
from studies.beyond.monte_carlo.distributions import Distribution

__all__ = [
    "CheckSeedAndIndex",
    "SampleInputs",
    "FlatInputs",
]


def CheckSeedAndIndex(seed, index) -> None:
    """A ValueError unless `seed` and `index` are ints >= 0."""
    for name, value in (("seed", seed), ("index", index)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{name}={value!r} must be an int >= 0")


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
    CheckSeedAndIndex(seed, index)
    rng = np.random.default_rng([seed, index])
    s = config.sections
    plant = {name: s["plant"][name].Sample(rng) for name in LAYOUT["plant"]}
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
        **{key: f[key].Sample(rng) for key in LAYOUT["fault"] if key != "probability"},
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


def FlatInputs(inputs: dict, *, controller: str) -> dict:
    """The row's input columns: plant factors and actual values, q0_i, v0_i,
    the disturbance, and (controller sampled_robust; None for robust, which
    does not apply them) the actuator, sensor and fault inputs."""
    row = {}
    for name, value in inputs["plant"].items():
        row[f"plant_{name}"] = value
    for section in ("initial", "disturbance"):
        for key, values in inputs[section].items():
            prefix = key if section == "initial" else f"disturbance_{key}"
            for i, value in enumerate(values):
                row[f"{prefix}_{i}"] = value
    # Only the sampled-data law runs with the actuator, sensor and fault models.
    realistic = ControllerFromName(controller).sampled_data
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
