"""The run engine under injected faults (studies.engine.run_engine): what its
environment breaks is never stored, what its inputs break is stored and reused,
a bad run never ends a study, records of other code are refused, a signal ends
every worker, and absurd worker or run counts are capped or refused."""

import concurrent.futures
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from studies.engine import code_identity, run_engine, run_store
from studies.engine.run_engine import (
    NOT_RUN,
    CheckTaskCount,
    DescribeUnfinished,
    RunTasks,
    SplitRecords,
    Task,
)

ROOT = Path(__file__).resolve().parent.parent


def Calls(folder, name):
    return len(list(folder.glob(f"{name}.*")))


def FlakyTasks(folder, error):
    return [
        Task(name, "engine_tasks:Flaky",
             {"folder": str(folder), "name": name, "error": error})
        for name in ("a", "b")
    ] + [Task("bad", "engine_tasks:Fail", {"message": "no good"})]  # fmt: skip


@pytest.mark.parametrize("error", ["PermissionError", "ENOSPC", "MemoryError",
                                   "CouldNotRunError", "RunStoppedError"])  # fmt: skip
def test_an_environment_failure_is_never_stored_and_runs_again(tmp_path, capsys, error):
    calls, store = tmp_path / "calls", tmp_path / "store"
    calls.mkdir()
    (calls / "broken").touch()
    first = RunTasks(FlakyTasks(calls, error), store=store, workers=1, label="mc")
    assert first["a"]["status"] == first["b"]["status"] == NOT_RUN
    assert first["a"]["error"].split(":")[0] in (error, "OSError")
    assert first["bad"]["status"] == "failed"
    # Only the input's failure is stored.
    assert sorted(path.name for path in store.glob("*.json")) == ["bad.json"]
    err = capsys.readouterr().err
    assert "mc: 3/3 done, 1 failed, 2 could not run, 0 reused" in err
    assert "a: could not run" in err and "not stored" in err
    ok, failed, not_run = SplitRecords(first)
    assert (len(ok), len(failed), len(not_run)) == (0, 1, 2)

    (calls / "broken").unlink()
    again = RunTasks(FlakyTasks(calls, error), store=store, workers=1, label="mc")
    assert [Calls(calls, name) for name in ("a", "b")] == [2, 2]
    assert again["a"]["status"] == "ok" and not again["a"]["reused"]
    # A failure of the inputs is reused as it is.
    assert again["bad"]["reused"] and again["bad"]["status"] == "failed"
    assert "mc: 3/3 done, 1 failed, 1 reused" in capsys.readouterr().err


def test_an_environment_failure_stored_by_an_older_engine_runs_again(tmp_path):
    calls, store = tmp_path / "calls", tmp_path / "store"
    calls.mkdir()
    tasks = FlakyTasks(calls, "PermissionError")
    RunTasks(tasks, store=store, workers=1, progress=False)
    # What the engine used to store for a run in an unwritable folder.
    path = store / "a.json"
    document = json.loads(path.read_text())
    document["record"] |= {
        "status": "failed",
        "result": None,
        "error": "PermissionError: [Errno 13] Permission denied",
    }
    path.write_text(json.dumps(document))  # fmt: skip
    again = RunTasks(tasks, store=store, workers=1, progress=False)
    assert again["a"]["status"] == "ok" and not again["a"]["reused"]
    assert again["b"]["reused"] and again["bad"]["reused"]


def test_split_records_refuses_an_unknown_status():
    with pytest.raises(ValueError, match="'maybe'"):
        SplitRecords([{"key": "a", "status": "maybe"}])


MALFORMED = {
    "result not a dict": {"result": [1]},
    "no status": {"status": None},
    "failed with a result": {"status": "failed", "error": "ValueError: x"},
    "wall time not a number": {"wall_seconds": "1 s"},
    "result the study refuses": {"result": {"value": "a"}},
}


