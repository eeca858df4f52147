"""Section 4.2 of Yao (2022): the robust fixed-time integrated controller (30)
from the paper's four initial states (cases 1-4) for 30 s, with the paper's model
uncertainty and disturbance.

Writes runs case<k>_robust.npz and their metrics.json entries, Figures 8-10 (PNG
and PDF, in figures/) and a table of settling times (the first time after which
max_i |q_e,i| stays below 1e-3 rad and 1e-4 rad; CSV and Markdown, in tables/).
"""

from pathlib import Path

from diagrams.scenario import PAPER_CASES, Scenario
from studies.engine.command_line import RunFromCommandLine
from studies.engine.common import LoadRun, RunStudy
from studies.engine.scenarios import CaseScenario, FixedSettings
from studies.engine.simulation import DEFAULT_OPTIONS, RunOptions
from studies.engine.tables import WriteTable
from studies.paper.figures import CASE_STYLES, PlotTorques, PlotTracking, SaveFigure

__all__ = [
    "RUNS",
    "WriteFigures",
    "WriteSettlingTable",
    "run",
    "main",
    "Runs",
    "FIXED",
]

RUNS = {f"{case}_robust": case for case in PAPER_CASES}

#: What the study sets in every run itself (refused in its scenario's settings).
FIXED = FixedSettings(
    {
        "q0": "the fixed-time study runs from the q0 of each of the paper's cases",
        "v0": "the fixed-time study runs from the v0 of each of the paper's cases",
        "controller": "the fixed-time study runs the robust controller",
    },
    controllers=("robust",),
)


def _Label(case: str) -> str:
    q0, v0 = PAPER_CASES[case]
    return f"{case}: q(0) = {q0}, v(0) = {v0}"


def WriteFigures(out: Path, records: dict[str, dict]) -> None:
    """Figures 8-10 from the runs `records` describe."""
    runs = {RUNS[name]: LoadRun(out, record) for name, record in records.items()}
    labels = {case: _Label(case) for case in runs}
    figures = out / "figures"
    SaveFigure(
        PlotTracking(runs, CASE_STYLES, labels, signal="q", desired="q_d",
                     quantity="position", unit="rad",
                     title="Figure 8: position tracking, robust controller, cases 1-4"),
        figures, "fig8_position_tracking_cases",
    )  # fmt: skip
    SaveFigure(
        PlotTracking(runs, CASE_STYLES, labels, signal="v", desired=None,
                     quantity="velocity", unit="rad/s",
                     title="Figure 9: velocity tracking, robust controller, cases 1-4"),
        figures, "fig9_velocity_tracking_cases",
    )  # fmt: skip
    SaveFigure(
        PlotTorques(runs, CASE_STYLES, labels,
                    title="Figure 10: control torques, robust controller, cases 1-4"),
        figures, "fig10_control_torques_cases",
    )  # fmt: skip


def WriteSettlingTable(out: Path, records: dict[str, dict]) -> None:
    header = ["case", "settling time 1e-3 rad (s)", "settling time 1e-4 rad (s)",
              "final max abs(q_e) (rad)"]  # fmt: skip
    rows = [
        [
            RUNS[name],
            record["settling_time_1e-3"],
            record["settling_time_1e-4"],
            max(record["final_abs_q_error"]),
        ]  # fmt: skip
        for name, record in records.items()
    ]
    WriteTable(out / "tables", "settling_times", header, rows)


def Runs(scenario: Scenario) -> dict[str, Scenario]:
    """The study's runs: name -> the scenario each simulates."""
    return {name: CaseScenario(scenario, case, "robust") for name, case in RUNS.items()}


def run(
    *, scenario: Scenario, out: Path, options: RunOptions = DEFAULT_OPTIONS
) -> dict[str, dict]:
    """Simulates the robust controller from the four cases of `scenario`'s
    settings and writes everything into `out`; each run is saved when it ends."""
    return RunStudy(
        out,
        "fixed_time",
        Runs(scenario),
        WriteFigures,
        WriteSettlingTable,
        options=options,
    )


def main(argv=None):
    return RunFromCommandLine(run, __doc__, argv, fixed=FIXED)
