"""Section 4.1 of Yao (2022): the robust fixed-time integrated controller (30),
the fixed-time PD-like controller (17) and the sliding-mode controller (39)-(40)
from case 1 for 30 s, with the paper's model uncertainty and disturbance.

Writes runs case1_<controller>.npz and their metrics.json entries, Figures 4-7
(PNG and PDF, in figures/) and Tables II (IAE) and III (ITAE) (CSV and Markdown,
in tables/).
"""

from pathlib import Path

from diagrams.scenario import PAPER_CONTROLLERS, Robust, Scenario
from studies.engine.command_line import RunFromCommandLine
from studies.engine.common import LoadRun, RunStudy
from studies.engine.scenarios import CaseScenario, FixedSettings
from studies.engine.simulation import DEFAULT_OPTIONS, RunOptions
from studies.engine.tables import WriteTable
from studies.paper.figures import (
    CONTROLLER_LABELS,
    CONTROLLER_STYLES,
    PlotDisturbanceEstimate,
    PlotTorques,
    PlotTracking,
    SaveFigure,
)

__all__ = [
    "RUNS",
    "WriteFigures",
    "WriteTables",
    "run",
    "main",
    "FIGURES",
    "TABLES",
    "Runs",
    "FIXED",
]

RUNS = {f"case1_{controller}": controller for controller in PAPER_CONTROLLERS}

#: What the study sets in every run itself (refused in its scenario's settings).
FIXED = FixedSettings(
    {
        "q0": "the comparison study starts every run from case 1's q0",
        "v0": "the comparison study starts every run from case 1's v0",
        "controller": "the comparison study runs its three controllers",
    },
    controllers=PAPER_CONTROLLERS,
    instead="python -m studies.run --controller robust pd_like sliding_mode, which "
    "simulates a scenario as written",
)


#: The comparison's figures: which -> (file stem in figures/, title).
FIGURES = {
    "position": ("fig4_position_tracking", "Figure 4: position tracking (case 1)"),
    "velocity": (
        "fig5_velocity_tracking",
        "Figure 5: velocity tracking (case 1; desired: 0)",
    ),
    "torques": ("fig6_control_torques", "Figure 6: control torques (case 1)"),
    "disturbance": (
        "fig7_lumped_disturbance",
        "Figure 7: actual lumped disturbance and its estimate "
        "(robust controller, case 1)",
    ),
}
#: The comparison's tables: metric key -> (file stem in tables/, caption).
TABLES = {"iae": ("table2_iae", "IAE"), "itae": ("table3_itae", "ITAE")}


def WriteFigures(
    out: Path,
    records: dict[str, dict],
    *,
    controllers: dict[str, str] = RUNS,
    figures: dict[str, tuple[str, str]] = FIGURES,
    velocity_desired: str | None = None,
) -> None:
    """Figures 4-7 (`figures`: stems and titles) from the runs `records`
    describe (each file checked to be that run), one line per run, styled by
    its controller (`controllers`: run name -> controller); the velocities are
    drawn against `velocity_desired` (None: zero, the paper's regulation)."""
    runs = {controllers[name]: LoadRun(out, record) for name, record in records.items()}
    folder = out / "figures"
    stem, title = figures["position"]
    SaveFigure(
        PlotTracking(runs, CONTROLLER_STYLES, CONTROLLER_LABELS, signal="q",
                     desired="q_d", quantity="position", unit="rad", title=title),
        folder, stem,
    )  # fmt: skip
    stem, title = figures["velocity"]
    SaveFigure(
        PlotTracking(runs, CONTROLLER_STYLES, CONTROLLER_LABELS, signal="v",
                     desired=velocity_desired, quantity="velocity", unit="rad/s",
                     title=title),
        folder, stem,
    )  # fmt: skip
    stem, title = figures["torques"]
    SaveFigure(
        PlotTorques(runs, CONTROLLER_STYLES, CONTROLLER_LABELS, title=title),
        folder,
        stem,
    )
    if Robust.name in runs:
        stem, title = figures["disturbance"]
        SaveFigure(
            PlotDisturbanceEstimate(runs[Robust.name], title=title), folder, stem
        )


def WriteTables(
    out: Path,
    records: dict[str, dict],
    *,
    controllers: dict[str, str] = RUNS,
    tables: dict[str, tuple[str, str]] = TABLES,
) -> None:
    """Tables II (IAE) and III (ITAE) (`tables`: metric -> stem and caption),
    one row per run, named by its controller (`controllers`)."""
    for key, (stem, caption) in tables.items():
        n = len(next(iter(records.values()))[f"{key}_q"])
        header = ["controller"] + [f"{caption} q_e{i}" for i in range(n)]
        header += [f"{caption} v_e{i}" for i in range(n)]
        rows = [
            [controllers[name], *record[f"{key}_q"], *record[f"{key}_v"]]
            for name, record in records.items()
        ]
        WriteTable(out / "tables", stem, header, rows)


def Runs(scenario: Scenario) -> dict[str, Scenario]:
    """The study's runs: name -> the scenario each simulates."""
    return {
        name: CaseScenario(scenario, "case1", controller)
        for name, controller in RUNS.items()
    }


def run(
    *, scenario: Scenario, out: Path, options: RunOptions = DEFAULT_OPTIONS
) -> dict[str, dict]:
    """Simulates the three controllers from `scenario` (their controller and
    initial state set per run) and writes everything into `out`. Each run is
    saved as soon as it ends."""
    return RunStudy(
        out, "comparison", Runs(scenario), WriteFigures, WriteTables, options=options
    )


def main(argv=None):
    return RunFromCommandLine(run, __doc__, argv, fixed=FIXED)
