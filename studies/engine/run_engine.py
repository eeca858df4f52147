"""Runs many independent tasks (simulations of a sweep or a Monte Carlo study) in
parallel, stores each finished record, and resumes an interrupted study.

A `Task` is a key, a callable named "package.module:callable" and its JSON
keyword arguments. The worker imports the callable and calls it with arguments
decoded from their canonical JSON, so that nothing but plain data crosses a
process boundary (pydrake diagrams, contexts and SimulatorConfig do not pickle:
the task builds them itself) and the result depends on the task only, never on
the worker count, the order or the chunking.

- workers=1 runs in this process, serially (to debug and profile); k > 1 uses a
  ProcessPoolExecutor with the "spawn" start method (no fork of a process that
  holds Drake state); `executor` accepts any concurrent.futures executor (e.g.
  `distributed.Client(...).get_executor()`).
- Every record has a status (studies.engine.workers): "ok"; "failed", a run
  that failed because of its inputs (an exception of the task, a Drake
  assertion, SystemExit, a worker that exited or crashed running it), stored
  with its reason and reused; "not_run", a run its environment did not let end
  (an OSError such as a permission or a full disk, a MemoryError, CouldNotRunError
  from the task, e.g. a wall limit, a worker killed from outside, a cancelled
  future, records of a worker whose code differs), never stored: the next call
  runs it again. SplitRecords splits records by status; the progress line
  counts both kinds of failure. A failure an older engine stored for an error
  of the environment runs again.
- One bad run never ends a study: a worker process that dies (os._exit, a
  segfault) breaks the pool, the tasks that were in flight are run again one at
  a time in a new pool, so that the task that kills its worker gets the record
  ("its worker process died") and the others end as they would have
  (studies.engine.pools; on a caller's executor, e.g. Dask's, likewise).
- Each worker returns, with its records, the hashes of the code it ran (the
  simulation code with the Drake version, the task's modules) and its Drake
  version: records of other code are refused (not_run, "DifferentCode").
- A task's `cost` (its expected wall time, in any unit) orders the runs
  longest first, so that the workers end together, and weighs the progress
  line's estimate of the time left; it is no part of the identity.
- With `store`, every ok or failed record is written atomically to
  store/<key>.json with its identity (a hash of the function, its arguments,
  the project's code hash and the sources of the task's module and of every
  project module it imports: studies.engine.code_identity); a later call reuses
  a record of the same identity and runs again one made from other inputs,
  unreadable or malformed (reported on stderr, naming the file).
- More workers than cores are reduced to the cores, with a warning; more than
  MAX_TASKS tasks are refused (CheckTaskCount refuses them before they are
  built, with an estimate of their time). SIGTERM or SIGHUP of the study stops
  its workers and ends it with one line and status 128 + the signal's number;
  the pool's workers also end if the study is killed (SIGKILL).

The workers' side is in studies.engine.workers, the pools in
studies.engine.pools, the progress line in studies.engine.progress; python -m
studies.run_engine measures the engine's own per-task overhead on trivial tasks.
"""

import contextlib
import dataclasses
import hashlib
import itertools
import json
import math
import re
import signal
import sys
from pathlib import Path
from typing import NamedTuple

from studies.engine import code_identity
from studies.engine.code_identity import ModuleHash as _ModuleHash
from studies.engine.pools import RunInExecutor, RunInPool, StopOnSignals
from studies.engine.progress import FormatSeconds, StoreReports, TaskProgress
from studies.engine.workers import (
    FAILED,
    NOT_RUN,
    OK,
    STATUSES,
    CanonicalJson,
    Cores,
    CouldNotRunError,
    IsEnvironmentErrorText,
    IsEnvironmentFailure,
    RunChunk,
    StoppedBySignal,
)

__all__ = [
    "STORE_FORMAT",
    "MAX_TASKS",
    "OK",
    "FAILED",
    "NOT_RUN",
    "STATUSES",
    "CouldNotRunError",
    "IsEnvironmentFailure",
    "Task",
    "Identity",
    "CheckTaskCount",
    "RecordsByStatus",
    "SplitRecords",
    "DescribeUnfinished",
    "RunTasks",
]

