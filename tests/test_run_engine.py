"""The run engine (studies.engine.run_engine): determinism across workers and chunk
sizes, failures and dead workers recorded, store and resume, validation."""

import concurrent.futures
import dataclasses
import json
import math
import os
import time

import numpy as np
import pytest

from studies.engine import run_engine, run_store
from studies.engine.progress import TaskProgress
from studies.engine.run_engine import RunTasks, Task


def Strip(records):
    return {
        key: {k: v for k, v in record.items() if k not in ("wall_seconds", "reused")}
        for key, record in records.items()
    }


def Calls(folder, name):
    return len(list(folder.glob(f"{name}.*")))


def MixedTasks():
    tasks = [Task(f"square_{i}", "engine_tasks:Square", {"x": i}) for i in range(7)]
    tasks.insert(3, Task("fail", "engine_tasks:Fail", {"message": "no good"}))
    tasks.append(Task("list", "engine_tasks:NotADict", {"x": 1}))
    return tasks


def test_same_records_for_any_workers_and_chunking():
    tasks = MixedTasks()
    serial = RunTasks(tasks, workers=1, progress=False)
    assert list(serial) == [task.key for task in tasks]
    for i in range(7):
        assert serial[f"square_{i}"]["status"] == "ok"
        # Tuples come back as the JSON lists a stored record holds.
        assert serial[f"square_{i}"]["result"] == {
            "x": i,
            "square": i * i,
            "pair": [i, -i],
        }
    for workers, chunk_size in ((2, 1), (2, 3)):
        parallel = RunTasks(
            tasks, workers=workers, chunk_size=chunk_size, progress=False
        )
        assert list(parallel) == list(serial)
        assert Strip(parallel) == Strip(serial), (workers, chunk_size)
    with concurrent.futures.ThreadPoolExecutor(2) as executor:
        given = RunTasks(tasks, executor=executor, chunk_size=2, progress=False)
        # The engine leaves a caller's executor running.
        assert executor.submit(sum, [1, 2]).result() == 3
    assert Strip(given) == Strip(serial)


def test_failures_are_recorded_with_their_reason():
    records = RunTasks(MixedTasks(), workers=1, progress=False)
    failed = records["fail"]
    assert failed["status"] == "failed" and failed["result"] is None
    assert failed["error"].startswith("ValueError: no good")
    assert "engine_tasks.py" in failed["error"]
    assert "raise ValueError(message)" in failed["error"]
    assert records["list"]["status"] == "failed"
    assert records["list"]["error"].startswith("TypeError: engine_tasks:NotADict")
    assert sum(r["status"] == "ok" for r in records.values()) == 7


@pytest.mark.parametrize("chunk_size", [1, 2])
def test_a_dead_worker_fails_only_its_task(chunk_size):
    tasks = [Task(f"square_{i}", "engine_tasks:Square", {"x": i}) for i in range(5)]
    tasks.insert(2, Task("die", "engine_tasks:Die", {"code": 3}))
    records = RunTasks(tasks, workers=2, chunk_size=chunk_size, progress=False)
    assert list(records) == [task.key for task in tasks]
    assert records["die"]["status"] == "failed"
    assert "BrokenProcessPool" in records["die"]["error"]
    assert "worker process died" in records["die"]["error"]
    for i in range(5):
        assert records[f"square_{i}"]["status"] == "ok"
        assert records[f"square_{i}"]["result"]["square"] == i * i


def CountedTasks(folder, values):
    return [
        Task(
            name,
            "engine_tasks:Counted",
            {"folder": str(folder), "name": name, "value": value},
        )
        for name, value in values.items()
    ]


def test_store_reuses_and_reruns_what_changed(tmp_path, capsys, monkeypatch):
    calls, store = tmp_path / "calls", tmp_path / "store"
    calls.mkdir()
    values = {"a": 1, "b": 2, "c": 3}
    first = RunTasks(
        CountedTasks(calls, values), store=store, workers=1, progress=False
    )
    assert [Calls(calls, name) for name in values] == [1, 1, 1]
    assert sorted(path.name for path in store.iterdir()) == [
        "a.json",
        "b.json",
        "c.json",
    ]
    assert not any(record["reused"] for record in first.values())

    again = RunTasks(
        CountedTasks(calls, values), store=store, workers=2, progress=False
    )
    assert [Calls(calls, name) for name in values] == [1, 1, 1]
    assert all(record["reused"] for record in again.values())
    assert again == {key: {**record, "reused": True} for key, record in first.items()}

    # Other arguments for b, a truncated file for c: both run again, by name.
    capsys.readouterr()
    (store / "c.json").write_bytes((store / "c.json").read_bytes()[:20])
    changed = RunTasks(
        CountedTasks(calls, {**values, "b": 20}), store=store, workers=1, progress=False
    )
    assert [Calls(calls, name) for name in values] == [1, 2, 2]
    assert changed["b"]["result"] == {"value": 20} and not changed["b"]["reused"]
    assert changed["a"]["reused"] and not changed["c"]["reused"]
    err = capsys.readouterr().err
    assert "b: stored record made from other inputs" in err
    assert "c: stored record unreadable" in err
    assert json.loads((store / "c.json").read_text())["record"]["result"] == {
        "value": 3
    }

    # Changed simulation code: everything runs again.
    monkeypatch.setattr(run_store, "_code_hash", "other code")
    RunTasks(
        CountedTasks(calls, {**values, "b": 20}), store=store, workers=1, progress=False
    )
    assert [Calls(calls, name) for name in values] == [2, 3, 3]


