"""The study scripts: smoke runs on a short horizon (files, shapes, metrics), a
study that fails part-way, and the paper's claims that hold in this reproduction,
checked on full-length runs."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from diagrams.scenario import PdLike, Scenario
from studies.beyond import convergence, spatial
from studies.engine import common, scenarios
from studies.engine.run_engine import RunTasks
from studies.engine.simulation import MetricsRecord, RunOptions
from studies.paper import comparison, fixed_time

QUIET = RunOptions(progress=False)

METRIC_KEYS = {
    "iae_q",
    "iae_v",
    "itae_q",
    "itae_v",
    "settling_time_1e-3",
    "settling_time_1e-4",
    "final_abs_q_error",
    "max_abs_tau",
    "integrator",
    "wall_seconds",
}


def _study(module, out, duration):
    return subprocess.run(
        [
            sys.executable,
            "-m",
            module,
            "--out",
            str(out),
            "--duration",
            str(duration),
            "--quiet",
        ],  # fmt: skip
        check=True,
        capture_output=True,
        text=True,
    )


def _check_run_file(out, record, duration):
    with np.load(out / record["run_file"]) as data:
        assert json.loads(str(data["meta"]))["key"] == record["run"]["key"]
        t = data["t"]
        assert t.ndim == 1 and t[0] == 0.0 and t[-1] == pytest.approx(duration)
        assert np.all(np.diff(t) > 0)
        for key in ("q", "v", "tau", "delta", "delta_hat"):
            assert data[key].shape == (len(t), 3), key
        return {key: data[key] for key in data.files if key != "meta"}


def _check_record(record):
    assert METRIC_KEYS <= set(record)
    for key in ("iae_q", "iae_v", "itae_q", "itae_v", "final_abs_q_error",
                "max_abs_tau"):  # fmt: skip
        assert len(record[key]) == 3 and all(x >= 0 for x in record[key]), key
    for key in ("scheme", "accuracy", "steps", "derivative_evaluations"):
        assert key in record["integrator"]
    assert record["wall_seconds"] > 0


@pytest.mark.slow
def test_comparison_smoke(tmp_path):
    duration = 0.3
    _study("studies.comparison", tmp_path, duration)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics) == {"case1_robust", "case1_pd_like", "case1_sliding_mode"}
    for name, record in metrics.items():
        _check_record(record)
        data = _check_run_file(tmp_path, record, duration)
        if name == "case1_robust":
            assert np.isfinite(data["delta_hat"]).all()
        else:
            assert np.isnan(data["delta_hat"]).all()
    for stem in ("fig4_position_tracking", "fig5_velocity_tracking",
                 "fig6_control_torques", "fig7_lumped_disturbance"):  # fmt: skip
        for suffix in (".png", ".pdf"):
            assert (tmp_path / "figures" / f"{stem}{suffix}").stat().st_size > 1000
    table = (tmp_path / "tables" / "table2_iae.md").read_text().splitlines()
    assert table[0].startswith("| controller | IAE q_e0")
    assert len(table) == 5
    iae = metrics["case1_robust"]["iae_q"]
    assert f"{iae[0]:.6g}" in table[2]
    assert (tmp_path / "tables" / "table3_itae.csv").exists()


@pytest.mark.slow
def test_fixed_time_smoke_and_reuse(tmp_path):
    duration = 0.3
    _study("studies.fixed_time", tmp_path, duration)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics) == {f"case{k}_robust" for k in range(1, 5)}
    starts = set()
    for record in metrics.values():
        _check_record(record)
        data = _check_run_file(tmp_path, record, duration)
        starts.add(tuple(data["q"][0]))
    assert len(starts) == 4  # four different initial states
    assert (tmp_path / "tables" / "settling_times.md").exists()
    for stem in ("fig8_position_tracking_cases", "fig9_velocity_tracking_cases",
                 "fig10_control_torques_cases"):  # fmt: skip
        assert (tmp_path / "figures" / f"{stem}.png").exists()
    # A second study with the same settings reuses case1_robust.
    run_file = tmp_path / metrics["case1_robust"]["run_file"]
    before = run_file.stat().st_mtime_ns
    result = _study("studies.comparison", tmp_path, duration)
    assert run_file.stat().st_mtime_ns == before
    assert result.returncode == 0
    assert len(json.loads((tmp_path / "metrics.json").read_text())) == 6


@pytest.mark.slow
def test_convergence_smoke(tmp_path):
    scenario = Scenario(duration=0.2)
    summary = convergence.run(
        scenario=scenario,
        out=tmp_path,
        schemes=("runge_kutta3", "bogacki_shampine3"),
        accuracies=(1e-3,),
        broad_accuracies=(1e-3,),
        spatial_accuracies=(1e-3,),
        reference=("runge_kutta3", 1e-5),
        spatial_reference=("runge_kutta3", 1e-4),
        options=QUIET,
    )
    rows = summary["sets"]["paper"]["rows"]
    assert {(r["scheme"], r["accuracy"]) for r in rows} == {
        ("runge_kutta3", 1e-5), ("runge_kutta3", 1e-3), ("bogacki_shampine3", 1e-3)
    }  # fmt: skip
    broad = summary["sets"]["broad"]["rows"]
    assert {(r["scheme"], r["accuracy"]) for r in broad} == {
        ("runge_kutta3", 1e-5), ("runge_kutta3", 1e-3)
    }  # fmt: skip
    assert set(broad[0]["deviation_by_run"]) == set(convergence.BROAD_RUNS)
    spatial_rows = summary["sets"]["spatial"]["rows"]
    assert {(r["scheme"], r["accuracy"]) for r in spatial_rows} == {
        ("runge_kutta3", 1e-4), ("runge_kutta3", 1e-3)
    }  # fmt: skip
    assert set(spatial_rows[0]["deviation_by_run"]) == set(spatial.RUNS)
    # Each set is judged at its study's setting: the spatial study tightens the
    # scenario's accuracy to SPATIAL_ACCURACY (not run in this grid).
    assert summary["sets"]["spatial"]["study_setting"]["accuracy"] == min(
        scenario.simulator_config.accuracy, spatial.SPATIAL_ACCURACY
    )
    assert summary["sets"]["spatial"]["study_setting_converged"] is None
    for reference in (r for r in rows + broad + spatial_rows if r["is_reference"]):
        assert reference["max_deviation"] == 0.0
    assert all(r["max_deviation"] >= 0 for r in rows + broad)
    # Only runge_kutta3 at 1e-3 ran on both sets; it is the only candidate.
    chosen = summary["cheapest_converged"]
    assert chosen is None or (chosen["scheme"], chosen["accuracy"]) == (
        "runge_kutta3", 1e-3)  # fmt: skip
    folder = tmp_path / "convergence"
    entries = json.loads((folder / "metrics.json").read_text())
    assert len(entries) == (
        3 * 6 + 2 * len(convergence.BROAD_RUNS) + 2 * len(spatial.RUNS)
    )
    for stem in ("convergence", "convergence_broad", "convergence_spatial"):
        assert (folder / "tables" / f"{stem}.md").exists()
    assert (folder / "figures" / "convergence.png").exists()


def test_convergence_records_do_not_depend_on_the_workers_and_resume(tmp_path):
    """One run at two accuracies, through the run engine serially and on two
    worker processes: the same records, those of the study's simulation in this
    process; a second call computes nothing."""
    simulations = [
        s
        for s in convergence.Simulations(
            Scenario(duration=0.1),
            schemes=("runge_kutta3",),
            accuracies=(1e-3,),
            reference=("runge_kutta3", 1e-5),
            sets=("paper",),
        )
        if s.name == "case1_robust"
    ]
    assert [s.setting for s in simulations] == [
        "runge_kutta3@1e-05", "runge_kutta3@0.001"]  # fmt: skip
    tasks = convergence.SimulationTasks(simulations)

    def Metrics(records):
        return {key: {k: v for k, v in r["result"].items() if k != "wall_seconds"}
                for key, r in records.items()}  # fmt: skip

    serial = RunTasks(tasks, store=tmp_path / "serial", workers=1, progress=False)
    parallel = RunTasks(tasks, store=tmp_path / "two", workers=2, progress=False)
    for records in (serial, parallel):
        assert all(r["status"] == "ok" and not r["reused"] for r in records.values())
    assert Metrics(parallel) == Metrics(serial)
    # The two accuracies give different runs (the comparison can fail).
    low, high = (serial[s.key]["result"] for s in simulations)
    assert low["integrator"]["steps"] > high["integrator"]["steps"]
    # What the study computed before the engine: the simulation in this process.
    simulation = simulations[1]
    result = common.Simulate(
        "x", simulation.scenario, options=RunOptions(progress=False, warn=False)
    )
    direct = json.loads(json.dumps(MetricsRecord(result, simulation.scenario)))
    direct.pop("wall_seconds")
    engine = dict(Metrics(parallel)[simulation.key])
    assert engine.pop("run")["name"] == simulation.run_name
    assert engine == direct
    # Resumed from the store: nothing computed, the same records.
    again = RunTasks(tasks, store=tmp_path / "two", workers=2, progress=False)
    assert all(r["reused"] for r in again.values())
    assert again == {k: {**r, "reused": True} for k, r in parallel.items()}


def test_the_broad_set_is_what_it_says():
    base = Scenario(duration=30.0)
    runs = convergence.SetScenarios(base, "broad")
    controllers = {name: s.controller.name for name, s in runs.items()}
    assert {"robust", "pd_like", "sliding_mode"} == set(controllers.values())
    moving = [s for s in runs.values() if not s.desired.is_constant()]
    assert {s.controller.name for s in moving} == {"robust", "pd_like", "sliding_mode"}
    q0 = {name: max(abs(x) for x in s.q0) for name, s in runs.items()}
    assert q0["tiny_initial_error_robust"] == pytest.approx(0.004)
    assert q0["large_initial_error_robust"] == pytest.approx(2.0)
    past = runs["past_observer_condition_robust"]
    assert past.disturbance.amplitude == [10.0] * 3 and past.duration == 3.0
    assert convergence.SetScenarios(Scenario(duration=0.2), "broad")[
        "past_observer_condition_robust"].duration == 0.2  # fmt: skip


def test_deviation_counts_round_off_as_zero_and_none_as_unsettled():
    record = {
        "iae_q": [1.0, 2.0, 3.0],
        "iae_v": [1, 1, 1],
        "itae_q": [1, 1, 1],
        "itae_v": [1, 1, 1],
        "settling_time_1e-3": 5.0,
        "settling_time_1e-4": None,
        "final_abs_q_error": [1e-19, 1e-3, 0.0],
    }
    other = dict(
        record, iae_q=[1.0, 2.002, 3.0], final_abs_q_error=[3e-19, 1e-3, 1e-12]
    )
    deviation = convergence.Deviation(other, record)
    assert deviation["iae_q"] == pytest.approx(1e-3)
    assert deviation["final_abs_q_error"] == 0.0
    assert deviation["settling_time_1e-4"] == 0.0  # both unsettled
    unsettled = dict(record, **{"settling_time_1e-3": None})
    assert convergence.Deviation(unsettled, record)["settling_time_1e-3"] == np.inf


def test_a_study_that_fails_part_way_keeps_what_it_wrote(tmp_path, monkeypatch):
    original = common.Simulate

    def failing(name, scenario, *, options):
        if isinstance(scenario.controller, PdLike):
            raise RuntimeError("simulated failure")
        return original(name, scenario, options=options)

    monkeypatch.setattr(common, "Simulate", failing)
    with pytest.raises(RuntimeError, match="simulated failure"):
        comparison.run(scenario=Scenario(duration=0.2), out=tmp_path, options=QUIET)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert list(metrics) == ["case1_robust"]
    assert (tmp_path / metrics["case1_robust"]["run_file"]).exists()


def test_main_entry_points_have_help():
    for module in ("studies", "studies.comparison", "studies.fixed_time",
                   "studies.convergence"):  # fmt: skip
        result = subprocess.run([sys.executable, "-m", module, "--help"],
                                capture_output=True, text=True, check=True)  # fmt: skip
        assert "--out" in result.stdout and "--duration" in result.stdout
        assert "Yao (2022)" in result.stdout or "Section 4" in result.stdout


@pytest.fixture(scope="module")
def paper_runs(tmp_path_factory):
    """Both studies at full length (30 s) with the default scenario."""
    out = tmp_path_factory.mktemp("paper")
    scenario = Scenario()
    comparison.run(scenario=scenario, out=out, options=QUIET)
    fixed_time.run(scenario=scenario, out=out, options=QUIET)
    return json.loads((out / "metrics.json").read_text())


@pytest.mark.slow
@pytest.mark.xdist_group("paper_runs")
def test_claim_robust_velocity_errors_are_smallest(paper_runs):
    """Tables II/III, velocity columns: the robust controller has the smallest
    IAE and ITAE of v_e in every coordinate."""
    robust = paper_runs["case1_robust"]
    for other in ("case1_pd_like", "case1_sliding_mode"):
        for key in ("iae_v", "itae_v"):
            assert np.all(np.array(robust[key]) < np.array(paper_runs[other][key])), (
                key,
                other,
            )


@pytest.mark.slow
@pytest.mark.xdist_group("paper_runs")
def test_claim_robust_position_itae_beats_pd_like(paper_runs):
    robust, pd_like = paper_runs["case1_robust"], paper_runs["case1_pd_like"]
    assert np.all(np.array(robust["itae_q"]) < np.array(pd_like["itae_q"]))


@pytest.mark.slow
@pytest.mark.xdist_group("paper_runs")
def test_claim_others_keep_a_steady_state_error(paper_runs):
    for name in ("case1_pd_like", "case1_sliding_mode"):
        assert max(paper_runs[name]["final_abs_q_error"]) > 1e-4
        assert paper_runs[name]["settling_time_1e-4"] is None
    assert max(paper_runs["case1_robust"]["final_abs_q_error"]) < 1e-12


@pytest.mark.slow
@pytest.mark.xdist_group("paper_runs")
def test_claim_fixed_time_settling_in_all_four_cases(paper_runs):
    """All four cases settle, and within a bound: below 1e-4 rad by 8 s (the
    paper's "nearly the same" settling time; here they spread over ~1.5 s)."""
    times = [paper_runs[f"case{k}_robust"]["settling_time_1e-4"] for k in range(1, 5)]
    assert all(t is not None and 5.0 < t < 8.0 for t in times)
    for k in range(1, 5):
        assert max(paper_runs[f"case{k}_robust"]["final_abs_q_error"]) < 1e-12


@pytest.mark.slow
def test_benchmark_smoke(tmp_path, capsys):
    from studies import benchmark

    summary = benchmark.run(
        out=tmp_path,
        short_horizon=0.05,
        full_horizon=0.2,
        raw_accuracies=(1e-3,),
        solve_ivp_rtols=(1e-3,),
        wall_limit=20.0,
        model_calls=20,
        progress=False,
        yardstick_steps=100,
        profile_horizon=0.05,
    )
    printed = capsys.readouterr().out
    assert "Section 4, six 30 s runs" in printed and "ratio" in printed
    assert "sampled-data at 1 kHz" in printed and " yd" in printed
    assert summary["case1_sampled_1kHz"]["steps"] > 0
    assert summary["section4_wall_yardsticks"] > 0
    assert all(
        row["simulation_yardsticks"] > 0
        for row in summary["cost_against_n"]["rows"].values()
    )
    assert "cost against n" in printed
    rows = summary["short_horizon_rows"]
    default = rows["default (event-driven)"]
    assert default["cost_ratio_per_simulated_second"] == 1.0
    assert default["metric_error"] < 1e-3
    for row in rows.values():
        assert row["wall_seconds"] > 0
    assert len(summary["section4_runs"]) == 6
    saved = json.loads((tmp_path / "benchmark.json").read_text())
    assert set(saved["short_horizon_rows"]) == set(rows)
    assert set(saved["cost_against_n"]["rows"]) == {"3", "7", "10"}

    # --only cost_against_n runs that section alone: one run per n, the model
    # costs, ratios to n = 3 and power-fit exponents (speed is printed, not
    # asserted).
    alone = tmp_path / "cost_against_n"
    summary = benchmark.run(
        out=alone,
        full_horizon=0.05,
        model_calls=20,
        only="cost_against_n",
        progress=False,
        yardstick_steps=100,
    )
    printed = capsys.readouterr().out
    assert "cost against n" in printed and "power fit" in printed
    assert "section4_runs" not in summary and "short_horizon_rows" not in summary
    cost = summary["cost_against_n"]
    assert sorted(cost["rows"]) == [3, 7, 10]
    for row in cost["rows"].values():
        assert row["horizon"] == 0.05 and row["steps"] > 0
        assert row["derivative_evaluations"] >= row["steps"]
        assert row["model_cost"]["calls"] == 20
        assert all(row[key] > 0 for key in benchmark.COST_MEASURES)
    assert all(
        value == 1.0 for value in cost["rows"][3]["ratio_to_smallest_n"].values()
    )
    assert set(cost["power_fit_exponent"]) == set(benchmark.COST_MEASURES)
    saved = json.loads((alone / "benchmark.json").read_text())
    assert set(saved) == {"default", "yardstick", "cost_against_n"}
    with pytest.raises(ValueError, match="only="):
        benchmark.run(out=alone, only="no_such_section", progress=False)


def test_benchmark_hand_written_baseline_agrees_with_drake():
    """The NumPy/SciPy script integrates the same closed loop: up to 0.8 ms,
    before the first observer coordinate slides (where its sgn starts to chatter),
    its metrics match the Drake diagram's to integration accuracy."""
    from studies import benchmark

    horizon = 8e-4
    script = benchmark.HandWrittenSolveIvp(
        Scenario(), horizon=horizon, rtol=1e-9, wall_limit=60.0
    )
    config = benchmark.ErrorControlledConfig("runge_kutta3", 1e-9)
    drake = benchmark.TimedRun(Scenario(duration=horizon, simulator_config=config))
    assert script["finished"]
    assert benchmark.MetricError(script["metrics"], drake["metrics"]) < 1e-7


def test_yardstick_model_matches_the_reference_model():
    """The yardstick's C model (and its pure-Python fallback) is
    PlanarReferenceModel's M*(q), C*(q, v) v, to 1e-12, at random states; the
    two workloads integrate the same closed loop."""
    from models.parameters import ACTUAL_PARAMETERS, NOMINAL_PARAMETERS
    from models.planar_reference import PlanarReferenceModel
    from studies.benchmark import yardstick

    kind, compiled = yardstick.Loop("auto")
    if kind != "c":
        pytest.skip("no C compiler")
    rng = np.random.default_rng(0)
    for parameters in (NOMINAL_PARAMETERS, ACTUAL_PARAMETERS):
        reference = PlanarReferenceModel(parameters)
        for _ in range(50):
            q, v = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.0, 2.0, 3)
            M, bias = reference.CalcMassMatrix(q), reference.CalcBiasTerm(q, v)
            for loop in (compiled, yardstick.PythonLoop()):
                M_c, bias_c = loop.MassMatrixAndBias(parameters, q, v)
                np.testing.assert_allclose(M_c, M, rtol=1e-12, atol=1e-12)
                np.testing.assert_allclose(bias_c, bias, rtol=1e-12, atol=1e-12)
    inputs = yardstick._Inputs()
    np.testing.assert_allclose(
        compiled.Integrate(inputs, 50, yardstick.STEP),
        yardstick.PythonLoop().Integrate(inputs, 50, yardstick.STEP),
        rtol=1e-12,
        atol=1e-15,
    )


