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
- An exception in a task is a "failed" record with its reason. A worker process
  that dies (os._exit, a segfault) breaks the pool: the tasks that were in
  flight are run again one submission at a time in a new pool, so that the task
  that kills its worker is recorded as failed ("its worker process died") and
  the others end as they would have.
- A task's `cost` (its expected wall time, in any unit) orders the runs
  longest first, so that the workers end together, and weighs the progress
  line's estimate of the time left; it is no part of the identity.
- With `store`, every record is written atomically to store/<key>.json with its
  identity (a hash of the function, its arguments, the project's code hash and
  the source file of the task's module); a later call reuses a record of the same
  identity and runs again one made from other inputs or unreadable (reported on
  stderr).

Run as a script, it measures its own per-task overhead on trivial tasks.
"""

import concurrent.futures
import dataclasses
import hashlib
import importlib
import importlib.util
import json
import math
import multiprocessing
import os
import re
import sys
import threading
import time
import traceback
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from studies.command_line import StudyParser

__all__ = [
    "STORE_FORMAT",
    "CanonicalJson",
    "Task",
    "Identity",
    "FormatSeconds",
    "RunTasks",
    "run",
    "main",
    "Cores",
]

#: Bumped when the layout of a stored record changes (old files are then rerun).
STORE_FORMAT = 1

_KEY = re.compile(r"[A-Za-z0-9_.-]+")
_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_FUNCTION = re.compile(rf"{_NAME}(\.{_NAME})*:{_NAME}(\.{_NAME})*")
#: Lines of the traceback kept in a failed record's error.
_TRACEBACK_LINES = 6
#: Names reported one by one on stderr per reason before a count.
_REPORTED_NAMES = 20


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


def CanonicalJson(value) -> str:
    """The JSON of `value` with sorted keys and no spaces (what an identity
    hashes)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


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


# What a worker runs (kept free of heavy imports: every worker imports this).

_callables = {}


def _Import(function: str):
    if function not in _callables:
        module, _, name = function.partition(":")
        target = importlib.import_module(module)
        for part in name.split("."):
            target = getattr(target, part)
        _callables[function] = target
    return _callables[function]


def _Plain(value):
    """`value` with numpy scalars and arrays as Python values and non-finite
    floats as None (as studies.run_store.Jsonable), without importing numpy."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _Plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_Plain(v) for v in value]
    if type(value).__module__ == "numpy" and hasattr(value, "tolist"):
        return _Plain(value.tolist())
    return value


def _Error(error: BaseException) -> str:
    # The frames below this module's own: the same in any process.
    lines = traceback.format_tb(error.__traceback__.tb_next)
    tail = "".join(lines).splitlines()[-_TRACEBACK_LINES:]
    return "\n".join([f"{type(error).__name__}: {error}", *tail])


def _RunOne(key: str, function: str, arguments_json: str) -> dict:
    start = time.perf_counter()
    try:
        result = _Import(function)(**json.loads(arguments_json))
        if not isinstance(result, dict):
            raise TypeError(
                f"{function} returned a {type(result).__name__}, not a dict"
            )
        # The record holds what its JSON file would: the same whether it was
        # computed here or in another process, stored or not.
        result = json.loads(CanonicalJson(_Plain(result)))
        status, error = "ok", None
    except Exception as caught:
        status, result, error = "failed", None, _Error(caught)
    return {
        "key": key,
        "status": status,
        "result": result,
        "error": error,
        "wall_seconds": time.perf_counter() - start,
        "reused": False,
    }


def _RunChunk(items: list[tuple[str, str, str]]) -> list[dict]:
    """Records of (key, function, arguments JSON) items, in order."""
    return [_RunOne(*item) for item in items]


# The store.


def _ModuleHash(function: str) -> str:
    """sha256 of the source file of the task's module (studies/ is not part of
    run_store.CodeHash, and task functions live there)."""
    module = function.partition(":")[0]
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError) as error:
        raise ValueError(
            f"function {function!r}: cannot find {module}: {error}"
        ) from error
    if spec is None:
        raise ValueError(f"function {function!r}: there is no module {module}")
    origin = spec.origin or module
    if os.path.isfile(origin):
        return hashlib.sha256(Path(origin).read_bytes()).hexdigest()
    return hashlib.sha256(origin.encode()).hexdigest()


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


def _ReadStored(path: Path, key: str) -> tuple[dict | None, str | None]:
    """(document, None) of a readable store file, (None, reason) otherwise."""
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        return None, f"unreadable ({type(error).__name__})"
    record = document.get("record") if isinstance(document, dict) else None
    if (
        not isinstance(record, dict)
        or set(record) != _RECORD_FIELDS
        or record["key"] != key
        or record["status"] not in ("ok", "failed")
        or not isinstance(document.get("identity"), str)
    ):
        return None, "not a run record"
    return document, None


class _Reports:
    """Names reported on stderr, per reason, up to _REPORTED_NAMES each."""

    def __init__(self, label: str):
        self._label, self._names = label, {}

    def Add(self, reason: str, name: str) -> None:
        names = self._names.setdefault(reason, [])
        names.append(name)
        if len(names) <= _REPORTED_NAMES:
            print(f"{self._label}: {name}: {reason}", file=sys.stderr, flush=True)

    def Close(self) -> None:
        for reason, names in self._names.items():
            if len(names) > _REPORTED_NAMES:
                print(
                    f"{self._label}: {len(names)} runs in all: {reason}",
                    file=sys.stderr,
                    flush=True,
                )


# Progress.


def FormatSeconds(seconds: float) -> str:
    """A duration for progress lines: '42 s', '7 min', '1.5 h', '3 days', '? s'."""
    if not math.isfinite(seconds):
        return "? s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.0f} days"


class _Progress:
    """One line on stderr: done/total, failed, reused, elapsed and the time left
    for all the runs. On a terminal it is rewritten in place (every second, also
    while no run ends); otherwise it is printed at every tenth of the runs, at
    most every `interval` s as runs end, and every `heartbeat` s while none does.

    The time left is the wall time per unit of cost of the runs computed so far
    times the cost of the runs left, shared by the workers (no more of them than
    runs left), counted down from the last run that ended."""

    def __init__(
        self,
        label: str,
        costs: dict[str, float],
        parallel: int,
        *,
        enabled: bool,
        interval: float = 5.0,
        heartbeat: float = 30.0,
    ):
        self._label, self._costs = label, costs
        self._total, self._parallel = len(costs), max(parallel, 1)
        self._enabled = enabled and self._total > 0
        self._tty = sys.stderr.isatty()
        self._interval, self._heartbeat = interval, heartbeat
        self._start = self._last = time.perf_counter()
        self._next_tenth = 1
        self.done = self.failed = self.reused = 0
        self._cost_left = sum(costs.values())
        self._wall = self._run_cost = 0.0
        self._estimate, self._estimated_at = math.inf, self._start
        self._printed_done = -1
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ticker = None

    def Start(self) -> None:
        """Starts the line's updates while no run ends."""
        if self._enabled and self._ticker is None:
            period = 1.0 if self._tty else self._heartbeat
            self._ticker = threading.Thread(
                target=self._Tick, args=(period,), daemon=True
            )
            self._ticker.start()

    def _Tick(self, period: float) -> None:
        while not self._stop.wait(period):
            with self._lock:
                if time.perf_counter() - self._last >= period * 0.99:
                    self._Print(final=False)

    def Add(self, record: dict) -> None:
        with self._lock:
            cost = self._costs[record["key"]]
            self.done += 1
            self.failed += record["status"] == "failed"
            self._cost_left -= cost
            if record["reused"]:
                self.reused += 1
            else:
                self._wall += record["wall_seconds"]
                self._run_cost += cost
            now = time.perf_counter()
            left = self._total - self.done
            if left == 0:
                self._estimate = 0.0
            elif self._run_cost > 0 and self._wall > 0:
                parallel = min(self._parallel, left)
                rate = self._wall / self._run_cost
                self._estimate = rate * max(self._cost_left, 0.0) / parallel
            self._estimated_at = now
            self._Report()

    def Remaining(self, now: float | None = None) -> float:
        """Seconds left (inf before any computed run has ended)."""
        now = time.perf_counter() if now is None else now
        if self.done == self._total:
            return 0.0
        return max(self._estimate - (now - self._estimated_at), 0.0)

    def Line(self) -> str:
        now = time.perf_counter()
        return (
            f"{self._label}: {self.done}/{self._total} done, {self.failed} failed, "
            f"{self.reused} reused, {FormatSeconds(now - self._start)} elapsed, "
            f"about {FormatSeconds(self.Remaining(now))} left"
        )

    def _Print(self, *, final: bool) -> None:
        if self._tty:
            end = "\n" if final else ""
            print(f"\r{self.Line()}\033[K", end=end, file=sys.stderr, flush=True)
        else:
            print(self.Line(), file=sys.stderr, flush=True)
        self._last = time.perf_counter()
        self._printed_done = self.done

    def _Report(self) -> None:
        if not self._enabled:
            return
        now = time.perf_counter()
        if self._tty:
            if now - self._last >= 0.2:
                self._Print(final=False)
            return
        tenth = self.done * 10 >= self._next_tenth * self._total
        if tenth or now - self._last >= self._interval:
            self._Print(final=False)
            while self._next_tenth * self._total <= self.done * 10:
                self._next_tenth += 1

    def Close(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        if self._enabled:
            with self._lock:
                # Off a terminal, the last line may already say it all.
                if self._tty or self._printed_done != self.done:
                    self._Print(final=True)


# Running.


def _Chunks(items: list, size: int) -> list[list]:
    return [items[i : i + size] for i in range(0, len(items), size)]


def _DeadWorker(key: str, error: BaseException) -> dict:
    return {
        "key": key,
        "status": "failed",
        "result": None,
        "error": f"{type(error).__name__}: its worker process died while running "
        f"it ({error})",
        "wall_seconds": 0.0,
        "reused": False,
    }


def _Failed(key: str, error: BaseException) -> dict:
    return {
        "key": key,
        "status": "failed",
        "result": None,
        "error": f"{type(error).__name__}: the executor could not run it ({error})",
        "wall_seconds": 0.0,
        "reused": False,
    }


def _NewPool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn")
    )