def test_failed_records_are_stored_and_reused_by_default(tmp_path):
    calls, store = tmp_path / "calls", tmp_path / "store"
    calls.mkdir()
    tasks = CountedTasks(calls, {"ok": 1, "bad": None})
    first = RunTasks(tasks, store=store, workers=1, progress=False)
    assert first["bad"]["status"] == "failed"
    assert json.loads((store / "bad.json").read_text())["record"]["status"] == (
        "failed"
    )
    # A failure of the inputs is what they give: reused.
    kept = RunTasks(tasks, store=store, workers=1, progress=False)
    assert (Calls(calls, "ok"), Calls(calls, "bad")) == (1, 1)
    assert kept["bad"]["reused"] and kept["bad"]["status"] == "failed"
    RunTasks(tasks, store=store, workers=1, progress=False, rerun_failed=True)
    assert (Calls(calls, "ok"), Calls(calls, "bad")) == (1, 2)


def test_an_interrupted_study_resumes_where_it_stopped(tmp_path):
    calls, store = tmp_path / "calls", tmp_path / "store"
    calls.mkdir()
    tasks = CountedTasks(calls, {"a": 1, "b": 2})
    tasks.append(Task("stop", "engine_tasks:InterruptOnce", {"folder": str(calls)}))
    tasks += CountedTasks(calls, {"d": 4})
    with pytest.raises(KeyboardInterrupt):
        RunTasks(tasks, store=store, workers=1, progress=False)
    assert sorted(path.name for path in store.glob("*.json")) == ["a.json", "b.json"]
    records = RunTasks(tasks, store=store, workers=1, progress=False)
    assert [records[k]["reused"] for k in ("a", "b", "stop", "d")] == [
        True,
        True,
        False,
        False,
    ]
    assert records["stop"]["result"] == {"interrupted": True}
    assert [Calls(calls, name) for name in ("a", "b", "d")] == [1, 1, 1]


def test_progress_line(capsys):
    RunTasks(MixedTasks(), workers=1, progress=True, label="sweep")
    lines = capsys.readouterr().err.splitlines()
    assert lines[-1].startswith("sweep: 9/9 done, 2 failed, 0 reused, ")
    assert lines[-1].endswith("about 0 s left")
    # Not a terminal: at most a line per tenth of the runs and the last one.
    assert len(lines) <= 10


def test_the_costliest_tasks_run_first(tmp_path):
    costs = {"a": 1.0, "b": 5.0, "c": 3.0, "d": 5.0, "e": 0.5}
    tasks = [
        Task(name, "engine_tasks:Stamp", {"folder": str(tmp_path), "name": name},
             cost=cost)
        for name, cost in costs.items()
    ]  # fmt: skip
    records = RunTasks(tasks, workers=1, progress=False)
    # Returned in the order given, run costliest first (equal costs in order).
    assert list(records) == list(costs)
    order = (tmp_path / "order").read_text().split()
    assert order == ["b", "d", "c", "a", "e"]
    # The cost is no part of the identity: a stored record is reused whatever
    # cost its task now carries.
    store = tmp_path / "store"
    RunTasks(tasks, store=store, workers=1, progress=False)
    cheap = [dataclasses.replace(task, cost=1.0) for task in tasks]
    again = RunTasks(cheap, store=store, workers=1, progress=False)
    assert all(record["reused"] for record in again.values())


def Record(key, wall, *, reused=False, status="ok"):
    return {"key": key, "status": status, "result": None, "error": None,
            "wall_seconds": wall, "reused": reused}  # fmt: skip