def test_benchmark_yardstick_and_profile_smoke(tmp_path, capsys):
    """--only yardstick: a short yardstick computes the closed loop (its IAE
    within 5% of the exact run's over the same horizon) and every time has its
    figure in yardsticks; --only profile: the categories add up to the total
    (speed is printed, not asserted)."""
    from studies import benchmark

    summary = benchmark.run(
        out=tmp_path / "yardstick",
        yardstick_steps=2000,
        only="yardstick",
        progress=False,
    )
    printed = capsys.readouterr().out
    assert "yardstick (1 yd)" in printed and "iae_q" in printed
    ruler = summary["yardstick"]
    assert ruler["steps"] == 2000 and ruler["horizon"] == pytest.approx(0.2)
    assert ruler["wall_seconds"] == min(ruler["all_wall_seconds"]) > 0
    check = summary["yardstick_check"]
    assert check["exact_run"]["horizon"] == pytest.approx(0.2)
    for key in ("iae_q", "iae_v"):
        assert all(np.isfinite(ruler["metrics"][key]))
        assert check["metric_deviation"][key] < 0.05
    unit = ruler["wall_seconds"]
    assert check["exact_run"]["wall_yardsticks"] == pytest.approx(
        check["exact_run"]["wall_seconds"] / unit
    )
    saved = json.loads((tmp_path / "yardstick" / "benchmark.json").read_text())
    assert set(saved) == {"default", "yardstick", "yardstick_check"}
    assert (tmp_path / "yardstick" / "report.txt").read_text() == printed

    summary = benchmark.run(
        out=tmp_path / "profile",
        yardstick_steps=100,
        profile_horizon=0.2,
        only="profile",
        progress=False,
    )
    printed = capsys.readouterr().out
    assert "where the time goes" in printed
    assert set(summary["profile"]) == {"case1 exact", "case1 sampled 1 kHz"}
    for record in summary["profile"].values():
        assert record["run"]["horizon"] == 0.2
        categories = record["categories"]
        assert set(categories) == {*benchmark.PROFILE_CATEGORIES, benchmark.REST}
        total = sum(row["seconds"] for row in categories.values())
        assert total == pytest.approx(record["total_own_seconds"], rel=0.01)
        assert sum(row["fraction"] for row in categories.values()) == pytest.approx(1)
        assert record["run"]["simulation_yardsticks"] > 0
    exact = summary["profile"]["case1 exact"]["categories"]
    for category in ("witness functions", "model evaluations"):
        assert exact[category]["seconds"] > 0
    saved = json.loads((tmp_path / "profile" / "benchmark.json").read_text())
    assert set(saved["profile"]) == set(summary["profile"])

    # Without a C compiler: the labelled pure-Python workload.
    python = benchmark.yardstick.Measure(steps=20, repeats=1, kind="python")
    assert python["kind"] == "python" and "pure Python" in python["label"]


