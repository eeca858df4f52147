"""The run engine's pools: a spawn process pool of its own (RunInPool), a
caller's executor such as Dask's (RunInExecutor), and what ends them.

Each calls `deliver(payload)` with what studies.engine.workers.RunWorkerChunk
returns (records with the identity of the code that made them), or, for the
records this process makes for tasks that did not end in a worker,
{"records": [...]} alone.

- A pool that breaks (a worker process died) is replaced, and the chunks that
  were in flight are run again one task at a time, so that the one that kills
  its worker is found: it is "failed" if its worker exited or crashed
  (os._exit, SIGSEGV, SIGABRT), "not_run" if it was killed from outside
  (SIGKILL, as the out-of-memory killer does, SIGTERM, SIGINT, SIGHUP); the
  others end as they would have.
- On a caller's executor, the tasks of a future that says it killed its
  workers (Dask's KilledWorker, which also blames the tasks that shared a worker
  with the one that killed it) run again one at a time after the others: one
  that kills its workers alone is "failed"; a future cancelled or lost for
  another reason is submitted again once (its tasks alone), then is "not_run".
- StopOnSignals turns SIGTERM and SIGHUP into StoppedBySignal, so that the
  workers are stopped (and the futures cancelled) on the way out; the workers
  of the pool also end when this process dies (studies.engine.workers.StartWorker).
"""

import concurrent.futures
import contextlib
import itertools
import multiprocessing
import signal
import threading
from concurrent.futures.process import BrokenProcessPool

from studies.engine.workers import (
    FAILED,
    NOT_RUN,
    RunWorkerChunk,
    StartWorker,
    StoppedBySignal,
)

__all__ = ["RunInPool", "RunInExecutor", "StopOnSignals"]

#: Signals that kill a worker from outside: its task is not to blame.
_KILLING_SIGNALS = {signal.SIGKILL, signal.SIGTERM, signal.SIGINT, signal.SIGHUP}
#: Signals that end a study (its workers are stopped first).
_STOPPING_SIGNALS = (signal.SIGTERM, signal.SIGHUP)
#: Seconds a stopped worker is given to end before it is killed.
_STOP_SECONDS = 5.0


def _Record(key: str, status: str, error: str) -> dict:
    return {"key": key, "status": status, "result": None, "error": error,
            "wall_seconds": 0.0, "reused": False}  # fmt: skip


def _Message(error: BaseException, what: str = "") -> str:
    """'Type: what (message)' of an error, without empty parts."""
    detail = "; ".join(part for part in (what, str(error)) if part)
    return f"{type(error).__name__}: {detail}" if detail else type(error).__name__


def _NotRun(chunk: list, error: BaseException, what: str) -> dict:
    message = f"{_Message(error, what)}; not stored, it runs again"
    return {"records": [_Record(item[0], NOT_RUN, message) for item in chunk]}


def _DeadWorker(key: str, error: BaseException, exitcode: int | None) -> dict:
    """The record of a task whose worker died while it ran alone."""
    name, again = type(error).__name__, "not stored, it runs again"
    if exitcode is None:
        cause = "of an unknown cause"
        return _Record(key, NOT_RUN, f"{name}: its worker died {cause}; {again}")
    if exitcode < 0 and -exitcode in _KILLING_SIGNALS:
        cause = f"killed by {signal.Signals(-exitcode).name} (from outside, e.g. "
        cause += "out of memory)"
        return _Record(key, NOT_RUN, f"{name}: its worker was {cause}; {again}")
    cause = (
        f"signal {signal.Signals(-exitcode).name}"
        if exitcode < 0
        else f"exit code {exitcode}"
    )
    return _Record(
        key, FAILED, f"{name}: its worker process died while running it ({cause})"
    )


def _NewPool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=StartWorker,
    )


def _Processes(pool) -> list:
    # The executor has no public way to reach its workers (to stop them, to
    # read the exit code of the one that died).
    return list((getattr(pool, "_processes", None) or {}).values())


