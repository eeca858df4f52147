"""Section 4.1 of Yao (2022): the robust fixed-time integrated controller (30),
the fixed-time PD-like controller (17) and the sliding-mode controller (39)-(40)
from case 1 for 30 s, with the paper's model uncertainty and disturbance.

Writes runs case1_<controller>.npz and their metrics.json entries, Figures 4-7
(PNG and PDF, in figures/) and Tables II (IAE) and III (ITAE) (CSV and Markdown,
in tables/).
"""

from pathlib import Path

from diagrams.scenario import CONTROLLERS, Scenario
from studies.common import (
    DEFAULT_OPTIONS,
    CaseScenario,
    LoadRun,
    RunAndSave,
    RunFromCommandLine,
    RunOptions,
    WriteStudyOutputs,
)
from studies.figures import (
    CONTROLLER_LABELS,
    CONTROLLER_STYLES,
    PlotDisturbanceEstimate,
    PlotTorques,
    PlotTracking,
    SaveFigure,
)
from studies.tables import WriteTable

__all__ = ["RUNS", "WriteFigures", "WriteTables", "run", "main"]

RUNS = {f"case1_{controller}": controller for controller in CONTROLLERS}


def WriteFigures(out: Path, records: dict[str, dict]) -> None:
    """Figures 4-7 from the runs `records` describe (each file checked to be
    that run)."""
    runs = {RUNS[name]: LoadRun(out, record) for name, record in records.items()}
    figures = out / "figures"
    SaveFigure(
        PlotTracking(runs, CONTROLLER_STYLES, CONTROLLER_LABELS, signal="q",
                     desired="q_d", quantity="position", unit="rad",
                     title="Figure 4: position tracking (case 1)"),
        figures, "fig4_position_tracking",
    )  # fmt: skip
    SaveFigure(
        PlotTracking(runs, CONTROLLER_STYLES, CONTROLLER_LABELS, signal="v",
                     desired=None, quantity="velocity", unit="rad/s",
                     title="Figure 5: velocity tracking (case 1; desired: 0)"),
        figures, "fig5_velocity_tracking",
    )  # fmt: skip
    SaveFigure(
        PlotTorques(runs, CONTROLLER_STYLES, CONTROLLER_LABELS,
                    title="Figure 6: control torques (case 1)"),
        figures, "fig6_control_torques",
    )  # fmt: skip
    if "robust" in runs:
        SaveFigure(
            PlotDisturbanceEstimate(
                runs["robust"],
                title="Figure 7: actual lumped disturbance and its estimate "
                "(robust controller, case 1)",
            ),
            figures,
            "fig7_lumped_disturbance",
        )


def WriteTables(out: Path, records: dict[str, dict]) -> None:
    for stem, key, caption in (
        ("table2_iae", "iae", "IAE"),
        ("table3_itae", "itae", "ITAE"),
    ):
        n = len(next(iter(records.values()))[f"{key}_q"])
        header = ["controller"] + [f"{caption} q_e{i}" for i in range(n)]
        header += [f"{caption} v_e{i}" for i in range(n)]
        rows = [
            [RUNS[name], *record[f"{key}_q"], *record[f"{key}_v"]]
            for name, record in records.items()
        ]
        WriteTable(out / "tables", stem, header, rows)


def run(
    *, scenario: Scenario, out: Path, options: RunOptions = DEFAULT_OPTIONS
) -> dict[str, dict]:
    """Simulates the three controllers from `scenario` (their controller and
    initial state set per run) and writes everything into `out`. Each run is
    saved as soon as it ends."""
    records = {}
    for name, controller in RUNS.items():
        records[name] = RunAndSave(
            out, name, CaseScenario(scenario, "case1", controller), options=options
        )
    WriteStudyOutputs(out, "comparison", records, WriteFigures, WriteTables)
    return records


def main():
    RunFromCommandLine(run, __doc__)


if __name__ == "__main__":
    main()
