"""The robust fixed-time controller (30) against the PD-like (17) and
sliding-mode (39)-(40) controllers on the spatial benchmark (a 1500 kg
satellite, a 7-joint arm holding a captured 150 kg target), in both modes:

- free-flying: base attitude actuated, q = [roll, pitch, yaw, 7 joints]
  (n = 10), the attitude held at zero while the arm moves;
- free-floating: base unactuated, zero linear and angular momentum, q = the 7
  joints (n = 7); the base reorients by itself as the arm moves.

Each run tracks a capture trajectory: the arm carries the target from its
capture configuration CAPTURE to the berthing configuration BERTH along a
rest-to-rest move over MOVE_DURATION s, from an initial error (the paper's case 1
pattern, repeated over the n coordinates), under the paper's disturbance scaled
to n (`ScaledDisturbance`) and the nominal/actual model error of the spatial
benchmark. Integration is the Scenario's (the robust controller event-driven),
at an accuracy of at most SPATIAL_ACCURACY: the convergence study's spatial set
(python -m studies.convergence) finds the planar studies' 1e-5 within 0.37% of
its reference on these runs (the PD-like law's ITAE of v_e), 1e-6 within 0.1%.

Writes runs spatial_<mode>_<controller>.npz with their metrics.json entries,
figures spatial_<mode>_{errors,torques}.png/.pdf, spatial_free_floating_base.png
(the base's reorientation) and tables spatial_<mode>.{csv,md} (IAE, ITAE,
settling times, final error, peak torque), in figures/ and tables/.
"""

import copy
import dataclasses
from pathlib import Path

import numpy as np

from diagrams.scenario import (
    PAPER_CASES,
    PAPER_CONTROLLERS,
    DesiredTrajectory,
    ExternalDisturbance,
    Scenario,
)
from models import ResolveModelPath
from studies.engine.command_line import RunFromCommandLine
from studies.engine.common import LoadRun, RunStudy
from studies.engine.scenarios import FixedSettings
from studies.engine.simulation import DEFAULT_OPTIONS, RunOptions
from studies.engine.tables import WriteTable
from studies.paper.figures import (
    CONTROLLER_LABELS,
    CONTROLLER_STYLES,
    PlotBaseAttitude,
    PlotErrorNorms,
    PlotTorqueNorms,
    SaveFigure,
)
from systems.reduced_model_factory import LoadReducedModel

__all__ = [
    "MODES",
    "PLANT_MODEL",
    "CONTROLLER_MODEL",
    "CAPTURE",
    "BERTH",
    "MOVE_DURATION",
    "SPATIAL_ACCURACY",
    "PAPER_DISTURBANCE",
    "PLANAR_MODEL",
    "RUNS",
    "PaperCoordinate",
    "ScaledDisturbance",
    "SpatialScenario",
    "WriteFigures",
    "TableRows",
    "TABLE_HEADER",
    "WriteTables",
    "run",
    "main",
    "Runs",
    "FIXED",
    "SPATIAL_FIELDS",
]

MODES = ("free_flying", "free_floating")

#: The Scenario fields `SpatialScenario` sets to the spatial benchmark's.
SPATIAL_FIELDS = (
    "plant_model",
    "controller_model",
    "base_joint",
    "mode",
    "base_pose0",
    "q0",
    "v0",
    "desired",
    "disturbance",
)
_SETS = "the spatial study sets {} to the spatial benchmark's"
#: What the study sets in every run itself (refused in its scenario's settings).
FIXED = FixedSettings(
    {field: _SETS.format(field) for field in SPATIAL_FIELDS}  # fmt: skip
    | {"controller": "the spatial study runs its three controllers"},
    controllers=PAPER_CONTROLLERS,
    instead="python -m studies.run, with a --config of the spatial models, which "
    "simulates a scenario as written",
)
PLANT_MODEL = "spatial_free_flyer_actual.sdf"
CONTROLLER_MODEL = "spatial_free_flyer_nominal.sdf"
#: The arm's joint angles (rad) when the target is captured, and at berthing.
CAPTURE = (0.0, 0.6, 0.0, -0.9, 0.0, 0.5, 0.0)
BERTH = (0.8, 1.0, 0.3, -1.4, 0.2, 0.6, -0.3)
#: The capture move's duration (s), from t = 0.
MOVE_DURATION = 20.0
#: The loosest integrator accuracy of these runs: the loosest the convergence
#: study's spatial set finds within 0.1% of its reference.
SPATIAL_ACCURACY = 1e-6
#: Section 4's disturbance (amplitude, frequency, offset per planar coordinate)
#: and the planar nominal model's inertia at q = 0 per coordinate, which turn
#: it into an acceleration (see ScaledDisturbance).
PAPER_DISTURBANCE = ExternalDisturbance()
PLANAR_MODEL = "planar_free_flyer_nominal.sdf"

RUNS = {
    f"spatial_{mode}_{controller}": (mode, controller)
    for mode in MODES
    for controller in PAPER_CONTROLLERS
}


def PaperCoordinate(name: str, joint: int) -> int:
    """Which planar coordinate's disturbance a spatial coordinate gets: a base
    attitude angle the base's (0); arm joint k (0-based) joint 1 or 2 of the
    planar arm, alternately."""
    return 0 if name.startswith("base_") else 1 + joint % 2


