"""The settling-time study's run: the linear law's calibration, the sweep and
the computed bound (parts 1-2) and the closed loop's runs (part 3) through the
run engine, then the summary, figures and table."""

import json
from pathlib import Path

from studies.beyond.settling.closed_loop import ClosedLoopTasks
from studies.beyond.settling.closed_loop_report import (
    PlotClosedLoop,
    SummarizeClosedLoop,
)
from studies.beyond.settling.reporting import (
    PlotNominal,
    PlotObserver,
    PlotWorstDirection,
    WriteSupremumTable,
)
from studies.beyond.settling.sweep import (
    FULL,
    QUICK,
    BoundTasks,
    CalibrationTask,
    ConvergenceTasks,
    Summarize,
    SummarizeConvergence,
    SummarizeSweep,
    SweepSize,
    SweepTasks,
)
from studies.engine.run_engine import DescribeUnfinished, RunTasks
from studies.engine.run_store import Jsonable, PrepareOutputFolder, WriteAtomically

__all__ = ["DEFAULT_OUT", "run"]

DEFAULT_OUT = Path("output")


def run(
    *,
    out: Path = DEFAULT_OUT,
    quick: bool = False,
    size: SweepSize | None = None,
    workers: int | None = None,
    progress: bool = True,
    closed_loop: bool = True,
) -> dict:
    """Runs the study into out/settling_time/ and returns the summary. `size`
    overrides the sweep of --quick (QUICK) or the default (FULL)."""
    size = size or (QUICK if quick else FULL)
    folder = PrepareOutputFolder(Path(out) / "settling_time")
    store = folder / "runs"
    common = dict(store=store, workers=workers, progress=progress)
    calibration = _Calibrate(size, common)
    omega = calibration["omega"]
    tasks = SweepTasks(size, omega) + BoundTasks(size)
    closed_loop_tasks = []
    if closed_loop:
        closed_loop_tasks = ClosedLoopTasks(quick=size.closed_loop_quick)
    # The closed loop's runs, the costliest (up to minutes each), first: no
    # worker is left with one of them at the end.
    records = RunTasks(closed_loop_tasks + tasks, label="settling time", **common)
    unfinished = {k: r for k, r in records.items() if r["status"] != "ok"}
    sweep = SummarizeSweep(records)
    convergence = SummarizeConvergence(
        RunTasks(
            ConvergenceTasks(size, omega, _WorstAngles(sweep)),
            label="convergence",
            **common,
        )
    )
    summary = Summarize(
        size=size,
        calibration=calibration,
        sweep=sweep,
        bound_records={k: r for k, r in records.items() if k.startswith("bound.")},
        convergence=convergence,
        closed_loop={"status": "not run"},
    )
    closed_loop_figures = []
    if closed_loop:
        closed_records = {t.key: records[t.key] for t in closed_loop_tasks}
        closed_loop_figures = _SummarizeClosedLoop(summary, closed_records, folder)
    summary["failed_runs"] = list(unfinished)
    _WriteOutputs(summary, folder, closed_loop_figures)
    if unfinished:
        raise RuntimeError(DescribeUnfinished(unfinished, store=store))
    return summary


def _Calibrate(size: SweepSize, common: dict) -> dict:
    """The linear law's calibration (`CalibrateLinearRate`) as a task."""
    task = CalibrationTask(size)
    record = RunTasks([task], label="calibration", **common)[task.key]
    if record["status"] != "ok":
        raise RuntimeError(f"the linear law's calibration failed: {record['error']}")
    return record["result"]


def _WorstAngles(sweep: dict) -> dict:
    """Per group and radius, the settling notion's worst angle."""
    return {
        group: dict(
            zip(
                entry["radii"],
                ({"angle": a} for a in entry["settling"]["worst_angle"]),
                strict=True,
            )
        )
        for group, entry in sweep.items()
    }


def _SummarizeClosedLoop(summary: dict, records: dict, folder: Path) -> list:
    """Puts the closed loop's summary into `summary` and draws its figures;
    returns their paths."""
    # Part 3 names the observer's bound T1 and the nominal law's T2.
    theorem3 = summary["theorem3"]
    summary["closed_loop"] = SummarizeClosedLoop(
        records,
        t1=theorem3["T2_observer_bound"],
        t2=theorem3["T1_nominal_supremum"],
    )
    return PlotClosedLoop(records, out=folder / "figures")


def _WriteOutputs(summary: dict, folder: Path, closed_loop_figures: list) -> None:
    """The figures, the supremum table and summary.json (listing the outputs)."""
    figures = folder / "figures"
    paths = [
        *PlotNominal(summary, figures),
        *PlotWorstDirection(summary, figures),
        *PlotObserver(summary, figures),
        *[Path(p) for p in closed_loop_figures],
    ]
    paths += WriteSupremumTable(summary, folder)
    summary["outputs"] = [str(p) for p in paths]
    WriteAtomically(
        folder / "summary.json",
        (json.dumps(Jsonable(summary), indent=1) + "\n").encode(),
    )