@pytest.mark.slow
def test_spatial_study_smoke(tmp_path):
    """python -m studies.spatial with a short horizon: six runs (three
    controllers, two modes), their tables and figures; the runs carry the
    spatial scenario (n = 10 and n = 7) and the logged base pose."""
    result = _study("studies.spatial", tmp_path, 0.1)
    assert result.returncode == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics) == set(spatial.RUNS)
    for mode, n in (("free_flying", 10), ("free_floating", 7)):
        for suffix in ("csv", "md"):
            assert (tmp_path / "tables" / f"spatial_{mode}.{suffix}").exists()
        for kind in ("errors", "torques"):
            assert (tmp_path / "figures" / f"spatial_{mode}_{kind}.png").exists()
        record = metrics[f"spatial_{mode}_robust"]
        assert len(record["iae_q"]) == n
        arrays = common.LoadRun(tmp_path, record)
        assert arrays["q"].shape[1] == n and arrays["base_pose"].shape[1] == 6
    assert (tmp_path / "figures" / "spatial_free_floating_base.png").exists()
    table = (tmp_path / "tables" / "spatial_free_floating.md").read_text()
    assert all(c in table for c in ("robust", "pd_like", "sliding_mode"))


@pytest.mark.slow
def test_benchmark_floor_section(tmp_path, capsys):
    """--only floor: each run as run and profiled, the same steps, its profiled
    time split into the arithmetic and the floor; every function of ARITHMETIC
    called by one of the runs."""
    from studies import benchmark

    summary = benchmark.run(out=tmp_path, yardstick_steps=100, full_horizon=0.2,
                            only="floor", progress=False)  # fmt: skip
    printed = capsys.readouterr().out
    assert "floor: case 1 sampled at 1 kHz" in printed
    assert "floor: Section 4, six runs" in printed
    floor = summary["floor"]
    exact = floor["exact"]
    assert set(exact["section4_runs"]) == {
        *comparison.RUNS, *fixed_time.RUNS
    }  # fmt: skip
    runs = [floor["sampled"], exact["case1_robust_no_detail"],
            *exact["section4_runs"].values()]  # fmt: skip
    for run in runs:
        profiled = run["profiled"]["simulation_seconds"]
        assert run["profiled"]["steps"] == run["as_run"]["steps"]
        assert run["profiled"]["horizon"] == run["as_run"]["horizon"] == 0.2
        assert 0 < run["arithmetic_simulation_seconds"] < profiled
        assert run["floor_share"] == pytest.approx(
            run["floor_simulation_seconds"] / profiled
        )
    for name in (benchmark.floor.ArithmeticName(*f) for f in benchmark.ARITHMETIC):
        assert any(run["arithmetic_calls"][name] > 0 for run in runs), name
    assert exact["section4_floor_share"] == pytest.approx(
        exact["section4_floor_simulation_seconds"]
        / exact["section4_profiled_simulation_seconds"]
    )