def ScaledDisturbance(mode: str, q: np.ndarray) -> ExternalDisturbance:
    """The paper's disturbance scaled to the spatial model in `mode`: coordinate
    i gets the disturbance of planar coordinate j = PaperCoordinate(i) times
    M*_ii(q) / M*_planar,jj(0), i.e. the same acceleration per unit inertia as
    in Section 4, at the frequencies of Section 4."""
    nominal = LoadReducedModel(
        ResolveModelPath(CONTROLLER_MODEL), mode=mode, base_joint="rpy"
    )
    planar = LoadReducedModel(ResolveModelPath(PLANAR_MODEL))
    M_planar = np.diag(planar.CalcMassMatrixAndBiasTerm(np.zeros(3), np.zeros(3))[0])
    n = nominal.num_reduced()
    M = np.diag(nominal.CalcMassMatrixAndBiasTerm(q, np.zeros(n))[0])
    names = nominal.coordinate_names()
    joints = [i - (n - len(CAPTURE)) for i in range(n)]
    paper = PAPER_DISTURBANCE
    j = [PaperCoordinate(name, k) for name, k in zip(names, joints, strict=True)]
    scale = [M[i] / M_planar[j[i]] for i in range(n)]
    return ExternalDisturbance(
        amplitude=[paper.amplitude[j[i]] * scale[i] for i in range(n)],
        frequency=[paper.frequency[j[i]] for i in range(n)],
        offset=[paper.offset[j[i]] * scale[i] for i in range(n)],
    )


def SpatialScenario(base: Scenario, mode: str, controller: str) -> Scenario:
    """`base` (gains, integration, duration) on the spatial benchmark in
    `mode` with `controller`: capture move, initial error, scaled disturbance
    (the models, base joint, q0, v0, desired trajectory and disturbance of
    `base` are replaced, and its accuracy tightened to SPATIAL_ACCURACY if it is
    looser)."""
    if mode not in MODES:
        raise ValueError(f"mode={mode!r} is not one of {MODES}")
    attitude = [0.0, 0.0, 0.0] if mode == "free_flying" else []
    start = np.array(attitude + list(CAPTURE))
    goal = np.array(attitude + list(BERTH))
    n = len(start)
    q_error, v_error = (np.resize(values, n) for values in PAPER_CASES["case1"])
    config = copy.copy(base.simulator_config)
    config.accuracy = min(config.accuracy, SPATIAL_ACCURACY)
    return dataclasses.replace(
        base,
        simulator_config=config,
        plant_model=PLANT_MODEL,
        controller_model=CONTROLLER_MODEL,
        base_joint="rpy",
        mode=mode,
        base_pose0=[],
        controller=base.WithController(controller).controller,
        q0=(start + q_error).tolist(),
        v0=v_error.tolist(),
        desired=DesiredTrajectory(
            offset=start.tolist(), goal=goal.tolist(), move_duration=MOVE_DURATION
        ),
        disturbance=ScaledDisturbance(mode, start),
    )


def WriteFigures(out: Path, records: dict[str, dict]) -> None:
    figures = out / "figures"
    for mode in MODES:
        runs = {
            controller: LoadRun(out, records[name])
            for name, (m, controller) in RUNS.items()
            if m == mode and name in records
        }
        label = mode.replace("_", "-")
        SaveFigure(
            PlotErrorNorms(runs, CONTROLLER_STYLES, CONTROLLER_LABELS,
                           title=f"Spatial benchmark, {label}: tracking errors "
                           "along the capture move"),
            figures, f"spatial_{mode}_errors",
        )  # fmt: skip
        SaveFigure(
            PlotTorqueNorms(runs, CONTROLLER_STYLES, CONTROLLER_LABELS,
                            title=f"Spatial benchmark, {label}: control torques"),
            figures, f"spatial_{mode}_torques",
        )  # fmt: skip
        if mode == "free_floating":
            SaveFigure(
                PlotBaseAttitude(runs, CONTROLLER_STYLES, CONTROLLER_LABELS,
                                 title="Free-floating: the unactuated base "
                                 "reorients as the arm moves"),
                figures, "spatial_free_floating_base",
            )  # fmt: skip


def TableRows(records: dict[str, dict], mode: str) -> list[list]:
    rows = []
    for name, (m, controller) in RUNS.items():
        if m != mode or name not in records:
            continue
        record = records[name]
        rows.append([
            controller,
            sum(record["iae_q"]), sum(record["iae_v"]),
            sum(record["itae_q"]), sum(record["itae_v"]),
            record["settling_time_1e-3"], record["settling_time_1e-4"],
            max(record["final_abs_q_error"]), max(record["max_abs_tau"]),
        ])  # fmt: skip
    return rows


TABLE_HEADER = [
    "controller", "sum IAE q_e", "sum IAE v_e", "sum ITAE q_e", "sum ITAE v_e",
    "settling 1e-3 (s)", "settling 1e-4 (s)", "final max |q_e| (rad)",
    "max |tau| (N m)",
]  # fmt: skip


def WriteTables(out: Path, records: dict[str, dict]) -> None:
    for mode in MODES:
        WriteTable(out / "tables", f"spatial_{mode}", TABLE_HEADER,
                   TableRows(records, mode))  # fmt: skip


def Runs(scenario: Scenario) -> dict[str, Scenario]:
    """The study's runs: name -> the scenario each simulates."""
    return {
        name: SpatialScenario(scenario, mode, controller)
        for name, (mode, controller) in RUNS.items()
    }


def run(
    *, scenario: Scenario, out: Path, options: RunOptions = DEFAULT_OPTIONS
) -> dict[str, dict]:
    """Simulates the three controllers in both modes (`SpatialScenario` of
    `scenario`) and writes everything into `out`; each run is saved as soon as
    it ends."""
    return RunStudy(
        out, "spatial", Runs(scenario), WriteFigures, WriteTables, options=options
    )


def main(argv=None):
    return RunFromCommandLine(run, __doc__, argv, fixed=FIXED)
