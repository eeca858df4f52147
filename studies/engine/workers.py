"""What the run engine's workers run, and how a failure is told apart.

A worker imports a task's callable by name and calls it with arguments decoded
from their canonical JSON; this module is kept free of heavy imports (every
worker imports it). A record's status says what ended its run:

- "ok" (OK): the callable returned a dict, the record's result;
- "failed" (FAILED): the run failed because of its inputs: any exception the
  callable raised (a ValueError, a RuntimeError of a Drake assertion,
  SystemExit) but those below, or a worker that died of it (an exit, a crash
  signal). It is stored with its reason and reused;
- "not_run" (NOT_RUN): the run could not be made because of its environment:
  an OSError (a permission, a full disk, a lost connection), a MemoryError,
  CouldNotRunError (raised by a task, e.g. on a wall-time limit), an exception
  raised from one of these, a KeyboardInterrupt in a worker, a worker killed
  from outside (SIGKILL, SIGTERM, SIGINT, SIGHUP), a cancelled future, a worker
  whose code differs. It is never stored: the next call runs it again.

The pools that run workers are in studies.engine.pools.
"""

import builtins
import importlib
import json
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
import time
import traceback

from studies.engine import code_identity

__all__ = [
    "OK",
    "FAILED",
    "NOT_RUN",
    "STATUSES",
    "CouldNotRunError",
    "StoppedBySignal",
    "IsEnvironmentFailure",
    "IsEnvironmentErrorText",
    "CanonicalJson",
    "RunChunk",
    "RunWorkerChunk",
    "StartWorker",
    "Cores",
]

OK, FAILED, NOT_RUN = "ok", "failed", "not_run"
#: Every status a record may have; only OK and FAILED records are stored.
STATUSES = (OK, FAILED, NOT_RUN)

#: Lines of the traceback kept in a failed record's error.
_TRACEBACK_LINES = 6


class CouldNotRunError(Exception):
    """Raised by a task whose run could not be made for a reason of its
    environment (e.g. a wall-time limit on a busy machine): its record is
    "not_run", never stored, and the next call runs it again."""


class StoppedBySignal(SystemExit):
    """SIGTERM or SIGHUP of a study (studies.engine.pools.StopOnSignals): ends
    it with status 128 + the signal's number."""

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum = signum


_ENVIRONMENT_TYPES = (OSError, MemoryError, CouldNotRunError)
#: Errors of the environment known by name only (not imported here).
_ENVIRONMENT_NAMES = {"CancelledError", "KeyboardInterrupt"}
#: The names of every error of the environment (for the errors of stored
#: records: an older engine stored some of them as failures).
_ENVIRONMENT_ERROR_NAMES = (
    _ENVIRONMENT_NAMES
    | {"CouldNotRunError"}
    | {
        name
        for name, value in vars(builtins).items()
        if isinstance(value, type) and issubclass(value, (OSError, MemoryError))
    }
)


def IsEnvironmentFailure(error: BaseException) -> bool:
    """Whether `error`, or an exception it was raised from (`raise ... from`),
    says that the run's environment failed, not its inputs (see the module's
    statuses)."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        names = {kind.__name__ for kind in type(error).__mro__}
        if isinstance(error, _ENVIRONMENT_TYPES) or names & _ENVIRONMENT_NAMES:
            return True
        error = error.__cause__
    return False


def IsEnvironmentErrorText(error: str | None) -> bool:
    """Whether a record's `error` text names an error of the environment."""
    name = (error or "").partition(":")[0].strip()
    return name in _ENVIRONMENT_ERROR_NAMES


def CanonicalJson(value) -> str:
    """The JSON of `value` with sorted keys and no spaces (what an identity
    hashes)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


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
    floats as None (as studies.engine.run_store.Jsonable), without importing numpy."""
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


def _RunOne(key: str, function: str, arguments_json: str, *, in_worker: bool) -> dict:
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
        status, error = OK, None
    except StoppedBySignal:
        raise
    except KeyboardInterrupt as caught:
        if not in_worker:
            raise  # Ctrl-C of the study itself
        status, result, error = NOT_RUN, None, _Error(caught)
    except BaseException as caught:  # SystemExit and Drake's errors alike
        status = NOT_RUN if IsEnvironmentFailure(caught) else FAILED
        result, error = None, _Error(caught)
    return {
        "key": key,
        "status": status,
        "result": result,
        "error": error,
        "wall_seconds": time.perf_counter() - start,
        "reused": False,
    }


def RunChunk(items: list[tuple[str, str, str]]) -> list[dict]:
    """Records of (key, function, arguments JSON) items, in order, run in this
    process (a KeyboardInterrupt ends them)."""
    return [_RunOne(*item, in_worker=False) for item in items]


_code_hash = None
_module_hashes = {}


def _ModuleHash(function: str) -> str | None:
    if function not in _module_hashes:
        try:
            _module_hashes[function] = code_identity.ModuleHash(function)
        except Exception:  # a module that cannot be found or imported: the
            _module_hashes[function] = None  # records say why already
    return _module_hashes[function]


def RunWorkerChunk(items: list[tuple[str, str, str]], submission: int = 0) -> dict:
    """RunChunk in a worker: {"records", "code", "drake", "modules": {function:
    hash}}, the records with the identity of the code that made them (the
    client refuses records of other code). `submission` changes nothing but
    the call, so that an executor that keeps results by call (Dask) runs a
    chunk submitted again."""
    global _code_hash
    records = [_RunOne(*item, in_worker=True) for item in items]
    if _code_hash is None:
        _code_hash = code_identity.SourceHash()
    return {
        "records": records,
        "code": _code_hash,
        "drake": code_identity.DrakeVersion(),
        "modules": {item[1]: _ModuleHash(item[1]) for item in items},
    }


def _ExitWithParent() -> None:
    """Ends this process as soon as its parent dies (even by SIGKILL)."""
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def Watch():
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(1)

    threading.Thread(target=Watch, name="parent watch", daemon=True).start()


def StartWorker() -> None:
    """The initializer of a pool's worker process: Ctrl-C is the study's to
    handle (it stops its workers), and the worker ends with its parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _ExitWithParent()


def Cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return os.cpu_count() or 1