def test_the_floor_times_the_arithmetic_in_the_run_it_measures():
    """FloorRun: the profiled run takes the run's steps and metrics; its time
    splits into the arithmetic (the functions of ARITHMETIC the run calls) and
    the floor; a table entry the run never calls, or that does not exist, is
    an error naming it; the profiler is gone afterwards."""
    from studies.benchmark import floor

    scenario = dataclasses.replace(
        scenarios.CaseScenario(Scenario(), "case1", "robust"), duration=0.3
    )
    run = floor.FloorRun(scenario)
    assert sys.getprofile() is None
    assert run["profiled"]["steps"] == run["as_run"]["steps"]
    assert run["profiled"]["metrics"] == run["as_run"]["metrics"]
    profiled = run["profiled"]["simulation_seconds"]
    arithmetic = run["arithmetic_simulation_seconds"]
    assert 0 < arithmetic < profiled
    assert run["floor_simulation_seconds"] == pytest.approx(profiled - arithmetic)
    assert sum(run["arithmetic_seconds_per_function"].values()) == pytest.approx(
        arithmetic
    )
    # The exact run calls every function of the table but the sampled-data
    # controller's.
    never = [name for name, calls in run["arithmetic_calls"].items() if not calls]
    sampled = [
        floor.ArithmeticName(*f)
        for f in floor.ARITHMETIC
        if f[0] == "systems.sampled_robust_controller"
    ]
    assert never == sampled and len(sampled) == 1
    assert sum(run["arithmetic_calls"].values()) > 100
    with pytest.raises(RuntimeError, match=f"never called {sampled[0]}"):
        floor.RequireEveryArithmeticCalled([run])
    only_sampled = [f for f in floor.ARITHMETIC if floor.ArithmeticName(*f) in sampled]
    with pytest.raises(RuntimeError, match="called none of"):
        floor.FloorRun(scenario, functions=only_sampled)
    with pytest.raises(ValueError, match="names systems.fixed_time_laws.NoSuchLaw"):
        floor.ArithmeticTimer([("systems.fixed_time_laws", "NoSuchLaw")])