#: Bumped when the layout of a stored record changes (old files are then rerun).
STORE_FORMAT = 1

_KEY = re.compile(r"[A-Za-z0-9_.-]+")
_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_FUNCTION = re.compile(rf"{_NAME}(\.{_NAME})*:{_NAME}(\.{_NAME})*")
#: The most tasks a call may have (more would take years, and their list alone
#: gigabytes).
MAX_TASKS = 10_000_000


def _JsonPath(value, where: str) -> str | None:
    """Where in `value` (named from `where`) a non-JSON value is, or None."""
    if value is None or isinstance(value, bool | int | str):
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else f"{where} = {value!r} (not finite)"
    if isinstance(value, list | tuple):
        for i, item in enumerate(value):
            bad = _JsonPath(item, f"{where}[{i}]")
            if bad:
                return bad
        return None
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                return f"{where}: key {key!r} (keys must be strings)"
            bad = _JsonPath(item, f"{where}[{key!r}]")
            if bad:
                return bad
        return None
    return f"{where} = {value!r} (a {type(value).__name__})"


@dataclasses.dataclass(frozen=True)
class Task:
    """One independent run: `function`(**`arguments`) returns a JSON-able dict."""

    #: Unique, filesystem-safe name of the run ([A-Za-z0-9_.-]+, no leading dot).
    key: str
    #: "package.module:callable", importable in a fresh process.
    function: str
    #: JSON-able keyword arguments of the callable.
    arguments: dict
    #: The expected wall time relative to the other tasks' (any unit, > 0):
    #: RunTasks starts the costliest first and weighs its estimate of the time
    #: left with it. It does not change the result (nor the stored identity).
    cost: float = 1.0

    def __post_init__(self):
        if (
            not isinstance(self.key, str)
            or not _KEY.fullmatch(self.key)
            or self.key.startswith(".")
        ):
            raise ValueError(
                f"Task key {self.key!r} must be a non-empty string of letters, "
                "digits, '_', '.' and '-', not starting with '.'"
            )
        if not isinstance(self.function, str) or not _FUNCTION.fullmatch(self.function):
            raise ValueError(
                f"Task {self.key}: function {self.function!r} must be "
                "'package.module:callable'"
            )
        if not isinstance(self.arguments, dict):
            raise ValueError(
                f"Task {self.key}: arguments {self.arguments!r} must be a dict of "
                "keyword arguments"
            )
        bad = _JsonPath(self.arguments, "arguments")
        if bad:
            raise ValueError(f"Task {self.key}: {bad} is not JSON-able")
        if (
            isinstance(self.cost, bool)
            or not isinstance(self.cost, int | float)
            or not (math.isfinite(self.cost) and self.cost > 0)
        ):
            raise ValueError(
                f"Task {self.key}: cost={self.cost!r} must be a finite number > 0"
            )


def Identity(task: Task, *, code_hash: str, module_hash: str) -> str:
    """The hash of everything that decides `task`'s result."""
    document = CanonicalJson(
        {
            "format": STORE_FORMAT,
            "function": task.function,
            "arguments": task.arguments,
            "code": code_hash,
            "module": module_hash,
        }
    )
    return hashlib.sha256(document.encode()).hexdigest()


_RECORD_FIELDS = {"key", "status", "result", "error", "wall_seconds", "reused"}


def _RecordProblem(record, key: str, check_result) -> str | None:
    """What is wrong with a stored record of run `key`, None if nothing."""
    if not isinstance(record, dict) or set(record) != _RECORD_FIELDS:
        return "not a run record"
    status, result, error = record["status"], record["result"], record["error"]
    wall = record["wall_seconds"]
    if record["key"] != key:
        return f"the record of run {record['key']!r}"
    if status == OK and not (isinstance(result, dict) and error is None):
        return "not a run record (its result is not a dict)"
    if status == FAILED and not (result is None and isinstance(error, str)):
        return "not a run record (a failure with a result or no reason)"
    if status not in (OK, FAILED):
        return f"not a run record (status {status!r})"
    if isinstance(wall, bool) or not isinstance(wall, int | float) or not wall >= 0:
        return f"not a run record (wall_seconds {wall!r})"
    if not isinstance(record["reused"], bool):
        return "not a run record (reused is not true or false)"
    if status == OK and check_result is not None:
        try:
            check_result(result)
        except (ValueError, TypeError, KeyError) as problem:
            return f"not a result of this study ({problem})"
    return None


