"""The Monte Carlo study: runs 0..runs-1 of a seed through the run engine (its
store in OUT/monte_carlo/runs/, every record under its full identity: an
interrupted study resumes, studies that differ share it), locally or on a Dask
cluster (MakeExecutor), and its outputs in OUT/monte_carlo/<label>/ (run)."""

import os
import sys
import time
from pathlib import Path

import numpy as np

from studies.beyond.monte_carlo.configuration import (
    CONTROLLERS,
    LoadConfig,
    StudyConfig,
)
from studies.beyond.monte_carlo.figures import WORST_RUNS, WorstRows, WriteFigures
from studies.beyond.monte_carlo.layout import StudyNames, TaskDocument
from studies.beyond.monte_carlo.rows import WriteRows
from studies.beyond.monte_carlo.run_one import (
    MAX_WALL_VARIABLE,
    RUN_FUNCTION,
    RunEnvironmentError,
    RunOne,
)
from studies.beyond.monte_carlo.sampling import (
    CheckSeedAndIndex,
    FlatInputs,
    SampleInputs,
)
from studies.beyond.monte_carlo.scenario import ActualParameters, WriteActualModel
from studies.beyond.monte_carlo.summary import NOT_RUN, Summarize, SummaryMarkdown
from studies.engine.run_store import Dumps, PrepareOutputFolder, WriteAtomically

