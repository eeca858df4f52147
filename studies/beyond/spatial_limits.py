"""The robust fixed-time controller (30), the bounded robust controller and the
sampled sliding mode (39)-(40) on the spatial benchmark behind torque and rate
limits, in the sampled-data loop.

The runs are the spatial study's (studies.beyond.spatial: the capture move from
case 1's initial error pattern, the scaled disturbance, the nominal/actual model
error) with an actuator model per case of CASES: a torque limit per coordinate
(the base's attitude axes and the arm's joints) and a rate limit RATE_FACTOR
times it per second (the full torque in 1/RATE_FACTOR s). `beyond_authority`
gives the free-flying arm 5 N m, below the 6 N m the scaled disturbance
reaches on its second joint: no controller can hold that, the bounded one says
so (`authority_exceeded`), and only it runs there.

The horizon is the scenario's duration (`--duration`; `make spatial-limits`
gives 60 s, the move's 20 s and the bounded law's slower arrival under the
rate limits).

Writes runs spatial_limits_<case>_<controller>.npz with their metrics.json
entries, figures spatial_limits_<case>_errors.png/.pdf and the table
tables/spatial_limits.{csv,md} (settling times, final error, peak command and
applied torque, the coordinates whose authority the bounded controller
reported exceeded).
"""

import dataclasses
from pathlib import Path

from diagrams.scenario import Scenario
from studies.beyond.spatial import CAPTURE, MODES, SpatialScenario
from studies.beyond.spatial import FIXED as SPATIAL_FIXED
from studies.engine.command_line import RunFromCommandLine
from studies.engine.common import LoadRun, RunStudy
from studies.engine.scenarios import FixedSettings
from studies.engine.simulation import DEFAULT_OPTIONS, RunOptions
from studies.engine.tables import WriteTable
from studies.paper.figures import PlotErrorNorms, SaveFigure

__all__ = [
    "CONTROLLERS",
    "CASES",
    "RATE_FACTOR",
    "RUNS",
    "FIXED",
    "LimitsCase",
    "LimitedScenario",
    "Runs",
    "TABLE_HEADER",
    "TableRows",
    "WriteFigures",
    "WriteTables",
    "run",
    "main",
]

#: The controllers compared, all in the sampled-data loop.
CONTROLLERS = ("sampled_robust", "bounded_robust", "sampled_sliding_mode")
_LABELS = {
    "sampled_robust": "robust fixed-time (30), sampled-data",
    "bounded_robust": "bounded robust",
    "sampled_sliding_mode": "sliding mode (39), sampled-data",
}
_STYLES = {
    "sampled_robust": dict(color="C4", linestyle=(0, (5, 1))),
    "bounded_robust": dict(color="C0", linestyle="-"),
    "sampled_sliding_mode": dict(color="C2", linestyle="-."),
}
#: Each rate limit is RATE_FACTOR times its torque limit, per second.
RATE_FACTOR = 10.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class LimitsCase:
    """One benchmark's actuators: `mode` (studies.beyond.spatial.MODES), the
    torque limit of the base's attitude axes (free-flying only) and of the
    arm's joints (N m), and the controllers that run it."""

    mode: str
    base_limit: float | None
    joint_limit: float
    controllers: tuple[str, ...] = CONTROLLERS

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode={self.mode!r} is not one of {MODES}")
        if not self.controllers or not set(self.controllers) <= set(CONTROLLERS):
            raise ValueError(
                f"controllers={self.controllers!r}: expected one or more of "
                f"{CONTROLLERS}"
            )
        if (self.base_limit is None) != (self.mode == "free_floating"):
            raise ValueError(
                f"base_limit={self.base_limit!r} with mode={self.mode!r}: expected "
                "a base limit exactly where the base is actuated (free_flying)"
            )
        for name in ("base_limit", "joint_limit"):
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise ValueError(f"{name}={value!r} must be a torque > 0 (N m)")

    def TorqueLimits(self) -> list[float]:
        """One limit per coordinate: the base's three attitude axes (if
        actuated), then the arm's seven joints."""
        base = [] if self.base_limit is None else [self.base_limit] * 3
        return base + [self.joint_limit] * len(CAPTURE)

    def Describe(self) -> str:
        """ "base 200 N m, arm 40 N m" (the figures' titles)."""
        base = "" if self.base_limit is None else f"base {self.base_limit:g} N m, "
        return f"{base}arm {self.joint_limit:g} N m"


