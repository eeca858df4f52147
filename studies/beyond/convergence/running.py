"""The convergence study's run: its simulations through the run engine, the
metrics index, the summary, tables and figure."""

import json
from pathlib import Path

from diagrams.scenario import Scenario
from studies.beyond.convergence.reporting import (
    WriteConvergenceFigure,
    WriteConvergenceTables,
)
from studies.beyond.convergence.sets import (
    ACCURACIES,
    BROAD_ACCURACIES,
    REFERENCE,
    SCHEMES,
    SETS,
    SPATIAL_ACCURACIES,
    SPATIAL_REFERENCE,
)
from studies.beyond.convergence.simulations import Simulations, SimulationTasks
from studies.beyond.convergence.summary import Summarize
from studies.engine import run_store
from studies.engine.run_engine import DescribeUnfinished, RunTasks
from studies.engine.run_store import Jsonable, PrepareOutputFolder, UpdateMetrics
from studies.engine.simulation import DEFAULT_OPTIONS, RunOptions, RunStoppedError

__all__ = ["run"]


def run(
    *,
    scenario: Scenario,
    out: Path,
    schemes=SCHEMES,
    accuracies=ACCURACIES,
    broad_accuracies=BROAD_ACCURACIES,
    spatial_accuracies=SPATIAL_ACCURACIES,
    reference=REFERENCE,
    spatial_reference=SPATIAL_REFERENCE,
    sets=SETS,
    options: RunOptions = DEFAULT_OPTIONS,
    workers: int | None = None,
) -> dict:
    """Runs the grids of `sets` (each with the reference) through the run engine
    on `workers` processes (None: every core; 1: serially in this process),
    writes metrics, tables and figure into out/convergence and returns the
    summary. Each simulation's record is kept in out/convergence/runs as soon
    as it ends, with its identity, so an interrupted study resumes where it
    stopped; the records do not depend on the worker count."""
    simulations = Simulations(
        scenario,
        schemes=schemes,
        accuracies=accuracies,
        broad_accuracies=broad_accuracies,
        spatial_accuracies=spatial_accuracies,
        reference=reference,
        spatial_reference=spatial_reference,
        sets=sets,
    )
    folder = PrepareOutputFolder(out / "convergence")
    tasks = SimulationTasks(simulations, max_wall=options.max_wall)
    done = RunTasks(
        tasks,
        store=folder / "runs",
        workers=workers,
        progress=options.progress,
        label="convergence",
    )
    failed = {key: r["error"] for key, r in done.items() if r["status"] != "ok"}
    ok = [s for s in simulations if s.key not in failed]
    UpdateMetrics(folder, {s.run_name: done[s.key]["result"] for s in ok})
    if failed:
        stopped = all(e.startswith(RunStoppedError.__name__) for e in failed.values())
        unfinished = {key: done[key] for key in failed}
        message = (
            f"{len(failed)} of {len(tasks)} simulations have no result (the others "
            f"are kept in {folder / 'runs'}): "
            + DescribeUnfinished(unfinished, what="simulations")
        )
        raise (RunStoppedError if stopped else RuntimeError)(message)
    records: dict[str, dict[str, dict[str, dict]]] = {}
    for simulation in simulations:
        by_setting = records.setdefault(simulation.which, {})
        by_run = by_setting.setdefault(simulation.setting, {})
        by_run[simulation.name] = done[simulation.key]["result"]
    references = {"paper": reference, "broad": reference, "spatial": spatial_reference}
    summary = Jsonable(Summarize(records, references, scenario))
    run_store.WriteAtomically(
        folder / "summary.json", (json.dumps(summary, indent=2) + "\n").encode()
    )
    WriteConvergenceTables(folder, summary)
    WriteConvergenceFigure(folder, summary)
    return summary