@pytest.mark.parametrize("change", MALFORMED.values(), ids=MALFORMED)
def test_a_malformed_stored_record_is_run_again_and_named_once(
    tmp_path, capsys, change
):
    calls, store = tmp_path / "calls", tmp_path / "store"
    calls.mkdir()
    tasks = FlakyTasks(calls, "PermissionError")[:1]

    def CheckResult(result):
        if "value" not in result or result.get("check") == "refused":
            raise ValueError("not a result of this study")

    RunTasks(tasks, store=store, workers=1, progress=False, check_result=CheckResult)
    path = store / "a.json"
    document = json.loads(path.read_text())
    document["record"] |= change
    if change == {"result": {"value": "a"}}:
        document["record"]["result"]["check"] = "refused"
    if change.get("status") is None and "status" in change:
        del document["record"]["status"]
    path.write_text(json.dumps(document))
    capsys.readouterr()
    again = RunTasks(
        tasks, store=store, workers=1, progress=False, check_result=CheckResult
    )
    assert again["a"]["status"] == "ok" and not again["a"]["reused"]
    assert again["a"]["result"] == {"value": "a"}
    assert Calls(calls, "a") == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if "a.json" in line]
    assert len(lines) == 1 and "running it again" in lines[0], lines
    assert str(path) in lines[0]


@pytest.mark.parametrize("workers", [1, 2])
def test_a_task_that_exits_or_crashes_is_its_own_failed_record(workers):
    tasks = [Task(f"square_{i}", "engine_tasks:Square", {"x": i}) for i in range(3)]
    tasks.insert(1, Task("exit", "engine_tasks:Exit", {"code": 4}))
    if workers > 1:
        tasks.insert(2, Task("segv", "engine_tasks:Signal", {"name": "SIGSEGV"}))
    records = RunTasks(tasks, workers=workers, chunk_size=2, progress=False)
    assert records["exit"]["status"] == "failed"
    assert records["exit"]["error"].startswith("SystemExit: 4")
    if workers > 1:
        assert records["segv"]["status"] == "failed"
        assert "SIGSEGV" in records["segv"]["error"]
    for i in range(3):
        assert records[f"square_{i}"]["status"] == "ok"
        assert records[f"square_{i}"]["result"]["square"] == i * i


def test_a_worker_killed_from_outside_is_not_stored(tmp_path):
    tasks = [Task(f"square_{i}", "engine_tasks:Square", {"x": i}) for i in range(3)]
    tasks.insert(1, Task("killed", "engine_tasks:Signal", {"name": "SIGKILL"}))
    store = tmp_path / "store"
    records = RunTasks(tasks, store=store, workers=2, chunk_size=2, progress=False)
    assert records["killed"]["status"] == NOT_RUN
    assert "SIGKILL" in records["killed"]["error"]
    assert [records[f"square_{i}"]["status"] for i in range(3)] == ["ok"] * 3
    assert not (store / "killed.json").exists()


def test_an_interrupt_inside_a_worker_is_not_stored(tmp_path):
    calls, store = tmp_path / "calls", tmp_path / "store"
    calls.mkdir()
    tasks = [Task("stop", "engine_tasks:InterruptOnce", {"folder": str(calls)}),
             Task("square", "engine_tasks:Square", {"x": 2})]  # fmt: skip
    first = RunTasks(tasks, store=store, workers=2, progress=False)
    assert first["stop"]["status"] == NOT_RUN
    assert first["stop"]["error"].startswith("KeyboardInterrupt")
    assert first["square"]["status"] == "ok"
    assert sorted(path.name for path in store.glob("*.json")) == ["square.json"]
    again = RunTasks(tasks, store=store, workers=1, progress=False)
    assert again["stop"]["result"] == {"interrupted": True}


class KilledWorker(Exception):  # noqa: N818 (named as Dask's)
    """Named as Dask's: the task killed every worker it ran on."""