__all__ = [
    "MakeExecutor",
    "CouldNotRun",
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


def CouldNotRun(record: dict) -> bool:
    """Whether the engine's `record` is of a run that could not run because of
    its environment (never reused; the next study retries it): any status but
    "ok" and "failed", a run that raised RunEnvironmentError (the wall limit,
    I/O, memory) or one the executor could not run (a lost Dask worker, a
    cancelled future)."""
    if record["status"] == "ok":
        return False
    if record["status"] != "failed":
        return True
    error = record.get("error") or ""
    return error.startswith(f"{RunEnvironmentError.__name__}:") or (
        "the executor could not run it" in error
    )


def _EngineFailedRow(config, *, seed, index, controller, duration, record) -> dict:
    """The row of a run the engine has no result of: "not_run" (its
    environment failed: not counted in the failure rate) or "failed" (its
    worker died running it), with its inputs and the engine's reason."""
    row = {"run_index": index, "seed": seed, "controller": controller,
           "duration": duration}  # fmt: skip
    inputs = SampleInputs(config, seed=seed, index=index)
    row |= FlatInputs(inputs, controller=controller)
    reason = (record["error"] or "the engine could not run it").splitlines()[0]
    status = NOT_RUN if CouldNotRun(record) else "failed"
    return row | {"status": status, "settled": False, "reason": reason}


def _Rows(records: dict, tasks: list, config, **study) -> list[dict]:
    """The study's rows in run order from the engine's records; `study` has
    the seed, controller and duration (for the rows of failed tasks)."""
    rows = []
    for index, task in enumerate(tasks):
        record = records[task.key]
        if record["status"] == "ok":
            row = dict(record["result"])
        else:
            row = _EngineFailedRow(config, index=index, record=record, **study)
        row["engine_wall_seconds"] = record["wall_seconds"]
        row["reused"] = record["reused"]
        rows.append(row)
    return rows


def _Throughput(rows, *, executor, workers, study_wall: float) -> dict:
    """The summary's throughput: the runs computed (not reused), per minute
    and their mean wall and CPU seconds."""
    computed = [r for r in rows if not r["reused"] and r["status"] != NOT_RUN]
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


def _WriteOutputs(folders: list[Path], rows: list[dict], summary: dict) -> None:
    """runs.csv (and runs.parquet), summary.json and summary.md in each of
    `folders`."""
    for folder in folders:
        WriteRows(folder, [{k: v for k, v in row.items() if k != "traceback"}
                           for row in rows])  # fmt: skip
        WriteAtomically(folder / "summary.json", (Dumps(summary) + "\n").encode())
        WriteAtomically(folder / "summary.md", SummaryMarkdown(summary).encode())


def _WriteModels(models: Path, rows: list[dict], config) -> None:
    """The actual SDF of every row's plant in `models` (the workers simulate
    theirs from a folder of their own, which is no part of a run's identity)."""
    for row in rows:
        name = row.get("plant_model")
        if name and not (models / name).is_file():
            inputs = SampleInputs(config, seed=row["seed"], index=row["run_index"])
            WriteActualModel(ActualParameters(inputs["plant"]), models)


def _OtherStudies(folder: Path, label: str) -> list[str]:
    """The other studies' output folders in `folder`."""
    return sorted(path.name for path in folder.glob("seed*_*runs_*")
                  if path.is_dir() and path.name != label)  # fmt: skip


def _WorstRuns(rows, worst: int, **simulation) -> tuple[dict, list[str]]:
    """The worst runs simulated again with their arrays, and a note for each
    that could not be (it is left out of the figure)."""
    worst_rows, notes = {}, []
    for row in WorstRows([r for r in rows if r["status"] != NOT_RUN], worst):
        index = row["run_index"]
        try:
            worst_rows[index] = RunOne(simulation["seed"], index, keep_arrays=True,
                                       **{k: v for k, v in simulation.items()
                                          if k != "seed"})  # fmt: skip
        except Exception as error:
            problem = f"{type(error).__name__}: {error}".splitlines()[0]
            notes.append(f"worst run {index} left out of the figure: {problem}")
    return worst_rows, notes


def _Tasks(config, *, runs, seed, controller, duration, prefix) -> list:
    from studies.engine.run_engine import Task

    arguments = {"config": TaskDocument(config), "controller": controller,
                 "duration": duration, "seed": seed}  # fmt: skip
    return [Task(f"{prefix}_run_{index:06d}", RUN_FUNCTION,
                 arguments | {"index": index}) for index in range(runs)]  # fmt: skip


def _RunEngine(tasks, *, folder, max_wall, **options) -> dict:
    """The engine's records, the wall limit given to the workers in
    MAX_WALL_VARIABLE (not in the tasks' arguments: no part of their
    identity)."""
    from studies.engine.run_engine import RunTasks

    previous = os.environ.get(MAX_WALL_VARIABLE)
    os.environ[MAX_WALL_VARIABLE] = repr(float(max_wall))
    try:
        return RunTasks(tasks, store=folder / "runs", label="monte_carlo", **options)
    finally:
        if previous is None:
            os.environ.pop(MAX_WALL_VARIABLE, None)
        else:
            os.environ[MAX_WALL_VARIABLE] = previous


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
    """Runs the study (runs 0..runs-1 of `seed`) through the run engine (its
    records in out/monte_carlo/runs/, shared by every study there) and writes
    its outputs to out/monte_carlo/<label>/ (and, for DEFAULT_STUDY, also to
    out/monte_carlo/); returns {"rows", "summary", "folder"}. `duration` (s)
    overrides the file's horizon (full, or quick with `quick`)."""
    _CheckArguments(runs, seed, controller)
    config = LoadConfig() if config is None else config
    duration = config.Horizon(quick=quick) if duration is None else float(duration)
    folder = PrepareOutputFolder(Path(out) / "monte_carlo")
    names = StudyNames(config, runs=runs, seed=seed, controller=controller,
                       duration=duration)  # fmt: skip
    max_wall = config.document["max_wall"] if max_wall is None else float(max_wall)
    tasks = _Tasks(config, runs=runs, seed=seed, controller=controller,
                   duration=duration, prefix=names["records"])  # fmt: skip
    start = time.perf_counter()
    records = _RunEngine(tasks, folder=folder, max_wall=max_wall, workers=workers,
                         executor=executor, progress=progress)  # fmt: skip
    study_wall = time.perf_counter() - start
    study = {"seed": seed, "controller": controller, "duration": duration}
    rows = _Rows(records, tasks, config, **study)
    _WriteModels(folder / "models", rows, config)
    summary = Summarize(rows, study=study | {"quick": quick, "config": config.source,
                                             "label": names["label"]})  # fmt: skip
    summary["throughput"] = _Throughput(
        rows, executor=executor, workers=workers, study_wall=study_wall
    )
    study_folder = PrepareOutputFolder(folder / names["label"])
    others = _OtherStudies(folder, names["label"])
    if others or progress:
        print(f"monte_carlo: this study's outputs are in {study_folder}"
              + (f" (the folder also holds {len(others)} other studies')"
                 if others else ""), file=sys.stderr)  # fmt: skip
    folders = [study_folder] + ([folder] if names["default"] else [])
    _WriteOutputs(folders, rows, summary)
    if figures:
        worst_rows, notes = _WorstRuns(
            rows, worst, seed=seed, config=config, controller=controller,
            duration=duration, models=folder / "models", max_wall=max_wall,
        )  # fmt: skip
        for target in folders:
            notes += WriteFigures(target, rows, worst_rows)
        for note in dict.fromkeys(notes):
            print(f"monte_carlo: {note}", file=sys.stderr)
    return {"rows": rows, "summary": summary, "folder": study_folder}