def test_time_left_is_the_cost_weighted_rate_counted_down():
    costs = {"old": 10.0, "a": 1.0, "b": 3.0, "c": 6.0, "d": 6.0}
    bar = TaskProgress("x", costs, parallel=2, enabled=False)
    assert bar.Remaining() == math.inf
    # A reused record tells nothing of the rate.
    bar.Add(Record("old", 1000.0, reused=True))
    assert bar.Remaining() == math.inf
    bar.Add(Record("a", 2.0))  # 2 s per unit of cost
    at = bar._estimated_at
    assert bar.Remaining(at) == pytest.approx(2.0 * (3 + 6 + 6) / 2)
    # Counted down while no run ends, never below zero.
    assert bar.Remaining(at + 5.0) == pytest.approx(15.0 - 5.0)
    assert bar.Remaining(at + 100.0) == 0.0
    bar.Add(Record("b", 10.0, status="failed"))  # (2 + 10) / (1 + 3) s per cost
    assert bar.Remaining(bar._estimated_at) == pytest.approx(3.0 * 12 / 2)
    bar.Add(Record("c", 18.0))  # one run left: one worker on it
    assert bar.Remaining(bar._estimated_at) == pytest.approx(3.0 * 6 / 1)
    assert (bar.done, bar.failed, bar.reused) == (4, 1, 1)
    bar.Add(Record("d", 18.0))
    assert bar.Remaining() == 0.0
    assert bar.Line().startswith("x: 5/5 done, 1 failed, 1 reused, ")


def test_the_progress_line_is_printed_while_no_run_ends(capsys):
    bar = TaskProgress("x", {"a": 1.0}, parallel=1, enabled=True, heartbeat=0.1)
    bar.Start()
    time.sleep(0.45)
    bar.Close()
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) >= 3, lines
    assert lines[0].startswith("x: 0/1 done, 0 failed, 0 reused, ")
    assert lines[0].endswith("about ? s left")


def test_a_drake_diagram_built_in_the_workers():
    tasks = [
        Task(
            f"integrate_{i}",
            "engine_tasks:IntegrateConstant",
            {"rate": 0.5 * i, "duration": 2.0},
        )
        for i in range(4)
    ]
    records = RunTasks(tasks, workers=2, progress=False)
    for i in range(4):
        record = records[f"integrate_{i}"]
        assert record["status"] == "ok", record["error"]
        assert math.isclose(record["result"]["x"], i * 1.0, rel_tol=1e-9, abs_tol=1e-12)
        assert record["result"]["pid"] != os.getpid()


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Task("a b", "m:f", {}), "'a b'"),
        (lambda: Task("../x", "m:f", {}), "'../x'"),
        (lambda: Task("", "m:f", {}), "''"),
        (lambda: Task("a", "module.f", {}), "'module.f'"),
        (lambda: Task("a", "m:f", {"x": np.int64(1)}), r"arguments\['x'\] = "),
        (lambda: Task("a", "m:f", {"x": [1, {2}]}), r"arguments\['x'\]\[1\]"),
        (lambda: Task("a", "m:f", {"x": math.nan}), "not finite"),
        (lambda: Task("a", "m:f", [1]), r"\[1\]"),
        (lambda: Task("a", "m:f", {}, cost=0.0), "cost=0.0"),
        (lambda: Task("a", "m:f", {}, cost=math.inf), "cost=inf"),
        (lambda: Task("a", "m:f", {}, cost=True), "cost=True"),
    ],
)
def test_bad_tasks_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_calls_are_refused(tmp_path):
    task = Task("a", "engine_tasks:Square", {"x": 1})
    with pytest.raises(ValueError, match="'a' is given twice"):
        RunTasks([task, task], workers=1, progress=False)
    for workers in (0, 1.5, True, "2"):
        with pytest.raises(ValueError, match=f"workers={workers!r}"):
            RunTasks([task], workers=workers, progress=False)
    with pytest.raises(ValueError, match="chunk_size=0"):
        RunTasks([task], workers=1, chunk_size=0, progress=False)
    missing = Task("a", "no_such_module:f", {})
    record = RunTasks([missing], workers=1, progress=False)["a"]
    assert record["status"] == "failed"
    assert record["error"].startswith("ModuleNotFoundError")
    # With a store, the identity needs the module's source: refused at the call.
    with pytest.raises(ValueError, match="no_such_module"):
        RunTasks([missing], store=tmp_path, workers=1, progress=False)


def test_a_task_identity_covers_the_modules_its_module_imports(tmp_path, monkeypatch):
    """A study split into modules: editing a module the task function's module
    imports (here inside a function) is a new identity; editing one it does not
    import is not."""
    package = tmp_path / "split_study"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "task.py").write_text(
        "def Run(*, x):\n"
        "    from split_study.law import Law\n\n"
        "    return {'y': Law(x)}\n"
    )
    (package / "law.py").write_text("def Law(x):\n    return 2 * x\n")
    (package / "unused.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    task = Task("t", "split_study.task:Run", {"x": 1})
    before = run_engine._ModuleHash(task.function)
    (package / "law.py").write_text("def Law(x):\n    return 3 * x\n")
    assert run_engine._ModuleHash(task.function) != before
    (package / "law.py").write_text("def Law(x):\n    return 2 * x\n")
    assert run_engine._ModuleHash(task.function) == before
    (package / "unused.py").write_text("X = 2\n")
    assert run_engine._ModuleHash(task.function) == before