def _ReadStored(
    path: Path, key: str, check_result=None
) -> tuple[dict | None, str | None]:
    """(document, None) of a readable store file, (None, reason) otherwise."""
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        return None, f"unreadable ({type(error).__name__})"
    if not isinstance(document, dict) or not isinstance(document.get("identity"), str):
        return None, "not a run record"
    problem = _RecordProblem(document.get("record"), key, check_result)
    return (None, problem) if problem else (document, None)


def _ChunksToRun(tasks: list, records: dict, size: int) -> list[list]:
    """The (key, function, arguments JSON) items of the tasks without a record,
    the costliest first (a stable sort: equal costs keep their order), in
    chunks of `size`."""
    to_run = sorted(
        (task for task in tasks if task.key not in records), key=lambda t: -t.cost
    )
    items = [(t.key, t.function, CanonicalJson(t.arguments)) for t in to_run]
    return [items[i : i + size] for i in range(0, len(items), size)]


def _CheckTasks(tasks: list) -> None:
    seen = set()
    for task in tasks:
        if not isinstance(task, Task):
            raise ValueError(f"{task!r} is not a Task")
        if task.key in seen:
            raise ValueError(f"Task key {task.key!r} is given twice")
        seen.add(task.key)


def CheckTaskCount(
    count: int,
    *,
    label: str = "runs",
    seconds_per_run: float | None = None,
    workers: int | None = None,
) -> None:
    """Refuses more than MAX_TASKS runs (before they are built), with what they
    would take at `seconds_per_run` on `workers` (default: every core)."""
    if count <= MAX_TASKS:
        return
    estimate = ""
    if seconds_per_run is not None:
        workers = workers or Cores()
        estimate = (
            f" (at {seconds_per_run:g} s per run on {workers} cores, about "
            f"{FormatSeconds(count * seconds_per_run / workers)})"
        )
    raise ValueError(
        f"{count:,} {label} are more than the {MAX_TASKS:,} a study may have"
        f"{estimate}; ask for fewer"
    )


class RecordsByStatus(NamedTuple):
    """Records split by status (SplitRecords), each list in the order given."""

    ok: list[dict]
    failed: list[dict]
    not_run: list[dict]


def SplitRecords(records) -> RecordsByStatus:
    """The records (a {key: record} of RunTasks or an iterable of records) that
    are ok, failed (their inputs: stored) and not_run (their environment:
    never stored, run again by the next call)."""
    records = records.values() if isinstance(records, dict) else records
    split = RecordsByStatus([], [], [])
    for record in records:
        if record["status"] not in STATUSES:
            raise ValueError(
                f"run {record.get('key')!r}: status {record['status']!r} is not "
                f"one of {STATUSES}"
            )
        getattr(split, record["status"]).append(record)
    return split


def DescribeUnfinished(records, *, what: str = "runs", store=None) -> str:
    """One line for the records without a result: how many failed (their
    inputs; stored, in `store` if given) and how many could not run (their
    environment; a rerun runs them again), with the first reasons."""
    split = SplitRecords(records)
    parts = []
    if split.failed:
        kept = f", stored in {store}" if store is not None else ""
        parts.append(f"{len(split.failed)} {what} failed (their inputs{kept})")
    if split.not_run:
        parts.append(
            f"{len(split.not_run)} could not run (their environment; a rerun runs "
            "them again)"
        )
    reasons = [
        f"{r['key']}: {(r['error'] or '').splitlines()[0]}"
        for r in (split.failed + split.not_run)[:5]
    ]
    return " and ".join(parts) + (": " + "; ".join(reasons) if reasons else "")


def _Workers(workers: int | None, executor) -> int:
    """The worker count: every core by default, at most every core."""
    cores = Cores()
    if workers is None:
        return cores
    if executor is None and workers > cores:
        print(
            f"warning: workers={workers} is more than the {cores} cores this "
            f"process may use; using {cores}",
            file=sys.stderr,
            flush=True,
        )
        return cores
    return workers


