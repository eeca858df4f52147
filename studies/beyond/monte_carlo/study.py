"""The Monte Carlo study: runs 0..runs-1 of a seed through the run engine (its
store in OUT/monte_carlo/runs/: an interrupted study resumes), locally or on a
Dask cluster (MakeExecutor), and its outputs in OUT/monte_carlo (run)."""

import time
from pathlib import Path

import numpy as np

from studies.beyond.monte_carlo.configuration import (
    CONTROLLERS,
    LoadConfig,
    StudyConfig,
)
from studies.beyond.monte_carlo.figures import WORST_RUNS, WorstRows, WriteFigures
from studies.beyond.monte_carlo.rows import WriteRows
from studies.beyond.monte_carlo.run_one import (
    RUN_FUNCTION,
    RunOne,
)
from studies.beyond.monte_carlo.sampling import (
    CheckSeedAndIndex,
    FlatInputs,
    SampleInputs,
)
from studies.beyond.monte_carlo.summary import Summarize, SummaryMarkdown
from studies.engine.run_store import Dumps, PrepareOutputFolder, WriteAtomically

__all__ = [
    "MakeExecutor",
    "run",
]


def MakeExecutor(scheduler: str):
    """A concurrent.futures executor on the Dask cluster at `scheduler`."""
    try:
        import distributed
    except ImportError:
        raise RuntimeError(
            "--scheduler needs Dask's distributed package: pip install "
            "'fixed-time-space-manipulator[montecarlo]'"
        ) from None
    client = distributed.Client(scheduler)
    return client, client.get_executor()


def _EngineFailedRow(config, *, seed, index, controller, duration, error) -> dict:
    """The row of a run the engine could not run (its worker died): its inputs
    and the engine's reason."""
    row = {"run_index": index, "seed": seed, "controller": controller,
           "duration": duration}  # fmt: skip
    inputs = SampleInputs(config, seed=seed, index=index)
    row |= FlatInputs(inputs, controller=controller)
    reason = (error or "the engine could not run it").splitlines()[0]
    return row | {"status": "failed", "settled": False, "reason": reason}


def _Rows(records: dict, tasks: list, config, **study) -> list[dict]:
    """The study's rows in run order from the engine's records; `study` has
    the seed, controller and duration (for the rows of failed tasks)."""
    rows = []
    for index, task in enumerate(tasks):
        record = records[task.key]
        if record["status"] == "ok":
            row = dict(record["result"])
        else:
            row = _EngineFailedRow(config, index=index, error=record["error"], **study)
        row["engine_wall_seconds"] = record["wall_seconds"]
        row["reused"] = record["reused"]
        rows.append(row)
    return rows


def _Throughput(rows, *, executor, workers, study_wall: float) -> dict:
    """The summary's throughput: the runs computed (not reused), per minute
    and their mean wall and CPU seconds."""
    computed = [r for r in rows if not r["reused"]]
    if executor is not None:
        parallel = f"a {type(executor).__name__}"
    else:
        parallel = workers if workers else "every core"
    return {
        "workers": parallel,
        "runs_computed": len(computed),
        "study_wall_seconds": study_wall,
        "runs_per_minute": 60 * len(computed) / study_wall if computed else None,
        "wall_seconds_per_run": float(np.mean([r.get("wall_seconds", 0) for r in
                                               computed])) if computed else None,
        "cpu_seconds_per_run": float(np.mean([r.get("cpu_seconds", 0) or 0 for r in
                                              computed])) if computed else None,
    }  # fmt: skip


def _WriteOutputs(folder: Path, rows: list[dict], summary: dict) -> None:
    """runs.csv (and runs.parquet), summary.json and summary.md."""
    WriteRows(folder, [{k: v for k, v in row.items() if k != "traceback"}
                       for row in rows])  # fmt: skip
    WriteAtomically(folder / "summary.json", (Dumps(summary) + "\n").encode())
    WriteAtomically(folder / "summary.md", SummaryMarkdown(summary).encode())


def _CheckArguments(runs, seed, controller) -> None:
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs={runs!r} must be an int >= 1")
    CheckSeedAndIndex(seed, 0)
    if controller not in CONTROLLERS:
        raise ValueError(f"controller={controller!r} is not one of {CONTROLLERS}")


def run(
    *,
    runs: int,
    seed: int,
    out: Path,
    config: StudyConfig | None = None,
    controller: str = "sampled_robust",
    quick: bool = False,
    duration: float | None = None,
    workers: int | None = None,
    executor=None,
    max_wall: float | None = None,
    progress: bool = True,
    worst: int = WORST_RUNS,
    figures: bool = True,
) -> dict:
    """Runs the study (runs 0..runs-1 of `seed`) through the run engine and
    writes its outputs to out/monte_carlo; returns {"rows", "summary"}.
    `duration` (s) overrides the file's horizon (full, or quick with `quick`)."""
    _CheckArguments(runs, seed, controller)
    from studies.engine.run_engine import RunTasks, Task

    config = LoadConfig() if config is None else config
    duration = config.Horizon(quick=quick) if duration is None else float(duration)
    folder = PrepareOutputFolder(Path(out) / "monte_carlo")
    models = (folder / "models").resolve()
    arguments = {"config": config.document, "controller": controller,
                 "duration": duration, "models": str(models), "seed": seed,
                 "max_wall": config.document["max_wall"] if max_wall is None
                 else float(max_wall)}  # fmt: skip
    tasks = [Task(f"run_{index:06d}", RUN_FUNCTION, arguments | {"index": index})
             for index in range(runs)]  # fmt: skip
    start = time.perf_counter()
    records = RunTasks(tasks, store=folder / "runs", workers=workers,
                       executor=executor, progress=progress,
                       label="monte_carlo")  # fmt: skip
    study_wall = time.perf_counter() - start
    rows = _Rows(records, tasks, config, seed=seed, controller=controller,
                 duration=duration)  # fmt: skip
    study = {"seed": seed, "controller": controller, "duration": duration,
             "quick": quick, "config": config.source}  # fmt: skip
    summary = Summarize(rows, study=study)
    summary["throughput"] = _Throughput(
        rows, executor=executor, workers=workers, study_wall=study_wall
    )
    _WriteOutputs(folder, rows, summary)
    if figures:
        # The worst runs again, from their rows alone, with their arrays kept.
        worst_rows = {}
        for row in WorstRows(rows, worst):
            worst_rows[row["run_index"]] = RunOne(
                seed, row["run_index"], config=config, controller=controller,
                duration=duration, models=models, max_wall=arguments["max_wall"],
                keep_arrays=True,
            )  # fmt: skip
        WriteFigures(folder, rows, worst_rows)
    return {"rows": rows, "summary": summary}