#: The free-floating arm behind 20 N m (a third of the event-driven (30)'s
#: peak without limits in the spatial study, 60 N m); the free-flying base
#: behind 200 N m (an eighth of its 1,673 N m) with the arm behind 40 N m; and
#: `beyond_authority`, that base with a 5 N m arm.
CASES = {
    "free_floating": LimitsCase(mode="free_floating", base_limit=None,
                                joint_limit=20.0),
    "free_flying": LimitsCase(mode="free_flying", base_limit=200.0, joint_limit=40.0),
    "beyond_authority": LimitsCase(mode="free_flying", base_limit=200.0,
                                   joint_limit=5.0, controllers=("bounded_robust",)),
}  # fmt: skip

RUNS = {
    f"spatial_limits_{case}_{controller}": (case, controller)
    for case, limits in CASES.items()
    for controller in limits.controllers
}

#: What the study sets in every run itself (refused in its scenario's settings).
FIXED = FixedSettings(
    {field: text.replace("spatial study", "spatial limits study")
     for field, text in SPATIAL_FIXED.fields.items()}
    | {"actuator": "the spatial limits study sets each case's torque and rate limits",
       "controller": "the spatial limits study runs its three controllers"},
    controllers=CONTROLLERS,
    instead=SPATIAL_FIXED.instead,
)  # fmt: skip


def LimitedScenario(base: Scenario, case: str, controller: str) -> Scenario:
    """The spatial study's scenario of CASES[case]'s mode with `controller`
    (`SpatialScenario` of `base`), behind that case's torque limits and rate
    limits RATE_FACTOR times them per second."""
    if case not in CASES:
        raise ValueError(f"case={case!r} is not one of {tuple(CASES)}")
    limits = CASES[case]
    scenario = SpatialScenario(base, limits.mode, controller)
    torque = limits.TorqueLimits()
    actuator = dataclasses.replace(
        scenario.actuator,
        torque_limit=torque,
        rate_limit=[RATE_FACTOR * limit for limit in torque],
    )
    return dataclasses.replace(scenario, actuator=actuator)


def Runs(scenario: Scenario) -> dict[str, Scenario]:
    """The study's runs: name -> the scenario each simulates."""
    return {
        name: LimitedScenario(scenario, case, controller)
        for name, (case, controller) in RUNS.items()
    }


TABLE_HEADER = [
    "case", "controller", "settling 1e-3 (s)", "settling 1e-4 (s)",
    "final max |q_e| (rad)", "max |tau| commanded (N m)", "max |tau| applied (N m)",
    "authority exceeded on",
]  # fmt: skip


def TableRows(records: dict[str, dict]) -> list[list]:
    """The table's rows (TABLE_HEADER), one per run of `records` in RUNS'
    order."""
    rows = []
    for name, (case, controller) in RUNS.items():
        if name not in records:
            continue
        record = records[name]
        exceeded = record.get("authority_exceeded_coordinates")
        rows.append([
            case, controller,
            record["settling_time_1e-3"], record["settling_time_1e-4"],
            max(record["final_abs_q_error"]), max(record["max_abs_tau"]),
            max(record["max_abs_tau_applied"]),
            "n/a" if exceeded is None else
            " ".join(f"q{i}" for i in exceeded) or "none",
        ])  # fmt: skip
    return rows


def WriteTables(out: Path, records: dict[str, dict]) -> None:
    """OUT/tables/spatial_limits.{csv,md}."""
    WriteTable(out / "tables", "spatial_limits", TABLE_HEADER, TableRows(records))


def WriteFigures(out: Path, records: dict[str, dict]) -> None:
    """OUT/figures/spatial_limits_<case>_errors: each case's runs' error norms."""
    for case, limits in CASES.items():
        runs = {
            controller: LoadRun(out, records[name])
            for name, (c, controller) in RUNS.items()
            if c == case and name in records
        }
        if not runs:
            continue
        SaveFigure(
            PlotErrorNorms(runs, _STYLES, _LABELS,
                           title=f"Spatial benchmark, {case.replace('_', ' ')}: "
                           f"{limits.Describe()}, rate limits x{RATE_FACTOR:g}/s"),
            out / "figures", f"spatial_limits_{case}_errors",
        )  # fmt: skip


def run(
    *, scenario: Scenario, out: Path, options: RunOptions = DEFAULT_OPTIONS
) -> dict[str, dict]:
    """Simulates every case's controllers (`LimitedScenario` of `scenario`) and
    writes everything into `out`; each run is saved as soon as it ends."""
    return RunStudy(
        out, "spatial_limits", Runs(scenario), WriteFigures, WriteTables,
        options=options,
    )  # fmt: skip


def main(argv=None):
    return RunFromCommandLine(run, __doc__, argv, fixed=FIXED)