def _StopPool(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Stops `pool` without waiting for the runs in flight (on Ctrl-C)."""
    # The executor has no public way to stop its workers' current tasks.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()


def _RunInPool(chunks: list[list], workers: int, finish) -> None:
    """Runs `chunks` in a spawn pool of `workers`, at most 2 * workers chunks in
    flight; `finish`(record) is called for each record as it comes."""
    pending = list(reversed(chunks))  # popped from the end, in order
    suspects = []  # chunks in flight when a worker died: run one at a time
    pool = _NewPool(workers)
    try:
        while pending or suspects:
            if suspects:
                chunk = suspects.pop()
                future = pool.submit(_RunChunk, chunk)
                try:
                    records = future.result()
                except BrokenProcessPool as error:
                    pool.shutdown(wait=True)
                    pool = _NewPool(workers)
                    if len(chunk) == 1:
                        finish(_DeadWorker(chunk[0][0], error))
                    else:
                        suspects.extend([item] for item in reversed(chunk))
                    continue
                for record in records:
                    finish(record)
                continue
            in_flight = {}
            broken = None
            while (pending or in_flight) and broken is None:
                while pending and len(in_flight) < 2 * workers:
                    chunk = pending.pop()
                    in_flight[pool.submit(_RunChunk, chunk)] = chunk
                done, _ = concurrent.futures.wait(
                    in_flight, return_when=concurrent.futures.FIRST_COMPLETED
                )
                for future in done:
                    chunk = in_flight.pop(future)
                    try:
                        records = future.result()
                    except BrokenProcessPool as error:
                        broken = error
                        suspects.append(chunk)
                        continue
                    for record in records:
                        finish(record)
            if broken is not None:
                # Every chunk in flight is lost with the pool; which one killed
                # its worker is found by running them one at a time.
                suspects.extend(in_flight.values())
                suspects.reverse()
                pool.shutdown(wait=True)
                pool = _NewPool(workers)
    except BaseException:
        _StopPool(pool)
        raise
    pool.shutdown(wait=True)


def _RunInExecutor(chunks: list[list], executor, finish) -> None:
    """Runs `chunks` on a caller's executor (not shut down here); a chunk whose
    future fails (a lost worker, a broken pool) ends as failed records."""
    futures = {}
    for chunk in chunks:
        try:
            futures[executor.submit(_RunChunk, chunk)] = chunk
        except Exception as error:
            for item in chunk:
                finish(_Failed(item[0], error))
    for future in concurrent.futures.as_completed(futures):
        chunk = futures[future]
        try:
            records = future.result()
        except Exception as error:
            for item in chunk:
                finish(_Failed(item[0], error))
            continue
        for record in records:
            finish(record)


def Cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _CheckTasks(tasks: list) -> None:
    seen = set()
    for task in tasks:
        if not isinstance(task, Task):
            raise ValueError(f"{task!r} is not a Task")
        if task.key in seen:
            raise ValueError(f"Task key {task.key!r} is given twice")
        seen.add(task.key)


def RunTasks(
    tasks,
    *,
    store: Path | None = None,
    workers: int | None = None,
    progress: bool = True,
    executor=None,
    chunk_size: int = 1,
    label: str = "runs",
    rerun_failed: bool = True,
) -> dict[str, dict]:
    """Runs every task (the callable imported in the worker), returns {key: record}
    in the order of `tasks`. record = {"key", "status": "ok" | "failed", "result":
    <dict or None>, "error": <str or None: exception type and message, plus the
    traceback's last lines>, "wall_seconds": float, "reused": bool}.

    workers: None = every core this process may use (Cores()), 1 = in this
    process, serially, k > 1 = a spawn ProcessPoolExecutor; ignored when
    `executor` is given (which is not shut down). The tasks to run are submitted
    costliest first (Task.cost; equal costs in the order given). chunk_size:
    tasks per submission. With `store`, finished records are kept in
    store/<key>.json and reused when their identity matches; stored failed
    records are run again unless rerun_failed is False. With `progress`, one
    line on stderr tells done/total, failed, reused, elapsed and the time left
    for all of them.
    """
    tasks = list(tasks)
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
    if workers is None:
        workers = Cores()

    records, identities = {}, {}
    reports = _Reports(label)
    if store is not None:
        from studies.run_store import CodeHash, PrepareOutputFolder

        store = PrepareOutputFolder(Path(store))
        code_hash = CodeHash()
        module_hashes = {}
        for task in tasks:
            if task.function not in module_hashes:
                module_hashes[task.function] = _ModuleHash(task.function)
            identities[task.key] = Identity(
                task, code_hash=code_hash, module_hash=module_hashes[task.function]
            )
            document, problem = _ReadStored(store / f"{task.key}.json", task.key)
            if problem:
                reports.Add(f"stored record {problem}; running it again", task.key)
            elif document is None:
                continue
            elif document["identity"] != identities[task.key]:
                reports.Add(
                    "stored record made from other inputs; running it again", task.key
                )
            elif document["record"]["status"] == "failed" and rerun_failed:
                reports.Add("stored record failed; running it again", task.key)
            else:
                records[task.key] = {**document["record"], "reused": True}

    # The costliest first (a stable sort: equal costs keep their order).
    to_run = sorted(
        (task for task in tasks if task.key not in records), key=lambda t: -t.cost
    )
    parallel = workers
    if executor is not None:
        parallel = getattr(executor, "_max_workers", None) or max(workers, 1)
    chunks = _Chunks(
        [(t.key, t.function, CanonicalJson(t.arguments)) for t in to_run], chunk_size
    )
    if executor is None:
        workers = min(workers, len(chunks))
        parallel = max(workers, 1)
    bar = _Progress(
        label, {task.key: task.cost for task in tasks}, parallel, enabled=progress
    )
    for key in list(records):
        bar.Add(records[key])
    bar.Start()

    def Finish(record: dict) -> None:
        records[record["key"]] = record
        if store is not None:
            from studies.run_store import WriteAtomically

            document = {
                "identity": identities[record["key"]],
                "record": record,
            }
            WriteAtomically(
                store / f"{record['key']}.json",
                (json.dumps(document, indent=1, sort_keys=True) + "\n").encode(),
            )
        bar.Add(record)

    try:
        if executor is not None:
            _RunInExecutor(chunks, executor, Finish)
        elif workers <= 1:
            for chunk in chunks:
                for record in _RunChunk(chunk):
                    Finish(record)
        else:
            _RunInPool(chunks, workers, Finish)
    finally:
        bar.Close()
        reports.Close()
    return {task.key: records[task.key] for task in tasks}


# The overhead measurement (python -m studies.run_engine).


def run(*, out: Path, tasks: int = 2000, progress: bool = False) -> dict:
    """Seconds per trivial task (builtins:dict, which returns its arguments) for
    workers 1 and 2 and chunk sizes 1 and 50, pool start-up included; written to
    out/engine_overhead.json."""
    from studies.run_store import PrepareOutputFolder, WriteAtomically

    out = PrepareOutputFolder(out)
    trivial = [Task(f"t{i}", "builtins:dict", {"i": i}) for i in range(tasks)]
    measured = []
    for workers in (1, 2):
        for chunk_size in (1, 50):
            start = time.perf_counter()
            records = RunTasks(
                trivial, workers=workers, chunk_size=chunk_size, progress=progress
            )
            wall = time.perf_counter() - start
            assert all(r["result"] == {"i": i} for i, r in enumerate(records.values()))
            measured.append(
                {
                    "workers": workers,
                    "chunk_size": chunk_size,
                    "tasks": tasks,
                    "wall_seconds": wall,
                    "seconds_per_task": wall / tasks,
                }
            )
    store = out / "store"
    for label in ("store, first call", "store, all reused"):
        start = time.perf_counter()
        RunTasks(trivial, workers=1, store=store, progress=progress)
        wall = time.perf_counter() - start
        measured.append(
            {
                "workers": 1,
                "chunk_size": 1,
                "tasks": tasks,
                "case": label,
                "wall_seconds": wall,
                "seconds_per_task": wall / tasks,
            }
        )
    WriteAtomically(
        out / "engine_overhead.json",
        (json.dumps(measured, indent=2) + "\n").encode(),
    )
    for row in measured:
        print(
            f"workers={row['workers']} chunk_size={row['chunk_size']:>2} "
            f"{row.get('case', ''):<18} {row['wall_seconds']:7.3f} s for "
            f"{tasks} tasks = {1e3 * row['seconds_per_task']:.3f} ms/task"
        )
    return {"runs": measured}


def main():
    parser = StudyParser(__doc__)
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("output") / "engine_overhead",
        help="output folder (default: output/engine_overhead)",
    )
    parser.add_argument(
        "--tasks", type=int, default=2000, help="trivial tasks per case"
    )
    args = parser.parse_args()
    run(out=args.out, tasks=args.tasks)


if __name__ == "__main__":
    main()