def _StopPool(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Stops `pool` without waiting for the runs in flight (Ctrl-C, a signal)."""
    processes = _Processes(pool)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(_STOP_SECONDS)
        if process.is_alive():
            process.kill()


def _RunAlone(pool, workers: int, chunk: list, suspects: list, deliver):
    """Runs a chunk that was in flight when a worker died, alone; returns the
    pool to go on with (a new one if this chunk broke it)."""
    future = pool.submit(RunWorkerChunk, chunk)
    processes = _Processes(pool)  # one: this chunk's
    try:
        payload = future.result()
    except BrokenProcessPool as error:
        pool.shutdown(wait=True)
        if len(chunk) > 1:
            suspects.extend([item] for item in reversed(chunk))
        else:
            codes = [process.exitcode for process in processes]
            exitcode = codes[0] if len(codes) == 1 else None
            deliver({"records": [_DeadWorker(chunk[0][0], error, exitcode)]})
        return _NewPool(workers)
    except Exception as error:
        deliver(_NotRun(chunk, error, "the pool could not run it"))
        return pool
    deliver(payload)
    return pool


def _RunBatch(pool, workers: int, pending: list, suspects: list, deliver):
    """Runs the pending chunks, at most 2 * workers in flight, until they are
    done or a worker dies (the chunks it lost are then `suspects`); returns the
    pool to go on with."""
    in_flight, broken = {}, False
    while (pending or in_flight) and not broken:
        while pending and len(in_flight) < 2 * workers and not broken:
            chunk = pending.pop()
            try:
                in_flight[pool.submit(RunWorkerChunk, chunk)] = chunk
            except BrokenProcessPool:  # broken since the last wait
                pending.append(chunk)
                broken = True
        done, _ = concurrent.futures.wait(
            in_flight, return_when=concurrent.futures.FIRST_COMPLETED
        )
        for future in done:
            broken |= _Collect(future, in_flight.pop(future), suspects, deliver)
    if not broken:
        return pool
    # The chunks in flight are lost with the pool, but those that ended before
    # it broke; which one killed its worker is found by running them one at a
    # time.
    pool.shutdown(wait=True)
    for future, chunk in in_flight.items():
        _Collect(future, chunk, suspects, deliver)
    suspects.reverse()
    return _NewPool(workers)


def _Collect(future, chunk: list, suspects: list, deliver) -> bool:
    """Delivers the records of a chunk's ended future; True if its pool broke
    (the chunk is then a suspect)."""
    try:
        payload = future.result()
    except BrokenProcessPool:
        suspects.append(chunk)
        return True
    except Exception as error:
        deliver(_NotRun(chunk, error, "the pool could not run it"))
        return False
    deliver(payload)
    return False


def RunInPool(chunks: list[list], workers: int, deliver) -> None:
    """Runs `chunks` in a spawn pool of `workers`; `deliver`(payload) is called
    for each chunk as it ends."""
    pending = list(reversed(chunks))  # popped from the end, in order
    suspects = []  # chunks in flight when a worker died: run one at a time
    pool = _NewPool(workers)
    try:
        while pending or suspects:
            if suspects:
                pool = _RunAlone(pool, workers, suspects.pop(), suspects, deliver)
            else:
                pool = _RunBatch(pool, workers, pending, suspects, deliver)
    except BaseException:
        _StopPool(pool)
        raise
    pool.shutdown(wait=True)


def _KilledItsWorkers(error: BaseException) -> bool:
    return "KilledWorker" in {kind.__name__ for kind in type(error).__mro__}


def _Retry(error: Exception, chunk: list, attempt: int, retry) -> dict | None:
    """What follows a chunk's failed future: its tasks alone again (so that no
    other is blamed), once; then not_run records (returned)."""
    if len(chunk) > 1:
        for item in chunk:
            retry([item], attempt + 1)
    elif attempt == 0:
        retry(chunk, 1)
    else:
        return _NotRun(chunk, error, "the executor could not run it")
    return None


def _RunOnExecutor(
    chunks: list[list], executor, deliver, suspects, submissions
) -> None:
    """Runs `chunks` at once; the tasks of a chunk whose future says it killed
    its workers (Dask's KilledWorker, which also blames the tasks that were on
    a worker killed by another) are `suspects`, to run alone; with `suspects`
    None, they are failed."""
    futures = {}

    def Submit(chunk: list, attempt: int) -> None:
        try:
            future = executor.submit(RunWorkerChunk, chunk, next(submissions))
            futures[future] = (chunk, attempt)
        except Exception as error:
            deliver(_NotRun(chunk, error, "the executor refused it"))

    for chunk in chunks:
        Submit(chunk, 0)
    try:
        while futures:
            done, _ = concurrent.futures.wait(
                futures, return_when=concurrent.futures.FIRST_COMPLETED
            )
            for future in done:
                chunk, attempt = futures.pop(future)
                try:
                    payload = future.result()
                except Exception as error:
                    if not _KilledItsWorkers(error):
                        payload = _Retry(error, chunk, attempt, Submit)
                    elif suspects is not None:
                        suspects.extend(chunk)
                        payload = None
                    else:
                        records = [_Record(chunk[0][0], FAILED, _Message(error))]
                        payload = {"records": records}
                if payload is not None:
                    deliver(payload)
    except BaseException:
        for future in futures:
            future.cancel()
        raise


def RunInExecutor(chunks: list[list], executor, deliver) -> None:
    """Runs `chunks` on a caller's executor (not shut down here); `deliver` as
    RunInPool's. The tasks blamed for killing workers run again one at a time,
    after the others, so that only one that kills its worker alone is failed.
    Futures left when this ends by an exception are cancelled."""
    suspects, submissions = [], itertools.count()  # each submission a new call
    _RunOnExecutor(chunks, executor, deliver, suspects, submissions)
    for item in suspects:
        _RunOnExecutor([[item]], executor, deliver, None, submissions)


@contextlib.contextmanager
def StopOnSignals():
    """While the block runs, SIGTERM and SIGHUP raise StoppedBySignal in this
    (the main) thread; a second one ends the process at once. A handler set by
    someone else is left alone; elsewhere than in the main thread, nothing is
    changed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def Stop(signum, frame):
        signal.signal(signum, signal.SIG_DFL)
        raise StoppedBySignal(signum)

    previous = {}
    for number in _STOPPING_SIGNALS:
        if signal.getsignal(number) == signal.SIG_DFL:
            previous[number] = signal.signal(number, Stop)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
