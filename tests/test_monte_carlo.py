"""The Monte Carlo study (studies.beyond.monte_carlo): sampling, determinism over
worker counts and a Dask cluster, failed runs kept, the failure-rate interval."""

import copy
import importlib
import json
import math
import sys

import numpy as np
import pytest

from studies.beyond.monte_carlo import main, run
from studies.beyond.monte_carlo.configuration import (
    FAULT_KINDS,
    LAYOUT,
    LoadConfig,
    ParseConfig,
)
from studies.beyond.monte_carlo.distributions import (
    ConfigError,
    NormalQuantile,
    ParseDistribution,
)
from studies.beyond.monte_carlo.metrics import MovingAverage, ObserverConvergenceTime
from studies.beyond.monte_carlo.rows import TIMING_COLUMNS
from studies.beyond.monte_carlo.run_one import (
    RUN_FUNCTION,
    RunEnvironmentError,
    RunOne,
    RunTask,
)
from studies.beyond.monte_carlo.sampling import FlatInputs, SampleInputs
from studies.beyond.monte_carlo.study import MakeExecutor
from studies.beyond.monte_carlo.summary import Summarize, WilsonInterval

SEED = 7
RUNS = 3
DURATION = 0.5


def _Inputs(rows):
    """The rows without the machine-dependent columns."""
    drop = (*TIMING_COLUMNS, "reused")
    return [{k: v for k, v in row.items() if k not in drop} for row in rows]


@pytest.fixture(scope="module")
def config():
    return LoadConfig()


