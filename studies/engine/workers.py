"""What the run engine's workers run, and the pools that run it.

A worker imports a task's callable by name and calls it with arguments decoded
from their canonical JSON; this module is kept free of heavy imports (every
worker imports it). A pool that breaks (a worker process died) is replaced,
and the chunks that were in flight are run again one at a time, so that the
one that kills its worker is found (studies.engine.run_engine).
"""

import concurrent.futures
import importlib
import json
import math
import multiprocessing
import os
import time
import traceback
from concurrent.futures.process import BrokenProcessPool

__all__ = ["CanonicalJson", "RunChunk", "RunInPool", "RunInExecutor", "Cores"]

#: Lines of the traceback kept in a failed record's error.
_TRACEBACK_LINES = 6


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


def RunChunk(items: list[tuple[str, str, str]]) -> list[dict]:
    """Records of (key, function, arguments JSON) items, in order."""
    return [_RunOne(*item) for item in items]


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


def RunInPool(chunks: list[list], workers: int, finish) -> None:
    """Runs `chunks` in a spawn pool of `workers`, at most 2 * workers chunks in
    flight; `finish`(record) is called for each record as it comes."""
    pending = list(reversed(chunks))  # popped from the end, in order
    suspects = []  # chunks in flight when a worker died: run one at a time
    pool = _NewPool(workers)
    try:
        while pending or suspects:
            if suspects:
                chunk = suspects.pop()
                future = pool.submit(RunChunk, chunk)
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
                    in_flight[pool.submit(RunChunk, chunk)] = chunk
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


def RunInExecutor(chunks: list[list], executor, finish) -> None:
    """Runs `chunks` on a caller's executor (not shut down here); a chunk whose
    future fails (a lost worker, a broken pool) ends as failed records."""
    futures = {}
    for chunk in chunks:
        try:
            futures[executor.submit(RunChunk, chunk)] = chunk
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