def RunTasks(
    tasks,
    *,
    store: Path | None = None,
    workers: int | None = None,
    progress: bool = True,
    executor=None,
    chunk_size: int = 1,
    label: str = "runs",
    rerun_failed: bool = False,
    check_result=None,
) -> dict[str, dict]:
    """Runs every task (the callable imported in the worker), returns {key: record}
    in the order of `tasks`. record = {"key", "status": "ok" | "failed" |
    "not_run", "result": <dict or None>, "error": <str or None: exception type
    and message, plus the traceback's last lines>, "wall_seconds": float,
    "reused": bool} (the statuses: studies.engine.workers; SplitRecords counts
    them).

    workers: None = every core this process may use (Cores()), 1 = in this
    process, serially, k > 1 = a spawn ProcessPoolExecutor; more than Cores() is
    reduced to Cores() with a warning; ignored when `executor` is given (which
    is not shut down). More than MAX_TASKS tasks are refused. The tasks to run
    are submitted costliest first (Task.cost; equal costs in the order given).
    chunk_size: tasks per submission. With `store`, ok and failed records are
    kept in store/<key>.json and reused when their identity matches (failed ones
    run again with rerun_failed); not_run records are never stored.
    check_result(result) raises ValueError for a stored ok result the study
    cannot use: it is reported and run again. With `progress`, one line on
    stderr tells done/total, failed, could not run, reused, elapsed and the time
    left. SIGTERM or SIGHUP stop the workers and end the process with status
    128 + the signal's number and one line.
    """
    tasks = list(itertools.islice(tasks, MAX_TASKS + 1))
    CheckTaskCount(len(tasks), label=label)
    _CheckArguments(tasks, workers, chunk_size)
    workers = _Workers(workers, executor)
    reports = StoreReports(label)
    client = _Client(store, reports)
    if store is not None:
        from studies.engine.run_store import PrepareOutputFolder

        client.store = PrepareOutputFolder(Path(store))
        _ReadStore(tasks, client, rerun_failed, check_result)
    records = client.records

    chunks = _ChunksToRun(tasks, records, chunk_size)
    workers, parallel = _Parallel(workers, executor, len(chunks))
    client.bar = TaskProgress(
        label, {task.key: task.cost for task in tasks}, parallel, enabled=progress
    )
    for key in list(records):
        client.bar.Add(records[key])
    client.bar.Start()
    stop = None
    try:
        with StopOnSignals():
            _Run(chunks, workers, executor, client.Accept)
    except StoppedBySignal as stopped:
        stop = stopped
    finally:
        client.bar.Close()
        reports.Close()
    if stop is not None:
        _SayStopped(label, stop, len(records), len(tasks))
        raise SystemExit(stop.code)
    return {task.key: records[task.key] for task in tasks}


def _SayStopped(label: str, stop: StoppedBySignal, done: int, total: int) -> None:
    with contextlib.suppress(OSError):  # a hung-up terminal
        print(
            f"{label}: stopped by {signal.Signals(stop.signum).name}; its workers "
            f"are stopped, the {done} of {total} runs that ended are kept",
            file=sys.stderr,
            flush=True,
        )