@pytest.fixture(scope="module")
def serial(config, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return out, run(runs=RUNS, seed=SEED, out=out, config=config,
                    duration=DURATION, workers=1, progress=False,
                    worst=1)  # fmt: skip


def test_sampled_inputs_follow_the_distributions(config):
    draws = [SampleInputs(config, seed=SEED, index=k) for k in range(300)]
    bounds = {name: config.sections["plant"][name].Bounds() for name in
              LAYOUT["plant"]}  # fmt: skip
    for draw in draws:
        for name, (low, high) in bounds.items():
            assert low <= draw["plant"][name] <= high, name
        assert all(-0.4 <= q <= 0.4 for q in draw["initial"]["q0"])
        assert all(-0.05 <= v <= 0.05 for v in draw["initial"]["v0"])
        assert all(0.4 <= f <= 2.4 for f in draw["disturbance"]["frequency"])
        assert 0.0 <= draw["disturbance"]["amplitude"][0] <= 0.8
        assert 0.0 <= draw["disturbance"]["amplitude"][2] <= 0.2
        assert draw["sensor"]["delay_samples"] in (0, 1, 2)
        assert draw["sensor"]["q_quantization"][0] in (0.0, 6.0e-6, 9.6e-5)
        assert draw["fault"]["kind"] in FAULT_KINDS
        assert 15.0 <= draw["actuator"]["torque_limit"][2] <= 60.0
    # The probabilities: 0.5, 0.3 and 0.2, within 4 standard deviations.
    n = len(draws)
    for section, flag, p in (("actuator", "saturated", 0.5),
                             ("actuator", "rate_limited", 0.3),
                             ("fault", "faulted", 0.2)):  # fmt: skip
        share = sum(d[section][flag] for d in draws) / n
        assert abs(share - p) < 4 * math.sqrt(p * (1 - p) / n), flag
    # The coordinates of a per-coordinate input are drawn independently.
    assert len({draws[0]["initial"]["q0"][i] for i in range(3)}) == 3
    # Reproducible from (seed, index) alone; another index or seed differs.
    again = SampleInputs(LoadConfig(), seed=SEED, index=5)
    assert json.dumps(again) == json.dumps(draws[5])
    assert draws[6]["plant"] != draws[5]["plant"]
    assert SampleInputs(config, seed=SEED + 1, index=5)["plant"] != draws[5]["plant"]


def test_distribution_kinds():
    rng = np.random.default_rng(0)
    normal = ParseDistribution("x", {"normal": [2.0, 0.5]})
    values = np.array([normal.Sample(rng) for _ in range(4000)])
    assert abs(values.mean() - 2.0) < 4 * 0.5 / math.sqrt(4000)
    assert abs(values.std() - 0.5) < 0.03
    # The inverse CDF against Phi^-1(0.975) and Phi^-1(1e-4) (closed values).
    assert NormalQuantile(0.975) == pytest.approx(1.959963984540054, abs=1e-12)
    assert NormalQuantile(1e-4) == pytest.approx(-3.719016485455709, abs=1e-10)
    log = ParseDistribution("x", {"log_uniform": [1e-6, 1e-2]})
    exponents = np.log10([log.Sample(rng) for _ in range(4000)])
    assert exponents.min() >= -6 and exponents.max() <= -2
    assert abs(exponents.mean() + 4.0) < 4 * (4 / math.sqrt(12)) / math.sqrt(4000)
    choice = ParseDistribution("x", {"choice": ["a", "b"], "weights": [3, 1]})
    share = np.mean([choice.Sample(rng) == "a" for _ in range(4000)])
    assert abs(share - 0.75) < 4 * math.sqrt(0.75 * 0.25 / 4000)


@pytest.mark.parametrize(
    "section, key, value, message",
    [
        ("plant", "m0", {"uniform": [1.3, 0.8]}, "plant.m0: uniform"),
        ("plant", "m0", {"log_uniform": [0.0, 1.0]}, "needs 0 < low"),
        ("plant", "m0", {"gamma": [1, 2]}, "kind 'gamma'"),
        ("initial", "q0", [{"uniform": [0, 1]}] * 2, "initial.q0: 2 distributions"),
        ("fault", "kind", {"choice": ["melted"]}, "fault.kind: 'melted'"),
        ("actuator", "saturation_probability", 1.5, "must be a number in [0, 1]"),
        ("plant", "m9", 1.0, "unknown key(s) m9"),
    ],
)
def test_bad_distributions_are_refused(config, section, key, value, message):
    document = copy.deepcopy(config.document)
    document[section][key] = value
    with pytest.raises(ConfigError) as caught:
        ParseConfig(document, source="bad.yaml")
    assert message in str(caught.value) and "bad.yaml" in str(caught.value)


def test_wilson_interval_against_a_hand_computation():
    # 3 failures (not settled, diverged, failed) in 20 runs.
    rows = [{"status": "ok", "settled": True, "settling_time_1e-3": 5.0,
             "settling_time_1e-4": 6.0, "max_abs_tau": 90.0, "plant_mt": 1.0}
            for _ in range(17)]  # fmt: skip
    rows += [
        {"status": "ok", "settled": False, "plant_mt": 1.0},
        {"status": "diverged", "settled": False, "reason": "x", "plant_mt": 1.0},
        {"status": "failed", "settled": False, "reason": "y", "plant_mt": 1.0},
    ]
    summary = Summarize(rows)
    k, n, z = 3, 20, 1.959963984540054
    # (k + z^2/2 +- z sqrt(k (n - k) / n + z^2 / 4)) / (n + z^2)
    half = z * math.sqrt(k * (n - k) / n + z * z / 4)
    expected = ((k + z * z / 2 - half) / (n + z * z),
                (k + z * z / 2 + half) / (n + z * z))  # fmt: skip
    assert summary["failure"]["k"] == 3 and summary["failure"]["n"] == 20
    assert summary["failure"]["ci95"] == pytest.approx(expected, abs=1e-12)
    assert expected == pytest.approx((0.05236, 0.36040), abs=1e-4)
    assert summary["status"] == {"ok": 18, "diverged": 1, "failed": 1}
    assert summary["settling_time_1e-3"]["p50"] == 5.0
    assert WilsonInterval(0, 10)[0] == 0.0


@pytest.mark.slow
def test_rows_are_the_same_for_one_and_two_workers(serial, config, tmp_path):
    out, study = serial
    parallel = run(runs=RUNS, seed=SEED, out=tmp_path, config=config,
                   duration=DURATION, workers=2, progress=False,
                   figures=False)  # fmt: skip
    assert _Inputs(study["rows"]) == _Inputs(parallel["rows"])
    rows = study["rows"]
    assert [row["run_index"] for row in rows] == list(range(RUNS))
    assert all(row["seed"] == SEED and row["status"] == "ok" for row in rows)
    assert all(row["simulated_seconds"] == pytest.approx(DURATION) for row in rows)
    # The sampled torque limits reach the plant: applied |tau_i| <= limit_i.
    saturated = [row for row in rows if row["saturated"]]
    assert saturated
    for row in saturated:
        for i in range(3):
            limit = row[f"torque_limit_{i}"]
            assert row[f"max_abs_tau_applied_{i}"] <= limit * (1 + 1e-12)
    # Each run's actual plant is its own SDF, the nominal model stays the paper's.
    assert len({row["plant_model"] for row in rows}) == RUNS
    folder = study["folder"]
    assert folder.parent == out / "monte_carlo"
    names = ("runs.csv", "summary.json", "summary.md",
             "figures/settling_time_ecdf.png", "figures/worst_runs.png")  # fmt: skip
    for name in names:
        assert (folder / name).is_file(), name
    assert len((folder / "runs.csv").read_text().splitlines()) == RUNS + 1
    # A row is reproduced alone from (seed, index).
    row = main(["--runs", "1", "--seed", str(SEED), "--only-run", "1",
                "--duration", str(DURATION), "--out", str(tmp_path)])  # fmt: skip
    assert _Inputs([row]) == _Inputs([rows[1]])
    # A second call reuses the stored records.
    again = run(runs=RUNS, seed=SEED, out=out, config=config, duration=DURATION,
                workers=1, progress=False, figures=False)  # fmt: skip
    assert all(row["reused"] for row in again["rows"])
    assert _Inputs(again["rows"]) == _Inputs(rows)


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_rows(serial, tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="the montecarlo extra (dask[distributed]) is missing"
    )
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        remote = main(["--runs", str(RUNS), "--seed", str(SEED),
                       "--duration", str(DURATION), "--out", str(tmp_path),
                       "--scheduler", cluster.scheduler_address,
                       "--quiet"])  # fmt: skip
    assert _Inputs(remote["rows"]) == _Inputs(serial[1]["rows"])


def test_the_scheduler_needs_distributed(monkeypatch):
    # None in sys.modules makes `import distributed` raise ImportError.
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(RuntimeError, match=r"montecarlo\]"):
        MakeExecutor("tcp://127.0.0.1:1")


def test_failing_runs_are_recorded_and_the_others_kept(config, tmp_path):
    document = copy.deepcopy(config.document)
    # A negative base mass, which the model refuses, in some of the runs.
    document["plant"]["m0"] = {"choice": [1.0, -1.0]}
    bad = ParseConfig(document)
    runs = 4
    expected = [SampleInputs(bad, seed=2, index=k)["plant"]["m0"] < 0
                for k in range(runs)]  # fmt: skip
    assert any(expected) and not all(expected)  # the test is not vacuous
    study = run(runs=runs, seed=2, out=tmp_path, config=bad, duration=0.3,
                workers=1, progress=False, figures=False)  # fmt: skip
    rows = study["rows"]
    assert len(rows) == runs
    for row, fails in zip(rows, expected, strict=True):
        assert (row["status"] == "failed") == fails
        if fails:
            assert "m0=-60.0 must be > 0" in row["reason"]
            assert row["settled"] is False
    assert study["summary"]["failure"]["k"] >= sum(expected)
    # A wall limit of ~0 s stops the run: it could not run (no row), with the
    # reason.
    with pytest.raises(RunEnvironmentError, match="^wall limit"):
        RunOne(3, 0, config=config, duration=0.3, models=tmp_path / "models",
               max_wall=1e-9)  # fmt: skip


def test_a_diverging_run_is_stopped_at_the_bound_and_recorded(config, tmp_path):
    # With a bound below the run's initial error growth the first step past it
    # ends the run: diverged, with where; not fatal, not run to its horizon.
    document = copy.deepcopy(config.document)
    bound = 0.05
    document["metrics"]["divergence_bound"] = bound
    document["initial"]["q0"] = [0.04, 0.0, 0.0]
    document["initial"]["v0"] = [0.5, 0.0, 0.0]  # rad/s: past 0.05 in ~0.02 s
    tight = ParseConfig(document)
    duration = 2.0
    row = RunOne(4, 0, config=tight, duration=duration, models=tmp_path,
                 keep_arrays=True)  # fmt: skip
    assert row["status"] == "diverged" and row["settled"] is False
    assert "stopped there" in row["reason"] and f"> {bound:g}" in row["reason"]
    arrays = row["arrays"]
    q_e = np.max(np.abs(arrays["q"] - arrays["q_d"]), axis=1)
    # Stopped at the first logged sample past the bound, well before the end.
    assert q_e[-1] > bound and np.all(q_e[:-1] <= bound)
    assert row["simulated_seconds"] < 0.2 * duration
    assert row["final_error"] == pytest.approx(q_e[-1], rel=1e-12)
    # The same run with the default bound (3.14 rad) goes on to its horizon.
    row = RunOne(4, 0, config=ParseConfig(
        copy.deepcopy(document) | {"metrics": config.document["metrics"]}),
        duration=0.2, models=tmp_path)  # fmt: skip
    assert row["status"] == "ok" and row["simulated_seconds"] == pytest.approx(0.2)


def test_observer_convergence_time_against_closed_forms():
    t = np.linspace(0.0, 10.0, 10001)
    deltahat = np.column_stack([np.exp(-t), 0.5 * np.exp(-2 * t)])
    delta = np.zeros_like(deltahat)
    # max_i |error| = e^-t falls below 0.05 at t = ln 20 and stays there.
    found = ObserverConvergenceTime(t, delta, deltahat, 0.05)
    assert found == pytest.approx(math.log(20.0), abs=1e-3)
    # A chattering error of amplitude 0.2 around 0 averages out over 0.1 s
    # (20 periods of 5 ms): converged after the window has filled.
    chatter = 0.2 * np.sign(np.sin(2 * np.pi * t / 0.005 + 0.1))[:, None]
    assert ObserverConvergenceTime(t, 0 * chatter, chatter, 0.05) is None
    averaged = ObserverConvergenceTime(t, 0 * chatter, chatter, 0.05, window=0.1)
    assert averaged is not None and averaged <= 0.1 + 1e-3
    # The moving average of x = t over w is t - w/2 once t >= w (trapezoids
    # are exact on a line).
    mean = MovingAverage(t, t[:, None], 0.5)
    assert np.allclose(mean[t >= 0.5, 0], t[t >= 0.5] - 0.25, atol=1e-9)


def test_the_robust_controller_applies_no_actuator_sensor_or_fault(config):
    inputs = SampleInputs(config, seed=SEED, index=0)
    inputs["actuator"]["saturated"] = inputs["fault"]["faulted"] = True
    robust = FlatInputs(inputs, controller="robust")
    sampled = FlatInputs(inputs, controller="sampled_robust")
    assert not robust["saturated"] and robust["fault_kind"] == "none"
    assert robust["sensor_seed"] is None and robust["torque_limit_0"] is None
    assert sampled["saturated"] and sampled["fault_kind"] == inputs["fault"]["kind"]
    assert sampled["sensor_seed"] == inputs["sensor"]["seed"]
    # The plant, initial state and disturbance columns are the same for both.
    assert {k: v for k, v in robust.items() if k.startswith(("plant_", "q0_"))} == {
        k: v for k, v in sampled.items() if k.startswith(("plant_", "q0_"))
    }


def test_the_engine_finds_the_task_by_its_path():
    module, _, name = RUN_FUNCTION.partition(":")
    assert getattr(importlib.import_module(module), name) is RunTask