class FaultyExecutor(concurrent.futures.ThreadPoolExecutor):
    """Cancels the first submission holding `cancelled` (as Dask does to healthy
    futures after a worker death) and fails every one holding `killer`."""

    def __init__(self, *, cancelled=(), killer=None):
        super().__init__(2)
        self.cancelled, self.killer, self.submitted = set(cancelled), killer, []

    def submit(self, function, chunk, *arguments):
        keys = [item[0] for item in chunk]
        self.submitted.append(keys)
        if self.killer in keys:
            future = concurrent.futures.Future()
            future.set_exception(KilledWorker(f"{self.killer} killed 3 workers"))
            return future
        if self.cancelled & set(keys):
            self.cancelled -= set(keys)
            future = concurrent.futures.Future()
            future.cancel()
            future.set_running_or_notify_cancel()  # as Dask's executor does
            return future
        return super().submit(function, chunk, *arguments)


def test_a_cancelled_future_is_retried_and_a_killer_fails_alone():
    tasks = [Task(f"square_{i}", "engine_tasks:Square", {"x": i}) for i in range(4)]
    tasks.insert(1, Task("killer", "engine_tasks:Square", {"x": 9}))
    with FaultyExecutor(cancelled={"square_2"}, killer="killer") as executor:
        records = RunTasks(tasks, executor=executor, chunk_size=2, progress=False)
    assert records["killer"]["status"] == "failed"
    assert records["killer"]["error"].startswith("KilledWorker")
    for i in range(4):
        assert records[f"square_{i}"]["status"] == "ok", records[f"square_{i}"]
    # The killer's chunk was run again one task at a time.
    assert ["square_0"] in executor.submitted and ["square_2"] in executor.submitted


def test_a_future_cancelled_twice_could_not_run():
    tasks = [Task(f"square_{i}", "engine_tasks:Square", {"x": i}) for i in range(2)]

    class AlwaysCancelled(FaultyExecutor):
        def submit(self, function, chunk, *arguments):
            self.cancelled = {"square_1"}
            return super().submit(function, chunk, *arguments)

    with AlwaysCancelled() as executor:
        records = RunTasks(tasks, executor=executor, progress=False)
    assert records["square_0"]["status"] == "ok"
    assert records["square_1"]["status"] == NOT_RUN
    assert records["square_1"]["error"].startswith("CancelledError")


@pytest.mark.parametrize("mismatch", ["code", "drake"])
def test_records_of_other_code_are_refused(tmp_path, monkeypatch, mismatch):
    if mismatch == "code":
        monkeypatch.setattr(run_store, "_code_hash", "other code")
    else:
        monkeypatch.setattr(code_identity, "DrakeVersion", lambda: "0.0.1")
    tasks = [Task(f"square_{i}", "engine_tasks:Square", {"x": i}) for i in range(2)]
    store = tmp_path / "store"
    records = RunTasks(tasks, store=store, workers=2, progress=False)
    for record in records.values():
        assert record["status"] == NOT_RUN and record["result"] is None
        assert record["error"].startswith("DifferentCode: its worker")
        assert ("Drake" in record["error"]) == (mismatch == "drake")
    assert list(store.glob("*.json")) == []


def test_a_task_identity_covers_the_study_modules_it_imports_indirectly():
    from studies.beyond.settling.closed_loop import TASK_FUNCTION

    files = code_identity.ModuleFiles(TASK_FUNCTION)
    # The closed loop's runs import studies.engine.common through
    # studies.beyond.spatial.
    assert ROOT / "studies/engine/common.py" in files.values()
    assert ROOT / "studies/beyond/settling/closed_loop.py" in files.values()


def test_more_workers_than_cores_are_reduced_with_a_warning(monkeypatch, capsys):
    monkeypatch.setattr(run_engine, "Cores", lambda: 1)
    tasks = [Task(f"integrate_{i}", "engine_tasks:IntegrateConstant",
                  {"rate": 1.0, "duration": 0.1}) for i in range(3)]  # fmt: skip
    records = RunTasks(tasks, workers=1000, progress=False)
    warnings = [
        line for line in capsys.readouterr().err.splitlines() if "warning" in line
    ]
    assert len(warnings) == 1 and "workers=1000" in warnings[0], warnings
    # One core: the runs are made in this process.
    assert {record["result"]["pid"] for record in records.values()} == {os.getpid()}


