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

The workers' side and the pools are in studies.engine.workers, the progress
line in studies.engine.progress; python -m studies.run_engine measures
the engine's own per-task overhead on trivial tasks.
"""

import ast
import dataclasses
import hashlib
import importlib.util
import json
import math
import os
import re
from pathlib import Path

from studies.engine.progress import StoreReports, TaskProgress
from studies.engine.workers import (
    CanonicalJson,
    Cores,
    RunChunk,
    RunInExecutor,
    RunInPool,
)

__all__ = [
    "STORE_FORMAT",
    "Task",
    "Identity",
    "RunTasks",
]

#: Bumped when the layout of a stored record changes (old files are then rerun).
STORE_FORMAT = 1

_KEY = re.compile(r"[A-Za-z0-9_.-]+")
_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_FUNCTION = re.compile(rf"{_NAME}(\.{_NAME})*:{_NAME}(\.{_NAME})*")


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


def _ModuleFile(module: str) -> Path | None:
    """The source file of `module`, None for one without (or not found)."""
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    origin = None if spec is None else spec.origin
    return Path(origin) if origin and os.path.isfile(origin) else None


def _ImportedStudyModules(path: Path, package: str, roots: set[str]) -> set[str]:
    """The modules (and packages) under `roots` that the file `path` of
    `package` imports, at its top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names = [base] + [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        found.update(name for name in names if name.split(".")[0] in roots)
    return found


def _ModuleHash(function: str) -> str:
    """sha256 of the sources of the task's module and of every module of studies
    (or of the task's own top-level package) it imports, directly or through
    others (studies/ is not part of run_store.CodeHash, and task functions live
    there)."""
    module = function.partition(":")[0]
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError) as error:
        raise ValueError(
            f"function {function!r}: cannot find {module}: {error}"
        ) from error
    if spec is None:
        raise ValueError(f"function {function!r}: there is no module {module}")
    files, pending, roots = {}, [module], {"studies", module.split(".")[0]}
    while pending:
        name = pending.pop()
        path = None if name in files else _ModuleFile(name)
        if path is None:
            files.setdefault(name, None)
            continue
        files[name] = path
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        pending.extend(_ImportedStudyModules(path, package, roots) - set(files))
    digest = hashlib.sha256()
    for name in sorted(name for name, path in files.items() if path is not None):
        digest.update(name.encode() + b"\0" + files[name].read_bytes() + b"\0")
    return digest.hexdigest()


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


def _Chunks(items: list, size: int) -> list[list]:
    return [items[i : i + size] for i in range(0, len(items), size)]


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
    _CheckArguments(tasks, workers, chunk_size)
    if workers is None:
        workers = Cores()
    records, identities = {}, {}
    reports = StoreReports(label)
    if store is not None:
        from studies.engine.run_store import PrepareOutputFolder

        store = PrepareOutputFolder(Path(store))
        _ReadStore(tasks, store, records, identities, reports, rerun_failed)

    # The costliest first (a stable sort: equal costs keep their order).
    to_run = sorted(
        (task for task in tasks if task.key not in records), key=lambda t: -t.cost
    )
    chunks = _Chunks(
        [(t.key, t.function, CanonicalJson(t.arguments)) for t in to_run], chunk_size
    )
    workers, parallel = _Parallel(workers, executor, len(chunks))
    bar = TaskProgress(
        label, {task.key: task.cost for task in tasks}, parallel, enabled=progress
    )
    for key in list(records):
        bar.Add(records[key])
    bar.Start()

    def Finish(record: dict) -> None:
        records[record["key"]] = record
        if store is not None:
            _Store(store, identities[record["key"]], record)
        bar.Add(record)

    try:
        _Run(chunks, workers, executor, Finish)
    finally:
        bar.Close()
        reports.Close()
    return {task.key: records[task.key] for task in tasks}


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


def _ReadStore(
    tasks: list, store: Path, records: dict, identities: dict, reports, rerun_failed
) -> None:
    """Fills `identities` (key -> identity) of every task and `records` with the
    stored records that can be reused; reports those run again and why."""
    from studies.engine.run_store import CodeHash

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


def _Run(chunks: list[list], workers: int, executor, finish) -> None:
    """Runs `chunks` on `executor`, else in this process (one worker), else in a
    pool of `workers`; `finish`(record) is called for each record."""
    if executor is not None:
        RunInExecutor(chunks, executor, finish)
    elif workers <= 1:
        for chunk in chunks:
            for record in RunChunk(chunk):
                finish(record)
    else:
        RunInPool(chunks, workers, finish)
