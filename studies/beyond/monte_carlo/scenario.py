"""The Scenario of one Monte Carlo run: the ACTUAL plant of its sampled factors
(an SDF named by its content hash; the controller keeps the paper's NOMINAL
model), its initial state and disturbance and, for the sampled_robust
controller, its actuator, sensor and fault options."""

import copy
import dataclasses
import hashlib
from pathlib import Path

from studies.beyond.monte_carlo.configuration import (
    CONTROLLERS,
    PLANT_FACTORS,
    N,
    StudyConfig,
)
from studies.engine.run_store import WriteAtomically

__all__ = [
    "ActualParameters",
    "WriteActualModel",
    "RunScenario",
]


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


def _FaultOverrides(fault: dict) -> dict:
    """The Scenario's fault section for the sampled `fault`."""
    overrides = {"start_time": 0.0, "effectiveness": [], "bias": [], "stuck": []}
    if fault["faulted"]:
        i = fault["coordinate"]
        overrides["start_time"] = float(fault["start_time"])
        if fault["kind"] == "effectiveness":
            overrides["effectiveness"] = [1.0] * N
            overrides["effectiveness"][i] = float(fault["effectiveness"])
        elif fault["kind"] == "bias":
            overrides["bias"] = [0.0] * N
            overrides["bias"][i] = float(fault["bias"])
        else:
            overrides["stuck"] = [False] * N
            overrides["stuck"][i] = True
    return overrides


def _RealismOverrides(inputs: dict, sampling_period: float) -> dict:
    """The Scenario's actuator, sensor and fault sections for `inputs`."""
    a, s = inputs["actuator"], inputs["sensor"]

    def _Optional(values):
        # All zero (no noise, no quantum) switches that part off: empty list.
        return [] if all(v == 0 for v in values) else [float(v) for v in values]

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
        "fault": _FaultOverrides(inputs["fault"]),
    }


def RunScenario(config: StudyConfig, inputs: dict, *, controller: str,
                duration: float, models: Path):  # fmt: skip
    """The Scenario of one run: the file's scenario overrides, the actual plant
    of `inputs` (its SDF written to `models`), the nominal controller model,
    the sampled initial state and disturbance; for the sampled_robust
    controller the sampled-data robust law with the actuator, sensor and fault
    options, for robust the event-driven one without them."""
    from diagrams.scenario import (
        ControllerFromName,
        OverrideScenario,
        SampledRobust,
        Scenario,
    )

    if controller not in CONTROLLERS:
        raise ValueError(f"controller={controller!r} is not one of {CONTROLLERS}")
    plant_model = WriteActualModel(ActualParameters(inputs["plant"]), models)
    base = OverrideScenario(Scenario(), copy.deepcopy(config.document["scenario"]))
    sampled = ControllerFromName(controller).sampled_data
    overrides = {
        "plant_model": str(plant_model),
        "controller_model": "planar_free_flyer_nominal.sdf",
        "controller": controller,
        "q0": [float(x) for x in inputs["initial"]["q0"]],
        "v0": [float(x) for x in inputs["initial"]["v0"]],
        "disturbance": {
            "enabled": True,
            **{k: [float(x) for x in v] for k, v in inputs["disturbance"].items()},
        },
        "duration": float(duration),
    }
    if sampled:
        period = base.WithController(SampledRobust.name).controller.sampling_period
        overrides |= _RealismOverrides(inputs, period)
    return OverrideScenario(base, overrides)