def test_an_absurd_run_count_is_refused_before_building_the_tasks(monkeypatch):
    with pytest.raises(ValueError, match=r"1,000,000,000 runs .* about 32 years"):
        CheckTaskCount(10**9, seconds_per_run=2.0, workers=2)
    CheckTaskCount(100, seconds_per_run=2.0, workers=2)
    built = []

    def Tasks():
        for i in range(100):
            built.append(i)
            yield Task(f"square_{i}", "engine_tasks:Square", {"x": i})

    monkeypatch.setattr(run_engine, "MAX_TASKS", 5)
    with pytest.raises(ValueError, match="more than the 5"):
        RunTasks(Tasks(), workers=1, progress=False)
    assert len(built) <= 6


STUDY = """
import sys
from studies.engine.run_engine import RunTasks, Task
folder = sys.argv[1]
RunTasks([Task(f"block_{i}", "engine_tasks:Block", {"folder": folder,
          "name": f"block_{i}"}) for i in range(2)], workers=2, label="blocked")
"""


def _Children(pid: int) -> set[int]:
    """The processes descended from `pid` (from /proc)."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier}
        found |= frontier
    return found


def _Alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _WaitFor(condition, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@pytest.mark.parametrize("stop", ["SIGTERM", "SIGHUP", "SIGKILL"])
def test_a_signal_to_a_study_ends_its_workers(tmp_path, stop):
    environment = dict(os.environ, PYTHONPATH=f"{ROOT / 'tests'}:{ROOT}")
    # The signals at their default: a study leaves a handler set by someone
    # else alone, and under nohup (the suite's launcher may be one) SIGHUP is
    # ignored, as it should be.
    study = subprocess.Popen(
        [sys.executable, "-c", STUDY, str(tmp_path)],
        cwd=ROOT, env=environment, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_DFL),
    )  # fmt: skip
    try:
        assert _WaitFor(lambda: len(list(tmp_path.glob("*.pid"))) == 2, 60)
        workers = {int(path.read_text()) for path in tmp_path.glob("*.pid")}
        children = _Children(study.pid)
        assert workers <= children
        study.send_signal(getattr(signal, stop))
        status = study.wait(timeout=30)
        err = study.stderr.read()
        if stop != "SIGKILL":
            assert status == 128 + getattr(signal, stop)
            assert "Traceback" not in err
            last = err.strip().splitlines()[-1]
            assert last.startswith(f"blocked: stopped by {stop}"), err
        assert _WaitFor(lambda: not any(_Alive(pid) for pid in children), 15), [
            pid for pid in children if _Alive(pid)
        ]
    finally:
        if study.poll() is None:
            study.kill()
        for pid in _Children(study.pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.slow
def test_a_worker_death_on_dask_fails_only_its_task():
    distributed = pytest.importorskip(
        "distributed", reason="the montecarlo extra (dask[distributed]) is missing"
    )
    import dask

    tasks = [Task(f"square_{i}", "engine_tasks:Square", {"x": i}) for i in range(4)]
    tasks.insert(1, Task("die", "engine_tasks:Die", {"code": 3}))
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 0}),
        distributed.LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        records = RunTasks(
            tasks, executor=client.get_executor(), chunk_size=2, progress=False
        )
    assert records["die"]["status"] == "failed"
    assert records["die"]["error"].startswith("KilledWorker")
    for i in range(4):
        assert records[f"square_{i}"]["status"] == "ok", records[f"square_{i}"]
        assert records[f"square_{i}"]["result"]["square"] == i * i


def test_the_records_without_a_result_are_described_by_their_kind():
    records = {
        "a": {"key": "a", "status": "ok", "error": None},
        "b": {"key": "b", "status": "failed", "error": "ValueError: q0 is not finite"},
        "c": {"key": "c", "status": NOT_RUN, "error": "MemoryError: \nmore"},
    }
    text = DescribeUnfinished(records, what="simulations", store="runs/")
    assert text == (
        "1 simulations failed (their inputs, stored in runs/) and 1 could not run "
        "(their environment; a rerun runs them again): b: ValueError: q0 is not "
        "finite; c: MemoryError: "
    )
    with pytest.raises(ValueError, match="status 'lost'"):
        DescribeUnfinished([{"key": "d", "status": "lost", "error": ""}])