def test_the_arithmetic_timer_counts_a_nested_call_as_its_own():
    """A call of a timed function inside another counts as a call, its time
    as its own, not the outer one's."""
    from studies.benchmark.floor import ArithmeticTimer

    timer = ArithmeticTimer([("json", "dumps"), ("json.encoder", "JSONEncoder.encode")])
    timer.enable()
    try:
        json.dumps({"a": [1, 2, 3]})
    finally:
        timer.disable()
    assert sys.getprofile() is None
    assert timer.calls == {"json.dumps": 1, "json.encoder.JSONEncoder.encode": 1}
    assert all(seconds > 0 for seconds in timer.seconds.values())
    assert sum(timer.seconds.values()) == timer.Total()
    assert timer.events["inside"] > 0 and timer.events["outside"] > 0


def test_benchmark_help_names_its_command_and_sections(monkeypatch, capsys):
    from studies import benchmark

    assert benchmark.SECTIONS == (
        "yardstick", "section4", "short_horizon", "cost_against_n", "profile",
        "floor",
    )  # fmt: skip
    assert all(s.measures and s.run and s.prints for s in benchmark.BENCHMARK_SECTIONS)
    monkeypatch.setattr(sys, "argv", ["studies/benchmark/__main__.py", "--help"])
    with pytest.raises(SystemExit):
        benchmark.main()
    text = capsys.readouterr().out
    assert text.startswith("usage: python -m studies.benchmark ")
    assert all(name in text for name in benchmark.SECTIONS)


def test_every_systems_file_has_a_profile_category():
    """The benchmark files each function's time by its module: a module of
    systems/ in no category (nor named as the rest) would land in "the rest"
    unnoticed, e.g. after a module is split."""
    from pathlib import Path

    from studies import benchmark

    categorized = {
        stem for rule in benchmark.PROFILE_CATEGORIES.values() for stem in rule["files"]
    }
    stems = {
        path.stem
        for path in (Path(__file__).resolve().parents[1] / "systems").rglob("*.py")
        if path.stem != "__init__"
    }
    assert stems <= categorized | set(benchmark.REST_FILES), stems - categorized
    assert not categorized & set(benchmark.REST_FILES)