class _Client:
    """This process's side of the records workers return: it refuses those of
    code other than its own (its simulation code, the task's modules, its
    Drake version), keeps the others (ok and failed ones in the store) and
    counts them."""

    def __init__(self, store, reports: StoreReports):
        self.store, self.reports, self.bar = store, reports, None
        self.records, self.identities, self.module_hashes = {}, {}, {}

    def ModuleHash(self, function: str) -> str | None:
        if function not in self.module_hashes:
            try:
                self.module_hashes[function] = _ModuleHash(function)
            except ValueError:
                self.module_hashes[function] = None
        return self.module_hashes[function]

    def _Refusal(self, payload: dict) -> str | None:
        """Why the records of `payload` are not this process's, or None."""
        from studies.engine.run_store import CodeHash

        drake = code_identity.DrakeVersion()
        if payload["drake"] != drake:
            return f"its worker runs Drake {payload['drake']}, this process {drake}"
        if payload["code"] != CodeHash():
            return (
                "its worker's simulation code (systems, diagrams, models) differs "
                f"from this process's (sha256 {payload['code'][:12]}, here "
                f"{CodeHash()[:12]})"
            )
        for function, module_hash in payload["modules"].items():
            if module_hash != self.ModuleHash(function):
                return (
                    f"its worker's {function.partition(':')[0]} (or a module it "
                    "imports) differs from this process's"
                )
        return None

    def Accept(self, payload: dict) -> None:
        """Keeps each record of a worker's `payload`, as not_run if the worker
        ran other code."""
        refusal = self._Refusal(payload) if "code" in payload else None
        for record in payload["records"]:
            if refusal is not None:
                error = f"DifferentCode: {refusal}; not used, not stored"
                record = {**record, "status": NOT_RUN, "result": None, "error": error}
            self._Keep(record)

    def _Keep(self, record: dict) -> None:
        key = record["key"]
        self.records[key] = record
        if record["status"] == NOT_RUN:
            detail = record["error"].splitlines()[0]
            reason = "could not run (not stored, it runs again)"
            self.reports.Add(reason, key, detail=detail)
        elif self.store is not None:
            _Store(self.store, self.identities[key], record)
        self.bar.Add(record)


def _CheckArguments(tasks: list, workers, chunk_size) -> None:
    _CheckTasks(tasks)
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValueError(f"workers={workers!r} must be an int >= 1 or None")
    if (
        isinstance(chunk_size, bool)
        or not isinstance(chunk_size, int)
        or chunk_size < 1
    ):
        raise ValueError(f"chunk_size={chunk_size!r} must be an int >= 1")


def _ReadStore(tasks: list, client: _Client, rerun_failed, check_result) -> None:
    """Fills the client's identities (key -> identity) of every task and its
    records with the stored records that can be reused; reports those run
    again and why."""
    from studies.engine.run_store import CodeHash

    code_hash, reports = CodeHash(), client.reports
    for task in tasks:
        if task.function not in client.module_hashes:
            client.module_hashes[task.function] = _ModuleHash(task.function)
        identity = client.identities[task.key] = Identity(
            task, code_hash=code_hash, module_hash=client.module_hashes[task.function]
        )
        path = client.store / f"{task.key}.json"
        document, problem = _ReadStored(path, task.key, check_result)
        if problem:
            reason = f"stored record {problem}; running it again"
            reports.Add(reason, task.key, detail=str(path))
        elif document is None:
            continue
        elif document["identity"] != identity:
            reports.Add(
                "stored record made from other inputs; running it again", task.key
            )
        elif document["record"]["status"] == FAILED and (
            rerun_failed or IsEnvironmentErrorText(document["record"]["error"])
        ):
            reports.Add("stored record failed; running it again", task.key)
        else:
            client.records[task.key] = {**document["record"], "reused": True}


def _Parallel(workers: int, executor, chunks: int) -> tuple[int, int]:
    """(the workers of a pool, how many tasks run at once): a pool has no more
    workers than chunks; a caller's executor runs as many as it has."""
    parallel = workers
    if executor is not None:
        parallel = getattr(executor, "_max_workers", None) or max(workers, 1)
    else:
        workers = min(workers, chunks)
        parallel = max(workers, 1)
    return workers, parallel


def _Store(store: Path, identity: str, record: dict) -> None:
    from studies.engine.run_store import WriteAtomically

    document = {
        "identity": identity,
        "record": record,
    }
    WriteAtomically(
        store / f"{record['key']}.json",
        (json.dumps(document, indent=1, sort_keys=True) + "\n").encode(),
    )


def _Run(chunks: list[list], workers: int, executor, deliver) -> None:
    """Runs `chunks` on `executor`, else in this process (one worker), else in a
    pool of `workers`; `deliver`(payload) is called for each chunk's records."""
    if executor is not None:
        RunInExecutor(chunks, executor, deliver)
    elif workers <= 1:
        for chunk in chunks:
            deliver({"records": RunChunk(chunk)})
    else:
        RunInPool(chunks, workers, deliver)
