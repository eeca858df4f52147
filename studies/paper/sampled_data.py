"""The robust controller as a flight computer runs it: sampled at 1 kHz and
200 Hz, torque held between samples, the observer (27) discretized implicitly
(backward Euler with the set-valued sgn), against the continuous-time controller
(case 1, 30 s, the paper's uncertainty and disturbance).

Writes runs case1_robust (continuous time, shared with the comparison study),
case1_robust_sampled_1000Hz and case1_robust_sampled_200Hz with their metrics,
figures/sampled_data_{position,estimate}.{png,pdf} and
tables/sampled_data.{csv,md}.
"""

import dataclasses
from pathlib import Path

from diagrams.scenario import SampledRobust, Scenario
from studies.engine.command_line import RunFromCommandLine
from studies.engine.common import LoadRun, RunStudy
from studies.engine.scenarios import CaseScenario, FixedSettings
from studies.engine.simulation import DEFAULT_OPTIONS, RunOptions
from studies.engine.tables import WriteTable
from studies.paper.figures import PlotTracking, SaveFigure

__all__ = [
    "RATES",
    "RUNS",
    "STYLES",
    "LABELS",
    "RunScenario",
    "run",
    "WriteOutputs",
    "main",
    "Runs",
    "FIXED",
]

RATES = (1000, 200)
RUNS = {"case1_robust": None} | {f"case1_robust_sampled_{r}Hz": r for r in RATES}
STYLES = {
    "case1_robust": dict(color="C0", linestyle="-"),
    "case1_robust_sampled_1000Hz": dict(color="C3", linestyle="--"),
    "case1_robust_sampled_200Hz": dict(color="C2", linestyle=":"),
}
#: What the study sets in every run itself (refused in its scenario's settings).
FIXED = FixedSettings(
    {
        "q0": "the sampled-data study starts every run from case 1's q0",
        "v0": "the sampled-data study starts every run from case 1's v0",
        "controller": "the sampled-data study runs the robust controller, "
        "continuous and sampled at 1 kHz and 200 Hz",
    },
    controllers=("robust",),
    instead="python -m studies.run --scenario sampled_1kHz (or a --config of "
    "another sampling period), which simulates a scenario as written",
)
LABELS = {
    "case1_robust": "continuous time (event-driven)",
    "case1_robust_sampled_1000Hz": "sampled, 1 kHz",
    "case1_robust_sampled_200Hz": "sampled, 200 Hz",
}


def RunScenario(base: Scenario, rate: int | None) -> Scenario:
    scenario = CaseScenario(base, "case1", "robust")
    if rate is None:
        return scenario
    return dataclasses.replace(
        scenario, controller=SampledRobust(sampling_period=1.0 / rate)
    )


def Runs(scenario: Scenario) -> dict[str, Scenario]:
    """The study's runs: name -> the scenario each simulates."""
    return {name: RunScenario(scenario, rate) for name, rate in RUNS.items()}


def run(
    *, scenario: Scenario, out: Path, options: RunOptions = DEFAULT_OPTIONS
) -> dict[str, dict]:
    return RunStudy(out, "sampled_data", Runs(scenario), WriteOutputs, options=options)


def WriteOutputs(out: Path, records: dict[str, dict]) -> None:
    runs = {name: LoadRun(out, record) for name, record in records.items()}
    figures = out / "figures"
    SaveFigure(
        PlotTracking(
            runs,
            STYLES,
            LABELS,
            signal="q",
            desired="q_d",
            quantity="position",
            unit="rad",
            title="Sampled-data robust controller: position tracking (case 1)",
        ),
        figures,
        "sampled_data_position",
    )
    SaveFigure(
        PlotTracking(
            runs,
            STYLES,
            LABELS,
            signal="delta_hat",
            desired="delta",
            quantity="estimate",
            unit="rad/s$^2$",
            title="Sampled-data robust controller: disturbance estimate "
            "(right: error to the plant's lumped disturbance)",
        ),
        figures,
        "sampled_data_estimate",
    )
    header = [
        "run",
        "IAE q_e0",
        "IAE q_e1",
        "IAE q_e2",
        "ITAE q_e0",
        "ITAE q_e1",
        "ITAE q_e2",
        "settling time 1e-4 rad (s)",
        "final max abs(q_e) (rad)",
    ]
    rows = [
        [
            name,
            *record["iae_q"],
            *record["itae_q"],
            record["settling_time_1e-4"],
            max(record["final_abs_q_error"]),
        ]
        for name, record in records.items()
    ]
    WriteTable(out / "tables", "sampled_data", header, rows)


def main(argv=None):
    return RunFromCommandLine(run, __doc__, argv, fixed=FIXED)
